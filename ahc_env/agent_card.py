"""Trained agents as policies anyone can run: an SB3 zip plus a JSON card.

Neutral ground between training and evaluation: ``train`` writes agents in this format and
``eval`` loads them, and neither imports the other for it.

An agent is ``NAME.zip`` (the SB3 model) beside ``NAME.json``, its card::

    {"algo": "sac", "env_id": "AHC-v0",
     "env_kwargs": {"control_dt": 0.05, "preview_steps": 0, ...},   # what it was trained with
     "knowledge": "causal", "preview_s": 0.0,
     "obs_normalization": null, "normalization": "in-policy",
     "training": {"command": "...", "timesteps": N, "wall_s": S, "seed": S, "sha256": "...",
                  "obs_stats": {"mean": [...], "var": [...], "clip": 10.0, "epsilon": 1e-8}, ...}}

A saved agent is self-contained: the observation statistics of SB3's ``VecNormalize`` are baked
into its policy (:class:`train.policies.SkipMlpExtractor`'s fixed buffers, the numbers of the one
:class:`ObsNormalizer`), so plain ``PPO.load(zip)`` fed raw ``AHC-v0`` observations acts as the
leaderboard scores it; the card says so with ``"normalization": "in-policy"`` and keeps the
statistics in ``training.obs_stats`` for ``ahc-train --resume``. An older card whose
``obs_normalization`` holds the statistics (a policy without the in-policy normaliser) still
works: :func:`load_agent` applies them through :class:`ObsNormalizer`.

Zips load through :func:`ahc_env.sb3_zip.load_sb3_zip`: nothing pickled in a zip runs unless the
caller trusts it (``trust=True``, ``--trust-agent`` on the command lines), and a shipped agent
whose file no longer matches its card's sha256 is refused unless trusted.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ahc_env.policy import check_knowledge
from ahc_env.sb3_zip import TRUST_FLAG, load_sb3_zip

#: sb3-contrib's algorithms (lower case) and their classes: ``pip install sb3-contrib`` (which
#: rl-baselines3-zoo brings); imported only when an agent of one is loaded or trained.
CONTRIB_CLASSES = {"recurrentppo": "RecurrentPPO", "tqc": "TQC", "trpo": "TRPO", "crossq": "CrossQ", "ars": "ARS"}
#: Algorithms an agent card may name (stable-baselines3 class names, lower case, then sb3-contrib's).
ALGOS = ("ppo", "sac", "td3", "a2c", "ddpg", *CONTRIB_CLASSES)
#: Below this variance a component counts as constant in training (see :class:`ObsNormalizer`).
VAR_FLOOR = 1e-10
#: The card's ``normalization`` value of an agent whose policy normalises its observations itself.
IN_POLICY = "in-policy"
#: Algorithms with a replay buffer: loaded for prediction with a one-slot buffer (not 300k).
OFF_POLICY = ("sac", "td3", "ddpg", "tqc", "crossq")


def agents_dir() -> Path:
    """Where the shipped agents live: ``train/agents/`` of the installed ``train`` package.

    Found through ``importlib.util.find_spec`` so that no training code is imported (the
    ``train`` package's ``__init__`` is not executed, and SB3/torch stay unloaded); works for
    source checkouts, editable installs and wheels alike, since the zips are package data.
    """
    spec = importlib.util.find_spec("train")
    if spec is None or not spec.submodule_search_locations:
        return Path(__file__).resolve().parents[1] / "train" / "agents"
    return Path(next(iter(spec.submodule_search_locations))) / "agents"


def shipped_agents() -> dict[str, Path]:
    """Name -> zip path of every agent shipped with the package (a zip with its card)."""
    folder = agents_dir()
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.zip")) if p.with_suffix(".json").exists()}


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file (the leaderboard stores it to tell agent versions apart)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def algo_class(algo: str) -> Any:
    """The stable-baselines3 (or sb3-contrib) class of ``algo`` (one of :data:`ALGOS`);
    ``ValueError`` otherwise, or when sb3-contrib is needed and not installed."""
    key = str(algo).lower()
    if key not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    # Lazy: importing SB3 (and torch) takes seconds, and `ahc-eval list` or a baseline-only
    # suite must not pay for it.
    if key in CONTRIB_CLASSES:
        try:
            import sb3_contrib
        except ImportError:
            raise ValueError(f"algorithm {algo!r} is sb3-contrib's: pip install sb3-contrib") from None
        return getattr(sb3_contrib, CONTRIB_CLASSES[key])
    import stable_baselines3 as sb3

    return getattr(sb3, key.upper())


def check_obs_stats(stats: Any) -> tuple[np.ndarray, np.ndarray]:
    """The ``(mean, var)`` vectors of a card's ``obs_normalization``, checked: ``ValueError``
    (one line, naming the field) unless it is a mapping with ``mean`` and ``var`` lists of
    numbers of one length, ``var`` finite and ``>= 0`` and ``mean`` finite. A negative or NaN
    variance would otherwise be taken as unit scale silently (``var > VAR_FLOOR`` is false)."""
    if not isinstance(stats, dict):
        raise ValueError(f"obs_normalization must be a mapping with 'mean' and 'var', got {type(stats).__name__}")
    missing = [k for k in ("mean", "var") if k not in stats]
    if missing:
        raise ValueError(f"obs_normalization lacks {missing[0]!r}; it needs 'mean' and 'var'")
    try:
        mean = np.asarray(stats["mean"], dtype=np.float64)
        var = np.asarray(stats["var"], dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("obs_normalization mean and var must be lists of numbers") from None
    if mean.shape != var.shape or mean.ndim != 1:
        raise ValueError(f"obs_normalization mean and var must be vectors of one length, got "
                         f"{mean.shape} and {var.shape}")
    bad = np.flatnonzero(~(np.isfinite(var) & (var >= 0)))
    if bad.size:
        raise ValueError(f"obs_normalization var must be finite and >= 0, got {var[bad].tolist()} at index "
                         f"{bad.tolist()}")
    bad = np.flatnonzero(~np.isfinite(mean))
    if bad.size:
        raise ValueError(f"obs_normalization mean must be finite, got {mean[bad].tolist()} at index {bad.tolist()}")
    return mean, var


@dataclass(frozen=True)
class ObsNormalizer:
    """SB3 ``VecNormalize`` observation statistics applied to raw observations.

    ``clip((obs - mean) / scale, -clip, clip)`` as float32, ``scale = sqrt(var + epsilon)``.
    A component constant in training (``var <= VAR_FLOOR``: the setpoint, when no offset was
    trained) was always 0 after normalisation; unit scale keeps it finite instead of a clipped
    ``+-clip`` when it moves.
    """

    mean: np.ndarray
    scale: np.ndarray
    clip: float = np.inf

    @classmethod
    def from_stats(cls, stats: dict[str, Any] | None) -> ObsNormalizer | None:
        """The normaliser of a card's ``obs_normalization`` (``None`` for none); ``ValueError``
        for statistics :func:`check_obs_stats` refuses."""
        if not stats:
            return None
        mean, var = check_obs_stats(stats)
        scale = np.where(var > VAR_FLOOR, np.sqrt(var + float(stats.get("epsilon", 1e-8))), 1.0)
        return cls(mean, scale, float(stats.get("clip", np.inf)))

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return np.clip((observation - self.mean) / self.scale, -self.clip, self.clip).astype(np.float32)


class NormalizingPredictor:
    """SB3's ``predict`` on raw env observations, through ``self.normalizer`` (None: the policy
    normalises itself) to ``self.model``."""

    model: Any
    normalizer: ObsNormalizer | None

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """The observation as the network saw it in training."""
        return observation if self.normalizer is None else self.normalizer(observation)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        observation = self.normalize(np.asarray(observation, dtype=np.float32))
        if state is None and deterministic and _plain_box_predict(self.model, observation):
            return _box_predict(self.model.policy, observation), None
        return self.model.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)


def _plain_box_predict(model: Any, observation: np.ndarray) -> bool:
    """Whether ``model.predict`` on ``observation`` is SB3's own ``BasePolicy.predict`` of a Box
    action on one observation or a batch of them, which :func:`_box_predict` does as it does."""
    from gymnasium import spaces
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.policies import BasePolicy

    policy = getattr(model, "policy", None)
    return (type(model).predict is BaseAlgorithm.predict and isinstance(policy, BasePolicy)
            and type(policy).predict is BasePolicy.predict and isinstance(policy.action_space, spaces.Box)
            and isinstance(policy.observation_space, spaces.Box) and observation.ndim in (1, 2)
            and observation.shape[-1:] == policy.observation_space.shape)


def _box_predict(policy: Any, observation: np.ndarray) -> np.ndarray:
    """SB3's ``BasePolicy.predict(observation, deterministic=True)`` for a Box action, action for
    action, without switching the policy's modules to evaluation on every call (a quarter of a
    small network's step) when they are already there."""
    import torch as th

    if policy.training:
        policy.set_training_mode(False)
    with th.no_grad():
        actions = policy._predict(th.as_tensor(observation.reshape((-1, *policy.observation_space.shape)),
                                               device=policy.device), deterministic=True)
    actions = actions.cpu().numpy().reshape((-1, *policy.action_space.shape))
    if policy.squash_output:
        actions = policy.unscale_action(actions)
    else:
        actions = np.clip(actions, policy.action_space.low, policy.action_space.high)
    return actions if observation.ndim == 2 else actions.squeeze(axis=0)


