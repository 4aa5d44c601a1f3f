"""The README's tables of the realistic MRU: ``python -m eval.sensor_table [--bound]``.

The realistic preset's heave error (rms over the scored window 60-1060 s, control instants every
10 ms) on evaluation seeds 0-4 (``--seeds``), in the paper's seas, a 16 s swell and a
short-crested sea, against the specification it cites (:mod:`ahc_env.sensors.accuracy`).

``--bound``: in each suite scenario with a non-ideal MRU, the heave compensation of a payload
that follows the measured heave exactly (:func:`ahc_env.sensors.accuracy.follower_bound_pct`),
as the unit shows it, through the compensation of its heave filter, and with the compensation's
in-band gain as well, at the causal controllers' 20 Hz, mean over evaluation seeds 0-9 (``--seeds``).

``--history``: the same bound with the compensated heave replaced by its causal linear estimate
from the last 5 s or 10 s of samples (``--history-s``; the env's ``mru_history_s``, fitted on
draws of every sea from a seed space of its own, :mod:`ahc_env.envs.history`): how far the
samples' history lets a causal policy go past the follower's bound.
"""

from __future__ import annotations

import argparse

import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode
from ahc_env.metrics import SCORE_WINDOW_S
from ahc_env.sensors.accuracy import follower_bound_pct, heave_error, heave_spec_m
from ahc_env.sensors.compensation import DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S
from eval.scenarios import SCENARIOS, eval_seed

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


def follower_bounds(scenario: str, seeds: int, **compensation: float) -> np.ndarray:
    """:func:`follower_bound_pct` of ``scenario`` on evaluation seeds ``0..seeds-1``, the MRU's
    output compensated as ``compensation`` says (``mru_band_rad_s``, ``mru_gain_window_s``, and
    ``mru_history_s`` for the estimate from the samples' history; none: as the unit shows it), %."""
    sc = SCENARIOS[scenario]
    config = sc.config(**compensation)
    return np.array([follower_bound_pct(sc.episode(s, config=config), config.control_dt, sc.window())
                     for s in range(seeds)])


def print_bounds(seeds: int) -> None:
    settings = ({}, {"mru_band_rad_s": DEFAULT_BAND_RAD_S},
                {"mru_band_rad_s": DEFAULT_BAND_RAD_S, "mru_gain_window_s": DEFAULT_GAIN_WINDOW_S})
    print(f"| scenario | as the unit shows it | compensated (band edge {DEFAULT_BAND_RAD_S} rad/s) "
          f"| with the in-band gain ({DEFAULT_GAIN_WINDOW_S:g} s window) |")
    print("|---|---|---|---|")
    for name, sc in SCENARIOS.items():
        if sc.config(scored_s=1.0).mru.is_ideal:
            continue
        cells = []
        for setting in settings:
            b = follower_bounds(name, seeds, **setting)
            cells.append(f"{b.mean():.2f}" if not setting else f"{b.mean():.2f} ({b.min():.2f}-{b.max():.2f})")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def print_history_bounds(seeds: int, histories_s: tuple[float, ...]) -> None:
    compensation = {"mru_band_rad_s": DEFAULT_BAND_RAD_S, "mru_gain_window_s": DEFAULT_GAIN_WINDOW_S}
    print("| scenario | follower of the compensated measurement | "
          + " | ".join(f"follower of the estimate from {h:g} s" for h in histories_s) + " |")
    print("|---" * (2 + len(histories_s)) + "|")
    for name, sc in SCENARIOS.items():
        if sc.config(scored_s=1.0).mru.is_ideal:
            continue
        cells = [follower_bounds(name, seeds, **compensation)]
        cells += [follower_bounds(name, seeds, **compensation, mru_history_s=h) for h in histories_s]
        print(f"| {name} | " + " | ".join(f"{b.mean():.2f} ({b.min():.2f}-{b.max():.2f})" for b in cells) + " |",
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=None, help="evaluation seeds 0..N-1 (5; with --bound 10)")
    parser.add_argument("--mru", default="realistic")
    parser.add_argument("--bound", action="store_true", help="the perfect follower's score per MRU scenario")
    parser.add_argument("--history", action="store_true",
                        help="the follower of the heave estimated from the samples' history, per MRU scenario")
    parser.add_argument("--history-s", default="5,10", help="with --history: history lengths, s, comma-separated")
    args = parser.parse_args()
    if args.seeds is not None and args.seeds < 1:
        parser.error(f"--seeds must be at least 1 (evaluation seeds 0..N-1), got {args.seeds}")
    if args.history:
        try:
            histories = tuple(float(v) for v in args.history_s.split(","))
        except ValueError:
            histories = ()
        if not histories or not all(h > 0 for h in histories):
            parser.error(f"--history-s must be comma-separated lengths > 0 s, got {args.history_s!r}")
        print_history_bounds(args.seeds or 10, histories)
        return
    if args.bound:
        print_bounds(args.seeds or 10)
        return
    args.seeds = args.seeds or 5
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
