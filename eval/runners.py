"""Run one policy on prepared signals and record the result: the one run path.

- :func:`run_controller`: a classical controller's compiled closed loop
  (:meth:`baselines.base.Controller.run`) on a run's 1 ms :class:`~baselines.base.LoopInputs`
  (a scenario's, or bare records such as the study authors', with a window);
- :func:`run_learned` / :func:`drive`: any ``predict`` policy (an SB3 agent, a user's object)
  stepped through the env core (:class:`~ahc_env.envs.core.AHCCore`), all episodes of one layout
  in one batched core, one ``predict`` call per control step on the batch padded to
  :data:`eval.policies.PREDICT_BATCH` rows so that an agent's action in one episode does not
  depend on which others share the batch (bit for bit; a single row gives actions that differ
  in the 9th digit);
- :class:`RunRecord`: the one result type (leaderboard row, score, plot data, optionally the
  history), scored by :func:`eval.metrics.run_metrics`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

import ahc_env
from ahc_env.envs.ahc_env import check_action
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import AHCCore, observation_bounds
from ahc_env.envs.episode import Episode, draw_episode
from ahc_env.metrics import WARMUP_S, Score
from baselines.base import LoopHistory, LoopInputs
from eval.metrics import PlotData, run_metrics
from eval.policies import PREDICT_BATCH, PolicyEntry, check_policy_spaces
from eval.scenarios import Scenario, eval_seed

_SCORE_FIELDS = tuple(f.name for f in fields(Score))


@dataclass(eq=False)
class Prepared:
    """A run's signals for one seed and duration, shared by every policy.

    ``episode`` is ``None`` for bare records (the study authors' histories): only a classical
    controller runs on those. ``seed`` is ``None`` when no evaluation seed drew them.
    """

    scenario: Scenario
    seed: int | None
    scored_s: float
    overrides: dict[str, Any]
    episode: Episode | None
    inputs: LoopInputs = field(repr=False)
    #: ``z_winch`` at every plant instant, exactly ``episode.net_heave.evaluate(t)``.
    z_winch: np.ndarray | None = field(repr=False, default=None)

    @classmethod
    def records(cls, inputs: LoopInputs, scenario: Scenario, scored_s: float) -> Prepared:
        """Bare loop inputs (records no scenario draws), scored as ``scenario`` over ``scored_s``."""
        return cls(scenario, None, float(scored_s), {}, None, inputs)

    @property
    def window(self) -> tuple[float, float]:
        return self.scenario.window(self.scored_s)


@dataclass(eq=False)
class RunRecord:
    """One policy on one prepared run: the leaderboard row, the score, the plot data."""

    policy: PolicyEntry
    prepared: Prepared
    metrics: dict[str, float | None]
    sim_wall_s: float
    plot: PlotData | None = None
    suite_id: str = ""
    history: LoopHistory | None = field(repr=False, default=None)

    @property
    def score(self) -> Score:
        """The :class:`~ahc_env.metrics.Score` part of the metrics."""
        return Score(**{k: self.metrics[k] for k in _SCORE_FIELDS})

    @property
    def scenario(self) -> str:
        return self.prepared.scenario.name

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
        """The JSON row of ``ahc-eval run`` (no histories)."""
        r = self.row()
        return {"policy": r["policy"], "scenario": r["scenario"], "seed": r["seed"], "duration_s": r["duration_s"],
                "control_dt": r["control_dt"], "knowledge": r["knowledge"], "preview_s": r["preview_s"],
                "window_s": list(self.prepared.window), **self.metrics, "sim_wall_s": self.sim_wall_s,
                "agent_sha256": r["agent_sha256"], "package_version": r["package_version"]}

    as_dict = run_row


def record_run(policy: PolicyEntry, prepared: Prepared, history: LoopHistory, wall_s: float,
               keep_plot: bool = True, keep_history: bool = False) -> RunRecord:
    """Score ``history`` (a run of ``policy`` on ``prepared``) into a :class:`RunRecord`."""
    metrics, plot = run_metrics(history, prepared.inputs.setpoint, prepared.window,
                                prepared.inputs.plant.swash_limit, keep_plot)
    return RunRecord(policy, prepared, metrics, wall_s, plot, history=history if keep_history else None)


def run_controller(policy: PolicyEntry, prepared: Prepared, keep_plot: bool = True,
                   keep_history: bool = False) -> RunRecord:
    """A classical controller's compiled closed loop on the run's 1 ms signals."""
    controller = policy.fresh()
    t0 = time.perf_counter()
    history = controller.run(prepared.inputs)
    wall = time.perf_counter() - t0
    return record_run(policy, prepared, history, wall, keep_plot, keep_history)


def core_signature(config: AHCConfig) -> tuple:
    """What must agree for two episodes to share one :class:`AHCCore` (and, the motion sensor, one
    policy: a policy with ``for_config`` may run differently per sensor)."""
    return (config.n_steps, config.n_sub, config.preview_steps, config.preview_dt, config.preview, config.command_scale,
            config.rope_travel_m, config.command_penalty, observation_bounds(config).tobytes(), config.mru)


def run_learned(policy: PolicyEntry, prepared: Sequence[Prepared], keep_plot: bool = True,
                on_record: Callable[[RunRecord], None] | None = None, keep_history: bool = False) -> list[RunRecord]:
    """Step ``policy.predict`` through the env core on every prepared scenario.

    Scenarios whose env shares a layout run in one :class:`AHCCore` (one row per scenario);
    a batched policy gets one ``predict`` per control step on the padded batch, any other
    policy one per row (see :func:`drive`).
    """
    for p in prepared:
        if p.episode is None:
            raise ValueError(f"policy {policy.name!r} is not a classical controller; it runs on a scenario's "
                             "episode, not on bare records")
        check_policy_spaces(policy, p.scenario)
    configs = [p.scenario.config(p.scored_s, **policy.env_kwargs) for p in prepared]
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(configs):
        groups.setdefault(core_signature(c), []).append(i)
    chunk = PREDICT_BATCH if policy.batched else 64
    records: list[RunRecord | None] = [None] * len(prepared)
    for members in groups.values():
        for start in range(0, len(members), chunk):
            idx = members[start:start + chunk]
            episodes = [_episode_for(prepared[i], configs[i]) for i in idx]
            histories, wall = drive(policy, configs[idx[0]], episodes, [prepared[i].z_winch for i in idx])
            for i, h in zip(idx, histories):
                records[i] = record_run(policy, prepared[i], h, wall / len(idx), keep_plot, keep_history)
                if on_record:
                    on_record(records[i])
    return [r for r in records if r is not None]


def _episode_for(prepared: Prepared, config: AHCConfig) -> Episode:
    """The episode of ``prepared`` as the env with ``config`` (the policy's interface) draws it."""
    base = prepared.scenario.config(prepared.scored_s)
    same = all(getattr(config, f) == getattr(base, f) for f in ("control_dt", "sim_dt", "episode_s", "preview_steps",
                                                                 "preview_dt", "preview", "record_s", "mru_band_rad_s",
                                                                 "mru_gain_window_s", "mru_history_s"))
    if same:  # the interface arguments that differ (command scale, penalty) do not enter the draw
        return prepared.episode
    return draw_episode(config, eval_seed(prepared.seed))


def drive(policy: PolicyEntry, config: AHCConfig, episodes: Sequence[Episode],
          z_winch: Sequence[np.ndarray | None] | None = None) -> tuple[list[LoopHistory], float]:
    """Step ``policy`` through one :class:`AHCCore` holding ``episodes`` (drawn with ``config``).

    Returns each episode's 1 ms :class:`~baselines.base.LoopHistory` and the wall time of the
    stepping, s. ``z_winch`` (optional, per episode) is the net heave at every plant instant
    when the caller has it already (exactly ``episode.net_heave.evaluate(t)``).
    """
    m = len(episodes)
    # A policy per sensing configuration resolves here (e.g. a residual agent's correction
    # restricted to one motion sensor); ``config`` is the env's, shared by every episode.
    resolve = getattr(policy.obj, "for_config", None)
    obj = resolve(config) if callable(resolve) else policy.obj
    core = AHCCore(config, m)
    for i, ep in enumerate(episodes):
        core.load_episode(i, ep)
    n, n_sub = config.n_steps, config.n_sub
    size = n * n_sub + 1
    rope, swash, command = np.empty((m, size)), np.empty((m, size)), np.empty((m, size))
    t0 = time.perf_counter()
    if policy.batched:
        width = max(PREDICT_BATCH, m)
        buf = np.zeros((width, core.obs.shape[1]), dtype=np.float32)
        state, starts = None, np.ones(width, dtype=bool)
        for k in range(n):
            buf[:m] = core.obs
            action, state = _predict(policy, obj, buf, state, starts)
            starts = np.zeros(width, dtype=bool)
            a = _checked(policy, action, ((width, 1), (width,)))
            core.step(a[:m])
            block = slice(k * n_sub, (k + 1) * n_sub)
            rope[:, block], swash[:, block], command[:, block] = np.moveaxis(core.substeps, 2, 0)
    else:
        states: list[Any] = [None] * m
        start = np.ones(1, dtype=bool)
        actions = np.empty(m)
        for k in range(n):
            for i in range(m):
                action, states[i] = _predict(policy, obj, core.obs[i].copy(), states[i], start)
                actions[i] = _checked(policy, action, ((1,), (), (1, 1)))[0]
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


def _predict(policy: PolicyEntry, obj: Any, obs: np.ndarray, state: Any, starts: np.ndarray) -> tuple[Any, Any]:
    """``obj.predict`` (``policy``'s object); a policy that raises is a bad input named in one line, not a traceback."""
    try:
        out = obj.predict(obs, state=state, episode_start=starts, deterministic=True)
    except Exception as exc:  # the user's code: any exception it raises is reported, not ours
        raise ValueError(f"policy {policy.name!r}: predict raised {type(exc).__name__}: {exc}") from None
    if not (isinstance(out, tuple) and len(out) == 2):
        raise ValueError(f"policy {policy.name!r}: predict must return (action, state), got {type(out).__name__}")
    return out


def _checked(policy: PolicyEntry, action: Any, shapes: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """:func:`~ahc_env.envs.ahc_env.check_action` on the raw action (text such as ``"0.5"`` is refused,
    not converted), the error naming the policy."""
    try:
        return check_action(action, shapes)
    except ValueError as exc:
        raise ValueError(f"policy {policy.name!r} returned a bad action: {exc}") from None


#: Bytes the suite holds per scenario per 1 ms plant sample (its prepared loop inputs, the
#: reference and the net-heave record) and, for the learned policies' batched runs, per scenario
#: per sample again (their episodes and histories), with a fixed part for one run's temporaries
#: and the imports: rounded up from tracemalloc peaks of ``run_suite`` (tests check the bound).
PREPARED_BYTES_PER_SAMPLE = 128
LEARNED_BYTES_PER_SAMPLE = 128
FIXED_BYTES = 64 * 2**20


def estimated_suite_bytes(n_scenarios: int, scored_s: float, learned: bool, sim_dt_s: float = 1e-3,
                          warmup_s: float = WARMUP_S) -> int:
    """Upper estimate of the memory a suite of ``n_scenarios`` scored over ``scored_s`` seconds
    (after the ``warmup_s`` start-up) needs for its 1 ms signals, bytes; ``learned``: some
    policy runs through the env core."""
    n = (float(warmup_s) + float(scored_s)) / float(sim_dt_s) + 1.0
    per = PREPARED_BYTES_PER_SAMPLE + (LEARNED_BYTES_PER_SAMPLE if learned else 0)
    return int(min(n * (n_scenarios + 1) * per + FIXED_BYTES, 2.0**62))


def physical_memory_bytes() -> int | None:
    """This machine's RAM, bytes (``None`` where the platform does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def check_suite_memory(n_scenarios: int, scored_s: float, learned: bool) -> None:
    """``ValueError`` with the figures when the suite's signals cannot fit this machine's memory."""
    need, have = estimated_suite_bytes(n_scenarios, scored_s, learned), physical_memory_bytes()
    if have is not None and need > have:
        raise ValueError(f"--duration {scored_s:g} s on {n_scenarios} scenario(s) needs about {need / 2**30:.3g} GiB "
                         f"for the 1 ms signals, more than this machine's {have / 2**30:.3g} GiB of memory; "
                         "give a shorter --duration or fewer --scenarios")


__all__ = ["Prepared", "RunRecord", "check_suite_memory", "core_signature", "drive", "estimated_suite_bytes",
           "physical_memory_bytes", "record_run", "run_controller", "run_learned"]
