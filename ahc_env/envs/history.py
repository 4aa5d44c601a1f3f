"""The weights of the MRU history estimate (:mod:`ahc_env.sensors.estimator`) for a unit, fitted
on simulated draws of every sea: what the env and the causal controllers apply with
``mru_history_s > 0``.

The draws come from a seed space of their own (:data:`HISTORY_ENTROPY`), disjoint from the
training, validation and evaluation seeds, and span the seas the shipped agent trains on; the
fit depends on the unit's settings, the control period, the compensation and the history's
length only, so every policy that asks for the same estimate gets the same weights, bit for bit.

The fit takes about 7 s, which every process that scores the shipped agent would pay (CLI runs,
Ray workers), so the weights are also kept on disk (:func:`weights_cache_file`): named by a hash
of the fit's settings and of every file of the ``ahc_env`` package, so an edit to the simulation
they come from cannot leave stale weights behind; written whole or not at all.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode
from ahc_env.metrics import WARMUP_S
from ahc_env.sensors.estimator import DEFAULT_RIDGE, fit_history_weights
from ahc_env.sensors.mru import MRUParams

#: Entropy of the fitting draws (draw ``i``: ``SeedSequence(HISTORY_ENTROPY, spawn_key=(i,))``).
HISTORY_ENTROPY = 0xF17E5
#: The seas fitted on: the ranges of ``train/hyperparams/ppo-distill-6s.yml`` (seas, headings all
#: round, a quarter of them short-crested).
HISTORY_FIT_SEAS: dict = {"hs_m": [1.0, 6.5], "tp_s": [5.5, 17.0], "heading_deg": [0.0, 360.0],
                          "spreading_s": [None, None, None, 10.0]}
#: Draws fitted on, and the seconds of each after the warm-up (which is left out of the fit).
HISTORY_FIT_DRAWS, HISTORY_FIT_S = 24, 400.0


@lru_cache(maxsize=16)
def history_weights(sensor: MRUParams, control_dt: float, band_rad_s: float, gain_window_s: float,
                    taps: int) -> np.ndarray:
    """:func:`~ahc_env.sensors.estimator.fit_history_weights` for ``sensor``'s samples every
    ``control_dt`` s, compensated with ``band_rad_s`` and ``gain_window_s``, ``taps`` per column,
    on :data:`HISTORY_FIT_DRAWS` draws of :data:`HISTORY_FIT_SEAS` (read-only; about 7 s, or
    read from :func:`weights_cache_file` when a process fitted them before)."""
    cache = weights_cache_file(sensor, control_dt, band_rad_s, gain_window_s, taps)
    weights = _load_weights(cache, (2 * taps, 2))
    if weights is None:
        weights = _fit(sensor, control_dt, band_rad_s, gain_window_s, taps)
        _save_weights(cache, weights)
    weights.setflags(write=False)
    return weights


#: Environment variable naming the folder the fitted weights are kept in (default
#: ``~/.cache/ahc-gym``); ``off`` keeps none.
CACHE_ENV = "AHC_GYM_CACHE"


def weights_cache_file(sensor: MRUParams, control_dt: float, band_rad_s: float, gain_window_s: float,
                       taps: int) -> Path | None:
    """Where :func:`history_weights` keeps these weights between processes (None: ``$AHC_GYM_CACHE``
    is ``off``). The name hashes the fit's settings, numpy's version and the bytes of every file of
    the ``ahc_env`` package."""
    root = os.environ.get(CACHE_ENV) or os.path.join(os.path.expanduser("~"), ".cache", "ahc-gym")
    if root == "off":
        return None
    digest = hashlib.sha256(repr((sensor, float(control_dt), float(band_rad_s), float(gain_window_s), int(taps),
                                  HISTORY_ENTROPY, HISTORY_FIT_SEAS, HISTORY_FIT_DRAWS, HISTORY_FIT_S, DEFAULT_RIDGE,
                                  np.__version__)).encode())
    package = Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(package)).encode())
            digest.update(path.read_bytes())
    return Path(root) / f"history-weights-{digest.hexdigest()[:32]}.npy"


def _load_weights(path: Path | None, shape: tuple[int, int]) -> np.ndarray | None:
    # anything but a whole file of the right shape is fitted again
    if path is None or not path.is_file():
        return None
    try:
        weights = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    if weights.shape != shape or weights.dtype != np.float64 or not np.all(np.isfinite(weights)):
        return None
    return weights


def _save_weights(path: Path | None, weights: np.ndarray) -> None:
    # a temporary file renamed into place: a reader sees the whole file or none; a folder that
    # cannot be written only costs the next process the fit
    if path is None:
        return
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.save(fh, weights)
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def _fit(sensor: MRUParams, control_dt: float, band_rad_s: float, gain_window_s: float, taps: int) -> np.ndarray:
    config = AHCConfig.from_kwargs(mru=sensor, mru_band_rad_s=band_rad_s, mru_gain_window_s=gain_window_s,
                                   randomize=HISTORY_FIT_SEAS, episode_s=WARMUP_S + HISTORY_FIT_S,
                                   control_dt=control_dt)
    shown, truth = [], []
    for i in range(HISTORY_FIT_DRAWS):
        episode = draw_episode(config, np.random.SeedSequence(HISTORY_ENTROPY, spawn_key=(i,)))
        t = np.arange(episode.mru.shape[0]) * control_dt
        target = np.column_stack([episode.net_heave.evaluate(t), episode.net_heave.evaluate(t, 1)])
        target[t < WARMUP_S - 1e-9] = np.nan  # the compensation's start-up, as every score leaves it out
        shown.append(episode.mru)
        truth.append(target)
    return fit_history_weights(shown, truth, taps)


__all__ = ["CACHE_ENV", "HISTORY_ENTROPY", "HISTORY_FIT_DRAWS", "HISTORY_FIT_S", "HISTORY_FIT_SEAS", "history_weights",
           "weights_cache_file"]
