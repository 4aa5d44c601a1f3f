"""The README's table of the realistic MRU's heave error: ``python -m eval.sensor_table``.

The realistic preset's heave error (rms over the scored window 60-1060 s, control instants every
10 ms) on evaluation seeds 0-4 (``--seeds``), in the paper's seas, a 16 s swell and a
short-crested sea, against the specification it cites (:mod:`ahc_env.sensors.accuracy`).
"""

from __future__ import annotations

import argparse

import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode
from ahc_env.metrics import SCORE_WINDOW_S
from ahc_env.sensors.accuracy import heave_error, heave_spec_m
from eval.scenarios import eval_seed

#: The conditions of the README table (label, env keyword arguments).
TABLE_CONDITIONS: tuple[tuple[str, dict], ...] = (
    ("slight", {"sea_state": "slight"}),
    ("moderate", {"sea_state": "moderate"}),
    ("rough", {"sea_state": "rough"}),
    ("swell Hs 2.5 m, Tp 16 s", {"sea_state": {"Hs": 2.5, "Tp": 16.0}}),
    ("short-crested moderate, s = 10", {"sea_state": "moderate", "spreading_s": 10.0}),
)



def evaluation_config(mru: object = "realistic", **env_kwargs: object) -> AHCConfig:
    """An evaluation-length episode (1060 s on a 10000 s record) sampled every 10 ms."""
    return AHCConfig.from_kwargs(mru=mru, episode_s=SCORE_WINDOW_S[1], control_dt=0.01, sim_dt=0.01,
                                 record_s=10000.0, **env_kwargs)


def main() -> None:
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
