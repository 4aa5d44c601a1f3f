"""Benchmark a shipped agent's step: the project's loader against plain SB3, in the same run.

``ahc_env.agent_card`` answers a Box action on one observation (or a batch) as SB3's
``BasePolicy.predict`` does, action for action, without switching the policy to evaluation mode
on every call; this measures what that saves per control step, one observation at a time (how
the leaderboard's runner and ``ahc-train``'s validation step an agent), and checks the actions
are the same.

Run: ``python benchmarks/bench_agent.py [--calls 3000] [--agents ppo sac]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def per_call_us(predict, observations: np.ndarray) -> float:
    """Mean wall time of ``predict(observation)`` over ``observations``, microseconds."""
    t0 = time.perf_counter()
    for observation in observations:
        predict(observation)
    return (time.perf_counter() - t0) / len(observations) * 1e6


def main(argv: list[str] | None = None) -> int:
    import torch

    from ahc_env.agent_card import agents_dir, load_agent

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=3000)
    parser.add_argument("--agents", nargs="+", default=None, help="shipped agents (default: every one)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    names = args.agents or sorted(p.stem for p in agents_dir().glob("*.zip"))
    print(f"{'agent':8s} {'plain SB3 (us)':>15s} {'project (us)':>13s} {'ratio':>6s}  same actions")
    for name in names:
        agent = load_agent(name)
        size = agent.model.observation_space.shape[0]
        observations = np.random.default_rng(0).normal(0.0, 0.1, (args.calls, size)).astype(np.float32)
        plain = lambda o: agent.model.predict(agent.normalize(o), deterministic=True)  # noqa: E731
        ours = agent.predict
        per_call_us(plain, observations[:100]), per_call_us(ours, observations[:100])  # warm-up
        t_plain, t_ours = per_call_us(plain, observations), per_call_us(ours, observations)
        same = all(np.array_equal(plain(o)[0], ours(o)[0]) for o in observations[:200])
        print(f"{name:8s} {t_plain:15.0f} {t_ours:13.0f} {t_plain / t_ours:6.2f}  {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
