"""Score one policy on one scenario: the convenience entry point over :mod:`eval.suite`.

Every run, here and in the suite, takes one path: the scenario's signals are prepared once
(:func:`eval.suite.prepare`); classical controllers (:class:`baselines.base.Controller`) run
their compiled closed loop on them at the plant step; any other policy (an SB3 agent, a user's
object with ``predict``) is stepped through the env's own core on the same episode, drawn with
the policy's interface (control period, preview). Both are scored by
:func:`eval.suite.run_metrics` on :func:`ahc_env.metrics.score`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from typing import Any

from ahc_env.metrics import Score, score
from baselines.base import Controller, LoopHistory, LoopInputs
from eval.policies import as_policy
from eval.scenarios import Scenario
from eval.suite import run_one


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
    history: LoopHistory | None = field(repr=False, default=None)
    window_s: tuple[float, float] = (60.0, 1060.0)
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The JSON row of ``ahc-eval run`` (no histories)."""
        return {
            "policy": self.policy, "scenario": self.scenario, "seed": self.seed,
            "duration_s": self.duration_s, "control_dt": self.control_dt, "knowledge": self.knowledge,
            "window_s": list(self.window_s), **self.score.as_dict(), **self.extra, "sim_wall_s": self.sim_wall_s,
        }


def run_controller_on_inputs(controller: Controller, inputs: LoopInputs, window_s: tuple[float, float],
                             scenario: str, seed: int | None) -> RunResult:
    """Run a classical controller's closed loop on prepared signals (e.g. the study authors'
    records, which no scenario draws) and score it."""
    t0 = time.perf_counter()
    history = controller.run(inputs)
    wall = time.perf_counter() - t0
    s = score(history.t_s, history.z_winch, history.rope - inputs.setpoint, history.command, history.swash,
              window_s, inputs.plant.swash_limit)
    return RunResult(controller.name, scenario, seed, window_s[1] - window_s[0], controller.control_dt,
                     controller.knowledge, s, wall, history, window_s)


def run(policy: Any, scenario: Scenario, seed: int = 0, scored_s: float = 1000.0,
        name: str | None = None, agent_kwargs: dict[str, Any] | None = None,
        knowledge: str | None = None) -> RunResult:
    """Score ``policy`` on ``scenario`` with evaluation seed ``seed`` over ``scored_s`` seconds.

    ``policy`` is a controller, a loaded agent or any object with ``predict``; ``agent_kwargs``
    are the env arguments it was trained with (by default its own ``env_kwargs``). The run
    starts at rest at t = 0 and is scored over [60, 60 + scored_s) s (SPEC section 3).
    """
    wrapped = as_policy(policy, name=name, env_kwargs=agent_kwargs, knowledge=knowledge)
    record = run_one(wrapped, scenario, seed, scored_s)
    score_fields = {f.name for f in fields(Score)}
    s = Score(**{k: record.metrics[k] for k in score_fields})
    extra = {k: v for k, v in record.metrics.items() if k not in score_fields}
    return RunResult(wrapped.name, scenario.name, seed, scored_s, wrapped.control_dt, wrapped.knowledge, s,
                     record.sim_wall_s, None, scenario.window(scored_s), extra)
