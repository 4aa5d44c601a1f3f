"""The compiled closed loop of the causal controllers (``ff-pd``, ``lqg``, ``mpc-predict``).

What a causal controller sees at a control instant ``t_k`` (and nothing else): the MRU's net heave
``z(t_k)`` with its velocity and acceleration (an ideal MRU: ``-reference[0..2]`` with the setpoint
removed), the setpoint commanded now, the swash angle, the pressure difference and the rope speed,
and the rope length with encoder noise. Not the heave's higher derivatives, not the future, not
the true plant: every model here is the controller's nominal one.

One loop, one plant kernel (:func:`ahc_env.plant.step_inplace_nb`, 1 ms); every ``Ts`` the loop

1. stores ``z(t_k)`` for the vessel-motion predictor (:mod:`ahc_env.sensors.predictor`): once
   ``n_fit`` samples are in it fits the AR model, then refits every ``refit_every`` samples (with
   the MRU history estimate, the predictor's sample is the compensated heave and its forecast is
   moved by the estimate's correction now: :attr:`ahc_env.envs.episode.Episode.forecast_heave`);
2. estimates the rope length: a Kalman filter whose prediction is the odometer (the measured
   rope speed integrated by the trapezoidal rule at every plant step, which no model error
   biases) and whose measurement is the noisy encoder (steady-state gain, current form); the
   swash angle, pressure and rope speed are measured and used as they are;
3. computes the command: the ``ff-pd`` law while the predictor is not fitted yet (and always for
   ``ff-pd``), else the LQ preview law or the MPC on the AR forecast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ahc_env.numba_intrinsics import monotonic_ns
from ahc_env.plant import step_inplace_nb
from ahc_env.envs.episode import estimate_from_history
from ahc_env.sensors.compensation import compensate_heave
from baselines.base import LoopHistory, LoopInputs, simulated_plant
from baselines.qp import qp_workspace_nb, solve_qp_nb
from ahc_env.sensors.predictor import ar_forecast_nb, ar_refit_nb, ar_update_nb

LAW_FF_PD = 0
LAW_LQG = 1
LAW_MPC = 2


@numba.njit(cache=True)
def ff_pd_law(z_vel, z_acc, payload_err, payload_vel, ff):
    """``u = -(v + T a) / v_full - Kp (p - s) - Kd p'`` with ``ff = [T, v_full, Kp, Kd]``."""
    return -(z_vel + ff[0] * z_acc) / ff[1] - ff[2] * payload_err - ff[3] * payload_vel


@numba.njit(cache=True)
def preview_on_lags(ar_coef, Kf, kw, unit, fc, work):
    """``kw`` with ``sum_j Kf_j z_hat(k + 1 + j) = kw . lags``: the AR forecast is linear in the
    lag buffer, so the LQ preview sum collapses to ``p`` gains per fit (the augmented-system
    LQ gain on the wave states)."""
    p = ar_coef.shape[0]
    for i in range(p):
        for j in range(p):
            unit[j] = 0.0
        unit[i] = 1.0
        ar_forecast_nb(ar_coef, unit, fc, work)
        acc = 0.0
        for h in range(Kf.shape[0]):
            acc += Kf[h] * fc[h]
        kw[i] = acc


#: Layout of a causal controller's scalar state (``est``): the odometer reading at the last
#: update, the rope-length estimate, the predictor's sample count, whether it is fitted, its
#: number of fits, and the last command.
EST_ODO_LAST, EST_ZW_HAT, EST_COUNT, EST_FITTED, EST_FITS, EST_U = range(6)
EST_SIZE = 6


