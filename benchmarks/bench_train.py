"""Benchmark ahc-train on this machine.

1. Training throughput: env steps per second while PPO and SAC train with their hyperparameters
   (the file the shipped agent of that algorithm was trained from, as its card names it, else
   ``train/hyperparams/ALGO.yml``; one torch thread; collection on the native batched env; the
   RL phase only, not a distillation before it), measured over
   ``--steps`` steps after a warm-up (SAC's timed part is past ``learning_starts``, so it
   includes its gradient steps).
2. Wall time to reach 95 % heave compensation on the moderate validation sea, read from each
   shipped agent's learning curve (``train/agents/NAME_curve.csv``, written while it trained).

Run: ``python benchmarks/bench_train.py [--steps 20000] [--algos ppo sac]``.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from ahc_env.agent_card import agents_dir, algo_class, read_card
from train.config import load_hyperparams, policy_argument
from train.train import card_config_path, make_train_env


def shipped_config(algo: str) -> Path | None:
    """The hyperparameter file the shipped agent named ``algo`` was trained from (None: none shipped)."""
    card = read_card(agents_dir() / f"{algo}.zip")
    return card_config_path(card) if card else None


def training_steps_per_s(algo: str, steps: int, seed: int = 0) -> tuple[float, str]:
    """(env steps per second, the config file used)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    cfg = load_hyperparams(algo, shipped_config(algo))
    env = make_train_env(cfg, cfg.n_envs, seed)
    model = algo_class(algo)(policy_argument(cfg.policy), env, seed=seed, device="cpu", verbose=0, **cfg.algo_kwargs)
    warm = int(cfg.algo_kwargs.get("learning_starts", 0)) + 2 * cfg.n_envs * int(cfg.algo_kwargs.get("n_steps", 1))

    class Clock(BaseCallback):
        t0 = n0 = None

        def _on_step(self) -> bool:
            if self.t0 is None and self.num_timesteps >= warm:
                self.t0, self.n0 = time.perf_counter(), self.num_timesteps
            return True

    clock = Clock()
    model.learn(warm + steps, callback=clock)
    rate = (model.num_timesteps - clock.n0) / (time.perf_counter() - clock.t0)
    env.close()
    return rate, cfg.source


def time_to_reach(curve_csv, key: str = "moderate", target: float = 95.0) -> tuple[float, int] | None:
    """(wall s, env steps) of the first validation at or above ``target`` %, or None."""
    with open(curve_csv) as fh:
        for row in csv.DictReader(fh):
            if float(row[key]) >= target:
                return float(row["wall_s"]), int(row["timesteps"])
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--algos", nargs="+", default=["ppo", "sac"])
    args = parser.parse_args()
    for algo in args.algos:
        rate, source = training_steps_per_s(algo, args.steps)
        print(f"{algo}: {rate:,.0f} env steps/s during training ({source}, 1 torch thread)")
    for curve in sorted(agents_dir().glob("*_curve.csv")):
        name = curve.stem.removesuffix("_curve")
        hit = time_to_reach(curve)
        with open(curve) as fh:
            rows = list(csv.DictReader(fh))
        best = max(float(r["moderate"]) for r in rows) if rows else float("nan")
        if hit:
            print(f"{name}: 95% on moderate (validation seeds) after {hit[0]:.0f} s wall, {hit[1]:,} env steps")
        else:
            print(f"{name}: never reached 95% on moderate in its curve (best {best:.2f}%)")
    _ = np  # numpy imported for callers' convenience


if __name__ == "__main__":
    main()
