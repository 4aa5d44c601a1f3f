"""AHC-v0: gymnasium and SB3 conformance, reproducibility, batching, bad input, rewards."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ahc_env  # noqa: F401  (registers AHC-v0)
from ahc_env.envs.core import N_MEASUREMENTS
from ahc_env.envs import AHCEnv
from ahc_env.envs.vector import AHCVectorEnv
from ahc_env.metrics import heave_compensation_pct, rms

SHORT = {"episode_s": 20.0, "record_s": 200.0}


def test_gymnasium_env_checker_passes_with_warnings_as_errors():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("AHC-v0", **SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_sb3_env_checker_passes_with_warnings_as_errors():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(AHCEnv(**SHORT), warn=True)


def test_reset_is_bit_for_bit_reproducible_and_seeds_differ():
    def rollout(seed):
        env = gym.make("AHC-v0", noise="high", disturbance="paper", **SHORT)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(100):
            obs, reward, *_ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
            out.append(np.append(obs, reward))
        return np.concatenate(out)

    a, b, c = rollout(3), rollout(3), rollout(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_episode_truncates_at_episode_s_and_info_is_plain_floats():
    env = gym.make("AHC-v0", episode_s=2.0, record_s=100.0, control_dt=0.1)
    _, info = env.reset(seed=0)
    keys = {"t", "z_winch", "rope", "payload", "u", "x_p", "reference"}
    assert set(info) == keys
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(1, np.float32))
        steps += 1
        assert not terminated
        assert all(type(info[k]) is float for k in keys)
    assert steps == 20 and info["t"] == pytest.approx(2.0)
    assert info["payload"] == pytest.approx(info["z_winch"] + info["rope"])
    assert info["reference"] == -info["z_winch"]


def test_plant_starts_at_rest_and_payload_starts_with_the_sea():
    env = AHCEnv(**SHORT)
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(env.plant_state, np.zeros(4))
    assert info["payload"] == info["z_winch"] != 0.0
    assert obs[4] == np.float32(info["z_winch"])


def test_action_maps_linearly_to_command():
    env = AHCEnv(command_scale=3.0, **SHORT)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5], np.float32))
    assert info["u"] == pytest.approx(1.5)
    assert env.command_scale == 3.0
    _, _, _, _, info = env.step(np.array([7.0], np.float32))  # outside the box: clipped
    assert info["u"] == pytest.approx(3.0)


def test_zero_action_reward_matches_metric():
    # With the winch idle the payload moves with the ship: mean reward = -(rms z / sigma)^2.
    env = AHCEnv(episode_s=200.0, command_penalty=0.0)
    env.reset(seed=2)
    rewards, z, payload = [], [], []
    for _ in range(4000):
        _, r, _, _, info = env.step(np.zeros(1, np.float32))
        rewards.append(r)
        z.append(info["z_winch"])
        payload.append(info["payload"])
    sigma = env.episode.heave_scale_m
    assert -np.mean(rewards) == pytest.approx((rms(np.array(z)) / sigma) ** 2, rel=1e-9)
    # An idle winch at rest pays out no rope: the payload is the net heave, exactly.
    np.testing.assert_array_equal(payload, z)


@pytest.mark.parametrize("gain, lag_rad", [(1.0, 0.0), (1.0, 0.3), (0.8, 0.1), (0.5, 1.2)])
def test_heave_compensation_of_a_lagging_compensator_has_closed_form(gain, lag_rad):
    # z = sin(w t), rope = -gain sin(w t - lag): over whole periods
    # rms(payload) / rms(z) = sqrt(1 - 2 gain cos(lag) + gain^2), so the compensation is
    # 100 (1 - that), computed here without the metric.
    w, n = 2.0 * np.pi / 8.0, 8000
    t = np.arange(n) * (8.0 * 25 / n)  # 25 whole periods of 8 s
    z = 0.7 * np.sin(w * t)
    payload = z - gain * 0.7 * np.sin(w * t - lag_rad)
    expected = 100.0 * (1.0 - np.sqrt(1.0 - 2.0 * gain * np.cos(lag_rad) + gain**2))
    assert heave_compensation_pct(z, payload) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_feedforward_on_mru_compensates():
    # A simple causal feedforward from the MRU velocity already cancels most of the heave:
    # the env's plant, signals and payload bookkeeping line up.
    env = AHCEnv(episode_s=200.0, control_dt=0.01, sim_dt=0.01, command_scale=20.0)
    obs, info = env.reset(seed=5)
    z, payload = [], []
    x_p_target_prev = 0.0
    for _ in range(20000):
        speed = env.episode.winch.max_rope_speed_m_s
        x_p_target = -obs[5] / speed
        # u = x_p + Tw x_p' turns the swash lag into the wanted angle; plus a position loop
        u = x_p_target + (x_p_target - x_p_target_prev) / 0.01 - 2.0 * obs[7]
        x_p_target_prev = x_p_target
        obs, _, terminated, truncated, info = env.step(np.array([u / 20.0], np.float32))
        z.append(info["z_winch"])
        payload.append(info["payload"])
        if terminated or truncated:
            break
    z, payload = np.array(z[6000:]), np.array(payload[6000:])
    assert heave_compensation_pct(z, payload) > 80.0


def test_terminates_when_the_rope_runs_off_the_drum():
    env = AHCEnv(rope_travel_m=1.0, **SHORT)
    env.reset(seed=0)
    for _ in range(400):
        obs, _, terminated, truncated, info = env.step(np.ones(1, np.float32))
        assert env.observation_space.contains(obs)
        if terminated:
            break
    assert terminated and not truncated and abs(info["rope"]) > 1.0


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.floats(-1.0, 1.0, width=32), min_size=1, max_size=60), st.integers(0, 2**31))
def test_any_action_sequence_keeps_observations_inside_the_space(actions, seed):
    env = AHCEnv(noise="high", disturbance="paper", rope_travel_m=3.0, **SHORT)
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions * 5:
        obs, reward, terminated, truncated, _ = env.step(np.array([a], np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise(bad):
    env = AHCEnv(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad], np.float32))


@pytest.mark.parametrize("action", [np.zeros(2), np.zeros((1, 1)), np.zeros(()), "up"])
def test_wrong_action_shapes_raise(action):
    env = AHCEnv(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


@pytest.mark.parametrize(
    "kwargs, words",
    [({"sea_state": "stormy"}, ["sea_state", "moderate"]),
     ({"episode_s": -1.0}, ["episode_s"]),
     ({"control_dt": 0.0}, ["control_dt"]),
     ({"control_dt": 0.05, "sim_dt": 0.03}, ["control_dt", "sim_dt"]),
     ({"noise": "medium"}, ["noise", "high", "low"]),
     ({"disturbance": "storm"}, ["disturbance", "paper"]),
     ({"payload_mass": -5.0}, ["payload_mass"]),
     ({"winch": {"bulk_modulus": 1e9}}, ["bulk_modulus_pa"]),
     ({"randomize": {"wind": (0, 1)}}, ["randomize", "hs_m"]),
     ({"randomize": {"hs_m": (3, 1)}}, ["hs_m", "low <= high"]),
     ({"preview_steps": -1}, ["preview_steps"])],
)
def test_bad_kwargs_raise_value_error_naming_allowed_values(kwargs, words):
    with pytest.raises(ValueError) as err:
        gym.make("AHC-v0", **kwargs)
    for word in words:
        assert word in str(err.value)


def test_own_vessel_and_crane(reference_rao_path):
    env = AHCEnv(rao=str(reference_rao_path), crane={"y_m": 10.0}, **SHORT)
    env.reset(seed=0)
    kcs = AHCEnv(**SHORT)
    kcs.reset(seed=0)
    assert env.episode.heave_scale_m != kcs.episode.heave_scale_m
    with pytest.raises(ValueError, match="rao"):
        AHCEnv(rao=42)
    with pytest.raises(ValueError, match="crane"):
        AHCEnv(crane={"height": 3.0})


def test_unsupported_render_mode_raises():
    with pytest.raises(ValueError, match="rgb_array"):
        AHCEnv(render_mode="human")


def test_preview_option_adds_future_reference():
    env = AHCEnv(preview_steps=4, preview_dt=0.5, **SHORT)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (N_MEASUREMENTS + 4,) and env.observation_names[-1] == "preview_4"
    z = env.episode.net_heave
    np.testing.assert_allclose(obs[N_MEASUREMENTS:], z.evaluate(np.array([0.5, 1.0, 1.5, 2.0])), atol=1e-6)
    for _ in range(10):  # 0.5 s later, the first preview sample is now the current heave
        obs, *_ = env.step(np.zeros(1, np.float32))
    assert obs[4] == pytest.approx(z.evaluate(0.5), abs=1e-6)


def test_setpoint_step_moves_the_target():
    env = AHCEnv(episode_s=4.0, record_s=100.0, setpoint_step=(1.0, 3.0, 1.0), command_penalty=0.0)
    obs, info = env.reset(seed=0)
    assert obs[8] == 0.0 and info["reference"] == -info["z_winch"]
    for _ in range(20):
        obs, reward, _, _, info = env.step(np.zeros(1, np.float32))
    assert obs[8] == 1.0 and info["reference"] == pytest.approx(1.0 - info["z_winch"])
    sigma = env.episode.heave_scale_m
    assert reward == pytest.approx(-((info["payload"] - 1.0) / sigma) ** 2)
    with pytest.raises(ValueError, match="setpoint_step"):
        AHCEnv(setpoint_step=(5.0, 1.0, 1.0))


def test_domain_randomisation_varies_conditions_per_reset():
    env = AHCEnv(randomize={"hs_m": (1.5, 5.9), "tp_s": (6, 12), "heading_deg": (90, 180),
                            "payload_mass_kg": (500, 2000)}, **SHORT)
    env.reset(seed=0)
    seen = set()
    for _ in range(4):
        env.reset()
        ep = env.episode
        assert 1.5 <= ep.sea.hs_m <= 5.9 and 6 <= ep.sea.tp_s <= 12 and 90 <= ep.heading_deg <= 180
        assert 500 <= ep.winch.payload_mass_kg <= 2000
        seen.add((ep.sea.hs_m, ep.winch.payload_mass_kg))
    assert len(seen) == 4


def test_randomised_setpoint_steps():
    env = AHCEnv(randomize={"setpoint_m": (-1.0, 1.0)}, **SHORT)
    env.reset(seed=0)
    steps = []
    for _ in range(12):
        env.reset()
        sp = env.episode.setpoint
        steps.append(float(np.max(np.abs(sp))))
        assert np.all((sp == 0) | (sp == sp[np.argmax(np.abs(sp))]))  # one step of one height
    assert 0.0 in steps and any(0 < h <= 1.0 for h in steps)


def test_disturbance_and_noise_options_change_the_right_signals():
    base = AHCEnv(sim_dt=0.01, **SHORT)
    noisy = AHCEnv(noise="high", sim_dt=0.01, **SHORT)
    disturbed = AHCEnv(disturbance="paper", sim_dt=0.01, **SHORT)
    outs = []
    for env in (base, noisy, disturbed):
        obs, _ = env.reset(seed=9)
        for _ in range(100):
            obs, _, _, _, info = env.step(np.full(1, 0.1, np.float32))
        outs.append((obs.copy(), info["rope"], info["z_winch"]))
    (o0, r0, z0), (o1, r1, z1), (o2, r2, z2) = outs
    assert z0 == z1 == z2  # the sea is the same: each part has its own seed
    assert r0 == r1 and o0[0] != o1[0]  # noise reaches the measurement only
    assert r2 != r0  # the disturbance moves the rope


def test_render_rgb_array():
    env = gym.make("AHC-v0", render_mode="rgb_array", **SHORT)
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros(1, np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 5  # something is drawn


def test_vector_env_matches_single_envs():
    n, seed = 4, 10
    venv = gym.make_vec("AHC-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        noise="low", disturbance="paper", episode_s=3.0, record_s=100.0)
    assert isinstance(venv.unwrapped, AHCVectorEnv)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (130, n, 1)).astype(np.float32)
    obs, _ = venv.reset(seed=seed)
    v_obs, v_rew, v_done = [obs], [], []
    for a in actions:
        obs, rew, term, trunc, _ = venv.step(a)
        v_obs.append(obs)
        v_rew.append(rew)
        v_done.append(term | trunc)
    for i in range(n):
        env = gym.make("AHC-v0", noise="low", disturbance="paper", episode_s=3.0, record_s=100.0)
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs, v_obs[0][i])
        needs_reset = False
        for t, a in enumerate(actions):
            if needs_reset:  # NEXT_STEP autoreset: the vector env resets on this step
                obs, _ = env.reset()
                reward, done = 0.0, False
            else:
                obs, reward, term, trunc, _ = env.step(a[i])
                done = term or trunc
            np.testing.assert_array_equal(obs, v_obs[t + 1][i])
            assert reward == v_rew[t][i] and done == v_done[t][i]
            needs_reset = done
    assert np.any(np.array(v_done))  # the autoreset path was exercised


def test_vector_env_rejects_bad_actions():
    venv = AHCVectorEnv(num_envs=3, **SHORT)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0], [np.nan], [0.0]]))


def test_sb3_vec_env_adapter_trains_and_matches_single_env():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

    from ahc_env.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(2, seed=5, episode_s=2.0, record_s=100.0)
    assert isinstance(venv, VecEnv)
    obs = venv.reset()
    single = AHCEnv(episode_s=2.0, record_s=100.0)
    s_obs, _ = single.reset(seed=6)
    np.testing.assert_array_equal(obs[1], s_obs)
    for _ in range(40):
        obs, rewards, dones, infos = venv.step(np.full((2, 1), 0.2, np.float32))
        if dones.any():
            assert "terminal_observation" in infos[int(np.flatnonzero(dones)[0])]

    class CheckObservations(BaseCallback):
        def _on_step(self) -> bool:
            obs = self.locals["new_obs"]
            assert all(venv.observation_space.contains(o) for o in obs)
            assert np.all(np.isfinite(self.locals["rewards"]))
            return True

    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0)
    before = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
    model.learn(64, callback=CheckObservations())
    assert model.num_timesteps == 64
    after = model.policy.state_dict()
    changed = [k for k in before if not torch.equal(before[k], after[k])]
    # One update of 2 minibatches moves the actor, the critic and the log-std.
    assert any(k.startswith("action_net") for k in changed), changed
    assert any(k.startswith("value_net") for k in changed), changed
    assert "log_std" in changed
