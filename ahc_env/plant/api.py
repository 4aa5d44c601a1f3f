"""The numpy-facing winch API: exact ZOH discretisation, one step, an open-loop simulation.

:func:`discretize` builds the coefficient vector of :mod:`ahc_env.plant.kernel` (a
:class:`WinchDiscretization`); :func:`step` validates its arguments and runs the kernel over a
batch inside compiled code, and :func:`simulate` over time, so this API and the numba inner loops
of controllers (:func:`~ahc_env.plant.kernel.step_inplace_nb`) give bit-identical results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ahc_env.validation import require_positive
from ahc_env.plant.kernel import (
    A_MODES,
    B_MODES,
    COEF_SIZE,
    DT,
    GAM,
    INPUT_BLOCK,
    MODE_RELIEF_OPEN,
    MODE_SWASH_STOPPED,
    N_INPUTS,
    N_MODES,
    N_STATES,
    PHI,
    RELIEF,
    SCALE,
    STATE_BLOCK,
    SWASH_LIMIT,
    TW,
    fill_transitions,
    simulate_nb,
    step_batch_nb,
)
from ahc_env.plant.params import WinchParams
from ahc_env.plant.state_space import state_space

__all__ = ["WinchDiscretization", "discretize", "simulate", "step"]


@dataclass(frozen=True)
class WinchDiscretization:
    """Everything one ZOH step of length ``dt_s`` needs (built by :func:`discretize`).

    Attributes
    ----------
    params : WinchParams
    dt_s : float
        Step length (s); the command and the disturbance are held constant over it.
    coef : ndarray, shape (COEF_SIZE,) = (200,)
        Read-only flat vector the kernel reads (layout: the ``PHI`` ... constants of
        :mod:`ahc_env.plant.kernel`). Views of its parts: :attr:`phi`, :attr:`gam`,
        :attr:`a_modes`, :attr:`b_modes`, :attr:`scale`.

    Notes
    -----
    Modes: 0, the model of eqs. 11-15; +``MODE_SWASH_STOPPED`` (1), swash held at its stop
    (``x_p`` row zeroed); +``MODE_RELIEF_OPEN`` (2), relief valve holding ``dp`` (``dp`` row
    zeroed).
    """

    params: WinchParams
    dt_s: float
    coef: np.ndarray

    @property
    def phi(self) -> np.ndarray:
        """``phi[mode] = expm(a_modes[mode] dt)``, shape (4, 4, 4)."""
        return self.coef[PHI:GAM].reshape(N_MODES, N_STATES, N_STATES)

    @property
    def gam(self) -> np.ndarray:
        """``gam[mode] = int_0^dt expm(a_modes[mode] s) ds @ b_modes[mode]``, shape (4, 4, 2)."""
        return self.coef[GAM:A_MODES].reshape(N_MODES, N_STATES, N_INPUTS)

    @property
    def a_modes(self) -> np.ndarray:
        """Continuous system matrix of each mode, shape (4, 4, 4)."""
        return self.coef[A_MODES:B_MODES].reshape(N_MODES, N_STATES, N_STATES)

    @property
    def b_modes(self) -> np.ndarray:
        """Continuous input matrix of each mode (columns u, d), shape (4, 4, 2)."""
        return self.coef[B_MODES:SCALE].reshape(N_MODES, N_STATES, N_INPUTS)

    @property
    def scale(self) -> np.ndarray:
        """State scaling that balances ``A`` (``x / scale`` has O(1) entries), shape (4,)."""
        return self.coef[SCALE:DT]

    @property
    def Ad(self) -> np.ndarray:
        """Exact ZOH transition matrix of the linear model (no end stops), ``expm(A dt)``."""
        return self.phi[0]

    @property
    def Gamma_u(self) -> np.ndarray:
        """Exact ZOH input vector of the command (linear model), ``gam[0, :, 0]``."""
        return self.gam[0, :, 0]

    @property
    def Gamma_d(self) -> np.ndarray:
        """Exact ZOH input vector of the disturbance (linear model), ``gam[0, :, 1]``."""
        return self.gam[0, :, 1]

    def kernel_args(self) -> tuple:
        """Arguments after ``(x, u, d)`` of the kernel's ``step_inplace_nb``: ``(coef,)``.

        ``step_inplace_nb(x, u, d, *disc.kernel_args())``; in an ``@njit`` loop pass ``disc.coef``
        in as an argument and forward it.
        """
        return (self.coef,)


def discretize(params: WinchParams, dt_s: float) -> WinchDiscretization:
    """Exact zero-order-hold discretisation of the winch with its end stops.

    Parameters
    ----------
    params : WinchParams
    dt_s : float
        Step length (s), finite and > 0.

    Returns
    -------
    WinchDiscretization
        Transition matrices of every mode over ``dt_s`` plus what the kernel needs to split a
        step at the instant the swash reaches a stop (see :mod:`ahc_env.plant.kernel`).
    """
    dt = require_positive("dt_s", dt_s, "s")
    ss = state_space(params)
    coef = np.zeros(COEF_SIZE)
    for mode in range(N_MODES):
        a = np.array(ss.A)
        b = np.stack([ss.B, ss.B_dist], axis=1)
        if mode & MODE_SWASH_STOPPED:
            a[0, :] = 0.0  # x_p held at its stop
            b[0, :] = 0.0
        if mode & MODE_RELIEF_OPEN:
            a[1, :] = 0.0  # dp held at the relief pressure
            b[1, :] = 0.0
        coef[A_MODES + STATE_BLOCK * mode : A_MODES + STATE_BLOCK * (mode + 1)] = a.ravel()
        coef[B_MODES + INPUT_BLOCK * mode : B_MODES + INPUT_BLOCK * (mode + 1)] = b.ravel()
    # Balance the dp <-> zw_dot coupling: |A[1, 2]| / s = |A[2, 1]| s.
    coef[SCALE : SCALE + N_STATES] = [1.0, math.sqrt(abs(ss.A[1, 2] / ss.A[2, 1])), 1.0, 1.0]
    relief = math.inf if params.relief_pressure_pa is None else params.relief_pressure_pa
    coef[[DT, TW, SWASH_LIMIT, RELIEF]] = [dt, params.swash_time_constant_s, params.swash_limit, relief]
    fill_transitions(coef)
    coef.setflags(write=False)
    return WinchDiscretization(params=params, dt_s=dt, coef=coef)


def _as_input(name, value, n, batched):
    a = np.asarray(value, dtype=np.float64) if not isinstance(value, np.ndarray) else value
    if a.ndim == 0:
        a = np.full(n, float(a))
    elif not batched or a.shape != (n,):
        want = "a scalar" if not batched else f"a scalar or shape ({n},)"
        raise ValueError(f"{name} must be {want}, got shape {a.shape}")
    else:
        a = np.ascontiguousarray(a, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def step(disc: WinchDiscretization, x, u, d=0.0) -> np.ndarray:
    """Advance the winch by one step of ``disc.dt_s`` (exact ZOH, swash end stops included).

    Parameters
    ----------
    disc : WinchDiscretization
    x : array_like, shape (4,) or (N, 4)
        State(s) ``[x_p, dp, zw_dot, zw]``. A ``x_p`` beyond the stops is projected onto them.
    u : float or array_like, shape (N,)
        Swash command ``u_p``, held over the step; not limited by the plant.
    d : float or array_like, shape (N,)
        Disturbance acceleration on ``zw_dot`` (m/s^2), held over the step.

    Returns
    -------
    ndarray
        New state(s), same shape as ``x``.

    Notes
    -----
    Runs the kernel's ``step_inplace_nb`` over the rows in compiled code, so it equals a numba
    inner loop bit for bit. The relief-valve option (``relief_pressure_pa``) is approximate: the valve is
    open for a whole step when ``|dp|`` sits at the limit and is pushed outward at the step's
    start, and otherwise ``dp`` is clamped at the step's end, so the opening and closing
    instants are resolved to the step (first-order error in ``dt``). Without it every step is
    exact up to round-off.
    """
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim not in (1, 2) or xa.shape[-1] != 4:
        raise ValueError(f"x must have shape (4,) or (N, 4), got {xa.shape}")
    if not np.all(np.isfinite(xa)):
        raise ValueError("x must be finite")
    batched = xa.ndim == 2
    x2 = np.ascontiguousarray(xa.reshape(-1, 4))
    n = x2.shape[0]
    ua = _as_input("u", u, n, batched)
    da = _as_input("d", d, n, batched)
    out = np.empty_like(x2)
    step_batch_nb(x2, ua, da, out, disc.coef)
    return out if batched else out[0]


def simulate(params: WinchParams, x0, u_sequence, dt_s: float, d_sequence=None) -> np.ndarray:
    """Open-loop simulation with a held command sequence.

    Parameters
    ----------
    params : WinchParams
    x0 : array_like, shape (4,)
        Initial state.
    u_sequence : array_like, shape (T,)
        Command held over each of the ``T`` steps.
    dt_s : float
        Step length (s).
    d_sequence : array_like, shape (T,), optional
        Disturbance held over each step (default zero).

    Returns
    -------
    ndarray, shape (T + 1, 4)
        States at ``t = 0, dt, ..., T dt``; row ``k + 1`` equals ``step`` applied to row ``k``.
    """
    disc = discretize(params, dt_s)
    x0a = np.asarray(x0, dtype=np.float64)
    if x0a.shape != (4,):
        raise ValueError(f"x0 must have shape (4,), got {x0a.shape}")
    if not np.all(np.isfinite(x0a)):
        raise ValueError("x0 must be finite")
    ua = np.ascontiguousarray(np.asarray(u_sequence, dtype=np.float64))
    if ua.ndim != 1:
        raise ValueError(f"u_sequence must have shape (T,), got {ua.shape}")
    if not np.all(np.isfinite(ua)):
        raise ValueError("u_sequence must be finite")
    if d_sequence is None:
        da = np.zeros_like(ua)
    else:
        da = np.ascontiguousarray(np.asarray(d_sequence, dtype=np.float64))
        if da.shape != ua.shape:
            raise ValueError(f"d_sequence must have shape {ua.shape}, got {da.shape}")
        if not np.all(np.isfinite(da)):
            raise ValueError("d_sequence must be finite")
    out = np.empty((ua.shape[0] + 1, 4))
    simulate_nb(x0a, ua, da, out, disc.coef)
    return out
