"""``lqg``: LQ-optimal tracking on the nominal plant with the predictor's wave model, causal.

Design (all on the nominal winch, ``WinchParams()`` by default; never the scenario's)
-----------------------------------------------------------------------------------
* Plant: eqs. 11-15 discretised exactly (ZOH) at the control period ``Ts`` (20 Hz), the pressure
  scaled to 1e7 Pa for the Riccati solvers.
* LQ tracking: ``min sum q (zw_k - s + z_k)^2 + rho u_k^2``. With the rope measured from the
  setpoint, ``x4 = zw - s``, the steady state of a constant setpoint is the origin, so no setpoint
  state is needed; the net heave enters through its forecast. For a future reference ``r_j``
  known over the horizon the optimum is ``u_k = -K x_k + sum_j Kf_j r_{k+1+j}`` with
  ``K = (rho + B'PB)^-1 B'PA``, ``Kf_j = (rho + B'PB)^-1 B' (Acl')^j C' q`` (``P``: the DARE of
  the plant, ``Acl = A - BK``). On the AR model's forecast (certainty equivalence) this is
  exactly the LQ gain of the plant augmented with the AR(p) companion model
  (``control.dlqr`` on ``[[A, 0], [0, Aw]]``; tests check it), but it keeps its meaning when the
  predictor re-identifies its coefficients on line, without solving a Riccati equation in the loop.
* Kalman filter: the swash angle, pressure and rope speed are measured; the rope length is
  estimated by a Kalman filter whose prediction is the odometer (rope speed integrated at the
  plant step) and whose measurement is the noisy encoder (:func:`kalman_gain`). A filter on the
  nominal dynamics instead drifts wherever the true winch differs (friction +30 %: 92 % against
  97 % with the odometer, seed 7).
* Anti-windup: the law has no integrator and the estimator runs on measured signals (the swash
  it sees is the one the end stops hold), so a setpoint step or a saturated swash leaves no
  state to unwind; the command is clipped to the command limit.

Until the predictor has ``fit_s`` of samples (30 s of the 60 s unscored warm-up) the ``ff-pd``
law runs on the filtered state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ahc_env.plant import WinchParams, discretize
from ahc_env.sensors.compensation import DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S, require_band_edge, require_gain_window
from ahc_env.sensors.estimator import require_history
from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs
from baselines.causal_loop import LAW_LQG, CausalLaw, run_causal
from baselines.ff_pd import FFPDConfig, ff_pd_gains

#: Pressure scale of the design coordinates, Pa.
PRESSURE_SCALE_PA = 1e7


@dataclass(frozen=True)
class LQGConfig:
    """Tuning of ``lqg`` (and the estimator/predictor ``mpc-predict`` shares).

    Attributes
    ----------
    control_dt : float
        Control period ``Ts``, s.
    q, rho : float
        LQ weights on the squared payload error (1/m^2) and the squared command.
    preview_steps : int
        Terms of the preview sum (the closed loop has forgotten a forecast this far ahead).
    order, fit_s, refit_s, window_s : predictor: AR order, first fit after ``fit_s``, refit
        every ``refit_s`` on the last ``window_s`` (s).
    encoder_std_m : float
        Kalman measurement noise: the rope-length encoder, m.
    odometer_std_m : float
        Kalman process noise: error of the integrated rope speed per control period, m.
    mru_band_rad_s : float
        Band edge of the compensation of the fitted MRU's heave filter, rad/s
        (:mod:`ahc_env.sensors.compensation`); 0 feeds the MRU's output as it is.
    mru_gain_window_s : float
        Window of the compensation's in-band gain correction, s (0: none; without the
        compensation there is no gain to correct).
    mru_history_s : float
        History the heave and rate are then estimated from, s (0: none; 10 for
        ``mpc-predict-6s-history``; :mod:`ahc_env.sensors.estimator`).
    """

    control_dt: float = 0.05
    q: float = 1.0
    rho: float = 1e-4
    preview_steps: int = 120
    order: int = 12
    fit_s: float = 30.0
    refit_s: float = 60.0
    window_s: float = 120.0
    encoder_std_m: float = 0.05
    odometer_std_m: float = 1e-5
    command_limit: float = COMMAND_LIMIT
    mru_band_rad_s: float = DEFAULT_BAND_RAD_S
    mru_gain_window_s: float = DEFAULT_GAIN_WINDOW_S
    mru_history_s: float = 0.0

    def __post_init__(self):
        for name in ("control_dt", "q", "rho", "fit_s", "refit_s", "window_s", "command_limit", "encoder_std_m",
                     "odometer_std_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        require_band_edge("mru_band_rad_s", self.mru_band_rad_s)
        require_gain_window("mru_gain_window_s", self.mru_gain_window_s)
        require_history("mru_history_s", self.mru_history_s, self.mru_band_rad_s)
        if self.preview_steps < 1 or self.order < 1:
            raise ValueError("preview_steps and order must be >= 1")
        if self.window_s < self.fit_s:
            raise ValueError(f"window_s ({self.window_s}) must be >= fit_s ({self.fit_s})")

    def samples(self, seconds: float) -> int:
        return int(round(seconds / self.control_dt))


def _scale() -> np.ndarray:
    return np.diag([1.0, 1.0 / PRESSURE_SCALE_PA, 1.0, 1.0])


def nominal_discrete(nominal: WinchParams, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)`` of the nominal plant at ``dt_s`` in raw units (exact ZOH)."""
    disc = discretize(nominal, dt_s)
    return np.array(disc.Ad), np.array(disc.Gamma_u)


