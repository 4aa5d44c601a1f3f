"""Ray as the executor, for real on a local instance with 2 CPUs: the same rows as the local
executor bit for bit, a driver killed with SIGKILL keeps whole rows only and ``--resume``
completes exactly the rest, bad input is refused in one line with nothing written."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from eval.cli import main
from eval.db import METRIC_COLUMNS, open_db
from eval.executors import run_key, run_suite_seeds, stored_keys
from eval.ray_support import ray_init

ray = pytest.importorskip("ray", reason="the ray extra is part of the test extra; CI installs it")

ROOT = Path(__file__).resolve().parents[1]
#: Fields that say when and how fast a row was computed, not what it is.
TIMING = {"sim_wall_s", "suite_id", "created_utc", "id"}


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance with 2 CPUs for this module; shut down (no processes left) after it."""
    r = ray_init(None, num_cpus=2)
    yield r
    r.shutdown()
    assert not r.is_initialized()


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_ray_rows_are_the_local_rows_bit_for_bit(local_ray, tmp_path):
    specs, scenarios, seeds = ["pd", "mpc", "ppo"], ["slight", "rough"], [0, 3]
    with open_db(tmp_path / "local.db") as db:
        local = run_suite_seeds(specs, scenarios, seeds, 10.0, db=db, jobs=2)
        local_db = db.rows()
    with open_db(tmp_path / "ray.db") as db:
        remote = run_suite_seeds(specs, scenarios, seeds, 10.0, db=db, executor="ray")
        ray_db = db.rows()
        psd = [db.psd(r["id"]) for r in ray_db]
    assert len(local.records) == len(remote.records) == 12
    assert _strip(local.rows()) == _strip(remote.rows())
    key = lambda r: run_key(r)  # noqa: E731 - the store's order is arrival order
    assert _strip(sorted(local_db, key=key)) == _strip(sorted(ray_db, key=key))
    assert all(p is not None and len(p[0]) == len(p[1]) > 10 for p in psd)
    for a, b in zip(local.records, remote.records):  # the plot data (figures) came back too
        assert (a.plot.psd == b.plot.psd).all() and (a.plot.payload == b.plot.payload).all()
    assert len({r["seed"] for r in ray_db}) == 2 and {r["policy"] for r in ray_db} == set(specs)
    # locally as on Ray, a multi-seed run keeps no seed's signals once it is scored (memory)
    assert all(r.prepared.inputs is None and r.prepared.episode is None for r in local.records + remote.records)


def _poll_count(db_path: Path) -> int:
    try:
        con = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def test_sigkilled_driver_keeps_whole_rows_and_resume_completes_the_rest(local_ray, tmp_path):
    """The driver runs from a clean cwd and joins this module's instance by its address."""
    address = local_ray.get_runtime_context().gcs_address
    db_path = tmp_path / "killed.db"
    suite = ["--policies", "pd,mpc", "--scenarios", "slight,moderate,rough", "--seeds", "0-3", "--duration", "20",
             "--quiet", "--no-plots", "--db", str(db_path), "--out", str(tmp_path / "out")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    clean = tmp_path / "elsewhere"
    clean.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "eval.cli", *suite, "--executor", "ray", "--ray-address", address],
                            cwd=clean, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    # The loop ends as soon as two rows are stored; the deadline only bounds a machine under load
    # (60 s ran out once with two trainings beside the suite on 2 cores).
    deadline = time.monotonic() + 300
    while _poll_count(db_path) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, f"the driver ended before it was killed: {proc.stderr.read().decode()[-2000:]}"
    assert _poll_count(db_path) >= 2, "the driver stored fewer than 2 rows in 300 s; nothing to test the kill on"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    proc.stderr.close()
    with open_db(db_path) as db:
        kept = db.rows(latest=False)
        psd = [db.psd(r["id"]) for r in kept]
    assert 2 <= len(kept) < 24, len(kept)
    for r, p in zip(kept, psd):  # whole rows only: every metric and the PSD of each stored run
        assert all(r[c] is not None for c in METRIC_COLUMNS if c not in ("overshoot_m", "settling_time_s"))
        assert p is not None and len(p[0]) == len(p[1]) > 10

    # The rerun (here with the local executor: resume works across executors) runs only the rest.
    assert main([*suite, "--resume", "--jobs", "1"]) == 0
    with open_db(db_path) as db:
        after = db.rows(latest=False)
    assert len(after) == 24
    assert sorted(map(run_key, after)) == sorted(set(map(run_key, after)))  # nothing ran twice
    assert _strip(after[:len(kept)]) == _strip(kept)  # the kept rows are untouched

    with open_db(tmp_path / "whole.db") as db:  # an uninterrupted run, through Ray
        run_suite_seeds(["pd", "mpc"], ["slight", "moderate", "rough"], range(4), 20.0, db=db, executor="ray",
                        keep_plot=False)
        whole = db.rows(latest=False)
        assert stored_keys(db) == set(map(run_key, after))
    key = lambda r: run_key(r)  # noqa: E731
    assert _strip(sorted(after, key=key)) == _strip(sorted(whole, key=key))

    # Resuming a complete store runs nothing and writes nothing.
    assert main([*suite, "--resume"]) == 0
    with open_db(db_path) as db:
        assert db.count() == 24


