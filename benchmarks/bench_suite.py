"""Benchmark of the leaderboard suite: where the main job's time goes.

Usage::

    PYTHONPATH=. python benchmarks/bench_suite.py [--policies pd,oracle,ppo] [--scenarios ...]
        [--duration 1000] [--figures DIR]

Prints the time to prepare the scenarios' signals, each policy's total and per-run time over
the suite, the figures' time, and the total; the issue's goal is the whole default suite (every
baseline, the oracle and the shipped agents, 15 scenarios, 1000 s) in under 2 minutes on a
2-core machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--policies", help="comma-separated specs (default: the main job's)")
    parser.add_argument("--scenarios", help="comma-separated names (default: all)")
    parser.add_argument("--duration", type=float, help="scored seconds (default: ahc_env.metrics.SCORED_S)")
    parser.add_argument("--figures", help="also time the figures, written into this folder")
    parser.add_argument("--jobs", type=int, default=2, help="processes (2: the oracle in a worker)")
    args = parser.parse_args()

    t0 = time.perf_counter()
    # Imported here on purpose: the benchmark reports their import time.
    from ahc_env.metrics import SCORED_S
    from eval.db import open_db
    from eval.policies import default_policy_specs
    from eval.suite import SUITE, run_suite

    import_s = time.perf_counter() - t0
    specs = args.policies.split(",") if args.policies else default_policy_specs()
    names = args.scenarios.split(",") if args.scenarios else list(SUITE)
    stamps: list[tuple[str, float]] = []

    def progress(text: str, advance: int) -> None:
        if advance:
            stamps.append((text.split(" / ")[0], time.perf_counter()))

    with tempfile.TemporaryDirectory() as tmp, open_db(f"{tmp}/bench.db") as db:
        t1 = time.perf_counter()
        suite = run_suite(specs, names, 0, args.duration or SCORED_S, db=db, progress=progress, jobs=args.jobs)
        suite_s = time.perf_counter() - t1
    per: dict[str, float] = defaultdict(float)
    last = t1 + suite.prepare_s
    for label, stamp in stamps:
        if label == "signals":
            continue
        per[label] += stamp - last
        last = stamp
    fig_s = None
    if args.figures:
        from eval.plots import write_figures

        t2 = time.perf_counter()
        write_figures(suite, args.figures)
        fig_s = time.perf_counter() - t2
    print(f"imports {import_s:.1f} s; signals for {len(names)} scenarios {suite.prepare_s:.1f} s")
    for p in suite.policies:
        print(f"  {p.name:<14} {p.knowledge:<8} {per[p.name]:6.1f} s  ({per[p.name] / len(names):.2f} s per scenario)")
    print(f"suite {suite_s:.1f} s for {len(suite.records)} runs" + (f"; figures {fig_s:.1f} s" if fig_s else ""))
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
