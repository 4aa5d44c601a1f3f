"""A causal controller stepped one control period at a time from AHC-v0's observations.

The compiled loop (:func:`baselines.causal_loop.causal_loop`) runs ``ff-pd``, ``lqg`` or
``mpc-predict`` over a whole record at once. A policy that builds on one of them (a residual agent,
whose network adds a correction to the controller's command) needs it step by step, from the
observation the env gives: :class:`CausalStepper` is that, for a batch of envs, through the same
update, :func:`baselines.causal_loop.causal_update`. What it reads is the newest frame of the
observation (the encoder's rope length, the swash angle, the pressure, the rope speed, the MRU's
net heave with its velocity and acceleration, the setpoint and the drum's odometer): what the
compiled loop reads, so it stays causal.

The odometer (``rope_odometer``) is the env's: the rope speed integrated at the env's plant step,
as the compiled loop integrates it. So the stepper is the compiled loop but for the float32 in
which the observation holds its values. The observed rope speed (in full-swash units) is turned
back into m/s with the *nominal* winch's full-swash speed, so the scenario's true winch does not
enter. The compensation of a real MRU's heave filter, which the
compiled loop applies to its samples (``mru_band_rad_s``, ``mru_gain_window_s``), is the env's
here: the stepper reads the heave as the observation shows it, so under a real MRU it is the
compiled controller only when the env's two settings equal the controller's
(``tests/test_mru_compensation.py``). With the env's history estimate (``mru_history_s``) the
law's heave is the estimate, which the payload's estimate holds (less the measured rope), and the
predictor's the compensated sample in ``net_heave``, as in the compiled loop.
:class:`StepperPolicy` wraps it as a ``predict`` policy, and tests score it against the compiled
loop.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

import baselines
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import PRESSURE_SCALE_PA, observation_names
from ahc_env.sensors.mru import MRU_PRESETS
# causal_update (and the predictor's refit inside it) is compiled into this module's kernels, and
# numba's on-disk cache does not see edits to the modules they call: after one, clear __pycache__
from baselines.causal_loop import EST_SIZE, CausalLaw, causal_update
from baselines.qp import qp_workspace_nb

#: Observation components the stepper reads (the newest frame), in the order :func:`_step_rows` takes them.
READS = ("rope_measured", "swash_angle", "pressure", "rope_speed", "net_heave", "net_heave_velocity",
         "net_heave_acceleration", "setpoint", "rope_odometer", "payload_estimate")


@numba.njit(cache=True)
def _step_rows(law, obs, cols, estimated, v_full, est, ar_coef, lags, ring, scratch, fc, work, kw,
               unit, xh, g, h, U, lam, active, qp_work, out,
               n_fit, refit_every, u_limit, ff, kf_gain, K, Kf, Fx, Fr, r_w, J, G, Gt, h0, hx):
    for i in range(obs.shape[0]):
        ym = float(obs[i, cols[0]])
        speed = float(obs[i, cols[3]]) * v_full
        zp = float(obs[i, cols[4]])
        # with the history estimate, net_heave is the predictor's sample and the payload's
        # estimate (heave + measured rope) holds the estimated heave
        z = float(obs[i, cols[9]]) - ym if estimated else zp
        out[i] = causal_update(law, float(obs[i, cols[7]]), z, zp, float(obs[i, cols[5]]),
                               float(obs[i, cols[6]]), float(obs[i, cols[1]]), float(obs[i, cols[2]]) * PRESSURE_SCALE_PA,
                               speed, ym, float(obs[i, cols[8]]), est[i], ar_coef[i], lags[i], ring[i], scratch[i], fc[i], work[i],
                               kw[i], unit[i], xh[i], g[i], h[i], U[i], lam[i], active[i], qp_work[i],
                               n_fit, refit_every, u_limit, ff, kf_gain, K, Kf, Fx, Fr, r_w, J, G, Gt, h0, hx)


class CausalStepper:
    """``n`` copies of a causal controller, each stepped from its env's observation.

    Parameters
    ----------
    controller : one of :data:`RESIDUAL_BASES`
        A controller with ``causal_law()`` (:class:`~baselines.causal_loop.CausalLaw`) and
        ``nominal`` (its design winch), as :func:`baselines.make` builds them.
    config : AHCConfig
        The env's layout (its observation and control period); its scenario is not read.
    n : int
        Number of envs (rows of the observations :meth:`command` takes).
    """

    def __init__(self, controller: Any, config: AHCConfig, n: int) -> None:
        law_of = getattr(controller, "causal_law", None)
        if law_of is None:
            raise ValueError(f"controller {getattr(controller, 'name', controller)!r} is not a causal controller "
                             f"with a stepping law; use one of {', '.join(RESIDUAL_BASES)}")
        law: CausalLaw = law_of()
        if abs(law.control_dt - config.control_dt) > 1e-12:
            raise ValueError(f"controller {controller.name!r} runs every {law.control_dt} s but the env's control_dt "
                             f"is {config.control_dt} s; they must be equal")
        if int(n) < 1:
            raise ValueError(f"n must be >= 1, got {n!r}")
        names = observation_names(config)
        self.cols = np.array([names.index(r) for r in READS], dtype=np.int64)
        self.estimated = bool(config.mru_history_s > 0)
        self.law, self.n = law, int(n)
        self.command_scale = float(config.command_scale)
        self.v_full = float(controller.nominal.max_rope_speed_m_s)
        self._constants = law.constants()
        nc, m = law.qp_size()
        p, n = law.order, self.n
        U, lam, active, qp_work = qp_workspace_nb(nc, m)
        self._buffers = (np.zeros((n, EST_SIZE)), np.zeros((n, p)), np.zeros((n, p)), np.zeros((n, law.window)),
                         np.zeros((n, law.window)), np.zeros((n, max(law.horizon, 1))), np.zeros((n, p)),
                         np.zeros((n, p)), np.zeros((n, p)), np.zeros((n, 4)), np.zeros((n, nc)), np.zeros((n, m)),
                         np.repeat(U[None], n, 0), np.repeat(lam[None], n, 0), np.repeat(active[None], n, 0),
                         np.repeat(qp_work[None], n, 0))
        self._out = np.zeros(n)

    def reset(self, rows: np.ndarray | None = None) -> None:
        """Start the controllers of ``rows`` (a boolean mask; all by default) afresh."""
        mask = np.ones(self.n, dtype=bool) if rows is None else np.asarray(rows, dtype=bool).reshape(self.n)
        for buf in self._buffers:
            buf[mask] = 0

    def command(self, obs: np.ndarray) -> np.ndarray:
        """The swash command of each row for observations ``obs`` (n, obs size), swash units."""
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[0] != self.n or obs.shape[1] <= self.cols.max():
            raise ValueError(f"obs must have shape ({self.n}, {self.cols.max() + 1} or more), got {obs.shape}")
        _step_rows(self.law.law, obs, self.cols, self.estimated, self.v_full, *self._buffers, self._out, *self._constants)
        return self._out.copy()

    def action(self, obs: np.ndarray) -> np.ndarray:
        """:meth:`command` as AHC-v0's action: over the command scale, within [-1, 1]."""
        return np.clip(self.command(obs) / self.command_scale, -1.0, 1.0)


