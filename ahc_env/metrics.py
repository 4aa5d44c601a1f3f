"""The study's compensation metric and the diagnostics every score reports (SPEC section 3).

One implementation serves the env, the baselines, the oracle and the leaderboard.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal

#: Start-up left out of every score (SPEC section 3): the plant starts at rest at t = 0, s.
WARMUP_S = 60.0
#: Seconds scored after the warm-up by default (SPEC section 3), s.
SCORED_S = 1000.0
#: The scored window of SPEC section 3, ``(WARMUP_S, WARMUP_S + SCORED_S)``, s.
SCORE_WINDOW_S = (WARMUP_S, WARMUP_S + SCORED_S)


def score_window(scored_s: float = SCORED_S) -> tuple[float, float]:
    """The window scoring ``scored_s`` seconds after the start-up: ``(WARMUP_S, WARMUP_S + scored_s)``, s."""
    if not scored_s > 0:
        raise ValueError(f"scored_s must be positive, got {scored_s!r}")
    return (WARMUP_S, WARMUP_S + float(scored_s))


def rms(x: np.ndarray) -> float:
    """Root mean square of ``x``."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        raise ValueError("rms of an empty array is undefined")
    return float(np.sqrt(np.mean(a * a)))


def heave_compensation_pct(z_winch_m: np.ndarray, payload_m: np.ndarray) -> float:
    """Heave compensation, section 5.1: ``100 (rms(z_winch) - rms(payload)) / rms(z_winch)``.

    Parameters
    ----------
    z_winch_m : ndarray
        Net heave at the winch over the scored window, m.
    payload_m : ndarray
        Compensated motion ``z_winch + zw`` at the same instants, m.
    """
    z = np.asarray(z_winch_m, dtype=float)
    p = np.asarray(payload_m, dtype=float)
    if z.shape != p.shape:
        raise ValueError(f"z_winch_m and payload_m must have the same shape, got {z.shape} and {p.shape}")
    ref = rms(z)
    if ref == 0.0:
        raise ValueError("z_winch_m is identically zero: heave compensation is undefined")
    return 100.0 * (ref - rms(p)) / ref


def window_mask(t_s: np.ndarray, window_s: tuple[float, float] = SCORE_WINDOW_S) -> np.ndarray:
    """Samples with ``start <= t < end`` (half-open, so 1000 s at 0.05 s is 20000 samples)."""
    start, end = window_s
    if not start < end:
        raise ValueError(f"window_s must be (start, end) with start < end, got {window_s!r}")
    t = np.asarray(t_s, dtype=float)
    mask = (t >= start - 1e-9) & (t < end - 1e-9)
    if not mask.any():
        raise ValueError(f"window_s {window_s} holds no samples of t in [{t.min()}, {t.max()}] s")
    return mask


def saturation_fraction(swash: np.ndarray, limit: float = 1.0, tol: float = 1e-9) -> float:
    """Fraction of samples at which the swash angle sits on its end stop."""
    x = np.asarray(swash, dtype=float)
    return float(np.mean(np.abs(x) >= limit - tol))


def welch_psd(x: np.ndarray, dt_s: float, segment_s: float = 204.8) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD per rad/s: ``(omega rad/s, S unit^2 s/rad)`` by Welch's method."""
    fs = 1.0 / dt_s
    nperseg = min(int(round(segment_s * fs)), np.asarray(x).size)
    f, pxx = signal.welch(np.asarray(x, dtype=float), fs=fs, nperseg=nperseg)
    return 2 * np.pi * f, pxx / (2 * np.pi)


@dataclass(frozen=True)
class Score:
    """What every run reports."""

    rms_uncompensated_m: float
    rms_compensated_m: float
    heave_compensation_pct: float
    rms_command: float
    saturation_fraction: float
    peak_payload_m: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def score(t_s: np.ndarray, z_winch_m: np.ndarray, rope_m: np.ndarray, command: np.ndarray,
          swash: np.ndarray, window_s: tuple[float, float] = SCORE_WINDOW_S,
          swash_limit: float = 1.0) -> Score:
    """Score a run from its time histories over ``window_s`` (SPEC: 60-1060 s)."""
    mask = window_mask(t_s, window_s)
    z = np.asarray(z_winch_m, dtype=float)[mask]
    payload = z + np.asarray(rope_m, dtype=float)[mask]
    return Score(
        rms_uncompensated_m=rms(z),
        rms_compensated_m=rms(payload),
        heave_compensation_pct=heave_compensation_pct(z, payload),
        rms_command=rms(np.asarray(command, dtype=float)[mask]),
        saturation_fraction=saturation_fraction(np.asarray(swash)[mask], swash_limit),
        peak_payload_m=float(np.max(np.abs(payload))),
    )