@numba.njit(cache=True)
def causal_update(law, s, z, zp, v, a, swash, pressure, speed, ym, odo, est,
                  ar_coef, lags, ring, scratch, fc, work, kw, unit, xh, g, h, U, lam, active, qp_work,
                  n_fit, refit_every, u_limit, ff, kf_gain, K, Kf, Fx, Fr, r_w, J, G, Gt, h0, hx):
    """One control update of a causal controller (steps 1-3 of the module docstring); returns the
    command, clipped to ``u_limit``.

    What it reads is what the controller measures at this instant: the setpoint ``s``, the MRU's
    net heave ``z`` with its velocity ``v`` and acceleration ``a`` (and ``zp``, the heave sample
    the predictor takes: ``z`` but under the history estimate), the swash angle, the pressure
    (Pa) and the rope speed (m/s), the encoder's rope length ``ym`` (m) and the odometer ``odo``
    (the rope speed integrated since the start, m). ``est`` (:data:`EST_SIZE`) and the predictor
    and QP buffers are its state, updated in place; the rest are the law's constants (see
    :func:`causal_loop`).
    """
    p = ar_coef.shape[0]
    u = est[EST_U]
    # the forecast is of the predictor's samples; the law's present heave moves it (0 but under
    # the history estimate)
    offset = z - zp
    count = int(est[EST_COUNT])
    fitted = est[EST_FITTED] > 0.0
    # 1. predictor
    ar_update_nb(ar_coef, lags, ring, count, zp)
    count += 1
    if law != LAW_FF_PD:
        if count == n_fit or (fitted and refit_every > 0 and (count - n_fit) % refit_every == 0):
            # a stable model (ahc_env.sensors.predictor.stabilise_ar_nb): the forecast the MPCs
            # preview and lqg's wave model cannot explode on a least-squares pole outside the circle
            ar_refit_nb(ar_coef, ring, count, p, scratch)
            fitted = True
            est[EST_FITS] += 1.0
            if law == LAW_LQG:
                preview_on_lags(ar_coef, Kf, kw, unit, fc, work)
    est[EST_COUNT] = count
    est[EST_FITTED] = 1.0 if fitted else 0.0
    # 2. rope-length Kalman filter: the odometer (rope speed integrated at the plant step)
    # drives the prediction, the noisy encoder corrects it
    zw_pred = est[EST_ZW_HAT] + (odo - est[EST_ODO_LAST])
    est[EST_ODO_LAST] = odo
    zw_hat = zw_pred + kf_gain * (ym - zw_pred)
    est[EST_ZW_HAT] = zw_hat
    xh[0] = swash
    xh[1] = pressure
    xh[2] = speed
    xh[3] = zw_hat
    # 3. the law
    if law == LAW_FF_PD or not fitted:
        if law == LAW_FF_PD:
            u = ff_pd_law(v, a, z + ym - s, v + speed, ff)
        else:
            u = ff_pd_law(v, a, z + zw_hat - s, v + speed, ff)
    elif law == LAW_LQG:
        # state with the rope measured from the setpoint (steady state: zw = s)
        u = -(K[0] * xh[0] + K[1] * xh[1] + K[2] * xh[2] + K[3] * (xh[3] - s))
        for j in range(p):
            u -= kw[j] * lags[j]
        if offset != 0.0:
            for j in range(Kf.shape[0]):
                u -= Kf[j] * offset
    else:
        ar_forecast_nb(ar_coef, lags, fc, work)
        nc = J.shape[0]
        m = G.shape[0]
        n_p = Fr.shape[1]
        for i in range(nc):
            acc = 0.0
            for c in range(4):
                acc += Fx[i, c] * xh[c]
            for j in range(n_p):
                acc -= Fr[i, j] * (s - fc[j] - offset)
            g[i] = acc
        g[0] -= r_w * u
        for i in range(m):
            h[i] = h0[i] + hx[i] * xh[0]
        st, na, it = solve_qp_nb(J, G, Gt, h, g, U, lam, active, qp_work, 50 * m)
        if st == 0:
            u = U[0]
        else:
            u = xh[0]  # no certified solution: hold the swash where it is
    u = min(max(u, -u_limit), u_limit)
    est[EST_U] = u
    return u