def stepper_state(state: Any, controller: Any, config: AHCConfig, obs: np.ndarray,
                  episode_start: Any) -> tuple[CausalStepper, np.ndarray]:
    """The stepper a ``predict`` call carries in its ``state`` (a new one for a new batch size),
    with the rows that start an episode reset; and ``obs`` as a batch."""
    batch = np.asarray(obs)
    batch = batch.reshape(1, -1) if batch.ndim == 1 else batch
    if not isinstance(state, CausalStepper) or state.n != batch.shape[0]:
        state = CausalStepper(controller, config, batch.shape[0])
    elif episode_start is not None:
        state.reset(np.broadcast_to(np.asarray(episode_start, dtype=bool), (state.n,)))
    return state, batch


class StepperPolicy:
    """A causal controller as a ``predict`` policy on AHC-v0 (its state rides in ``state``)."""

    supports_batch = True
    knowledge = "causal"

    def __init__(self, controller: Any, env_kwargs: dict[str, Any] | None = None) -> None:
        self.controller = controller
        self.name = f"{controller.name}-stepped"
        self.env_kwargs = dict(env_kwargs or {})
        self.config = AHCConfig.from_kwargs(**self.env_kwargs)
        self.control_dt = self.config.control_dt

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, CausalStepper]:
        stepper, batch = stepper_state(state, self.controller, self.config, observation, episode_start)
        action = stepper.action(batch).astype(np.float32)[:, None]
        return (action if np.ndim(observation) > 1 else action[0]), stepper


#: Controllers a residual agent may build on (the causal ones :class:`CausalStepper` steps).
RESIDUAL_BASES = ("ff-pd", "lqg", "mpc-predict", "mpc-predict-6s")


#: Motion sensors a residual's correction may be restricted to (``ahc_env.sensors.mru.MRU_PRESETS``).
RESIDUAL_SENSORS = ("ideal", "realistic")


def check_residual(residual: Any, who: str) -> dict[str, Any]:
    """The residual description ``{"base": NAME, "scale": FRACTION[, "mru": SENSOR]}`` checked and
    normalised; one-line ``ValueError`` naming ``who`` and the allowed values otherwise. ``mru``
    restricts the correction to envs with that motion sensor (an agent per sensing
    configuration): under any other the agent is its base alone."""
    if not isinstance(residual, dict) or not {"base", "scale"} <= set(residual) <= {"base", "scale", "mru"}:
        raise ValueError(f"{who}: residual must be a mapping with keys base and scale (and optionally mru), "
                         f"got {residual!r}")
    base, scale, mru = residual["base"], residual["scale"], residual.get("mru")
    if base not in RESIDUAL_BASES:
        raise ValueError(f"{who}: residual base must be one of {list(RESIDUAL_BASES)}, got {base!r}")
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (0.0 < float(scale) <= 1.0):
        raise ValueError(f"{who}: residual scale must be a number in (0, 1] (a fraction of the full action), "
                         f"got {scale!r}")
    if mru is not None and mru not in RESIDUAL_SENSORS:
        raise ValueError(f"{who}: residual mru must be one of {list(RESIDUAL_SENSORS)} or absent, got {mru!r}")
    return {"base": str(base), "scale": float(scale), **({"mru": mru} if mru is not None else {})}


