"""Hydraulic winch plant of the AHC study (paper section 3, eqs. 7-15, Table 2).

The plant is the paper's linear state-space model (eqs. 11-15) with the swash end stops of the
authors' Simulink model (SPEC section 2)::

    x = [x_p, dp, zw_dot, zw]      normalised swash angle, pressure difference (Pa),
                                   rope speed (m/s), rope paid out (m)
    x' = A x + B u_p + Bd d        d: disturbance acceleration (m/s^2) on zw_dot
    y  = C x = zw

and ``|x_p| <= swash_limit`` enforced as an integrator with end stops.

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
:func:`discretize`; the two partial segments of a hit step are computed on the fly with the same
routine (:func:`_segment`, the Van Loan augmented-matrix exponential), so precomputed and on-the-fly
matrices come from one formulation.

The optional relief valve (``relief_pressure_pa``) holds ``|dp|`` at its limit with the same
end-stop semantics, but only approximately: whether it is open is decided at the start of each
step, so its opening and closing instants are resolved to the step (first-order in ``dt``; about
2e-5 m of rope at 1 ms in a hard-saturating test, 2 cm at 50 ms).

One implementation
------------------
All physics lives in the numba kernel :func:`step_inplace_nb`, which reads one flat coefficient
vector (``WinchDiscretization.coef``). :func:`step` validates its arguments and runs that kernel
over the batch inside compiled code (:func:`_step_batch`), and :func:`simulate` over time, so the
numpy-facing API and numba inner loops of controllers give bit-identical results.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np
from .._validation import require_positive
from ..numba_intrinsics import data_ptr, row_ptr, stack_f64

__all__ = [
    "WinchParams",
    "StateSpace",
    "WinchDiscretization",
    "state_space",
    "discretize",
    "step",
    "step_inplace_nb",
    "step_row_nb",
    "simulate",
    "STATE_NAMES",
]

STATE_NAMES = ("x_p", "dp", "zw_dot", "zw")

# Kernel mode index = SWASH_STOPPED * (swash held) + RELIEF_OPEN * (relief valve holding dp).
_SWASH_STOPPED = 1
_RELIEF_OPEN = 2


@dataclass(frozen=True)
class WinchParams:
    """Physical parameters of the hydraulic winch (paper Table 2).

    Attributes
    ----------
    gravity_m_s2 : float
        Acceleration due to gravity ``g`` (m/s^2). Not used by the linear model, which is written
        about the static pressure that holds the payload (SPEC section 2).
    bulk_modulus_pa : float
        Bulk modulus of the oil ``K`` (Pa).
    line_volume_m3 : float
        Volume of the hydraulic lines ``Vc`` (m^3).
    pump_displacement_m3 : float
        Maximum pump displacement ``Dp`` (m^3/rad).
    motor_displacement_m3 : float
        Fixed motor displacement ``Dm`` (m^3/rad).
    pump_speed_rad_s : float
        Pump speed ``wp`` (rad/s). Table 2 prints "45 Hz"; SPEC section 2 settles it as 45 rad/s.
    swash_time_constant_s : float
        Time constant ``Tw`` of the swash plate (s), eq. 10.
    gear_ratio : float
        Gear ratio ``k`` between motor and drum (-).
    drum_radius_m : float
        Drum radius ``r`` (m).
    efficiency : float
        Motor efficiency ``eta`` (-), in (0, 1].
    drum_inertia_kg_m2 : float
        Drum inertia ``Jw`` (kg m^2).
    viscous_friction : float
        Viscous friction ``b`` of the drum (kg m^2/s, i.e. N m s/rad, as the paper).
    payload_mass_kg : float
        Payload mass ``m`` (kg).
    swash_limit : float
        End stop ``L`` of the normalised swash angle: ``|x_p| <= L``.
    relief_pressure_pa : float or None
        Optional relief-valve limit on ``|dp|`` (Pa). ``None`` (default, the paper's model): no
        limit. The authors' Simulink model uses 4e7. Handled approximately, see :func:`step`.
    """

    gravity_m_s2: float = 9.8
    bulk_modulus_pa: float = 1.8e9
    line_volume_m3: float = 2e-3
    pump_displacement_m3: float = 40e-6
    motor_displacement_m3: float = 4e-6
    pump_speed_rad_s: float = 45.0
    swash_time_constant_s: float = 1.0
    gear_ratio: float = 200.0
    drum_radius_m: float = 0.5
    efficiency: float = 0.65
    drum_inertia_kg_m2: float = 150.0
    viscous_friction: float = 1e4
    payload_mass_kg: float = 1000.0
    swash_limit: float = 1.0
    relief_pressure_pa: float | None = None

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            name = f"WinchParams.{f.name}"
            if f.name == "relief_pressure_pa" and value is None:
                continue
            v = require_positive(name, value)
            if f.name == "efficiency" and v > 1.0:
                raise ValueError(f"{name} must be in (0, 1], got {value!r}")
            object.__setattr__(self, f.name, v)

    @property
    def total_inertia_kg_m2(self) -> float:
        """``J = Jw + m r^2`` (kg m^2), the drum plus the payload seen at the drum."""
        return self.drum_inertia_kg_m2 + self.payload_mass_kg * self.drum_radius_m**2

    @property
    def max_rope_speed_m_s(self) -> float:
        """Steady rope speed at full swash (m/s).

        With ``dp' = 0`` the motor swallows the pump flow: ``Dm k zw_dot / r = Dp wp L``, so
        ``zw_dot = L Dp wp r / (Dm k)`` (1.125 m/s with Table 2). If a relief limit ``P`` is set
        and the steady pressure ``-b zw_dot / (r Dm k eta)`` would exceed it, the valve holds
        ``|dp| = P`` and the speed is ``P r Dm k eta / b`` instead (1.04 m/s at 4e7 Pa).
        """
        p = self
        v = p.swash_limit * p.pump_displacement_m3 * p.pump_speed_rad_s * p.drum_radius_m / (
            p.motor_displacement_m3 * p.gear_ratio
        )
        if p.relief_pressure_pa is not None:
            v = min(v, p.relief_pressure_pa / self._pressure_per_speed)
        return v

    @property
    def steady_pressure_at_full_swash_pa(self) -> float:
        """Steady ``dp`` at full positive swash (Pa): ``-b zw_dot / (r Dm k eta)`` (-4.33e7)."""
        return -self._pressure_per_speed * self.max_rope_speed_m_s

    @property
    def static_pressure_pa(self) -> float:
        """Pressure difference that holds the payload, ``m g r / (Dm k eta)`` (Pa).

        ``dp`` in the state is measured about this value (eq. 9 with the ``m g r`` term dropped).
        """
        p = self
        return (
            p.payload_mass_kg * p.gravity_m_s2 * p.drum_radius_m
            / (p.motor_displacement_m3 * p.gear_ratio * p.efficiency)
        )

    @property
    def _pressure_per_speed(self) -> float:
        # |dp| that balances viscous friction at unit rope speed: b / (r Dm k eta).
        p = self
        return p.viscous_friction / (
            p.drum_radius_m * p.motor_displacement_m3 * p.gear_ratio * p.efficiency
        )

    def with_overrides(self, **overrides) -> "WinchParams":
        """Return a copy with some fields replaced (validated like the constructor)."""
        names = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(overrides) - set(names))
        if unknown:
            raise ValueError(
                f"unknown WinchParams field(s) {unknown}; valid fields: {', '.join(names)}"
            )
        return dataclasses.replace(self, **overrides)


@dataclass(frozen=True)
class StateSpace:
    """Continuous-time winch model ``x' = A x + B u_p + Bd d``, ``y = C x`` (eqs. 11-15).

    Attributes
    ----------
    A : ndarray, shape (4, 4)
        System matrix, eq. 13.
    B : ndarray, shape (4,)
        Command input vector, eq. 14.
    C : ndarray, shape (4,)
        Output row (rope paid out ``zw``), eq. 15.
    Bd : ndarray, shape (4,)
        Disturbance input: ``d`` (m/s^2) adds to ``zw_dot'``, eq. 11.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bd: np.ndarray


def _readonly(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def state_space(params: WinchParams = WinchParams()) -> StateSpace:
    """Continuous-time matrices of the winch, paper eqs. 13-15.

    Parameters
    ----------
    params : WinchParams
        Physical parameters (Table 2 by default).

    Returns
    -------
    StateSpace
        ``A`` (eq. 13), ``B`` (eq. 14), ``C`` (eq. 15) and the disturbance input ``Bd`` (eq. 11),
        all read-only float64 arrays. The end stops are not part of this linear model.
    """
    p = params
    K, Vc = p.bulk_modulus_pa, p.line_volume_m3
    Dp, Dm, wp = p.pump_displacement_m3, p.motor_displacement_m3, p.pump_speed_rad_s
    k, r, eta, Tw = p.gear_ratio, p.drum_radius_m, p.efficiency, p.swash_time_constant_s
    J = p.total_inertia_kg_m2
    A = np.array(
        [
            [-1.0 / Tw, 0.0, 0.0, 0.0],
            [-2.0 * K * Dp * wp / Vc, 0.0, 2.0 * K * Dm * k / (r * Vc), 0.0],
            [0.0, -r * Dm * k * eta / J, -p.viscous_friction / J, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )
    B = np.array([1.0 / Tw, 0.0, 0.0, 0.0])
    C = np.array([0.0, 0.0, 0.0, 1.0])
    Bd = np.array([0.0, 0.0, 1.0, 0.0])
    return StateSpace(_readonly(A), _readonly(B), _readonly(C), _readonly(Bd))


# ----------------------------------------------------------------------------------------------
# Compiled core
# ----------------------------------------------------------------------------------------------
#
# Everything the kernel needs lives in one flat float64 vector ``coef`` (layout below). One array
# argument instead of six matters: numba reference-counts array arguments with atomic operations
# whenever a kernel also contains a call (the rare hit path), and that dominated the step time.
# The rare path itself is handed raw pointers and works on stack scratch, for the same reason.

_N_MODES = 4
_PHI = 0  # phi[mode, i, j]  = coef[_PHI + 16 mode + 4 i + j]: expm(A_mode dt)
_GAM = 64  # gam[mode, i, k]  = coef[_GAM + 8 mode + 2 i + k]: ZOH input matrix, k: (u, d)
_A = 96  # a_mode[i, j]     = coef[_A + 16 mode + 4 i + j]: continuous matrices per mode
_B = 160  # b_mode[i, k]     = coef[_B + 8 mode + 2 i + k]
_SCALE = 192  # 4 state scales that balance A for the in-kernel matrix exponential
_DT, _TW, _LIM, _RELIEF = 196, 197, 198, 199  # dt, Tw, swash limit, relief pressure (inf: none)
_COEF_SIZE = 200

_TAYLOR_ORDER = 16  # with ||X||_1 <= 0.5 the truncation error is below 0.5**17/17! ~ 2e-20
_Q = 6  # augmented size: 4 states + 2 held inputs (u, d)


@numba.njit(cache=True)
def _segment(c, mode, tau, w):
    """Transition of one linear segment of ``mode`` lasting ``tau``, written to ``w[0:24]``.

    ``c`` points to ``coef``, ``w`` to ``3 * 36`` float64 of scratch. On return ``w[6 i + j]``
    holds row ``i`` of ``[phi | gam]`` (4 x 6): ``phi = expm(a tau)`` and
    ``gam = int_0^tau expm(a s) ds @ b``, both blocks of ``expm([[a, b], [0, 0]] tau)`` (Van
    Loan). The pressure state is ~1e7 times the others, so the exponential is taken in
    coordinates ``x / scale`` where the matrix is balanced (entries ~ the eigenvalues, ~40 /s);
    a Taylor series with scaling and squaring is then accurate to round-off.
    """
    q = _Q
    e0 = q * q  # w holds three q x q row-major blocks: x, e, t
    t0 = 2 * q * q
    a0 = _A + 16 * mode
    b0 = _B + 8 * mode
    for i in range(q * q):
        w[i] = 0.0
    for i in range(4):
        si = c[_SCALE + i]
        for j in range(4):
            w[q * i + j] = c[a0 + 4 * i + j] * tau * c[_SCALE + j] / si
        for j in range(2):
            w[q * i + 4 + j] = c[b0 + 2 * i + j] * tau / si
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
    for i in range(4):
        si = c[_SCALE + i]
        for j in range(4):
            w[q * i + j] = w[e0 + q * i + j] * si / c[_SCALE + j]
        for j in range(2):
            w[q * i + 4 + j] = w[e0 + q * i + 4 + j] * si


@numba.njit(cache=True)
def _apply_segment(w, x, u, d):
    # x <- [phi | gam] [x; u; d] with the block _segment left in w (x: pointer to 4 states).
    x0 = x[0]
    x1 = x[1]
    x2 = x[2]
    x3 = x[3]
    for i in range(4):
        r = _Q * i
        x[i] = w[r] * x0 + w[r + 1] * x1 + w[r + 2] * x2 + w[r + 3] * x3 + w[r + 4] * u + w[r + 5] * d


@numba.njit(cache=True)
def _hit_step(x, u, d, mode, t_hit, stop, c):
    # Rare path (once per arrival at a stop): free for t_hit, then held for dt - t_hit.
    w = stack_f64(108)
    _segment(c, mode, t_hit, w)
    _apply_segment(w, x, u, d)
    x[0] = stop
    _segment(c, mode + _SWASH_STOPPED, c[_DT] - t_hit, w)
    _apply_segment(w, x, u, d)
    x[0] = stop


@numba.njit(cache=True)
def _fill_transitions(coef):
    # phi and gam of every mode over dt, from the same routine the hit path uses.
    c = data_ptr(coef)
    w = stack_f64(108)
    for mode in range(_N_MODES):
        _segment(c, mode, coef[_DT], w)
        for i in range(4):
            for j in range(4):
                coef[_PHI + 16 * mode + 4 * i + j] = w[_Q * i + j]
            for k in range(2):
                coef[_GAM + 8 * mode + 2 * i + k] = w[_Q * i + 4 + k]


@numba.njit(cache=True)
def _step_ptr(x, u, d, coef):
    """:func:`step_inplace_nb` on raw pointers to the 4 states and to ``coef``.

    Batched callers hand it rows of 2-D arrays (:func:`row_ptr`) and so create no array views,
    whose reference counting would cost more than the step itself.
    """
    dt = coef[_DT]
    lim = coef[_LIM]
    relief = coef[_RELIEF]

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
            dp_rate = coef[_A + 4] * x[0] + coef[_A + 6] * x[2]  # A[1, 0] x_p + A[1, 2] zw_dot
            if dp_rate * x[1] > 0.0:
                mode = _RELIEF_OPEN

    xp0 = x[0]
    t_hit = dt
    stop = 0.0
    if (xp0 == lim and u > lim) or (xp0 == -lim and u < -lim):
        mode += _SWASH_STOPPED  # pushed against the stop: held there for the whole step
    else:
        # Free evolution of x_p is monotone towards u, so it crosses a stop iff it ends beyond it.
        xp_end = coef[_PHI + 16 * mode] * xp0 + coef[_GAM + 8 * mode] * u
        tw = coef[_TW]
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
        p = _PHI + 16 * mode
        g = _GAM + 8 * mode
        for i in range(4):
            x[i] = (
                coef[p + 4 * i] * x0 + coef[p + 4 * i + 1] * x1 + coef[p + 4 * i + 2] * x2
                + coef[p + 4 * i + 3] * x3 + coef[g + 2 * i] * u + coef[g + 2 * i + 1] * d
            )
        # The held mode keeps x_p exactly; otherwise this only trims round-off when xp_end
        # landed a few ulp past the stop with t_hit >= dt.
        if x[0] > lim:
            x[0] = lim
        elif x[0] < -lim:
            x[0] = -lim

    if relief < np.inf:
        if mode & _RELIEF_OPEN:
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
        inner loop owns that (:func:`step` checks them).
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
    coefficient array ``coef`` (M, 200), both C-contiguous float64."""
    _step_ptr(row_ptr(x, i), u, d, row_ptr(coef, j))


@numba.njit(cache=True)
def _step_batch(x, u, d, out, coef):
    for i in range(x.shape[0]):
        for j in range(4):
            out[i, j] = x[i, j]
        _step_ptr(row_ptr(out, i), u[i], d[i], data_ptr(coef))


@numba.njit(cache=True)
def _simulate_nb(x0, u, d, out, coef):
    for j in range(4):
        out[0, j] = x0[j]
    for t in range(u.shape[0]):
        for j in range(4):
            out[t + 1, j] = out[t, j]
        _step_ptr(row_ptr(out, t + 1), u[t], d[t], data_ptr(coef))


# ----------------------------------------------------------------------------------------------
# Discretisation and numpy-facing API
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WinchDiscretization:
    """Everything one ZOH step of length ``dt_s`` needs (built by :func:`discretize`).

    Attributes
    ----------
    params : WinchParams
    dt_s : float
        Step length (s); the command and the disturbance are held constant over it.
    coef : ndarray, shape (200,)
        Read-only flat vector the kernel reads (layout: the ``_PHI`` ... constants of this
        module). Views of its parts: :attr:`phi`, :attr:`gam`, :attr:`a_modes`, :attr:`b_modes`.

    Notes
    -----
    Modes: 0, the model of eqs. 11-15; +1, swash held at its stop (``x_p`` row zeroed); +2,
    relief valve holding ``dp`` (``dp`` row zeroed).
    """

    params: WinchParams
    dt_s: float
    coef: np.ndarray

    @property
    def phi(self) -> np.ndarray:
        """``phi[mode] = expm(a_modes[mode] dt)``, shape (4, 4, 4)."""
        return self.coef[_PHI:_GAM].reshape(_N_MODES, 4, 4)

    @property
    def gam(self) -> np.ndarray:
        """``gam[mode] = int_0^dt expm(a_modes[mode] s) ds @ b_modes[mode]``, shape (4, 4, 2)."""
        return self.coef[_GAM:_A].reshape(_N_MODES, 4, 2)

    @property
    def a_modes(self) -> np.ndarray:
        """Continuous system matrix of each mode, shape (4, 4, 4)."""
        return self.coef[_A:_B].reshape(_N_MODES, 4, 4)

    @property
    def b_modes(self) -> np.ndarray:
        """Continuous input matrix of each mode (columns u, d), shape (4, 4, 2)."""
        return self.coef[_B:_SCALE].reshape(_N_MODES, 4, 2)

    @property
    def scale(self) -> np.ndarray:
        """State scaling that balances ``A`` (``x / scale`` has O(1) entries), shape (4,)."""
        return self.coef[_SCALE:_DT]

    @property
    def Ad(self) -> np.ndarray:
        """Exact ZOH transition matrix of the linear model (no end stops), ``expm(A dt)``."""
        return self.phi[0]

    @property
    def Bd_u(self) -> np.ndarray:
        """Exact ZOH input vector of the command (linear model)."""
        return self.gam[0, :, 0]

    @property
    def Bd_d(self) -> np.ndarray:
        """Exact ZOH input vector of the disturbance (linear model)."""
        return self.gam[0, :, 1]

    def kernel_args(self) -> tuple:
        """Arguments after ``(x, u, d)`` of :func:`step_inplace_nb`: ``(coef,)``.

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
        step at the instant the swash reaches a stop (see the module docstring).
    """
    dt = require_positive("dt_s", dt_s, "s")
    ss = state_space(params)
    coef = np.zeros(_COEF_SIZE)
    for mode in range(_N_MODES):
        a = np.array(ss.A)
        b = np.stack([ss.B, ss.Bd], axis=1)
        if mode & _SWASH_STOPPED:
            a[0, :] = 0.0
            b[0, :] = 0.0
        if mode & _RELIEF_OPEN:
            a[1, :] = 0.0
            b[1, :] = 0.0
        coef[_A + 16 * mode : _A + 16 * (mode + 1)] = a.ravel()
        coef[_B + 8 * mode : _B + 8 * (mode + 1)] = b.ravel()
    # Balance the dp <-> zw_dot coupling: |A[1, 2]| / s = |A[2, 1]| s.
    coef[_SCALE : _SCALE + 4] = [1.0, math.sqrt(abs(ss.A[1, 2] / ss.A[2, 1])), 1.0, 1.0]
    relief = math.inf if params.relief_pressure_pa is None else params.relief_pressure_pa
    coef[[_DT, _TW, _LIM, _RELIEF]] = [dt, params.swash_time_constant_s, params.swash_limit, relief]
    _fill_transitions(coef)
    return WinchDiscretization(params=params, dt_s=dt, coef=_readonly(coef))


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
    Runs :func:`step_inplace_nb` over the rows in compiled code, so it equals a numba inner loop
    bit for bit. The relief-valve option (``relief_pressure_pa``) is approximate: the valve is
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
    _step_batch(x2, ua, da, out, disc.coef)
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
    _simulate_nb(x0a, ua, da, out, disc.coef)
    return out
