"""Band-limited random signals with a flat one-sided spectrum (disturbance and sensor noise).

The paper's disturbance (section 5.2) and measurement noise (5.3) are flat densities on a band;
the noise band reaches 50 rad/s, above the Nyquist frequency of the 0.1 s wave record, so these
signals are generated at the simulation's own rate (SPEC section 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ahc_env.validation import require_finite, require_positive


@dataclass(frozen=True)
class FlatBand:
    """Flat one-sided density ``S0`` on ``[omega_low, omega_high]``, zero elsewhere.

    Parameters
    ----------
    density : float
        ``S0`` in (signal unit)^2 s/rad: m^2 s/rad for noise on the rope length,
        (m/s^2)^2 s/rad for the disturbance acceleration.
    omega_low_rad_s, omega_high_rad_s : float
        Band edges, rad/s, ``0 <= low < high``.
    """

    density: float
    omega_low_rad_s: float
    omega_high_rad_s: float

    def __post_init__(self) -> None:
        require_positive("density", self.density)
        low = require_finite("omega_low_rad_s", self.omega_low_rad_s)
        high = require_positive("omega_high_rad_s", self.omega_high_rad_s, "rad/s")
        if not 0 <= low < high:
            raise ValueError(
                f"band must satisfy 0 <= omega_low_rad_s < omega_high_rad_s, got [{low}, {high}]"
            )

    @property
    def variance(self) -> float:
        """Expected variance ``S0 (high - low)``."""
        return self.density * (self.omega_high_rad_s - self.omega_low_rad_s)

    def sample(self, duration_s: float, dt_s: float, rng: np.random.Generator) -> np.ndarray:
        """A random-phase realisation at ``t = 0, dt, ..., duration``.

        Components sit on the FFT grid of the record (``dw = 2 pi / (n dt)``) with amplitude
        ``sqrt(2 S0 dw)`` and uniform phases, so the sample variance equals :attr:`variance`
        up to the band's edge bins. The band must lie below the Nyquist frequency ``pi / dt``.
        """
        require_positive("duration_s", duration_s, "s")
        require_positive("dt_s", dt_s, "s")
        if self.omega_high_rad_s > np.pi / dt_s:
            raise ValueError(
                f"omega_high_rad_s ({self.omega_high_rad_s}) must not exceed the Nyquist "
                f"frequency pi/dt_s = {np.pi / dt_s:.4g} rad/s; use a smaller dt_s"
            )
        n = int(np.floor(duration_s / dt_s + 1e-9)) + 1
        omega = 2 * np.pi * np.fft.rfftfreq(n, dt_s)
        in_band = (omega >= self.omega_low_rad_s) & (omega <= self.omega_high_rad_s) & (omega > 0)
        d_omega = 2 * np.pi / (n * dt_s)
        phase = rng.uniform(-np.pi, np.pi, omega.size)
        spectrum = np.where(in_band, np.sqrt(2 * self.density * d_omega) * np.exp(1j * phase), 0)
        # irfft(X) = (1/n) sum X_k e^{...}; a cosine of amplitude a needs X_k = a n / 2.
        return np.fft.irfft(spectrum * n / 2, n)


#: Disturbance of section 5.2: 1e-3 (m/s^2)^2 s/rad on 0-0.5 rad/s.
PAPER_DISTURBANCE = FlatBand(1e-3, 0.0, 0.5)
#: Measurement noise of section 5.3: low 1e-6 and high 1e-3 m^2 s/rad on 3.14-50 rad/s.
PAPER_NOISE = {"low": FlatBand(1e-6, 3.14, 50.0), "high": FlatBand(1e-3, 3.14, 50.0)}
