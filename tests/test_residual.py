"""The causal controllers stepped from AHC-v0's observations, and the residual agents built on them:
the stepped controller scores as its compiled loop, the residual with a zero correction acts as
its base bit for bit in training and on the leaderboard, and bad descriptions are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

import baselines
from ahc_env.agent_card import load_agent
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.sb3 import make_sb3_vec_env
from baselines.observation_stepper import CausalStepper, ResidualPolicy, StepperPolicy, check_residual
from eval.policies import as_policy, resolve_policy
from eval.runners import run_controller, run_learned
from eval.suite import prepare
from eval.scenarios import get_scenario
from train.config import HYPERPARAMS_DIR, read_yaml


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def beam_run():
    """A saturating beam sea, 60 s warm-up + 200 s scored: where the MPC plans around the stops."""
    return prepare([get_scenario("beam-saturation")], seed=0, scored_s=200.0)[0]


@pytest.mark.parametrize("name,tolerance", [("ff-pd", 1e-6), ("lqg", 1e-3), ("mpc-predict", 0.1),
                                            ("mpc-predict-6s", 0.1)])
def test_stepped_controller_scores_as_its_compiled_loop(name, tolerance, beam_run):
    """Same update (causal_update) on the same odometer, fed from the float32 observation: the
    same score to ``tolerance`` points (measured: 0 for ff-pd and lqg, +0.07 for the MPC, whose
    active sets float32 moves). With the env's default command scale (5) the MPC, which commands
    up to about 20 here, scores lower: why residual agents train with command_scale 20."""
    compiled = run_controller(resolve_policy(name), beam_run).metrics["heave_compensation_pct"]
    stepped = run_learned(as_policy(StepperPolicy(baselines.make(name), {"command_scale": 20.0})), [beam_run])[0]
    assert stepped.metrics["heave_compensation_pct"] == pytest.approx(compiled, abs=tolerance)
    if name == "mpc-predict":
        limited = run_learned(as_policy(StepperPolicy(baselines.make(name))), [beam_run])[0]
        assert limited.metrics["heave_compensation_pct"] < compiled - 0.5


def test_stepper_rows_are_independent_and_restart_with_their_episode():
    config = AHCConfig.from_kwargs(command_scale=20.0)
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, 0.3, (40, 3, 12)).astype(np.float32)
    together = CausalStepper(baselines.make("lqg"), config, 3)
    alone = CausalStepper(baselines.make("lqg"), config, 1)
    a = np.array([together.command(o) for o in obs])
    b = np.array([alone.command(o[1:2]) for o in obs])
    np.testing.assert_array_equal(a[:, 1], b[:, 0])
    together.reset(np.array([False, True, False]))
    again = np.array([together.command(o) for o in obs])
    np.testing.assert_array_equal(again[:, 1], a[:, 1])  # row 1 started afresh
    assert not np.array_equal(again[:, 0], a[:, 0])      # row 0 carried on


def test_stepper_and_residual_refuse_what_they_cannot_run():
    config = AHCConfig.from_kwargs()
    with pytest.raises(ValueError, match="not a causal controller"):
        CausalStepper(baselines.make("pd"), config, 1)
    with pytest.raises(ValueError, match="control_dt"):
        CausalStepper(baselines.make("ff-pd"), AHCConfig.from_kwargs(control_dt=0.1), 1)
    with pytest.raises(ValueError, match=r"obs must have shape \(2, 11 or more\)"):
        CausalStepper(baselines.make("ff-pd"), config, 2).command(np.zeros((3, 12)))
    with pytest.raises(ValueError, match=r"residual base must be one of \['ff-pd', 'lqg', 'mpc-predict', 'mpc-predict-6s'\]"):
        check_residual({"base": "pd", "scale": 0.1}, "card")
    with pytest.raises(ValueError, match=r"scale must be a number in \(0, 1\]"):
        check_residual({"base": "lqg", "scale": 2.0}, "card")
    with pytest.raises(ValueError, match="keys base and scale"):
        check_residual({"base": "lqg"}, "card")
    from train.config import parse_ahc_section

    with pytest.raises(ValueError, match=r"ahc-train.residual: residual base must be one of"):
        parse_ahc_section({"residual": {"base": "smc", "scale": 0.1}}, "x.yml")
    assert parse_ahc_section({"residual": {"base": "lqg", "scale": 1}}, "x.yml")["residual"] == \
        {"base": "lqg", "scale": 1.0}


class _Constant:
    """A network that always says ``value``."""

    def __init__(self, value: float) -> None:
        self.value = value

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.full((np.asarray(obs).shape[0], 1), self.value, dtype=np.float32), None


def test_residual_adds_its_scaled_correction_to_the_base_command(beam_run):
    kwargs = {"command_scale": 20.0}
    obs = np.zeros((2, 12), dtype=np.float32)
    obs[:, 5] = [0.4, -0.2]  # heave velocity: ff-pd acts on it from the first step
    base, _ = StepperPolicy(baselines.make("ff-pd"), kwargs).predict(obs)
    residual, state = ResidualPolicy(_Constant(0.5), "ff-pd", 0.1, kwargs).predict(obs)
    np.testing.assert_allclose(residual, np.clip(base + 0.05, -1, 1), atol=1e-7)
    assert isinstance(state, tuple) and isinstance(state[0], CausalStepper)
    # with no correction, the residual agent runs as its base through the leaderboard's runner
    zero = run_learned(as_policy(ResidualPolicy(_Constant(0.0), "lqg", 0.1, kwargs)), [beam_run])[0]
    stepped = run_learned(as_policy(StepperPolicy(baselines.make("lqg"), kwargs)), [beam_run])[0]
    assert zero.metrics["heave_compensation_pct"] == stepped.metrics["heave_compensation_pct"]


def test_residual_vec_env_applies_the_base_plus_the_scaled_action():
    from train.wrappers import ResidualVecEnv

    kwargs = {"command_scale": 20.0, "episode_s": 3.0, "sea_state": "rough"}
    config = AHCConfig.from_kwargs(**kwargs)
    wrapped = ResidualVecEnv(make_sb3_vec_env(2, seed=4, **kwargs), "ff-pd", 0.2, config)
    plain = make_sb3_vec_env(2, seed=4, **kwargs)
    stepper = CausalStepper(baselines.make("ff-pd"), config, 2)
    obs_w, obs_p = wrapped.reset(), plain.reset()
    actions = np.array([[0.3], [-0.5]], dtype=np.float32)
    for k in range(config.n_steps + 5):  # past the end: both auto-reset, the base restarts with it
        applied = np.clip(stepper.action(obs_p) + 0.2 * actions[:, 0].astype(float), -1, 1).astype(np.float32)[:, None]
        obs_w, rew_w, done_w, _ = wrapped.step(actions)
        obs_p, rew_p, done_p, _ = plain.step(applied)
        stepper.reset(done_p)
        np.testing.assert_array_equal(obs_w, obs_p)
        np.testing.assert_array_equal(rew_w, rew_p)
        np.testing.assert_array_equal(done_w, done_p)
    assert done_p.any() or k >= config.n_steps
    # the gymnasium wrapper (rl_zoo3's env_wrapper, RLlib) is the same arithmetic on one env
    import gymnasium as gym
    from train.wrappers import ResidualAction

    single = ResidualAction(gym.make("AHC-v0", **kwargs), "ff-pd", 0.2)
    wrapped = ResidualVecEnv(make_sb3_vec_env(2, seed=4, **kwargs), "ff-pd", 0.2, config)
    obs_s, _ = single.reset(seed=4)
    obs_w = wrapped.reset()
    np.testing.assert_array_equal(obs_s, obs_w[0])
    for _ in range(10):
        obs_s, rew_s, *_ = single.step(actions[0])
        obs_w, rew_w, _, _ = wrapped.step(actions)
        np.testing.assert_array_equal(obs_s, obs_w[0])
        assert rew_s == pytest.approx(float(rew_w[0]), rel=1e-6)


def test_residual_agent_trains_ships_its_base_on_the_card_and_scores_as_it(tmp_path, beam_run):
    """ahc-train with the residual section: the card names the base; ahc-eval's loader adds the
    base's command. With the actor frozen (critic warm-up past the run) the correction is the zero
    warm start, so the agent scores as the stepped base exactly."""
    from train.cli import main

    cfg = read_yaml(HYPERPARAMS_DIR / "ppo-residual.yml")
    cfg["AHC-v0"].update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    cfg["ahc-train"]["critic_warmup"] = 10_000
    cfg["ahc-train"]["residual"] = {"base": "lqg", "scale": 0.1}  # the same path, without the QP's time
    conf = tmp_path / "ppo-residual.yml"
    conf.write_text(yaml.safe_dump(cfg))
    rc = main(["--algo", "ppo", "--config", str(conf), "--timesteps", "128", "--out", str(tmp_path), "--name", "res",
               "--eval-seeds", "1", "--eval-scored-s", "5", "--quiet"])
    assert rc == 0
    zip_path = tmp_path / "res.zip"
    card = json.loads(zip_path.with_suffix(".json").read_text())
    assert card["residual"] == {"base": "lqg", "scale": 0.1} and card["env_kwargs"]["command_scale"] == 20.0
    policy = resolve_policy(str(zip_path))
    assert isinstance(policy.obj, ResidualPolicy) and policy.knowledge == "causal"
    agent = run_learned(policy, [beam_run])[0]
    base = run_learned(as_policy(StepperPolicy(baselines.make("lqg"), {"command_scale": 20.0})), [beam_run])[0]
    assert agent.metrics["heave_compensation_pct"] == base.metrics["heave_compensation_pct"]
    with pytest.raises(ValueError, match="is a correction on 'lqg'"):
        load_agent(zip_path).predict(np.zeros((1, 10), dtype=np.float32))


def test_a_correction_for_one_motion_sensor_leaves_the_base_alone_under_another():
    """An agent per sensing configuration: ``mru`` on the residual restricts the correction to
    that sensor; under the other the runner gets the base alone (one policy per batch: the
    leaderboard batches episodes of one sensor together)."""
    kwargs = {"command_scale": 20.0}
    policy = ResidualPolicy(_Constant(0.3), "ff-pd", 0.1, kwargs, mru="realistic")
    assert policy.for_config(AHCConfig.from_kwargs(mru="realistic", **kwargs)) is policy
    assert isinstance(policy.for_config(AHCConfig.from_kwargs(**kwargs)), StepperPolicy)
    runs = prepare([get_scenario("moderate"), get_scenario("mru-moderate")], seed=2, scored_s=20.0)
    entry = as_policy(policy)
    restricted = {r.scenario: r.metrics["heave_compensation_pct"] for r in run_learned(entry, runs)}
    base = {r.scenario: r.metrics["heave_compensation_pct"]
            for r in run_learned(as_policy(StepperPolicy(baselines.make("ff-pd"), kwargs)), runs)}
    everywhere = {r.scenario: r.metrics["heave_compensation_pct"]
                  for r in run_learned(as_policy(ResidualPolicy(_Constant(0.3), "ff-pd", 0.1, kwargs)), runs)}
    assert restricted["moderate"] == base["moderate"] != everywhere["moderate"]
    assert restricted["mru-moderate"] == everywhere["mru-moderate"] != base["mru-moderate"]
    with pytest.raises(ValueError, match=r"residual mru must be one of \['ideal', 'realistic'\]"):
        check_residual({"base": "lqg", "scale": 0.1, "mru": "good"}, "card")
    from train.wrappers import ResidualVecEnv

    mixed = {"randomize": {"mru": ["ideal", "realistic"]}}
    with pytest.raises(ValueError, match="every training episode must have it"):
        ResidualVecEnv(make_sb3_vec_env(1, seed=0, **mixed), "ff-pd", 0.1, AHCConfig.from_kwargs(**mixed), mru="realistic")


def test_linear_search_writes_a_residual_agent_that_acts_as_its_gains(tmp_path):
    """A tiny search (lqg base for speed): the saved agent, loaded as ahc-eval loads it, scores as
    the ResidualPolicy of the gains it found; its card names the method and the sensor."""
    from train.linear_search import LinearCorrection, main

    cfg = read_yaml(HYPERPARAMS_DIR / "ppo-residual-mru.yml")
    cfg["ahc-train"]["residual"]["base"] = "lqg"
    cfg["AHC-v0"]["env_kwargs"]["randomize"] = {"hs_m": [2.0, 3.0], "mru": ["realistic"]}
    conf = tmp_path / "mru.yml"
    conf.write_text(yaml.safe_dump(cfg))
    rc = main(["--config", str(conf), "--inputs", "net_heave_velocity", "--episodes", "1", "--scored-s", "10",
               "--evals", "4", "--out", str(tmp_path), "--name", "lin"])
    assert rc == 0
    card = json.loads((tmp_path / "lin.json").read_text())
    assert card["residual"] == {"base": "lqg", "scale": 1.0, "mru": "realistic"}
    assert card["training"]["method"].startswith("linear-search") and card["training"]["search"]["evals"] <= 4
    gains = np.array(card["training"]["search"]["gains"])
    run = prepare([get_scenario("mru-moderate")], seed=1, scored_s=10.0)
    loaded = run_learned(resolve_policy(str(tmp_path / "lin.zip")), run)[0]
    direct = ResidualPolicy(LinearCorrection(np.array([5]), gains), "lqg", 1.0, {"command_scale": 20.0}, mru="realistic")
    # the same law; the network computes it in float32
    assert loaded.metrics["heave_compensation_pct"] == pytest.approx(
        run_learned(as_policy(direct), run)[0].metrics["heave_compensation_pct"], abs=1e-4)
    with pytest.raises(ValueError, match="draw their motion sensor from a mix"):
        direct.for_config(AHCConfig.from_kwargs(randomize={"mru": ["ideal", "realistic"]}))
    assert main(["--config", str(conf), "--inputs", "colour", "--out", str(tmp_path)]) == 2
