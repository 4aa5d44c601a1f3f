"""How well a motion reference unit measures heave: its error against the truth and its spec.

``python -m eval.sensor_table`` prints the README's table from these functions (it draws on the
evaluation seeds, which belong to ``eval``).
"""

from __future__ import annotations

import math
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
