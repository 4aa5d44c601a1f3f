"""Statistics over seeds: IQM, the stratified bootstrap, seed lists."""

import numpy as np
import pytest

from eval.stats import intervals_overlap, iqm, parse_seeds, score_matrix, stratified_bootstrap_ci, summarize


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 values: the middle 50 % are the 3rd..6th smallest.
    x = np.array([100.0, -50.0, 3.0, 4.0, 5.0, 6.0, 1.0, 2.0])
    assert iqm(x) == pytest.approx(np.mean([2.0, 3.0, 4.0, 5.0]))


def test_bootstrap_interval_covers_the_true_iqm_at_about_its_level():
    # Scores of 15 scenarios x 10 seeds drawn from known normals: the population IQM of the pooled
    # scores is the mean of the per-scenario IQMs only approximately, so compare with a huge sample.
    rng = np.random.default_rng(1)
    means = rng.uniform(80, 99, 15)
    truth = iqm(means + rng.normal(0, 1.5, (200_000, 15)))
    hits = 0
    trials = 60
    for t in range(trials):
        m = means + rng.normal(0, 1.5, (10, 15))
        lo, hi = stratified_bootstrap_ci(m, reps=400, seed=t)
        hits += lo <= truth <= hi
    assert 0.80 <= hits / trials <= 1.0


def test_bootstrap_is_reproducible_and_stratified():
    m = np.random.default_rng(2).normal(90, 3, (5, 4))
    assert stratified_bootstrap_ci(m) == stratified_bootstrap_ci(m)
    # A scenario that is constant across seeds contributes no spread: with every scenario
    # constant the interval is a point.
    const = np.tile(np.array([[70.0, 80.0, 90.0, 95.0]]), (6, 1))
    lo, hi = stratified_bootstrap_ci(const)
    assert lo == hi == pytest.approx(iqm(const))


def test_one_seed_collapses_to_the_point_estimate():
    m = np.array([[90.0, 95.0, 99.0]])
    s = summarize(m)
    assert s["seeds"] == 1 and s["ci95_low_pct"] == s["iqm_pct"] == s["ci95_high_pct"]


def test_score_matrix_floors_at_zero_and_keeps_common_seeds():
    per_seed = {"a": {0: 90.0, 1: -300.0, 2: 80.0}, "b": {0: 50.0, 2: 60.0}}
    m = score_matrix(per_seed, ["a", "b"])
    assert m.tolist() == [[90.0, 50.0], [80.0, 60.0]]
    assert score_matrix(per_seed, ["a", "c"]) is None


def test_overlap():
    a = {"ci95_low_pct": 90.0, "ci95_high_pct": 92.0}
    assert intervals_overlap(a, {"ci95_low_pct": 91.0, "ci95_high_pct": 95.0})
    assert not intervals_overlap(a, {"ci95_low_pct": 92.5, "ci95_high_pct": 95.0})


@pytest.mark.parametrize("text, seeds", [("0-3", [0, 1, 2, 3]), ("5", [5]), ("0,3,7", [0, 3, 7]),
                                         (" 0-1 , 9 ", [0, 1, 9])])
def test_parse_seeds(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "3-1", "-1", "1,1", "0-", "1.5", "0-2,2"])
def test_parse_seeds_refuses_malformed(text):
    with pytest.raises(ValueError, match="--seeds"):
        parse_seeds(text)


# --------------------------------------------------------------------------- leaderboard rows

from eval.report import ranking  # noqa: E402
from eval.stats import compact_seeds, mean_over_seeds, overlap_lines  # noqa: E402


def _rows(policy, knowledge, table):
    """Run rows of ``policy`` from ``{scenario: [score per seed]}``."""
    return [{"policy": policy, "knowledge": knowledge, "preview_s": 0.0, "control_dt": 0.001, "scenario": sc,
             "seed": k, "duration_s": 100.0, "scenario_overrides": {}, "heave_compensation_pct": v,
             "rms_compensated_m": 0.01 * (k + 1)}
            for sc, vals in table.items() for k, v in enumerate(vals)]


