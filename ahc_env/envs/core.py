"""The batched simulation behind AHC-v0: N winches, their episodes, one compiled step.

:class:`AHCEnv` is this core with N = 1 and :class:`AHCVectorEnv` with N = num_envs, so a
vector env and N single envs run the same arithmetic and give the same trajectories. The
leaderboard drives the same core to score learned policies, reading the plant at every plant
step from :attr:`AHCCore.substeps`.
"""

from __future__ import annotations

import numba
import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import Episode, draw_episode, plant_discretization, true_heave
from ahc_env.plant import step_row_nb

#: Names of the measurement components (one frame; the preview follows the frames), in order.
OBS_NAMES = (
    "rope_measured", "swash_angle", "pressure", "rope_speed",
    "net_heave", "net_heave_velocity", "net_heave_acceleration", "payload_estimate", "setpoint",
    "payload_error", "rope_odometer", "payload_error_odometer",
)
#: Measurements per frame.
N_MEASUREMENTS = len(OBS_NAMES)
#: Physical scale of each measurement (its unit as the observation gives it): the size of a
#: typical excursion, which a fixed normaliser divides by. Unlike statistics gathered in
#: training, a scale cannot collapse on an input that never moved (a setpoint held at 0 would
#: otherwise turn a 1 m offset into a full-scale input). The payload error is scaled to 0.1 m:
#: compensated payloads move by centimetres, and that is the input that must be resolved.
OBS_SCALES = {
    "rope_measured": 1.0, "swash_angle": 1.0, "pressure": 1.0, "rope_speed": 1.0,
    "net_heave": 1.0, "net_heave_velocity": 1.0, "net_heave_acceleration": 1.0,
    "payload_estimate": 1.0, "setpoint": 1.0, "payload_error": 0.1,
    "rope_odometer": 1.0, "payload_error_odometer": 0.1,
}
#: Physical scale of a preview sample, m.
PREVIEW_SCALE_M = 1.0
#: Pressure unit of the observation: the relief setting of the authors' model, Pa.
PRESSURE_SCALE_PA = 4e7
#: Bound of every observation component that is not bounded by physics (m, m/s, m/s^2 or scaled).
SIGNAL_BOUND = 50.0
# Layout of AHCCore.signals[i, k]: heave as the motion sensor shows it (value, velocity,
# acceleration), noise, setpoint, the true heave (the reward's and info's), the heave forecasts
# are made from (Episode.forecast_heave), preview.
_NOISE, _SETPOINT, _TRUE_HEAVE, _FORECAST_HEAVE, _PREVIEW = 3, 4, 5, 6, 7
#: The ``info`` of every step, in the order of ``AHCCore.out[i, 3:]``.
INFO_KEYS = ("t", "z_winch", "rope", "payload", "u", "x_p", "reference")


def observation_bounds(config: AHCConfig) -> np.ndarray:
    """Upper bounds of the observation (the lower bounds are their negatives)."""
    rope = 2.0 * config.rope_travel_m
    frame = [rope, config.winch.swash_limit, 10.0, 10.0, SIGNAL_BOUND, SIGNAL_BOUND, SIGNAL_BOUND,
             rope + SIGNAL_BOUND, SIGNAL_BOUND, rope + 2 * SIGNAL_BOUND, rope, rope + 2 * SIGNAL_BOUND]
    return np.array(frame * config.obs_history + [SIGNAL_BOUND] * config.preview_steps, dtype=np.float32)


def observation_scales(config: AHCConfig) -> np.ndarray:
    """:data:`OBS_SCALES` laid out as the observation is (every frame, then the preview)."""
    frame = [OBS_SCALES[name] for name in OBS_NAMES]
    return np.array(frame * config.obs_history + [PREVIEW_SCALE_M] * config.preview_steps)


def observation_names(config: AHCConfig) -> tuple[str, ...]:
    """Name of each observation component: the frames oldest first (``NAME@t-j`` for the frame
    ``j`` control periods back, plain names for the newest), then ``preview_1..``."""
    frames = []
    for j in range(config.obs_history - 1, -1, -1):
        frames += [name if j == 0 else f"{name}@t-{j}" for name in OBS_NAMES]
    return tuple(frames) + tuple(f"preview_{j + 1}" for j in range(config.preview_steps))


