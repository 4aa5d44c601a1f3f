"""Compensation of an MRU's heave filter: its inverse, limited to the wave band.

An MRU's heave, rate and acceleration are the truth through its Butterworth high-pass heave
filter ``H(s) = s^n / A(s)`` (:mod:`ahc_env.sensors.mru`). At wave frequencies ``H`` leads by about
``2 w_c / w`` rad: the realistic unit (``w_c`` = 2 pi / 200 s) shows a 10 s wave 0.16 s early,
a 16 s swell 0.4 s early, and a controller that takes the output as the present heave compensates
the wrong instant (10-16 % of the heave in the suite's MRU seas).

The exact inverse ``1 / H(s) = A(s) / s^n`` undoes that but integrates ``n`` times: fed the
double-integrated accelerometer noise, whose power lies near ``w_c``, it drifts. The compensation
applies it only above a band edge ``w_b`` well below the waves and well above ``w_c``::

    y = x + C(s) x,    C(s) = (1 / H(s) - 1) * s^n / B(s) = (A(s) - s^n) / B(s)

with ``B(s)`` the denominator of the order-``n`` Butterworth high-pass at ``w_b``, the same filter
applied to heave, rate and acceleration alike (so they stay each other's derivatives). ``C`` is
proper and stable; ``C(0) = (w_c / w_b)^n``, so the chain keeps the unit's n-fold zero at DC (a
bias stays out of the heave). At ``w >> w_b``, ``1 + C(i w) -> 1 / H(i w)``, so the chain from
the truth, ``H (1 + C)``, tends to 1 in the wave band; near the edge it overshoots (1.57 at
0.075-0.1 rad/s for the realistic unit, 60-85 s periods, where waves carry little energy but the
unit's noise some). The default edge, ``w_b = 0.075`` rad/s
(84 s), was chosen on the validation seeds among 0.035-0.15 rad/s (README, "Baselines", "Designed
on the nominal sensor"): lower edges let more of the noise through, higher ones correct long swell less.

**In-band gain.** Above the edge the chain is not quite 1: ``1 - H (1 + C) = (A - s^n)(B - s^n) / (A B)
~ a_1 b_1 / s^2``, so it overshoots by ``a_1 b_1 / w^2`` (``a_1 = 2 w_c``, ``b_1 = 2 w_b`` for
the third order): 6 % at a 16 s swell, 2 % at 9 s. No fixed filter takes that out without
letting the unit's noise back in near the edge (tried: README). With ``gain_window_s > 0`` the
compensated samples are divided by the chain's gain ``|H (1 + C)|`` at the heave's own mean
frequency, ``w^2 = <v^2> / <z^2>``, the ratio of the compensated rate's and heave's mean squares
over an exponential window of that length (:func:`in_band_gain`): a gain scheduled on the sea.

It is a causal filter on the samples the policy sees (each output depends only on samples up to
it), designed from the fitted unit's filter settings, which an operator knows from its
configuration: it reads no truth. Discretised with the bilinear transform at the sampling period.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import bilinear, lfilter, lfilter_zi

from ahc_env.sensors.mru import MRUParams, butterworth_highpass
from ahc_env.validation import require_positive

#: Band edge ``w_b`` of the compensation, rad/s (84 s): see the module docstring.
DEFAULT_BAND_RAD_S = 0.075
#: Window of the in-band gain's frequency estimate, s (the causal controllers' default; chosen on
#: the validation seeds, README "Baselines").
DEFAULT_GAIN_WINDOW_S = 30.0


def require_setting(name: str, value: object, what: str, unit: str, allowed: str) -> float:
    """``value`` as a finite setting >= 0; ValueError naming ``name``, ``what`` it is and the
    ``allowed`` values otherwise (booleans, text and non-numbers included)."""
    try:
        x = float(value) if not isinstance(value, (bool, str)) else math.nan
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x >= 0):
        raise ValueError(f"{name} must be a finite {what} >= 0 {unit} ({allowed}), got {value!r}")
    return x


def require_band_edge(name: str, value: object) -> float:
    """``value`` as a band edge setting, rad/s: finite and >= 0, 0 meaning no compensation."""
    return require_setting(name, value, "band edge", "rad/s",
                           f"0: the MRU's output as it is; {DEFAULT_BAND_RAD_S} the causal controllers' band edge")


def require_gain_window(name: str, value: object) -> float:
    """``value`` as the in-band gain's window, s: finite and >= 0, 0 meaning no gain correction."""
    return require_setting(name, value, "window", "s",
                           f"0: no in-band gain correction; {DEFAULT_GAIN_WINDOW_S} the causal controllers' window")


