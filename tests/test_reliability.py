"""Regression tests of the reliability issue: every heading works, every bad input gets one
ValueError line naming it, read-only stores open read-only, agent zips run no stored code."""

from __future__ import annotations

import base64
import json
import os
import sqlite3
import tracemalloc
import zipfile
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest

import ahc_env  # noqa: F401  (registers AHC-v0)
from ahc_env.envs.ahc_env import AHCEnv, check_action
from ahc_env.envs.config import MEMORY_CAP_BYTES, AHCConfig, estimated_bytes
from ahc_env.envs.core import N_MEASUREMENTS
from ahc_env.vessel import kcs_rao
from ahc_env.vessel.rao import RaoTable

# --------------------------------------------------------------------------- headings


def test_rao_is_periodic_continuous_and_exact_at_table_headings():
    table = kcs_rao()
    sweep = [table.at_heading(h) for h in range(0, 361)]
    # 360 = 0, and headings past the circle wrap
    for dof in ("heave", "roll", "pitch"):
        assert np.array_equal(sweep[360][dof], sweep[0][dof])
        assert np.array_equal(table.at_heading(-10.0)[dof], table.at_heading(350.0)[dof])
        assert np.array_equal(table.at_heading(710.0)[dof], table.at_heading(350.0)[dof])
    # at its own headings the table itself, exactly; above 180 deg its mirror (roll negated)
    for i, h in enumerate(table.heading_deg):
        at, mirror = table.at_heading(h), table.at_heading(360.0 - h)
        assert np.array_equal(at["heave"], table.heave[i]) and np.array_equal(at["roll"], table.roll[i])
        assert np.array_equal(mirror["pitch"], table.pitch[i]) and np.array_equal(mirror["roll"], -table.roll[i])
    # 345-360 deg: linear between the mirror of 15 deg and 0 deg (closed form at 352.5 deg)
    mid = table.at_heading(352.5)
    np.testing.assert_allclose(mid["roll"], 0.5 * (-table.roll[1] + table.roll[0]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(mid["heave"], 0.5 * (table.heave[1] + table.heave[0]), rtol=0, atol=1e-12)
    # continuous round the circle: a 1 deg step moves no more than 1/15 of the largest jump
    # between neighbouring table headings (15 deg apart), across 0/360 too
    for dof in ("heave", "roll", "pitch"):
        values = np.array([s[dof] for s in sweep])
        rows = np.array([table.at_heading(h)[dof] for h in range(0, 361, 15)])
        bound = np.max(np.abs(np.diff(rows, axis=0))) / 15 * (1 + 1e-9)
        assert np.max(np.abs(np.diff(values, axis=0))) <= bound
        np.testing.assert_allclose(table.at_heading(359.999999)[dof], values[0], atol=1e-6 * bound * 15)


def test_env_resets_at_every_heading():
    for h in range(0, 361):
        env = AHCEnv(heading_deg=h, episode_s=0.5, record_s=1.0)
        obs, info = env.reset(seed=h)
        assert np.all(np.isfinite(obs)), h
        env.step(np.zeros(1))
    assert AHCEnv(heading_deg=-30.0).config.heading_deg == 330.0


def test_randomized_headings_round_the_circle_reset():
    env = gym.make("AHC-v0", randomize={"heading_deg": (0.0, 360.0)}, episode_s=0.5, record_s=1.0)
    headings = []
    for seed in range(60):
        obs, _ = env.reset(seed=seed)
        assert np.all(np.isfinite(obs))
        headings.append(env.unwrapped.episode.heading_deg)
    # 345-360 deg (the arc the table does not list) was drawn and worked
    assert any(h > 345.0 for h in headings), headings


def test_a_table_with_a_gap_is_refused_at_construction():
    table = kcs_rao()
    head = RaoTable(table.omega_rad_s, [135.0], table.heave[9:10], table.roll[9:10], table.pitch[9:10])
    assert head.uncovered_arc() == (225.0, 495.0)
    with pytest.raises(ValueError, match="heading_deg"):
        head.at_heading(90.0)
    with pytest.raises(ValueError, match="heading_deg 90.0 reaches headings"):
        AHCConfig.from_kwargs(rao=head, heading_deg=90.0)
    with pytest.raises(ValueError, match=r"randomize\['heading_deg'\]"):
        AHCConfig.from_kwargs(rao=head, heading_deg=135.0, randomize={"heading_deg": (100.0, 200.0)})
    assert AHCConfig.from_kwargs(rao=head, heading_deg=180.0, randomize={"heading_deg": (150.0, 210.0)})


# --------------------------------------------------------------------------- env arguments


@pytest.mark.parametrize("kwargs, match", [
    ({"sim_dt": 1e-9}, r"GiB per env, over the cap"),
    ({"preview_steps": 10**12}, r"preview_steps=1000000000000 .* over the cap"),
    ({"episode_s": 1e7}, r"episode_s=1e\+07.* over the cap"),
    ({"preview_steps": float("nan")}, r"^preview_steps must be an integer"),
    ({"preview_steps": True}, r"^preview_steps must be an integer"),
    ({"no_such_option": 1}, r"unknown argument\(s\) \['no_such_option'\]; allowed: \[.*'sea_state'"),
    ({"winch": [1, 2]}, r"^winch must be None, a WinchParams or a mapping"),
    ({"crane": "tall"}, r"^crane must be None"),
    ({"episode_s": True}, r"^episode_s must be a finite real number"),
    ({"episode_s": 100 + 0j}, r"^episode_s must be a finite real number"),
    ({"command_scale": np.complex128(5)}, r"^command_scale must be a finite real number"),
    ({"heading_deg": "90"}, r"^heading_deg must be a finite real number"),
    ({"heading_deg": float("inf")}, r"^heading_deg must be a finite real number"),
    ({"setpoint_step": (1.0, 2.0, 1j)}, r"^setpoint_step"),
])
def test_bad_env_arguments_raise_one_value_error_naming_them(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        gym.make("AHC-v0", **kwargs)
    assert "\n" not in str(err.value)


def test_rao_path_that_is_not_a_file(tmp_path):
    with pytest.raises(ValueError, match=r"^rao must be .* is a directory, not a file"):
        gym.make("AHC-v0", rao=tmp_path)
    with pytest.raises(ValueError, match=r"^rao must be .* does not exist, not a file"):
        gym.make("AHC-v0", rao=tmp_path / "missing.csv")


def test_memory_estimate_bounds_the_measured_peak():
    AHCEnv(episode_s=1.0).reset(seed=0)  # imports and compiled kernels out of the measurement
    for kwargs in ({"preview_steps": 100, "episode_s": 200.0}, {"sim_dt": 0.001, "episode_s": 200.0},
                   {"record_s": 5000.0}):
        tracemalloc.start()
        env = AHCEnv(**kwargs)
        env.reset(seed=1)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        c = env.config
        assert estimated_bytes(c.episode_s, c.control_dt, c.sim_dt, c.preview_steps, c.record_s) >= peak, kwargs
    # the cap admits the study's longest settings: a 3600 s episode at a 1 ms plant step
    assert estimated_bytes(3600.0, 0.05, 0.001, 20, 10000.0) < MEMORY_CAP_BYTES


@pytest.mark.parametrize("action", [np.array([0.5 + 0.1j]), 0.5j, "0.5", np.array(["0.5"]), [True],
                                    np.array([True]), None, object()])
def test_non_real_actions_are_refused(action):
    env = gym.make("AHC-v0", episode_s=1.0, record_s=2.0).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="^action must be real numbers"):
        env.step(action)
    with pytest.raises(ValueError, match="^action must be real numbers"):
        check_action(action, ((1,),))
    assert check_action([2], ((1,),))[0] == 1.0  # ints are real numbers (clipped)


# --------------------------------------------------------------------------- ahc-train


def _yaml(tmp_path: Path, body: str) -> str:
    path = tmp_path / "bad.yml"
    path.write_text("AHC-v0:\n" + "".join(f"  {line}\n" for line in body.splitlines()))
    return str(path)


@pytest.mark.parametrize("argv, match", [
    (["--eval-freq", "-5"], "--eval-freq must be >= 1"),
    (["--timesteps", "-100"], "--timesteps must be >= 1"),
    (["--timesteps", "0"], "--timesteps must be >= 1"),
    (["--n-envs", "0"], "--n-envs must be >= 1"),
    (["--eval-scored-s", "-5"], "--eval-scored-s must be a finite number"),
    (["--eval-scored-s", "nan"], "--eval-scored-s must be a finite number"),
    (["--eval-seeds", "0"], "--eval-seeds must be >= 1"),
    (["--seed", "-1"], "--seed must be in"),
    (["--timesteps", "ten"], "argument --timesteps: invalid int value"),
    (["--resume", "/nonexistent.zip"], "--resume '/nonexistent.zip' is not a file"),
    (["--name", "a/b"], "--name must be a plain file name"),
    (["--out", str(Path(__file__).resolve().parents[1] / "train" / "agents")], "is the shipped agents' folder"),
    (["CONFIG", "n_envs: two"], r"n_envs must be a whole number >= 1, got 'two'"),
    (["CONFIG", "batch_size: -5"], "batch_size must be a whole number >= 1, got -5"),
    (["CONFIG", "n_timesteps: 0"], "n_timesteps must be a whole number >= 1"),
    (["CONFIG", "gamma: 1.5"], r"gamma must be a real number in \(0, 1\]"),
    (["CONFIG", "learning_rate: lin_x"], "learning_rate must be a number > 0 or 'lin_<initial>'"),
    (["CONFIG", "ent_coef: -1"], "ent_coef must be a real number"),
])
def test_ahc_train_refuses_bad_input_in_one_line_before_any_work(argv, match, tmp_path, capsys, monkeypatch):
    from train import cli

    def no_training(*args, **kwargs):
        raise AssertionError("training started")

    monkeypatch.setattr("train.train.train", no_training)
    if argv[0] == "CONFIG":
        argv = ["--config", _yaml(tmp_path, argv[1])]
    try:
        rc = cli.main(["--algo", "ppo", "--out", str(tmp_path / "out"), *argv])
    except SystemExit as exc:  # argparse's own type errors
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert __import__("re").search(match, err), err
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- read-only store


def _store(path: Path) -> None:
    from eval.db import open_db

    with open_db(path) as db:
        db.insert_run({"suite_id": "t", "policy": "pd", "policy_spec": "pd", "knowledge": "causal",
                       "preview_s": 0.0, "control_dt": 0.05, "agent_sha256": None, "scenario": "moderate",
                       "scenario_version": 1, "scenario_overrides": {}, "seed": 0, "duration_s": 60.0,
                       "package_version": "0", "rms_uncompensated_m": 1.0, "rms_compensated_m": 0.1,
                       "heave_compensation_pct": 90.0, "rms_command": 0.1, "saturation_fraction": 0.0,
                       "peak_payload_m": 0.3, "overshoot_m": None, "settling_time_s": None, "sim_wall_s": 0.1})


@pytest.mark.parametrize("unwritable", ["file", "file and folder"])
def test_read_only_store_is_opened_read_only(tmp_path, monkeypatch, unwritable):
    # Tests run as root, where chmod stops no write: os.access is what open_db asks, so it is
    # patched to report the file (and the folder) unwritable, as a read-only mount would.
    from eval import db as dbmod

    path = tmp_path / "ro.db"
    _store(path)
    denied = {os.fspath(path)} | ({os.fspath(tmp_path)} if unwritable == "file and folder" else set())
    real_access = os.access
    monkeypatch.setattr(dbmod.os, "access",
                        lambda p, mode: False if mode == os.W_OK and os.fspath(p) in denied else real_access(p, mode))
    before = path.read_bytes()
    with dbmod.open_db(path, create=False) as db:
        assert db.count() == 1 and db.rows()[0]["policy"] == "pd"
        with pytest.raises(dbmod.DatabaseError, match="readonly"):
            db.insert_run(dict(db.rows()[0]))
    assert path.read_bytes() == before
    if unwritable == "file and folder":  # immutable: no -wal / -shm could be made, none was tried
        assert sorted(p.name for p in tmp_path.iterdir()) == ["ro.db"]
    with sqlite3.connect(path) as con:
        assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1
    with pytest.raises(dbmod.DatabaseError, match="no database"):
        dbmod.open_db(tmp_path / "none.db", readonly=True)


def test_read_only_open_writes_nothing(tmp_path):
    from eval.db import open_db

    path = tmp_path / "a.db"
    _store(path)
    before = path.read_bytes()
    with open_db(path, readonly=True) as db:
        assert db.count() == 1
    assert path.read_bytes() == before


# --------------------------------------------------------------------------- agent zips


#: Observation length of AHC-v0 with its default interface.
N_OBS = N_MEASUREMENTS


@pytest.fixture(scope="module")
def clean_zip(tmp_path_factory):
    from stable_baselines3 import PPO

    path = tmp_path_factory.mktemp("zips") / "clean.zip"
    model = PPO("MlpPolicy", gym.make("AHC-v0", episode_s=1.0, record_s=2.0), n_steps=16, batch_size=16,
                seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    model.save(path)
    return path


class _Touch:
    """Unpickling this creates ``path``: stands in for any code a zip could run."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def _evil_copy(src: Path, dst: Path, marker: Path, fields=("ep_info_buffer", "observation_space")) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            blob = zin.read(name)
            if name == "data":
                data = json.loads(blob)
                payload = base64.b64encode(cloudpickle.dumps(_Touch(os.fspath(marker)))).decode()
                for field in fields:  # keep SB3's description where there is one, swap the blob
                    if not isinstance(data.get(field), dict):
                        data[field] = {":type:": "<class 'collections.deque'>"}
                    data[field][":serialized:"] = payload
                blob = json.dumps(data).encode()
            zout.writestr(name, blob)
    return dst


def test_sb3_loads_weights_only():
    from ahc_env.sb3_zip import sb3_reads_weights_only

    assert sb3_reads_weights_only()


def test_an_evil_zip_runs_nothing_untrusted(clean_zip, tmp_path):
    from stable_baselines3 import PPO

    from ahc_env.sb3_zip import load_sb3_zip

    marker = tmp_path / "pwned"
    evil = _evil_copy(clean_zip, tmp_path / "evil.zip", marker)
    obs = np.random.default_rng(0).normal(size=(20, N_OBS)).astype(np.float32)
    model = load_sb3_zip(PPO, evil)
    assert not marker.exists()
    reference = PPO.load(clean_zip, device="cpu")
    assert np.array_equal(model.predict(obs, deterministic=True)[0], reference.predict(obs, deterministic=True)[0])
    # the payload is live: trusting the zip (SB3's own load) runs it
    live = _evil_copy(clean_zip, tmp_path / "live.zip", marker, fields=("ep_info_buffer",))
    assert load_sb3_zip(PPO, live) is not None and not marker.exists()
    load_sb3_zip(PPO, live, trust=True)
    assert marker.exists()


def test_a_clean_zip_predicts_as_sb3_loads_it(clean_zip):
    from stable_baselines3 import PPO

    from ahc_env.sb3_zip import load_sb3_zip

    obs = np.random.default_rng(1).normal(size=(50, N_OBS)).astype(np.float32)
    ours, theirs = load_sb3_zip(PPO, clean_zip), PPO.load(clean_zip, device="cpu")
    assert ours.observation_space == theirs.observation_space and ours.action_space == theirs.action_space
    assert np.array_equal(ours.predict(obs, deterministic=True)[0], theirs.predict(obs, deterministic=True)[0])
    trusted = load_sb3_zip(PPO, clean_zip, trust=True)
    assert np.array_equal(trusted.predict(obs, deterministic=True)[0], theirs.predict(obs, deterministic=True)[0])


def test_a_zip_needing_unpickling_is_refused_naming_the_flag(clean_zip, tmp_path):
    from stable_baselines3 import PPO

    from ahc_env.sb3_zip import load_sb3_zip

    path = tmp_path / "odd.zip"
    with zipfile.ZipFile(clean_zip) as zin, zipfile.ZipFile(path, "w") as zout:
        for name in zin.namelist():
            blob = zin.read(name)
            if name == "data":
                data = json.loads(blob)
                data["policy_kwargs"] = {":type:": "<class 'dict'>", ":serialized:": "AAAA",
                                         "activation_fn": "<class 'os._wrap_close'>"}
                blob = json.dumps(data).encode()
            zout.writestr(name, blob)
    with pytest.raises(ValueError, match=r"outside .*pass --trust-agent only if you trust it") as err:
        load_sb3_zip(PPO, path)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("cut", [0.5, 0.97])
def test_a_truncated_zip_is_one_value_error(clean_zip, tmp_path, cut):
    from stable_baselines3 import PPO

    from ahc_env.sb3_zip import load_sb3_zip

    blob = clean_zip.read_bytes()
    path = tmp_path / "cut.zip"
    path.write_bytes(blob[: int(len(blob) * cut)])
    for trust in (False, True):
        with pytest.raises(ValueError, match="cut.zip") as err:
            load_sb3_zip(PPO, path, trust=trust)
        assert "\n" not in str(err.value)


def test_read_only_folder_with_rows_left_in_the_wal_is_refused(tmp_path, monkeypatch):
    import shutil

    from eval import db as dbmod

    src, dst = tmp_path / "src", tmp_path / "ro"
    src.mkdir()
    dst.mkdir()
    _store(src / "a.db")
    writer = sqlite3.connect(src / "a.db")
    writer.execute("PRAGMA wal_autocheckpoint = 0")
    writer.execute("UPDATE runs SET policy = 'mpc'")
    writer.commit()  # the change lives in a.db-wal until a checkpoint
    shutil.copy(src / "a.db", dst / "a.db")
    shutil.copy(src / "a.db-wal", dst / "a.db-wal")
    writer.close()
    real_access = os.access
    monkeypatch.setattr(dbmod.os, "access", lambda p, mode: False if mode == os.W_OK and
                        os.fspath(p).startswith(os.fspath(dst)) else real_access(p, mode))
    with pytest.raises(dbmod.DatabaseError, match="has rows in"):
        dbmod.open_db(dst / "a.db", create=False)


@pytest.mark.parametrize("name", ["ppo"])
def test_shipped_agents_load_untrusted_and_predict_as_sb3_loads_them(name):
    import stable_baselines3 as sb3

    from ahc_env.sb3_zip import load_sb3_zip

    path = Path(__file__).resolve().parents[1] / "train" / "agents" / f"{name}.zip"
    cls = getattr(sb3, name.upper())
    extra = {"buffer_size": 1} if name == "sac" else {}  # no 300k-step replay buffer for a prediction
    ours, theirs = load_sb3_zip(cls, path, **extra), cls.load(path, device="cpu", **extra)
    obs = np.random.default_rng(2).normal(size=(50, theirs.observation_space.shape[0])).astype(np.float32)
    assert type(ours.policy) is type(theirs.policy)
    assert np.array_equal(ours.predict(obs, deterministic=True)[0], theirs.predict(obs, deterministic=True)[0])
