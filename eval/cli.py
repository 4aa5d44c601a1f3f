"""``ahc-eval``: score policies on the study's scenarios and keep a leaderboard. Parse and print only.

Commands::

    ahc-eval [--db PATH] [--out DIR] [--policies A,B] [--scenarios X,Y] [--seed 0] [--duration 1000]
        the main job: every baseline, the oracle and the shipped agents on the whole suite;
        prints the tables, stores every run, writes report.md and PNG figures to --out
    ahc-eval suite ...              the same, by name
        [--seeds 0-9] every (policy, scenario, seed); the leaderboard adds IQM and 95 % intervals
        [--executor local|ray] [--ray-address auto|ray://HOST:PORT] [--num-cpus N] where runs happen
        [--resume] skip the runs already stored (after a crash, or to add seeds)
    ahc-eval run --policy SPEC --scenario NAME [--seed 0] [--duration 1000] [--db PATH] [--format json]
    ahc-eval leaderboard [--db PATH] [--format table|json|csv|markdown] [--view ranking|runs|gaps|seeds]
    ahc-eval list                   scenarios and policies
    ahc-eval reproduce [--histories NPZ] [--duration 1000] [--format table|json|markdown]

A policy SPEC is a baseline name, a shipped agent name, ``ALGO:PATH.zip`` or ``module:callable``.
The database defaults to ``./ahc-eval.db`` (or ``$AHC_EVAL_DB``). Options given before the
command (``ahc-eval --db X suite``) count as if given after it.

Every argument is checked before any database is touched or any run starts: each policy is
resolved and fitted to each scenario, the memory of the 1 ms signals estimated, ``--out``
tried for writing. Exit status: 0 done; 2 bad input, in one line naming it (an argument, a
policy that cannot be loaded, and also a policy whose ``predict`` raises or returns a bad
action mid-run: the policy is the user's input, not our failure; runs finished before it stay
stored); 130 on SIGINT, 143 on SIGTERM (the worker process is ended, finished rows stay).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

import baselines
from ahc_env.metrics import SCORED_S, WARMUP_S
from ahc_env.sb3_zip import TRUST_FLAG
from eval import formats, report
from eval.db import default_db_path, open_db
from eval.executors import EXECUTORS, run_suite_seeds, seeds_units
from eval.findings import check_findings
from eval.gaps import GAP_COLUMNS, gap_lines, gap_matrix
from eval.stats import TRAINING_SEED_COLUMNS
from eval.parallel import terminate_all
from eval.policies import default_policy_specs, shipped_agent_names
from eval.preflight import check_out_dir, preflight
from eval.reproduce import reproduce
from eval.runners import check_suite_memory
from eval.scenarios import SCENARIOS, SEA_STATE_SCENARIOS, get_scenario
from eval.stats import parse_seeds
from eval.suite import SUITE, resolve_scenarios, run_one, suite_units

FORMATS = ("table", "json", "markdown")
BOARD_FORMATS = ("table", "json", "csv", "markdown")
DEFAULT_OUT = "ahc-eval-report"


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


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _default(value: Any, sub: bool) -> Any:
    """A subcommand's copy of a top-level option has no default of its own (``SUPPRESS``), so
    ``ahc-eval --db X suite`` keeps X instead of the subcommand's default silently replacing it."""
    return argparse.SUPPRESS if sub else value


def _overrides(p: argparse.ArgumentParser, sub: bool = False) -> None:
    p.add_argument("--seed", type=_seed, default=_default(0, sub), help="evaluation seed (default 0)")
    p.add_argument("--duration", type=_positive, default=_default(SCORED_S, sub),
                   help=f"scored seconds after the {WARMUP_S:g} s start-up ({SCORED_S:g})")
    p.add_argument("--hs", type=_positive, default=_default(None, sub), help="override the significant wave height, m")
    p.add_argument("--tp", type=_positive, default=_default(None, sub), help="override the peak period, s")
    p.add_argument("--heading", type=float, default=_default(None, sub),
                   help="override the wave heading, deg (180 = head seas)")
    p.add_argument("--payload-mass", type=_positive, default=_default(None, sub), help="override the payload mass, kg")


