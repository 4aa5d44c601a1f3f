"""Score any policy on a scenario: one plant, one set of signals, one metric.

Classical controllers (:class:`baselines.base.Controller`) run their compiled closed loop on the
scenario's signals at the plant step (``run(LoopInputs)``). Any other policy (an SB3 agent, a
user's object with ``predict``) is stepped through the env's own core on the very same episode,
and the plant is read at every plant step. Both give a :class:`~baselines.base.LoopHistory`
scored by :func:`ahc_env.metrics.score`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ahc_env.envs.ahc_env import check_action
from ahc_env.envs.core import AHCCore
from ahc_env.envs.episode import Episode
from ahc_env.metrics import Score, score
from baselines.base import Controller, LoopHistory, LoopInputs, episode_loop_inputs
from eval.scenarios import Scenario


@dataclass
class RunResult:
    """One policy on one scenario and seed."""

    policy: str
    scenario: str
    seed: int | None
    duration_s: float
    control_dt: float
    knowledge: str
    score: Score
    sim_wall_s: float
    history: LoopHistory = field(repr=False)
    window_s: tuple[float, float] = (60.0, 1060.0)

    def as_dict(self) -> dict[str, Any]:
        """The JSON row of ``ahc-eval run`` (no histories)."""
        return {
            "policy": self.policy, "scenario": self.scenario, "seed": self.seed,
            "duration_s": self.duration_s, "control_dt": self.control_dt, "knowledge": self.knowledge,
            "window_s": list(self.window_s), **self.score.as_dict(), "sim_wall_s": self.sim_wall_s,
        }


def run_controller_on_inputs(controller: Controller, inputs: LoopInputs, window_s: tuple[float, float],
                             scenario: str, seed: int | None) -> RunResult:
    """Run a classical controller's closed loop on prepared signals and score it."""
    t0 = time.perf_counter()
    history = controller.run(inputs)
    wall = time.perf_counter() - t0
    s = score(history.t_s, history.z_winch, history.rope, history.command, history.swash, window_s,
              inputs.winch.swash_limit)
    return RunResult(controller.name, scenario, seed,
                     window_s[1] - window_s[0], controller.control_dt, controller.knowledge, s, wall,
                     history, window_s)


def run_policy_on_episode(policy: Any, episode: Episode, scenario: Scenario, scored_s: float,
                          agent_kwargs: dict[str, Any] | None = None) -> tuple[LoopHistory, float]:
    """Step ``policy.predict`` through the env core on ``episode``; record every plant step.

    ``agent_kwargs`` are the env arguments the policy was trained with (``control_dt``,
    ``preview_steps``, ``command_scale`` ...); the scenario's condition overrides none of them.
    """
    config = scenario.config(scored_s, **(agent_kwargs or {}))
    core = AHCCore(config, 1)
    core.load_episode(0, episode)
    n, n_sub = config.n_steps, config.n_sub
    size = n * n_sub + 1
    rope, swash, command = np.empty(size), np.empty(size), np.empty(size)
    state, start = None, np.ones(1, dtype=bool)
    t0 = time.perf_counter()
    for k in range(n):
        action, state = policy.predict(core.obs[0].copy(), state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        core.step(check_action(np.asarray(action, dtype=np.float64).reshape(-1), ((1,),)))
        block = slice(k * n_sub, (k + 1) * n_sub)
        rope[block], swash[block], command[block] = core.substeps[0].T
    wall = time.perf_counter() - t0
    rope[-1], swash[-1], command[-1] = core.x[0, 3], core.x[0, 0], command[-2]
    t = np.arange(size) * config.sim_dt
    z = episode.net_heave.evaluate(t)
    return LoopHistory(t, z, rope, command, swash), wall


def run(policy: Any, scenario: Scenario, seed: int = 0, scored_s: float = 1000.0,
        name: str | None = None, agent_kwargs: dict[str, Any] | None = None,
        knowledge: str | None = None) -> RunResult:
    """Score ``policy`` on ``scenario`` with evaluation seed ``seed`` over ``scored_s`` seconds.

    The run starts at rest at t = 0 and is scored over [60, 60 + scored_s) s (SPEC section 3).
    """
    window = scenario.window(scored_s)
    episode = scenario.episode(seed, scored_s)
    if isinstance(policy, Controller):
        inputs = episode_loop_inputs(episode, scenario.config(scored_s).sim_dt, window[1])
        result = run_controller_on_inputs(policy, inputs, window, scenario.name, seed)
        if name:
            result.policy = name
        return result
    history, wall = run_policy_on_episode(policy, episode, scenario, scored_s, agent_kwargs)
    s = score(history.t_s, history.z_winch, history.rope, history.command, history.swash, window,
              episode.winch.swash_limit)
    control_dt = float((agent_kwargs or {}).get("control_dt", 0.05))
    return RunResult(name or type(policy).__name__, scenario.name, seed, scored_s, control_dt,
                     knowledge or getattr(policy, "knowledge", "causal"), s, wall, history, window)
