"""Issue 13's inputs: the payload error, frame history, physical scales, sensing randomisation,
the ff-pd warm start, the critic warm-up and the shipped agents' bounded response."""

from __future__ import annotations

import numpy as np
import pytest

from ahc_env.agent_card import load_agent, shipped_agents
from ahc_env.envs import AHCEnv
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import N_MEASUREMENTS, OBS_NAMES, observation_names, observation_scales
from ahc_env.envs.episode import draw_episode
from ahc_env.plant import WinchParams
from baselines.ff_pd import FFPDController
from eval.harness import run
from eval.scenarios import get_scenario
from train.config import parse_ahc_section

SHORT = {"episode_s": 20.0}
ERROR = OBS_NAMES.index("payload_error")


def test_payload_error_is_payload_estimate_minus_setpoint():
    env = AHCEnv(setpoint_step=(1.0, 10.0, 0.7), **SHORT)
    env.reset(seed=3)
    for _ in range(60):
        obs, *_ = env.step(np.array([0.1]))
        p, s = obs[OBS_NAMES.index("payload_estimate")], obs[OBS_NAMES.index("setpoint")]
        assert obs[ERROR] == pytest.approx(float(p) - float(s), abs=1e-6)
    assert s == pytest.approx(0.7)


@pytest.mark.parametrize("sim_dt,tolerance_m", [(1e-3, 1e-6), (0.05, 1e-3)])
def test_odometer_reads_the_rope_without_the_encoder_noise(sim_dt, tolerance_m):
    """The odometer (rope speed integrated by the trapezoidal rule at the plant step) against the
    rope length of the exact discretisation (``info``): within float32 at 1 ms, within the rule's
    error at 50 ms; the encoder's noise (0.2 m here) does not enter it."""
    env = AHCEnv(episode_s=60.0, sea_state="rough", noise="high", sim_dt=sim_dt)
    obs, _ = env.reset(seed=1)
    odometer, error = OBS_NAMES.index("rope_odometer"), OBS_NAMES.index("payload_error_odometer")
    off, noise = [], []
    for _ in range(1000):
        action = np.clip(-obs[5] / 1.125 - 0.5 * obs[error], -1.0, 1.0)
        obs, _, _, _, info = env.step(np.array([action], dtype=np.float32))
        off.append(float(obs[odometer]) - info["rope"])
        noise.append(float(obs[OBS_NAMES.index("rope_measured")]) - info["rope"])
        expected = float(obs[OBS_NAMES.index("net_heave")]) + float(obs[odometer]) - float(obs[OBS_NAMES.index("setpoint")])
        assert obs[error] == pytest.approx(expected, abs=1e-6)
    assert max(map(abs, off)) < tolerance_m
    assert np.std(noise) > 0.1


def test_obs_history_stacks_frames_oldest_first():
    one, three = AHCEnv(**SHORT), AHCEnv(obs_history=3, **SHORT)
    o1, _ = one.reset(seed=5)
    o3, _ = three.reset(seed=5)
    m = N_MEASUREMENTS
    assert o3.shape == (3 * m,) and three.observation_space.shape == (3 * m,)
    for j in range(3):  # before the start the frames repeat the first
        np.testing.assert_array_equal(o3[j * m:(j + 1) * m], o1)
    frames = [o1]
    for k in range(5):
        a = np.array([0.2 * np.sin(k)])
        o1, *_ = one.step(a)
        o3, *_ = three.step(a)
        frames.append(o1)
        np.testing.assert_array_equal(o3.reshape(3, m), np.array(frames[-3:] if len(frames) >= 3 else
                                                                 [frames[0]] * (3 - len(frames)) + frames))
    names = three.observation_names
    assert names[:m] == tuple(f"{n}@t-2" for n in OBS_NAMES) and names[-m:] == OBS_NAMES


def test_scales_and_bounds_follow_the_layout():
    c = AHCConfig.from_kwargs(obs_history=2, preview_steps=3)
    assert observation_scales(c).shape == (2 * N_MEASUREMENTS + 3,) == (len(observation_names(c)),)
    assert observation_scales(c)[ERROR] == 0.1 and observation_scales(c)[N_MEASUREMENTS + ERROR] == 0.1
    with pytest.raises(ValueError, match="obs_history"):
        AHCConfig.from_kwargs(obs_history=0)


