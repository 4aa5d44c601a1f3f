"""How well a motion reference unit measures heave: its error against the truth and its spec.

Run ``python -m ahc_env.sensors.accuracy`` for the README's table: the realistic preset's heave
error (rms over the scored window 60-1060 s, control instants every 10 ms) on evaluation seeds
0-4, in the paper's seas, a 16 s swell and a short-crested sea, against the specification it
cites.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import Episode, draw_episode
from ahc_env.metrics import SCORE_WINDOW_S

#: Vendor accuracy "5 cm or 5 %, whichever is larger" (Kongsberg Seatex MRU 5 class): the
#: percentage is of the significant heave, 4 rms (as in heave-estimation studies that score
#: against it, e.g. arXiv 2606.02771).
SPEC_FLOOR_M = 0.05
SPEC_FRACTION = 0.05

#: The conditions of the README table (label, env keyword arguments).
TABLE_CONDITIONS: tuple[tuple[str, dict], ...] = (
    ("slight", {"sea_state": "slight"}),
    ("moderate", {"sea_state": "moderate"}),
    ("rough", {"sea_state": "rough"}),
    ("swell Hs 2.5 m, Tp 16 s", {"sea_state": {"Hs": 2.5, "Tp": 16.0}}),
    ("short-crested moderate, s = 10", {"sea_state": "moderate", "spreading_s": 10.0}),
)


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


def evaluation_config(mru: object = "realistic", **env_kwargs: object) -> AHCConfig:
    """An evaluation-length episode (1060 s on a 10000 s record) sampled every 10 ms."""
    return AHCConfig.from_kwargs(mru=mru, episode_s=SCORE_WINDOW_S[1], control_dt=0.01, sim_dt=0.01,
                                 record_s=10000.0, **env_kwargs)


def main() -> None:
    # eval depends on ahc_env, not the reverse: the command borrows eval's seed space lazily.
    from eval.scenarios import eval_seed

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--mru", default="realistic")
    args = parser.parse_args()
    print("| sea (135 deg) | rms z_winch (m) | heave error rms (cm), mean (range) | spec (cm) | within spec "
          "| heave-rate error rms (cm/s) |")
    print("|---|---|---|---|---|---|")
    for label, kwargs in TABLE_CONDITIONS:
        config = evaluation_config(args.mru, **kwargs)
        rows = [heave_error(draw_episode(config, eval_seed(s)), config.control_dt) for s in range(args.seeds)]
        errors = np.array([r.heave_m for r in rows])
        specs = np.array([heave_spec_m(r.truth_m) for r in rows])
        over = int(np.sum(errors > specs))
        print(f"| {label} | {np.mean([r.truth_m for r in rows]):.3f} | {100 * errors.mean():.1f} "
              f"({100 * errors.min():.1f}-{100 * errors.max():.1f}) | {100 * specs.mean():.1f} | "
              f"{'yes' if over == 0 else f'no ({over}/{len(rows)} seeds over)'} | "
              f"{100 * np.mean([r.rate_m_s for r in rows]):.1f} |")


if __name__ == "__main__":
    main()
