"""``ahc-tune`` (Ray Tune, Optuna, ASHA) and ``ahc-train --seeds`` for real, tiny, on a local Ray
instance with 2 CPUs; bad search files refused in one line with nothing written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from ahc_env.agent_card import algo_class
from eval.ray_support import ray_init
from train.cli import main as train_main
from train.config import ENV_ID, load_hyperparams
from train.tune import main as tune_main

ray = pytest.importorskip("ray", reason="the ray extra is part of the test extra; CI installs it")

SEARCH = {
    "algo": "ppo", "timesteps": 1024, "samples": 2, "eval_rounds": 2, "eval_seeds": 1, "eval_scored_s": 2.0,
    "asha": {"grace_period": 1, "reduction_factor": 2},
    "search": {"learning_rate": {"loguniform": [1.0e-4, 1.0e-3]}, "gamma": {"uniform": [0.95, 0.99]}},
}


@pytest.fixture(scope="module")
def local_ray():
    r = ray_init(None, num_cpus=2)
    yield r
    r.shutdown()
    assert not r.is_initialized()


def _write(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.mark.slow  # about 30 s with the local Ray start; the suite's budget
def test_tiny_search_writes_a_zoo_config_that_ahc_train_reads(local_ray, tmp_path, monkeypatch):
    base = yaml.safe_load((Path(__file__).resolve().parents[1] / "train/hyperparams/ppo.yml").read_text())[ENV_ID]
    small = {**base, "n_envs": 2, "batch_size": 256}  # a 512-step rollout per update: a few updates per trial
    (tmp_path / "base.yml").write_text(yaml.safe_dump({ENV_ID: small}))
    search = _write(tmp_path / "search.yml", {**SEARCH, "base": str(tmp_path / "base.yml")})
    out = tmp_path / "tune"
    assert tune_main([str(search), "--out", str(out), "--quiet"]) == 0
    best = out / "best.yml"
    entry = yaml.safe_load(best.read_text())[ENV_ID]
    assert 1e-4 <= entry["learning_rate"] <= 1e-3 and 0.95 <= entry["gamma"] <= 0.99
    assert entry["n_timesteps"] == 1024 and entry["n_envs"] == 2
    cfg = load_hyperparams("ppo", best)  # what ahc-train --config reads (the zoo's format)
    assert cfg.algo_kwargs["learning_rate"] == entry["learning_rate"]
    trials = sorted(p.name for p in (out / "trials").iterdir())
    assert len(trials) == 2
    for t in trials:  # every trial validated at least once (the curve ASHA saw)
        curve = (out / "trials" / t / "trial_curve.csv").read_text().splitlines()
        assert curve[0].startswith("timesteps") and len(curve) >= 2


@pytest.mark.parametrize("patch, says", [
    ({"sampels": 3}, "unknown key"), ({"search": {"learning_rate": {"normal": [0, 1]}}}, "unknown distribution"),
    ({"search": {"learning_rat": {"uniform": [1e-4, 1e-3]}}}, "learning_rat"),
    ({"asha": {"grace": 1}}, "asha"),
])
def test_bad_search_file_one_line_exit_2_nothing_written(tmp_path, capsys, patch, says):
    search = _write(tmp_path / "bad.yml", {**SEARCH, **patch})
    out = tmp_path / "tune"
    assert tune_main([str(search), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("ahc-tune: error:") and says in err
    assert not out.exists()


def test_unreachable_address_one_line_exit_2(tmp_path, capsys):
    search = _write(tmp_path / "s.yml", SEARCH)
    assert tune_main([str(search), "--out", str(tmp_path / "o"), "--ray-address", "127.0.0.1:9"]) == 2
    assert "nothing answers" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def _params(path: Path) -> dict:
    return {k: v.numpy() for k, v in algo_class("ppo").load(path, device="cpu").policy.state_dict().items()}


@pytest.mark.slow  # about 25 s; tests/test_ray.py keeps Ray's rows against local rows in the default suite
def test_train_seeds_as_ray_tasks_name_each_agent_and_match_local(local_ray, tmp_path):
    common = ["--algo", "ppo", "--timesteps", "512", "--n-envs", "2", "--eval-scored-s", "2", "--eval-seeds", "1",
              "--quiet"]
    assert train_main([*common, "--seeds", "0,1", "--executor", "ray", "--out", str(tmp_path / "ray")]) == 0
    for s in (0, 1):
        for suffix in (".zip", ".json", "_best.zip", "_curve.csv"):
            assert (tmp_path / "ray" / f"ppo-s{s}{suffix}").is_file()
    assert train_main([*common, "--seeds", "0", "--out", str(tmp_path / "local")]) == 0
    a, b = _params(tmp_path / "ray" / "ppo-s0.zip"), _params(tmp_path / "local" / "ppo-s0.zip")
    assert all(np.array_equal(a[k], b[k]) for k in a)  # the executor decides where, not what
    c = _params(tmp_path / "ray" / "ppo-s1.zip")
    assert any(not np.array_equal(a[k], c[k]) for k in a)


@pytest.mark.parametrize("bad, says", [(["--seeds", "0,x"], "--seeds"), (["--seeds", "0", "--seed", "1"], "not both"),
                                       (["--executor", "ray"], "go with --seeds")])
def test_train_bad_seed_options(tmp_path, capsys, bad, says):
    assert train_main(["--algo", "ppo", "--out", str(tmp_path / "o"), *bad]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err
    assert not (tmp_path / "o").exists()