@numba.njit(cache=True)
def causal_loop(law, steps_per, ref, setpoint, noise, dist, plant_coef, u_limit, ff,
                n_fit, refit_every, ar_coef, ring, horizon,
                h_s, kf_gain, K, Kf,
                Fx, Fr, r_w, J, G, Gt, h0, hx,
                command, swash, rope, solve_ns):
    """Run the loop (see the module docstring); returns the number of AR fits done.

    ``ref``: the measured reference (3, n), or with a fourth row the reference of the heave the
    predictor takes (:func:`compensated_measurement` under the history estimate).
    ``ar_coef`` (p,) and ``ring`` (window,) are the predictor's state; ``horizon`` the forecast
    length, steps of ``Ts``. ``h_s``: plant step, s; ``kf_gain``: the rope-length Kalman gain
    (current form). ``K`` (4,) and ``Kf`` (horizon,): LQ state and preview gains. ``Fx ... hx``:
    the condensed MPC QP (see :mod:`baselines.mpc`). ``solve_ns`` (per update): compute time.
    """
    n = dist.shape[0]
    p = ar_coef.shape[0]
    x = np.zeros(4)
    xh = np.zeros(4)
    est = np.zeros(EST_SIZE)
    odo = 0.0
    lags = np.zeros(p)
    fc = np.zeros(max(horizon, 1))
    work = np.zeros(p)
    scratch = np.zeros(ring.shape[0])
    kw = np.zeros(p)
    unit = np.zeros(p)
    nc = J.shape[0]
    m = G.shape[0]
    g = np.zeros(nc)
    h = np.zeros(m)
    U, lam, active, qp_work = qp_workspace_nb(nc, m)
    u = 0.0
    k_ctl = 0
    for k in range(n):
        if k % steps_per == 0:
            t0 = monotonic_ns()
            s = setpoint[k]
            z = -(ref[0, k] - s)
            zp = -(ref[3, k] - s) if ref.shape[0] > 3 else z
            u = causal_update(law, s, z, zp, -ref[1, k], -ref[2, k], x[0], x[1], x[2], x[3] + noise[k],
                              odo, est, ar_coef, lags, ring, scratch, fc, work, kw, unit, xh, g, h, U, lam, active,
                              qp_work, n_fit, refit_every, u_limit, ff, kf_gain, K, Kf, Fx, Fr, r_w, J, G, Gt, h0, hx)
            solve_ns[k_ctl] = monotonic_ns() - t0
            k_ctl += 1
        command[k] = u
        swash[k] = x[0]
        rope[k] = x[3]
        speed_before = x[2]
        step_inplace_nb(x, u, dist[k], plant_coef)
        odo += 0.5 * h_s * (speed_before + x[2])
    command[n] = command[n - 1] if n > 0 else 0.0
    swash[n] = x[0]
    rope[n] = x[3]
    return int(est[EST_FITS])


def empty_mpc_args() -> tuple:
    """Placeholders for the MPC arguments of :func:`causal_loop` when the law is not the MPC."""
    one = np.zeros((1, 1))
    return (np.zeros((1, 4)), np.zeros((1, 1)), 0.0, one, np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2),
            np.zeros(2))


def check_finite_inputs(inputs) -> None:
    """Raise ``ValueError`` if a measurement the controller reads is NaN or inf."""
    for name, arr in (("measured_reference", inputs.measured_reference), ("setpoint", inputs.setpoint),
                      ("noise", inputs.noise), ("disturbance", inputs.disturbance)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"inputs.{name} contains NaN or inf; the causal controllers need finite "
                             "measurements")


@dataclass(frozen=True, eq=False)
class CausalLaw:
    """Everything :func:`causal_update` needs besides the measurements: one causal controller.

    ``law`` is :data:`LAW_FF_PD`, :data:`LAW_LQG` or :data:`LAW_MPC`; ``ff`` the ``ff-pd`` gains
    (the law before the predictor is fitted); ``control_dt`` s and ``command_limit`` (swash
    command units). The predictor fits after ``n_fit`` samples and refits every ``refit_every``
    (0: never) on the last ``window``, AR ``order``, forecasting ``horizon`` steps. ``kalman``:
    the rope-length filter gain (0: the encoder alone); ``lq``: ``(K, Kf)``; ``mpc``: the condensed
    QP's ``(Fx, Fr, r_w, J, G, Gt, h0, hx)`` (see :mod:`baselines.mpc`). ``mru_band_rad_s``: band
    edge of the compensation of the fitted MRU's heave filter (0: none), ``mru_gain_window_s`` its
    in-band gain's window (0: none), ``mru_history_s`` the history the heave and rate are then
    estimated from (0: none; :mod:`ahc_env.sensors.estimator`), applied by :func:`run_causal` to the
    samples the law reads.
    """

    law: int
    ff: np.ndarray
    control_dt: float
    command_limit: float
    n_fit: int = 1 << 62
    refit_every: int = 0
    order: int = 1
    window: int = 1
    horizon: int = 1
    kalman: float = 0.0
    lq: tuple | None = None
    mpc: tuple | None = None
    mru_band_rad_s: float = 0.0
    mru_gain_window_s: float = 0.0
    mru_history_s: float = 0.0

    def qp_size(self) -> tuple[int, int]:
        """``(moves, constraints)`` of the MPC's QP (the placeholders' sizes for the other laws)."""
        _, _, _, J, G, *_ = self.mpc if self.mpc is not None else empty_mpc_args()
        return J.shape[0], G.shape[0]

    def constants(self) -> tuple:
        """The trailing arguments of :func:`causal_update`, from ``n_fit`` on."""
        K, Kf = self.lq if self.lq is not None else (np.zeros(4), np.zeros(max(self.horizon, 1)))
        mpc = self.mpc if self.mpc is not None else empty_mpc_args()
        return (int(self.n_fit), int(self.refit_every), float(self.command_limit),
                np.ascontiguousarray(self.ff, dtype=float), float(self.kalman), np.ascontiguousarray(K),
                np.ascontiguousarray(Kf), *mpc)


