"""Suite v2: six "real sensors and hard seas" scenarios beside the 15 of v1, and the composites.

The new scenarios resolve to the conditions their names promise and run through the suite's one
path (checked against loop inputs built another way); the 15 of v1 keep their definitions and
versions; the ranking shows the composite over v1's 15, over v2's 6 and over all 21, ranks only
complete policies, and a v1 run's rows still show their 15-scenario composite.
"""

from __future__ import annotations

import numpy as np
import pytest

import baselines
from ahc_env.sensors.mru import MRU_PRESETS
from baselines.base import episode_loop_inputs
from eval import report
from eval.metrics import run_metrics
from eval.scenarios import HARD_SCENARIOS, PAPER_SCENARIOS, SCENARIOS, SUITE_VERSION, get_scenario
from eval.suite import SUITE, prepare, run_suite

V1 = ("slight", "moderate", "rough", "disturbance", "noise-low", "noise-high", "offset-90", "offset-135",
      "offset-180", "payload-500", "payload-2000", "friction-low", "friction-high", "bulk-low", "bulk-high")
V2 = ("mru-moderate", "mru-rough", "swell", "short-crested", "beam-saturation", "rough-beam")
SCORED_S = 10.0


def test_suite_v2_is_v1_plus_six():
    assert SUITE_VERSION == 2
    assert PAPER_SCENARIOS == V1 and HARD_SCENARIOS == V2 and SUITE == V1 + V2
    # v1's 15 unchanged; short-crested's records were re-synthesised in 0.3 (they wrap smoothly)
    assert {n: SCENARIOS[n].version for n in SUITE if SCENARIOS[n].version != 1} == {"short-crested": 2}
    # v1's conditions as they were: the paper's sea, the ideal sensor, long-crested waves.
    for name in V1:
        config = SCENARIOS[name].config(SCORED_S)
        assert config.mru.is_ideal and config.spreading_s is None, name


@pytest.mark.parametrize("name, hs, tp, heading, realistic, spreading", [
    ("mru-moderate", 4.0, 9.0, 135.0, True, None),
    ("mru-rough", 5.9, 12.0, 135.0, True, None),
    ("swell", 2.5, 16.0, 135.0, True, None),
    ("short-crested", 4.0, 9.0, 135.0, True, 10.0),
    ("beam-saturation", 5.0, 10.5, 100.0, False, None),
    ("rough-beam", 5.9, 12.0, 90.0, False, None),
])
def test_new_scenarios_resolve_to_their_conditions(name, hs, tp, heading, realistic, spreading):
    config = get_scenario(name).config(SCORED_S)
    assert (config.sea_state.hs_m, config.sea_state.tp_s, config.heading_deg) == (hs, tp, heading)
    assert config.mru == (MRU_PRESETS["realistic"] if realistic else MRU_PRESETS["ideal"])
    assert config.spreading_s == spreading


@pytest.fixture(scope="module")
def prepared():
    return {p.scenario.name: p for p in prepare([get_scenario(n) for n in V2], 0, SCORED_S)}


def test_the_suite_hands_causal_controllers_the_sensor(prepared):
    for name, p in prepared.items():
        inputs, episode = p.inputs, p.episode
        if SCENARIOS[name].env_kwargs.get("mru") == "realistic":
            assert episode.mru_output is not None
            # what the env's observation shows at the control instants, at every plant instant
            k = np.arange(0, inputs.t_s.size, 50)
            assert np.array_equal(-inputs.measured_reference[:, k].T, episode.mru[: k.size])
            assert not np.array_equal(inputs.measured_reference, inputs.reference[:3])
        else:
            assert np.shares_memory(inputs.measured_reference, inputs.reference)


def test_new_scenarios_run_through_the_one_path(prepared):
    suite = run_suite(["pd", "mpc-causal", "smc"], list(V2), 0, SCORED_S, keep_plot=False)
    assert len(suite.records) == 3 * len(V2)
    for r in suite.records:
        assert np.isfinite(r.metrics["heave_compensation_pct"]), (r.policy.name, r.scenario)
    # The suite's row against PD on loop inputs built by the episode path (not the suite's cache).
    pd = {r.scenario: r for r in suite.records if r.policy.name == "pd"}
    for name in ("mru-moderate", "short-crested"):
        sc = get_scenario(name)
        config = sc.config(SCORED_S)
        inputs = episode_loop_inputs(sc.episode(0, SCORED_S, config), config.sim_dt, sc.window(SCORED_S)[1])
        history = baselines.make("pd").run(inputs)
        metrics, _ = run_metrics(history, inputs.setpoint, sc.window(SCORED_S), inputs.plant.swash_limit, False)
        assert metrics == pd[name].metrics
        assert np.array_equal(inputs.measured_reference, prepared[name].inputs.measured_reference)
    tables = {title: rows for title, rows, _ in report.suite_tables(suite.rows(), list(V2))}
    (v2,) = [rows for title, rows in tables.items() if title.startswith("Suite v2")]
    assert {row["policy"] for row in v2} == {"pd", "mpc-causal", "smc"} and all(n in v2[0] for n in V2)


def _rows(policy, knowledge, scores):
    return [{"policy": policy, "knowledge": knowledge, "preview_s": 0.0, "control_dt": 0.05, "scenario": s,
             "scenario_overrides": {}, "duration_s": 1000.0, "heave_compensation_pct": v, "agent_sha256": None}
            for s, v in scores.items()]


def test_ranking_shows_the_three_composites():
    rng = np.random.default_rng(1)
    full = {s: float(v) for s, v in zip(SUITE, rng.uniform(-50.0, 100.0, len(SUITE)))}
    v1_only = {s: 90.0 for s in V1}
    rows = (_rows("full", "causal", full) + _rows("v1run", "causal", v1_only)
            + _rows("o", "oracle", {s: 99.0 for s in SUITE}))
    by = {r["policy"]: r for r in report.ranking(rows)}
    floored = {s: max(0.0, v) for s, v in full.items()}
    assert by["full"]["composite_pct"] == pytest.approx(sum(floored.values()) / 21)
    assert by["full"]["composite_paper_pct"] == pytest.approx(sum(floored[s] for s in V1) / 15)
    assert by["full"]["composite_hard_pct"] == pytest.approx(sum(floored[s] for s in V2) / 6)
    # robustness_pct stays v1's twelve conditions beyond the sea states (raw, not floored)
    assert by["full"]["robustness_pct"] == pytest.approx(sum(full[s] for s in V1[3:]) / 12)
    assert by["full"]["rank"] == 1 and by["full"]["scenarios"] == "21/21"
    assert by["full"]["gap_to_oracle_pp"] == pytest.approx(99.0 - by["full"]["composite_pct"])
    # A v1 run: its 15-scenario composite, comparable with the new rows' composite_paper_pct; no rank.
    v1 = by["v1run"]
    assert v1["rank"] is None and v1["scenarios"] == "15/21"
    assert v1["composite_pct"] == pytest.approx(90.0) == v1["composite_paper_pct"]
    assert v1["composite_hard_pct"] is None and v1["gap_to_oracle_pp"] is None
    assert {"composite_paper_pct", "composite_hard_pct"} <= set(report.RANKING_COLUMNS)
