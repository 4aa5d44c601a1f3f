"""The causal limit: learned policies against the best causal classical controller (issue "The
causal limit", item 5), on constructed rows whose gaps are worked out by hand."""

from __future__ import annotations

import json

import pytest

from eval import report
from eval.cli import main
from eval.db import open_db
from eval.gaps import COMPOSITE_ROW, GAP_COLUMNS, gap_lines, gap_matrix, gap_summary, is_learned
from eval.scenarios import SCENARIOS as NAMED_SCENARIOS

SCENARIOS = list(NAMED_SCENARIOS)

N = len(SCENARIOS)
A, B = SCENARIOS[0], SCENARIOS[1]  # the two scenarios where the constructed scores differ


def _row(policy: str, knowledge: str, scenario: str, pct: float, sha: str | None = None, seed: int = 0) -> dict:
    return {"suite_id": "t", "policy": policy, "policy_spec": policy, "knowledge": knowledge, "preview_s": 0.0,
            "control_dt": 0.05, "agent_sha256": sha, "scenario": scenario, "scenario_version": 2,
            "scenario_overrides": {}, "seed": seed, "duration_s": 1000.0, "package_version": "0",
            "rms_uncompensated_m": 1.0, "rms_compensated_m": 0.1, "heave_compensation_pct": pct,
            "rms_command": 0.1, "saturation_fraction": 0.0, "peak_payload_m": 0.3, "overshoot_m": None,
            "settling_time_s": None, "sim_wall_s": 0.1}


def _policy(policy: str, knowledge: str, base: float, special: dict[str, float] | None = None,
            sha: str | None = None) -> list[dict]:
    special = special or {}
    return [_row(policy, knowledge, sc, special.get(sc, base), sha) for sc in SCENARIOS]


def _rows() -> list[dict]:
    """lqg best by composite (90 everywhere); pd best in A (95); the agent ppo, stored under two
    contents (so named ppo@SHA8), and a callable; a preview and an oracle policy that must not
    count as the best causal classical controller though they score higher."""
    return (_policy("lqg", "causal", 90.0)
            + _policy("pd", "causal", 50.0, {A: 95.0})
            + _policy("ppo", "causal", 80.0, {A: 96.0, B: -40.0}, sha="1234abcd" + "0" * 56)
            + _policy("ppo", "causal", 70.0, sha="feedbeef" + "0" * 56)
            + _policy("mine", "causal", 91.0, sha="c" * 64)
            + _policy("mpc", "preview", 99.0) + _policy("oracle", "oracle", 100.0))


def test_gap_arithmetic_and_the_best_controller_per_scenario():
    rows = _rows()
    ranked = report.ranking(rows)
    gaps = report.causal_gaps(ranked, rows)
    assert all(set(GAP_COLUMNS) <= set(g) for g in gaps)
    by = {(g["policy"], g["scenario"]): g for g in gaps}
    # Agents only: the identity-suffixed ppo rows and the callable, never a baseline or another class.
    assert {g["policy"] for g in gaps} == {"ppo@1234abcd", "ppo@feedbeef", "mine"}
    a = by[("ppo@1234abcd", A)]
    assert (a["best_causal_classical"], a["best_causal_classical_pct"]) == ("pd", 95.0)  # pd wins A, not lqg
    assert a["gap_pp"] == pytest.approx(95.0 - 96.0) and a["beats"] is True
    b = by[("ppo@1234abcd", B)]
    assert (b["best_causal_classical"], b["policy_pct"]) == ("lqg", -40.0)  # raw, not floored, per scenario
    assert b["gap_pp"] == pytest.approx(130.0) and b["beats"] is False
    assert by[("ppo@feedbeef", SCENARIOS[5])]["gap_pp"] == pytest.approx(20.0)
    # The composite row: against lqg (best causal classical by composite, 90), composites floored at 0.
    comp = by[("ppo@1234abcd", COMPOSITE_ROW)]
    assert comp["best_causal_classical"] == "lqg" and comp["best_causal_classical_pct"] == pytest.approx(90.0)
    assert comp["policy_pct"] == pytest.approx((96.0 + 0.0 + 80.0 * (N - 2)) / N)
    assert comp["gap_pp"] == pytest.approx(90.0 - (96.0 + 80.0 * (N - 2)) / N)
    assert by[("mine", COMPOSITE_ROW)]["gap_pp"] == pytest.approx(-1.0)
    assert by[("mine", COMPOSITE_ROW)]["beats"] is True
    summary = {s["policy"]: s for s in gap_summary(gaps)}
    assert (summary["ppo@1234abcd"]["wins"], summary["ppo@1234abcd"]["scenarios"]) == (1, N)
    assert summary["mine"]["wins"] == N - 1  # all but A, where pd's 95 beats its 91
    lines = gap_lines(gaps)
    assert lines[0] == (f"mine: better than the best causal classical controller of a scenario in {N - 1} of {N} "
                       "scenarios; composite 91.00% against lqg's 90.00% (-1.00 pp gap).")