class NormalizedModel(NormalizingPredictor):
    """An SB3 model behind its observation normaliser: ``predict`` takes raw env observations
    (one or a batch), as the leaderboard's runner gives them."""

    supports_batch = True

    def __init__(self, model: Any, normalizer: ObsNormalizer | None, name: str = "model",
                 env_kwargs: dict[str, Any] | None = None, knowledge: str = "causal") -> None:
        self.model, self.normalizer, self.name = model, normalizer, name
        self.env_kwargs = dict(env_kwargs or {})
        self.knowledge = check_knowledge(knowledge, f"model {name!r}")


def previewed_s(env_kwargs: dict[str, Any]) -> float:
    """Seconds of the true future a policy with these interface arguments sees: ``preview_steps *
    preview_dt``, or 0 when the preview slots hold the causal predictor's forecast
    (``preview="predicted"``, a measurement's companion, not the future)."""
    if env_kwargs.get("preview") == "predicted":
        return 0.0
    return float(env_kwargs.get("preview_steps", 0)) * float(env_kwargs.get("preview_dt", 0.5))


@dataclass
class Agent(NormalizingPredictor):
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
    normalizer : ObsNormalizer or None
        The card's observation statistics, for a policy that does not normalise itself (None
        for an agent whose card says ``"normalization": "in-policy"``).
    """

    name: str
    algo: str
    model: Any = field(repr=False)
    knowledge: str
    env_kwargs: dict[str, Any]
    path: Path
    sha256: str
    card: dict[str, Any] = field(repr=False, default_factory=dict)
    normalizer: ObsNormalizer | None = field(repr=False, default=None)

    @property
    def control_dt(self) -> float:
        return float(self.env_kwargs.get("control_dt", 0.05))

    @property
    def preview_s(self) -> float:
        return previewed_s(self.env_kwargs)

    @property
    def residual(self) -> dict[str, Any] | None:
        """The card's ``residual`` (``{"base": controller, "scale": fraction}``, optionally ``"mru"``:
        the motion sensor the correction is for): the network is a correction on that causal
        controller's command, not a policy alone."""
        return self.card.get("residual")

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        if self.residual:
            raise ValueError(f"agent {self.name!r} is a correction on {self.residual.get('base')!r}, not a policy "
                             "alone; load it with eval.policies.resolve_policy (or ahc-eval), which adds the "
                             "controller's command")
        return super().predict(observation, state, episode_start, deterministic)



