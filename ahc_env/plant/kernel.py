"""The compiled winch step (numba): the only implementation of the plant's physics.

The plant is the linear model of :mod:`ahc_env.plant.state_space` with the swash end stops of the
authors' Simulink model (SPEC section 2): ``|x_p| <= swash_limit``, an integrator with end stops.

Time stepping
-------------
Every step holds ``u_p`` and ``d`` constant over ``dt`` (zero-order hold) and is exact up to
round-off, end stops included. Within one step ``x_p(t) = u + (x_p0 - u) exp(-t / Tw)`` moves
monotonically towards ``u``, so it reaches a stop at most once, at the closed-form time
``t* = Tw log1p((L - x_p0) / (u - L))``. The step is therefore at most two linear segments:

* *free*: the full 4-state model, and
* *stopped*: the same model with the ``x_p`` row zeroed (``x_p' = 0``, held at the stop), which
  leaves ``[dp, zw_dot, zw]`` driven by the constant ``x_p = +-L`` and ``d``.

Cases: interior without a hit (one free segment of length ``dt``), interior with a hit (free for
``t*``, stopped for ``dt - t*``), on a stop and pushed outward (one stopped segment), on a stop and
pulled inward (free, it leaves at once). Full-``dt`` segments use transition matrices precomputed by
:func:`fill_transitions`; the two partial segments of a hit step are computed on the fly with the
same routine (:func:`_segment`, the Van Loan augmented-matrix exponential), so precomputed and
on-the-fly matrices come from one formulation.

The optional relief valve (``relief_pressure_pa``) holds ``|dp|`` at its limit with the same
end-stop semantics, but only approximately: whether it is open is decided at the start of each
step, so its opening and closing instants are resolved to the step (first-order in ``dt``; about
2e-5 m of rope at 1 ms in a hard-saturating test, 2 cm at 50 ms).

Coefficient vector
------------------
Everything the kernel needs lives in one flat float64 vector ``coef`` (``WinchDiscretization.coef``,
built by :func:`ahc_env.plant.discretize`), laid out by the named constants below. One array
argument instead of six matters: numba reference-counts array arguments with atomic operations
whenever a kernel also contains a call (the rare hit path), and that dominated the step time. The
rare path itself is handed raw pointers and works on stack scratch, for the same reason. The
layout lives in this file, not a module of its own, because numba's on-disk cache only notices
edits to the file that defines a cached function: an edit to the layout here recompiles the kernel.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ahc_env.numba_intrinsics import data_ptr, row_ptr, stack_f64

__all__ = [
    "A_DP_PER_XP", "A_DP_PER_ZW_DOT", "A_MODES", "B_MODES", "COEF_SIZE", "DT", "GAM",
    "INPUT_BLOCK", "MODE_RELIEF_OPEN", "MODE_SWASH_STOPPED", "N_INPUTS", "N_MODES", "N_STATES",
    "PHI", "RELIEF", "SCALE", "STATE_BLOCK", "SWASH_LIMIT", "TW",
    "a_at", "b_at", "fill_transitions", "gam_at", "phi_at", "simulate_nb", "step_batch_nb",
    "step_inplace_nb", "step_row_nb",
]

# ----------------------------------------------------------------------------------------------
# Coefficient layout
# ----------------------------------------------------------------------------------------------

#: Mode index = MODE_SWASH_STOPPED * (swash held at a stop) + MODE_RELIEF_OPEN * (relief valve
#: holding dp). Mode 0 is the model of eqs. 11-15; a held state has its row of A and B zeroed.
MODE_SWASH_STOPPED = 1
MODE_RELIEF_OPEN = 2
N_MODES = 4
N_STATES = 4  # x_p, dp, zw_dot, zw
N_INPUTS = 2  # u (command), d (disturbance), held over a step
STATE_BLOCK = N_STATES * N_STATES  # entries of one mode's 4 x 4 matrix, row-major
INPUT_BLOCK = N_STATES * N_INPUTS  # entries of one mode's 4 x 2 input matrix, row-major

#: phi[mode] = expm(A_mode dt), (N_MODES, 4, 4).
PHI = 0
#: gam[mode] = int_0^dt expm(A_mode s) ds @ B_mode, the ZOH input matrix, (N_MODES, 4, 2).
GAM = PHI + N_MODES * STATE_BLOCK
#: Continuous system matrix of each mode, (N_MODES, 4, 4).
A_MODES = GAM + N_MODES * INPUT_BLOCK
#: Continuous input matrix of each mode, columns (u, d), (N_MODES, 4, 2).
B_MODES = A_MODES + N_MODES * STATE_BLOCK
#: 4 state scales that balance A for the in-kernel matrix exponential.
SCALE = B_MODES + N_MODES * INPUT_BLOCK
#: Scalars: step length (s), swash time constant Tw (s), swash limit L, relief pressure (Pa;
#: inf when there is no valve).
DT = SCALE + N_STATES
TW = DT + 1
SWASH_LIMIT = TW + 1
RELIEF = SWASH_LIMIT + 1
COEF_SIZE = RELIEF + 1

#: A[1, 0] and A[1, 2] of mode 0 (eq. 13): dp' per unit x_p and per unit zw_dot.
A_DP_PER_XP = A_MODES + N_STATES * 1 + 0
A_DP_PER_ZW_DOT = A_MODES + N_STATES * 1 + 2


@numba.njit(inline="always")
def phi_at(mode, i, j):
    """Index of ``phi[mode, i, j]`` in ``coef``."""
    return PHI + STATE_BLOCK * mode + N_STATES * i + j


@numba.njit(inline="always")
def gam_at(mode, i, k):
    """Index of ``gam[mode, i, k]`` in ``coef`` (``k``: 0 command, 1 disturbance)."""
    return GAM + INPUT_BLOCK * mode + N_INPUTS * i + k


@numba.njit(inline="always")
def a_at(mode, i, j):
    """Index of ``A_mode[i, j]`` in ``coef``."""
    return A_MODES + STATE_BLOCK * mode + N_STATES * i + j


@numba.njit(inline="always")
def b_at(mode, i, k):
    """Index of ``B_mode[i, k]`` in ``coef``."""
    return B_MODES + INPUT_BLOCK * mode + N_INPUTS * i + k


# ----------------------------------------------------------------------------------------------
# Van Loan exponential of one segment
# ----------------------------------------------------------------------------------------------

_TAYLOR_ORDER = 16  # with ||X||_1 <= 0.5 the truncation error is below 0.5**17/17! ~ 2e-20
_Q = N_STATES + N_INPUTS  # augmented size: 4 states + 2 held inputs (u, d)
_SCRATCH = 3 * _Q * _Q  # float64 of scratch _segment needs: three q x q blocks


@numba.njit(cache=True)
def _segment(c, mode, tau, w):
    """Transition of one linear segment of ``mode`` lasting ``tau``, written to ``w[0:24]``.

    ``c`` points to ``coef``, ``w`` to ``_SCRATCH`` float64 of scratch. On return ``w[6 i + j]``
    holds row ``i`` of ``[phi | gam]`` (4 x 6): ``phi = expm(a tau)`` and
    ``gam = int_0^tau expm(a s) ds @ b``, both blocks of ``expm([[a, b], [0, 0]] tau)`` (Van
    Loan). The pressure state is ~1e7 times the others, so the exponential is taken in
    coordinates ``x / scale`` where the matrix is balanced (entries ~ the eigenvalues, ~40 /s);
    a Taylor series with scaling and squaring is then accurate to round-off.
    """
    q = _Q
    e0 = q * q  # w holds three q x q row-major blocks: x, e, t
    t0 = 2 * q * q
    for i in range(q * q):
        w[i] = 0.0
    for i in range(N_STATES):
        si = c[SCALE + i]
        for j in range(N_STATES):
            w[q * i + j] = c[a_at(mode, i, j)] * tau * c[SCALE + j] / si
        for j in range(N_INPUTS):
            w[q * i + N_STATES + j] = c[b_at(mode, i, j)] * tau / si
    norm = 0.0
    for j in range(q):
        col = 0.0
        for i in range(q):
            col += abs(w[q * i + j])
        norm = max(norm, col)
    squarings = 0
    while norm > 0.5:
        norm *= 0.5
        squarings += 1
    f = 0.5**squarings
    for i in range(q * q):
        w[i] *= f
    for i in range(q):
        for j in range(q):
            w[e0 + q * i + j] = 1.0 if i == j else 0.0
    for p in range(_TAYLOR_ORDER, 0, -1):  # Horner: e <- I + x e / p
        for i in range(q):
            for j in range(q):
                acc = 0.0
                for k in range(q):
                    acc += w[q * i + k] * w[e0 + q * k + j]
                w[t0 + q * i + j] = acc / p
        for i in range(q):
            for j in range(q):
                w[e0 + q * i + j] = w[t0 + q * i + j] + (1.0 if i == j else 0.0)
    for _ in range(squarings):
        for i in range(q):
            for j in range(q):
                acc = 0.0
                for k in range(q):
                    acc += w[e0 + q * i + k] * w[e0 + q * k + j]
                w[t0 + q * i + j] = acc
        for i in range(q * q):
            w[e0 + i] = w[t0 + i]
    for i in range(N_STATES):
        si = c[SCALE + i]
        for j in range(N_STATES):
            w[q * i + j] = w[e0 + q * i + j] * si / c[SCALE + j]
        for j in range(N_INPUTS):
            w[q * i + N_STATES + j] = w[e0 + q * i + N_STATES + j] * si


@numba.njit(cache=True)
def _apply_segment(w, x, u, d):
    # x <- [phi | gam] [x; u; d] with the block _segment left in w (x: pointer to 4 states).
    x0 = x[0]
    x1 = x[1]
    x2 = x[2]
    x3 = x[3]
    for i in range(N_STATES):
        r = _Q * i
        x[i] = w[r] * x0 + w[r + 1] * x1 + w[r + 2] * x2 + w[r + 3] * x3 + w[r + 4] * u + w[r + 5] * d


@numba.njit(cache=True)
def _hit_step(x, u, d, mode, t_hit, stop, c):
    # Rare path (once per arrival at a stop): free for t_hit, then held for dt - t_hit.
    w = stack_f64(_SCRATCH)
    _segment(c, mode, t_hit, w)
    _apply_segment(w, x, u, d)
    x[0] = stop
    _segment(c, mode + MODE_SWASH_STOPPED, c[DT] - t_hit, w)
    _apply_segment(w, x, u, d)
    x[0] = stop


@numba.njit(cache=True)
def fill_transitions(coef):
    """Write ``phi`` and ``gam`` of every mode over ``coef[DT]`` into ``coef`` (in place).

    ``coef`` (C-contiguous float64, ``COEF_SIZE``) must already hold ``A_MODES``, ``B_MODES``,
    ``SCALE`` and ``DT``. Uses the routine the hit path uses, so both share one formulation.
    """
    c = data_ptr(coef)
    w = stack_f64(_SCRATCH)
    for mode in range(N_MODES):
        _segment(c, mode, coef[DT], w)
        for i in range(N_STATES):
            for j in range(N_STATES):
                coef[phi_at(mode, i, j)] = w[_Q * i + j]
            for k in range(N_INPUTS):
                coef[gam_at(mode, i, k)] = w[_Q * i + N_STATES + k]


# ----------------------------------------------------------------------------------------------
# One step
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _step_ptr(x, u, d, coef):
    """:func:`step_inplace_nb` on raw pointers to the 4 states and to ``coef``.

    Batched callers hand it rows of 2-D arrays (:func:`row_ptr`) and so create no array views,
    whose reference counting would cost more than the step itself.
    """
    dt = coef[DT]
    lim = coef[SWASH_LIMIT]
    relief = coef[RELIEF]

    if x[0] > lim:
        x[0] = lim
    elif x[0] < -lim:
        x[0] = -lim

    # Relief valve (approximate): open or closed for the whole step, from the state at its start.
    mode = 0
    if relief < np.inf:
        if x[1] > relief:
            x[1] = relief
        elif x[1] < -relief:
            x[1] = -relief
        if abs(x[1]) == relief:
            dp_rate = coef[A_DP_PER_XP] * x[0] + coef[A_DP_PER_ZW_DOT] * x[2]
            if dp_rate * x[1] > 0.0:
                mode = MODE_RELIEF_OPEN

    xp0 = x[0]
    t_hit = dt
    stop = 0.0
    if (xp0 == lim and u > lim) or (xp0 == -lim and u < -lim):
        mode += MODE_SWASH_STOPPED  # pushed against the stop: held there for the whole step
    else:
        # Free evolution of x_p is monotone towards u, so it crosses a stop iff it ends beyond it.
        xp_end = coef[phi_at(mode, 0, 0)] * xp0 + coef[gam_at(mode, 0, 0)] * u
        tw = coef[TW]
        if u > lim and xp_end > lim:
            stop = lim
            t_hit = tw * math.log1p((lim - xp0) / (u - lim))
        elif u < -lim and xp_end < -lim:
            stop = -lim
            t_hit = tw * math.log1p((-lim - xp0) / (u + lim))

    if t_hit < dt:
        _hit_step(x, u, d, mode, t_hit, stop, coef)
    else:
        x0 = x[0]
        x1 = x[1]
        x2 = x[2]
        x3 = x[3]
        for i in range(N_STATES):
            x[i] = (
                coef[phi_at(mode, i, 0)] * x0 + coef[phi_at(mode, i, 1)] * x1
                + coef[phi_at(mode, i, 2)] * x2 + coef[phi_at(mode, i, 3)] * x3
                + coef[gam_at(mode, i, 0)] * u + coef[gam_at(mode, i, 1)] * d
            )
        # The held mode keeps x_p exactly; otherwise this only trims round-off when xp_end
        # landed a few ulp past the stop with t_hit >= dt.
        if x[0] > lim:
            x[0] = lim
        elif x[0] < -lim:
            x[0] = -lim

    if relief < np.inf:
        if mode & MODE_RELIEF_OPEN:
            x[1] = math.copysign(relief, x[1])
        elif x[1] > relief:
            x[1] = relief
        elif x[1] < -relief:
            x[1] = -relief


@numba.njit(cache=True)
def step_inplace_nb(x, u, d, coef):
    """Advance one winch state by one step, in place (numba kernel; the only implementation).

    Parameters
    ----------
    x : float64 array, shape (4,), C-contiguous
        State ``[x_p, dp, zw_dot, zw]``, overwritten with the state one step later.
    u, d : float
        Command and disturbance (m/s^2), held over the step. Not validated here: the caller's
        inner loop owns that (:func:`ahc_env.plant.step` checks them).
    coef : float64 array
        ``WinchDiscretization.coef`` (also ``*disc.kernel_args()``).

    Notes
    -----
    A ``x_p`` outside the stops is first projected onto them (the plant can never be there).
    Loops over many plants call :func:`step_row_nb` instead, which takes rows of 2-D arrays.
    """
    _step_ptr(data_ptr(x), u, d, data_ptr(coef))


@numba.njit(cache=True, inline="always")
def step_row_nb(x, i, u, d, coef, j):
    """:func:`step_inplace_nb` on row ``i`` of a states array ``x`` (N, 4) with row ``j`` of a
    coefficient array ``coef`` (M, COEF_SIZE), both C-contiguous float64."""
    _step_ptr(row_ptr(x, i), u, d, row_ptr(coef, j))


# ----------------------------------------------------------------------------------------------
# Loops behind the numpy API
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def step_batch_nb(x, u, d, out, coef):
    """``out[i] = x[i]`` advanced one step with ``u[i]``, ``d[i]`` (all C-contiguous float64)."""
    for i in range(x.shape[0]):
        for j in range(N_STATES):
            out[i, j] = x[i, j]
        _step_ptr(row_ptr(out, i), u[i], d[i], data_ptr(coef))


@numba.njit(cache=True)
def simulate_nb(x0, u, d, out, coef):
    """``out[0] = x0``, ``out[t + 1]`` = ``out[t]`` advanced with ``u[t]``, ``d[t]``."""
    for j in range(N_STATES):
        out[0, j] = x0[j]
    for t in range(u.shape[0]):
        for j in range(N_STATES):
            out[t + 1, j] = out[t, j]
        _step_ptr(row_ptr(out, t + 1), u[t], d[t], data_ptr(coef))
