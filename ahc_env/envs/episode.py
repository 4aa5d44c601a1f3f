"""One episode's exogenous signals: net heave at the winch, disturbance and sensor noise.

Each part draws from its own child of one ``SeedSequence`` (randomised conditions, waves,
disturbance, noise), so turning the disturbance on does not change the sea an agent sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ahc_env.envs.config import RECORD_DT_S, AHCConfig
from ahc_env.plant import WinchDiscretization, WinchParams, discretize
from ahc_env.sea.record import SampledSignal
from ahc_env.sea.spectra import SeaState
from ahc_env.vessel import CraneGeometry, expected_net_heave_rms, kcs_rao, simulate_vessel_motion
from ahc_env.vessel.rao import RaoTable


@dataclass(frozen=True)
class Episode:
    """Conditions and signals of one episode, sampled where the env needs them.

    Attributes
    ----------
    sea : SeaState
    heading_deg : float
    winch : WinchParams
        Plant parameters (payload mass may be randomised).
    net_heave : SampledSignal
        ``z_winch`` over the record, m; the reference is its negative.
    mru : ndarray, shape (n_steps + 1, 3)
        ``z_winch`` and its first two derivatives at the control instants (m, m/s, m/s^2).
    preview : ndarray, shape (n_steps + 1, preview_steps)
        ``z_winch`` at ``t + j preview_dt``, ``j = 1..preview_steps``, m: the true future, or with
        ``preview="predicted"`` the forecast of :func:`baselines.predictor.predicted_preview`
        from the MRU samples at the control instants up to ``t``.
    disturbance : ndarray, shape (n_steps, n_sub)
        Acceleration on the rope (m/s^2), held over each plant step.
    noise : ndarray, shape (n_steps * n_sub + 1,)
        Encoder noise added to the rope length at every plant instant, m (the env samples it
        at the control instants; a 1 kHz controller sees all of it).
    setpoint : ndarray, shape (n_steps * n_sub + 1,)
        Commanded payload position at every plant instant (the offset-tracking step), m; the
        reference for the rope is ``-z_winch + setpoint``.
    heave_scale_m : float
        Spectral rms of ``z_winch`` in these conditions; the reward's unit of payload motion.
    """

    sea: SeaState
    heading_deg: float
    winch: WinchParams
    net_heave: SampledSignal
    mru: np.ndarray
    preview: np.ndarray
    disturbance: np.ndarray
    noise: np.ndarray
    setpoint: np.ndarray
    heave_scale_m: float


@lru_cache(maxsize=64)
def plant_discretization(params: WinchParams, dt_s: float) -> WinchDiscretization:
    """Cached exact discretisation (domain randomisation revisits the same parameters)."""
    return discretize(params, dt_s)


def draw_episode(config: AHCConfig, seed: np.random.SeedSequence) -> Episode:
    """Draw one episode's conditions and signals from ``seed`` (the vessel: ``config.rao``, by
    default the shipped KCS table)."""
    rao = config.rao or kcs_rao()
    conditions_ss, waves_ss, disturbance_ss, noise_ss = seed.spawn(4)
    sea, heading, winch, setpoint_step = _conditions(config, np.random.default_rng(conditions_ss))

    entropy = waves_ss.entropy
    z = _net_heave(sea, heading, config.record_s, config.crane, rao,
                   tuple(entropy) if isinstance(entropy, (list, tuple, np.ndarray)) else entropy, waves_ss.spawn_key)
    t = np.arange(config.n_steps + 1) * config.control_dt
    mru = np.stack([z.evaluate(t, order) for order in range(3)], axis=1)
    lead = np.arange(1, config.preview_steps + 1) * config.preview_dt
    if not config.preview_steps:
        preview = np.zeros((t.size, 0))
    elif config.preview == "predicted":
        # Lazy import: baselines imports this module (baselines.base), so a top-level import
        # would be circular.
        from baselines.predictor import predicted_preview

        preview = predicted_preview(mru[:, 0], config.control_dt, lead)
    else:
        preview = z.evaluate(t[:, None] + lead[None, :])

    n_plant = config.n_steps * config.n_sub
    if config.disturbance is None:
        disturbance = np.zeros((config.n_steps, config.n_sub))
    else:
        d = config.disturbance.sample(n_plant * config.sim_dt, config.sim_dt, np.random.default_rng(disturbance_ss))
        disturbance = d[:n_plant].reshape(config.n_steps, config.n_sub)
    if config.noise is None:
        noise = np.zeros(n_plant + 1)
    else:
        noise = config.noise.sample(n_plant * config.sim_dt, config.sim_dt, np.random.default_rng(noise_ss))
    setpoint = np.zeros(n_plant + 1)
    if setpoint_step is not None:
        t_on, t_off, height = setpoint_step
        t_plant = np.arange(n_plant + 1) * config.sim_dt
        setpoint[(t_plant >= t_on - 1e-9) & (t_plant < t_off - 1e-9)] = height
    scale = expected_net_heave_rms(rao, sea, heading, config.crane, n_points=4001)
    return Episode(sea, heading, winch, z, mru, preview, disturbance, noise, setpoint, max(scale, 1e-6))


@lru_cache(maxsize=4)
def _net_heave(sea: SeaState, heading: float, record_s: float, crane: CraneGeometry, rao: RaoTable,
               entropy: int | tuple[int, ...], spawn_key: tuple[int, ...]) -> SampledSignal:
    # Scenarios that differ only in the winch, disturbance or noise share their sea (each part
    # has its own seed), so the leaderboard draws each record once; the cache key is the seed.
    seed = np.random.SeedSequence(list(entropy) if isinstance(entropy, tuple) else entropy, spawn_key=spawn_key)
    motion = simulate_vessel_motion(sea, heading, record_s, np.random.default_rng(seed), rao, RECORD_DT_S, crane)
    return motion.net_heave


def _conditions(config: AHCConfig, rng: np.random.Generator
                ) -> tuple[SeaState, float, WinchParams, tuple[float, float, float] | None]:
    sea, heading, winch = config.sea_state, config.heading_deg, config.winch
    spec = config.randomize or {}
    # Draw every key in a fixed order whether or not it is randomised, so adding one range
    # does not shift the others' draws.
    draws = {key: rng.uniform() for key in ("hs_m", "tp_s", "heading_deg", "payload_mass_kg", "setpoint_m")}
    step_draws = rng.uniform(size=3)

    def pick(key: str, default: float) -> float:
        if key not in spec:
            return default
        low, high = spec[key]
        return low + (high - low) * draws[key]

    hs, tp = pick("hs_m", sea.hs_m), pick("tp_s", sea.tp_s)
    if (hs, tp) != (sea.hs_m, sea.tp_s):
        sea = SeaState(hs, tp, sea.gamma, name="randomised")
    heading = pick("heading_deg", heading) % 360.0
    mass = pick("payload_mass_kg", winch.payload_mass_kg)
    if mass != winch.payload_mass_kg:
        winch = winch.with_overrides(payload_mass_kg=mass)
    step = config.setpoint_step
    if "setpoint_m" in spec and step_draws[0] < 0.5:
        # Half the episodes get one payload offset step: on in the first half, held for an
        # eighth to a half of the episode.
        t_on = step_draws[1] * 0.5 * config.episode_s
        step = (t_on, t_on + (0.125 + 0.375 * step_draws[2]) * config.episode_s, pick("setpoint_m", 0.0))
    return sea, heading, winch, step