def _trust_option(p: argparse.ArgumentParser, sub: bool = False) -> None:
    p.add_argument(TRUST_FLAG, dest="trust_agent", action="store_true", default=_default(False, sub),
                   help="let agent zips unpickle what they store (runs code in them; only for files you trust)")


def _suite_options(p: argparse.ArgumentParser, sub: bool = False) -> None:
    p.add_argument("--db", default=_default(None, sub), help="results database (default ./ahc-eval.db or $AHC_EVAL_DB)")
    p.add_argument("--out", default=_default(DEFAULT_OUT, sub),
                   help=f"report and figures folder (default ./{DEFAULT_OUT})")
    p.add_argument("--policies", type=_names, default=_default(None, sub),
                   help="comma-separated policy specs (default: every baseline, the oracle and the shipped agents)")
    p.add_argument("--scenarios", type=_names, default=_default(None, sub),
                   help="comma-separated scenario names (default: all)")
    _overrides(p, sub)
    p.add_argument("--jobs", type=int, choices=(1, 2), default=_default(2, sub),
                   help="processes: 2 runs the oracle in a worker beside the rest (default 2)")
    p.add_argument("--seeds", default=_default(None, sub), metavar="LIST",
                   help="evaluation seeds: ranges and lists, e.g. 0-9 or 0,3,7 (default: --seed's one)")
    p.add_argument("--executor", choices=EXECUTORS, default=_default("local", sub),
                   help="local (this machine, --jobs) or ray (one Ray task per policy, scenario and seed)")
    p.add_argument("--ray-address", default=_default(None, sub), metavar="ADDRESS",
                   help="with --executor ray: auto or ray://HOST:PORT of a cluster (default: a local Ray instance)")
    p.add_argument("--num-cpus", type=int, default=_default(None, sub), help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--resume", action="store_true", default=_default(False, sub),
                   help="skip every run already stored in --db (same policy and sha256, scenario and version, "
                        "overrides, seed, duration, package version)")
    p.add_argument("--no-plots", action="store_true", default=_default(False, sub),
                   help="skip the figures (the report still gets written)")
    p.add_argument("--quiet", action="store_true", default=_default(False, sub), help="no progress bar")
    _trust_option(p, sub)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ahc-eval", description="Score heave-compensation policies. With no command: run the whole suite "
        "for every baseline, the oracle and the shipped agents, store it and report it.")
    _suite_options(parser)
    sub = parser.add_subparsers(dest="command")

    p_suite = sub.add_parser("suite", help="run the suite (what ahc-eval does with no command)")
    _suite_options(p_suite, sub=True)

    p_run = sub.add_parser("run", help="score one policy on one scenario")
    p_run.add_argument("--policy", required=True,
                       help=f"{', '.join(baselines.NAMES)}, a shipped agent, ALGO:PATH.zip or module:callable")
    p_run.add_argument("--scenario", required=True, help=f"one of: {', '.join(SCENARIOS)}")
    _overrides(p_run, sub=True)
    p_run.add_argument("--db", default=argparse.SUPPRESS, help="also store the run in this database")
    p_run.add_argument("--format", choices=FORMATS + ("csv",), default="table")
    _trust_option(p_run, sub=True)

    p_board = sub.add_parser("leaderboard", help="show the stored results")
    p_board.add_argument("--db", default=argparse.SUPPRESS, help="results database (default ./ahc-eval.db or $AHC_EVAL_DB)")
    p_board.add_argument("--format", choices=BOARD_FORMATS, default="table")
    p_board.add_argument("--view", choices=("ranking", "runs", "gaps", "seeds"),
                         help="ranking (one row per policy), runs (one row per run) or gaps (each learned causal "
                              "policy against the best causal classical controller, per scenario and composite); "
                              "default: ranking for table/markdown, runs for json/csv")
    p_board.add_argument("--policy", type=_names, help="only these policies (comma-separated)")
    p_board.add_argument("--scenario", type=_names, help="only these scenarios (runs view)")
    p_board.add_argument("--knowledge", type=_names, help="only these classes: causal, preview, oracle")
    p_board.add_argument("--duration", type=_positive, help="scored duration to rank (default: the longest stored)")
    p_board.add_argument("--all", action="store_true", help="runs view: every stored row, not only the latest")

    sub.add_parser("list", help="list the scenarios and the policies")

    p_rep = sub.add_parser("reproduce", help="Tables 4-6 of the study, ours beside the paper's")
    p_rep.add_argument("--histories", help="the study authors' net-heave records (.npz) instead of ours")
    p_rep.add_argument("--duration", type=_positive, default=SCORED_S,
                       help=f"scored seconds after the {WARMUP_S:g} s start-up")
    p_rep.add_argument("--seed", type=_seed, default=0, help="evaluation seed of our records (default 0)")
    p_rep.add_argument("--controllers", help="comma-separated controller names (default: all)")
    p_rep.add_argument("--format", choices=FORMATS, default="table")

    p_find = sub.add_parser("findings", help="check the study's qualitative findings against our runs")
    p_find.add_argument("--histories", help="the study authors' records (.npz) instead of ours")
    p_find.add_argument("--duration", type=_positive, default=SCORED_S,
                       help=f"scored seconds after the {WARMUP_S:g} s start-up")
    p_find.add_argument("--seed", type=_seed, default=0, help="evaluation seed of our records (default 0)")
    p_find.add_argument("--format", choices=FORMATS, default="table")
    return parser


