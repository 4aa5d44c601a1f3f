"""How well a motion reference unit measures heave: its error against the truth and its spec.

``python -m eval.sensor_table`` prints the README's table from these functions (it draws on the
evaluation seeds, which belong to ``eval``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ahc_env.envs.episode import Episode, true_heave
from ahc_env.metrics import SCORE_WINDOW_S, heave_compensation_pct, window_mask

#: Vendor accuracy "5 cm or 5 %, whichever is larger" (Kongsberg Seatex MRU 5 class): the
#: percentage is read here as of the significant heave, 4 rms (the vendors' figure is a
#: percentage of heave amplitude; the significant heave is its usual single-number measure).
SPEC_FLOOR_M = 0.05
SPEC_FRACTION = 0.05

def heave_spec_m(z_rms_m: float) -> float:
    """The cited accuracy as an rms error bound: ``max(5 cm, 5 % of 4 z_rms)``, m."""
    return max(SPEC_FLOOR_M, SPEC_FRACTION * 4.0 * z_rms_m)


@dataclass(frozen=True)
class HeaveError:
    """Rms measurement errors over a window.

    Attributes
    ----------
    heave_m : float
        Rms of measured minus true heave, m.
    truth_m : float
        Rms of the true net heave, m (the spec's percentage refers to it).
    rate_m_s : float
        Rms of measured minus true heave rate, m/s.
    """

    heave_m: float
    truth_m: float
    rate_m_s: float


def heave_error(episode: Episode, control_dt: float,
                window_s: tuple[float, float] = SCORE_WINDOW_S) -> HeaveError:
    """The episode's MRU errors at the control instants inside ``window_s`` (s)."""
    t = np.arange(episode.mru.shape[0]) * control_dt
    inside = (t >= window_s[0] - 1e-9) & (t <= window_s[1] + 1e-9)
    if not inside.any():
        raise ValueError(f"window_s {window_s} holds no control instant of the episode")
    truth = episode.net_heave.evaluate(t[inside])
    rate = episode.net_heave.evaluate(t[inside], 1)

    def rms(x: np.ndarray) -> float:
        return math.sqrt(float(np.mean(x**2)))

    return HeaveError(rms(episode.mru[inside, 0] - truth), rms(truth), rms(episode.mru[inside, 1] - rate))


def follower_bound_pct(episode: Episode, control_dt: float, window_s: tuple[float, float] = SCORE_WINDOW_S) -> float:
    """Heave compensation of a payload that follows the episode's measured heave exactly, %.

    A winch that cancels what the sensor shows, ``-mru[:, 0]``, at every control instant leaves
    the payload moving by the sensor's error, ``z - mru[:, 0]``. A causal controller that takes
    the measurement for the truth cannot do better (it only loses to its own tracking error);
    beating it takes an estimate of the truth better than the measurement. 100 for the ideal
    sensor. Scored as the leaderboard scores (:func:`ahc_env.metrics.heave_compensation_pct`,
    control instants inside the half-open ``window_s``, s).
    """
    t = np.arange(episode.mru.shape[0]) * control_dt
    inside = window_mask(t, window_s)
    truth = true_heave(episode, control_dt)[inside]
    return heave_compensation_pct(truth, truth - episode.mru[inside, 0])


def lagged_samples(samples: np.ndarray, taps: int) -> np.ndarray:
    """``(m, taps)``: column ``k`` holds ``samples`` delayed by ``k`` instants, the first sample
    standing in before the start (so row ``j`` reads instants ``j, j - 1, ..., j - taps + 1``
    only: causal)."""
    x = np.asarray(samples, dtype=float)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"samples must be a non-empty 1-d array, got shape {x.shape}")
    if isinstance(taps, bool) or not isinstance(taps, (int, np.integer)) or taps < 1:
        raise ValueError(f"taps must be a whole number >= 1, got {taps!r}")
    padded = np.concatenate([np.full(taps - 1, x[0]), x])
    return np.lib.stride_tricks.sliding_window_view(padded, taps)[:, ::-1]


def fit_heave_estimator(episodes: Sequence[Episode], control_dt: float, taps: int,
                        window_s: tuple[float, float] = SCORE_WINDOW_S) -> np.ndarray:
    """Weights of the causal linear estimate of the true net heave from the last ``taps`` heave
    samples the sensor showed, least squares over the control instants inside ``window_s`` of
    ``episodes``.

    The follower's bound (:func:`follower_bound_pct`) takes the measurement for the truth; this
    asks what the samples' own history knows beyond it: a Wiener filter fitted on data, whose
    score on other draws (:func:`estimator_bound_pct`) shows how much better a causal policy with
    memory could do than the bound. Under the ideal sensor the fit is the identity.

    Parameters
    ----------
    episodes : sequence of Episode
        The draws fitted on (drawn with the sensor and compensation to be estimated through).
    control_dt : float
        The samples' period, s (the episodes' control period).
    taps : int
        Samples of history, the current one included (``taps * control_dt`` s).
    window_s : tuple of float
        The instants fitted on, half-open, s (the warm-up left out).

    Returns
    -------
    ndarray, shape (taps,)
        ``w``: the estimate at instant ``j`` is ``sum_k w[k] * shown[j - k]`` (:func:`estimated_heave`).
    """
    if not episodes:
        raise ValueError("episodes must hold at least one episode to fit on")
    # Least squares by a QR factor carried from episode to episode: [X | y] of all the draws
    # would not fit in memory, and the normal equations would square the conditioning of the
    # nearly collinear lags of a smooth record.
    factor = np.zeros((0, taps + 1))
    for episode in episodes:
        t = np.arange(episode.mru.shape[0]) * control_dt
        inside = window_mask(t, window_s)
        block = np.column_stack([lagged_samples(episode.mru[:, 0], taps)[inside], true_heave(episode, control_dt)[inside]])
        factor = np.linalg.qr(np.vstack([factor, block]), mode="r")
    return np.linalg.lstsq(factor[:taps, :taps], factor[:taps, taps], rcond=None)[0]


def estimated_heave(samples: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The causal estimate ``sum_k weights[k] * samples[j - k]`` at every instant ``j``, m
    (:func:`fit_heave_estimator`'s weights on the heave samples a sensor showed)."""
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)):
        raise ValueError(f"weights must be a non-empty 1-d array of finite numbers, got shape {w.shape}")
    return lagged_samples(samples, w.size) @ w


def estimator_bound_pct(episode: Episode, weights: np.ndarray, control_dt: float,
                        window_s: tuple[float, float] = SCORE_WINDOW_S) -> float:
    """Heave compensation of a payload that follows :func:`estimated_heave` exactly, %: the
    follower's bound (:func:`follower_bound_pct`) with the fitted estimate for the measurement."""
    t = np.arange(episode.mru.shape[0]) * control_dt
    inside = window_mask(t, window_s)
    truth = true_heave(episode, control_dt)[inside]
    return heave_compensation_pct(truth, truth - estimated_heave(episode.mru[:, 0], weights)[inside])