def test_a_policy_under_a_baseline_name_with_content_is_learned():
    rows = _policy("lqg", "causal", 90.0) + _policy("lqg", "causal", 60.0, sha="ab" * 32)
    ranked = report.ranking(rows)
    assert [r["policy"] for r in ranked if is_learned(r)] == ["lqg@abababab"]
    gaps = report.causal_gaps(ranked, rows)
    assert {g["best_causal_classical"] for g in gaps} == {"lqg"}
    assert all(g["gap_pp"] == pytest.approx(30.0) for g in gaps)


def test_the_matrix_has_a_row_per_scenario_and_the_composite_last():
    rows = _rows()
    matrix, cols = gap_matrix(report.causal_gaps(report.ranking(rows), rows))
    assert [r["scenario"] for r in matrix] == [*SCENARIOS, COMPOSITE_ROW]
    assert cols[:3] == ["scenario", "best_causal_classical", "best_causal_classical_pct"]
    assert "ppo@1234abcd_gap_pp" in cols and "mine_pct" in cols
    assert matrix[0]["ppo@1234abcd_gap_pp"] == pytest.approx(-1.0)


def test_headline_names_the_classes_and_each_agents_gap():
    rows = _rows()
    ranked = report.ranking(rows)
    head = report.headline(ranked, rows)
    assert head.startswith("Best causal policy mine (91.00%) trails the best preview policy mpc (99.00%, 0 s "
                           "preview). Physical limit (oracle): 100.00%.")
    comp = (96.0 + 80.0 * (N - 2)) / N
    assert (f"against the best causal classical controller lqg (90.00%): mine 91.00%, 1.00 pp ahead, better than it in "
            f"{N} of {N} scenarios; ppo@1234abcd {comp:.2f}%, {90.0 - comp:.2f} pp behind, better than it in 1 of {N} "
            "scenarios;") in head
    assert "better than it in" not in report.headline(ranked)  # without the rows: composites only


def test_report_and_cli_show_the_gaps(tmp_path, capsys):
    rows = _rows()
    titles = [t for t, _, _ in report.suite_tables(rows)]
    assert report.GAP_TITLE in titles
    path = tmp_path / "r.db"
    with open_db(path) as db:
        for r in rows:
            db.insert_run(r)
    assert main(["leaderboard", "--db", str(path), "--view", "gaps", "--format", "json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert {g["policy"] for g in got} == {"ppo@1234abcd", "ppo@feedbeef", "mine"} and len(got) == 3 * (N + 1)
    assert main(["leaderboard", "--db", str(path), "--view", "gaps", "--format", "markdown"]) == 0
    out = capsys.readouterr().out
    assert "| composite | lqg | 90.00 |" in out
    assert main(["leaderboard", "--db", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Learned policies against the best causal classical controller lqg (90.00%)" in out
    assert f"mine: better than the best causal classical controller of a scenario in {N - 1} of {N}" in out