def _console() -> Any:
    """A rich console; piped output gets a wide page instead of 80 columns."""
    console = Console()
    return console if console.is_terminal else Console(width=220)


def print_rows(rows: list[dict[str, Any]], fmt: str, columns: Sequence[str], title: str = "") -> None:
    """Print ``rows`` as a rich table, JSON, CSV or a markdown table."""
    if fmt == "table":
        _console().print(formats.rich_table(rows, columns, title))
    else:
        sys.stdout.write(formats.format_rows(rows, fmt, columns) + ("\n" if fmt == "json" else ""))


def _overrides_of(args: argparse.Namespace) -> dict[str, Any]:
    return {"hs": args.hs, "tp": args.tp, "heading": args.heading, "payload_mass": args.payload_mass}


def _cmd_run(args: argparse.Namespace) -> None:
    scenario = get_scenario(args.scenario, **_overrides_of(args))
    (policy,) = preflight([args.policy], [scenario], args.duration, args.trust_agent)
    db = None
    if args.db:
        db = open_db(args.db)
    record = run_one(policy, scenario, args.seed, args.duration, _overrides_of(args))
    row = record.run_row()
    if db is not None:
        record.suite_id = "run"
        db.insert_run(record.row())
        db.close()
    if args.format == "json":
        print(json.dumps(row, indent=2))
    else:
        print_rows([row], args.format, list(row))


def _seeds_of(args: argparse.Namespace) -> list[int]:
    """``--seeds`` parsed (ValueError naming it), or ``--seed``'s one."""
    if args.seeds is None:
        return [args.seed]
    if args.seed != 0:
        raise ValueError("give --seed or --seeds, not both")
    return parse_seeds(args.seeds)


def _check_executor(args: argparse.Namespace) -> None:
    """Refuse bad executor options, and connect to Ray, before anything is written."""
    if args.num_cpus is not None and args.num_cpus < 1:
        raise ValueError(f"--num-cpus must be >= 1, got {args.num_cpus}")
    if args.executor != "ray":
        if args.ray_address is not None or args.num_cpus is not None:
            raise ValueError("--ray-address and --num-cpus need --executor ray")
        return
    if args.ray_address is not None and args.num_cpus is not None:
        raise ValueError("--num-cpus sizes a local Ray instance; a cluster (--ray-address) has its own")
    from eval.ray_support import ray_init  # lazy: the optional extra

    ray_init(args.ray_address, args.num_cpus)