def test_randomised_sensing_draws_each_choice_and_keeps_the_other_draws():
    choices = {"noise": [None, "low", "high"], "mru": ["ideal", "realistic"], "spreading_s": [None, 10.0]}
    c = AHCConfig.from_kwargs(randomize={"hs_m": (1.0, 6.0), **choices}, **SHORT)
    plain = AHCConfig.from_kwargs(randomize={"hs_m": (1.0, 6.0)}, sim_dt=c.sim_dt, **SHORT)
    assert c.sim_dt == 0.01  # a noisy or non-ideal option among the choices steps the plant finely
    seen = {"noise": set(), "mru": set(), "spread": set()}
    for s in range(40):
        ep = draw_episode(c, np.random.SeedSequence(s))
        ref = draw_episode(plain, np.random.SeedSequence(s))
        assert ep.sea == ref.sea  # the choices draw after the ranges: same sea state per seed
        seen["noise"].add(round(float(np.std(ep.noise)), 6) > 0)
        seen["mru"].add(ep.mru_output is not None)
        seen["spread"].add(ep.heave_scale_m != ref.heave_scale_m)
        again = draw_episode(c, np.random.SeedSequence(s))
        np.testing.assert_array_equal(ep.mru, again.mru)
    assert all(v == {True, False} for v in seen.values()), seen


@pytest.mark.parametrize("bad, match", [
    ({"noise": "high"}, r"randomize\['noise'\] must be a non-empty list"),
    ({"mru": ["bogus"]}, "mru must be one of"),
    ({"spreading_s": [-1.0]}, "spreading_s"),
    ({"colour": [1]}, "unknown key 'colour'"),
])
def test_randomised_sensing_refuses_bad_choices(bad, match):
    with pytest.raises(ValueError, match=match):
        AHCConfig.from_kwargs(randomize=bad)


def test_ahc_train_section_is_checked():
    assert parse_ahc_section(None, "f") == {"obs_scaling": None, "warm_start": None, "odd_policy": None,
                                            "critic_warmup": None, "eval_freq": None, "residual": None,
                                            "distill": None, "action_boost": None, "pathwise": None,
                                            "command_reach": None}
    assert parse_ahc_section({"critic_warmup": 10}, "f")["critic_warmup"] == 10
    assert parse_ahc_section({"critic_warmup": 0, "eval_freq": 25000}, "f")["eval_freq"] == 25000
    for bad, match in (({"warm_start": "lqg"}, "warm_start must be one of"), ({"x": 1}, "unknown key 'x'"),
                       ({"critic_warmup": -1}, "critic_warmup must be a whole number"),
                       ({"eval_freq": 0}, r"eval_freq must be a whole number >= 1"),
                       ({"eval_freq": 2.5}, "eval_freq must be a whole number"),
                       ({"obs_scaling": "stats"}, "obs_scaling must be one of"),
                       ({"odd_policy": "yes"}, "odd_policy must be one of")):
        with pytest.raises(ValueError, match=match):
            parse_ahc_section(bad, "f")


def _warm_started_ppo(env_kwargs):
    import torch
    from stable_baselines3 import PPO

    from train.config import load_hyperparams
    from train.train import make_train_env, physical_normalizer
    from train.policies import make_odd, set_policy_normalization
    from train.warm_start import apply_warm_start

    torch.set_num_threads(1)
    cfg = load_hyperparams("ppo")
    cfg.env_kwargs = {**cfg.env_kwargs, **env_kwargs}
    model = PPO(cfg.policy, make_train_env(cfg, 1, 0), device="cpu", n_steps=64, batch_size=64,
                policy_kwargs=cfg.algo_kwargs["policy_kwargs"])
    set_policy_normalization(model.policy, physical_normalizer(cfg.env_kwargs))
    make_odd(model)
    apply_warm_start(model, "ff-pd", AHCConfig.from_kwargs(**cfg.env_kwargs))
    return model, cfg


def test_warm_start_is_ff_pd_through_the_env():
    """The warm-started policy, stepped through the env core, scores as ``ff-pd`` through the
    baselines' own causal loop (an independent path: its own sampling and law)."""
    model, cfg = _warm_started_ppo({"obs_history": 2})
    scenario = get_scenario("moderate")
    interface = {k: cfg.env_kwargs[k] for k in ("control_dt", "obs_history")}
    agent = run(model, scenario, seed=0, scored_s=200.0, name="warm", agent_kwargs=interface, knowledge="causal")
    classical = run(FFPDController(), scenario, seed=0, scored_s=200.0)
    a, b = agent.score.heave_compensation_pct, classical.score.heave_compensation_pct
    assert b > 99.0 and a == pytest.approx(b, abs=0.05)


