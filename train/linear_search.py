"""Direct policy search for a linear residual: Nelder-Mead over the gains of a linear correction on
a causal controller, every candidate scored on the same training draws (common random numbers).

A residual config (``ahc-train`` section ``residual``, e.g. ``train/hyperparams/ppo-residual-mru.yml``)
names the base and the training mix; the search then finds ``w`` in
``action = base + scale * (w . obs[inputs])`` (``inputs``: observation names) that maximises the
mean heave compensation over ``--episodes`` draws of that mix, scored as the leaderboard scores
(:func:`eval.runners.drive`, :func:`eval.metrics.run_metrics`). The draws come from their own seed
space (:data:`SEARCH_ENTROPY`), disjoint from the validation and evaluation seeds. The result is
written as the config's policy (its linear head holding ``w``, the nonlinear part at zero) with
a residual card, so ``ahc-eval`` scores it as any residual agent::

    python -m train.linear_search --config train/hyperparams/ppo-residual-mru.yml \\
        --inputs net_heave,net_heave_velocity,net_heave_acceleration --out runs/linear-mru

It exists to measure what a few gains can do where PPO's gradient finds nothing (README, "Tried").
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from scipy.optimize import minimize

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import observation_names
from ahc_env.envs.episode import draw_episode
from ahc_env.metrics import WARMUP_S, score_window
from baselines.observation_stepper import ResidualPolicy
from eval.metrics import run_metrics
from eval.policies import as_policy
from eval.runners import drive
from train.config import load_hyperparams
from train.policies import actor_head
from train.train import interface_kwargs, make_train_env, new_model, physical_normalizer, provenance, save_agent

#: Entropy of the search's draws (episode ``i``: ``SeedSequence(SEARCH_ENTROPY, spawn_key=(i,))``).
SEARCH_ENTROPY = 0x5EA2C4


class LinearCorrection:
    """``predict``: ``w . obs[columns]`` for a batch of raw observations (the residual's network)."""

    def __init__(self, columns: np.ndarray, weights: np.ndarray) -> None:
        self.columns, self.weights = np.asarray(columns), np.asarray(weights, dtype=np.float64)

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        batch = np.asarray(obs, dtype=np.float64).reshape(-1, np.shape(obs)[-1])
        return (batch[:, self.columns] @ self.weights)[:, None].astype(np.float32), None


def search(config_path: str | Path, inputs: list[str], episodes: int = 8, scored_s: float = 100.0,
           evals: int = 60, step: float = 0.02) -> dict[str, Any]:
    """Run the search; returns the config, the input columns, the gains and the scores."""
    cfg = load_hyperparams("ppo", config_path)
    residual = cfg.ahc["residual"]
    if not residual:
        raise ValueError(f"--config {config_path}: the ahc-train section has no residual to search a correction for")
    if cfg.ahc["obs_scaling"] != "physical" or cfg.ahc["warm_start"] != "zero":
        raise ValueError(f"--config {config_path}: the search writes a linear head on the physical scaling; the "
                         "config needs obs_scaling: physical and warm_start: zero")
    config = AHCConfig.from_kwargs(**{**cfg.env_kwargs, "episode_s": WARMUP_S + scored_s, "rope_travel_m": 1e3})
    names = observation_names(config)
    unknown = [n for n in inputs if n not in names]
    if unknown or not inputs:
        raise ValueError(f"--inputs must name observation components, got {unknown or inputs}; valid: {', '.join(names)}")
    columns = np.array([names.index(n) for n in inputs])
    interface = interface_kwargs(cfg.env_kwargs)
    draws = [draw_episode(config, np.random.SeedSequence(SEARCH_ENTROPY, spawn_key=(i,))) for i in range(episodes)]
    window = score_window(scored_s)

    def score(w: np.ndarray) -> float:
        policy = as_policy(ResidualPolicy(LinearCorrection(columns, w), env_kwargs=interface, name="search", **residual))
        histories, _ = drive(policy, config, draws)
        return float(np.mean([run_metrics(h, ep.setpoint, window, ep.winch.swash_limit, keep_plot=False)[0]
                              ["heave_compensation_pct"] for h, ep in zip(histories, draws)]))

    start = np.zeros(len(inputs))
    base = score(start)
    simplex = np.vstack([start, np.eye(len(inputs)) * step])
    result = minimize(lambda w: -score(w), start, method="Nelder-Mead",
                      options={"initial_simplex": simplex, "maxfev": int(evals), "xatol": 1e-4, "fatol": 1e-3})
    return {"cfg": cfg, "inputs": list(inputs), "columns": columns, "gains": result.x, "score": -float(result.fun),
            "base_score": base, "evals": int(result.nfev), "episodes": int(episodes), "scored_s": float(scored_s)}


def save(found: dict[str, Any], out: str | Path, name: str, command: str) -> Path:
    """Write the found correction as the config's policy, with its residual card."""
    cfg = found["cfg"]
    env = make_train_env(cfg, 1, 0)
    model = new_model(cfg, env, 0)  # search() checked: physical scaling, the zero warm start
    scale = physical_normalizer(cfg.env_kwargs).scale
    with th.no_grad():  # the head reads obs / scale, so the gain on it is w * scale
        head = actor_head(model)
        for c, w in zip(found["columns"], found["gains"]):
            head.weight[0, int(c)] = float(w * scale[int(c)])
    training = {"method": "linear-search (Nelder-Mead, train/linear_search.py)", **provenance(cfg, command),
                "search": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in found.items() if k != "cfg"}}
    path = save_agent(model, env, Path(out) / f"{name}.zip", "ppo", cfg.env_kwargs, training)
    env.close()
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.linear_search", description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", required=True, help="a residual config (ahc-train section residual)")
    parser.add_argument("--inputs", required=True, help="comma-separated observation names the correction reads")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--scored-s", type=float, default=100.0)
    parser.add_argument("--evals", type=int, default=60, help="Nelder-Mead's evaluation budget")
    parser.add_argument("--step", type=float, default=0.02, help="initial simplex step, action units per input unit")
    parser.add_argument("--out", default="runs/linear-search")
    parser.add_argument("--name", default="linear")
    args = parser.parse_args(argv)
    try:
        if args.episodes < 1 or args.evals < 1 or not args.scored_s > 0 or not args.step > 0:
            raise ValueError("--episodes and --evals must be >= 1, --scored-s and --step > 0")
        t0 = time.perf_counter()
        found = search(args.config, [s.strip() for s in args.inputs.split(",") if s.strip()], args.episodes,
                       args.scored_s, args.evals, args.step)
        path = save(found, args.out, args.name, "python -m train.linear_search " + " ".join(sys.argv[1:] if argv is None else argv))
    except ValueError as exc:
        print(f"linear_search: error: {exc}", file=sys.stderr)
        return 2
    print(f"{found['base_score']:.3f} -> {found['score']:.3f} % in {found['evals']} evaluations "
          f"({time.perf_counter() - t0:.0f} s); gains {np.round(found['gains'], 5).tolist()} on {found['inputs']}; "
          f"saved {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
