"""What every policy is, classical or learned: the ``predict`` protocol and the knowledge classes.

This module is neutral ground: the env, the baselines, training and evaluation all import it, and
it imports none of them.

Knowledge classes (SPEC section 6, DESIGN "truth, measurement, model"):

``causal``
    Measurements up to now (the env's observation; a motion predictor fed by them stays causal).
``preview``
    The true future reference over ``preview_s`` (a real vessel would need a predictor for it).
``oracle``
    The whole record and the scenario's true plant and sensors: the physical limit.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

#: The knowledge classes, from least to most informed (the leaderboard's order).
KNOWLEDGE = ("causal", "preview", "oracle")


@runtime_checkable
class Policy(Protocol):
    """What the harness needs of any policy (SB3 agents satisfy it as they are)."""

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]: ...


def check_knowledge(value: Any, who: str) -> str:
    """``value`` as one of :data:`KNOWLEDGE` (case-insensitive); ``ValueError`` naming ``who``."""
    k = str(value).lower()
    if k not in KNOWLEDGE:
        raise ValueError(f"{who} declares knowledge {value!r}; it must be one of {', '.join(KNOWLEDGE)}")
    return k
