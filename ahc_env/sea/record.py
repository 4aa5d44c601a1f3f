"""A uniformly sampled signal with exact spectral derivatives and values between samples.

Records made by the FFT pipeline of eqs. 5-6 are trigonometric polynomials over the record, so
their time derivatives follow exactly from the spectrum (multiply by ``(i w)^p``). Between the
samples a quintic Hermite interpolant through the value and its first two exact derivatives
reproduces the signal to ~1e-9 of its amplitude for content below 2 rad/s at 0.1 s spacing
(the error scales as ``(w dt)^6 / 46080``), which is what a 1 kHz controller needs.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ahc_env.validation import require_finite, require_positive

#: Highest derivative order offered by :meth:`SampledSignal.evaluate`.
MAX_DERIVATIVE = 4


class SampledSignal:
    """Samples ``x[k]`` at ``t0 + k dt`` of a signal treated as periodic over the record.

    Parameters
    ----------
    samples : array_like
        Finite values; 1-D, at least 4 samples.
    dt_s : float
        Sample spacing, s.
    t0_s : float
        Time of the first sample, s.
    """

    def __init__(self, samples: np.ndarray, dt_s: float, t0_s: float = 0.0) -> None:
        x = np.array(samples, dtype=float)
        if x.ndim != 1 or x.size < 4:
            raise ValueError(f"samples must be a 1-D array of at least 4 values, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("samples contain NaN or inf")
        x.setflags(write=False)
        self.samples = x
        self.dt_s = require_positive("dt_s", dt_s, "s")
        self.t0_s = require_finite("t0_s", t0_s)

    @property
    def t_s(self) -> np.ndarray:
        """Sample times, s."""
        return self.t0_s + self.dt_s * np.arange(self.samples.size)

    @property
    def end_s(self) -> float:
        """Time of the last sample, s."""
        return self.t0_s + self.dt_s * (self.samples.size - 1)

    def derivative_samples(self, order: int) -> np.ndarray:
        """Exact ``order``-th time derivative at the sample times (unit / s^order)."""
        if order not in range(MAX_DERIVATIVE + 3):
            raise ValueError(f"order must be an integer in [0, {MAX_DERIVATIVE + 2}], got {order!r}")
        return self._derivatives[order]

    @cached_property
    def _derivatives(self) -> tuple[np.ndarray, ...]:
        n = self.samples.size
        spectrum = np.fft.rfft(self.samples)
        i_omega = 2j * np.pi * np.fft.rfftfreq(n, self.dt_s)
        out = [self.samples]
        for order in range(1, MAX_DERIVATIVE + 3):
            factor = i_omega**order
            if n % 2 == 0 and order % 2 == 1:
                factor[-1] = 0.0  # the Nyquist bin of an even record has no odd derivative
            d = np.fft.irfft(spectrum * factor, n)
            d.setflags(write=False)
            out.append(d)
        return tuple(out)

    def evaluate(self, t_s: np.ndarray | float, order: int = 0) -> np.ndarray:
        """Value (``order = 0``) or ``order``-th derivative at any times inside the record.

        Parameters
        ----------
        t_s : float or ndarray
            Times in ``[t0_s, end_s]``, s.
        order : int
            Derivative order, 0..4.
        """
        if order not in range(MAX_DERIVATIVE + 1):
            raise ValueError(f"order must be an integer in [0, {MAX_DERIVATIVE}], got {order!r}")
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError("t_s contains NaN or inf")
        tol = 1e-9 * self.dt_s
        if t.size and (t.min() < self.t0_s - tol or t.max() > self.end_s + tol):
            raise ValueError(
                f"t_s must lie inside the record [{self.t0_s}, {self.end_s}] s, "
                f"got [{t.min()}, {t.max()}]"
            )
        pos = np.clip((t - self.t0_s) / self.dt_s, 0.0, self.samples.size - 1)
        i = np.minimum(np.floor(pos).astype(np.int64), self.samples.size - 2)
        s = pos - i
        h = self.dt_s
        f, d1, d2 = (self._derivatives[order + j] for j in range(3))
        s2, s3 = s * s, s * s * s
        s4, s5 = s3 * s, s3 * s2
        h00 = 1 - 10 * s3 + 15 * s4 - 6 * s5
        h10 = s - 6 * s3 + 8 * s4 - 3 * s5
        h20 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5
        h21 = 0.5 * s3 - s4 + 0.5 * s5
        h11 = -4 * s3 + 7 * s4 - 3 * s5
        h01 = 10 * s3 - 15 * s4 + 6 * s5
        return (
            h00 * f[i] + h10 * h * d1[i] + h20 * h * h * d2[i]
            + h01 * f[i + 1] + h11 * h * d1[i + 1] + h21 * h * h * d2[i + 1]
        )