def _cmd_suite(args: argparse.Namespace) -> None:
    t0 = time.perf_counter()
    seeds = _seeds_of(args)
    _check_executor(args)
    db_path = Path(args.db) if args.db else default_db_path()
    specs = args.policies or default_policy_specs()
    scenario_names = args.scenarios or list(SUITE)
    # everything the suite needs is checked before the database is created or any run starts
    out = check_out_dir(args.out)
    scenarios = resolve_scenarios(scenario_names, **{k: v for k, v in _overrides_of(args).items() if v is not None})
    policies = preflight(specs, scenarios, args.duration, args.trust_agent)
    db = open_db(db_path)
    err = Console(stderr=True)
    units = (suite_units(len(specs), len(scenario_names)) if len(seeds) == 1 and args.executor == "local"
             else seeds_units(len(specs), len(scenario_names), len(seeds), args.executor))
    progress_cm, update = _progress(err, units, args.quiet)
    try:
        with progress_cm:
            suite = run_suite_seeds(policies, scenario_names, seeds, args.duration, _overrides_of(args), db=db,
                                    progress=update, jobs=args.jobs, executor=args.executor, resume=args.resume,
                                    ray_address=args.ray_address, num_cpus=args.num_cpus, trust=args.trust_agent)
    finally:
        db.close()
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    if not args.no_plots:
        from eval.plots import write_figures  # lazy: matplotlib costs a second of start-up

        if not args.quiet:
            err.print(f"[dim]writing figures to {out}/ ...[/dim]")
        figures = write_figures(suite, out)
    total = time.perf_counter() - t0
    (out / "report.md").write_text(report.markdown_report(suite, figures, str(db_path), total))
    console = _console()
    rows = suite.rows()
    names = [sc.name for sc in suite.scenarios]
    for title, trows, cols in report.suite_tables(rows, names):
        console.print(formats.rich_table(trows, cols, title))
    ranked = report.ranking(rows, names, overrides=True)
    head = report.headline(ranked, rows, overrides=True, scenarios=names)
    if head:
        console.print(head)
    for line in gap_lines(report.causal_gaps(ranked, rows, overrides=True, scenarios=names)):
        console.print(line)
    for line in report.overlap_lines(ranked):
        console.print(line)
    console.print(f"{len(rows)} runs stored in {db_path}; report {out / 'report.md'} and {len(figures)} figures "
                  f"in {out}/; {total:.1f} s in all (suite {suite.wall_s:.1f} s)")


