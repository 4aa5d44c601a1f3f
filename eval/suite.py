"""Score many policies on many scenarios: the engine behind ``ahc-eval`` and its leaderboard.

Every policy faces the very signals :func:`eval.harness.run` would give it (same episodes, same
1 ms plant, same metric), prepared once per scenario and shared:

- scenarios with the same sea, heading and seed (moderate, disturbance, noise, payload,
  friction, bulk...) share one vessel-motion record (cached by :mod:`ahc_env.envs.episode`)
  and one evaluation of the 1 ms reference;
- classical controllers run their compiled closed loop (:meth:`Controller.run`) on the
  scenario's :class:`~baselines.base.LoopInputs`, the offset step included;
- learned policies run through the env core (:class:`~ahc_env.envs.core.AHCCore`) with all
  scenarios of one agent in one batched core and one ``predict`` call per control step on the
  batch, padded to :data:`eval.policies.PREDICT_BATCH` rows so that an agent's action in one
  scenario does not depend on which others share the batch (bit for bit).

Metrics per run (SPEC section 3, window 60 s to 60 s + duration): the :class:`~ahc_env.metrics.Score`
fields, plus for the offset scenarios ``overshoot_m`` and ``settling_time_s``
(:func:`offset_metrics`). In the offset scenarios the compensated motion is measured from the
commanded payload position (``z_winch + zw - setpoint``), so heave compensation there scores
tracking and rejection together.

:func:`eval.harness.run` scores one policy on one scenario through this same path. An
agent's ``predict`` always sees a batch of :data:`~eval.policies.PREDICT_BATCH` rows (a single
row gives actions that differ in the 9th digit, so batch and single runs would not agree).
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import ahc_env
from ahc_env.envs.ahc_env import check_action
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import AHCCore
from ahc_env.envs.episode import Episode, draw_episode
from ahc_env.metrics import score, welch_psd, window_mask
from baselines.base import LoopHistory, LoopInputs, bare_reference, loop_inputs
from eval.policies import PREDICT_BATCH, Policy, check_policy_spaces, resolve_policy
from eval.scenarios import SCENARIOS, Scenario, eval_seed, get_scenario

#: The suite: every named scenario (the paper's and the robustness set).
SUITE = tuple(SCENARIOS)
#: Half-width of the band that counts as settled, as a fraction of the offset step.
SETTLING_BAND = 0.05
#: Time after each offset step over which overshoot and settling are measured, s.
OFFSET_WINDOW_S = 100.0
#: Plot data: time series every 0.1 s; PSDs of the compensated motion averaged to 10 ms
#: blocks (a boxcar anti-alias filter) and kept up to 100 rad/s.
PLOT_STEP_S = 0.1
PSD_BLOCK_S = 0.01
PSD_MAX_RAD_S = 100.0


@dataclass(eq=False)
class Prepared:
    """A scenario's signals for one seed and duration, shared by every policy."""

    scenario: Scenario
    seed: int
    scored_s: float
    overrides: dict[str, Any]
    episode: Episode
    inputs: LoopInputs = field(repr=False)
    #: ``z_winch`` at every plant instant, exactly ``episode.net_heave.evaluate(t)``.
    z_winch: np.ndarray = field(repr=False, default=None)

    @property
    def window(self) -> tuple[float, float]:
        return self.scenario.window(self.scored_s)


@dataclass(eq=False)
class PlotData:
    """What the figures need of a run (decimated; the 1 ms history is dropped)."""

    t_s: np.ndarray
    z_winch: np.ndarray
    payload: np.ndarray
    swash: np.ndarray
    setpoint: np.ndarray
    omega: np.ndarray
    psd: np.ndarray


