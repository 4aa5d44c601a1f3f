"""The weights of the MRU history estimate (:mod:`ahc_env.sensors.estimator`) for a unit, fitted
on simulated draws of every sea: what the env and the causal controllers apply with
``mru_history_s > 0``.

The draws come from a seed space of their own (:data:`HISTORY_ENTROPY`), disjoint from the
training, validation and evaluation seeds, and span the seas the shipped agent trains on; the
fit depends on the unit's settings, the control period, the compensation and the history's
length only, so every policy that asks for the same estimate gets the same weights, bit for bit.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode
from ahc_env.metrics import WARMUP_S
from ahc_env.sensors.estimator import fit_history_weights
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
    on :data:`HISTORY_FIT_DRAWS` draws of :data:`HISTORY_FIT_SEAS` (read-only; about 5 s)."""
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
    weights = fit_history_weights(shown, truth, taps)
    weights.setflags(write=False)
    return weights


__all__ = ["HISTORY_ENTROPY", "HISTORY_FIT_DRAWS", "HISTORY_FIT_S", "HISTORY_FIT_SEAS", "history_weights"]
