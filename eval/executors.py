"""Where the runs of a suite happen: this process (``local``) or Ray tasks (``ray``); never what they compute.

A suite over several evaluation seeds is every ``(policy, scenario, seed)``. Both executors
call the same runner functions (:func:`eval.runners.run_controller`, :func:`eval.runners.run_learned`
through :func:`eval.suite.run_suite` / :func:`eval.suite.prepare`), so a row is bit for bit the
same wherever it ran (only ``sim_wall_s``, ``created_utc`` and ``suite_id`` differ):

- ``local``: :func:`eval.suite.run_suite` once per seed (learned agents batched over the
  scenarios, the oracle in a forked worker with ``jobs=2``);
- ``ray``: one Ray task per ``(policy, scenario, seed)``. The signals of each ``(scenario,
  seed)`` are prepared by one Ray task from names and numbers (nothing large leaves the
  driver) and shared by every policy's run task on them through Ray's object store (zero-copy
  on a node, read-only), as the local executor shares them in memory; a run task resolves the
  policy where it runs and returns the metrics, the wall time and the plot data. The driver
  writes each row to the store as it arrives (one transaction per row), so a driver killed
  midway keeps every finished row.

``resume`` skips every run whose identity (:func:`run_key`) is already stored, with either
executor, so a rerun after a crash completes only the rest.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import ahc_env
from ahc_env.metrics import SCORED_S
from eval.policies import PolicyEntry, resolve_policy
from eval.preflight import resolve_policies
from eval.runners import Prepared, RunRecord, run_controller, run_learned
from eval.suite import SUITE, SuiteResult, prepare, resolve_scenarios, run_suite

#: The executors ``ahc-eval --executor`` accepts.
EXECUTORS = ("local", "ray")
#: Fields that identify a stored run for ``--resume`` (the row's own keys, as the store holds them).
RUN_KEY_FIELDS = ("policy", "agent_sha256", "policy_spec", "scenario", "scenario_version", "scenario_overrides",
                  "seed", "duration_s", "package_version")


def run_key(row: dict[str, Any]) -> tuple:
    """The identity of a run row: policy (name, and its sha256, or its spec where it has none),
    scenario and version, overrides, seed, scored duration and package version."""
    overrides = row["scenario_overrides"]
    if not isinstance(overrides, str):
        overrides = json.dumps(overrides or {}, sort_keys=True)
    sha = row.get("agent_sha256")
    return (row["policy"], sha or "", "" if sha else row["policy_spec"], row["scenario"], int(row["scenario_version"]),
            overrides, int(row["seed"]), float(row["duration_s"]), row["package_version"])


def stored_keys(db: Any) -> set[tuple]:
    """The :func:`run_key` of every run in ``db`` (an :class:`eval.db.ResultsDB`)."""
    return {run_key(r) for r in db.rows(latest=False)}


def planned_key(policy: PolicyEntry, prepared: Prepared) -> tuple:
    """The :func:`run_key` the row of ``policy`` on ``prepared`` will have."""
    sc = prepared.scenario
    return run_key({"policy": policy.name, "agent_sha256": policy.sha256, "policy_spec": policy.spec,
                    "scenario": sc.name, "scenario_version": sc.version, "scenario_overrides": prepared.overrides,
                    "seed": prepared.seed, "duration_s": prepared.scored_s, "package_version": ahc_env.__version__})


def light_prepared(scenario: Any, seed: int, scored_s: float, overrides: dict[str, Any]) -> Prepared:
    """A :class:`Prepared` without signals: what a record needs to name its run (scenario, seed,
    duration, overrides) on the driver when the signals were prepared in a Ray task."""
    return Prepared(scenario, int(seed), float(scored_s), dict(overrides), None, None)  # type: ignore[arg-type]


def portable_spec(spec: str) -> str:
    """``spec`` with an agent file's relative path made absolute (a Ray worker's cwd is not ours)."""
    head, sep, tail = spec.partition(":")
    if sep and tail and not os.path.isabs(tail) and (tail.endswith(".zip") or os.path.exists(tail)):
        return f"{head}:{os.path.abspath(tail)}"
    if not sep and spec.endswith(".zip") and not os.path.isabs(spec):
        return os.path.abspath(spec)
    return spec


# --------------------------------------------------------------------------- the task (runs where Ray puts it)

_POLICY_CACHE: dict[tuple[str, bool], PolicyEntry] = {}


def prepare_run(scenario_name: str, seed: int, scored_s: float, overrides: dict[str, Any]) -> Prepared:
    """One scenario's signals for one seed (:func:`eval.suite.prepare`): a Ray task whose result
    every policy's run on that scenario and seed shares through the node's object store."""
    given = {k: v for k, v in overrides.items() if v is not None}
    return prepare(resolve_scenarios([scenario_name], **given), seed, scored_s, given)[0]


def run_prepared(spec: str, prepared: Prepared, keep_plot: bool,
                 trust: bool = False) -> tuple[dict[str, float | None], float, Any]:
    """One policy on prepared signals through the one run path; ``(metrics, sim_wall_s, plot)``.

    The policy is resolved once per process (a worker runs many tasks); ``trust`` is the
    driver's ``--trust-agent`` (see :func:`eval.policies.resolve_policy`).
    """
    policy = _POLICY_CACHE.get((spec, trust))
    if policy is None:
        policy = _POLICY_CACHE[(spec, trust)] = resolve_policy(spec, trust=trust)
    if policy.is_controller:
        record = run_controller(policy, prepared, keep_plot)
    else:
        record = run_learned(policy, [prepared], keep_plot)[0]
    return record.metrics, record.sim_wall_s, record.plot


def compute_run(spec: str, scenario_name: str, seed: int, scored_s: float, overrides: dict[str, Any],
                keep_plot: bool, trust: bool = False) -> tuple[dict[str, float | None], float, Any]:
    """One ``(policy, scenario, seed)`` from names and numbers: prepare, then run, here."""
    return run_prepared(spec, prepare_run(scenario_name, seed, scored_s, overrides), keep_plot, trust)


def noop() -> float:
    """A task that does nothing (for measuring Ray's per-task round trip)."""
    return time.perf_counter()


# --------------------------------------------------------------------------- the executors


def run_suite_seeds(policy_specs: Sequence[str | PolicyEntry], scenario_names: Sequence[str] | None = None,
                    seeds: Sequence[int] = (0,), scored_s: float = SCORED_S, overrides: dict[str, Any] | None = None,
                    db: Any = None, keep_plot: bool = True, progress: Callable[[str, int], None] | None = None,
                    jobs: int = 1, executor: str = "local", resume: bool = False,
                    ray_address: str | None = None, num_cpus: int | None = None, trust: bool = False) -> SuiteResult:
    """Every ``(policy, scenario, seed)``, on ``executor``, each row written to ``db`` as it is done.

    ``resume`` (needs ``db``) skips every run already stored (:func:`run_key`). With
    ``executor="ray"`` Ray starts locally (``num_cpus`` CPUs) or joins ``ray_address``
    (``auto``, ``ray://host:port``) via :func:`eval.ray_support.ray_init`. ``trust`` lets the
    policies given as specs (and, on Ray, every worker's copy) load agent zips trusted.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("no seeds to run")
    if resume and db is None:
        raise ValueError("resume needs a results database")
    if executor == "ray":
        from eval.ray_support import ray_init  # lazy: the optional extra

        ray = ray_init(ray_address, num_cpus)
        return _run_ray(ray, policy_specs, scenario_names, seeds, scored_s, overrides, db, keep_plot, progress,
                        resume, trust)
    if trust:
        policy_specs = [p if isinstance(p, PolicyEntry) else resolve_policy(p, trust=True) for p in policy_specs]
    done = stored_keys(db) if resume else set()
    suite_id = uuid.uuid4().hex[:12]
    t0 = time.perf_counter()
    parts = []
    for seed in seeds:
        part = run_suite(policy_specs, scenario_names, seed, scored_s, overrides, db=db, keep_plot=keep_plot,
                         progress=progress, jobs=jobs, suite_id=suite_id,
                         skip=(lambda p, pr: planned_key(p, pr) in done) if resume else None)
        if len(seeds) > 1:  # a seed's 1 ms signals (about 70 MB a scenario) go once it is scored, as on Ray
            part.records = [replace(r, prepared=light_prepared(r.prepared.scenario, r.prepared.seed,
                                                               r.prepared.scored_s, r.prepared.overrides))
                            for r in part.records]
        parts.append(part)
        policy_specs = part.policies  # resolve (load) each agent once
    return SuiteResult(suite_id, [r for part in parts for r in part.records], time.perf_counter() - t0,
                       sum(p.prepare_s for p in parts), parts[0].policies, parts[0].scenarios)


def _run_ray(ray: Any, policy_specs: Sequence[str | PolicyEntry], scenario_names: Sequence[str] | None,
             seeds: list[int], scored_s: float, overrides: dict[str, Any] | None, db: Any, keep_plot: bool,
             progress: Callable[[str, int], None] | None, resume: bool, trust: bool = False) -> SuiteResult:
    t0 = time.perf_counter()
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    names = list(scenario_names) if scenario_names else list(SUITE)
    scenarios = resolve_scenarios(names, **given)
    policies = resolve_policies(policy_specs, scenarios, trust)
    for p in policies:
        if p.kind == "callable" and p.spec.partition(":")[0] == "__main__":
            raise ValueError(f"policy {p.spec!r} lives in __main__, which Ray workers cannot import")
    done = stored_keys(db) if resume else set()
    suite_id = uuid.uuid4().hex[:12]
    prep_task = ray.remote(num_cpus=1)(prepare_run)
    run_task = ray.remote(num_cpus=1)(run_prepared)
    groups = []  # (scenario, seed) -> the runs on its signals still to do
    for seed in seeds:
        for name, sc in zip(names, scenarios):
            light = light_prepared(sc, seed, scored_s, given)
            todo = [p for p in policies if not (resume and planned_key(p, light) in done)]
            if todo:
                groups.append((name, light, todo))
    cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
    window = 2 * cpus  # signals held in the object store at once (about 125 MB each at 1000 s)
    pending: dict[Any, tuple[PolicyEntry, Prepared, int]] = {}
    left: dict[int, int] = {}
    records: list[RunRecord] = []

    def submit(g: int) -> None:
        name, light, todo = groups[g]
        signals = prep_task.remote(name, light.seed, float(scored_s), given)
        for p in todo:
            pending[run_task.remote(portable_spec(p.spec), signals, keep_plot, trust)] = (p, light, g)
        left[g] = len(todo)  # the signals are freed once these runs are done (no reference is kept)

    def receive() -> None:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            p, light, g = pending.pop(ref)
            metrics, wall, plot = ray.get(ref)
            record = RunRecord(p, light, metrics, wall, plot, suite_id=suite_id)
            if db is not None:
                db.insert_run(record.row(), (plot.omega, plot.psd) if plot is not None else None)
            records.append(record)
            left[g] -= 1
            if not left[g]:
                del left[g]
            if progress:
                progress(f"{p.name} / {light.scenario.name} / seed {light.seed}", 1)

    for g in range(len(groups)):
        while len(left) >= window:
            receive()
        submit(g)
    while pending:
        receive()
    order = {(p.name, s, sc.name): i for i, (s, p, sc) in
             enumerate((s, p, sc) for s in seeds for p in policies for sc in scenarios)}
    records.sort(key=lambda r: order[(r.policy.name, r.prepared.seed, r.prepared.scenario.name)])
    return SuiteResult(suite_id, records, time.perf_counter() - t0, 0.0, policies, scenarios)


def seeds_units(n_policies: int, n_scenarios: int, n_seeds: int, executor: str = "local") -> int:
    """Progress units of a suite over ``n_seeds`` seeds (Ray: one per run; local: signals too)."""
    if executor == "ray":
        return n_policies * n_scenarios * n_seeds
    return n_seeds * n_scenarios * (1 + n_policies)


__all__ = ["EXECUTORS", "RUN_KEY_FIELDS", "compute_run", "prepare_run", "run_prepared", "light_prepared", "noop", "planned_key", "portable_spec",
           "run_key", "run_suite_seeds", "seeds_units", "stored_keys"]