def test_warm_start_needs_the_physical_scaling():
    from stable_baselines3 import PPO

    from train.config import load_hyperparams
    from train.train import make_train_env
    from train.warm_start import apply_warm_start

    cfg = load_hyperparams("ppo")
    model = PPO(cfg.policy, make_train_env(cfg, 1, 0), device="cpu", n_steps=64, batch_size=64,
                policy_kwargs=cfg.algo_kwargs["policy_kwargs"])
    with pytest.raises(ValueError, match="physical scaling"):
        apply_warm_start(model, "ff-pd", AHCConfig.from_kwargs(**cfg.env_kwargs))


def test_critic_warmup_freezes_the_actor_only(tmp_path):
    import torch

    from train.warm_start import CriticWarmup

    model, cfg = _warm_started_ppo({"episode_s": 10.0})
    actor = model.policy.action_net.weight.detach().clone()
    critic = model.policy.value_net.weight.detach().clone()
    model.learn(128, callback=CriticWarmup(10_000))
    assert torch.equal(model.policy.action_net.weight, actor)
    assert not torch.equal(model.policy.value_net.weight, critic)
    model.learn(128, callback=CriticWarmup(0), reset_num_timesteps=False)
    assert not torch.equal(model.policy.action_net.weight, actor)
    assert model.policy.action_net.bias.item() == 0.0  # the odd head's bias is fixed, warm-up or not


def test_odd_policy_is_odd_and_needs_bias_free_extractors():
    import torch

    from stable_baselines3 import PPO

    from train.policies import make_odd

    model, _ = _warm_started_ppo({})
    with torch.no_grad():  # a nonlinear part, as training gives it
        for p in model.policy.pi_features_extractor.parameters():
            p.add_(0.3 * torch.randn_like(p))
        model.policy.action_net.weight.add_(0.1)
    x = torch.randn(32, model.observation_space.shape[0])
    mean = lambda obs: model.policy.get_distribution(obs).distribution.mean  # noqa: E731
    torch.testing.assert_close(mean(-x), -mean(x))
    biased = PPO("MlpPolicy", model.env, device="cpu", n_steps=64, batch_size=64, policy_kwargs=dict(
        features_extractor_class=type(model.policy.pi_features_extractor), net_arch=dict(pi=[], vf=[8])))
    with pytest.raises(ValueError, match="bias=False"):
        make_odd(biased)


@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_symmetric_extractor_is_odd_with_biases(activation):
    """``symmetric=True`` makes a biased MLP's features odd (what ``odd_policy`` needs), while
    the same MLP unsymmetrised is not odd and is refused."""
    import gymnasium as gym
    import torch

    from train.policies import SkipMlpExtractor

    space = gym.spaces.Box(-1.0, 1.0, (6,))
    x = torch.randn(16, 6)
    for symmetric in (True, False):
        torch.manual_seed(0)
        ex = SkipMlpExtractor(space, hidden=(8, 8), bias=True, activation=activation, symmetric=symmetric)
        with torch.no_grad():
            for layer in ex.mlp:
                if isinstance(layer, torch.nn.Linear):
                    layer.bias.normal_()
            odd_error = (ex(x) + ex(-x)).abs().max().item()
        assert ex.is_odd() is symmetric
        assert (odd_error < 1e-6) is symmetric
    assert SkipMlpExtractor(space, hidden=(4,), bias=False).is_odd()
    assert not SkipMlpExtractor(space, hidden=(4,), bias=False, activation="relu").is_odd()
    with pytest.raises(ValueError, match="activation must be one of"):
        SkipMlpExtractor(space, activation="sigmoid")


#: A physically plausible change of each measurement (its unit as observed): a metre of rope,
#: payload or offset, a 0.5 m/s heave rate, 0.5 m/s^2, a fifth of the swash or of full speed.
PLAUSIBLE = {"rope_measured": 1.0, "swash_angle": 0.2, "pressure": 0.1, "rope_speed": 0.2, "net_heave": 1.0,
             "net_heave_velocity": 0.5, "net_heave_acceleration": 0.5, "payload_estimate": 1.0, "setpoint": 1.0,
             "payload_error": 1.0, "rope_odometer": 1.0, "payload_error_odometer": 1.0}
