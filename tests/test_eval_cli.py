"""``ahc-eval``'s main job, ``leaderboard``, ``run --db`` and ``list`` (issue #5)."""

from __future__ import annotations

import csv
import io
import json
import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from eval.cli import main
from eval.suite import SUITE

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = {"policy", "scenario", "seed", "heave_compensation_pct"}


@pytest.fixture(scope="module")
def suite_db(tmp_path_factory):
    """A small main-job run: three policies, four scenarios, 660 s scored (the offset step in)."""
    d = tmp_path_factory.mktemp("suite")
    db, out = d / "r.db", d / "out"
    argv = ["--db", str(db), "--out", str(out), "--policies", "pd,mpc,oracle",
            "--scenarios", "slight,moderate,noise-high,offset-135", "--duration", "560", "--quiet"]
    return db, out, argv


def test_the_main_job_stores_prints_and_reports(suite_db, capsys):
    db, out, argv = suite_db
    assert main(argv) == 0
    text = capsys.readouterr().out
    for needle in ("Leaderboard", "Table 4: slight", "Table 5: moderate", "Offset tracking", "12 runs stored"):
        assert needle in text
    assert "Physical limit (oracle)" in text
    report = (out / "report.md").read_text()
    assert report.startswith("# ahc-eval report") and "| rank | policy | knowledge" in report
    pngs = {p.name for p in out.glob("*.png")}
    assert {"fig10_time_series.png", "fig12_psd_moderate.png", "fig13_offsets.png", "fig17_psd_noise_high.png",
            "leaderboard.png"} <= pngs
    assert "fig11_swash_rough.png" not in pngs  # no rough sea in this suite
    for name in pngs:
        assert f"]({name})" in report
    con = sqlite3.connect(db)
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 12
    offset = con.execute("SELECT overshoot_m, settling_time_s FROM runs WHERE policy = 'mpc' "
                         "AND scenario = 'offset-135'").fetchone()
    assert offset[0] is not None and offset[0] >= 0.0