@dataclass(eq=False)
class RunRecord:
    """One policy on one scenario: the leaderboard row and the plot data."""

    policy: Policy
    prepared: Prepared
    metrics: dict[str, float | None]
    sim_wall_s: float
    plot: PlotData | None = None
    suite_id: str = ""

    def row(self) -> dict[str, Any]:
        """The database / JSON row (see :data:`eval.db.RUN_COLUMNS`)."""
        p, sc = self.policy, self.prepared
        return {
            "suite_id": self.suite_id, "policy": p.name, "policy_spec": p.spec, "knowledge": p.knowledge,
            "preview_s": p.preview_s, "control_dt": p.control_dt, "agent_sha256": p.sha256,
            "scenario": sc.scenario.name, "scenario_version": sc.scenario.version,
            "scenario_overrides": dict(sc.overrides), "seed": sc.seed, "duration_s": sc.scored_s,
            "package_version": ahc_env.__version__, **self.metrics, "sim_wall_s": self.sim_wall_s,
        }

    def run_row(self) -> dict[str, Any]:
        """The JSON row of ``ahc-eval run`` (the keys of :meth:`eval.harness.RunResult.as_dict`)."""
        r = self.row()
        return {"policy": r["policy"], "scenario": r["scenario"], "seed": r["seed"], "duration_s": r["duration_s"],
                "control_dt": r["control_dt"], "knowledge": r["knowledge"], "preview_s": r["preview_s"],
                "window_s": list(self.prepared.window), **self.metrics, "sim_wall_s": self.sim_wall_s,
                "agent_sha256": r["agent_sha256"], "package_version": r["package_version"]}


# --------------------------------------------------------------------------- signals


class _ReferenceCache:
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
                           episode.noise, episode.setpoint, reference=self.reference(episode, dt_s, n))


def resolve_scenarios(names: Iterable[str] | None = None, **overrides: Any) -> list[Scenario]:
    """Scenarios by name (all of :data:`SUITE` by default), with optional condition overrides."""
    chosen = list(names) if names else list(SUITE)
    twice = sorted({n for n in chosen if chosen.count(n) > 1})
    if twice:
        raise ValueError(f"scenarios given twice: {', '.join(twice)}")
    return [get_scenario(n, **overrides) for n in chosen]


def prepare(scenarios: Sequence[Scenario], seed: int = 0, scored_s: float = 1000.0,
            overrides: dict[str, Any] | None = None,
            progress: Callable[[str, int], None] | None = None) -> list[Prepared]:
    """Draw each scenario's episode and 1 ms loop inputs (shared signals computed once).

    ``progress(description, advance)`` is called before (0) and after (1) each scenario.
    """
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    refs = _ReferenceCache()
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


# --------------------------------------------------------------------------- metrics


def offset_metrics(t_s: np.ndarray, payload: np.ndarray, setpoint: np.ndarray,
                   window_s: float = OFFSET_WINDOW_S, band: float = SETTLING_BAND) -> tuple[float | None, float | None]:
    """Overshoot (m) and settling time (s) of the payload after each step of the setpoint.

    For each step of the commanded position (on at 300 s, off at 600 s in the offset scenarios)
    of height ``h``, over the ``window_s`` seconds after it (or up to the next step):

    - overshoot: how far the payload goes past the new position in the step's direction,
      ``max(sign(h) (payload - setpoint))``, floored at 0;
    - settling time: from the step to the last instant the payload is more than
      ``band |h|`` from the new position; ``None`` (not settled) if it still is in the last
      10 % of the window, 0 if it never leaves the band.

    The worst of the steps is returned. Residual wave motion counts: a payload that keeps
    moving by more than 5 % of the step never settles. ``(None, None)`` without a step.
    """
    sp = np.asarray(setpoint, dtype=float)
    jumps = np.flatnonzero(np.diff(sp) != 0.0) + 1
    if jumps.size == 0:
        return None, None
    dt = float(t_s[1] - t_s[0])
    overshoots, settles = [], []
    for j, k in enumerate(jumps):
        h = sp[k] - sp[k - 1]
        end = min(k + int(round(window_s / dt)), jumps[j + 1] if j + 1 < jumps.size else sp.size)
        err = payload[k:end] - sp[k:end]
        overshoots.append(max(0.0, float(np.max(np.sign(h) * err))))
        outside = np.flatnonzero(np.abs(err) > band * abs(h))
        if outside.size == 0:
            settles.append(0.0)
        elif outside[-1] >= 0.9 * err.size:
            settles.append(None)
        else:
            settles.append(float((outside[-1] + 1) * dt))
    settle = None if any(s is None for s in settles) else max(settles)
    return max(overshoots), settle


