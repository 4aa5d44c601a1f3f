"""Score many policies on many scenarios: the engine behind ``ahc-eval`` and its leaderboard.

Every policy faces the same signals (same episodes, same 1 ms plant, same metric), prepared once
per scenario here and shared:

- scenarios with the same sea, heading and seed (moderate, disturbance, noise, payload,
  friction, bulk...) share one vessel-motion record (cached by :mod:`ahc_env.envs.episode`)
  and one evaluation of the 1 ms reference; under a non-ideal motion sensor (``mru=``) each
  scenario also samples what the sensor shows at every plant instant, the causal controllers'
  measured reference (:attr:`baselines.base.LoopInputs.measured_reference`);
- each run goes through :mod:`eval.runners` (classical controllers' compiled loop on the
  scenario's :class:`~baselines.base.LoopInputs`, learned policies through the env core) and is
  scored by :func:`eval.metrics.run_metrics` (SPEC section 3, window
  :func:`ahc_env.metrics.score_window`);
- with ``jobs >= 2`` the oracle-class controllers run in a forked :class:`eval.parallel.Worker`.

:func:`run_one` scores one policy on one scenario through this same path (``ahc-eval run``,
:func:`eval.harness.run`).
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ahc_env.envs.episode import Episode
from ahc_env.metrics import SCORED_S
from baselines.base import LoopInputs, bare_reference, episode_measured, episode_sensor, loop_inputs
from eval.parallel import Worker, can_fork
from eval.policies import PolicyEntry, resolve_policy
from eval.preflight import resolve_policies
from eval.runners import Prepared, RunRecord, run_controller, run_learned
from eval.scenarios import SCENARIOS, Scenario, get_scenario

#: The suite: every named scenario (the paper's and the robustness set).
SUITE = tuple(SCENARIOS)


# --------------------------------------------------------------------------- signals


class ReferenceCache:
    """:func:`~baselines.base.loop_inputs` with the 1 ms reference of each net-heave record
    evaluated once (scenarios sharing a sea share it, read-only)."""

    def __init__(self) -> None:
        self._refs: dict[tuple[int, float, int], tuple[Any, np.ndarray]] = {}

    def reference(self, episode: Episode, dt_s: float, n: int) -> np.ndarray:
        key = (id(episode.net_heave), dt_s, n)
        if key not in self._refs:
            ref = bare_reference(episode.net_heave, dt_s, n * dt_s)
            ref.flags.writeable = False
            self._refs[key] = (episode.net_heave, ref)  # the record is kept so its id stays unique
        return self._refs[key][1]

    def z_winch(self, episode: Episode, dt_s: float, n: int) -> np.ndarray:
        """``net_heave.evaluate(k dt_s)``, k = 0..n, from the cached reference (negation is exact)."""
        return -self.reference(episode, dt_s, n)[0]

    def inputs(self, episode: Episode, dt_s: float, duration_s: float) -> LoopInputs:
        n = int(round(duration_s / dt_s))
        return loop_inputs(episode.net_heave, episode.winch, dt_s, duration_s, episode.disturbance,
                           episode.noise, episode.setpoint, reference=self.reference(episode, dt_s, n),
                           measured=episode_measured(episode, dt_s, duration_s), sensor=episode_sensor(episode))


def resolve_scenarios(names: Iterable[str] | None = None, **overrides: Any) -> list[Scenario]:
    """Scenarios by name (all of :data:`SUITE` by default), with optional condition overrides."""
    chosen = list(names) if names else list(SUITE)
    twice = sorted({n for n in chosen if chosen.count(n) > 1})
    if twice:
        raise ValueError(f"scenarios given twice: {', '.join(twice)}")
    return [get_scenario(n, **overrides) for n in chosen]


def prepare(scenarios: Sequence[Scenario], seed: int = 0, scored_s: float = SCORED_S,
            overrides: dict[str, Any] | None = None,
            progress: Callable[[str, int], None] | None = None) -> list[Prepared]:
    """Draw each scenario's episode and 1 ms loop inputs (shared signals computed once).

    ``progress(description, advance)`` is called before (0) and after (1) each scenario.
    """
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    refs = ReferenceCache()
    out = []
    for sc in scenarios:
        if progress:
            progress(f"signals / {sc.name}", 0)
        config = sc.config(scored_s)
        episode = sc.episode(seed, scored_s, config)
        inputs = refs.inputs(episode, config.sim_dt, sc.window(scored_s)[1])
        z = refs.z_winch(episode, config.sim_dt, inputs.n_steps)
        out.append(Prepared(sc, int(seed), float(scored_s), given, episode, inputs, z))
        if progress:
            progress(f"signals / {sc.name}", 1)
    return out


# --------------------------------------------------------------------------- the suite


@dataclass
class SuiteResult:
    """Every record of a suite run, in order, with the suite's id and timing."""

    suite_id: str
    records: list[RunRecord]
    wall_s: float
    prepare_s: float
    policies: list[PolicyEntry]
    scenarios: list[Scenario]

    def rows(self) -> list[dict[str, Any]]:
        return [r.row() for r in self.records]


