"""``ahc-eval run`` / ``reproduce`` and the qualitative findings (issue #4)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from eval.cli import main
from eval.findings import check_findings
from eval.reproduce import load_histories, reproduce

RUN_KEYS = {"policy", "scenario", "seed", "duration_s", "control_dt", "rms_uncompensated_m", "rms_compensated_m",
            "heave_compensation_pct", "rms_command", "saturation_fraction", "sim_wall_s"}


def test_run_json_has_the_documented_fields(capsys):
    assert main(["run", "--policy", "PD", "--scenario", "slight", "--duration", "100", "--format", "json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert RUN_KEYS <= set(row)
    assert row["policy"] == "pd" and row["scenario"] == "slight" and row["duration_s"] == 100.0
    assert 80 < row["heave_compensation_pct"] < 95


def test_run_is_reproducible_to_the_last_digit(capsys):
    outs = []
    for _ in range(2):
        main(["run", "--policy", "mpc", "--scenario", "noise-high", "--duration", "60", "--seed", "3", "--format", "json"])
        row = json.loads(capsys.readouterr().out)
        row.pop("sim_wall_s")
        outs.append(row)
    assert outs[0] == outs[1]


def test_run_overrides_and_bad_names(capsys):
    assert main(["run", "--policy", "lqi", "--scenario", "moderate", "--hs", "2.5", "--heading", "180",
                 "--duration", "60", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenario"] == "moderate+custom"
    assert main(["run", "--policy", "pid", "--scenario", "moderate"]) == 2
    assert "valid names: pd, lqi" in capsys.readouterr().err
    assert main(["run", "--policy", "pd", "--scenario", "hurricane"]) == 2
    assert "valid names: slight, moderate, rough" in capsys.readouterr().err


def test_reproduce_with_the_authors_histories(capsys, reference_rao_path):
    histories = reference_rao_path.parent / "authors_histories.npz"
    assert main(["reproduce", "--histories", str(histories), "--duration", "300", "--controllers", "pd,mpc",
                 "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["sea_state"], r["controller"]) for r in rows] == [
        (s, c) for s in ("slight", "moderate", "rough") for c in ("PD", "MPC")]
    for r in rows:
        assert {"sea_state", "controller", "rms_uncompensated_m", "rms_compensated_m", "heave_compensation_pct"} <= set(r)
    assert main(["reproduce", "--histories", str(histories), "--duration", "100", "--controllers", "pd",
                 "--format", "markdown"]) == 0
    assert capsys.readouterr().out.startswith("| sea_state | controller")


#: Tolerances against the paper's Tables 4-6 (../shared/reference/paper_tables.csv) on the
#: authors' own records, 60-1060 s. Measured: PD +0.22 / -0.07 / -1.49 points (slight / moderate /
#: rough), MPC -0.29 / +0.21 / -0.29, LQI +0.51 / -0.18 in slight and moderate seas.
PAPER_TOLERANCE_PP = {"PD": 1.6, "MPC": 0.5, "LQI": 0.6}


def test_reproduction_matches_the_papers_tables(paper_tables_path):
    with open(paper_tables_path, newline="") as fh:
        paper = {(r["sea_state"], r["controller"]): float(r["heave_compensation_pct"]) for r in csv.DictReader(fh)}
    rows = reproduce(paper_tables_path.parent / "authors_histories.npz", 1000.0, controllers=["pd", "lqi", "mpc", "smc"])
    ours = {(r["sea_state"], r["controller"]): r["heave_compensation_pct"] for r in rows}
    assert set(ours) == set(paper)
    for (sea, controller), pct in paper.items():
        got = ours[(sea, controller)]
        if controller == "LQI" and sea == "rough":
            # SPEC: the LQI's swash saturates in the rough record and it loses the sea (a finding).
            assert got < pct - 50.0
        elif controller == "SMC":
            # SPEC: our SMC has the reference's exact derivatives, so it beats the paper's.
            assert pct < got <= 100.0, (sea, got)
        else:
            assert abs(got - pct) <= PAPER_TOLERANCE_PP[controller], (sea, controller, got, pct)


def test_histories_without_the_expected_arrays_are_named(tmp_path, capsys):
    path = tmp_path / "h.npz"
    np.savez(path, t=np.arange(10) * 0.1, z_winch_slight=np.zeros(10))
    with pytest.raises(ValueError, match=r"z_winch_moderate.*z_winch_rough"):
        load_histories(path)
    assert main(["reproduce", "--histories", str(path)]) == 2
    assert "lacks arrays" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_text("not an archive")
    assert main(["reproduce", "--histories", str(tmp_path / "junk.npz")]) == 2
    assert "not a readable" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown controller"):
        reproduce(None, 100.0, controllers=["pd", "pi"])


def test_findings_on_the_authors_histories(authors_histories, reference_rao_path):
    findings, scores = check_findings(reference_rao_path.parent / "authors_histories.npz", 1000.0)
    verdicts = {f.claim: f.holds for f in findings}
    assert len(findings) == 9 and all(f.evidence for f in findings)
    # What this reproduction measures (README, "Which findings hold"):
    assert verdicts["SMC compensates best in slight seas"]
    assert verdicts["LQI compensates worst in every sea state"]
    assert verdicts["LQI is hurt by swash saturation in rough seas"]
    assert scores["moderate"]["mpc"].heave_compensation_pct > scores["moderate"]["pd"].heave_compensation_pct
    snr = [f for f in findings if "SNR" in f.claim]
    assert [f.holds for f in snr] == [False, True]  # 1810 dB cannot hold; 1.81 dB does


def test_findings_command(capsys):
    from eval.cli import main as cli

    assert cli(["findings", "--duration", "100", "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {"claim", "holds", "evidence"} <= set(rows[0]) and len(rows) == 9