def run_metrics(history: LoopHistory, prepared: Prepared,
                keep_plot: bool = True) -> tuple[dict[str, Any], PlotData | None]:
    """The leaderboard metrics of a 1 ms history on ``prepared`` (and its plot data)."""
    sp = prepared.inputs.setpoint
    offset = bool(np.any(sp != 0.0))
    rope = history.rope - sp if offset else history.rope
    s = score(history.t_s, history.z_winch, rope, history.command, history.swash, prepared.window,
              prepared.inputs.plant.swash_limit)
    metrics: dict[str, Any] = {**s.as_dict(), "overshoot_m": None, "settling_time_s": None}
    if offset:
        metrics["overshoot_m"], metrics["settling_time_s"] = offset_metrics(history.t_s, history.payload, sp)
    if not keep_plot:
        return metrics, None
    mask = window_mask(history.t_s, prepared.window)
    dt = float(history.t_s[1] - history.t_s[0])
    block = max(1, int(round(PSD_BLOCK_S / dt)))
    e = (history.z_winch + rope)[mask]
    e = e[: e.size - e.size % block].reshape(-1, block).mean(axis=1)
    omega, density = welch_psd(e, dt * block)
    keep = omega <= PSD_MAX_RAD_S
    step = max(1, int(round(PLOT_STEP_S / dt)))
    plot = PlotData(history.t_s[::step].copy(), history.z_winch[::step].copy(), history.payload[::step].copy(),
                    history.swash[::step].copy(), sp[::step].copy(), omega[keep], density[keep])
    return metrics, plot


# --------------------------------------------------------------------------- runs


def run_controller(policy: Policy, prepared: Prepared, keep_plot: bool = True) -> RunRecord:
    """A classical controller's compiled closed loop on the scenario's 1 ms signals."""
    controller = policy.fresh()
    t0 = time.perf_counter()
    history = controller.run(prepared.inputs)
    wall = time.perf_counter() - t0
    metrics, plot = run_metrics(history, prepared, keep_plot)
    return RunRecord(policy, prepared, metrics, wall, plot)


def _core_signature(config: AHCConfig) -> tuple:
    from ahc_env.envs.core import observation_bounds

    return (config.n_steps, config.n_sub, config.preview_steps, config.preview_dt, config.command_scale,
            config.rope_travel_m, config.command_penalty, observation_bounds(config).tobytes())


def run_learned(policy: Policy, prepared: Sequence[Prepared], keep_plot: bool = True,
                on_record: Callable[[RunRecord], None] | None = None) -> list[RunRecord]:
    """Step ``policy.predict`` through the env core on every prepared scenario.

    Scenarios whose env shares a layout run in one :class:`AHCCore` (one row per scenario);
    a batched policy gets one ``predict`` per control step on the padded batch, any other
    policy one per row, exactly as :func:`eval.harness.run_policy_on_episode` calls it.
    """
    for p in prepared:
        check_policy_spaces(policy, p.scenario)
    configs = [p.scenario.config(p.scored_s, **policy.env_kwargs) for p in prepared]
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(configs):
        groups.setdefault(_core_signature(c), []).append(i)
    chunk = PREDICT_BATCH if policy.batched else 64
    records: list[RunRecord | None] = [None] * len(prepared)
    for members in groups.values():
        for start in range(0, len(members), chunk):
            idx = members[start:start + chunk]
            episodes = [_episode_for(prepared[i], configs[i]) for i in idx]
            histories, wall = _drive(policy, configs[idx[0]], episodes, [prepared[i].z_winch for i in idx])
            for i, h in zip(idx, histories):
                metrics, plot = run_metrics(h, prepared[i], keep_plot)
                records[i] = RunRecord(policy, prepared[i], metrics, wall / len(idx), plot)
                if on_record:
                    on_record(records[i])
    return [r for r in records if r is not None]


def _episode_for(prepared: Prepared, config: AHCConfig) -> Episode:
    """The episode of ``prepared`` as the env with ``config`` (the policy's interface) draws it."""
    base = prepared.scenario.config(prepared.scored_s)
    same = all(getattr(config, f) == getattr(base, f) for f in ("control_dt", "sim_dt", "episode_s", "preview_steps",
                                                                 "preview_dt", "record_s"))
    if same:  # the interface arguments that differ (command scale, penalty) do not enter the draw
        return prepared.episode
    return draw_episode(config, eval_seed(prepared.seed))


