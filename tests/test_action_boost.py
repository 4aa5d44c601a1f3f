"""The action boost (train/action_boost.py, train.policies.BoostedActorCriticPolicy): the slope of a
trained actor's large actions, chosen on training draws by the outcome."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import PPO

from ahc_env.agent_card import agents_dir, load_agent
from ahc_env.sb3_zip import load_sb3_zip
from train.action_boost import BOOST_ENTROPY, boost_saved_agent, check_action_boost, search_boost
from train.config import HYPERPARAMS_DIR, load_hyperparams, read_yaml
from train.policies import BoostedActorCriticPolicy, boosted, with_action_boost
from train.train import VALIDATION_SEAS

#: A small env where episodes end inside one distillation (30 s at 20 Hz).
SMALL = {"episode_s": 30.0, "command_scale": 20.0,
         "randomize": {"hs_m": [3.0, 6.0], "tp_s": [8.0, 12.0], "heading_deg": [60.0, 120.0]}}


@pytest.fixture(autouse=True)
def _one_thread():
    th.set_num_threads(1)


def _obs(model, n=400, scale=2.0, seed=0):
    return (np.random.default_rng(seed).normal(size=(n, model.observation_space.shape[0])) * scale).astype(np.float32)


def _as_trained(seed: int = 0):
    """A PPO of ``ppo-distill.yml`` as ``ahc-train`` starts it: the ``ff-pd`` law in its linear head,
    the MLP beside it at zero (a plain ``ActorCriticPolicy``, no boost), on a saturating mix."""
    from ahc_env.envs.sb3 import make_sb3_vec_env
    from train.train import new_model

    cfg = load_hyperparams("ppo", HYPERPARAMS_DIR / "ppo-distill.yml")
    cfg.env_kwargs = {**cfg.env_kwargs, **SMALL}
    return new_model(cfg, make_sb3_vec_env(4, seed=seed, **cfg.env_kwargs), seed), cfg.env_kwargs


def _mean_action(model, obs):
    with th.no_grad():
        dist = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0])
    return dist.distribution.mean.numpy()[:, 0]


def test_boost_is_the_closed_form_odd_and_the_identity_below_its_threshold():
    a = np.linspace(-1.5, 1.5, 301)
    out = boosted(a, 0.1, 2.0)
    inside = np.abs(a) <= 0.1
    np.testing.assert_array_equal(out[inside], a[inside])
    np.testing.assert_allclose(out[~inside], np.sign(a[~inside]) * (0.1 + 3.0 * (np.abs(a[~inside]) - 0.1)), atol=1e-12)
    np.testing.assert_array_equal(boosted(-a, 0.1, 2.0), -out)  # odd: the odd actor stays odd
    assert np.all(np.diff(out) > 0)  # monotone: a larger action stays larger
    t = th.as_tensor(a)
    np.testing.assert_allclose(boosted(t, 0.1, 2.0).numpy(), out, atol=1e-12)
    np.testing.assert_array_equal(boosted(a, 0.1, 0.0), a)


def test_a_boosted_policy_acts_as_its_actor_boosted_and_loads_so_with_and_without_unpickling(tmp_path):
    model, _ = _as_trained()
    original, _ = _as_trained()
    assert type(model.policy).__name__ == "ActorCriticPolicy"
    obs = _obs(model)
    before = model.predict(obs, deterministic=True)[0][:, 0]
    mean = _mean_action(model, obs)
    assert np.mean(np.abs(mean) > 0.1) > 0.3  # the test reaches the boosted range

    with_action_boost(model, 0.1, 0.0)
    assert isinstance(model.policy, BoostedActorCriticPolicy)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0][:, 0], before)  # boost 0: as trained

    with_action_boost(model, 0.1, 1.5)
    boosted_action = model.predict(obs, deterministic=True)[0][:, 0]
    np.testing.assert_allclose(boosted_action, np.clip(boosted(mean, 0.1, 1.5), -1, 1), atol=1e-6)
    assert not np.array_equal(boosted_action, before)
    # the value function is not the actor's: untouched
    with th.no_grad():
        value = model.policy.predict_values(model.policy.obs_to_tensor(obs)[0])
    with th.no_grad():
        np.testing.assert_array_equal(value.numpy(), original.policy.predict_values(original.policy.obs_to_tensor(obs)[0]).numpy())

    path = tmp_path / "boosted.zip"
    model.save(path)
    safe = load_sb3_zip(PPO, path)  # nothing unpickled: the class comes by name from train.policies
    assert (safe.policy.boost_above, safe.policy.boost) == (0.1, 1.5)
    np.testing.assert_array_equal(safe.predict(obs, deterministic=True)[0][:, 0], boosted_action)
    plain = PPO.load(path, device="cpu")
    np.testing.assert_array_equal(plain.predict(obs, deterministic=True)[0][:, 0], boosted_action)


def test_the_search_keeps_its_best_candidate_and_the_actor_as_trained_on_a_tie():
    model, env_kwargs = _as_trained()
    settings = {"above": [0.1, 0.999999], "boost": [3.0], "episodes": 3, "scored_s": 20.0}
    found = search_boost(model, env_kwargs, settings)
    assert [row[:2] for row in found["table"]] == [[0.1, 3.0], [0.999999, 3.0]]
    # past 0.999999 a boost only meets the clip at 1: the same outcome as the actor as trained
    assert found["table"][1][2] == found["base_pct"]
    assert found["table"][0][2] != found["base_pct"]  # in saturating seas the boost changes the outcome
    best = max([found["base_pct"], *(row[2] for row in found["table"])])
    assert found["pct"] == best
    assert (found["above"], found["boost"]) == ((0.1, 3.0) if found["table"][0][2] > found["base_pct"] else (0.1, 0.0))
    assert (model.policy.boost_above, model.policy.boost) == (found["above"], found["boost"])
    assert found["entropy"] == BOOST_ENTROPY and found["episodes"] == 3
    again = search_boost(_as_trained()[0], env_kwargs, settings)
    assert {k: v for k, v in again.items() if k != "wall_s"} == {k: v for k, v in found.items() if k != "wall_s"}


@pytest.mark.parametrize("value, match", [
    ({"abov": [0.1]}, "unknown key 'abov'"),
    ({"above": [0.0]}, r"action_boost\.above"),
    ({"above": [1.0]}, r"action_boost\.above"),
    ({"boost": [-1.0]}, r"action_boost\.boost"),
    ({"boost": []}, r"action_boost\.boost must list at least one value"),
    ({"episodes": 0}, r"action_boost\.episodes"),
    ({"scored_s": 0}, r"action_boost\.scored_s"),
    ([0.1], "must be a mapping"),
])
def test_bad_boost_settings_are_named(value, match):
    with pytest.raises(ValueError, match=match):
        check_action_boost(value, "ppo.yml: ahc-train.action_boost")


def test_the_boost_refuses_what_it_cannot_boost(tmp_path):
    from train.config import parse_entry

    raw = read_yaml(HYPERPARAMS_DIR / "ppo-residual.yml")
    with pytest.raises(ValueError, match="cannot be combined with residual"):
        parse_entry("ppo", raw["AHC-v0"], "x.yml", {**raw["ahc-train"], "action_boost": {}})
    raw = read_yaml(HYPERPARAMS_DIR / "sac.yml")
    with pytest.raises(ValueError, match="needs algo ppo"):
        parse_entry("sac", raw["AHC-v0"], "x.yml", {**(raw.get("ahc-train") or {}), "action_boost": {}})
    with pytest.raises(ValueError, match="shipped agents' folder"):
        boost_saved_agent(agents_dir() / "ppo.zip", {}, dest=agents_dir() / "ppo-boosted.zip")
    lone = tmp_path / "lone.zip"
    shutil.copy(agents_dir() / "ppo.zip", lone)
    with pytest.raises(ValueError, match="needs the card"):
        boost_saved_agent(lone, {})
    card = json.loads((agents_dir() / "ppo.json").read_text())
    (tmp_path / "lone.json").write_text(json.dumps({**card, "obs_normalization": {"mean": [0.0], "var": [1.0]}}))
    with pytest.raises(ValueError, match="normalises the observations outside the policy"):
        boost_saved_agent(lone, {})
    (tmp_path / "lone.json").write_text(json.dumps({**card, "residual": {"base": "ff-pd", "scale": 0.1}}))
    with pytest.raises(ValueError, match="not a residual agent"):
        boost_saved_agent(lone, {})


@pytest.mark.slow  # about 35 s (five validations); the search and its tie rule stay in the default suite
def test_ahc_train_boosts_its_agents_as_the_command_on_a_saved_agent_does(tmp_path):
    from train.action_boost import main as boost_main
    from train.cli import main

    cfg = read_yaml(HYPERPARAMS_DIR / "ppo-distill.yml")
    cfg["AHC-v0"].update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    cfg["AHC-v0"]["env_kwargs"].update(SMALL)
    cfg["ahc-train"]["distill"] = {"teacher": "ff-pd", "iterations": 1, "env_steps": 256, "epochs": 1}
    cfg["ahc-train"]["critic_warmup"] = 0
    cfg["ahc-train"]["action_boost"] = {"above": [0.05], "boost": [0.5, 4.0], "episodes": 2, "scored_s": 10.0}
    conf = tmp_path / "boosted.yml"
    conf.write_text(yaml.safe_dump(cfg))
    assert main(["--algo", "ppo", "--timesteps", "128", "--eval-seeds", "1", "--eval-scored-s", "5", "--quiet",
                 "--config", str(conf), "--out", str(tmp_path), "--name", "p"]) == 0
    for stem in ("p", "p_best"):
        card = json.loads((tmp_path / f"{stem}.json").read_text())
        found = card["training"]["action_boost"]
        assert [row[:2] for row in found["table"]] == [[0.05, 0.5], [0.05, 4.0]]
        assert set(found["validation"]) == set(VALIDATION_SEAS)
        agent = load_agent(tmp_path / f"{stem}.zip")
        assert (agent.model.policy.boost_above, agent.model.policy.boost) == (found["above"], found["boost"])
    # The command on a saved agent searches from the actor as trained (boost 0), so on the boosted
    # best checkpoint it finds what ahc-train found, and writes a new file beside the source.
    before = (tmp_path / "p_best.zip").read_bytes()
    rc = boost_main([str(tmp_path / "p_best.zip"), "--out", str(tmp_path / "cli.zip"), "--above", "0.05",
                     "--boost", "0.5,4", "--episodes", "2", "--scored-s", "10", "--eval-seeds", "1",
                     "--eval-scored-s", "5"])
    assert rc == 0
    cli = json.loads((tmp_path / "cli.json").read_text())["training"]["action_boost"]
    assert {k: v for k, v in cli.items() if k != "wall_s"} == {k: v for k, v in found.items() if k != "wall_s"}
    assert (tmp_path / "p_best.zip").read_bytes() == before
    obs = _obs(agent.model, 50, 0.5)
    np.testing.assert_array_equal(load_agent(tmp_path / "cli.zip").predict(obs)[0], agent.predict(obs)[0])
    assert boost_main([str(tmp_path / "p_best.zip"), "--out", str(tmp_path / "x.zip"), "--boost", "a"]) == 2
