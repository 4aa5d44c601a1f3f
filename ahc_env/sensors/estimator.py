"""A causal linear estimate of the true heave and heave rate from the history of an MRU's samples.

A controller that takes the compensated measurement (:mod:`ahc_env.sensors.compensation`) for the
truth moves its payload by the sensor's error; its best is the follower's bound
(:func:`ahc_env.sensors.accuracy.follower_bound_pct`). The samples' own history knows more: the
unit's noise and the compensation's residue lie where the sea's heave has little power, and the
heave's spectrum is narrow. This is the Wiener filter of that idea, fitted on data rather than on
spectra: the estimate at control instant ``j`` is

    [z_hat, v_hat](j) = sum_k  W_z[k] z_shown(j - k) + W_v[k] v_shown(j - k),   k = 0 .. taps - 1,

the weights ``W`` ridge-regularised least squares against the truth on simulated draws of the unit
(:func:`fit_history_weights`; :func:`ahc_env.envs.history.history_weights` draws them from a seed
space of their own). It reads only samples up to ``j`` and the unit's simulated behaviour, never
the run's truth. The acceleration column is left as shown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ahc_env.sensors.compensation import require_setting

#: Samples' columns the estimate reads and replaces: heave (m) and heave rate (m/s).
ESTIMATED_COLUMNS = 2


def require_history(name: str, value: object, band_rad_s: float) -> float:
    """``value`` as a history length setting, s: finite and >= 0, 0 meaning no estimate (the
    compensated samples as they are); > 0 only beside a compensation (``band_rad_s`` > 0), whose
    samples it reads. ValueError naming ``name`` otherwise."""
    history_s = require_setting(name, value, "history length", "s",
                                "0: the compensated samples as they are; 10 the -history controllers'")
    if history_s > 0 and not band_rad_s > 0:
        raise ValueError(f"{name} > 0 estimates the heave from the compensated samples' history: it needs "
                         f"mru_band_rad_s > 0 (the compensation), got mru_band_rad_s {band_rad_s!r}")
    return history_s


def history_taps(history_s: float, control_dt: float) -> int:
    """Samples in a history of ``history_s`` s at ``control_dt`` s, the current one included (>= 1)."""
    return max(1, int(round(history_s / control_dt)))


def lagged_samples(samples: np.ndarray, taps: int) -> np.ndarray:
    """``(m, taps)``: column ``k`` holds ``samples`` delayed by ``k`` instants, the first sample
    standing in before the start (so row ``j`` reads instants ``j, j - 1, ..., j - taps + 1``
    only: causal)."""
    x = np.asarray(samples, dtype=float)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"samples must be a non-empty 1-d array, got shape {x.shape}")
    taps = _require_taps(taps)
    padded = np.concatenate([np.full(taps - 1, x[0]), x])
    return np.lib.stride_tricks.sliding_window_view(padded, taps)[:, ::-1]


def history_matrix(samples: np.ndarray, taps: int) -> np.ndarray:
    """``(m, 2 taps)``: the heave's lags then the rate's (:func:`lagged_samples` of columns 0 and 1)."""
    x = _require_samples(samples)
    return np.concatenate([lagged_samples(x[:, c], taps) for c in range(ESTIMATED_COLUMNS)], axis=1)


#: Ridge of the fit, relative to the mean squared lag: without it the weights reach +-400 with
#: alternating signs and pass the samples' high frequencies on, which the MPCs' and ``lqg``'s AR
#: predictor then fits (they lost 0.1-2.1 points on it); 1e-9 was the best of 0 and 1e-10 to 1e-6
#: for ``ff-pd``, ``lqg`` and ``mpc-predict`` on seeds 40-42 of mru-moderate and swell (README
#: "Baselines"), |w| up to 22.
DEFAULT_RIDGE = 1e-9


def fit_history_weights(shown: Sequence[np.ndarray], truth: Sequence[np.ndarray], taps: int,
                        ridge: float = DEFAULT_RIDGE) -> np.ndarray:
    """Ridge-regularised least-squares weights of the estimate (module docstring) from pairs of records.

    Parameters
    ----------
    shown : sequence of ndarray, shape (m_i, >= 2)
        What the sensor showed, compensated, at consecutive control instants (heave m, rate m/s, ...).
    truth : sequence of ndarray, shape (m_i, 2)
        The true heave (m) and rate (m/s) at the same instants; rows with NaN are left out of the
        fit (e.g. a warm-up), their lags still read.
    taps : int
        Samples of history per column, the current one included.
    ridge : float
        ``lambda`` of the penalty ``lambda ||W||^2`` relative to ``trace(X^T X) / n``, the lags'
        mean squared column norm, >= 0 (0: plain least squares).

    Returns
    -------
    ndarray, shape (2 taps, 2)
        ``W``: the estimate is ``history_matrix(shown, taps) @ W`` (:func:`apply_history_estimate`).
    """
    taps = _require_taps(taps)
    if isinstance(ridge, bool) or not isinstance(ridge, (int, float)) or not (math.isfinite(ridge) and ridge >= 0):
        raise ValueError(f"ridge must be a finite number >= 0 (0: plain least squares), got {ridge!r}")
    if not shown or len(shown) != len(truth):
        raise ValueError(f"shown and truth must be equally many (>= 1) records, got {len(shown)} and {len(truth)}")
    # Least squares by a QR factor carried from record to record: [X | y] of every record would not
    # fit in memory, and the normal equations would square the conditioning of the nearly
    # collinear lags of a smooth record.
    factor = np.zeros((0, ESTIMATED_COLUMNS * taps + 2))
    for x, y in zip(shown, truth):
        y = np.asarray(y, dtype=float)
        lags = history_matrix(x, taps)
        if y.shape != (lags.shape[0], 2):
            raise ValueError(f"truth must have shape ({lags.shape[0]}, 2) to match its record, got {y.shape}")
        keep = np.all(np.isfinite(y), axis=1)
        factor = np.linalg.qr(np.vstack([factor, np.column_stack([lags[keep], y[keep]])]), mode="r")
    n = ESTIMATED_COLUMNS * taps
    if factor.shape[0] < n:
        raise ValueError(f"the records hold {factor.shape[0]} fitted instants, fewer than the {n} weights")
    r, qty = factor[:n, :n], factor[:n, n:]
    penalty = math.sqrt(ridge * float(np.sum(r * r)) / n) * np.eye(n)  # sum(r^2) = trace(X^T X)
    return np.linalg.lstsq(np.vstack([r, penalty]), np.vstack([qty, np.zeros((n, 2))]), rcond=None)[0]


def apply_history_estimate(samples: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``samples`` (shape (m, >= 2)) with the heave and rate columns replaced by the estimate
    from their history (``weights`` from :func:`fit_history_weights`); the other columns as given."""
    x = _require_samples(samples)
    w = np.asarray(weights, dtype=float)
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] % ESTIMATED_COLUMNS or not w.size or not np.all(np.isfinite(w)):
        raise ValueError(f"weights must be finite with shape (2 taps, 2), got shape {w.shape}")
    out = x.copy()
    out[:, :ESTIMATED_COLUMNS] = history_matrix(x, w.shape[0] // ESTIMATED_COLUMNS) @ w
    return out


def _require_taps(taps: object) -> int:
    if isinstance(taps, bool) or not isinstance(taps, (int, np.integer)) or taps < 1:
        raise ValueError(f"taps must be a whole number >= 1, got {taps!r}")
    return int(taps)


def _require_samples(samples: np.ndarray) -> np.ndarray:
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2 or x.shape[1] < ESTIMATED_COLUMNS or x.shape[0] == 0:
        raise ValueError(f"samples must have shape (m >= 1, k >= 2): heave and rate columns first, got {x.shape}")
    return x


__all__ = ["DEFAULT_RIDGE", "ESTIMATED_COLUMNS", "apply_history_estimate", "fit_history_weights", "history_matrix", "history_taps",
           "lagged_samples", "require_history"]
