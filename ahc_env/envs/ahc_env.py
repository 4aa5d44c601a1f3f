"""AHC-v0: keep a payload hanging from a ship's hydraulic winch still while the ship moves."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import INFO_KEYS, AHCCore, observation_names
from ahc_env.envs.render import draw_frame


def episode_seed(np_random: np.random.Generator) -> np.random.SeedSequence:
    """The episode's root seed, drawn from the env's ``np_random`` (one draw per reset)."""
    return np.random.SeedSequence(int(np_random.integers(0, 2**63)))


def check_action(action: Any, shapes: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """``action`` as a flat float64 array clipped to [-1, 1]; ValueError for a shape not in
    ``shapes``, a non-finite value, or anything but real numbers (text such as ``"0.5"``,
    booleans, complex numbers: numpy would convert them silently)."""
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):
        raise ValueError(f"action must be real numbers, got {action!r}") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"action must be real numbers (int or float), got {action!r} of dtype {raw.dtype}")
    a = raw.astype(np.float64, copy=False)
    if a.shape not in shapes:
        raise ValueError(f"action must have shape {' or '.join(map(str, shapes))}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {action!r}")
    return np.clip(a.reshape(-1), -1.0, 1.0)


class AHCEnv(gym.Env):
    """Active heave compensation with the hydraulic winch of the comparative study.

    A KCS container ship heaves, rolls and pitches in irregular waves; the crane tip moves by
    ``z_winch`` (eq. 6 of the study). The agent commands the winch's pump swash so that the
    rope paid out, ``zw``, cancels that motion: the payload moves by ``z_winch + zw``. The plant
    is the paper's linear model (eqs. 11-15, Table 2) with swash end stops, integrated exactly
    with the command held over each control period.

    ## Action space
    ``Box(-1, 1, (1,), float32)``: the swash command ``u_p = command_scale * action``
    (``command_scale`` 5 by default, exposed as :attr:`command_scale`). The swash angle follows
    with a 1 s lag and stops at +-1 (full swash: 1.125 m/s of rope). Actions outside the box are
    clipped; NaN or inf raise ``ValueError``.

    ## Observation space
    A flat float32 ``Box`` with finite bounds; values are clipped into it.

    | index | name | unit / scale | what a real system measures it with |
    |-------|------|--------------|-------------------------------------|
    | 0 | rope_measured | m | winch encoder, plus the ``noise`` option |
    | 1 | swash_angle | normalised, [-1, 1] | pump swash sensor |
    | 2 | pressure | Pa / 4e7 | line pressure transducer (about the static load) |
    | 3 | rope_speed | (m/s) / 1.125 (full-swash speed) | encoder rate |
    | 4 | net_heave | m | motion reference unit (MRU) at the crane tip |
    | 5 | net_heave_velocity | m/s | MRU |
    | 6 | net_heave_acceleration | m/s^2 | MRU |
    | 7 | payload_estimate | m | ``net_heave + rope_measured`` (the estimated heave's with ``mru_history_s``) |
    | 8 | setpoint | m | commanded payload offset (0 unless ``setpoint_step``) |
    | 9 | payload_error | m | ``payload_estimate - setpoint``, the tracking error as an input of its own |
    | 10 | rope_odometer | m | drum odometer: the rope speed integrated at the plant step since reset (no encoder noise) |
    | 11 | payload_error_odometer | m | ``net_heave + rope_odometer - setpoint`` (as 7) |
    | 12.. | preview | m | ``z_winch`` at ``t + j preview_dt``, ``j = 1..preview_steps`` (motion predictor; off by default) |

    The odometer is what the causal controllers' rope-length Kalman filter predicts with
    (:mod:`baselines.causal_loop`): the agent sees the same signal. The winch starts at rest at
    zero rope, so it reads the rope length itself, to the integration's accuracy.

    With ``obs_history = k`` the observation holds the last ``k`` frames of indices 0-11, oldest
    first (``12 k`` values; at reset the earlier frames repeat the first), then the preview.
    :func:`~ahc_env.envs.core.observation_scales` gives each component's physical scale (a
    fixed normaliser's divisor; ``OBS_SCALES``).

    Bounds: +-2 ``rope_travel_m`` for the rope and the odometer, +-1 swash, +-10 pressure and
    speed, +-50 for the heave signals and the setpoint (+-(2 ``rope_travel_m`` + 50) for the
    payload estimate, +-(2 ``rope_travel_m`` + 100) for the two errors).

    ## Rewards
    ``r = -((payload - setpoint) / sigma)^2 - command_penalty * action^2`` at the end of each
    step, where ``payload = z_winch + zw`` with the *true* net heave ``z_winch`` (not the MRU's:
    under a non-ideal unit the payload the observation implies is off by the sensor's error, which
    the reward must not reward) and ``sigma`` is the spectral rms of ``z_winch`` in the episode's
    sea state; ``info``'s ``z_winch``, ``payload`` and ``reference`` are the truth too. The mean of
    the first term over an episode is ``-(rms payload / rms z_winch)^2``,
    i.e. ``-(1 - heave compensation)^2``: the reward ranks policies as the study's metric does.

    ## Starting state
    The winch at rest (``x = 0``); the sea is a new random-phase realisation each reset, so the
    payload starts wherever the sea has it.

    ## Episode end
    ``truncated`` after ``episode_s`` of simulated time. ``terminated`` on one physical fault:
    the rope paid out or hauled in by more than ``rope_travel_m`` from the start (drum limit).

    ## Arguments
    - ``sea_state``: ``"slight"`` (Hs 1.5 m, Tp 6 s), ``"moderate"`` (4 m, 9 s), ``"rough"``
      (5.9 m, 12 s), or a mapping ``{"Hs": m, "Tp": s, "gamma": JONSWAP factor}``.
    - ``heading_deg``: wave heading, 180 = head seas (135 default).
    - ``episode_s``: episode length, s (200). ``control_dt``: control period, s (0.05).
      ``sim_dt``: plant step, s, over which the disturbance is held; ``control_dt`` must be a
      whole multiple of it. Default: ``control_dt`` (the plant is integrated exactly over
      any step), or 0.01 s when a disturbance or noise is on.
    - ``disturbance``: ``None``, ``"paper"`` (flat 1e-3 (m/s^2)^2 s/rad on 0-0.5 rad/s), a
      density on that band, or a :class:`~ahc_env.sea.FlatBand`.
    - ``noise``: ``None``, ``"low"`` (1e-6 m^2 s/rad on 3.14-50 rad/s), ``"high"`` (1e-3), a
      density on that band, or a :class:`~ahc_env.sea.FlatBand`.
    - ``payload_mass``: kg (1000). ``winch``: overrides of :class:`~ahc_env.plant.WinchParams`
      fields (e.g. ``{"viscous_friction": 1.3e4}``) or a ``WinchParams``.
    - ``crane``: overrides of :class:`~ahc_env.vessel.CraneGeometry`.
    - ``rao``: the vessel, a :class:`~ahc_env.vessel.RaoTable` or a path to a RAO CSV (the
      shipped KCS table by default).
    - ``command_scale``: ``u_p`` per unit action (5). ``command_penalty``: reward weight (1e-3).
    - ``preview_steps``, ``preview_dt``: future net-heave samples in the observation (0, 0.5 s).
    - ``randomize``: per-reset uniform ranges, keys ``hs_m``, ``tp_s``, ``heading_deg``,
      ``payload_mass_kg``, e.g. ``{"hs_m": (1.5, 5.9), "tp_s": (6, 12)}``, and ``setpoint_m``:
      half the episodes then get one payload offset step of a height drawn from the range, on
      at a random time in the first half and held for 1/8 to 1/2 of the episode. The keys
      ``noise``, ``mru`` and ``spreading_s`` take a list of choices instead, one drawn per
      episode with equal odds (e.g. ``{"noise": [None, "low", "high"], "mru": ["ideal",
      "realistic"]}``): training over several sensing conditions with one env.
    - ``rope_travel_m``: drum travel before the fault termination (10 m).
    - ``setpoint_step``: ``(t_on_s, t_off_s, height_m)``, a payload offset commanded over
      ``[t_on, t_off)`` (the study's offset tracking, Fig. 13); ``None`` by default.
    - ``record_s``: length of the wave record drawn per reset (>= the episode; 1000 s default,
      which resolves the roll resonance as finely as a 1000 s study record).
    - ``mru``: the motion sensor behind observations 4-6. ``"ideal"`` (default, the paper): the
      exact net heave and its derivatives. ``"realistic"``: a motion reference unit that
      double-integrates a noisy, biased accelerometer at the crane tip through a 3rd-order
      200 s high-pass heave filter, output held at 100 Hz with 5 ms latency (about 3 cm rms
      heave error in the moderate sea); or a mapping overriding fields of
      :class:`~ahc_env.sensors.MRUParams` (each documented with its source). A non-ideal unit
      makes the default ``sim_dt`` 0.01 s; its output rate may not exceed ``1 / sim_dt``.
    - ``mru_band_rad_s``: 0 (default) shows observations 4-6 as the unit gives them; > 0 passes
      them through the compensation of the unit's own heave filter above that band edge, rad/s
      (:mod:`ahc_env.sensors.compensation`; 0.075 is the edge the causal controllers use): a
      causal filter of the samples, designed on the unit's settings, which takes the filter's
      phase lead out (the ideal unit is shown as it is). Part of an agent's interface.
    - ``mru_gain_window_s``: with ``mru_band_rad_s`` > 0, also divides them by the compensated
      chain's in-band gain at the heave's mean frequency over an exponential window of this
      length, s (0, default: not; 30 is the causal controllers' window). Part of an agent's interface.
    - ``mru_history_s``: with ``mru_band_rad_s`` > 0, estimates the heave and heave rate causally
      and linearly from the last ``mru_history_s`` s of their compensated samples, fitted on
      simulated draws of the unit (:mod:`ahc_env.sensors.estimator`, :mod:`ahc_env.envs.history`;
      0, default: none; 10 is `ff-pd-history`'s). Observation 5 shows the estimated rate, 7, 9
      and 11 (the payload's estimate and errors) the estimated heave; observation 4 stays the
      compensated heave, which a ``preview="predicted"`` forecast is made from (and then moved
      by the estimate's correction now): the AR predictor fits the estimate itself badly.
      Part of an agent's interface.
    - ``obs_history``: frames of measurements in the observation (1: the current one only);
      memory for a feed-forward policy (filtering, rates), stacked inside the env so every
      framework and the leaderboard see the same input.
    - ``spreading_s``: cos-2s directional spreading of a short-crested sea (e.g. 10 for wind
      sea, 75 for swell); ``None`` (default) is the paper's long-crested sea.
    - ``render_mode``: ``None`` or ``"rgb_array"``.

    ## Info
    Plain floats: ``t`` (s), ``z_winch`` (m), ``rope`` (``zw``, m), ``payload`` (m), ``u``
    (command applied), ``x_p`` (swash angle), ``reference`` (``-z_winch + setpoint``, m).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be one of [None, 'rgb_array'], got {render_mode!r}")
        self.render_mode = render_mode
        self.config = AHCConfig.from_kwargs(**kwargs)
        self._core = AHCCore(self.config, 1)
        bound = self._core.bounds
        self.observation_space = spaces.Box(-bound, bound, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.config.control_dt))}
        self._history: list[tuple[float, float, float]] = []
        self._started = False
        self._action = np.zeros(1)

    @property
    def command_scale(self) -> float:
        """Swash command ``u_p`` per unit action."""
        return self.config.command_scale

    @property
    def observation_names(self) -> tuple[str, ...]:
        """Name of each observation component, in order."""
        return observation_names(self.config)

    @property
    def episode(self):
        """The current :class:`~ahc_env.envs.episode.Episode` (signals and conditions)."""
        return self._core.episodes[0]

    @property
    def plant_state(self) -> np.ndarray:
        """Copy of the true winch state ``[x_p, dp, zw_dot, zw]`` (for model-based controllers)."""
        return self._core.x[0].copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._core.reset_one(0, episode_seed(self.np_random))
        self._started = True
        self._history = []
        info = self._core.info(0)
        self._record(info)
        return self._core.obs[0].copy(), info

    def step(self, action: Any):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        core = self._core
        if type(action) is np.ndarray and action.dtype.kind == "f" and action.shape == (1,) and math.isfinite(action[0]):
            # The common case, checked without building new arrays: the step stays cheap.
            a = min(max(float(action[0]), -1.0), 1.0)
            self._action[0] = a
        else:
            self._action[:] = check_action(action, ((1,),))
        core.step(self._action)
        values = core.out[0].tolist()
        info = dict(zip(INFO_KEYS, values[3:]))
        if self.render_mode is not None:
            self._record(info)
        terminated, truncated = values[1] > 0, values[2] > 0
        if terminated or truncated:
            self._started = False
        return core.obs[0].copy(), values[0], terminated, truncated, info

    def _record(self, info: dict[str, float]) -> None:
        if self.render_mode is not None:
            self._history.append((info["t"], info["z_winch"], info["payload"]))

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        info = self._core.info(0)
        return draw_frame(info, self._history, self.config)
