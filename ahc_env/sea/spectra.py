"""Wave spectra: Pierson-Moskowitz (paper eq. 1) and JONSWAP.

All spectra are one-sided wave-elevation spectra in m^2 s/rad of the circular
frequency ``omega`` (rad/s); ``m0 = integral S domega`` so that ``Hs = 4 sqrt(m0)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ahc_env.validation import require_positive


@dataclass(frozen=True)
class SeaState:
    """A short-crested-free (long-crested) sea state.

    Parameters
    ----------
    hs_m : float
        Significant wave height, m.
    tp_s : float
        Peak period, s.
    gamma : float
        JONSWAP peak enhancement factor; 1 gives Pierson-Moskowitz (the paper).
    name : str
        Label used in reports.
    """

    hs_m: float
    tp_s: float
    gamma: float = 1.0
    name: str = "custom"

    def __post_init__(self) -> None:
        require_positive("hs_m", self.hs_m, "m")
        require_positive("tp_s", self.tp_s, "s")
        if not (math.isfinite(self.gamma) and 1.0 <= self.gamma <= 10.0):
            raise ValueError(f"gamma must be a finite peak factor in [1, 10], got {self.gamma!r}")

    def spectrum(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """One-sided spectral density at ``omega_rad_s``, m^2 s/rad."""
        if self.gamma == 1.0:
            return pierson_moskowitz(omega_rad_s, self.hs_m, self.tp_s)
        return jonswap(omega_rad_s, self.hs_m, self.tp_s, self.gamma)


#: The paper's three sea states (section 2).
SEA_STATES: dict[str, SeaState] = {
    "slight": SeaState(1.5, 6.0, name="slight"),
    "moderate": SeaState(4.0, 9.0, name="moderate"),
    "rough": SeaState(5.9, 12.0, name="rough"),
}


def sea_state_from(spec: str | Mapping[str, float] | SeaState) -> SeaState:
    """Resolve a sea-state name (``slight|moderate|rough``), a mapping with ``Hs``/``Tp``
    (and optionally ``gamma``), or a :class:`SeaState` into a :class:`SeaState`."""
    if isinstance(spec, SeaState):
        return spec
    if isinstance(spec, str):
        try:
            return SEA_STATES[spec.lower()]
        except KeyError:
            raise ValueError(
                f"sea_state must be one of {sorted(SEA_STATES)} or a mapping with Hs and Tp, "
                f"got {spec!r}"
            ) from None
    if isinstance(spec, Mapping):
        keys = {k.lower(): v for k, v in spec.items()}
        unknown = set(keys) - {"hs", "tp", "gamma", "name"}
        if unknown or "hs" not in keys or "tp" not in keys:
            raise ValueError(
                f"sea_state mapping needs keys Hs and Tp (optional gamma, name), got {sorted(spec)}"
            )
        return SeaState(float(keys["hs"]), float(keys["tp"]), float(keys.get("gamma", 1.0)),
                        str(keys.get("name", "custom")))
    raise ValueError(
        f"sea_state must be one of {sorted(SEA_STATES)} or a mapping with Hs and Tp, got {spec!r}"
    )


def pierson_moskowitz(omega_rad_s: np.ndarray, hs_m: float, tp_s: float) -> np.ndarray:
    """Pierson-Moskowitz spectrum, paper eq. 1 (ITTC two-parameter form).

    ``S(w) = 0.3125/(2 pi) Tp Hs^2 (w Tp / 2 pi)^-5 exp(-5/4 (w Tp / 2 pi)^-4)``.

    Parameters
    ----------
    omega_rad_s : array_like
        Circular frequencies, rad/s; zero and negative frequencies give 0.
    hs_m, tp_s : float
        Significant wave height (m) and peak period (s).

    Returns
    -------
    ndarray
        One-sided density, m^2 s/rad.
    """
    require_positive("hs_m", hs_m, "m")
    require_positive("tp_s", tp_s, "s")
    w = np.asarray(omega_rad_s, dtype=float)
    out = np.zeros_like(w)
    pos = w > 0
    x = w[pos] * tp_s / (2 * np.pi)
    out[pos] = 0.3125 / (2 * np.pi) * tp_s * hs_m**2 * x**-5 * np.exp(-1.25 * x**-4)
    return out


def jonswap(omega_rad_s: np.ndarray, hs_m: float, tp_s: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP spectrum: PM times the peak enhancement ``gamma^r``, renormalised to Hs.

    ``r = exp(-(w - wp)^2 / (2 sigma^2 wp^2))`` with sigma 0.07 below the peak and 0.09
    above (DNV-RP-C205 3.5.5). The spectrum is rescaled numerically so that
    ``4 sqrt(m0) = Hs`` exactly for any gamma; gamma = 1 returns eq. 1 unchanged.
    """
    w = np.asarray(omega_rad_s, dtype=float)
    if gamma == 1.0:
        return pierson_moskowitz(w, hs_m, tp_s)
    return pierson_moskowitz(w, hs_m, tp_s) * _peak_enhancement(w, tp_s, gamma) / _jonswap_norm(tp_s, gamma)


def _peak_enhancement(w: np.ndarray, tp_s: float, gamma: float) -> np.ndarray:
    wp = 2 * np.pi / tp_s
    sigma = np.where(w <= wp, 0.07, 0.09)
    return gamma ** np.exp(-((w - wp) ** 2) / (2 * sigma**2 * wp**2))


def _jonswap_norm(tp_s: float, gamma: float) -> float:
    # Ratio m0(JONSWAP unnormalised) / m0(PM); independent of Hs.
    wp = 2 * np.pi / tp_s
    w = np.linspace(1e-3, 20 * wp, 200001)
    pm = pierson_moskowitz(w, 1.0, tp_s)
    return float(np.trapezoid(pm * _peak_enhancement(w, tp_s, gamma), w) / np.trapezoid(pm, w))


def spectral_moment(omega_rad_s: np.ndarray, density: np.ndarray, order: int = 0) -> float:
    """``m_n = integral w^n S(w) dw`` by the trapezoid rule on the given grid."""
    w = np.asarray(omega_rad_s, dtype=float)
    return float(np.trapezoid(w**order * np.asarray(density, dtype=float), w))