def read_card(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The card beside an agent zip (``{}`` when there is none); ``ValueError`` if it is not a
    JSON object or names an unknown algorithm or knowledge class."""
    card_path = Path(path).with_suffix(".json")
    if not card_path.exists():
        return {}
    try:
        card = json.loads(card_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"agent card {card_path} is not valid JSON: {exc}") from None
    if not isinstance(card, dict):
        raise ValueError(f"agent card {card_path} must hold a JSON object, got {type(card).__name__}")
    if card.get("algo") is not None and str(card["algo"]).lower() not in ALGOS:
        raise ValueError(f"agent card {card_path}: unknown algorithm {card['algo']!r}; valid: {', '.join(ALGOS)}")
    if "knowledge" in card:
        check_knowledge(card["knowledge"], f"agent card {card_path}")
    if not isinstance(card.get("env_kwargs", {}), dict):
        raise ValueError(f"agent card {card_path}: env_kwargs must be a mapping")
    return card


def write_card(zip_path: str | os.PathLike[str], card: dict[str, Any]) -> Path:
    """Write ``card`` beside ``zip_path`` (numpy scalars and arrays as JSON numbers/lists)."""
    out = Path(zip_path).with_suffix(".json")
    partial = out.with_name(out.name + ".partial")  # replaced in one step: never a half-written card
    partial.write_text(json.dumps(card, indent=2, default=_json_default) + "\n")
    os.replace(partial, out)
    return out


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    return repr(o)


def load_agent(spec: str | os.PathLike[str], algo: str | None = None, trust: bool = False) -> Agent:
    """Load a shipped agent by name (``"sac"``), a zip path, or ``"ALGO:PATH.zip"``.

    A zip without a card is taken as trained on the default ``AHC-v0`` (causal, no
    normalisation); ``algo`` (or the ``ALGO:`` prefix) names its algorithm then.

    Parameters
    ----------
    spec : str or PathLike
        What to load.
    algo : str, optional
        The algorithm of a zip without a card.
    trust : bool
        Unpickle the zip's stored objects as SB3 does (only for files you trust); untrusted, the
        model is rebuilt from their plain-text description (:func:`ahc_env.sb3_zip.load_sb3_zip`)
        and a shipped agent must match its card's sha256.

    Raises
    ------
    ValueError
        One line: no such agent, a bad card, a shipped zip that does not match its card, or a zip
        that cannot be loaded without unpickling (untrusted).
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
    card = read_card(path)
    algo = (card.get("algo") or algo or "").lower()
    if not algo:
        raise ValueError(f"agent {path} has no card; name its algorithm as ALGO:{path} (ALGO one of {', '.join(ALGOS)})")
    sha = file_sha256(path)
    expected = card.get("training", {}).get("sha256") if isinstance(card.get("training"), dict) else None
    if is_shipped_path(path) and sha != expected and not trust:
        raise ValueError(f"shipped agent {path} does not match its card (sha256 {sha[:12]}, card {str(expected)[:12]}); "
                         f"reinstall it, or pass {TRUST_FLAG} if you trust the file")
    try:
        normalizer = ObsNormalizer.from_stats(card.get("obs_normalization"))
    except ValueError as exc:
        raise ValueError(f"agent card {path.with_suffix('.json')}: {exc}") from None
    if normalizer is not None and card.get("normalization") == IN_POLICY:
        raise ValueError(f"agent card {path.with_suffix('.json')}: obs_normalization must be null when "
                         f"normalization is {IN_POLICY!r} (it would normalise twice)")
    extra = {"buffer_size": 1} if algo in OFF_POLICY else {}
    model = load_sb3_zip(algo_class(algo), path, trust=trust, device="cpu", **extra)
    return Agent(name=card.get("name", path.stem), algo=algo, model=model,
                 knowledge=check_knowledge(card.get("knowledge", "causal"), f"agent {path}"),
                 env_kwargs=dict(card.get("env_kwargs", {})), path=path, sha256=sha, card=card,
                 normalizer=normalizer)


def is_shipped_path(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is one of the shipped agents' zips (by location)."""
    target = Path(path).resolve()
    return any(target == p.resolve() for p in shipped_agents().values())


def verified_shipped(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a shipped agent whose file matches its card's sha256 (so its pickled
    objects are the project's own and it may be loaded fully, e.g. to resume training)."""
    if not is_shipped_path(path):
        return False
    training = read_card(path).get("training", {})
    return isinstance(training, dict) and training.get("sha256") == file_sha256(path)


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


def check_spaces(agent: Agent, observation_space: Any, action_space: Any) -> None:
    """Raise ValueError naming what differs between the agent's spaces and the env's."""
    problems = space_mismatches(agent.model, observation_space, action_space, "agent")
    if problems:
        raise ValueError(f"agent {agent.name!r} does not fit this env: " + "; ".join(problems))


__all__ = ["ALGOS", "IN_POLICY", "OFF_POLICY", "VAR_FLOOR", "Agent", "NormalizedModel", "ObsNormalizer", "previewed_s",
           "agents_dir", "algo_class", "check_obs_stats", "check_spaces", "file_sha256", "is_shipped_path",
           "load_agent", "read_card", "shipped_agents", "space_mismatches", "verified_shipped", "write_card"]
