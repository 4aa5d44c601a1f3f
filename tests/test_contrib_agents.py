"""sb3-contrib agents (RecurrentPPO, TQC, ...): trained by ahc-train, scored by ahc-eval's one run
path with a recurrent policy's state carried from step to step."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

from ahc_env.envs.core import N_MEASUREMENTS
from ahc_env.agent_card import ALGOS, CONTRIB_CLASSES, algo_class, load_agent
from eval.policies import PREDICT_BATCH, resolve_policy
from eval.runners import drive
from eval.scenarios import eval_seed, get_scenario
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import AHCCore
from ahc_env.envs.episode import draw_episode
from train.config import HYPERPARAMS_DIR, read_yaml
from train.policies import SkipMlpExtractor


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


def test_contrib_algorithms_resolve_to_sb3_contrib_classes():
    import sb3_contrib

    for key, cls in CONTRIB_CLASSES.items():
        assert key in ALGOS and algo_class(key) is getattr(sb3_contrib, cls)
    assert algo_class("RecurrentPPO") is sb3_contrib.RecurrentPPO
    with pytest.raises(ValueError, match="recurrentppo"):
        algo_class("lstm")


@pytest.mark.parametrize("hidden", [(), (16,), (16, 8)])
def test_skip_extractor_features_match_their_declared_size(hidden):
    # hidden=() is the normalised observation alone: an empty MLP is the identity, and
    # concatenating it doubled the features behind a features_dim that said otherwise.
    space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
    ex = SkipMlpExtractor(space, hidden=hidden)
    out = ex(torch.zeros((3, 7)))
    assert out.shape == (3, ex.features_dim) == (3, 7 + (hidden[-1] if hidden else 0))


def _recurrent_model(config: str, env_kwargs: dict | None = None):
    from train.config import load_hyperparams, policy_argument
    from train.policies import set_policy_normalization
    from train.train import make_train_env, physical_normalizer
    from train.warm_start import apply_warm_start

    cfg = load_hyperparams("recurrentppo", HYPERPARAMS_DIR / config)
    cfg.env_kwargs = {**cfg.env_kwargs, **(env_kwargs or {})}
    kwargs = {**cfg.algo_kwargs, "n_steps": 64, "batch_size": 64}
    model = algo_class("recurrentppo")(policy_argument(cfg.policy), make_train_env(cfg, 1, 0), device="cpu", **kwargs)
    set_policy_normalization(model.policy, physical_normalizer(cfg.env_kwargs))
    if cfg.ahc["warm_start"]:
        apply_warm_start(model, cfg.ahc["warm_start"], AHCConfig.from_kwargs(**cfg.env_kwargs))
    return model, cfg


def test_skip_lstm_policy_starts_as_ff_pd_through_the_env():
    """The warm-started recurrent policy (the LSTM's part of its head at zero) scores as ``ff-pd``
    through the baselines' own causal loop, as the warm-started PPO does."""
    from baselines.ff_pd import FFPDController
    from eval.harness import run

    model, cfg = _recurrent_model("recurrentppo-warm.yml")
    scenario = get_scenario("moderate")
    agent = run(model, scenario, seed=0, scored_s=200.0, name="warm", agent_kwargs={"control_dt": 0.05},
                knowledge="causal")
    classical = run(FFPDController(), scenario, seed=0, scored_s=200.0)
    a, b = agent.score.heave_compensation_pct, classical.score.heave_compensation_pct
    assert b > 99.0 and a == pytest.approx(b, abs=0.05)
    # the plain MlpLstmPolicy of recurrentppo.yml builds and acts in the box too
    plain, _ = _recurrent_model("recurrentppo.yml")
    action, state = plain.predict(np.zeros((1, N_MEASUREMENTS), dtype=np.float32), episode_start=np.ones(1, dtype=bool))
    assert action.shape == (1, 1) and np.all(np.abs(action) <= 1) and state[0].shape == (1, 1, 64)


def test_recurrent_agent_trains_and_the_leaderboard_carries_its_state(tmp_path):
    from train.cli import main

    cfg = read_yaml(HYPERPARAMS_DIR / "recurrentppo-warm.yml")
    cfg["AHC-v0"].update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    cfg["ahc-train"]["critic_warmup"] = 0  # the actor (and its LSTM) moves within the short run
    conf = tmp_path / "recurrentppo.yml"
    conf.write_text(yaml.safe_dump(cfg))
    rc = main(["--algo", "recurrentppo", "--config", str(conf), "--timesteps", "128", "--out", str(tmp_path),
               "--eval-seeds", "1", "--eval-scored-s", "5", "--quiet"])
    assert rc == 0
    zip_path = tmp_path / "recurrentppo.zip"
    card = json.loads(zip_path.with_suffix(".json").read_text())
    assert card["algo"] == "recurrentppo" and card["normalization"] == "in-policy"

    assert card["training"]["warm_start"] == "ff-pd"
    # The project's SkipLstmPolicy loads without --trust-agent (imported by name, not unpickled).
    # The leaderboard's runner against a hand loop that carries the LSTM state itself: the same
    # commands, bit for bit (a runner that dropped the state would reset the LSTM every step).
    policy = resolve_policy(str(zip_path))
    config = get_scenario("moderate").config(5.0, **card["env_kwargs"])
    episodes = [draw_episode(config, eval_seed(3))]
    (history,), _ = drive(policy, config, episodes)
    agent = load_agent(zip_path)
    core = AHCCore(config, 1)
    core.load_episode(0, episodes[0])
    # Padded to the runner's fixed batch width, as it predicts (so float32 rounds alike).
    buf = np.zeros((PREDICT_BATCH, core.obs.shape[1]), dtype=np.float32)
    starts = np.ones(PREDICT_BATCH, dtype=bool)
    state, commands, stateless = None, [], []
    for _ in range(config.n_steps):
        buf[:1] = core.obs
        action, state = agent.predict(buf, state=state, episode_start=starts, deterministic=True)
        fresh, _ = agent.predict(buf, state=None, episode_start=np.ones(PREDICT_BATCH, dtype=bool))
        starts = np.zeros(PREDICT_BATCH, dtype=bool)
        a = float(np.clip(np.asarray(action, dtype=float).reshape(PREDICT_BATCH, -1)[0, 0], -1, 1))
        commands.append(a * config.command_scale)
        stateless.append(float(np.clip(np.asarray(fresh, dtype=float).reshape(PREDICT_BATCH, -1)[0, 0], -1, 1))
                         * config.command_scale)
        core.step(np.array([a]))
    runner = history.command[:: config.n_sub][: config.n_steps]
    np.testing.assert_array_equal(runner, np.array(commands))
    assert not np.allclose(np.array(commands), np.array(stateless))  # the state matters


@pytest.mark.slow  # about 16 s for both; the recurrent test above covers the shared path by default
@pytest.mark.parametrize("algo,entry", [
    ("tqc", {"policy": "MlpPolicy", "n_envs": 1, "learning_starts": 32, "batch_size": 16, "buffer_size": 1000,
             "policy_kwargs": "dict(net_arch=[16, 16], n_critics=2, n_quantiles=5)"}),
    ("trpo", {"policy": "MlpPolicy", "n_envs": 1, "n_steps": 64, "batch_size": 32,
              "policy_kwargs": "dict(net_arch=dict(pi=[16], vf=[16]))"}),
])
def test_other_contrib_agents_train_and_score(algo, entry, tmp_path):
    from eval.harness import run
    from train.cli import main

    conf = tmp_path / f"{algo}.yml"
    conf.write_text(yaml.safe_dump({"AHC-v0": {"n_timesteps": 96, "env_kwargs": {"episode_s": 20.0}, **entry}}))
    rc = main(["--algo", algo, "--config", str(conf), "--out", str(tmp_path), "--eval-seeds", "1",
               "--eval-scored-s", "5", "--quiet"])
    assert rc == 0
    policy = resolve_policy(str(tmp_path / f"{algo}.zip"))  # no --trust-agent: nothing unpickled
    assert policy.knowledge == "causal"
    record = run(policy.obj, get_scenario("moderate"), seed=0, scored_s=5.0, name=algo, knowledge="causal")
    assert np.isfinite(record.score.heave_compensation_pct)
