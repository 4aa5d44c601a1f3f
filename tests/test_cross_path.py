"""One run path: a law through the baselines' compiled loop and through the env's core agree.

The same sampled PD law, ``u = Kp e + Kd (e - f) / Tf`` on ``e = r - y_m`` with its filter state
``f`` advanced exactly over the control period, runs twice on one episode (moderate sea,
encoder noise, rope disturbance, a payload offset step):

* through :func:`baselines.closed_loop.run_law` with ``steps_per`` plant steps per control
  period, on :func:`baselines.base.episode_loop_inputs` of the episode;
* through :class:`ahc_env.envs.core.AHCCore`, the env's batched core, stepping its action
  ``a = u / command_scale`` from what the env reports at each control instant.

Both hold the command over the period and step the same plant kernel at the same plant step
with the same disturbance, so the payload histories must agree to round-off.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import OBS_NAMES, AHCCore
from ahc_env.envs.episode import draw_episode
from baselines.base import episode_loop_inputs
from baselines.closed_loop import LAW_PD, run_law
from baselines.pd import PDConfig, pd_law_params

# A power of two, so a = u / scale and a * scale are exact and the env's action clip at
# |a| <= 1 is the loop's command clip at |u| <= scale, with no rounding between the paths.
SCALE = 256.0
GAINS = PDConfig(kp=4.0, kd=2.0, tf=0.1)
CONTROL_DT, SIM_DT, EPISODE_S = 0.05, 1e-3, 60.0
ROPE, HEAVE, SETPOINT = (OBS_NAMES.index(n) for n in ("rope_measured", "net_heave", "setpoint"))


@pytest.fixture(scope="module")
def episode_and_config():
    config = AHCConfig.from_kwargs(sea_state="moderate", episode_s=EPISODE_S, control_dt=CONTROL_DT,
                                   sim_dt=SIM_DT, noise="high", disturbance="paper", command_scale=SCALE,
                                   rope_travel_m=1e3, record_s=200.0, setpoint_step=(15.0, 35.0, 0.4))
    return draw_episode(config, np.random.SeedSequence(11)), config


def _pd_step(e: float, f: float, period: float) -> tuple[float, float]:
    # the compiled law's arithmetic (baselines.closed_loop._pd), in Python
    u = GAINS.kp * e + GAINS.kd * (e - f) / GAINS.tf
    return u, e + (f - e) * math.exp(-period / GAINS.tf)


def _run_core(episode, config, from_observation: bool) -> np.ndarray:
    """Rope length at every plant instant, driving the env core with the sampled PD."""
    core = AHCCore(config, 1)
    core.load_episode(0, episode)
    n_sub, rope, f = config.n_sub, [], 0.0
    for k in range(config.n_steps):
        if from_observation:
            # the float32 observation the agent sees
            obs = core.obs[0].astype(np.float64)
            e = (obs[SETPOINT] - obs[HEAVE]) - obs[ROPE]
        else:
            # the float64 signals the observation is made of: info's reference and true rope,
            # plus the encoder noise the env adds at this instant
            info = core.info(0)
            e = info["reference"] - (info["rope"] + episode.noise[k * n_sub])
        u, f = _pd_step(e, f, CONTROL_DT)
        core.step(np.array([min(max(u / SCALE, -1.0), 1.0)]))
        rope.extend(core.substeps[0, :, 0])
    rope.append(core.x[0, 3])
    return np.array(rope)


@pytest.fixture(scope="module")
def loop_history(episode_and_config):
    episode, config = episode_and_config
    inputs = episode_loop_inputs(episode, SIM_DT, EPISODE_S, setpoint=episode.setpoint)
    history = run_law(LAW_PD, pd_law_params(GAINS), inputs, command_limit=SCALE, steps_per=config.n_sub)
    return inputs, history


def test_compiled_loop_and_env_core_give_the_same_payload(episode_and_config, loop_history):
    # Tolerance 1e-9 m. The two paths run the same kernel on the same signals; what may differ
    # is round-off: the reference is evaluated at t = k * 0.05 by the env and at (50 k) * 1e-3
    # by the loop (an ulp apart), and the filter's exp is numba's vs Python's. Such ulp-level
    # differences (1e-16 m) stay that size through a stable loop; 1e-9 m leaves a wide margin
    # and is still far below anything a modelling difference (another step, a shifted sample,
    # a missing disturbance or noise sample) would give (>= 1e-6 m, checked below). Measured:
    # 2.5e-15 m.
    episode, config = episode_and_config
    inputs, history = loop_history
    rope_env = _run_core(episode, config, from_observation=False)
    payload_env, payload_loop = inputs.z_winch + rope_env, history.payload
    assert payload_env.shape == payload_loop.shape == (config.n_steps * config.n_sub + 1,)
    assert np.max(np.abs(payload_env - payload_loop)) < 1e-9
    # not vacuous: the loop compensates and tracks the offset, the swash end stops engage (the
    # kernel's nonlinear branch is crossed too), and noise and disturbance both move the payload
    # by far more than the tolerance (a path that dropped either would fail)
    assert np.std(history.payload - inputs.setpoint) < 0.5 * np.std(inputs.z_winch)
    assert np.mean(np.abs(history.swash) >= 1.0 - 1e-12) > 0.001
    for name in ("noise", "disturbance"):
        quiet = dataclasses.replace(inputs, **{name: np.zeros_like(getattr(inputs, name))})
        other = run_law(LAW_PD, pd_law_params(GAINS), quiet, command_limit=SCALE, steps_per=config.n_sub)
        assert np.max(np.abs(other.payload - payload_loop)) > 1e-6, name


def test_the_float32_observation_lines_up_too(episode_and_config, loop_history):
    # Through the agent's float32 observation the measured error carries the rounding of
    # z_winch and the rope (relative 2^-24 of values up to ~3 m: ~2e-7 m per sample); the
    # stable loop keeps the payload within about that (measured: 2.7e-8 m). 1e-6 m separates
    # that rounding from a misaligned signal: the encoder noise alone moves the payload 0.29 m.
    episode, config = episode_and_config
    inputs, history = loop_history
    rope_env = _run_core(episode, config, from_observation=True)
    assert np.max(np.abs(inputs.z_winch + rope_env - history.payload)) < 1e-6
