"""The compiled closed loop of the causal controllers (``ff-pd``, ``lqg``, ``mpc-predict``).

What a causal controller sees at a control instant ``t_k`` (and nothing else): the MRU's net heave
``z(t_k)`` with its velocity and acceleration (an ideal MRU: ``-reference[0..2]`` with the setpoint
removed), the setpoint commanded now, the swash angle, the pressure difference and the rope speed,
and the rope length with encoder noise. Not the heave's higher derivatives, not the future, not
the true plant: every model here is the controller's nominal one.

One loop, one plant kernel (:func:`ahc_env.plant.step_inplace_nb`, 1 ms); every ``Ts`` the loop

1. stores ``z(t_k)`` for the vessel-motion predictor (:mod:`ahc_env.sensors.predictor`): once
   ``n_fit`` samples are in it fits the AR model, then refits every ``refit_every`` samples;
2. estimates the rope length: a Kalman filter whose prediction is the odometer (the measured
   rope speed integrated by the trapezoidal rule at every plant step, which no model error
   biases) and whose measurement is the noisy encoder (steady-state gain, current form); the
   swash angle, pressure and rope speed are measured and used as they are;
3. computes the command: the ``ff-pd`` law while the predictor is not fitted yet (and always for
   ``ff-pd``), else the LQ preview law or the MPC on the AR forecast.
"""

from __future__ import annotations

import numba
import numpy as np

from ahc_env.numba_intrinsics import monotonic_ns
from ahc_env.plant import step_inplace_nb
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


@numba.njit(cache=True)
def causal_loop(law, steps_per, ref, setpoint, noise, dist, plant_coef, u_limit, ff,
                n_fit, refit_every, ar_coef, ring, horizon,
                h_s, kf_gain, K, Kf,
                Fx, Fr, r_w, J, G, Gt, h0, hx,
                command, swash, rope, solve_ns):
    """Run the loop (see the module docstring); returns the number of AR fits done.

    ``ar_coef`` (p,) and ``ring`` (window,) are the predictor's state; ``horizon`` the forecast
    length, steps of ``Ts``. ``h_s``: plant step, s; ``kf_gain``: the rope-length Kalman gain
    (current form). ``K`` (4,) and ``Kf`` (horizon,): LQ state and preview gains. ``Fx ... hx``:
    the condensed MPC QP (see :mod:`baselines.mpc`). ``solve_ns`` (per update): compute time.
    """
    n = dist.shape[0]
    p = ar_coef.shape[0]
    x = np.zeros(4)
    xh = np.zeros(4)
    odo = 0.0
    odo_last = 0.0
    zw_hat = 0.0
    lags = np.zeros(p)
    fc = np.zeros(max(horizon, 1))
    work = np.zeros(p)
    scratch = np.zeros(ring.shape[0])
    kw = np.zeros(p)
    unit = np.zeros(p)
    count = 0
    fitted = False
    fits = 0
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
            v = -ref[1, k]
            a = -ref[2, k]
            ym = x[3] + noise[k]
            # 1. predictor
            ar_update_nb(ar_coef, lags, ring, count, z)
            count += 1
            if law != LAW_FF_PD:
                if count == n_fit or (fitted and refit_every > 0 and (count - n_fit) % refit_every == 0):
                    ar_refit_nb(ar_coef, ring, count, p, scratch)
                    fitted = True
                    fits += 1
                    if law == LAW_LQG:
                        preview_on_lags(ar_coef, Kf, kw, unit, fc, work)
            # 2. rope-length Kalman filter: the odometer (rope speed integrated at the plant step)
            # drives the prediction, the noisy encoder corrects it
            zw_pred = zw_hat + (odo - odo_last)
            odo_last = odo
            zw_hat = zw_pred + kf_gain * (ym - zw_pred)
            xh[0] = x[0]
            xh[1] = x[1]
            xh[2] = x[2]
            xh[3] = zw_hat
            # 3. the law
            if law == LAW_FF_PD or not fitted:
                if law == LAW_FF_PD:
                    u = ff_pd_law(v, a, z + ym - s, v + x[2], ff)
                else:
                    u = ff_pd_law(v, a, z + zw_hat - s, v + x[2], ff)
            elif law == LAW_LQG:
                # state with the rope measured from the setpoint (steady state: zw = s)
                u = -(K[0] * xh[0] + K[1] * xh[1] + K[2] * xh[2] + K[3] * (xh[3] - s))
                for j in range(p):
                    u -= kw[j] * lags[j]
            else:
                ar_forecast_nb(ar_coef, lags, fc, work)
                n_p = Fr.shape[1]
                for i in range(nc):
                    acc = 0.0
                    for c in range(4):
                        acc += Fx[i, c] * xh[c]
                    for j in range(n_p):
                        acc -= Fr[i, j] * (s - fc[j])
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
    return fits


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


def run_causal(law: int, ff: np.ndarray, inputs: LoopInputs, control_dt: float, command_limit: float,
               n_fit: int = 1 << 62, refit_every: int = 0, order: int = 1, window: int = 1, horizon: int = 1,
               kalman: float | None = None, lq: tuple | None = None, mpc: tuple | None = None) -> LoopHistory:
    """Run :func:`baselines.causal_loop.causal_loop` with the given law on ``inputs``.

    ``inputs.plant`` is used only to simulate the winch (the plant kernel's coefficients).
    """
    steps_per = inputs.steps_per(control_dt)
    n = inputs.n_steps
    rope, command, swash = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    solve_ns = np.zeros((n + steps_per - 1) // steps_per + 1, dtype=np.int64)
    plant_coef = simulated_plant(inputs).coef
    kf_gain = float(kalman) if kalman is not None else 0.0
    K, Kf = lq if lq is not None else (np.zeros(4), np.zeros(max(horizon, 1)))
    mpc_args = mpc if mpc is not None else empty_mpc_args()
    fits = causal_loop(law, steps_per, np.ascontiguousarray(inputs.measured_reference), inputs.setpoint, inputs.noise,
                       inputs.disturbance, plant_coef, float(command_limit), np.ascontiguousarray(ff, dtype=float),
                       int(n_fit), int(refit_every), np.zeros(order), np.zeros(window), int(horizon),
                       float(inputs.dt_s), kf_gain,
                       np.ascontiguousarray(K), np.ascontiguousarray(Kf), *mpc_args, command, swash, rope, solve_ns)
    return LoopHistory(inputs.t_s, inputs.z_winch, rope, command, swash,
                       {"control_time_s": solve_ns * 1e-9, "ar_fits": np.array([fits])})


__all__ = ["LAW_FF_PD", "LAW_LQG", "LAW_MPC", "causal_loop", "ff_pd_law", "empty_mpc_args", "check_finite_inputs", "run_causal"]
