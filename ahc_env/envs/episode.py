"""One episode's exogenous signals: net heave at the winch, disturbance and sensor noise.

Each part draws from its own child of one ``SeedSequence`` (randomised conditions, waves,
disturbance, noise), so turning the disturbance on does not change the sea an agent sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ahc_env.envs.config import RECORD_DT_S, AHCConfig
from ahc_env.plant import WinchDiscretization, WinchParams, discretize
from ahc_env.sea.record import SampledSignal
from ahc_env.sea.spectra import SeaState
from ahc_env.sensors.compensation import compensate_heave
from ahc_env.sensors.estimator import apply_history_estimate, history_taps
from ahc_env.sensors.mru import MRUOutput, MRUParams, mru_measure
from ahc_env.sensors.predictor import predicted_preview
from ahc_env.vessel import CraneGeometry, expected_net_heave_rms, kcs_rao, simulate_vessel_motion
from ahc_env.vessel.motion import expected_short_crested_rms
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
        What the motion reference unit shows at the control instants: heave (m), heave rate
        (m/s), acceleration (m/s^2). With the ideal unit (``mru="ideal"``) these are ``z_winch``
        and its exact derivatives; otherwise the sensor model's output (:attr:`mru_output`),
        with ``mru_band_rad_s > 0`` through the compensation of its heave filter (and its in-band
        gain with ``mru_gain_window_s > 0``)
        (:func:`ahc_env.sensors.compensation.compensate_heave`, a causal filter on these samples),
        and with ``mru_history_s > 0`` heave and rate estimated from their history
        (:func:`estimate_from_history`).
    preview : ndarray, shape (n_steps + 1, preview_steps)
        ``z_winch`` at ``t + j preview_dt``, ``j = 1..preview_steps``, m: the true future, or with
        ``preview="predicted"`` the forecast of :func:`ahc_env.sensors.predictor.predicted_preview`
        from the :attr:`forecast_heave` samples at the control instants up to ``t``, moved by
        ``mru[:, 0] - forecast_heave`` now.
    forecast_heave : ndarray, shape (n_steps + 1,)
        The heave samples forecasts are made from, m: ``mru[:, 0]``, but with ``mru_history_s >
        0`` the compensated samples before the history estimate. The AR predictor fits the
        estimate badly (its forecast 0.5 s ahead is off by twice as much as that of the
        compensated samples, 1 s ahead by four times; README "The samples' history"), so the
        forecast is made from the compensated samples and moved to the estimate's present value.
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
    mru_output : MRUOutput or None
        The non-ideal unit's output samples (``mru_output.at(t)`` gives what it shows at any
        instant, e.g. every plant instant of a 1 kHz controller); ``None`` for the ideal unit.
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
    mru_output: MRUOutput | None = None
    forecast_heave: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.forecast_heave is None:
            object.__setattr__(self, "forecast_heave", self.mru[:, 0])


@lru_cache(maxsize=64)
def plant_discretization(params: WinchParams, dt_s: float) -> WinchDiscretization:
    """Cached exact discretisation (domain randomisation revisits the same parameters)."""
    return discretize(params, dt_s)


def draw_episode(config: AHCConfig, seed: np.random.SeedSequence) -> Episode:
    """Draw one episode's conditions and signals from ``seed`` (the vessel: ``config.rao``, by
    default the shipped KCS table)."""
    rao = config.rao or kcs_rao()
    # The MRU's noise is the fifth child: spawn(5) hands out the same first four as spawn(4),
    # so the sea, disturbance and noise do not change when the sensor model is turned on.
    conditions_ss, waves_ss, disturbance_ss, noise_ss, mru_ss = seed.spawn(5)
    sea, heading, winch, setpoint_step, sensing = _conditions(config, np.random.default_rng(conditions_ss))
    noise_band, sensor, spreading_s = sensing

    entropy = waves_ss.entropy
    z = _net_heave(sea, heading, config.record_s, config.crane, rao,
                   tuple(entropy) if isinstance(entropy, (list, tuple, np.ndarray)) else entropy, waves_ss.spawn_key,
                   spreading_s)
    t = np.arange(config.n_steps + 1) * config.control_dt
    if sensor.is_ideal:
        mru_output = None
        mru = np.stack([z.evaluate(t, order) for order in range(3)], axis=1)
    else:
        mru_output = mru_measure(z, sensor, config.episode_s, np.random.default_rng(mru_ss))
        mru = mru_output.at(t)
        if config.mru_band_rad_s > 0:  # the policy's own filter on the samples it is shown
            mru = compensate_heave(mru, sensor, config.control_dt, config.mru_band_rad_s, config.mru_gain_window_s)
    forecast_heave = mru[:, 0]
    estimated = not sensor.is_ideal and config.mru_history_s > 0
    if estimated:
        mru = estimate_from_history(mru, sensor, config.control_dt, config.mru_band_rad_s,
                                    config.mru_gain_window_s, config.mru_history_s)
    lead = np.arange(1, config.preview_steps + 1) * config.preview_dt
    if not config.preview_steps:
        preview = np.zeros((t.size, 0))
    elif config.preview == "predicted":
        preview = predicted_preview(forecast_heave, config.control_dt, lead)
        if estimated:
            preview += (mru[:, 0] - forecast_heave)[:, None]
    else:
        preview = z.evaluate(t[:, None] + lead[None, :])

    n_plant = config.n_steps * config.n_sub
    if config.disturbance is None:
        disturbance = np.zeros((config.n_steps, config.n_sub))
    else:
        d = config.disturbance.sample(n_plant * config.sim_dt, config.sim_dt, np.random.default_rng(disturbance_ss))
        disturbance = d[:n_plant].reshape(config.n_steps, config.n_sub)
    if noise_band is None:
        noise = np.zeros(n_plant + 1)
    else:
        noise = noise_band.sample(n_plant * config.sim_dt, config.sim_dt, np.random.default_rng(noise_ss))
    setpoint = np.zeros(n_plant + 1)
    if setpoint_step is not None:
        t_on, t_off, height = setpoint_step
        t_plant = np.arange(n_plant + 1) * config.sim_dt
        setpoint[(t_plant >= t_on - 1e-9) & (t_plant < t_off - 1e-9)] = height
    if spreading_s is None:
        scale = expected_net_heave_rms(rao, sea, heading, config.crane, n_points=4001)
    else:
        scale = _short_crested_scale(rao, sea, heading, spreading_s, config.crane)
    return Episode(sea, heading, winch, z, mru, preview, disturbance, noise, setpoint, max(scale, 1e-6),
                   mru_output, forecast_heave)


@lru_cache(maxsize=4)
def _net_heave(sea: SeaState, heading: float, record_s: float, crane: CraneGeometry, rao: RaoTable,
               entropy: int | tuple[int, ...], spawn_key: tuple[int, ...],
               spreading_s: float | None = None) -> SampledSignal:
    # Scenarios that differ only in the winch, disturbance or noise share their sea (each part
    # has its own seed), so the leaderboard draws each record once; the cache key is the seed.
    seed = np.random.SeedSequence(list(entropy) if isinstance(entropy, tuple) else entropy, spawn_key=spawn_key)
    motion = simulate_vessel_motion(sea, heading, record_s, np.random.default_rng(seed), rao, RECORD_DT_S, crane,
                                    spreading_s=spreading_s)
    return motion.net_heave


def true_heave(episode: Episode, control_dt: float) -> np.ndarray:
    """The net heave at the episode's control instants ``k control_dt``, m: the truth the reward
    scores (:attr:`Episode.mru`'s first column for the ideal sensor, bit for bit)."""
    if episode.mru_output is None:
        return episode.mru[:, 0]
    return episode.net_heave.evaluate(np.arange(episode.mru.shape[0]) * control_dt)


def estimate_from_history(samples: np.ndarray, sensor: MRUParams, control_dt: float, band_rad_s: float,
                          gain_window_s: float, history_s: float) -> np.ndarray:
    """Compensated ``samples`` (heave, rate, acceleration every ``control_dt`` s) with heave and
    rate replaced by their estimate from the last ``history_s`` s (:mod:`ahc_env.sensors.estimator`,
    the weights :func:`ahc_env.envs.history.history_weights` fits for this unit and compensation)."""
    from ahc_env.envs.history import history_weights  # it draws episodes itself

    weights = history_weights(sensor, round(float(control_dt), 12), float(band_rad_s), float(gain_window_s),
                              history_taps(history_s, control_dt))
    return apply_history_estimate(samples, weights)


def measured_heave(episode: Episode, t_s: np.ndarray) -> np.ndarray:
    """What the episode's motion sensor shows at times ``t_s``: heave (m), heave rate (m/s) and
    acceleration (m/s^2), shape ``(len(t_s), 3)``.

    The non-ideal unit's held, delayed output (:meth:`MRUOutput.at`), or for the ideal unit the
    exact net heave and its derivatives: the signals a causal controller may feed forward at
    any rate (the env's observation holds the same at its control instants).
    """
    t = np.asarray(t_s, dtype=float)
    if episode.mru_output is not None:
        return episode.mru_output.at(t)
    return np.stack([episode.net_heave.evaluate(t, order) for order in range(3)], axis=1)


@lru_cache(maxsize=64)
def _short_crested_scale(rao: RaoTable, sea: SeaState, heading: float, spreading_s: float,
                         crane: CraneGeometry) -> float:
    # A sum over some 300 direction bins (about 0.5 s): computed once per condition.
    return expected_short_crested_rms(rao, sea, heading, spreading_s, crane, n_points=4001)


def _conditions(config: AHCConfig, rng: np.random.Generator
                ) -> tuple[SeaState, float, WinchParams, tuple[float, float, float] | None, tuple[Any, Any, Any]]:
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
    # The sensing choices draw after everything above, so they shift none of its draws.
    sensing = []
    for key, fixed in (("noise", config.noise), ("mru", config.mru), ("spreading_s", config.spreading_s)):
        options = (config.choices or {}).get(key)
        draw = rng.uniform()
        sensing.append(fixed if options is None else options[min(int(draw * len(options)), len(options) - 1)])
    return sea, heading, winch, step, tuple(sensing)