def measurement_state_jacobian(max_rope_speed_m_s: float) -> np.ndarray:
    """How one frame of measurements moves with the winch's state, ``d frame / d x``.

    Parameters
    ----------
    max_rope_speed_m_s : float
        The episode's full-swash rope speed, m/s (``Episode.winch.max_rope_speed_m_s``), the
        ``rope_speed`` input's unit.

    Returns
    -------
    ndarray, shape (N_MEASUREMENTS, 4)
        Rows in :data:`OBS_NAMES` order, columns the plant state ``[x_p, dp, zw_dot, zw]``
        (:mod:`ahc_env.plant`). The frame is affine in that state (``_observe``): the encoder,
        the payload's two estimates and their errors move with the rope ``zw`` (the odometer with
        its integral at the plant step, which is ``zw`` to the trapezoid's error), the swash,
        pressure and rope speed are the state over their units, and the rest (the heave as the
        motion sensor shows it, the setpoint) is the sea's and the operator's. The clip to the
        observation's bounds is left out.
    """
    jac = np.zeros((N_MEASUREMENTS, 4))
    for name in ("rope_measured", "payload_estimate", "payload_error", "rope_odometer", "payload_error_odometer"):
        jac[OBS_NAMES.index(name), 3] = 1.0
    jac[OBS_NAMES.index("swash_angle"), 0] = 1.0
    jac[OBS_NAMES.index("pressure"), 1] = 1.0 / PRESSURE_SCALE_PA
    jac[OBS_NAMES.index("rope_speed"), 2] = 1.0 / float(max_rope_speed_m_s)
    return jac


class AHCCore:
    """State and episodes of ``n`` environments that share one :class:`AHCConfig`.

    Arrays are grouped so the compiled step takes few arguments (each costs dispatch time):
    ``signals[k, i] = [z_winch, velocity, acceleration, encoder noise, setpoint, true heave,
    forecast heave, preview...]``
    at control instant ``k`` (instant-major, so a step of synchronised envs reads one block); ``per_env[i] = [heave scale, full-swash rope speed]``;
    ``coef[i]`` the exact discretisation of env ``i``'s winch (``WinchDiscretization.coef``);
    ``out[i] = [reward, terminated, truncated, *info]`` (:data:`INFO_KEYS`), written by the
    compiled step so a step builds no arrays in Python; ``substeps[i, s] = [rope, swash, command]``
    at the start of plant step ``s`` of the last control period.
    """

    def __init__(self, config: AHCConfig, n: int) -> None:
        self.config = config
        self.n = n
        c = config
        self.bounds = observation_bounds(config)
        self.x = np.zeros((n, 4))
        self.k = np.zeros(n, dtype=np.int64)
        self.u = np.zeros(n)
        self.signals = np.zeros((c.n_steps + 1, n, _PREVIEW + c.preview_steps))
        self.disturbance = np.zeros((c.n_steps, n, c.n_sub))
        self.per_env = np.ones((n, 2))
        self.settings = np.array([c.command_scale, c.rope_travel_m, c.command_penalty, c.n_steps, c.control_dt,
                                  c.obs_history, c.sim_dt])
        self.odometer = np.zeros(n)
        self.coef = np.repeat(plant_discretization(c.winch, c.sim_dt).coef[None], n, axis=0)
        self.episodes: list[Episode | None] = [None] * n
        self.obs = np.zeros((n, self.bounds.size), dtype=np.float32)
        self.out = np.zeros((n, 3 + len(INFO_KEYS)))
        self.substeps = np.zeros((n, c.n_sub, 3))
        self._all = np.ones(n, dtype=bool)

    @property
    def reward(self) -> np.ndarray:
        return self.out[:, 0]

    @property
    def terminated(self) -> np.ndarray:
        return self.out[:, 1] > 0

    @property
    def truncated(self) -> np.ndarray:
        return self.out[:, 2] > 0

    def reset_one(self, i: int, seed: np.random.SeedSequence) -> None:
        """Start env ``i`` at rest on a new episode drawn from ``seed``."""
        self.load_episode(i, draw_episode(self.config, seed))

    def load_episode(self, i: int, ep: Episode) -> None:
        """Start env ``i`` at rest on ``ep`` (drawn with this core's configuration)."""
        self.episodes[i] = ep
        self.x[i] = 0.0
        self.odometer[i] = 0.0
        self.k[i] = 0
        self.u[i] = 0.0
        self.out[i] = 0.0
        self.signals[:, i, :3] = ep.mru
        self.signals[:, i, _NOISE] = ep.noise[:: self.config.n_sub]
        self.signals[:, i, _SETPOINT] = ep.setpoint[:: self.config.n_sub]
        self.signals[:, i, _TRUE_HEAVE] = true_heave(ep, self.config.control_dt)
        self.signals[:, i, _FORECAST_HEAVE] = ep.forecast_heave
        self.signals[:, i, _PREVIEW:] = ep.preview
        self.disturbance[:, i] = ep.disturbance
        self.per_env[i] = (ep.heave_scale_m, ep.winch.max_rope_speed_m_s)
        self.coef[i] = plant_discretization(ep.winch, self.config.sim_dt).coef
        _observe(i, self.x, self.k, self.u, self.odometer, self.signals, self.per_env, self.bounds, self.settings,
                 self.obs, self.out)
        # The frames before the start repeat the first (the winch was at rest, the sea as now).
        m, frames = N_MEASUREMENTS, self.config.obs_history
        self.obs[i, : (frames - 1) * m] = np.tile(self.obs[i, (frames - 1) * m: frames * m], frames - 1)

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> None:
        """Advance the ``active`` envs (all by default) by one control period.

        ``actions`` are in [-1, 1] and finite (the env checks them). An env whose episode has
        ended is left where it is until it is reset.
        """
        _step_all(self._all if active is None else active, self.x, self.k, self.u, self.odometer, actions,
                  self.signals, self.disturbance, self.per_env, self.settings, self.bounds,
                  self.coef, self.obs, self.out, self.substeps)

    def info_arrays(self) -> dict[str, np.ndarray]:
        """:meth:`info` of every env as arrays of shape ``(n,)``."""
        block = self.out[:, 3:].T.copy()  # one copy; each key is a row of it
        return dict(zip(INFO_KEYS, block))

    def info(self, i: int) -> dict[str, float]:
        """Plain-float diagnostics of env ``i`` at its current instant (:data:`INFO_KEYS`)."""
        return dict(zip(INFO_KEYS, self.out[i, 3:].tolist()))


