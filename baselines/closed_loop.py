"""The compiled closed loop of the continuous-time baselines (PD, LQI, SMC) at the plant step.

One loop, one plant kernel (:func:`ahc_env.plant.step_inplace_nb`, the env's own): at every
control instant ``t_k`` (every plant step by default, every ``steps_per`` plant steps for a
sampled law) the law sees the measured state (true ``x_p``, ``dp``, ``zw_dot``; the rope length
with encoder noise), the reference (and its derivatives) at ``t_k`` as its knowledge class
allows, and returns the command held until the next control instant, clipped to the command
limit. The causal laws (PD, LQI) track the reference as the motion sensor shows it
(``LoopInputs.measured_reference``); the SMC with exact derivatives, classed ``preview``, reads
the true ``LoopInputs.reference`` (no sensor gives its third and fourth derivatives). Laws are
selected by an integer so the loop compiles once and its machine code is cached on disk.

Each law reads one flat float64 vector of law parameters (``law_params``), designed by its
controller on the controller's nominal model; the layouts are the constants below.
"""

from __future__ import annotations

import numba
import numpy as np

from ahc_env.plant import step_inplace_nb
from baselines.base import COMMAND_LIMIT, LoopHistory, LoopInputs, simulated_plant

LAW_PD = 0
LAW_LQI = 1
LAW_SMC = 2

# PD law parameters: [Kp, Kd (s), Tf (s)].
PD_KP, PD_KD, PD_TF = 0, 1, 2
PD_SIZE = 3
# LQI law parameters: K (5 gains) of u = -K [x_p, dp, zw_dot, zw, xi].
LQI_SIZE = 5
# SMC law parameters: [k, kp, alpha, divisor, C A^0 (4), C A^1 (4), ..., C A^4 (4)].
SMC_K, SMC_KP, SMC_ALPHA, SMC_DIVISOR = 0, 1, 2, 3
SMC_ROWS = 4  # offset of the row C A^0; row i starts at SMC_ROWS + 4 i
SMC_N_ROWS = 5
SMC_SIZE = SMC_ROWS + 4 * SMC_N_ROWS


def smc_law_params(k: float, kp: float, alpha: float, divisor: float, rows: np.ndarray) -> np.ndarray:
    """Pack the SMC's law parameters: gains, the ``C A^3 B`` divisor, ``C A^i`` rows (5, 4)."""
    rows = np.asarray(rows, dtype=float)
    if rows.shape != (SMC_N_ROWS, 4):
        raise ValueError(f"rows must have shape ({SMC_N_ROWS}, 4), got {rows.shape}")
    out = np.empty(SMC_SIZE)
    out[[SMC_K, SMC_KP, SMC_ALPHA, SMC_DIVISOR]] = k, kp, alpha, divisor
    out[SMC_ROWS:] = rows.reshape(-1)
    return out


@numba.njit(cache=True)
def _pd(e, h, law_params, state):
    # C(s) = Kp + Kd s / (Tf s + 1): filter state f' = (e - f) / Tf, derivative Kd (e - f) / Tf.
    # The filter is advanced exactly with e held over the step (what the plant sees too).
    kp, kd, tf = law_params[PD_KP], law_params[PD_KD], law_params[PD_TF]
    u = kp * e + kd * (e - state[0]) / tf
    a = np.exp(-h / tf)
    state[0] = e + (state[0] - e) * a
    return u


@numba.njit(cache=True)
def _lqi(x, e, h, law_params, state):
    # u = -K [x; xi], xi' = r - y (eq. 28).
    g = law_params
    u = -(g[0] * x[0] + g[1] * x[1] + g[2] * x[2] + g[3] * x[3] + g[4] * state[0])
    state[0] += h * e
    return u


@numba.njit(cache=True)
def _cax(law_params, row, x):
    # (C A^row) x, the SMC's model prediction of the output's derivative of order ``row``
    o = SMC_ROWS + 4 * row
    return law_params[o] * x[0] + law_params[o + 1] * x[1] + law_params[o + 2] * x[2] + law_params[o + 3] * x[3]


@numba.njit(cache=True)
def _smc(x, ref, k_idx, law_params):
    # S = e''' + 3k e'' + 3k^2 e' + k^3 e with e^(i) = r^(i) - C A^i x (relative degree 4), and
    # S' = -kp sgn(S) - alpha S solved for u: C A^3 B u = r'''' - C A^4 x + 3k e''' + 3k^2 e''
    # + k^3 e' + kp sgn(S) + alpha S (eqs. 31-37, SPEC section 4).
    k = law_params[SMC_K]
    kp = law_params[SMC_KP]
    alpha = law_params[SMC_ALPHA]
    divisor = law_params[SMC_DIVISOR]
    e0 = ref[0, k_idx] - _cax(law_params, 0, x)
    e1 = ref[1, k_idx] - _cax(law_params, 1, x)
    e2 = ref[2, k_idx] - _cax(law_params, 2, x)
    e3 = ref[3, k_idx] - _cax(law_params, 3, x)
    s = e3 + 3 * k * e2 + 3 * k * k * e1 + k * k * k * e0
    sgn = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    num = ref[4, k_idx] - _cax(law_params, 4, x) + 3 * k * e3 + 3 * k * k * e2 + k * k * k * e1 + kp * sgn + alpha * s
    return num / divisor


