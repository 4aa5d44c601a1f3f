"""Random-phase synthesis of irregular long-crested waves (paper eqs. 2-4).

``eta(t) = sum_n A_n cos(w_n t + phi_n)`` with ``A_n = sqrt(2 S(w_n) dw)`` (eq. 2), phases
uniform on [-pi, pi) and each frequency jittered uniformly within +-dw/2 (eq. 3).

The jitter breaks the FFT's grid, so the direct sum over the paper's record (100001 components
x 100001 samples) costs 1e10 terms. :func:`synthesize_elevation` evaluates it exactly on a
uniform time grid with a handful of FFTs instead: writing ``w_n = dw (n + X_n)`` and
``t_k = k dt`` with ``dw dt = 2 pi / K``,

``exp(i w_n t_k) = exp(2 pi i n k / K) * exp(i pi X_n) * exp(2 pi i X_n s_k)``, ``s_k = k/K - 1/2``,

and ``|2 pi X_n s_k| <= pi/2``, so the last factor's Taylor series converges fast; each Taylor
order is one inverse FFT of length K. The series is cut where its remainder bound falls below
1e-15 of ``sum |A_n|``, so the result equals the direct sum to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ahc_env.validation import require_positive
from ahc_env.sea.spectra import SeaState

#: Relative bound on the truncated Taylor remainder of :func:`synthesize_elevation`.
_TAYLOR_TOLERANCE = 1e-15


@dataclass(frozen=True)
class WaveComponents:
    """The harmonic components of one wave realisation (eq. 4).

    Attributes
    ----------
    omega_rad_s : ndarray
        Jittered circular frequencies ``w_n = dw (n + X_n)``, rad/s.
    amplitude_m : ndarray
        Component amplitudes ``A_n`` (eq. 2), m.
    phase_rad : ndarray
        Phases ``phi_n``, rad.
    d_omega_rad_s : float
        Base frequency spacing ``dw = 2 pi / T``, rad/s.
    """

    omega_rad_s: np.ndarray
    amplitude_m: np.ndarray
    phase_rad: np.ndarray
    d_omega_rad_s: float

    def direct_sum(self, t_s: np.ndarray, chunk: int = 2048) -> np.ndarray:
        """Evaluate eq. 4 term by term at times ``t_s`` (s): the slow reference."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        out = np.empty_like(t)
        for start in range(0, t.size, chunk):
            tt = t[start:start + chunk, None]
            out[start:start + chunk] = np.cos(tt * self.omega_rad_s + self.phase_rad) @ self.amplitude_m
        return out


def draw_components(
    sea: SeaState,
    duration_s: float,
    rng: np.random.Generator,
    n_components: int,
) -> WaveComponents:
    """Draw one realisation of eqs. 2-3 for a record of ``duration_s``.

    Parameters
    ----------
    sea : SeaState
        Spectrum to sample.
    duration_s : float
        Record length T, s; sets ``dw = 2 pi / T``.
    rng : numpy.random.Generator
        Source of the phases and jitters (phases are drawn first, then jitters).
    n_components : int
        Number of components, at ``w_n = n dw`` for ``n = 1..N`` before jitter. The paper uses
        ``N = T / dt + 1`` (100001 for 10000 s at 0.1 s).
    """
    require_positive("duration_s", duration_s, "s")
    if int(n_components) != n_components or n_components < 1:
        raise ValueError(f"n_components must be a positive integer, got {n_components!r}")
    d_omega = 2 * np.pi / duration_s
    n = np.arange(1, int(n_components) + 1, dtype=float)
    amplitude = np.sqrt(2 * sea.spectrum(n * d_omega) * d_omega)  # eq. 2, before jitter
    phase = rng.uniform(-np.pi, np.pi, n.size)
    jitter = rng.uniform(-0.5, 0.5, n.size)  # eq. 3
    return WaveComponents((n + jitter) * d_omega, amplitude, phase, d_omega)


def grid_size(duration_s: float, dt_s: float) -> int:
    """Number of steps ``K = T / dt`` of a record; raise unless it is a whole number."""
    require_positive("duration_s", duration_s, "s")
    require_positive("dt_s", dt_s, "s")
    k = duration_s / dt_s
    if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 2:
        raise ValueError(
            f"duration_s / dt_s must be a whole number >= 2, got {duration_s!r} / {dt_s!r} = {k!r}"
        )
    return int(round(k))


def synthesize_elevation(components: WaveComponents, dt_s: float) -> np.ndarray:
    """Exact wave elevation (eq. 4) at ``t_k = k dt``, ``k = 0..K`` with ``K = 2 pi / (dw dt)``.

    Returns an array of ``K + 1`` samples in m that equals :meth:`WaveComponents.direct_sum`
    to rounding (see the module docstring for the scheme).
    """
    n_steps = grid_size(2 * np.pi / components.d_omega_rad_s, dt_s)
    x = components.omega_rad_s / components.d_omega_rad_s  # n + X_n
    n_int = np.rint(x)
    jitter = x - n_int
    bins = np.mod(n_int.astype(np.int64), n_steps)
    c = components.amplitude_m * np.exp(1j * (components.phase_rad + np.pi * jitter))

    k = np.arange(n_steps + 1)
    s = k / n_steps - 0.5
    z = 2j * np.pi * s
    max_jitter = float(np.max(np.abs(jitter))) if jitter.size else 0.0

    total = np.zeros(n_steps + 1, dtype=complex)
    power = np.ones_like(c)
    factor = np.ones(n_steps + 1, dtype=complex)
    for order in range(200):
        binned = np.bincount(bins, weights=(c * power).real, minlength=n_steps) + 1j * np.bincount(
            bins, weights=(c * power).imag, minlength=n_steps
        )
        harmonic = np.fft.ifft(binned) * n_steps  # sum_n b_n exp(2 pi i n k / K)
        total += factor * harmonic[k % n_steps]
        remainder = (np.pi * max_jitter) ** (order + 1) / math.factorial(order + 1)
        if remainder < _TAYLOR_TOLERANCE or max_jitter == 0.0:
            break
        power = power * jitter
        factor = factor * z / (order + 1)
    return total.real