def test_leaderboard_formats(suite_db, capsys):
    db, _, argv = suite_db
    if not db.exists():
        assert main(argv) == 0
    capsys.readouterr()
    assert main(["leaderboard", "--db", str(db), "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert isinstance(rows, list) and len(rows) == 12
    assert all(REQUIRED <= set(r) for r in rows)
    assert {r["knowledge"] for r in rows} == {"causal", "preview", "oracle"}

    assert main(["leaderboard", "--db", str(db), "--format", "csv"]) == 0
    table = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert len(table) == 12 and REQUIRED <= set(table[0])

    assert main(["leaderboard", "--db", str(db), "--format", "markdown"]) == 0
    md = capsys.readouterr().out
    assert md.startswith("| rank | policy | knowledge") and md.count("\n") == 2 + 3

    assert main(["leaderboard", "--db", str(db), "--format", "json", "--view", "ranking"]) == 0
    ranked = json.loads(capsys.readouterr().out)
    assert [r["policy"] for r in ranked if r["knowledge"] == "oracle"] == ["oracle"]
    assert all(r["scenarios"] == f"4/{len(SUITE)}" and r["rank"] is None for r in ranked)  # a partial suite is not ranked

    assert main(["leaderboard", "--db", str(db)]) == 0
    assert "Leaderboard" in capsys.readouterr().out
    assert main(["leaderboard", "--db", str(db), "--format", "json", "--policy", "pd", "--scenario", "slight"]) == 0
    assert [(r["policy"], r["scenario"]) for r in json.loads(capsys.readouterr().out)] == [("pd", "slight")]


def test_run_stores_a_row_and_takes_user_policies(tmp_path, capsys, monkeypatch):
    (tmp_path / "my_policy.py").write_text(textwrap.dedent('''
        import numpy as np
        class Hold:
            knowledge = "causal"
            def predict(self, observation, state=None, episode_start=None, deterministic=True):
                return np.array([-0.1 * observation[7]], dtype=np.float32), state
        def make():
            return Hold()
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    db = tmp_path / "run.db"
    assert main(["run", "--policy", "my_policy:make", "--scenario", "moderate", "--duration", "20",
                 "--db", str(db), "--format", "json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["policy"] == "my_policy:make" and row["knowledge"] == "causal"
    assert main(["run", "--policy", "lqi", "--scenario", "moderate", "--payload-mass", "1500", "--duration", "20",
                 "--db", str(db), "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenario"] == "moderate+custom"
    assert main(["leaderboard", "--db", str(db), "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 2
    assert rows[1]["scenario_overrides"] == {"payload_mass": 1500.0}
    assert main(["run", "--policy", "pid", "--scenario", "moderate", "--duration", "20"]) == 2
    assert "valid names: pd, lqi" in capsys.readouterr().err
    assert main(["list"]) == 0
    listing = capsys.readouterr().out
    assert "offset-135" in listing and "oracle" in listing and "module:callable" in listing


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "eval.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=180)


def test_a_corrupt_or_foreign_database_is_a_clear_error(tmp_path, capsys):
    junk = tmp_path / "junk.db"
    junk.write_text("name,score\nalice,3\n")
    p = _cli("leaderboard", "--db", str(junk))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "not an ahc-eval database" in p.stderr
    foreign = tmp_path / "other.sqlite"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    for argv in (["leaderboard", "--db", str(foreign)],
                 ["--db", str(foreign), "--policies", "pd", "--scenarios", "slight", "--duration", "5"],
                 ["run", "--policy", "pd", "--scenario", "slight", "--duration", "5", "--db", str(foreign)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "not an ahc-eval one (tables: t)" in err and "Traceback" not in err
    assert main(["leaderboard", "--db", str(tmp_path / "none.db")]) == 2
    assert "no database" in capsys.readouterr().err


def test_two_cli_processes_writing_one_database(tmp_path):
    db = tmp_path / "both.db"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-m", "eval.cli", "suite", "--db", str(db), "--out",
                               str(tmp_path / f"out{i}"), "--policies", pols, "--scenarios", "slight,moderate",
                               "--duration", "20", "--quiet", "--no-plots"], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i, pols in enumerate(("pd,lqi,smc", "mpc,mpc-causal,smc-fd"))]
    for p in procs:
        _, err = p.communicate(timeout=180)
        assert p.returncode == 0, err
    con = sqlite3.connect(db)
    got = set(con.execute("SELECT policy, scenario FROM runs"))
    assert got == {(p, s) for p in ("pd", "lqi", "smc", "mpc", "mpc-causal", "smc-fd") for s in ("slight", "moderate")}


def test_evaluation_imports_no_training_code_and_no_torch():
    """eval is the top layer: it reaches the agents through ahc_env.agent_card, and the CLI's
    start-up (``ahc-eval list``, a baseline-only suite) loads neither train nor torch/SB3."""
    code = textwrap.dedent("""
        import sys
        import eval.cli, eval.suite, eval.runners, eval.policies, eval.reproduce, eval.findings, eval.harness
        from eval.policies import shipped_agent_names
        assert shipped_agent_names() == ["ppo"], shipped_agent_names()
        bad = sorted(m for m in sys.modules if m.split(".")[0] in ("train", "torch", "stable_baselines3"))
        print(bad)
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]"


def test_each_layer_imports_only_the_layers_below_it():
    """ahc_env (the env and its physics) imports none of baselines, eval, train; baselines none of
    eval, train; eval not train. Every module of each package is imported in a fresh process
    (Capytaine's optional ``hydro`` package aside) and the packages it pulled in are listed."""
    code = textwrap.dedent("""
        import importlib, pkgutil, sys
        layer, forbidden = sys.argv[1], sys.argv[2].split(",")
        package = importlib.import_module(layer)
        for info in pkgutil.walk_packages(package.__path__, layer + "."):
            if ".hydro" not in info.name and not info.name.endswith("__main__"):
                importlib.import_module(info.name)
        print(sorted({m.split(".")[0] for m in sys.modules} & set(forbidden)))
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for layer, forbidden in (("ahc_env", "baselines,eval,train"), ("baselines", "eval,train"), ("eval", "train")):
        proc = subprocess.run([sys.executable, "-c", code, layer, forbidden], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert proc.stdout.strip() == "[]", (layer, proc.stdout)