def _progress(console: Any, total: int, quiet: bool) -> tuple[Any, Any]:
    if quiet:
        return nullcontext(), None
    bar = Progress(TextColumn("{task.description:<40}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   console=console, transient=False)
    task = bar.add_task("ahc-eval suite", total=total)

    def update(text: str, advance: int) -> None:
        bar.update(task, description=text, advance=advance)

    return bar, update


def _cmd_leaderboard(args: argparse.Namespace) -> None:
    view = args.view or ("ranking" if args.format in ("table", "markdown") else "runs")
    with open_db(args.db, create=False, readonly=True) as db:
        rows = db.rows(latest=not args.all, policy=args.policy, knowledge=args.knowledge,
                       scenario=args.scenario if view == "runs" else None, duration_s=args.duration)
    if view == "runs":
        print_rows(rows, args.format, report.RUN_TABLE_COLUMNS[:-5] if args.format == "table" else report.RUN_TABLE_COLUMNS,
                   title=f"ahc-eval runs ({len(rows)})")
        return
    ranked = report.ranking(rows, duration_s=args.duration)
    if view == "seeds":
        print_rows(report.training_seed_table(ranked, rows), args.format, TRAINING_SEED_COLUMNS,
                   title="Agents trained on several seeds (NAME-s<k>): spread of the composite, pooled IQM")
        return
    if view == "gaps":
        gaps = report.causal_gaps(ranked, rows)
        if args.format in ("json", "csv"):  # one row per policy and scenario
            print_rows(gaps, args.format, GAP_COLUMNS)
        else:
            matrix, cols = gap_matrix(gaps)
            print_rows(matrix, args.format, cols, title=report.GAP_TITLE)
        return
    if args.format == "json":
        print(formats.to_json(ranked))
        return
    dur = ranked[0]["duration_s"] if ranked else None
    title = ("Leaderboard: composite = mean over the suite of heave compensation % floored at 0"
             + (f", {dur:g} s scored" if dur else ""))
    print_rows(ranked, args.format, report.RANKING_COLUMNS, title=title)
    if args.format == "table":
        head = report.headline(ranked, rows)
        if head:
            print(head)
        for line in gap_lines(report.causal_gaps(ranked, rows)):
            print(line)
        for line in report.overlap_lines(ranked):
            print(line)


def _cmd_list() -> None:
    print("scenarios:")
    for sc in SCENARIOS.values():
        print(f"  {sc.name:<14} v{sc.version}  {sc.description}")
    print("baselines:")
    for name in baselines.NAMES:
        c = baselines.make(name)
        print(f"  {name:<14} {c.knowledge:<8} control_dt {c.control_dt:g} s, preview {c.preview_s:g} s")
    agents = shipped_agent_names()
    print("shipped agents: " + (", ".join(agents) if agents else "none yet (train/agents/)"))
    print("or any ALGO:PATH.zip (SB3 zip + card) or module:callable returning an object with predict")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the main thread is so that cleanup runs as for Ctrl-C."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def one_line(text: str) -> str:
    """An error message on one line (a wrapped library message keeps its words, not its breaks)."""
    return re.sub(r"\s*\n\s*", " ", str(text)).strip()


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        if args.command in ("reproduce", "findings"):  # the three seas' 1 ms signals at least
            check_suite_memory(len(SEA_STATE_SCENARIOS), args.duration, learned=False)
        if args.command == "run":
            _cmd_run(args)
        elif args.command == "reproduce":
            controllers = args.controllers.split(",") if args.controllers else None
            kwargs = {"controllers": controllers} if controllers else {}
            rows = reproduce(args.histories, args.duration, args.seed, **kwargs)
            source = "the authors' histories" if args.histories else f"ahc-gym records, seed {args.seed}"
            print_rows(rows, args.format,
                       ["sea_state", "controller", "rms_uncompensated_m", "rms_compensated_m",
                        "heave_compensation_pct", "paper_heave_compensation_pct", "difference_pct"],
                       title=f"Heave compensation (Tables 4-6), {source}, {WARMUP_S:g}-{WARMUP_S + args.duration:g} s")
        elif args.command == "findings":
            findings, _ = check_findings(args.histories, args.duration, args.seed)
            rows = [{"holds": "yes" if f.holds else "no", **f.as_dict()} for f in findings]
            if args.format == "json":
                rows = [f.as_dict() for f in findings]
            print_rows(rows, args.format, ["claim", "holds", "evidence"], title="The study's findings, checked")
        elif args.command == "leaderboard":
            _cmd_leaderboard(args)
        elif args.command == "list":
            _cmd_list()
        else:  # no command, or "suite": the main job
            _cmd_suite(args)
    except ValueError as exc:
        print(f"ahc-eval: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"ahc-eval: {'terminated' if isinstance(exc, Terminated) else 'interrupted'}; every finished run is "
              "stored, no partial row is", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        terminate_all()  # no worker process outlives this command, however it ends
        if main_thread:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
