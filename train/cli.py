"""``ahc-train``: train a PPO or SAC agent on AHC-v0 and save it in the leaderboard's format.

Examples::

    ahc-train --algo sac                       # shipped hyperparams/sac.yml, its n_timesteps
    ahc-train --algo ppo --timesteps 20000 --seed 1 --out runs/ppo
    ahc-train --algo sac --resume runs/sac/sac.zip --timesteps 400000
    ahc-train --algo sac --config my.yml --tensorboard runs/tb --progress-bar
    ahc-train --algo ppo --seeds 0,1,2 --executor ray    # ppo-s0, ppo-s1, ppo-s2 as Ray tasks

Every argument and every value of the config is checked before any env or model is built; a
bad one prints one line naming it and exits 2. The agent is named ``--name`` (default: the
algorithm, so ``runs/ppo/ppo.zip``); ``--out`` may never be the shipped agents' folder
(``train/agents``), so no run overwrites a shipped agent under any name: ship a trained agent
with ``python -m train.ship``, which is the one writer of that folder.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ahc_env.agent_card import ALGOS
from ahc_env.sb3_zip import TRUST_FLAG

#: The shipped agents' folder, which ahc-train never writes (train.ship does).
SHIPPED_DIR = Path(__file__).resolve().parent / "agents"


class _OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (no usage block) and exits 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def check_args(args: argparse.Namespace) -> None:
    """ValueError naming the first bad command-line argument (before any work starts)."""
    if args.algo.lower() not in ALGOS:
        raise ValueError(f"--algo must be one of {', '.join(ALGOS)}, got {args.algo!r}")
    for flag, value, low in (("--timesteps", args.timesteps, 1), ("--n-envs", args.n_envs, 1),
                             ("--eval-freq", args.eval_freq, 1)):
        if value is not None and value < low:
            raise ValueError(f"{flag} must be >= {low}, got {value}")
    if args.eval_seeds < 1:
        raise ValueError(f"--eval-seeds must be >= 1, got {args.eval_seeds}")
    if not 0 <= args.seed < 2**32:
        raise ValueError(f"--seed must be in [0, 2**32), got {args.seed}")
    if not (math.isfinite(args.eval_scored_s) and args.eval_scored_s > 0):
        raise ValueError(f"--eval-scored-s must be a finite number of seconds > 0, got {args.eval_scored_s}")
    if args.resume is not None and not Path(args.resume).is_file():
        raise ValueError(f"--resume {args.resume!r} is not a file")
    if args.config is not None and not Path(args.config).is_file():
        raise ValueError(f"--config {args.config!r} is not a file")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {args.out!r} exists and is not a folder")
    if out.resolve() == SHIPPED_DIR:
        raise ValueError(f"--out {args.out!r} is the shipped agents' folder; train elsewhere and ship with "
                         "`python -m train.ship`")
    name = args.name
    if name is not None and (not name.strip() or name != Path(name).name or name in (".", "..")):
        raise ValueError(f"--name must be a plain file name (no folders), got {name!r}")


def build_parser() -> argparse.ArgumentParser:
    p = _OneLineParser(prog="ahc-train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", required=True, help=f"algorithm: {', '.join(ALGOS)} (ppo, sac and recurrentppo have shipped configs)")
    p.add_argument("--config", default=None, help="zoo-format YAML keyed by env id (default: train/hyperparams/ALGO.yml)")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the config's n_timesteps)")
    p.add_argument("--seed", type=int, default=0, help="seed of the model, the training envs and torch (0)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the config's n_envs)")
    p.add_argument("--out", default="runs", help="output folder (runs)")
    p.add_argument("--name", default=None, help="agent name (default: the algorithm); --out may not be the shipped folder")
    p.add_argument("--resume", default=None, metavar="CHECKPOINT", help="continue training a saved zip (its card's stats too)")
    p.add_argument(TRUST_FLAG, dest="trust_agent", action="store_true",
                   help="let --resume unpickle a checkpoint (runs code stored in it; only for files you trust; "
                        "a shipped agent matching its card needs no flag)")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help="write TensorBoard logs to DIR")
    p.add_argument("--progress-bar", action="store_true", help="show SB3's progress bar (needs tqdm and rich)")
    p.add_argument("--eval-freq", type=int, default=None, help="validation every N env steps (default: the config's ahc-train eval_freq, else timesteps/20)")
    p.add_argument("--eval-seeds", type=int, default=2, help="validation episodes per sea (2)")
    p.add_argument("--eval-scored-s", type=float, default=100.0, help="scored seconds per validation episode (100)")
    p.add_argument("--plot", action="store_true", help="write NAME_curve.png from the learning curve at the end")
    p.add_argument("--seeds", default=None, metavar="LIST",
                   help="train one agent per seed, named NAME-s<seed> (ranges and lists: 0-4 or 0,1,2)")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="with --seeds: local (one after another) or ray (one Ray task per seed)")
    p.add_argument("--ray-address", default=None, help="with --executor ray: auto or ray://HOST:PORT (default: local Ray)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--quiet", action="store_true")
    return p


def check_seed_args(args: argparse.Namespace, argv: list[str] | None) -> list[int] | None:
    """The ``--seeds`` list (None without it); ValueError for options that do not go with it."""
    if args.seeds is None:
        if args.executor != "local" or args.ray_address is not None or args.num_cpus is not None:
            raise ValueError("--executor, --ray-address and --num-cpus go with --seeds")
        return None
    from eval.stats import parse_seeds  # lazy: only --seeds needs it

    seeds = parse_seeds(args.seeds)
    given = sys.argv[1:] if argv is None else argv
    if any(a == "--seed" or a.startswith("--seed=") for a in given):
        raise ValueError("give --seed or --seeds, not both")
    if args.resume is not None:
        raise ValueError("--resume continues one agent; it does not go with --seeds")
    if any(s >= 2**32 for s in seeds):
        raise ValueError("--seeds must be in [0, 2**32)")
    if args.executor != "ray" and (args.ray_address is not None or args.num_cpus is not None):
        raise ValueError("--ray-address and --num-cpus need --executor ray")
    if args.num_cpus is not None and args.num_cpus < 1:
        raise ValueError(f"--num-cpus must be >= 1, got {args.num_cpus}")
    return seeds


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check_args(args)
        seeds = check_seed_args(args, argv)
        from train.config import load_hyperparams  # lazy: ~0.15 s; --help and argument errors stay fast

        load_hyperparams(args.algo, args.config)  # every config value, before any work
        if seeds is not None and args.executor == "ray":
            from eval.ray_support import ray_init  # lazy: the optional extra; an unreachable address fails now

            ray_init(args.ray_address, args.num_cpus)
    except ValueError as exc:
        print(f"ahc-train: error: {exc}", file=sys.stderr)
        return 2
    if seeds is not None:
        from train.seeds import train_seeds  # lazy: it brings Ray's task wrapper only when --seeds is given

        kwargs = dict(algo=args.algo, config=str(Path(args.config).resolve()) if args.config else None,
                      timesteps=args.timesteps, n_envs=args.n_envs, out=args.out, name=args.name,
                      tensorboard=args.tensorboard, progress_bar=args.progress_bar, eval_freq=args.eval_freq,
                      eval_seeds=args.eval_seeds, eval_scored_s=args.eval_scored_s, verbose=0 if args.quiet else 1,
                      command=command_line_of(argv))
        try:
            paths = train_seeds(kwargs, seeds, args.executor, args.ray_address, args.num_cpus)
        except ValueError as exc:
            print(f"ahc-train: error: {exc}", file=sys.stderr)
            return 2
        if not args.quiet:
            print(f"trained {len(paths)} agents: " + ", ".join(str(p) for p in paths))
        return 0
    from train.train import command_line, plot_curve, train  # lazy: torch and SB3 (about 1.1 s)

    try:
        path = train(args.algo, config=args.config, timesteps=args.timesteps, seed=args.seed, n_envs=args.n_envs,
                     out=args.out, name=args.name, resume=args.resume, tensorboard=args.tensorboard,
                     progress_bar=args.progress_bar, eval_freq=args.eval_freq, eval_seeds=args.eval_seeds,
                     eval_scored_s=args.eval_scored_s, verbose=0 if args.quiet else 1,
                     command=command_line() if argv is None else "ahc-train " + " ".join(argv),
                     trust=args.trust_agent)
    except ValueError as exc:
        print(f"ahc-train: error: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        curve = path.with_name(f"{path.stem}_curve.csv")
        plot_curve(curve, path.with_name(f"{path.stem}_curve.png"), f"{args.algo.upper()} on AHC-v0")
    return 0


def command_line_of(argv: list[str] | None) -> str:
    """The command as the card records it."""
    from train.train import command_line  # lazy: torch and SB3 (about 1.1 s)

    return command_line() if argv is None else "ahc-train " + " ".join(argv)


if __name__ == "__main__":
    sys.exit(main())