def _drive(policy: Policy, config: AHCConfig, episodes: list[Episode],
           z_winch: Sequence[np.ndarray | None] | None = None) -> tuple[list[LoopHistory], float]:
    m = len(episodes)
    core = AHCCore(config, m)
    for i, ep in enumerate(episodes):
        core.load_episode(i, ep)
    n, n_sub = config.n_steps, config.n_sub
    size = n * n_sub + 1
    rope, swash, command = np.empty((m, size)), np.empty((m, size)), np.empty((m, size))
    obj = policy.obj
    t0 = time.perf_counter()
    if policy.batched:
        width = max(PREDICT_BATCH, m)
        buf = np.zeros((width, core.obs.shape[1]), dtype=np.float32)
        state, starts = None, np.ones(width, dtype=bool)
        for k in range(n):
            buf[:m] = core.obs
            action, state = obj.predict(buf, state=state, episode_start=starts, deterministic=True)
            starts = np.zeros(width, dtype=bool)
            a = np.asarray(action, dtype=np.float64)
            if a.shape not in ((width, 1), (width,)):
                raise ValueError(f"policy {policy.name!r} returned actions of shape {a.shape} for a batch of "
                                 f"{width} observations; expected ({width}, 1)")
            core.step(check_action(a.reshape(width)[:m], ((m,),)))
            block = slice(k * n_sub, (k + 1) * n_sub)
            rope[:, block], swash[:, block], command[:, block] = np.moveaxis(core.substeps, 2, 0)
    else:
        states: list[Any] = [None] * m
        start = np.ones(1, dtype=bool)
        actions = np.empty(m)
        for k in range(n):
            for i in range(m):
                action, states[i] = obj.predict(core.obs[i].copy(), state=states[i], episode_start=start,
                                                deterministic=True)
                actions[i] = check_action(np.asarray(action, dtype=np.float64).reshape(-1), ((1,),))[0]
            start = np.zeros(1, dtype=bool)
            core.step(actions)
            block = slice(k * n_sub, (k + 1) * n_sub)
            rope[:, block], swash[:, block], command[:, block] = np.moveaxis(core.substeps, 2, 0)
    wall = time.perf_counter() - t0
    rope[:, -1], swash[:, -1], command[:, -1] = core.x[:, 3], core.x[:, 0], command[:, -2]
    t = np.arange(size) * config.sim_dt
    out = []
    for i, ep in enumerate(episodes):
        z = z_winch[i] if z_winch is not None and z_winch[i] is not None and z_winch[i].size == size else None
        if z is None:
            z = ep.net_heave.evaluate(t)
        out.append(LoopHistory(t, z, rope[i], command[i], swash[i]))
    return out, wall


# --------------------------------------------------------------------------- the suite


@dataclass
class SuiteResult:
    """Every record of a suite run, in order, with the suite's id and timing."""

    suite_id: str
    records: list[RunRecord]
    wall_s: float
    prepare_s: float
    policies: list[Policy]
    scenarios: list[Scenario]

    def rows(self) -> list[dict[str, Any]]:
        return [r.row() for r in self.records]


def run_suite(policy_specs: Sequence[str | Policy], scenario_names: Sequence[str] | None = None,
              seed: int = 0, scored_s: float = 1000.0, overrides: dict[str, Any] | None = None,
              db: Any = None, keep_plot: bool = True,
              progress: Callable[[str, int], None] | None = None, jobs: int = 1) -> SuiteResult:
    """Score every policy on every scenario, writing each run to ``db`` as soon as it is done.

    Parameters
    ----------
    policy_specs : sequence of str or Policy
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
    """
    t0 = time.perf_counter()
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    scenarios = resolve_scenarios(scenario_names, **given)
    policies = [p if isinstance(p, Policy) else resolve_policy(p) for p in policy_specs]
    seen: set[str] = set()
    for p in policies:
        if p.name in seen:
            raise ValueError(f"policy {p.name!r} is given twice")
        seen.add(p.name)
        if not p.is_controller:
            for sc in scenarios:
                check_policy_spaces(p, sc)
    suite_id = uuid.uuid4().hex[:12]

    def note(text: str, advance: int = 0) -> None:
        if progress:
            progress(text, advance)

    prepared = prepare(scenarios, seed, scored_s, given, note)
    prepare_s = time.perf_counter() - t0
    records: list[RunRecord] = []

    def keep(record: RunRecord) -> None:
        record.suite_id = suite_id
        if db is not None:
            db.insert_run(record.row(), (record.plot.omega, record.plot.psd) if record.plot else None)
        records.append(record)

    offload = [p for p in policies if p.is_controller and p.knowledge == "oracle"] if jobs > 1 else []
    worker = _Worker(offload, prepared, keep_plot) if offload and _can_fork() else None

    def collect(block: bool = False) -> None:
        if worker is not None:
            for record in worker.results(block):
                keep(record)
                note(f"{record.policy.name} / {record.prepared.scenario.name}", 1)

    for p in policies:
        if worker is not None and any(p is q for q in offload):
            continue
        if p.is_controller:
            for pr in prepared:
                collect()
                note(f"{p.name} / {pr.scenario.name}")
                keep(run_controller(p, pr, keep_plot))
                note(f"{p.name} / {pr.scenario.name}", 1)
        else:
            note(f"{p.name} / {len(prepared)} scenarios (batched)")

            def done(record: RunRecord, _p: Policy = p) -> None:
                keep(record)
                note(f"{_p.name} / {record.prepared.scenario.name}", 1)

            run_learned(p, prepared, keep_plot, done)
            collect()
    if worker is not None:
        note(f"{', '.join(p.name for p in offload)} (worker)")
        collect(block=True)
    order = {(p.name, pr.scenario.name): i for i, (p, pr) in
             enumerate((p, pr) for p in policies for pr in prepared)}
    records.sort(key=lambda r: order[(r.policy.name, r.prepared.scenario.name)])
    return SuiteResult(suite_id, records, time.perf_counter() - t0, prepare_s, policies, scenarios)


