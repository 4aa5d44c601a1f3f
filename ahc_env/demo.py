"""``ahc-demo``: the net heave at the winch of the shipped KCS in the study's three sea states."""

from __future__ import annotations

import argparse

import numpy as np

from ahc_env.sea.spectra import SEA_STATES
from ahc_env.vessel import expected_net_heave_rms, kcs_rao, simulate_vessel_motion


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ahc-demo", description=__doc__)
    parser.add_argument("--heading", type=float, default=135.0, help="wave heading, deg (180 = head seas)")
    parser.add_argument("--duration", type=float, default=1000.0, help="record length, s")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rao = kcs_rao()
    print(f"KCS net heave at the winch, heading {args.heading:g} deg, {args.duration:g} s record")
    print(f"{'sea state':<10} {'Hs m':>5} {'Tp s':>5} {'rms m':>8} {'expected m':>11}")
    for i, (name, sea) in enumerate(SEA_STATES.items()):
        rng = np.random.default_rng([args.seed, i])
        motion = simulate_vessel_motion(sea, args.heading, args.duration, rng, rao)
        rms = float(np.sqrt(np.mean(motion.net_heave.samples**2)))
        expected = expected_net_heave_rms(rao, sea, args.heading)
        print(f"{name:<10} {sea.hs_m:5.1f} {sea.tp_s:5.1f} {rms:8.4f} {expected:11.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
