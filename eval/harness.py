"""Score one policy on one scenario: the convenience entry point over :mod:`eval.suite`.

Every run, here and in the suite, takes one path: the scenario's signals are prepared once
(:func:`eval.suite.prepare`) and the policy runs through :mod:`eval.runners` (a classical
controller's compiled closed loop at the plant step; any other policy stepped through the env's
own core on the same episode, drawn with the policy's interface), scored by
:func:`eval.metrics.run_metrics` on :func:`ahc_env.metrics.score`.
"""

from __future__ import annotations

from typing import Any

from ahc_env.metrics import SCORED_S
from eval.policies import as_policy
from eval.runners import RunRecord
from eval.scenarios import Scenario
from eval.suite import run_one


def run(policy: Any, scenario: Scenario, seed: int = 0, scored_s: float = SCORED_S,
        name: str | None = None, agent_kwargs: dict[str, Any] | None = None,
        knowledge: str | None = None) -> RunRecord:
    """Score ``policy`` on ``scenario`` with evaluation seed ``seed`` over ``scored_s`` seconds.

    ``policy`` is a controller, a loaded agent or any object with ``predict``; ``agent_kwargs``
    are the env arguments it was trained with (by default its own ``env_kwargs``). The run
    starts at rest at t = 0 and is scored over :func:`ahc_env.metrics.score_window` (SPEC
    section 3). ``result.score`` is its :class:`~ahc_env.metrics.Score`.
    """
    wrapped = as_policy(policy, name=name, env_kwargs=agent_kwargs, knowledge=knowledge)
    return run_one(wrapped, scenario, seed, scored_s)


__all__ = ["run"]