def test_ranking_gets_iqm_interval_and_overlaps_per_class():
    rng = np.random.default_rng(3)
    a = {"slight": list(90 + rng.normal(0, 1, 6)), "rough": list(80 + rng.normal(0, 1, 6))}
    b = {"slight": list(90.3 + rng.normal(0, 1, 6)), "rough": list(80.2 + rng.normal(0, 1, 6))}
    c = {"slight": list(50 + rng.normal(0, 1, 6)), "rough": list(-20 + rng.normal(0, 1, 6))}
    rows = _rows("a", "causal", a) + _rows("b", "causal", b) + _rows("c", "causal", c) + _rows("p", "preview", b)
    ranked = {r["policy"]: r for r in ranking(rows, ["slight", "rough"])}
    flat = np.sort(np.r_[a["slight"], a["rough"]])
    assert ranked["a"]["iqm_pct"] == pytest.approx(flat[3:9].mean())  # 12 scores: the middle 6
    assert ranked["a"]["seeds"] == 6
    assert ranked["c"]["iqm_pct"] == pytest.approx(np.sort(np.r_[c["slight"], [0.0] * 6])[3:9].mean())  # floored
    for r in ranked.values():
        assert r["ci95_low_pct"] < r["iqm_pct"] < r["ci95_high_pct"]
    assert ranked["a"]["ci_overlaps"] == "b" and ranked["b"]["ci_overlaps"] == "a"
    assert ranked["c"]["ci_overlaps"] is None and ranked["p"]["ci_overlaps"] is None  # another class: no rival
    lines = overlap_lines(list(ranked.values()))
    assert len(lines) == 1 and {lines[0][:3], lines[0].split(" and ")[1][:3]} == {"a [", "b ["}
    assert "cannot tell them apart" in lines[0]


def test_one_seed_has_no_interval():
    ranked = ranking(_rows("a", "causal", {"slight": [90.0], "rough": [80.0]}), ["slight", "rough"])
    assert ranked[0]["seeds"] == 1 and ranked[0]["iqm_pct"] == pytest.approx(85.0)
    assert ranked[0]["ci95_low_pct"] is None and ranked[0]["ci_overlaps"] is None


def test_compact_seeds_round_trips_through_parse_seeds():
    for seeds in ([0], [0, 1, 2, 5], [3, 7, 8, 9, 20]):
        assert parse_seeds(compact_seeds(seeds)) == seeds
    assert compact_seeds([0, 1, 2, 5]) == "0-2,5"


def test_mean_over_seeds_averages_each_policy_and_scenario():
    out = mean_over_seeds(_rows("a", "causal", {"slight": [90.0, 80.0], "rough": [70.0, 60.0]}))
    by = {r["scenario"]: r for r in out}
    assert by["slight"]["heave_compensation_pct"] == 85.0 and by["rough"]["heave_compensation_pct"] == 65.0
    assert by["slight"]["rms_compensated_m"] == pytest.approx(0.015) and by["slight"]["seeds"] == 2


def test_training_seed_rows_give_the_spread_and_the_pooled_iqm():
    from eval.stats import training_seed_rows
    from train.seeds import seed_name

    scen = ["slight", "rough"]
    members = {seed_name("ag", k): {"slight": [90.0 + k, 91.0 + k], "rough": [80.0 + 2 * k, 81.0 + 2 * k]}
               for k in range(3)}
    rows = [r for name, table in members.items() for r in _rows(name, "causal", table)]
    rows += _rows("solo-s0", "causal", {"slight": [50.0, 50.0], "rough": [50.0, 50.0]})  # one seed: no family
    ranked = ranking(rows, scen)
    out = training_seed_rows(ranked, rows, scen)
    assert [r["agent"] for r in out] == ["ag"]
    (row,) = out
    composites = sorted(r["composite_pct"] for r in ranked if r["policy"].startswith("ag-"))
    assert (row["composite_min_pct"], row["composite_median_pct"], row["composite_max_pct"]) == \
        (composites[0], composites[1], composites[2])
    assert row["median_seed"] == "ag-s1" and row["training_seeds"] == 3 and row["runs"] == 6
    pooled = [v for table in members.values() for sc in scen for v in table[sc]]
    assert row["iqm_pct"] == pytest.approx(iqm(np.array(pooled)))
    assert row["ci95_low_pct"] < row["iqm_pct"] < row["ci95_high_pct"]