def _can_fork() -> bool:
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods()


class _Worker:
    """A forked process running some controllers over the prepared scenarios.

    Forking shares the prepared 1 ms signals with the worker without copying them; it sends
    back each run's metrics and plot data (small) through a pipe and exits if this process dies.
    """

    def __init__(self, policies: list[Policy], prepared: list[Prepared], keep_plot: bool) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        self.policies, self.prepared = policies, prepared
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_worker_main, args=(policies, prepared, keep_plot, send, os.getpid()),
                                 daemon=True)
        self._proc.start()
        send.close()
        self._left = len(policies) * len(prepared)

    def results(self, block: bool = False) -> Iterator[RunRecord]:
        while self._left and (block or self._recv.poll()):
            try:
                msg = self._recv.recv()
            except EOFError:
                self._proc.join(5)
                raise RuntimeError(f"the suite's worker process died (exit code {self._proc.exitcode})") from None
            if msg[0] == "error":
                self._proc.join(5)
                raise RuntimeError(f"the suite's worker process failed:\n{msg[1]}")
            _, j, i, metrics, wall, plot = msg
            self._left -= 1
            yield RunRecord(self.policies[j], self.prepared[i], metrics, wall, plot)
        if not self._left:
            self._proc.join(30)


def _worker_main(policies: list[Policy], prepared: list[Prepared], keep_plot: bool, send: Any, parent: int) -> None:
    import traceback

    try:
        for j, p in enumerate(policies):
            for i, pr in enumerate(prepared):
                if os.getppid() != parent:
                    return
                r = run_controller(p, pr, keep_plot)
                send.send(("done", j, i, r.metrics, r.sim_wall_s, r.plot))
    except (BrokenPipeError, KeyboardInterrupt):
        return
    except BaseException:
        try:
            send.send(("error", traceback.format_exc()))
        except BrokenPipeError:
            pass


def suite_units(n_policies: int, n_scenarios: int) -> int:
    """Units of progress of a suite: one per scenario's signals and one per run."""
    return n_scenarios * (1 + n_policies)


def run_one(policy_spec: str | Policy, scenario: Scenario, seed: int = 0, scored_s: float = 1000.0,
            overrides: dict[str, Any] | None = None, keep_plot: bool = False) -> RunRecord:
    """One policy on one (already resolved) scenario, through the suite's own path."""
    policy = policy_spec if isinstance(policy_spec, Policy) else resolve_policy(policy_spec)
    prepared = prepare([scenario], seed, scored_s, overrides)
    if policy.is_controller:
        return run_controller(policy, prepared[0], keep_plot)
    return run_learned(policy, prepared, keep_plot)[0]


__all__ = ["SUITE", "Prepared", "PlotData", "RunRecord", "SuiteResult", "offset_metrics", "prepare",
           "resolve_scenarios", "run_controller", "run_learned", "run_metrics", "run_one", "run_suite",
           "suite_units"]