#: The inputs that enter the payload's error on the odometer one for one (``net_heave +
#: rope_odometer - setpoint``), with their sign there: a lone metre of any of them must not move
#: the action the wrong way (against the correction), and may move it by more than half its range.
#: The error is derived from the other inputs, so a lone metre of it is off the observation's
#: manifold: the teacher, which computes the error from its terms, answers it with 0 (the students
#: read it, and once the forecast is fitted answer it at full command).
PAYLOAD_ERROR_TERMS = {"payload_error_odometer": 1.0, "rope_odometer": 1.0, "setpoint": -1.0}
#: Payload errors as physics makes them, each a metre (every reading that moves with it moves
#: together): a setpoint step of +1 m (the setpoint, and both errors the other way: the payload
#: has not moved yet), and a rope a metre longer (both rope readings, the payload's estimate and
#: both errors). The stepped teacher answers the second at or near full command once its predictor
#: is fitted (0.69-1.0 of the action), and with its ``ff-pd`` fallback's 0.178 before.
CONSISTENT_MOVES = {
    "setpoint step": {"setpoint": 1.0, "payload_error": -1.0, "payload_error_odometer": -1.0},
    "rope a metre longer": {"rope_measured": 1.0, "rope_odometer": 1.0, "payload_estimate": 1.0,
                            "payload_error": 1.0, "payload_error_odometer": 1.0},
}


def newest_frame_move(config: AHCConfig, move: dict[str, float]) -> np.ndarray:
    """The observation-sized vector that moves the newest frame's inputs by ``move`` (name: size)."""
    names = observation_names(config)  # the newest frame's names carry no "@t-k"
    out = np.zeros(len(names), dtype=np.float32)
    for key, size in move.items():
        out[names.index(key)] = size
    return out


@pytest.mark.parametrize("name", sorted(shipped_agents()))
def test_shipped_agents_respond_boundedly_to_each_input(name):
    """Each input of the newest frame moved alone by a plausible amount moves the action by at
    most half its range and its normalised value by at most the clip: no input can be a
    full-scale kick. The payload error's terms (:data:`PAYLOAD_ERROR_TERMS`) are the exception:
    there the action must move the correcting way every time. And each payload error as physics
    makes it (:data:`CONSISTENT_MOVES`) must move the action the correcting way, every time, by
    at least half of what the ``ff-pd`` law answers it with (its weights on the moved inputs): the
    agent answers the error rather than ignoring it. Probed every 2 s over 80 s: the first 30 s,
    before the forecast's first fit, and the operation the score reads after it. (At most the
    range needs no check: ``predict`` clips.)"""
    from train.warm_start import ff_pd_observation_weights

    agent = load_agent(name)
    config = AHCConfig.from_kwargs(**agent.env_kwargs)
    env = AHCEnv(**{**agent.env_kwargs, "episode_s": 90.0, "noise": "low"})
    obs, _ = env.reset(seed=11)
    history = int(agent.env_kwargs.get("obs_history", 1))
    newest = (history - 1) * N_MEASUREMENTS
    weights = ff_pd_observation_weights(config)
    moves = {label: newest_frame_move(config, move) for label, move in CONSISTENT_MOVES.items()}
    ff_pd_answer = {label: float(weights @ move) for label, move in moves.items()}  # the correcting way, signed
    worst, wrong_way, weakest = {}, [], dict.fromkeys(moves, np.inf)  # weakest: the agent's answer over ff-pd's
    for k in range(1600):
        action, _ = agent.predict(obs, deterministic=True)
        if k % 40 == 39:
            for j, key in enumerate(OBS_NAMES):
                for sign in (1.0, -1.0):
                    moved = obs.copy()
                    moved[newest + j] += sign * PLAUSIBLE[key]
                    changed, _ = agent.predict(moved, deterministic=True)
                    delta = float(changed[0]) - float(action[0])
                    worst[key] = max(worst.get(key, 0.0), abs(delta))
                    if key in PAYLOAD_ERROR_TERMS and delta * sign * PAYLOAD_ERROR_TERMS[key] > 0:
                        wrong_way.append((k, key, sign, delta))
            for label, move in moves.items():
                for sign in (1.0, -1.0):
                    changed, _ = agent.predict(obs + sign * move, deterministic=True)
                    answer = sign * (float(changed[0]) - float(action[0])) / ff_pd_answer[label]
                    weakest[label] = min(weakest[label], answer)
        obs, *_ = env.step(action)
    assert set(worst) == set(OBS_NAMES)
    assert max(v for key, v in worst.items() if key not in PAYLOAD_ERROR_TERMS) <= 1.0, worst
    assert not wrong_way, wrong_way
    # ff-pd commands at least 3 per metre of either error (3.56): a ratio to it means something
    assert min(abs(v) for v in ff_pd_answer.values()) * config.command_scale > 3.0, ff_pd_answer
    assert min(weakest.values()) >= 0.5, (weakest, ff_pd_answer)
    scales = observation_scales(config)[newest:newest + N_MEASUREMENTS]
    assert all(PLAUSIBLE[key] / scales[j] <= 10.0 for j, key in enumerate(OBS_NAMES))


