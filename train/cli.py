"""``ahc-train``: train a PPO or SAC agent on AHC-v0 and save it in the leaderboard's format.

Examples::

    ahc-train --algo sac                       # shipped hyperparams/sac.yml, its n_timesteps
    ahc-train --algo ppo --timesteps 20000 --seed 1 --out runs/ppo
    ahc-train --algo sac --resume runs/sac/sac.zip --timesteps 400000
    ahc-train --algo sac --config my.yml --tensorboard runs/tb --progress-bar
"""

from __future__ import annotations

import argparse
import sys

from ahc_env.agent_card import ALGOS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ahc-train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", required=True, help=f"algorithm: {', '.join(ALGOS)} (ppo and sac have shipped configs)")
    p.add_argument("--config", default=None, help="zoo-format YAML keyed by env id (default: train/hyperparams/ALGO.yml)")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the config's n_timesteps)")
    p.add_argument("--seed", type=int, default=0, help="seed of the model, the training envs and torch (0)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the config's n_envs)")
    p.add_argument("--out", default="runs", help="output folder (runs)")
    p.add_argument("--name", default=None, help="agent name (default: the algorithm)")
    p.add_argument("--resume", default=None, metavar="CHECKPOINT", help="continue training a saved zip (its card's stats too)")
    p.add_argument("--tensorboard", default=None, metavar="DIR", help="write TensorBoard logs to DIR")
    p.add_argument("--progress-bar", action="store_true", help="show SB3's progress bar (needs tqdm and rich)")
    p.add_argument("--eval-freq", type=int, default=None, help="validation every N env steps (default: timesteps/20)")
    p.add_argument("--eval-seeds", type=int, default=2, help="validation episodes per sea (2)")
    p.add_argument("--eval-scored-s", type=float, default=100.0, help="scored seconds per validation episode (100)")
    p.add_argument("--plot", action="store_true", help="write NAME_curve.png from the learning curve at the end")
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from train.train import command_line, plot_curve, train

    try:
        path = train(args.algo, config=args.config, timesteps=args.timesteps, seed=args.seed, n_envs=args.n_envs,
                     out=args.out, name=args.name, resume=args.resume, tensorboard=args.tensorboard,
                     progress_bar=args.progress_bar, eval_freq=args.eval_freq, eval_seeds=args.eval_seeds,
                     eval_scored_s=args.eval_scored_s, verbose=0 if args.quiet else 1,
                     command=command_line() if argv is None else "ahc-train " + " ".join(argv))
    except ValueError as exc:
        print(f"ahc-train: error: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        curve = path.with_name(f"{path.stem}_curve.csv")
        plot_curve(curve, path.with_name(f"{path.stem}_curve.png"), f"{args.algo.upper()} on AHC-v0")
    return 0


if __name__ == "__main__":
    sys.exit(main())
