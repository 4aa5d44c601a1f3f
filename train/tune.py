"""``ahc-tune``: hyperparameter search for ``ahc-train`` with Ray Tune (Optuna search, ASHA stopping).

A search is described by one YAML file::

    algo: ppo                          # required: ppo, sac, ...
    base: train/hyperparams/ppo.yml    # zoo-format file whose AHC-v0 entry the trials start from
                                       # (default: the shipped hyperparameters of ``algo``)
    timesteps: 200000                  # env steps per trial (default: the base entry's n_timesteps)
    samples: 8                         # trials
    eval_rounds: 10                    # validations per trial: ASHA's rungs
    eval_seeds: 2                      # validation episodes per sea
    eval_scored_s: 100                 # scored seconds per validation episode
    seed: 0                            # seed of every trial's training (the search has its own)
    asha: {grace_period: 2, reduction_factor: 2}
    search:                            # hyperparameters of the entry and their ranges
      learning_rate: {loguniform: [1.0e-5, 1.0e-3]}
      gamma: {uniform: [0.95, 0.999]}
      n_steps: {choice: [128, 256, 512]}
      n_epochs: {randint: [5, 20]}     # inclusive

Each trial is one :func:`train.train.train` run (one CPU); its validation score (the mean heave
compensation over the validation seas, on validation seeds disjoint from the leaderboard's
evaluation seeds) is reported to Tune after every validation, and ASHA stops the trials that
trail. The best configuration is written as ``OUT/best.yml``: a zoo-format file keyed by env id
that ``ahc-train --config OUT/best.yml`` and ``python -m rl_zoo3.train -conf OUT/best.yml`` read.

Bad input (unknown keys, a distribution other than the four above, a range the algorithm
refuses, an unreachable ``--ray-address``) is refused in one line with exit 2 before any trial
starts, and nothing is written.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import yaml

from train.config import AHC_TRAIN_SECTION, ENV_ID, HYPERPARAMS_DIR, load_hyperparams, parse_entry, read_yaml
from eval.ray_support import ray_init, require_ray

#: Keys of a search file.
SEARCH_FILE_KEYS = ("algo", "base", "timesteps", "samples", "eval_rounds", "eval_seeds", "eval_scored_s", "seed",
                    "asha", "search")
#: Distributions a hyperparameter range may take.
DISTRIBUTIONS = ("uniform", "loguniform", "choice", "randint")
ASHA_KEYS = ("grace_period", "reduction_factor")
#: The metric the trials report and the search maximises.
METRIC = "validation_mean_pct"


def _positive_int(spec: dict[str, Any], key: str, default: int, source: str) -> int:
    value = spec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value) or value < 1:
        raise ValueError(f"{source}: {key} must be a positive integer, got {value!r}")
    return int(value)


def _check_range(name: str, dist: Any, source: str) -> tuple[str, list[Any]]:
    if not isinstance(dist, dict) or len(dist) != 1:
        raise ValueError(f"{source}: search.{name} must be one of {{{', '.join(DISTRIBUTIONS)}: ...}}, got {dist!r}")
    kind, args = next(iter(dist.items()))
    if kind not in DISTRIBUTIONS:
        raise ValueError(f"{source}: search.{name} has unknown distribution {kind!r}; allowed: {', '.join(DISTRIBUTIONS)}")
    if not isinstance(args, list) or not args:
        raise ValueError(f"{source}: search.{name}.{kind} must be a list, got {args!r}")
    if kind != "choice":
        ok = len(args) == 2 and all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
                                    for a in args) and args[0] < args[1]
        if not ok or (kind == "loguniform" and args[0] <= 0) or (kind == "randint" and any(a != int(a) for a in args)):
            raise ValueError(f"{source}: search.{name}.{kind} must be [low, high] with low < high"
                             f"{' > 0' if kind == 'loguniform' else ''}{', integers' if kind == 'randint' else ''}, "
                             f"got {args!r}")
    return kind, list(args)


def extreme_points(ranges: dict[str, tuple[str, list[Any]]]) -> list[dict[str, Any]]:
    """Two corners of the space (every range at its low end, then its high end) to check up front."""
    low = {k: (a[0] if kind != "randint" else int(a[0])) for k, (kind, a) in ranges.items()}
    high = {k: (a[-1] if kind != "randint" else int(a[-1])) for k, (kind, a) in ranges.items()}
    return [low, high]


def load_search(path: str | Path) -> dict[str, Any]:
    """Parse and validate a search file (ValueError naming the key for anything wrong)."""
    source = str(path)
    spec = read_yaml(path)
    unknown = sorted(set(spec) - set(SEARCH_FILE_KEYS))
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown}; allowed: {', '.join(SEARCH_FILE_KEYS)}")
    if "algo" not in spec:
        raise ValueError(f"{source}: algo is required (e.g. algo: ppo)")
    algo = str(spec["algo"]).lower()
    base_path = spec.get("base") or HYPERPARAMS_DIR / f"{algo}.yml"
    base = load_hyperparams(algo, base_path)
    search = spec.get("search")
    if not isinstance(search, dict) or not search:
        raise ValueError(f"{source}: search must map hyperparameters to ranges, got {search!r}")
    ranges = {str(k): _check_range(str(k), v, source) for k, v in search.items()}
    for corner in extreme_points(ranges):  # the algorithm refuses a key or a value: say so now
        parse_entry(algo, {**base.raw, **corner}, f"{source} (search ranges)")
    asha = spec.get("asha") or {}
    if not isinstance(asha, dict) or set(asha) - set(ASHA_KEYS):
        raise ValueError(f"{source}: asha takes {', '.join(ASHA_KEYS)}, got {asha!r}")
    out = {
        "algo": algo, "base": str(base_path), "base_entry": dict(base.raw), "ranges": ranges,
        "ahc": {k: v for k, v in base.ahc.items() if v is not None},
        "timesteps": _positive_int(spec, "timesteps", base.n_timesteps, source),
        "samples": _positive_int(spec, "samples", 8, source),
        "eval_rounds": _positive_int(spec, "eval_rounds", 10, source),
        "eval_seeds": _positive_int(spec, "eval_seeds", 2, source),
        "seed": int(spec.get("seed", 0)) if isinstance(spec.get("seed", 0), int) else None,
        "grace_period": _positive_int(asha, "grace_period", 2, source + " asha"),
        "reduction_factor": _positive_int(asha, "reduction_factor", 2, source + " asha"),
    }
    if out["seed"] is None or out["seed"] < 0:
        raise ValueError(f"{source}: seed must be a non-negative integer, got {spec.get('seed')!r}")
    scored = spec.get("eval_scored_s", 100.0)
    if isinstance(scored, bool) or not isinstance(scored, (int, float)) or not math.isfinite(scored) or scored <= 0:
        raise ValueError(f"{source}: eval_scored_s must be a positive number of seconds, got {scored!r}")
    out["eval_scored_s"] = float(scored)
    if out["reduction_factor"] < 2:
        raise ValueError(f"{source}: asha.reduction_factor must be >= 2, got {out['reduction_factor']}")
    return out


def _tune_space(ranges: dict[str, tuple[str, list[Any]]]) -> dict[str, Any]:
    from ray import tune  # lazy: Ray is an optional extra

    make = {"uniform": lambda a: tune.uniform(a[0], a[1]), "loguniform": lambda a: tune.loguniform(a[0], a[1]),
            "choice": tune.choice, "randint": lambda a: tune.randint(int(a[0]), int(a[1]) + 1)}
    return {k: make[kind](args) for k, (kind, args) in ranges.items()}


def _plain(value: Any) -> Any:
    """numpy scalars from the search as plain Python numbers (for YAML)."""
    if hasattr(value, "item"):
        return value.item()
    return value


def write_best(path: Path, search: dict[str, Any], best: dict[str, Any], score: float) -> Path:
    """Write the best configuration as a zoo-format YAML keyed by env id (atomically)."""
    entry = {**search["base_entry"], **{k: _plain(v) for k, v in best.items()}, "n_timesteps": search["timesteps"]}
    text = (f"# ahc-tune: best of {search['samples']} trials, validation mean {score:.3f} %\n"
            f"# base: {search['base']}; searched: {', '.join(search['ranges'])}\n"
            f"# ahc-train --algo {search['algo']} --config {path}\n"
            + yaml.safe_dump({ENV_ID: entry, **({AHC_TRAIN_SECTION: search["ahc"]} if search.get("ahc") else {})},
                             sort_keys=False))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".yml.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def run_search(search: dict[str, Any], out: str | Path, ray_address: str | None = None,
               num_cpus: int | None = None, verbose: int = 0) -> tuple[dict[str, Any], float, Path]:
    """Run the search; return the best hyperparameters, their score and the written YAML."""
    require_ray("ahc-tune")
    # Lazy: Ray (and Optuna) are an optional extra; train.train brings SB3 and torch (about 1.1 s).
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    from train.train import train

    out = Path(out).resolve()
    trials_dir = out / "trials"
    eval_freq = max(search["timesteps"] // search["eval_rounds"], 1)

    def trainable(config: dict[str, Any]) -> None:
        trial = tune.get_context().get_trial_id()

        def report(row: dict[str, Any]) -> None:
            tune.report({METRIC: float(row["mean"]), "timesteps": int(row["timesteps"])})

        train(search["algo"], config=search["base"], timesteps=search["timesteps"], seed=search["seed"],
              out=trials_dir / trial, name="trial", eval_freq=eval_freq, eval_seeds=search["eval_seeds"],
              eval_scored_s=search["eval_scored_s"], overrides=dict(config), verbose=0, on_validation=report,
              command=f"ahc-tune trial {trial}")

    ray_init(ray_address, num_cpus)
    scheduler = ASHAScheduler(max_t=search["eval_rounds"], grace_period=search["grace_period"],
                              reduction_factor=search["reduction_factor"])
    tuner = tune.Tuner(
        tune.with_resources(trainable, {"cpu": 1}),
        param_space=_tune_space(search["ranges"]),
        tune_config=tune.TuneConfig(metric=METRIC, mode="max", num_samples=search["samples"], scheduler=scheduler,
                                    search_alg=OptunaSearch(seed=search["seed"])),
        run_config=tune.RunConfig(storage_path=str(out / "ray"), name="search", verbose=verbose),
    )
    results = tuner.fit()
    best = results.get_best_result(metric=METRIC, mode="max", scope="all")
    score = float(best.metrics_dataframe[METRIC].max()) if best.metrics_dataframe is not None else float(best.metrics[METRIC])
    path = write_best(out / "best.yml", search, best.config, score)
    return dict(best.config), score, path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ahc-tune", description=__doc__.split("\n\n")[0],
                                epilog="The search file's format is in train/tune.py and the README.")
    p.add_argument("search", help="search file (YAML): algo, base, timesteps, samples, asha, search ranges")
    p.add_argument("--out", default="runs/tune", help="output folder: best.yml, trials/, ray/ (runs/tune)")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster: auto or ray://host:port (default: a local Ray instance)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.num_cpus is not None and args.num_cpus < 1:
            raise ValueError(f"--num-cpus must be >= 1, got {args.num_cpus}")
        search = load_search(args.search)
        best, score, path = run_search(search, args.out, args.ray_address, args.num_cpus, 0 if args.quiet else 1)
    except ValueError as exc:
        print(f"ahc-tune: error: {exc}", file=sys.stderr)
        return 2
    print(f"best validation mean {score:.3f} % with {best}; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