@numba.njit(cache=True, inline="always")
def _observe(i, x, k, u, odometer, signals, per_env, bounds, settings, obs, out):
    # Indexes signals[kk, i, j] directly: a row view would cost reference counting per call.
    kk = k[i]
    z = signals[kk, i, 0]
    setpoint = signals[kk, i, _SETPOINT]
    rope = x[i, 3] + signals[kk, i, _NOISE]
    # net_heave is the sample forecasts are made from; the payload's columns take the heave's
    # estimate (the same value but with mru_history_s > 0)
    values = (rope, x[i, 0], x[i, 1] / PRESSURE_SCALE_PA, x[i, 2] / per_env[i, 1],
              signals[kk, i, _FORECAST_HEAVE], signals[kk, i, 1], signals[kk, i, 2], z + rope, setpoint,
              z + rope - setpoint, odometer[i], z + odometer[i] - setpoint)
    m = N_MEASUREMENTS  # a module constant: numba compiles it in
    newest = (int(settings[5]) - 1) * m
    for j in range(newest):  # the older frames move back by one
        obs[i, j] = obs[i, j + m]
    for j in range(m):
        obs[i, newest + j] = min(max(values[j], -bounds[newest + j]), bounds[newest + j])
    first_preview = newest + m
    for j in range(_PREVIEW, signals.shape[2]):
        c = first_preview + j - _PREVIEW
        obs[i, c] = min(max(signals[kk, i, j], -bounds[c]), bounds[c])
    # info: t, z_winch, rope, payload, u, x_p, reference (the truth, as the reward sees it)
    z_true = signals[kk, i, _TRUE_HEAVE]
    out[i, 3] = kk * settings[4]
    out[i, 4] = z_true
    out[i, 5] = x[i, 3]
    out[i, 6] = z_true + x[i, 3]
    out[i, 7] = u[i]
    out[i, 8] = x[i, 0]
    out[i, 9] = setpoint - z_true


@numba.njit(cache=True)
def _step_all(active, x, k, u, odometer, actions, signals, disturbance, per_env, settings, bounds, coef,
              obs, out, substeps):
    command_scale, rope_travel, command_penalty, n_steps = settings[0], settings[1], settings[2], settings[3]
    sim_dt = settings[6]
    for i in range(x.shape[0]):
        if not active[i] or k[i] >= n_steps:
            continue
        a = actions[i]
        u[i] = a * command_scale
        kk = k[i]
        for s in range(disturbance.shape[2]):
            substeps[i, s, 0] = x[i, 3]
            substeps[i, s, 1] = x[i, 0]
            substeps[i, s, 2] = u[i]
            speed_before = x[i, 2]
            step_row_nb(x, i, u[i], disturbance[kk, i, s], coef, i)
            # the drum's odometer: the rope speed integrated at the plant step, as the causal
            # controllers' compiled loop integrates it (baselines.causal_loop)
            odometer[i] += 0.5 * sim_dt * (speed_before + x[i, 2])
        k[i] = kk + 1
        # The true payload, not the one the motion sensor implies: under a non-ideal MRU the
        # reward must rank policies as the leaderboard's metric does.
        error = (signals[kk + 1, i, _TRUE_HEAVE] + x[i, 3] - signals[kk + 1, i, _SETPOINT]) / per_env[i, 0]
        out[i, 0] = -error * error - command_penalty * a * a
        out[i, 1] = 1.0 if abs(x[i, 3]) > rope_travel else 0.0
        out[i, 2] = 1.0 if k[i] >= n_steps else 0.0
        _observe(i, x, k, u, odometer, signals, per_env, bounds, settings, obs, out)
