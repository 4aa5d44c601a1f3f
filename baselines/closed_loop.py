"""The compiled closed loop of the continuous-time baselines (PD, LQI, SMC) at the plant step.

One loop, one plant kernel (:func:`ahc_env.plant.step_inplace_nb`, the env's own): at every
plant instant ``t_k`` the law sees the measured state (true ``x_p``, ``dp``, ``zw_dot``; the
rope length with encoder noise), the reference and its derivatives at ``t_k``, and returns the
command held over ``[t_k, t_k+1)``, clipped to the command limit. Laws are selected by an
integer so the loop compiles once and its machine code is cached on disk.
"""

from __future__ import annotations

import numba
import numpy as np

from ahc_env.plant import discretize, step_inplace_nb
from baselines.base import COMMAND_LIMIT, LoopHistory, LoopInputs

LAW_PD = 0
LAW_LQI = 1
LAW_SMC = 2


@numba.njit(cache=True)
def _pd(e, h, params, state):
    # C(s) = Kp + Kd s / (Tf s + 1): filter state f' = (e - f) / Tf, derivative Kd (e - f) / Tf.
    # The filter is advanced exactly with e held over the step (what the plant sees too).
    kp, kd, tf = params[0], params[1], params[2]
    u = kp * e + kd * (e - state[0]) / tf
    a = np.exp(-h / tf)
    state[0] = e + (state[0] - e) * a
    return u


@numba.njit(cache=True)
def _lqi(x, e, h, params, state):
    # u = -K [x; xi], xi' = r - y (eq. 28); params = K (5 gains).
    u = -(params[0] * x[0] + params[1] * x[1] + params[2] * x[2] + params[3] * x[3] + params[4] * state[0])
    state[0] += h * e
    return u


@numba.njit(cache=True)
def _cax(params, row, x):
    # (C A^row) x, with the rows stored from params[4] on (4 values each)
    o = 4 + 4 * row
    return params[o] * x[0] + params[o + 1] * x[1] + params[o + 2] * x[2] + params[o + 3] * x[3]


@numba.njit(cache=True)
def _smc(x, ref, k_idx, params):
    # S = e''' + 3k e'' + 3k^2 e' + k^3 e with e^(i) = r^(i) - C A^i x (relative degree 4), and
    # S' = -kp sgn(S) - alpha S solved for u: C A^3 B u = r'''' - C A^4 x + 3k e''' + 3k^2 e''
    # + k^3 e' + kp sgn(S) + alpha S.  params = [k, kp, alpha, divisor, C A^0..4 (5 x 4)].
    k, kp, alpha, divisor = params[0], params[1], params[2], params[3]
    e0 = ref[0, k_idx] - _cax(params, 0, x)
    e1 = ref[1, k_idx] - _cax(params, 1, x)
    e2 = ref[2, k_idx] - _cax(params, 2, x)
    e3 = ref[3, k_idx] - _cax(params, 3, x)
    s = e3 + 3 * k * e2 + 3 * k * k * e1 + k * k * k * e0
    sgn = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    num = ref[4, k_idx] - _cax(params, 4, x) + 3 * k * e3 + 3 * k * k * e2 + k * k * k * e1 + kp * sgn + alpha * s
    return num / divisor


@numba.njit(cache=True)
def _closed_loop(law, params, ref, noise, disturbance, coef, h, u_limit, rope, command, swash):
    x = np.zeros(4)
    meas = np.zeros(4)
    state = np.zeros(4)
    n = disturbance.shape[0]
    for k in range(n + 1):
        for j in range(4):
            meas[j] = x[j]
        meas[3] = x[3] + noise[k]
        e = ref[0, k] - meas[3]
        if law == LAW_PD:
            u = _pd(e, h, params, state)
        elif law == LAW_LQI:
            u = _lqi(meas, e, h, params, state)
        else:
            u = _smc(meas, ref, k, params)
        u = min(max(u, -u_limit), u_limit)
        rope[k] = x[3]
        swash[k] = x[0]
        command[k] = u
        if k < n:
            step_inplace_nb(x, u, disturbance[k], coef)


def run_law(law: int, params: np.ndarray, inputs: LoopInputs, reference: np.ndarray | None = None,
            command_limit: float = COMMAND_LIMIT) -> LoopHistory:
    """Run one of the compiled laws on ``inputs`` and return its history.

    ``reference`` replaces ``inputs.reference`` (shape (5, n + 1)), e.g. by numerically
    differentiated derivatives.
    """
    ref = np.ascontiguousarray(inputs.reference if reference is None else reference)
    n = inputs.n_steps
    rope, command, swash = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    coef = discretize(inputs.plant, inputs.dt_s).coef
    _closed_loop(law, np.ascontiguousarray(params, dtype=np.float64), ref, inputs.noise,
                 inputs.disturbance, coef, inputs.dt_s, float(command_limit), rope, command, swash)
    return LoopHistory(inputs.t_s, inputs.z_winch, rope, command, swash)