@numba.njit(cache=True)
def simulate_law_nb(law, law_params, ref, noise, disturbance, plant_coef, h, steps_per, u_limit,
                    rope, command, swash):
    """Closed loop of law ``law`` on the true plant ``plant_coef`` (plant step ``h``).

    The law runs every ``steps_per`` plant steps (its period ``steps_per h``) and its clipped
    command is held in between. ``rope``, ``command``, ``swash`` (n + 1,) are filled in place.
    """
    x = np.zeros(4)
    meas = np.zeros(4)
    state = np.zeros(4)
    n = disturbance.shape[0]
    period = h * steps_per
    u = 0.0
    for k in range(n + 1):
        if k % steps_per == 0:
            for j in range(4):
                meas[j] = x[j]
            meas[3] = x[3] + noise[k]
            e = ref[0, k] - meas[3]
            if law == LAW_PD:
                u = _pd(e, period, law_params, state)
            elif law == LAW_LQI:
                u = _lqi(meas, e, period, law_params, state)
            else:
                u = _smc(meas, ref, k, law_params)
            u = min(max(u, -u_limit), u_limit)
        rope[k] = x[3]
        swash[k] = x[0]
        command[k] = u
        if k < n:
            step_inplace_nb(x, u, disturbance[k], plant_coef)


_LAW_SIZES = {LAW_PD: PD_SIZE, LAW_LQI: LQI_SIZE, LAW_SMC: SMC_SIZE}


def run_law(law: int, law_params: np.ndarray, inputs: LoopInputs, reference: np.ndarray | None = None,
            command_limit: float = COMMAND_LIMIT, steps_per: int = 1) -> LoopHistory:
    """Run one of the compiled laws on ``inputs`` and return its history.

    Parameters
    ----------
    law : int
        :data:`LAW_PD`, :data:`LAW_LQI` or :data:`LAW_SMC`.
    law_params : ndarray
        The law's parameters in the layout above (designed on the controller's model).
    inputs : LoopInputs
        The run; its true plant is simulated (through :func:`baselines.base.simulated_plant`).
    reference : ndarray, optional
        The reference rows the law reads (shape (k, n + 1); the SMC needs k = 5, the others
        k >= 1), e.g. numerically differentiated derivatives. Default: what the law's class may
        see, ``inputs.measured_reference`` for PD and LQI (causal), ``inputs.reference`` (the
        truth's exact derivatives) for the SMC (preview).
    command_limit : float
        ``|u| <= command_limit``.
    steps_per : int
        Plant steps per control period: the law is sampled every ``steps_per`` plant steps and
        its command held (1: continuous time at the plant step, as the study runs them).
    """
    if law not in _LAW_SIZES:
        raise ValueError(f"law must be one of LAW_PD, LAW_LQI, LAW_SMC (0, 1, 2), got {law!r}")
    law_params = np.ascontiguousarray(law_params, dtype=np.float64)
    if law_params.shape != (_LAW_SIZES[law],):
        raise ValueError(f"law_params must have shape ({_LAW_SIZES[law]},) for law {law}, got {law_params.shape}")
    if int(steps_per) != steps_per or steps_per < 1:
        raise ValueError(f"steps_per must be an integer >= 1, got {steps_per!r}")
    if reference is None:
        reference = inputs.reference if law == LAW_SMC else inputs.measured_reference
    ref = np.ascontiguousarray(reference, dtype=np.float64)
    rows = SMC_N_ROWS if law == LAW_SMC else 1
    if ref.ndim != 2 or ref.shape[0] < rows or ref.shape[1] != inputs.t_s.size:
        raise ValueError(f"reference must have shape (>= {rows}, {inputs.t_s.size}) for law {law}, got {ref.shape}")
    n = inputs.n_steps
    rope, command, swash = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    plant = simulated_plant(inputs)
    simulate_law_nb(law, law_params, ref, inputs.noise, inputs.disturbance, plant.coef, inputs.dt_s,
                    int(steps_per), float(command_limit), rope, command, swash)
    return LoopHistory(inputs.t_s, inputs.z_winch, rope, command, swash)
