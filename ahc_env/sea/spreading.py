"""Directional spreading of short-crested seas: the cos-2s distribution.

A short-crested sea spreads each frequency's energy over directions ``theta`` about the mean
wave direction: ``S(w, theta) = S(w) D(theta)`` with (Longuet-Higgins et al. 1963; DNV-RP-C205
3.5.8; Goda's ``cos^2s``)

``D(theta) = C(s) cos^{2s}(theta / 2)``, ``|theta| <= pi``,
``C(s) = Gamma(s + 1) / (2 sqrt(pi) Gamma(s + 1/2))``,

so that ``integral D dtheta = 1`` exactly for every ``s > 0``. Small ``s`` spreads widely (wind
sea ``s`` about 10, swell 25-75); ``s -> infinity`` is the long-crested sea.

The sea keeps its random-phase components (eqs. 2-4); each component is given one direction,
drawn from ``D`` discretised on bins centred on the mean direction. Every component keeps its
amplitude, so the elevation's variance is that of the long-crested sea exactly (the
single-direction-per-frequency method, which also avoids the phase locking of a
frequency x direction grid).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import gammaln

from ahc_env.validation import require_positive

#: Default width of the direction bins components are drawn on, deg.
DIRECTION_BIN_DEG = 1.0
#: Gauss-Legendre nodes per bin for the bin probabilities.
_NODES = 16


def require_spreading(spreading_s: float | None) -> float | None:
    """Validate a ``spreading_s`` option: ``None`` (long-crested) or a finite ``s > 0``."""
    if spreading_s is None:
        return None
    if isinstance(spreading_s, bool):
        raise ValueError(f"spreading_s must be None (long-crested) or a number > 0, got {spreading_s!r}")
    return require_positive("spreading_s", spreading_s)


def cos2s_normalisation(spreading_s: float) -> float:
    """``C(s) = Gamma(s + 1) / (2 sqrt(pi) Gamma(s + 1/2))``, 1/rad (log-gamma: finite for large s)."""
    s = require_positive("spreading_s", spreading_s)
    return math.exp(gammaln(s + 1.0) - gammaln(s + 0.5)) / (2.0 * math.sqrt(math.pi))


def cos2s_density(theta_rad: np.ndarray, spreading_s: float) -> np.ndarray:
    """``D(theta)``, 1/rad, for ``theta`` relative to the mean direction (zero outside ``[-pi, pi]``)."""
    t = np.asarray(theta_rad, dtype=float)
    c = cos2s_normalisation(spreading_s)
    inside = np.abs(t) <= np.pi
    return np.where(inside, c * np.abs(np.cos(np.clip(t, -np.pi, np.pi) / 2.0)) ** (2.0 * spreading_s), 0.0)


def direction_bins(spreading_s: float, bin_deg: float = DIRECTION_BIN_DEG) -> tuple[np.ndarray, np.ndarray]:
    """Bin centres (deg, relative to the mean direction) and the probability of each bin.

    Bins of width ``bin_deg`` are centred on ``0, +-bin_deg, ...`` (so a very narrow spread puts
    every component on the mean direction); the two outermost bins end at ``+-180`` deg.
    Probabilities are integrals of :func:`cos2s_density` over each bin (Gauss-Legendre), and
    sum to 1 up to quadrature error; they are renormalised to exactly 1.
    """
    width = require_positive("bin_deg", bin_deg, "deg")
    half = int(math.floor(180.0 / width - 0.5 + 1e-9))
    centres = np.arange(-half, half + 1) * width
    lo = np.maximum(centres - width / 2, -180.0)
    hi = np.minimum(centres + width / 2, 180.0)
    lo[0], hi[-1] = -180.0, 180.0
    x, wts = np.polynomial.legendre.leggauss(_NODES)
    mid, rad = np.radians((lo + hi) / 2), np.radians((hi - lo) / 2)
    theta = mid[:, None] + rad[:, None] * x[None, :]
    p = (cos2s_density(theta, spreading_s) * wts[None, :]).sum(axis=1) * rad
    return centres, p / p.sum()


def draw_directions(n: int, spreading_s: float, rng: np.random.Generator,
                    bin_deg: float = DIRECTION_BIN_DEG) -> np.ndarray:
    """Directions of ``n`` components relative to the mean direction, deg (one ``rng`` draw)."""
    centres, p = direction_bins(spreading_s, bin_deg)
    return centres[rng.choice(centres.size, size=int(n), p=p)]