def compensation_transfer(params: MRUParams, band_rad_s: float = DEFAULT_BAND_RAD_S) -> tuple[np.ndarray, np.ndarray]:
    """The correction ``C(s) = (A(s) - s^n) / B(s)`` of the module docstring.

    Parameters
    ----------
    params : MRUParams
        The fitted unit (its ``filter_order`` ``n`` and corner ``w_c``). An unfiltered unit needs no
        correction: ``C = 0``.
    band_rad_s : float
        Band edge ``w_b``, rad/s (> 0); it should exceed the unit's corner, or the correction
        integrates the noise the filter is there to remove.

    Returns
    -------
    num, den : ndarray
        Numerator and denominator of ``C(s)``, highest power first (``scipy.signal`` convention).
    """
    band = require_positive("band_rad_s", band_rad_s, "rad/s")
    n = params.filter_order
    if n == 0:
        return np.zeros(1), np.ones(1)
    _, a = butterworth_highpass(n, params.corner_rad_s)
    _, b = butterworth_highpass(n, band)
    return a[1:].copy(), b  # A(s) - s^n: A is monic of degree n


def chain_gain(params: MRUParams, band_rad_s: float, omega_rad_s: np.ndarray) -> np.ndarray:
    """``|H(i w) (1 + C(i w))|``: the gain from the true heave to the compensated one at ``w`` (rad/s)."""
    w = 1j * np.asarray(omega_rad_s, dtype=float)
    num, den = compensation_transfer(params, band_rad_s)
    hb, ha = butterworth_highpass(params.filter_order, params.corner_rad_s)
    return np.abs(np.polyval(hb, w) / np.polyval(ha, w) * (1.0 + np.polyval(num, w) / np.polyval(den, w)))


def in_band_gain(compensated: np.ndarray, params: MRUParams, sample_dt_s: float, band_rad_s: float,
                 window_s: float) -> np.ndarray:
    """The factor that takes the chain's in-band gain out of ``compensated`` samples (module docstring).

    Parameters
    ----------
    compensated : ndarray, shape (m, k >= 2)
        Compensated heave (m) and heave rate (m/s) as the first two columns, in time order.
    params, sample_dt_s, band_rad_s
        As :func:`compensate_heave`.
    window_s : float
        Time constant of the exponential means of ``z^2`` and ``v^2``, s (> 0).

    Returns
    -------
    ndarray, shape (m,)
        ``1 / |H (1 + C)|`` at ``w = sqrt(<v^2> / <z^2>)``, each from the samples up to its own
        (causal). The means start at the first sample's squares; until the heave has any
        power the factor is 1.
    """
    alpha = sample_dt_s / require_positive("window_s", window_s, "s")
    z2, v2 = compensated[:, 0] ** 2, compensated[:, 1] ** 2
    mean = lambda x: lfilter([alpha], [1.0, alpha - 1.0], x, zi=[(1.0 - alpha) * x[0]])[0]  # noqa: E731
    m0, m2 = mean(z2), mean(v2)
    powered = m0 > 0
    omega = np.sqrt(np.divide(m2, m0, out=np.zeros_like(m0), where=powered))
    gain = np.ones_like(m0)
    gain[powered] = 1.0 / chain_gain(params, band_rad_s, omega[powered])
    return gain


def compensate_heave(samples: np.ndarray, params: MRUParams, sample_dt_s: float,
                     band_rad_s: float = DEFAULT_BAND_RAD_S, gain_window_s: float = 0.0) -> np.ndarray:
    """The samples an MRU shows with its heave filter compensated, ``y = x + C x`` per column.

    Parameters
    ----------
    samples : ndarray, shape (m, k)
        What the unit showed at the instants ``j * sample_dt_s``, in time order (heave m, rate
        m/s, acceleration m/s^2 as columns; any number of columns, each filtered alike).
    params : MRUParams
        The fitted unit; an unfiltered one returns a copy of ``samples``.
    sample_dt_s : float
        Sampling period, s (the policy's control period).
    band_rad_s : float
        Band edge ``w_b``, rad/s.
    gain_window_s : float
        With > 0, the samples are also divided by the chain's in-band gain at the heave's
        mean frequency over an exponential window of this length, s (:func:`in_band_gain`;
        the first two columns must then be heave and rate).

    Returns
    -------
    ndarray, shape (m, k)
        The compensated samples. The filter starts in the state a constant input equal to the
        first sample leaves it in (so the correction starts at 0, without a step); its transient
        then decays with the slowest pole of ``B``, ``w_b / 2`` (27 s at the default edge).
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"samples must have shape (m, k), got {x.shape}")
    dt = require_positive("sample_dt_s", sample_dt_s, "s")
    window = require_gain_window("gain_window_s", gain_window_s)
    num, den = compensation_transfer(params, band_rad_s)
    if params.filter_order == 0:
        return x.copy()
    b, a = bilinear(num, den, fs=1.0 / dt)
    state = lfilter_zi(b, a)[:, None] * x[:1]
    y = x + lfilter(b, a, x, axis=0, zi=state)[0]
    if window > 0:
        if x.shape[1] < 2:
            raise ValueError(f"samples must hold heave and heave rate (k >= 2) for the in-band gain, got {x.shape}")
        y *= in_band_gain(y, params, dt, band_rad_s, window)[:, None]
    return y


__all__ = ["DEFAULT_BAND_RAD_S", "DEFAULT_GAIN_WINDOW_S", "chain_gain", "compensate_heave", "compensation_transfer",
           "in_band_gain", "require_band_edge", "require_gain_window", "require_setting"]
