"""The leaderboard's store, ranking, policies and reproducibility (issue #5)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import baselines
from eval import report
from eval.db import RUN_COLUMNS, DatabaseError, open_db
from baselines.base import episode_loop_inputs
from eval.harness import run as harness_run
from eval.metrics import offset_metrics
from eval.policies import check_policy_spaces, resolve_policy
from eval.runners import run_learned
from eval.scenarios import get_scenario
from eval.suite import prepare, run_one, run_suite
from ahc_env.envs.core import N_MEASUREMENTS

ROOT = Path(__file__).resolve().parents[1]
METRICS = ("rms_uncompensated_m", "rms_compensated_m", "heave_compensation_pct", "rms_command",
           "saturation_fraction", "peak_payload_m", "overshoot_m", "settling_time_s")

POLICY_MODULE = textwrap.dedent('''
    import time
    import numpy as np
    from gymnasium import spaces

    class Zero:
        """Holds the swash at rest."""
        name = "zero"
        knowledge = "causal"
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(1, dtype=np.float32), state

    class Batched(Zero):
        name = "zero-batched"
        supports_batch = True
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            obs = np.asarray(observation)
            return -0.2 * obs[:, 7:8], state

    class Slow(Zero):
        name = "slow"
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            time.sleep(0.002)
            return np.zeros(1, dtype=np.float32), state

    class Wrong(Zero):
        name = "wrong"
        observation_space = spaces.Box(-1.0, 1.0, (5,), dtype=np.float32)

    class Psychic(Zero):
        knowledge = "psychic"

    def zero(): return Zero()
    def batched(): return Batched()
    def slow(): return Slow()
    def wrong(): return Wrong()
    def psychic(): return Psychic()
    def pd(): 
        import baselines
        return baselines.make("pd")
''')


@pytest.fixture(scope="session")
def policy_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("policies")
    (d / "ahc_test_policies.py").write_text(POLICY_MODULE)
    return d


@pytest.fixture()
def user_policies(policy_dir, monkeypatch):
    monkeypatch.syspath_prepend(str(policy_dir))
    return "ahc_test_policies"


@pytest.fixture(scope="session")
def tiny_agent(tmp_path_factory) -> Path:
    """A PPO trained for 64 steps, saved with a card as ahc_env/agent_card.py describes."""
    from stable_baselines3 import PPO

    from ahc_env.envs.sb3 import make_sb3_vec_env

    d = tmp_path_factory.mktemp("agent")
    env = make_sb3_vec_env(1, seed=0, episode_s=2.0, record_s=100.0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16, 16]})
    model.learn(64)
    model.save(d / "tiny.zip")
    (d / "tiny.json").write_text(json.dumps({
        "algo": "ppo", "env_id": "AHC-v0", "name": "tiny", "knowledge": "causal",
        "env_kwargs": {"control_dt": 0.05, "preview_steps": 0}, "obs_normalization": None}))
    return d / "tiny.zip"


def _row(i: int = 0, **over) -> dict:
    row = {"suite_id": "t", "policy": f"p{i % 3}", "policy_spec": f"p{i % 3}", "knowledge": "causal",
           "preview_s": 0.0, "control_dt": 0.05, "agent_sha256": None, "scenario": "moderate",
           "scenario_version": 1, "scenario_overrides": {}, "seed": i, "duration_s": 60.0,
           "package_version": "0", "rms_uncompensated_m": 1.0, "rms_compensated_m": 0.1,
           "heave_compensation_pct": 90.0, "rms_command": 0.1, "saturation_fraction": 0.0,
           "peak_payload_m": 0.3, "overshoot_m": None, "settling_time_s": None, "sim_wall_s": 0.1}
    row.update(over)
    return row


# --------------------------------------------------------------------------- database


def test_rows_round_trip_and_latest_wins(tmp_path):
    with open_db(tmp_path / "a.db") as db:
        db.insert_run(_row(0, heave_compensation_pct=80.0), (np.arange(4.0), np.ones(4)))
        rid = db.insert_run(_row(0, heave_compensation_pct=85.0))
        db.insert_run(_row(1))
        assert db.count() == 3
        latest = db.rows()
        assert [r["heave_compensation_pct"] for r in latest if r["policy"] == "p0"] == [85.0]
        assert len(db.rows(latest=False)) == 3
        assert latest[0]["scenario_overrides"] == {}
        omega, s = db.psd(latest[0]["id"] - 1)
        assert np.array_equal(omega, np.arange(4.0)) and np.array_equal(s, np.ones(4))
        assert db.psd(rid) is None
    con = sqlite3.connect(tmp_path / "a.db")
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert dict(con.execute("SELECT key, value FROM meta"))["schema_version"] == "1"


def test_a_failure_inside_the_transaction_leaves_no_row(tmp_path):
    with open_db(tmp_path / "a.db") as db:
        db.insert_run(_row(0))
        with pytest.raises(RuntimeError):
            with db.transaction() as con:
                con.execute("INSERT INTO runs (created_utc, " + ", ".join(c for c in RUN_COLUMNS if c != "created_utc")
                            + ") SELECT created_utc, " + ", ".join(c for c in RUN_COLUMNS if c != "created_utc")
                            + " FROM runs")
                raise RuntimeError("killed between the insert and the commit")
        with pytest.raises(DatabaseError, match="CHECK constraint"):
            db.insert_run(_row(1, knowledge="psychic"))
        with pytest.raises(ValueError, match="lacks columns"):
            db.insert_run({"policy": "x"})
        assert db.count() == 1


WRITER = textwrap.dedent('''
    import sys
    sys.path.insert(0, {root!r})
    from eval.db import open_db
    path, tag, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    db = open_db(path)
    for i in range(n):
        db.insert_run({{"suite_id": tag, "policy": tag, "policy_spec": tag, "knowledge": "causal",
            "preview_s": 0.0, "control_dt": 0.05, "agent_sha256": None, "scenario": "moderate",
            "scenario_version": 1, "scenario_overrides": {{}}, "seed": i, "duration_s": 60.0,
            "package_version": "0", "rms_uncompensated_m": 1.0, "rms_compensated_m": 0.1,
            "heave_compensation_pct": float(i), "rms_command": 0.1, "saturation_fraction": 0.0,
            "peak_payload_m": 0.3, "overshoot_m": None, "settling_time_s": None, "sim_wall_s": 0.0}})
        if tag == "kill" and i == n - 1:
            with db.transaction() as con:
                con.execute("DELETE FROM runs")
                import os, signal
                os.kill(os.getpid(), signal.SIGKILL)
    print("done")
''')


def test_two_processes_writing_one_database_lose_no_row(tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(WRITER.format(root=str(ROOT)))
    path = tmp_path / "shared.db"  # both create it at once
    procs = [subprocess.Popen([sys.executable, str(script), str(path), tag, "200"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for tag in ("a", "b")]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    with open_db(path) as db:
        rows = db.rows(latest=False)
    assert len(rows) == 400
    for tag in ("a", "b"):
        assert sorted(r["seed"] for r in rows if r["policy"] == tag) == list(range(200))


def test_a_process_killed_inside_a_transaction_leaves_whole_rows(tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(WRITER.format(root=str(ROOT)))
    path = tmp_path / "k.db"
    p = subprocess.run([sys.executable, str(script), str(path), "kill", "5"], capture_output=True, timeout=120)
    assert p.returncode == -signal.SIGKILL
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
    with open_db(path) as db:  # the uncommitted DELETE was rolled back
        assert sorted(r["seed"] for r in db.rows(latest=False)) == [0, 1, 2, 3, 4]


def test_a_suite_killed_midway_leaves_only_whole_rows(tmp_path, policy_dir):
    path = tmp_path / "mid.db"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(policy_dir)])}
    cmd = [sys.executable, "-m", "eval.cli", "suite", "--db", str(path), "--out", str(tmp_path / "out"),
           "--policies", "pd,lqi,ahc_test_policies:slow", "--scenarios", "slight,moderate", "--duration", "60",
           "--quiet", "--no-plots"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    import time

    deadline = time.monotonic() + 90
    n = 0
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            with open_db(path, create=False) as db:
                n = db.count()
        except DatabaseError:
            n = 0
        if n >= 4:  # pd and lqi done, the slow policy running
            break
        time.sleep(0.05)
    proc.kill()
    proc.communicate(timeout=30)
    assert n >= 4, "the suite did not get far enough to be killed midway"
    with open_db(path, create=False) as db:
        rows = db.rows(latest=False)
    expected = {(p, s) for p in ("pd", "lqi") for s in ("slight", "moderate")}
    assert {(r["policy"], r["scenario"]) for r in rows} == expected
    for r in rows:
        assert all(r[c] is not None for c in METRICS[:6])


def test_corrupt_or_foreign_files_are_named(tmp_path):
    text = tmp_path / "notes.db"
    text.write_text("hello, not a database\n" * 10)
    with pytest.raises(DatabaseError, match="not an ahc-eval database"):
        open_db(text)
    assert text.read_text().startswith("hello")  # untouched
    foreign = tmp_path / "foreign.db"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE customers (id INTEGER)")
    con.commit()
    con.close()
    with pytest.raises(DatabaseError, match=r"not an ahc-eval one \(tables: customers\)"):
        open_db(foreign)
    broken = tmp_path / "broken.db"
    with open_db(broken) as db:
        db.insert_run(_row(0))
    data = bytearray(broken.read_bytes())
    data[100:4096] = b"\xff" * (4096 - 100)
    broken.write_bytes(bytes(data))
    for p in tmp_path.glob("broken.db-*"):
        p.unlink()
    with pytest.raises(DatabaseError, match="corrupt|malformed|not an ahc-eval"):
        with open_db(broken) as db:
            db.rows()
    newer = tmp_path / "newer.db"
    open_db(newer).close()
    con = sqlite3.connect(newer)
    con.execute("PRAGMA user_version = 99")
    con.close()
    with pytest.raises(DatabaseError, match="newer"):
        open_db(newer)
    with pytest.raises(DatabaseError, match="no database"):
        open_db(tmp_path / "missing.db", create=False)
    with pytest.raises(DatabaseError, match="directory"):
        open_db(tmp_path / "nodir" / "x.db")


# --------------------------------------------------------------------------- metrics and ranking


def test_offset_metrics_of_a_known_step_response():
    dt = 0.01
    t = np.arange(0, 200, dt)
    sp = np.where((t >= 50) & (t < 120), 1.0, 0.0)
    payload = sp.copy()
    on = (t >= 50) & (t < 120)
    x = t[on] - 50.0
    payload[on] = np.where(x < 0.5, 2.0 * x, 1.0 + 0.2 * np.exp(-x / 2.0) * np.cos(3.0 * x))  # rise, then ringing
    overshoot, settle = offset_metrics(t, payload, sp)
    ring = payload[on] - 1.0
    assert overshoot == pytest.approx(float(np.max(ring)))
    outside = np.flatnonzero(np.abs(ring) > 0.05)
    assert settle == pytest.approx((outside[-1] + 1) * dt)
    assert offset_metrics(t, payload, np.zeros_like(t)) == (None, None)
    wobble = sp + 0.1 * np.sin(t)  # never within 5 % of the step: not settled
    assert offset_metrics(t, wobble, sp)[1] is None


def _rank_rows(policy, knowledge, pct, scenarios=None, **extra):
    from eval.scenarios import SCENARIOS

    fields = {"policy": policy, "knowledge": knowledge, "duration_s": 1000.0, "heave_compensation_pct": pct, **extra}
    return [_row(0, scenario=s, **fields) for s in (scenarios or SCENARIOS)]


def test_ranking_is_within_class_with_the_gap_to_the_oracle():
    from eval.scenarios import SCENARIOS

    rows = (_rank_rows("a", "causal", 90.0) + _rank_rows("b", "causal", 95.0) + _rank_rows("m", "preview", 93.0)
            + _rank_rows("o", "oracle", 99.0) + _rank_rows("partial", "causal", 99.5, ["slight"])
            + _rank_rows("a", "causal", 10.0, scenario_overrides={"hs": 2.0})
            + _rank_rows("a", "causal", 10.0, ["moderate"], duration_s=60.0)
            + _rank_rows("w", "causal", 80.0, [s for s in SCENARIOS if s != "slight"])
            + _rank_rows("w", "causal", -200.0, ["slight"]) + _rank_rows("mpc", "preview", 92.0, preview_s=1.0))
    ranked = report.ranking(rows)
    n = len(SCENARIOS)
    got = [(r["policy"], r["knowledge"], r["rank"]) for r in ranked]
    assert got == [("b", "causal", 1), ("a", "causal", 2), ("w", "causal", 3), ("partial", "causal", None),
                   ("m", "preview", 1), ("mpc", "preview", 2), ("o", "oracle", 1)]
    by = {r["policy"]: r for r in ranked}
    assert by["a"]["composite_pct"] == pytest.approx(90.0)  # the override and the short run do not count
    assert by["b"]["gap_to_oracle_pp"] == pytest.approx(4.0)
    # A scenario worse than doing nothing counts 0 in the composite, its raw value in the mean.
    assert by["w"]["composite_pct"] == pytest.approx(80.0 * (n - 1) / n)
    assert by["w"]["mean_pct"] == pytest.approx((80.0 * (n - 1) - 200.0) / n)
    assert (by["w"]["worst_scenario"], by["w"]["worst_pct"]) == ("slight", -200.0)
    assert by["partial"]["gap_to_oracle_pp"] is None and by["partial"]["scenarios"] == f"1/{n}"
    assert "b (95.00%) beats the best preview policy m" in report.headline(ranked)
    assert "Physical limit (oracle): 99.00%." in report.headline(ranked, rows)
    assert "Learned policies" not in report.headline(ranked, rows)  # no causal classical controller to set them against


# --------------------------------------------------------------------------- policies


def test_policy_resolution(user_policies, tiny_agent):
    pd = resolve_policy("PD")
    assert (pd.name, pd.kind, pd.knowledge, pd.control_dt) == ("pd", "controller", "causal", 0.001)
    assert resolve_policy("oracle").knowledge == "oracle"
    zero = resolve_policy(f"{user_policies}:zero")
    assert (zero.name, zero.kind, zero.knowledge, zero.batched) == ("zero", "callable", "causal", False)
    assert zero.sha256 and len(zero.sha256) == 64
    assert resolve_policy(f"{user_policies}:pd").kind == "controller"
    agent = resolve_policy(f"ppo:{tiny_agent}")
    assert (agent.name, agent.kind, agent.knowledge, agent.batched) == ("tiny", "agent", "causal", True)
    assert agent.sha256 == resolve_policy(str(tiny_agent)).sha256
    with pytest.raises(ValueError, match="valid names: pd, lqi, mpc.*module:callable"):
        resolve_policy("pid")
    with pytest.raises(ValueError, match="no such agent file"):
        resolve_policy("sac:/nowhere/agent.zip")
    with pytest.raises(ValueError, match="cannot import module"):
        resolve_policy("no_such_module_xyz:make")
    with pytest.raises(ValueError, match="has no attribute"):
        resolve_policy(f"{user_policies}:nothing")
    with pytest.raises(ValueError, match="knowledge 'psychic'.*causal, preview, oracle"):
        resolve_policy(f"{user_policies}:psychic")


def test_space_mismatch_says_what_differs(user_policies, tiny_agent, tmp_path):
    wrong = resolve_policy(f"{user_policies}:wrong")
    with pytest.raises(ValueError, match=rf"observation shape \(5,\) \(policy\) vs \({N_MEASUREMENTS},\) \(env\)"):
        check_policy_spaces(wrong, get_scenario("moderate"))
    # The same network with a card claiming a 4-sample preview.
    zip_path = tmp_path / "claims.zip"
    zip_path.write_bytes(tiny_agent.read_bytes())
    card = json.loads(tiny_agent.with_suffix(".json").read_text())
    card["env_kwargs"]["preview_steps"] = 4
    card["knowledge"] = "preview"
    zip_path.with_suffix(".json").write_text(json.dumps(card))
    claims = resolve_policy(str(zip_path))
    assert claims.knowledge == "preview" and claims.preview_s == 2.0
    with pytest.raises(ValueError, match=rf"observation shape \({N_MEASUREMENTS},\) \(agent\) vs \({N_MEASUREMENTS + 4},\) \(env\).*preview"):
        run_one(claims, get_scenario("moderate"), 0, 10.0)


# --------------------------------------------------------------------------- reproducibility


def _numpy_heave_compensation(t, z_winch, rope, setpoint, window):
    """Heave compensation (%) straight from SPEC section 3, in numpy: not :mod:`ahc_env.metrics`."""
    keep = (t >= window[0] - 1e-9) & (t < window[1] - 1e-9)
    z = z_winch[keep]
    e = z + rope[keep] - setpoint[keep]
    return 100.0 * (1.0 - np.sqrt(np.mean(e ** 2)) / np.sqrt(np.mean(z ** 2))), np.sqrt(np.mean(z ** 2))


@pytest.mark.parametrize("name", ["disturbance", "noise-high", "offset-90"])
def test_a_leaderboard_row_matches_an_independent_computation(name, tmp_path):
    """The stored row of the suite against the controller run on loop inputs built another way
    (:func:`baselines.base.episode_loop_inputs`, not the suite's reference cache) and scored in numpy."""
    sc = get_scenario(name)
    with open_db(tmp_path / "r.db") as db:
        run_suite(["pd"], [name], 1, 60.0, db=db, keep_plot=False)
        (row,) = db.rows()
    config = sc.config(60.0)
    inputs = episode_loop_inputs(sc.episode(1, 60.0, config), config.sim_dt, config.episode_s)
    h = baselines.make("pd").run(inputs)
    hc, rms_z = _numpy_heave_compensation(h.t_s, h.z_winch, h.rope, inputs.setpoint, (60.0, 120.0))
    assert row["heave_compensation_pct"] == pytest.approx(hc, rel=1e-12, abs=1e-10)
    assert row["rms_uncompensated_m"] == pytest.approx(rms_z, rel=1e-12)
    # PD compensates most of the sea, except under the high encoder noise, which it amplifies.
    assert (hc < 50.0) if name == "noise-high" else (50.0 < hc < 100.0)
    # The harness convenience is the same path: the same numbers to the last digit.
    assert harness_run(baselines.make("pd"), sc, 1, 60.0).score.heave_compensation_pct == row["heave_compensation_pct"]


def test_same_policy_scenario_seed_give_the_same_metrics(tiny_agent, user_policies):
    sc = get_scenario("noise-low")
    for spec in ("mpc", str(tiny_agent), f"{user_policies}:zero"):
        a, b = (run_one(spec, sc, 2, 30.0).metrics for _ in range(2))
        assert a == b, spec


def test_an_agents_score_does_not_depend_on_its_batch(tiny_agent, user_policies):
    agent = resolve_policy(str(tiny_agent))
    both = prepare([get_scenario("slight"), get_scenario("offset-135")], 0, 30.0)
    alone = prepare([get_scenario("offset-135")], 0, 30.0)
    assert run_learned(agent, both)[1].metrics == run_learned(agent, alone)[0].metrics
    batched = resolve_policy(f"{user_policies}:batched")
    r = run_learned(batched, both)
    assert len(r) == 2 and r[0].metrics["heave_compensation_pct"] != r[1].metrics["heave_compensation_pct"]


def test_run_suite_writes_one_row_per_run(tmp_path, user_policies):
    with open_db(tmp_path / "s.db") as db:
        suite = run_suite(["pd", f"{user_policies}:zero"], ["slight", "payload-2000"], 0, 30.0, db=db)
        rows = db.rows()
    assert len(suite.records) == 4 and len(rows) == 4
    assert {(r["policy"], r["scenario"]) for r in rows} == {(p, s) for p in ("pd", "zero")
                                                           for s in ("slight", "payload-2000")}
    assert all(r["suite_id"] == suite.suite_id for r in rows)
    zero = [r for r in rows if r["policy"] == "zero"]
    assert all(abs(r["heave_compensation_pct"]) < 1e-9 for r in zero)  # a still rope compensates nothing
    one, two = (run_suite(["oracle", "lqi"], ["slight"], 0, 20.0, jobs=j) for j in (1, 2))  # the oracle forked
    assert [(r.policy.name, r.metrics) for r in one.records] == [(r.policy.name, r.metrics) for r in two.records]
    with pytest.raises(ValueError, match="given twice"):
        run_suite(["pd", "PD"], ["slight"], 0, 10.0)
