"""The README's table of the causal controllers with and without the compensation of the MRU's
heave filter: ``python -m train.compensation_table [--seeds 2] [--scored-s 300] [--gain-window 30]``.

``ff-pd``, ``lqg`` and ``mpc-predict`` under the realistic MRU, fed the unit's output as it is
(``mru_band_rad_s`` 0), compensated (the default edge, no in-band gain) and compensated with the
in-band gain correction (``--gain-window``, s), on the *validation* seeds of ``ahc-train``
(:func:`train.train.validation_seed`), never the leaderboard's: the edge and the window were
chosen on them. Heave compensation %, mean over the seeds, scored after the 60 s warm-up at the 1 ms step.
"""

from __future__ import annotations

import argparse

import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode
from ahc_env.metrics import WARMUP_S, score_window
from ahc_env.sensors.compensation import DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S
from baselines.base import Controller, episode_loop_inputs
from baselines.ff_pd import FFPDConfig, FFPDController
from baselines.lqg import LQGConfig, LQGController
from baselines.mpc_predict import MPCPredictController
from eval.metrics import run_metrics
from train.train import validation_seed

#: The conditions of the table (label, env keyword arguments), all under the realistic MRU.
TABLE_CONDITIONS: tuple[tuple[str, dict], ...] = (
    ("moderate", {"sea_state": "moderate"}),
    ("rough", {"sea_state": "rough"}),
    ("swell, Hs 2 m, Tp 15 s, 150 deg", {"sea_state": {"Hs": 2.0, "Tp": 15.0}, "heading_deg": 150.0}),
    ("saturating beam sea, Hs 5.5 m, Tp 11 s, 95 deg", {"sea_state": {"Hs": 5.5, "Tp": 11.0}, "heading_deg": 95.0}),
)


def controllers(band_rad_s: float, gain_window_s: float = 0.0) -> dict[str, Controller]:
    """The three causal controllers with compensation edge ``band_rad_s`` (0: none) and in-band
    gain window ``gain_window_s`` (0: none)."""
    comp = {"mru_band_rad_s": band_rad_s, "mru_gain_window_s": gain_window_s}
    return {"ff-pd": FFPDController(FFPDConfig(**comp)), "lqg": LQGController(LQGConfig(**comp)),
            "mpc-predict": MPCPredictController(estimator=LQGConfig(**comp))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--scored-s", type=float, default=300.0)
    parser.add_argument("--gain-window", type=float, default=DEFAULT_GAIN_WINDOW_S)
    args = parser.parse_args()
    settings = ((0.0, 0.0), (DEFAULT_BAND_RAD_S, 0.0), (DEFAULT_BAND_RAD_S, args.gain_window))
    names = list(controllers(0.0))
    print(f"off / compensated / with the in-band gain ({args.gain_window:g} s window)")
    print("| validation condition (realistic MRU) | " + " | ".join(f"`{n}`" for n in names) + " |")
    print("|---|" + "---|" * len(names))
    for label, kwargs in TABLE_CONDITIONS:
        config = AHCConfig.from_kwargs(mru="realistic", episode_s=WARMUP_S + args.scored_s, sim_dt=1e-3,
                                       rope_travel_m=1e3, **kwargs)
        scores: dict[tuple[str, float], list[float]] = {}
        for i in range(args.seeds):
            episode = draw_episode(config, validation_seed(i))
            inputs = episode_loop_inputs(episode, config.sim_dt, config.episode_s)
            for setting in settings:
                for name, ctl in controllers(*setting).items():
                    metrics = run_metrics(ctl.run(inputs), inputs.setpoint, score_window(args.scored_s),
                                          episode.winch.swash_limit, keep_plot=False)[0]
                    scores.setdefault((name, setting), []).append(metrics["heave_compensation_pct"])
        cells = [" / ".join(f"{np.mean(scores[(n, s)]):.2f}" for s in settings) for n in names]
        print(f"| {label} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
