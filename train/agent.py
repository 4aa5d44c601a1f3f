"""Trained agents as policies the leaderboard can score: an SB3 zip plus a JSON card.

An agent is ``NAME.zip`` (the SB3 model) beside ``NAME.json``, its card::

    {"algo": "sac", "env_id": "AHC-v0",
     "env_kwargs": {"control_dt": 0.05, "preview_steps": 0, ...},   # what it was trained with
     "knowledge": "causal", "preview_s": 0.0,
     "obs_normalization": {"mean": [...], "var": [...], "clip": 10.0, "epsilon": 1e-8} | null,
     "training": {"command": "...", "timesteps": N, "wall_s": S, "seed": S, ...}}

The observation statistics of SB3's ``VecNormalize`` live in the card, so evaluation applies
exactly the normalisation the agent was trained with, with no pickle involved.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Where the shipped agents live.
AGENTS_DIR = Path(__file__).resolve().parent / "agents"
ALGOS = ("ppo", "sac", "td3", "a2c", "ddpg")


def shipped_agents() -> dict[str, Path]:
    """Name -> zip path of every agent shipped with the package."""
    if not AGENTS_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(AGENTS_DIR.glob("*.zip")) if p.with_suffix(".json").exists()}


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file (the leaderboard stores it to tell agent versions apart)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class Agent:
    """A loaded SB3 model with its card; ``predict`` has SB3's signature.

    Attributes
    ----------
    name, algo : str
    knowledge : str
        ``causal`` or ``preview``.
    env_kwargs : dict
        ``AHC-v0`` arguments the agent was trained with (its control period, preview,
        command scale); the leaderboard builds its env from them plus the scenario's condition.
    path : Path
        The zip file; ``sha256`` its hash.
    """

    name: str
    algo: str
    model: Any = field(repr=False)
    knowledge: str
    env_kwargs: dict[str, Any]
    path: Path
    sha256: str
    card: dict[str, Any] = field(repr=False, default_factory=dict)
    _mean: np.ndarray | None = field(repr=False, default=None)
    _scale: np.ndarray | None = field(repr=False, default=None)
    _clip: float = field(repr=False, default=np.inf)

    @property
    def control_dt(self) -> float:
        return float(self.env_kwargs.get("control_dt", 0.05))

    @property
    def preview_s(self) -> float:
        return float(self.env_kwargs.get("preview_steps", 0)) * float(self.env_kwargs.get("preview_dt", 0.5))

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """The observation as the network saw it in training."""
        if self._mean is None:
            return observation
        return np.clip((observation - self._mean) / self._scale, -self._clip, self._clip).astype(np.float32)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.model.predict(self.normalize(np.asarray(observation, dtype=np.float32)), state=state,
                                  episode_start=episode_start, deterministic=deterministic)


def _algo_class(algo: str):
    import stable_baselines3 as sb3

    key = algo.lower()
    if key not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    return getattr(sb3, key.upper())


def load_agent(spec: str | os.PathLike[str], algo: str | None = None) -> Agent:
    """Load a shipped agent by name (``"sac"``), a zip path, or ``"ALGO:PATH.zip"``.

    A zip without a card is taken as trained on the default ``AHC-v0`` (causal, no
    normalisation); ``algo`` (or the ``ALGO:`` prefix) names its algorithm then.
    """
    text = os.fspath(spec)
    shipped = shipped_agents()
    if text in shipped:
        path = shipped[text]
    else:
        if ":" in text and text.split(":", 1)[0].lower() in ALGOS:
            algo, text = text.split(":", 1)
        path = Path(text)
        if not path.exists():
            known = ", ".join(shipped) or "none"
            raise ValueError(f"no agent {text!r}: not a shipped agent ({known}) and no such file")
    card_path = path.with_suffix(".json")
    card: dict[str, Any] = {}
    if card_path.exists():
        try:
            card = json.loads(card_path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"agent card {card_path} is not valid JSON: {exc}") from None
    algo = (card.get("algo") or algo or "").lower()
    if not algo:
        raise ValueError(f"agent {path} has no card; name its algorithm as ALGO:{path} (ALGO one of {', '.join(ALGOS)})")
    model = _algo_class(algo).load(path, device="cpu")
    norm = card.get("obs_normalization")
    mean = scale = None
    clip = np.inf
    if norm:
        mean = np.asarray(norm["mean"], dtype=np.float64)
        var = np.asarray(norm["var"], dtype=np.float64)
        # A component constant in training (the setpoint, when no offset was trained) was always
        # 0 after normalisation; unit scale keeps it finite instead of a clipped +-clip when it moves.
        scale = np.where(var > 1e-10, np.sqrt(var + float(norm.get("epsilon", 1e-8))), 1.0)
        clip = float(norm.get("clip", np.inf))
    return Agent(name=card.get("name", path.stem), algo=algo, model=model,
                 knowledge=card.get("knowledge", "causal"), env_kwargs=dict(card.get("env_kwargs", {})),
                 path=path, sha256=file_sha256(path), card=card, _mean=mean, _scale=scale, _clip=clip)


def check_spaces(agent: Agent, observation_space: Any, action_space: Any) -> None:
    """Raise ValueError naming what differs between the agent's spaces and the env's."""
    problems = space_mismatches(agent.model, observation_space, action_space, "agent")
    if problems:
        raise ValueError(f"agent {agent.name!r} does not fit this env: " + "; ".join(problems))


def space_mismatches(model: Any, observation_space: Any, action_space: Any, who: str = "model") -> list[str]:
    """What differs between an SB3 model's spaces and an env's (empty when they fit)."""
    problems = []
    for label, theirs, ours in (("observation", model.observation_space, observation_space),
                                ("action", model.action_space, action_space)):
        if getattr(theirs, "shape", None) != getattr(ours, "shape", None):
            problems.append(f"{label} shape {theirs.shape} ({who}) vs {ours.shape} (env)")
        elif hasattr(theirs, "low") and not (np.allclose(theirs.low, ours.low) and np.allclose(theirs.high, ours.high)):
            problems.append(f"{label} bounds differ ({who} {theirs} vs env {ours})")
    return problems