def residual_action(base: np.ndarray, correction: Any, scale: float) -> np.ndarray:
    """``clip(base + scale * correction, -1, 1)``, float64, shaped as ``base``: the action a residual
    agent applies (one formula for training and evaluation)."""
    return np.clip(base + scale * np.asarray(correction, dtype=np.float64).reshape(base.shape), -1.0, 1.0)


def residual_stepper(residual: dict[str, Any], config: AHCConfig, n: int, who: str) -> CausalStepper:
    """The base controller of a training env for ``residual`` (checked), ``n`` rows; ``ValueError``
    when the correction is restricted to a motion sensor that not every episode of ``config`` has."""
    spec = check_residual(residual, who)
    mru = spec.get("mru")
    if mru is not None and sensor_matches(mru, config) != {True}:
        raise ValueError(f"{who}: residual mru {mru!r}: the correction is for that motion sensor alone, so every "
                         f"training episode must have it (env_kwargs mru, or randomize mru: [{mru}])")
    return CausalStepper(baselines.make(spec["base"]), config, n)


def episode_sensors(config: AHCConfig) -> tuple[Any, ...]:
    """The motion sensors the episodes of ``config`` are drawn with (``randomize``'s choices, else its ``mru``)."""
    return tuple((config.choices or {}).get("mru", ())) or (config.mru,)


def sensor_matches(mru: str, config: AHCConfig) -> set[bool]:
    """For each motion sensor the episodes of ``config`` may have, whether it is the ``mru`` preset
    (``{True}``: all are, ``{False}``: none is, both: a mix)."""
    return {unit == MRU_PRESETS[mru] for unit in episode_sensors(config)}


class ResidualPolicy:
    """A learned correction on a causal controller: the action is
    ``clip(base + scale * network, -1, 1)``, ``base`` the controller's command stepped from the
    same observation (:class:`CausalStepper`, designed on the nominal winch) over the command
    scale, ``network`` the wrapped predictor's action. Causal as the controller is.

    Parameters
    ----------
    network : object with ``predict``
        The learned part on raw observations (e.g. an :class:`ahc_env.agent_card.NormalizedModel`).
    base : str
        One of :data:`RESIDUAL_BASES`.
    scale : float
        The network's reach, a fraction of the full action (0, 1].
    env_kwargs : dict
        The interface the network was trained with (its ``control_dt`` and ``command_scale``).
    mru : str, optional
        The motion sensor the correction was trained for (:data:`RESIDUAL_SENSORS`); elsewhere
        :meth:`for_config` gives the base alone.
    """

    supports_batch = True
    knowledge = "causal"

    def __init__(self, network: Any, base: str, scale: float, env_kwargs: dict[str, Any] | None = None,
                 name: str | None = None, mru: str | None = None) -> None:
        spec = check_residual({"base": base, "scale": scale, "mru": mru}, "ResidualPolicy")
        self.base, self.scale, self.mru = spec["base"], spec["scale"], spec.get("mru")
        self.network = network
        self.controller = baselines.make(self.base)
        self.env_kwargs = dict(env_kwargs or {})
        self.config = AHCConfig.from_kwargs(**self.env_kwargs)
        self.control_dt = self.config.control_dt
        self.name = name or f"residual-{self.base}"

    @property
    def model(self) -> Any:
        """The network's SB3 model (its spaces are the policy's)."""
        return getattr(self.network, "model", None)

    def for_config(self, config: AHCConfig) -> Any:
        """What runs in an env of ``config``: this policy, or its base alone where the correction
        is restricted to another motion sensor (the runner asks once per batch of episodes)."""
        if self.mru is None:
            return self
        matches = sensor_matches(self.mru, config)
        if matches == {True}:
            return self
        if matches == {False}:
            return StepperPolicy(self.controller, self.env_kwargs)
        raise ValueError(f"policy {self.name!r}: its correction is for the {self.mru} MRU alone, and these episodes "
                         "draw their motion sensor from a mix; run it on one sensor at a time")

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, tuple[CausalStepper, Any]]:
        stepper_in, network_state = state if isinstance(state, tuple) else (None, None)
        stepper, batch = stepper_state(stepper_in, self.controller, self.config, observation, episode_start)
        correction, network_state = self.network.predict(batch, state=network_state, episode_start=episode_start,
                                                         deterministic=deterministic)
        action = residual_action(stepper.action(batch), correction, self.scale).astype(np.float32)[:, None]
        return (action if np.ndim(observation) > 1 else action[0]), (stepper, network_state)


__all__ = ["READS", "RESIDUAL_BASES", "RESIDUAL_SENSORS", "CausalStepper", "ResidualPolicy", "StepperPolicy",
           "check_residual", "episode_sensors", "residual_action", "residual_stepper", "sensor_matches",
           "stepper_state"]
