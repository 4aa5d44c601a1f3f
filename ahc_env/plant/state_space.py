"""Continuous-time linear model of the winch (paper eqs. 11-15)::

    x = [x_p, dp, zw_dot, zw]      normalised swash angle, pressure difference (Pa),
                                   rope speed (m/s), rope paid out (m)
    x' = A x + B u_p + B_dist d    d: disturbance acceleration (m/s^2) on zw_dot
    y  = C x = zw

The swash end stops ``|x_p| <= swash_limit`` and the optional relief valve are not part of this
linear model; the kernel (:mod:`ahc_env.plant.kernel`) adds them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ahc_env.plant.params import WinchParams

__all__ = ["STATE_NAMES", "StateSpace", "state_space"]

STATE_NAMES = ("x_p", "dp", "zw_dot", "zw")


@dataclass(frozen=True)
class StateSpace:
    """Continuous-time winch model ``x' = A x + B u_p + B_dist d``, ``y = C x`` (eqs. 11-15).

    Attributes
    ----------
    A : ndarray, shape (4, 4)
        System matrix, eq. 13.
    B : ndarray, shape (4,)
        Command input vector, eq. 14.
    C : ndarray, shape (4,)
        Output row (rope paid out ``zw``), eq. 15.
    B_dist : ndarray, shape (4,)
        Disturbance input: ``d`` (m/s^2) adds to ``zw_dot'``, eq. 11.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    B_dist: np.ndarray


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
        ``A`` (eq. 13), ``B`` (eq. 14), ``C`` (eq. 15) and the disturbance input ``B_dist``
        (eq. 11), all read-only float64 arrays. The end stops are not part of this linear model.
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
    B_dist = np.array([0.0, 0.0, 1.0, 0.0])
    return StateSpace(_readonly(A), _readonly(B), _readonly(C), _readonly(B_dist))
