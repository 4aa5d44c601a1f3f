"""Benchmark: the study's full record (10000 s at 0.1 s, 100001 jittered components) plus the
three DOF responses and net heave, against a chunked numpy direct sum of eq. 4 on this machine.

Run: ``python benchmarks/bench_waves.py``. The direct sum is timed on a slice of the samples and
scaled to the whole record (it would take minutes otherwise).
"""

from __future__ import annotations

import time

import numpy as np

from ahc_env.sea import SEA_STATES, draw_components, synthesize_elevation
from ahc_env.vessel import kcs_rao, vessel_motion


def main(repeats: int = 5, direct_samples: int = 2000) -> None:
    sea, rao = SEA_STATES["moderate"], kcs_rao()
    comps = draw_components(sea, 10000.0, np.random.default_rng(0), 100001)
    fast = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        eta = synthesize_elevation(comps, 0.1)
        vessel_motion(eta, 0.1, rao, 135.0)
        fast.append(time.perf_counter() - t0)
    t = np.arange(direct_samples) * 0.1
    t0 = time.perf_counter()
    comps.direct_sum(t, chunk=256)
    direct = (time.perf_counter() - t0) * eta.size / direct_samples
    best = min(fast)
    print(f"record + responses (exact FFT-Taylor): {best:.3f} s (best of {repeats})")
    print(f"chunked numpy direct sum, extrapolated from {direct_samples} samples: {direct:.1f} s")
    print(f"speed-up: {direct / best:.0f}x")


if __name__ == "__main__":
    main()
