"""Benchmark of the MPC baselines: closed-loop speed and QP solve times.

Run: ``python benchmarks/bench_mpc.py`` (from the repository root, with ``../shared/reference/``
beside the checkout). For each configuration it runs 1000 s of the authors' moderate record (1 ms
plant, MPC every 50 ms) and prints the real-time factor (simulated s / wall s, best of
``--repeats``; the loop inputs are built once, outside the timing) and the median, 99th percentile
and worst QP solve time per MPC step (all steps of all repeats). ``--score`` also prints the heave
compensation of each configuration on the three records over 60-1060 s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ahc_env.metrics import score
from ahc_env.plant import WinchParams
from ahc_env.sea import SampledSignal
from baselines.base import loop_inputs
from baselines.mpc import CONFIGS, make_mpc

HISTORIES = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "authors_histories.npz"


def _signal(sea: str) -> SampledSignal:
    with np.load(HISTORIES) as data:
        return SampledSignal(data[f"z_winch_{sea}"], 0.1)


def bench(repeats: int) -> None:
    inputs = loop_inputs(_signal("moderate"), WinchParams(), 1e-3, 1000.0)
    print("1000 s of the authors' moderate record, 1 ms plant, MPC every 50 ms")
    print(f"{'config':12s} {'Np':>3s} {'Nc':>3s} {'RTF':>9s} {'wall s':>7s} "
          f"{'median us':>10s} {'p99 us':>8s} {'worst us':>9s} {'max iters':>9s}")
    for name in CONFIGS:
        ctrl = make_mpc(name)
        ctrl.run(inputs)  # compile / load the numba cache, build the QP
        walls, solves, iters = [], [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            hist = ctrl.run(inputs)
            walls.append(time.perf_counter() - t0)
            solves.append(hist.extra["solve_time_s"])
            iters.append(hist.extra["qp_iterations"].max())
        st = np.concatenate(solves) * 1e6
        wall = min(walls)
        print(f"{name:12s} {ctrl.config.Np:3d} {ctrl.config.Nc:3d} {1000.0 / wall:9.0f} {wall:7.3f} "
              f"{np.median(st):10.2f} {np.percentile(st, 99):8.2f} {st.max():9.1f} {max(iters):9d}")


def scores() -> None:
    print("\nheave compensation, authors' records, 60-1060 s (%)")
    print(f"{'config':12s} {'slight':>8s} {'moderate':>9s} {'rough':>8s}")
    rows = {name: [] for name in CONFIGS}
    for sea in ("slight", "moderate", "rough"):
        inputs = loop_inputs(_signal(sea), WinchParams(), 1e-3, 1060.0)
        for name in CONFIGS:
            h = make_mpc(name).run(inputs)
            rows[name].append(score(h.t_s, h.z_winch, h.rope, h.command, h.swash).heave_compensation_pct)
    for name, vals in rows.items():
        print(f"{name:12s} {vals[0]:8.3f} {vals[1]:9.3f} {vals[2]:8.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--score", action="store_true", help="also score the three records")
    args = parser.parse_args()
    bench(args.repeats)
    if args.score:
        scores()


if __name__ == "__main__":
    main()
