"""``ahc-eval``: score policies on the study's scenarios. This module only parses and prints.

Commands::

    ahc-eval run --policy pd --scenario moderate [--seed 0] [--duration 1000] [--format json]
    ahc-eval reproduce [--histories NPZ] [--duration 1000] [--format table|json|markdown]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

import baselines
from eval.harness import run
from eval.reproduce import reproduce
from eval.scenarios import SCENARIOS, get_scenario

FORMATS = ("table", "json", "markdown")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ahc-eval", description="Score heave-compensation policies.")
    sub = parser.add_subparsers(dest="command")

    p_run = sub.add_parser("run", help="score one policy on one scenario")
    p_run.add_argument("--policy", required=True, help=f"one of: {', '.join(baselines.NAMES)}")
    p_run.add_argument("--scenario", required=True, help=f"one of: {', '.join(SCENARIOS)}")
    p_run.add_argument("--seed", type=_seed, default=0, help="evaluation seed (default 0)")
    p_run.add_argument("--duration", type=_positive, default=1000.0, help="scored seconds after the 60 s start-up")
    p_run.add_argument("--hs", type=_positive, help="override the significant wave height, m")
    p_run.add_argument("--tp", type=_positive, help="override the peak period, s")
    p_run.add_argument("--heading", type=float, help="override the wave heading, deg (180 = head seas)")
    p_run.add_argument("--payload-mass", type=_positive, help="override the payload mass, kg")
    p_run.add_argument("--format", choices=FORMATS, default="table")

    p_rep = sub.add_parser("reproduce", help="Tables 4-6 of the study, ours beside the paper's")
    p_rep.add_argument("--histories", help="the study authors' net-heave records (.npz) instead of ours")
    p_rep.add_argument("--duration", type=_positive, default=1000.0, help="scored seconds after the 60 s start-up")
    p_rep.add_argument("--seed", type=_seed, default=0, help="evaluation seed of our records (default 0)")
    p_rep.add_argument("--controllers", help="comma-separated controller names (default: all)")
    p_rep.add_argument("--format", choices=FORMATS, default="table")
    return parser


def _fmt(value: Any, column: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and column.endswith("_pct"):
        return f"{value:.2f}"
    if isinstance(value, float):
        return f"{value:.4g}" if abs(value) < 1 else f"{value:.2f}"
    return str(value)


def print_rows(rows: list[dict[str, Any]], fmt: str, columns: Sequence[str], title: str = "") -> None:
    """Print ``rows`` as a rich table, JSON or a markdown table."""
    if fmt == "json":
        print(json.dumps(rows, indent=2))
        return
    if fmt == "markdown":
        print("| " + " | ".join(columns) + " |")
        print("|" + "---|" * len(columns))
        for r in rows:
            print("| " + " | ".join(_fmt(r.get(c), c) for c in columns) + " |")
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title or None)
    for c in columns:
        table.add_column(c, justify="right" if c not in ("sea_state", "controller", "policy", "scenario") else "left")
    for r in rows:
        table.add_row(*(_fmt(r.get(c), c) for c in columns))
    Console().print(table)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            scenario = get_scenario(args.scenario, hs=args.hs, tp=args.tp, heading=args.heading,
                                    payload_mass=args.payload_mass)
            result = run(baselines.make(args.policy), scenario, args.seed, args.duration)
            row = result.as_dict()
            if args.format == "json":
                print(json.dumps(row, indent=2))
            else:
                print_rows([row], args.format, list(row))
        elif args.command == "reproduce":
            controllers = args.controllers.split(",") if args.controllers else None
            kwargs = {"controllers": controllers} if controllers else {}
            rows = reproduce(args.histories, args.duration, args.seed, **kwargs)
            source = "the authors' histories" if args.histories else f"ahc-gym records, seed {args.seed}"
            print_rows(rows, args.format,
                       ["sea_state", "controller", "rms_uncompensated_m", "rms_compensated_m",
                        "heave_compensation_pct", "paper_heave_compensation_pct", "difference_pct"],
                       title=f"Heave compensation (Tables 4-6), {source}, 60-{60 + args.duration:g} s")
        else:
            parser.print_help()
            return 2
    except ValueError as exc:
        print(f"ahc-eval: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