def compensated_measurement(inputs: LoopInputs, steps_per: int, band_rad_s: float,
                            gain_window_s: float = 0.0, history_s: float = 0.0) -> np.ndarray:
    """``inputs.measured_reference`` as a law sampling it every ``steps_per`` plant steps sees it
    with the fitted MRU's heave filter compensated (:func:`ahc_env.sensors.compensation.compensate_heave`
    on those samples, each held over its control period), and with ``history_s`` > 0 its heave
    and rate estimated from their last ``history_s`` s (as the env shows them:
    :func:`ahc_env.envs.episode.estimate_from_history`) and a fourth row holding the compensated
    heave's reference, which the predictor takes; as it is for the ideal sensor or ``band_rad_s`` 0."""
    ref = inputs.measured_reference
    sensor = inputs.sensor
    if band_rad_s == 0 or sensor is None or sensor.filter_order == 0:
        return ref
    idx = np.arange(0, ref.shape[1], steps_per)
    setpoint = inputs.setpoint[idx]
    heave = np.stack([setpoint - ref[0, idx], -ref[1, idx], -ref[2, idx]], axis=1)
    seen = compensate_heave(heave, sensor, steps_per * inputs.dt_s, band_rad_s, gain_window_s)
    rows = []
    if history_s > 0:
        rows = [setpoint - seen[:, 0]]  # the predictor's samples
        seen = estimate_from_history(seen, sensor, steps_per * inputs.dt_s, band_rad_s, gain_window_s, history_s)
    held = np.stack([setpoint - seen[:, 0], -seen[:, 1], -seen[:, 2], *rows])
    return np.ascontiguousarray(np.repeat(held, steps_per, axis=1)[:, :ref.shape[1]])


def run_causal(law: CausalLaw, inputs: LoopInputs) -> LoopHistory:
    """Run :func:`baselines.causal_loop.causal_loop` with ``law`` on ``inputs``.

    ``inputs.plant`` is used only to simulate the winch (the plant kernel's coefficients).
    """
    check_finite_inputs(inputs)
    steps_per = inputs.steps_per(law.control_dt)
    n = inputs.n_steps
    rope, command, swash = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    solve_ns = np.zeros((n + steps_per - 1) // steps_per + 1, dtype=np.int64)
    plant_coef = simulated_plant(inputs).coef
    n_fit, refit_every, u_limit, ff, kf_gain, K, Kf, *mpc_args = law.constants()
    measured = compensated_measurement(inputs, steps_per, law.mru_band_rad_s, law.mru_gain_window_s,
                                       law.mru_history_s)
    fits = causal_loop(law.law, steps_per, np.ascontiguousarray(measured), inputs.setpoint,
                       inputs.noise, inputs.disturbance, plant_coef, u_limit, ff, n_fit, refit_every,
                       np.zeros(law.order), np.zeros(law.window), int(law.horizon), float(inputs.dt_s), kf_gain,
                       K, Kf, *mpc_args, command, swash, rope, solve_ns)
    return LoopHistory(inputs.t_s, inputs.z_winch, rope, command, swash,
                       {"control_time_s": solve_ns * 1e-9, "ar_fits": np.array([fits])})


__all__ = ["compensated_measurement", "LAW_FF_PD", "LAW_LQG", "LAW_MPC", "EST_SIZE", "CausalLaw", "causal_update", "causal_loop", "ff_pd_law", "empty_mpc_args", "check_finite_inputs", "run_causal"]