def run_suite(policy_specs: Sequence[str | PolicyEntry], scenario_names: Sequence[str] | None = None,
              seed: int = 0, scored_s: float = SCORED_S, overrides: dict[str, Any] | None = None,
              db: Any = None, keep_plot: bool = True,
              progress: Callable[[str, int], None] | None = None, jobs: int = 1, suite_id: str | None = None,
              skip: Callable[[PolicyEntry, Prepared], bool] | None = None) -> SuiteResult:
    """Score every policy on every scenario, writing each run to ``db`` as soon as it is done.

    Parameters
    ----------
    policy_specs : sequence of str or PolicyEntry
        See :func:`eval.policies.resolve_policy`.
    scenario_names : sequence of str, optional
        Default: the whole :data:`SUITE`.
    overrides : dict, optional
        ``hs``, ``tp``, ``heading``, ``payload_mass`` applied to every scenario.
    db : eval.db.ResultsDB, optional
        Each run becomes one row, committed in its own transaction.
    progress : callable(description, advance), optional
        Called before each unit of work (``advance`` 0) and after it (``advance`` 1); the units
        are :func:`suite_units` many.
    jobs : int
        With 2 or more (and ``fork`` available), the oracle-class controllers (the slowest:
        a QP per scenario) run in one forked worker process while this one runs the rest; the
        worker only computes, and this process writes every row. Results are identical.
    suite_id : str, optional
        The id the rows get (default: a new one); a run over several seeds shares one.
    skip : callable(policy, prepared) -> bool, optional
        Runs it returns True for are not run (``ahc-eval --resume``: already stored); a scenario
        no policy runs is not prepared. A policy with a skipped run stays in this process.
    """
    t0 = time.perf_counter()
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    scenarios = resolve_scenarios(scenario_names, **given)
    policies = resolve_policies(policy_specs, scenarios)
    suite_id = suite_id or uuid.uuid4().hex[:12]

    def note(text: str, advance: int = 0) -> None:
        if progress:
            progress(text, advance)

    chosen = scenarios
    if skip is not None:  # prepare only the scenarios some policy still runs
        light = {sc.name: Prepared(sc, int(seed), float(scored_s), given, None, None) for sc in scenarios}
        todo = {(p.name, sc.name) for p in policies for sc in scenarios if not skip(p, light[sc.name])}
        scenarios = [sc for sc in scenarios if any((p.name, sc.name) in todo for p in policies)]
    prepared = prepare(scenarios, seed, scored_s, given, note)
    wanted = (lambda p, pr: True) if skip is None else (lambda p, pr: (p.name, pr.scenario.name) in todo)
    prepare_s = time.perf_counter() - t0
    records: list[RunRecord] = []

    def keep(record: RunRecord) -> None:
        record.suite_id = suite_id
        if db is not None:
            db.insert_run(record.row(), (record.plot.omega, record.plot.psd) if record.plot else None)
        records.append(record)

    offload = [p for p in policies if p.is_controller and p.knowledge == "oracle"
               and all(wanted(p, pr) for pr in prepared)] if jobs > 1 else []
    worker = Worker(offload, prepared, keep_plot) if offload and can_fork() else None

    def collect(block: bool = False) -> None:
        if worker is not None:
            for record in worker.results(block):
                keep(record)
                note(f"{record.policy.name} / {record.prepared.scenario.name}", 1)

    # A run that raises (a user policy's exception, Ctrl-C) must not leave the forked worker
    # computing for nobody: a library caller has no CLI signal handler to end it.
    try:
        for p in policies:
            if worker is not None and any(p is q for q in offload):
                continue
            if p.is_controller:
                for pr in prepared:
                    if not wanted(p, pr):
                        continue
                    collect()
                    note(f"{p.name} / {pr.scenario.name}")
                    keep(run_controller(p, pr, keep_plot))
                    note(f"{p.name} / {pr.scenario.name}", 1)
            else:
                note(f"{p.name} / {len(prepared)} scenarios (batched)")

                def done(record: RunRecord, _p: PolicyEntry = p) -> None:
                    keep(record)
                    note(f"{_p.name} / {record.prepared.scenario.name}", 1)

                mine = [pr for pr in prepared if wanted(p, pr)]
                if mine:
                    run_learned(p, mine, keep_plot, done)
                collect()
        if worker is not None:
            note(f"{', '.join(p.name for p in offload)} (worker)")
            collect(block=True)
    finally:
        if worker is not None:
            worker.close()
    order = {(p.name, pr.scenario.name): i for i, (p, pr) in
             enumerate((p, pr) for p in policies for pr in prepared)}
    records.sort(key=lambda r: order[(r.policy.name, r.prepared.scenario.name)])
    return SuiteResult(suite_id, records, time.perf_counter() - t0, prepare_s, policies, chosen)


def suite_units(n_policies: int, n_scenarios: int) -> int:
    """Units of progress of a suite: one per scenario's signals and one per run."""
    return n_scenarios * (1 + n_policies)


def run_one(policy_spec: str | PolicyEntry, scenario: Scenario, seed: int = 0, scored_s: float = SCORED_S,
            overrides: dict[str, Any] | None = None, keep_plot: bool = False) -> RunRecord:
    """One policy on one (already resolved) scenario, through the suite's own path."""
    policy = policy_spec if isinstance(policy_spec, PolicyEntry) else resolve_policy(policy_spec)
    prepared = prepare([scenario], seed, scored_s, overrides)
    if policy.is_controller:
        return run_controller(policy, prepared[0], keep_plot)
    return run_learned(policy, prepared, keep_plot)[0]


__all__ = ["SUITE", "ReferenceCache", "SuiteResult", "prepare", "resolve_scenarios", "run_one", "run_suite",
           "suite_units"]
