"""The leaderboard's metrics of one run's 1 ms history: the score, the offset-step response and
the plot data.

Every run path (the suite, ``ahc-eval run``, the reproduction of Tables 4-6, the findings,
training's validation, the scoreboard) scores through :func:`run_metrics`, on the one metric
:func:`ahc_env.metrics.score` (SPEC section 3). In the offset scenarios the compensated motion is
measured from the commanded payload position (``z_winch + zw - setpoint``), so heave
compensation there scores tracking and rejection together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ahc_env.metrics import score, welch_psd, window_mask
from baselines.base import LoopHistory

#: Half-width of the band that counts as settled, as a fraction of the offset step.
SETTLING_BAND = 0.05
#: Time after each offset step over which overshoot and settling are measured, s.
OFFSET_WINDOW_S = 100.0
#: Plot data: time series every 0.1 s; PSDs of the compensated motion averaged to 10 ms
#: blocks (a boxcar anti-alias filter) and kept up to 100 rad/s.
PLOT_STEP_S = 0.1
PSD_BLOCK_S = 0.01
PSD_MAX_RAD_S = 100.0


@dataclass(eq=False)
class PlotData:
    """What the figures need of a run (decimated; the 1 ms history is dropped)."""

    t_s: np.ndarray
    z_winch: np.ndarray
    payload: np.ndarray
    swash: np.ndarray
    setpoint: np.ndarray
    omega: np.ndarray
    psd: np.ndarray


def offset_metrics(t_s: np.ndarray, payload: np.ndarray, setpoint: np.ndarray,
                   window_s: float = OFFSET_WINDOW_S, band: float = SETTLING_BAND) -> tuple[float | None, float | None]:
    """Overshoot (m) and settling time (s) of the payload after each step of the setpoint.

    For each step of the commanded position (on at 300 s, off at 600 s in the offset scenarios)
    of height ``h``, over the ``window_s`` seconds after it (or up to the next step):

    - overshoot: how far the payload goes past the new position in the step's direction,
      ``max(sign(h) (payload - setpoint))``, floored at 0;
    - settling time: from the step to the last instant the payload is more than
      ``band |h|`` from the new position; ``None`` (not settled) if it still is in the last
      10 % of the window, 0 if it never leaves the band.

    The worst of the steps is returned. Residual wave motion counts: a payload that keeps
    moving by more than 5 % of the step never settles. ``(None, None)`` without a step.
    """
    sp = np.asarray(setpoint, dtype=float)
    jumps = np.flatnonzero(np.diff(sp) != 0.0) + 1
    if jumps.size == 0:
        return None, None
    dt = float(t_s[1] - t_s[0])
    overshoots, settles = [], []
    for j, k in enumerate(jumps):
        h = sp[k] - sp[k - 1]
        end = min(k + int(round(window_s / dt)), jumps[j + 1] if j + 1 < jumps.size else sp.size)
        err = payload[k:end] - sp[k:end]
        overshoots.append(max(0.0, float(np.max(np.sign(h) * err))))
        outside = np.flatnonzero(np.abs(err) > band * abs(h))
        if outside.size == 0:
            settles.append(0.0)
        elif outside[-1] >= 0.9 * err.size:
            settles.append(None)
        else:
            settles.append(float((outside[-1] + 1) * dt))
    settle = None if any(s is None for s in settles) else max(settles)
    return max(overshoots), settle


def run_metrics(history: LoopHistory, setpoint: np.ndarray, window_s: tuple[float, float], swash_limit: float = 1.0,
                keep_plot: bool = True) -> tuple[dict[str, Any], PlotData | None]:
    """The leaderboard metrics of a 1 ms history (and its plot data).

    Parameters
    ----------
    history : LoopHistory
        The run, at the plant step.
    setpoint : ndarray
        Commanded payload offset at the same instants, m (zeros but in the offset scenarios).
    window_s : (float, float)
        Scored window, s (:func:`ahc_env.metrics.score_window`).
    swash_limit : float
        The plant's swash end stop (saturation is counted against it).
    keep_plot : bool
        Also return the decimated :class:`PlotData`.

    Returns
    -------
    metrics : dict
        The :class:`~ahc_env.metrics.Score` fields plus ``overshoot_m`` and ``settling_time_s``
        (``None`` without an offset step).
    plot : PlotData or None
    """
    sp = setpoint
    offset = bool(np.any(sp != 0.0))
    rope = history.rope - sp if offset else history.rope
    s = score(history.t_s, history.z_winch, rope, history.command, history.swash, window_s, swash_limit)
    metrics: dict[str, Any] = {**s.as_dict(), "overshoot_m": None, "settling_time_s": None}
    if offset:
        metrics["overshoot_m"], metrics["settling_time_s"] = offset_metrics(history.t_s, history.payload, sp)
    if not keep_plot:
        return metrics, None
    mask = window_mask(history.t_s, window_s)
    dt = float(history.t_s[1] - history.t_s[0])
    block = max(1, int(round(PSD_BLOCK_S / dt)))
    e = (history.z_winch + rope)[mask]
    e = e[: e.size - e.size % block].reshape(-1, block).mean(axis=1)
    omega, density = welch_psd(e, dt * block)
    keep = omega <= PSD_MAX_RAD_S
    step = max(1, int(round(PLOT_STEP_S / dt)))
    plot = PlotData(history.t_s[::step].copy(), history.z_winch[::step].copy(), history.payload[::step].copy(),
                    history.swash[::step].copy(), sp[::step].copy(), omega[keep], density[keep])
    return metrics, plot


__all__ = ["OFFSET_WINDOW_S", "PSD_BLOCK_S", "PSD_MAX_RAD_S", "PLOT_STEP_S", "SETTLING_BAND", "PlotData",
           "offset_metrics", "run_metrics"]
