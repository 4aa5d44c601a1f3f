"""Benchmark: real-time factor of every baseline on a 1060 s record (1 ms plant), and MPC's
solve time per step.

Real-time factor = simulated seconds / wall seconds of the closed loop alone (``sim_wall_s``),
measured after a warm-up run that loads the compiled loops. Goals (issue #4): >= 10000x for
PD/LQI/SMC at 1 kHz; MPC median solve <= 50 us.

Run: ``python benchmarks/bench_baselines.py [--sea moderate] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import baselines
from eval.scenarios import get_scenario
from baselines.base import episode_loop_inputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sea", default="moderate")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = get_scenario(args.sea)
    config = scenario.config(1000.0)
    inputs = episode_loop_inputs(scenario.episode(0), config.sim_dt, config.episode_s)
    simulated = inputs.t_s[-1]
    print(f"{args.sea}, {simulated:g} s simulated at a {inputs.dt_s * 1e3:g} ms plant step")
    print(f"{'controller':<11} {'wall s':>8} {'real-time x':>12}  notes")
    for name in baselines.NAMES:
        controller = baselines.make(name)
        controller.run(inputs)  # warm-up: compiled code loaded, caches filled
        walls = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            history = controller.run(inputs)
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        note = ""
        solve = history.extra.get("solve_time_s")
        if solve is not None and np.size(solve) > 1:
            note = f"solve median {np.median(solve) * 1e6:.2f} us, worst {np.max(solve) * 1e6:.1f} us"
        elif "solve_time_s" in history.extra:
            note = f"one QP over the record: {float(np.ravel(solve)[0]):.2f} s"
        print(f"{name:<11} {wall:8.3f} {simulated / wall:12,.0f}  {note}")


if __name__ == "__main__":
    main()
