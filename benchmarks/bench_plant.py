"""Timing of the winch plant: the numba kernel in a closed loop and the batched numpy step.

Run from the repository root: ``python -m benchmarks.bench_plant``. Prints timings only (no
pass/fail on time); the target for controllers is 1e6 kernel steps (1000 s at 1 kHz) in well
under 0.1 s.
"""

from __future__ import annotations

import time

import numba
import numpy as np

from ahc_env.plant import WinchParams, discretize, step, step_inplace_nb


@numba.njit(cache=True)
def _closed_loop(n_steps, dt, coef, limit):
    # A PD-like loop on zw tracking a sine whose command saturates now and then, so the
    # end-stop branches run as they would in a real episode.
    x = np.zeros(4)
    acc = 0.0
    for i in range(n_steps):
        ref = 2.0 * np.sin(0.6 * i * dt)
        u = 5.86 * (ref - x[3]) - 2.0 * x[2]
        step_inplace_nb(x, u, 0.0, coef)
        acc += abs(x[0]) >= limit
    return x, acc / n_steps


def _best_of(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    dt = 1e-3
    disc = discretize(WinchParams(), dt)
    args = disc.kernel_args()

    t0 = time.perf_counter()
    _closed_loop(10, dt, *args, 1.0)
    print(f"compile / cache load: {time.perf_counter() - t0:.2f} s")

    n = 1_000_000
    t = _best_of(lambda: _closed_loop(n, dt, *args, 1.0), 5)
    _, at_stop = _closed_loop(n, dt, *args, 1.0)
    print(
        f"numba kernel, closed loop, {n:.0e} steps (1000 s at 1 kHz): {t * 1e3:.1f} ms "
        f"= {t / n * 1e9:.0f} ns/step, {n * dt / t:.0f}x real time "
        f"(swash on a stop {100 * at_stop:.1f}% of steps)"
    )

    rng = np.random.default_rng(0)
    for batch in (1, 1024):
        x = np.column_stack(
            [rng.uniform(-1, 1, batch), rng.normal(0, 2e7, batch), rng.normal(0, 0.5, batch),
             np.zeros(batch)]
        )
        u = rng.uniform(-3, 3, batch)
        if batch == 1:
            x, u = x[0], float(u[0])
        step(disc, x, u)
        reps = 2000
        t = _best_of(lambda: [step(disc, x, u) for _ in range(reps)], 3) / reps
        print(f"numpy step, N = {batch}: {t * 1e6:.1f} us/call = {t / batch * 1e9:.0f} ns/row")


if __name__ == "__main__":
    main()