def test_the_teacher_answers_the_payload_error_from_its_terms():
    """Why the consistent moves: the stepped teacher of the shipped agent reads the payload error
    from its terms, so a lone metre of ``payload_error_odometer`` leaves its command as it was,
    while a rope a metre longer moves it the correcting way by at least half the action (its MPC
    acting: after the predictor's first fit at 30 s)."""
    import copy

    import baselines
    from baselines.observation_stepper import CausalStepper

    agent = load_agent("ppo")
    # The teacher at the command scale the agent was distilled at (before its reach was widened)
    trained = {**agent.env_kwargs,
               "command_scale": agent.card["training"].get("command_reach", {}).get("scale_from",
                                                                                  agent.env_kwargs["command_scale"])}
    config = AHCConfig.from_kwargs(**trained)
    env = AHCEnv(**{**trained, "episode_s": 60.0})
    obs, _ = env.reset(seed=11)
    teacher = CausalStepper(baselines.make(agent.card["training"]["distill"]["teacher"]), config, 1)
    for _ in range(800):
        action = teacher.action(obs[None])
        obs, *_ = env.step(action.astype(np.float32))
    lone = obs + newest_frame_move(config, {"payload_error_odometer": 1.0})
    rope = obs + newest_frame_move(config, CONSISTENT_MOVES["rope a metre longer"])
    now, after_lone, after_rope = (float(copy.deepcopy(teacher).action(o[None])[0]) for o in (obs, lone, rope))
    assert after_lone == now
    assert now - after_rope > 0.5


def test_nominal_winch_designs_the_warm_start():
    """The warm start's gains come from the nominal winch, never the scenario's."""
    from train.warm_start import ff_pd_observation_weights

    c = AHCConfig.from_kwargs(payload_mass=2000.0, winch={"viscous_friction": 1.3e4})
    np.testing.assert_array_equal(ff_pd_observation_weights(c), ff_pd_observation_weights(AHCConfig.from_kwargs()))
    heavy = WinchParams().with_overrides(swash_time_constant_s=2.0)
    assert not np.array_equal(ff_pd_observation_weights(c, heavy), ff_pd_observation_weights(c))


def test_the_card_interface_keeps_the_forecast_and_the_frames():
    """An agent trained on the predictor's forecast or on stacked frames is scored with them
    (the card's interface carries ``preview`` and ``obs_history``) and stays causal."""
    from eval.policies import INTERFACE_KWARGS
    from train.train import INTERFACE_KEYS, interface_kwargs, interface_knowledge

    assert set(INTERFACE_KEYS) <= set(INTERFACE_KWARGS)
    forecast = interface_kwargs({"preview_steps": 4, "preview_dt": 0.25, "preview": "predicted", "obs_history": 3,
                                 "sea_state": "rough"})
    assert forecast == {"control_dt": 0.05, "command_scale": 5.0, "preview_steps": 4, "preview_dt": 0.25,
                        "preview": "predicted", "obs_history": 3}
    assert interface_knowledge(forecast) == "causal"
    assert interface_knowledge(interface_kwargs({"preview_steps": 4})) == "preview"
    assert interface_kwargs({}) == {"control_dt": 0.05, "command_scale": 5.0, "preview_steps": 0, "preview_dt": 0.5}
