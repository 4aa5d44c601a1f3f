"""Benchmark AHC-v0 steps/s.

1. A single env through ``gym.make`` against ``CartPole-v1`` in the same run (goal: ratio >= 1),
   with the ideal motion sensor and with ``mru="realistic"`` (goal: ratio >= 1 too).
2. The native batched env against gymnasium's ``SyncVectorEnv`` of single envs at 1024 envs
   (goal: >= 100x).

Run: ``python benchmarks/bench_env.py [--num-envs 1024]``.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import ahc_env  # noqa: F401


def single_steps_per_s(env_id: str, n_steps: int, **kwargs) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    action = env.action_space.sample() * 0 if env_id != "CartPole-v1" else 0
    if isinstance(action, np.ndarray):
        action = action.astype(env.action_space.dtype)
    for _ in range(200):  # warm-up (numba compilation is cached, caches are loaded here)
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def vector_steps_per_s(venv: gym.vector.VectorEnv, n_steps: int) -> float:
    venv.reset(seed=0)
    actions = np.zeros(venv.action_space.shape, dtype=np.float32)
    venv.step(actions)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        venv.step(actions)
    return n_steps * venv.num_envs / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    # Episodes long enough that resets stay out of the timed loop's way, as in training.
    kwargs = {"episode_s": 1000.0}
    # Alternate the two in rounds and keep each one's best: other jobs on the machine then
    # slow both alike instead of skewing the ratio.
    ahc = cart = mru = 0.0
    for _ in range(args.rounds):
        ahc = max(ahc, single_steps_per_s("AHC-v0", args.steps, **kwargs))
        mru = max(mru, single_steps_per_s("AHC-v0", args.steps, mru="realistic", **kwargs))
        cart = max(cart, single_steps_per_s("CartPole-v1", args.steps))
    print(f"single env: AHC-v0 {ahc:,.0f} steps/s ({1e6 / ahc:.1f} us), CartPole-v1 {cart:,.0f} steps/s "
          f"({1e6 / cart:.1f} us); ratio {ahc / cart:.2f}")
    print(f"single env, mru='realistic' (plant at 0.01 s): AHC-v0 {mru:,.0f} steps/s ({1e6 / mru:.1f} us); "
          f"ratio to CartPole-v1 {mru / cart:.2f}")

    n = args.num_envs
    vec_kwargs = {"episode_s": 100.0, "record_s": 200.0}
    native = gym.make_vec("AHC-v0", num_envs=n, vectorization_mode="vector_entry_point", **vec_kwargs)
    sync = gym.make_vec("AHC-v0", num_envs=n, vectorization_mode="sync", **vec_kwargs)
    native_rate = sync_rate = 0.0
    for _ in range(args.rounds):  # a single 200-step pass lasts about 50 ms: too short to time once
        native_rate = max(native_rate, vector_steps_per_s(native, 200))
        sync_rate = max(sync_rate, vector_steps_per_s(sync, 10))
    print(f"{n} envs: native {native_rate:,.0f} env-steps/s, SyncVectorEnv {sync_rate:,.0f} env-steps/s; "
          f"ratio {native_rate / sync_rate:.0f}x")


if __name__ == "__main__":
    main()