@pytest.mark.parametrize("bad, says", [
    (["--seeds", "0-x"], "--seeds"), (["--seeds", "5-2"], "--seeds"), (["--seeds", "1,1"], "twice"),
    (["--executor", "ray", "--ray-address", "127.0.0.1:9"], "nothing answers"),
    (["--executor", "ray", "--ray-address", "ray://127.0.0.1"], "--ray-address"),
    (["--ray-address", "auto"], "--executor ray"),
])
def test_bad_seeds_or_address_one_line_exit_2_nothing_written(tmp_path, capsys, bad, says):
    db, out = tmp_path / "x.db", tmp_path / "out"
    code = main(["--policies", "pd", "--scenarios", "slight", "--duration", "5", "--quiet", "--db", str(db),
                 "--out", str(out), *bad])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and says in err and err.startswith("ahc-eval: error:")
    assert not db.exists() and not out.exists()


def test_missing_ray_names_the_extra(tmp_path):
    """With Ray hidden from the import system, --executor ray says which extra to install."""
    code = ("import sys; sys.modules['ray'] = None\n"  # what find_spec and import see without Ray
            "from eval.cli import main\n"
            f"sys.exit(main(['--policies', 'pd', '--scenarios', 'slight', '--duration', '5', '--quiet', "
            f"'--db', {str(tmp_path / 'x.db')!r}, '--executor', 'ray']))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.strip() == 'ahc-eval: error: --executor ray needs Ray, an optional extra: pip install -e ".[ray]"'
    assert not (tmp_path / "x.db").exists()


def test_seed_statistics_reach_the_leaderboard_json(tmp_path, capsys):
    """Three seeds through the local executor: the ranking's JSON carries the IQM and its interval."""
    db = tmp_path / "s.db"
    assert main(["--policies", "pd,lqi", "--scenarios", "slight,moderate", "--seeds", "0-2", "--duration", "10",
                 "--quiet", "--no-plots", "--db", str(db), "--out", str(tmp_path / "out")]) == 0
    capsys.readouterr()
    assert main(["leaderboard", "--db", str(db), "--view", "ranking", "--format", "json"]) == 0
    ranked = {r["policy"]: r for r in json.loads(capsys.readouterr().out)}
    for r in ranked.values():
        assert r["seeds"] == 3
        assert r["ci95_low_pct"] <= r["iqm_pct"] <= r["ci95_high_pct"]
        assert r["ci95_low_pct"] < r["ci95_high_pct"]
    with open_db(db) as d:
        assert {x["seed"] for x in d.rows()} == {0, 1, 2}
