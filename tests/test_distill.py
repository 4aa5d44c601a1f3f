"""DAgger distillation of a causal controller into the actor (train/distill.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch as th
import yaml

import baselines
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.sb3 import make_sb3_vec_env
from baselines.observation_stepper import CausalStepper
from train.config import HYPERPARAMS_DIR, load_hyperparams, read_yaml
from train.distill import actor_mean, check_distill, distill, episode_weights
from train.train import new_model

#: A small env where episodes end inside one distillation (30 s at 20 Hz: 600 steps).
SMALL = {"episode_s": 30.0, "command_scale": 20.0,
         "randomize": {"hs_m": [1.0, 4.0], "tp_s": [6.0, 14.0], "heading_deg": [0.0, 360.0]}}


@pytest.fixture(autouse=True)
def _one_thread():
    th.set_num_threads(1)


def small_model(seed: int = 0, warm_start: str = "zero"):
    """A fresh PPO of ``ppo.yml`` on the small env: (model, its env, the env's arguments)."""
    cfg = load_hyperparams("ppo")
    cfg.env_kwargs = {**cfg.env_kwargs, **SMALL}
    cfg.ahc = {**cfg.ahc, "warm_start": warm_start}
    env = make_sb3_vec_env(2, seed=seed, **cfg.env_kwargs)
    return new_model(cfg, env, seed), env, cfg.env_kwargs


def rollout_pairs(model, kwargs, steps: int = 600, seed: int = 11):
    """The teacher's (``ff-pd``) and the student's actions along the teacher's trajectory."""
    env = make_sb3_vec_env(2, seed=seed, **kwargs)
    teacher = CausalStepper(baselines.make("ff-pd"), AHCConfig.from_kwargs(**kwargs), 2)
    obs = env.reset()
    labels, own = [], []
    for _ in range(steps):
        a = teacher.action(obs)
        with th.no_grad():
            own.append(actor_mean(model.policy, th.as_tensor(obs)).numpy())
        labels.append(a)
        obs, _, dones, _ = env.step(a[:, None].astype(np.float32))
        teacher.reset(dones)
    return np.concatenate(labels), np.concatenate(own)


def test_distilled_actor_acts_as_its_teacher_on_unseen_seas():
    """``ff-pd`` is linear in the observation, so an actor with a linear skip can be it exactly:
    from a zero start, a short DAgger must bring the actor's action within a few per cent of the
    teacher's on seas it was not fitted on."""
    model, env, kwargs = small_model()
    labels, before = rollout_pairs(model, kwargs)
    assert np.allclose(before, 0.0)
    spec = check_distill({"teacher": "ff-pd", "iterations": 3, "env_steps": 2400, "epochs": 20,
                          "learning_rate": 3e-3, "final_learning_rate": 1e-3}, "test")
    info = distill(model, env, AHCConfig.from_kwargs(**kwargs), spec, seed=0)
    assert info["env_steps_total"] == 3 * 2400 and info["teacher"] == "ff-pd"
    labels, after = rollout_pairs(model, kwargs)
    rel = np.sqrt(np.mean((after - labels) ** 2) / np.mean(labels ** 2))
    assert rel < 0.1, rel


def test_distillation_is_reproducible():
    spec = check_distill({"teacher": "ff-pd", "iterations": 2, "env_steps": 400, "epochs": 2}, "test")
    weights = []
    for _ in range(2):
        model, env, kwargs = small_model(seed=4, warm_start="ff-pd")
        distill(model, env, AHCConfig.from_kwargs(**kwargs), spec, seed=4)
        weights.append(th.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy())
    assert np.array_equal(weights[0], weights[1])


def test_episode_weights_level_each_episode_by_its_rms():
    groups = np.array([0, 0, 1, 1, 2])
    labels = np.array([0.1, -0.1, 0.01, 0.01, 0.0])
    w = episode_weights(groups, labels, exponent=1.0, floor=0.003)
    raw = np.array([10, 10, 100, 100, 1 / 0.003])
    np.testing.assert_allclose(w, raw / raw.mean())
    np.testing.assert_allclose(episode_weights(groups, labels, 0.0, 0.003), 1.0)


@pytest.mark.parametrize("value, match", [
    ({"teacher": "mpc"}, "teacher must be one of"),
    ({"teacher": "ff-pd", "iterations": 0}, "iterations must be a whole number >= 1"),
    ({"teacher": "ff-pd", "beta0": 1.5}, r"beta0 must be a real number in \[0, 1\]"),
    ({"teacher": "ff-pd", "epoch": 3}, "unknown key 'epoch'"),
    ("mpc-predict", "must be a mapping"),
])
def test_bad_distill_settings_are_named(value, match):
    with pytest.raises(ValueError, match=match):
        check_distill(value, "ppo.yml: ahc-train.distill")


def test_distill_refuses_what_it_cannot_fit(tmp_path):
    from train.train import train

    cfg = read_yaml(HYPERPARAMS_DIR / "ppo-residual.yml")
    cfg["ahc-train"]["distill"] = {"teacher": "ff-pd"}
    conf = tmp_path / "both.yml"
    conf.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match="cannot be combined with residual"):
        train("ppo", config=conf, timesteps=64, n_envs=2, out=tmp_path, verbose=0)
    cfg = read_yaml(HYPERPARAMS_DIR / "recurrentppo-warm.yml")
    cfg["ahc-train"]["distill"] = {"teacher": "ff-pd"}
    conf.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match="feed-forward actor-critic policy"):
        train("recurrentppo", config=conf, timesteps=64, n_envs=2, out=tmp_path, verbose=0)


def test_a_distilled_agent_is_validated_before_rl_and_its_card_records_the_distillation(tmp_path):
    from train.cli import main

    cfg = read_yaml(HYPERPARAMS_DIR / "ppo.yml")
    cfg["AHC-v0"].update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    cfg["AHC-v0"]["env_kwargs"].update(SMALL)
    cfg["ahc-train"]["distill"] = {"teacher": "ff-pd", "iterations": 2, "env_steps": 256, "epochs": 1}
    conf = tmp_path / "distill.yml"
    conf.write_text(yaml.safe_dump(cfg))
    rc = main(["--algo", "ppo", "--config", str(conf), "--timesteps", "128", "--out", str(tmp_path), "--name", "d",
               "--eval-seeds", "1", "--eval-scored-s", "2", "--quiet"])
    assert rc == 0
    card = json.loads((tmp_path / "d.json").read_text())
    assert card["training"]["distill"]["teacher"] == "ff-pd"
    assert card["training"]["distill"]["env_steps_total"] == 2 * 256
    rows = (tmp_path / "d_curve.csv").read_text().splitlines()
    assert rows[1].startswith("0,")  # the distilled actor, validated before PPO moved it
