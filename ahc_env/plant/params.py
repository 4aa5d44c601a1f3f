"""Physical parameters of the hydraulic winch (paper Table 2; SPEC section 2).

:class:`WinchParams` is the frozen, validated set of Table 2 values with the derived quantities
the controllers and the env need (total inertia, full-swash rope speed, steady and static
pressures). The linear model built from it lives in :mod:`ahc_env.plant.state_space`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ahc_env.validation import require_positive

__all__ = ["WinchParams"]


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