def lq_preview_gains(config: LQGConfig, nominal: WinchParams) -> tuple[np.ndarray, np.ndarray]:
    """``(K, Kf)``: state gain (raw units, 4) and preview gains on ``r_{k+1..k+N}`` (N)."""
    Ad, Bd = nominal_discrete(nominal, config.control_dt)
    S = _scale()
    A = S @ Ad @ np.linalg.inv(S)
    B = (S @ Bd).reshape(4, 1)
    C = np.array([[0.0, 0.0, 0.0, 1.0]])
    Q = config.q * C.T @ C
    P = scipy.linalg.solve_discrete_are(A, B, Q, np.array([[config.rho]]))
    den = config.rho + float((B.T @ P @ B)[0, 0])
    K = (B.T @ P @ A).ravel() / den
    Acl = A - B @ K.reshape(1, 4)
    Kf = np.empty(config.preview_steps)
    vec = C.T.ravel() * config.q
    for j in range(config.preview_steps):
        Kf[j] = float(B.ravel() @ vec) / den
        vec = Acl.T @ vec
    return K @ S, Kf


def kalman_gain(config: LQGConfig) -> float:
    """Steady-state gain (current-estimator form) of the rope-length filter.

    Model, per control period: ``zw_{k+1} = zw_k + odometer increment + w`` (``w``: odometer
    error, std ``odometer_std_m``), ``y_k = zw_k + n`` (``n``: encoder, std ``encoder_std_m``).
    """
    P = scipy.linalg.solve_discrete_are(np.ones((1, 1)), np.ones((1, 1)), np.array([[config.odometer_std_m**2]]),
                                        np.array([[config.encoder_std_m**2]]))
    return float(P[0, 0] / (P[0, 0] + config.encoder_std_m**2))


class LQGController(Controller):
    """LQ preview tracking on the AR forecast with a Kalman filter and anti-windup (causal)."""

    name = "lqg"
    knowledge = "causal"

    def __init__(self, config: LQGConfig = LQGConfig(), nominal: WinchParams | None = None) -> None:
        self.config = config
        self.nominal = nominal if nominal is not None else WinchParams()
        self.control_dt = config.control_dt
        self.K, self.Kf = lq_preview_gains(config, self.nominal)
        self.kf_gain = kalman_gain(config)
        self.ff = ff_pd_gains(FFPDConfig(control_dt=config.control_dt), self.nominal)

    def predictor_args(self, horizon: int) -> dict:
        c = self.config
        return dict(n_fit=c.samples(c.fit_s), refit_every=c.samples(c.refit_s), order=c.order,
                    window=c.samples(c.window_s), horizon=horizon)

    def causal_law(self) -> CausalLaw:
        """The law as :func:`baselines.causal_loop.causal_update` runs it."""
        c = self.config
        return CausalLaw(LAW_LQG, self.ff, c.control_dt, c.command_limit, kalman=self.kf_gain, lq=(self.K, self.Kf),
                         mru_band_rad_s=c.mru_band_rad_s, mru_gain_window_s=c.mru_gain_window_s,
                         mru_history_s=c.mru_history_s, **self.predictor_args(c.preview_steps))

    def run(self, inputs: LoopInputs) -> LoopHistory:
        return run_causal(self.causal_law(), inputs)
