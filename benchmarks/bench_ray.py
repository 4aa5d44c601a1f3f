"""Benchmark: the suite over seeds through Ray on 2 CPUs against one local worker, in one run.

Usage::

    PYTHONPATH=. python benchmarks/bench_ray.py [--seeds 0-9] [--policies pd,mpc]
        [--scenarios slight,moderate,rough] [--duration 1000] [--num-cpus 2]

Runs every ``(policy, scenario, seed)`` twice: with the local executor in one process
(``--jobs 1``), then as Ray tasks on a local Ray instance with ``--num-cpus`` CPUs (started
and its workers warmed up before the clock starts: a cluster is long-lived). Checks that both
give the same rows (bar the timings) and prints

- rows per second of each and their ratio (the issue's target: >= 1.7x on 2 cores);
- Ray's overhead per task, two ways: the round trip of an empty task (submitted one at a time),
  and ``(ray_wall x cpus - local_wall) / tasks``: the local executor does the same work (one
  signal preparation per scenario and seed, one run per policy on it) without any overhead, so
  the CPU time Ray spends beyond it, per task (a preparation or a run), is Ray's cost, idle
  workers at the tail and other jobs' load included.
"""

from __future__ import annotations

import argparse
import tempfile
import time

def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--policies", default="pd,mpc")
    parser.add_argument("--scenarios", default="slight,moderate,rough")
    parser.add_argument("--duration", type=float, default=1000.0, help="scored seconds (1000)")
    parser.add_argument("--num-cpus", type=int, default=2)
    args = parser.parse_args()

    from eval.db import open_db
    from eval.executors import compute_run, noop, run_key, run_suite_seeds
    from eval.ray_support import ray_init
    from eval.stats import parse_seeds

    seeds, specs, names = parse_seeds(args.seeds), args.policies.split(","), args.scenarios.split(",")
    n = len(seeds) * len(specs) * len(names)
    drop = {"sim_wall_s", "suite_id", "created_utc", "id"}

    compute_run(specs[0], names[0], seeds[0], 5.0, {}, False)  # compile caches and imports, untimed
    with tempfile.TemporaryDirectory() as tmp:
        with open_db(f"{tmp}/local.db") as db:
            t0 = time.perf_counter()
            run_suite_seeds(specs, names, seeds, args.duration, db=db, keep_plot=False, jobs=1)
            local_s = time.perf_counter() - t0
            local_rows = db.rows()

        t0 = time.perf_counter()
        ray = ray_init(None, args.num_cpus)
        start_s = time.perf_counter() - t0
        warm = ray.remote(num_cpus=1)(compute_run)  # every worker imports the project and compiles once
        ray.get([warm.remote(specs[0], names[0], seeds[0], 5.0, {}, False) for _ in range(2 * args.num_cpus)])
        empty = ray.remote(num_cpus=1)(noop)
        ray.get([empty.remote() for _ in range(20)])
        t0 = time.perf_counter()
        for _ in range(100):
            ray.get(empty.remote())
        round_trip_ms = (time.perf_counter() - t0) / 100 * 1e3

        with open_db(f"{tmp}/ray.db") as db:
            t0 = time.perf_counter()
            run_suite_seeds(specs, names, seeds, args.duration, db=db, keep_plot=False, executor="ray")
            ray_s = time.perf_counter() - t0
            ray_rows = db.rows()

        ray.shutdown()
    tasks = n + len(seeds) * len(names)  # a run task per row, a preparation task per (scenario, seed)
    overhead_ms = (ray_s * args.num_cpus - local_s) / tasks * 1e3

    def ident(rows):
        return sorted(({k: v for k, v in r.items() if k not in drop} for r in rows), key=run_key)

    same = ident(local_rows) == ident(ray_rows)
    print(f"{n} runs ({len(specs)} policies x {len(names)} scenarios x {len(seeds)} seeds, {args.duration:g} s scored)")
    print(f"local, one worker : {local_s:7.2f} s  {n / local_s:6.2f} rows/s")
    print(f"ray, {args.num_cpus} CPUs       : {ray_s:7.2f} s  {n / ray_s:6.2f} rows/s  (Ray start {start_s:.1f} s, "
          "not counted)")
    print(f"ratio             : {local_s / ray_s:.2f}x the local rows/s (target >= 1.7x on 2 cores)")
    print(f"overhead per task : {round_trip_ms:.1f} ms empty-task round trip; "
          f"{overhead_ms:.1f} ms from (ray wall x cpus - local wall) / {tasks} tasks (target <= 50 ms)")
    print(f"rows identical    : {same}")


if __name__ == "__main__":
    main()
