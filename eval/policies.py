"""Turn what a user names into a policy the suite can score, and say what it knows.

A policy spec is one of

- a baseline or the oracle by name (``pd``, ``mpc``, ``oracle`` ... see :data:`baselines.NAMES`);
- a shipped SB3 agent by name (``ppo``, ``sac`` ... whatever ``train/agents/`` holds);
- an SB3 zip as ``ALGO:PATH.zip`` (or a bare ``PATH.zip`` with a card beside it);
- ``module:callable``: the callable is called with no argument and must return an object with
  ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``. It
  may declare ``knowledge`` (``causal`` by default), ``env_kwargs`` (the ``AHC-v0`` interface
  arguments it expects: ``control_dt``, ``preview_steps``, ``preview_dt``, ``command_scale``),
  ``name``, ``observation_space``/``action_space`` (checked against the env) and
  ``supports_batch = True`` (its ``predict`` takes a batch of observations). A callable that
  returns a :class:`baselines.base.Controller` runs the compiled closed loop instead.

A policy is its name and its content: a name a baseline or a shipped agent holds is kept for
that content, and any other policy calling itself so (an ``ahc-train`` run whose card says
``ppo``, a callable named ``pd``) is listed as ``NAME@SHA8`` (:func:`with_identity`). An agent's
card is checked before its zip is loaded (:func:`check_card`; the algorithm against the zip's).

Every policy has a knowledge class: ``causal`` (measurements up to now), ``preview`` (the future
reference over ``preview_s``; a real vessel needs a motion predictor for it) or ``oracle`` (the
whole record).
"""

from __future__ import annotations

import base64
import hashlib
import importlib
import inspect
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

import baselines
from ahc_env.agent_card import (ALGOS, Agent, NormalizedModel, check_obs_stats, check_spaces, file_sha256,
                                load_agent, previewed_s, read_card, shipped_agents)
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import N_MEASUREMENTS, observation_bounds
from ahc_env.policy import check_knowledge
from ahc_env.sb3_zip import PROJECT_POLICY_CLASSES, read_sb3_data
from baselines.base import Controller
from baselines.observation_stepper import ResidualPolicy, check_residual

#: Env arguments that belong to a policy's interface (what it observes and how it acts); the
#: scenario sets everything else (sea, winch, noise, disturbance, setpoint).
INTERFACE_KWARGS = ("control_dt", "preview_steps", "preview_dt", "preview", "command_scale", "command_penalty",
                    "obs_history", "mru_band_rad_s", "mru_gain_window_s", "mru_history_s")
#: Width of every batched ``predict`` call: observations are padded to it, so an agent's action
#: on one scenario never depends on which other scenarios share its batch.
PREDICT_BATCH = 16


@dataclass
class PolicyEntry:
    """A resolved policy: what the suite runs and how the leaderboard labels it (the object it
    runs satisfies :class:`ahc_env.policy.Policy` or is a :class:`~baselines.base.Controller`).

    Attributes
    ----------
    name : str
        Leaderboard name (the baseline or agent name, or the callable's ``name``).
    spec : str
        What the user gave.
    kind : str
        ``controller`` (compiled closed loop), ``agent`` (SB3) or ``callable``.
    knowledge : str
        ``causal``, ``preview`` or ``oracle``.
    control_dt, preview_s : float
        Control period and preview horizon, s.
    sha256 : str or None
        Hash of the agent zip (or of the callable's source file); ``None`` for the baselines.
    env_kwargs : dict
        Interface arguments of the env the policy was trained for (:data:`INTERFACE_KWARGS`).
    batched : bool
        ``predict`` accepts a batch of observations.
    """

    name: str
    spec: str
    kind: str
    obj: Any = field(repr=False)
    knowledge: str
    control_dt: float
    preview_s: float = 0.0
    sha256: str | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    batched: bool = False

    @property
    def is_controller(self) -> bool:
        return self.kind == "controller"

    def fresh(self) -> Any:
        """The object to run (controllers' ``run`` carries no state from one run to the next)."""
        return self.obj


def shipped_agent_names() -> list[str]:
    """Names of the agents shipped in ``train/agents/`` (empty until they are trained)."""
    return [n for n in shipped_agents() if n.lower() not in baselines.NAMES]


def default_policy_specs() -> list[str]:
    """What the main job scores: every baseline, the oracle and every shipped agent."""
    return list(baselines.NAMES) + shipped_agent_names()


def valid_names_message() -> str:
    agents = shipped_agent_names()
    return (f"valid names: {', '.join(baselines.NAMES)}"
            + (f"; shipped agents: {', '.join(agents)}" if agents else "; shipped agents: none yet")
            + f"; or ALGO:PATH.zip (ALGO one of {', '.join(ALGOS)}) or module:callable")


def interface_kwargs(env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """The interface part of an agent's training ``env_kwargs`` (the rest is the scenario's)."""
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs must be a mapping of AHC-v0 arguments, got {type(env_kwargs).__name__} "
                         f"{env_kwargs!r}")
    return {k: v for k, v in (env_kwargs or {}).items() if k in INTERFACE_KWARGS}


def _from_controller(ctrl: Controller, spec: str, name: str | None = None, sha: str | None = None) -> PolicyEntry:
    return PolicyEntry(name=name or ctrl.name or spec, spec=spec, kind="controller", obj=ctrl,
                  knowledge=check_knowledge(ctrl.knowledge, f"controller {spec!r}"),
                  control_dt=float(ctrl.control_dt), preview_s=float(getattr(ctrl, "preview_s", 0.0)), sha256=sha)


#: The algorithms whose zips store a policy of each SB3 / sb3-contrib policy module (PPO, A2C and TRPO share one).
POLICY_MODULE_ALGOS = {"stable_baselines3.common.policies": ("ppo", "a2c", "trpo"),
                       "stable_baselines3.sac.policies": ("sac",), "stable_baselines3.td3.policies": ("td3", "ddpg"),
                       "sb3_contrib.common.recurrent.policies": ("recurrentppo",), "sb3_contrib.tqc.policies": ("tqc",),
                       "sb3_contrib.crossq.policies": ("crossq",), "sb3_contrib.ars.policies": ("ars",),
                       **{module: (algo,) for module, _, algo in PROJECT_POLICY_CLASSES}}


def zip_policy_module(path: str | os.PathLike[str]) -> str | None:
    """The module of the policy class an SB3 zip stores (read from its ``data`` JSON: the
    ``__module__`` SB3 writes beside the pickle, else the module name inside the pickle's bytes,
    which is read as text, never unpickled); ``None`` when it does not say."""
    try:
        desc = read_sb3_data(os.fspath(path)).get("policy_class")
    except ValueError as exc:
        raise ValueError(f"agent {os.fspath(path)}: not a readable SB3 zip ({exc})") from None
    if not isinstance(desc, dict):
        return None
    blob = desc.get(":serialized:")
    if isinstance(blob, str):  # the defining module (``__module__`` can be a base class's)
        try:
            raw = base64.b64decode(blob)
        except ValueError:
            raw = b""
        for module in POLICY_MODULE_ALGOS:
            if module.encode() in raw:
                return module
    module = desc.get("__module__")
    return module if isinstance(module, str) else None


def check_card(path: Path) -> None:
    """``ValueError`` (one line) for a card or zip that would load wrongly: the card's (or the
    ``ALGO:`` prefix's) algorithm not the zip's, ``obs_normalization`` variances negative or
    not finite (they would be taken as unit scale silently)."""
    stats = read_card(path).get("obs_normalization")
    if stats:
        try:
            check_obs_stats(stats)
        except ValueError as exc:
            raise ValueError(f"agent card {path.with_suffix('.json')}: {exc}") from None


def _check_algo(path: Path, algo: str) -> None:
    module = zip_policy_module(path)
    fits = POLICY_MODULE_ALGOS.get(module or "")
    if fits is not None and algo not in fits:
        raise ValueError(f"agent {path}: the zip holds a {'/'.join(a.upper() for a in fits)} policy ({module}), "
                         f"not {algo.upper()} as {'its card' if read_card(path).get('algo') else 'the spec'} says")


def _load_agent(spec: str, trust: bool = False) -> PolicyEntry:
    text = str(spec)
    shipped = shipped_agents()
    head, _, rest = text.partition(":")
    path = shipped.get(text) or Path(rest if rest and head.lower() in ALGOS else text)
    if path.exists():
        check_card(path)
        card_algo = read_card(path).get("algo")
        if card_algo and rest and head.lower() in ALGOS and head.lower() != str(card_algo).lower():
            raise ValueError(f"policy {text!r}: the spec says {head.upper()} but the card "
                             f"{path.with_suffix('.json')} says {str(card_algo).upper()}")
        algo = str(card_algo or (head if rest else "")).lower()
        if algo:
            _check_algo(path, algo)
    try:
        agent = load_agent(text, trust=trust)
    except ValueError:
        raise
    except Exception as exc:  # a damaged zip fails deep inside SB3/torch: one line naming it
        raise ValueError(f"policy {text!r}: cannot load the agent ({type(exc).__name__}: {exc})") from None
    entry = as_policy(agent, text)
    if agent.residual:
        spec = check_residual(agent.residual, f"agent card {agent.path.with_suffix('.json')}")
        network = NormalizedModel(agent.model, agent.normalizer, agent.name, agent.env_kwargs, agent.knowledge)
        entry = replace(entry, obj=ResidualPolicy(network, env_kwargs=agent.env_kwargs, name=agent.name, **spec))
    return entry


def _source_sha(obj: Any) -> str | None:
    try:
        path = inspect.getsourcefile(obj)
    except TypeError:
        return None
    if not path or not os.path.exists(path):
        return None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _load_callable(spec: str) -> PolicyEntry:
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"policy {spec!r}: a callable is given as module:callable")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"policy {spec!r}: cannot import module {module_name!r} ({exc})") from None
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise ValueError(f"policy {spec!r}: module {module_name!r} has no attribute {attr!r}")
        target = getattr(target, part)
    if not callable(target):
        raise ValueError(f"policy {spec!r}: {attr!r} is not callable")
    try:
        obj = target()
    except Exception as exc:  # a user's factory failing is a usage error, not our crash
        raise ValueError(f"policy {spec!r}: calling {attr}() failed: {type(exc).__name__}: {exc}") from None
    return as_policy(obj, spec, name=getattr(obj, "name", None),
                     sha256=_source_sha(target) or _source_sha(module))


def as_policy(obj: Any, spec: str | None = None, name: str | None = None,
              env_kwargs: dict[str, Any] | None = None, knowledge: str | None = None,
              sha256: str | None = None) -> PolicyEntry:
    """Wrap an object already in hand: a :class:`~baselines.base.Controller`, a loaded
    :class:`ahc_env.agent_card.Agent`, or anything with ``predict`` (its ``env_kwargs``,
    ``control_dt``, ``knowledge`` and ``supports_batch`` attributes are read when present)."""
    spec = spec or str(name or getattr(obj, "name", None) or type(obj).__name__)
    if isinstance(obj, Controller):
        return _from_controller(obj, spec, name or getattr(obj, "name", None), sha256)
    if not callable(getattr(obj, "predict", None)):
        raise ValueError(f"policy {spec!r}: {type(obj).__name__} has no predict method")
    is_agent = isinstance(obj, Agent)
    kwargs = interface_kwargs(env_kwargs if env_kwargs is not None else getattr(obj, "env_kwargs", None))
    if "control_dt" not in kwargs and getattr(obj, "control_dt", None):
        kwargs["control_dt"] = float(obj.control_dt)
    return PolicyEntry(name=str(name or getattr(obj, "name", None) or spec), spec=spec,
                  kind="agent" if is_agent else "callable", obj=obj,
                  knowledge=check_knowledge(knowledge or getattr(obj, "knowledge", "causal"), f"policy {spec!r}"),
                  control_dt=float(kwargs.get("control_dt", 0.05)), preview_s=previewed_s(kwargs),
                  sha256=sha256 or getattr(obj, "sha256", None), env_kwargs=kwargs,
                  batched=is_agent or bool(getattr(obj, "supports_batch", False)))


def resolve_policy(spec: str, trust: bool = False) -> PolicyEntry:
    """The policy ``spec`` names (see the module docstring); ``ValueError`` listing the valid
    names when it names none. ``trust`` lets an agent zip unpickle what it stores
    (:func:`ahc_env.agent_card.load_agent`); untrusted, it runs no code stored in the file."""
    text = str(spec).strip()
    if not text:
        raise ValueError(f"empty policy name; {valid_names_message()}")
    if text.lower() in baselines.NAMES:
        return _from_controller(baselines.make(text), text.lower(), text.lower())
    if text in shipped_agent_names():
        return with_identity(_load_agent(text, trust))
    head = text.split(":", 1)[0].lower()
    if (":" in text and head in ALGOS) or text.endswith(".zip"):
        if not os.path.exists(text.split(":", 1)[1] if head in ALGOS and ":" in text else text):
            raise ValueError(f"policy {text!r}: no such agent file")
        return with_identity(_load_agent(text, trust))
    if ":" in text:
        return with_identity(_load_callable(text))
    raise ValueError(f"unknown policy {text!r}; {valid_names_message()}")


def reserved_names() -> dict[str, str | None]:
    """Leaderboard names that belong to one content: each baseline (``None``: the package's own
    code) and each shipped agent (the sha256 of its zip)."""
    names: dict[str, str | None] = {n: None for n in baselines.NAMES}
    for n, path in shipped_agents().items():
        names.setdefault(n, file_sha256(path))
    return names


def with_identity(entry: PolicyEntry) -> PolicyEntry:
    """``entry`` under a leaderboard name that no other content holds.

    A name that a baseline or a shipped agent holds (:func:`reserved_names`) stays with that
    content: any other policy calling itself so (a run of ``ahc-train`` named ``ppo``, a user's
    callable named ``pd``) is listed as ``NAME@SHA8``, the first 8 hex digits of its sha256,
    and refused when it has no hash to tell it apart.
    """
    reserved = reserved_names()
    key = entry.name.lower() if entry.name.lower() in baselines.NAMES else entry.name
    if key not in reserved:
        return entry
    owner = reserved[key]
    if owner is not None and entry.sha256 == owner:
        return entry  # the shipped agent itself, named by path
    if not entry.sha256:
        raise ValueError(f"policy {entry.spec!r} calls itself {entry.name!r}, the name of "
                         f"{'a baseline' if owner is None else 'a shipped agent'}, and has no file hash to tell "
                         "it apart; give it another name")
    entry.name = f"{entry.name}@{entry.sha256[:8]}"
    return entry


def env_spaces(policy: PolicyEntry, scenario: Any) -> tuple[Any, Any]:
    """Observation and action spaces of ``AHC-v0`` in ``scenario`` with the policy's interface."""
    config = AHCConfig.from_kwargs(**{**scenario.env_kwargs, **policy.env_kwargs})
    bound = observation_bounds(config)
    return spaces.Box(-bound, bound, dtype=np.float32), spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)


def check_policy_spaces(policy: PolicyEntry, scenario: Any) -> None:
    """Raise ``ValueError`` saying what differs between the policy's spaces and the env's."""
    if policy.kind == "controller":
        return
    obs_space, act_space = env_spaces(policy, scenario)
    if policy.kind == "agent":
        theirs = policy.obj.model.observation_space
        try:
            check_spaces(policy.obj, obs_space, act_space)
        except ValueError as exc:
            raise ValueError(f"{exc}{_obs_hint(theirs, obs_space, policy)}") from None
        return
    problems = []
    for label, theirs, ours in (("observation", getattr(policy.obj, "observation_space", None), obs_space),
                                ("action", getattr(policy.obj, "action_space", None), act_space)):
        if theirs is not None and getattr(theirs, "shape", None) != ours.shape:
            problems.append(f"{label} shape {getattr(theirs, 'shape', None)} (policy) vs {ours.shape} (env)")
    if problems:
        raise ValueError(f"policy {policy.name!r} does not fit this env: " + "; ".join(problems)
                         + _obs_hint(getattr(policy.obj, "observation_space", None), obs_space, policy))


#: Frame widths of older agents' observations, newest first, and what the frame gained after them.
OLDER_FRAMES = ((10, "odometer inputs (0.5)"), (9, "payload_error input"))


def _obs_hint(theirs: Any, ours: Any, policy: PolicyEntry) -> str:
    """Explain a shape difference in the env's terms (preview samples are the usual cause)."""
    try:
        a, b = int(theirs.shape[0]), int(ours.shape[0])
    except (AttributeError, TypeError, IndexError):
        return ""
    if a == b:
        return ""
    steps = int(policy.env_kwargs.get("preview_steps", 0))
    frames = int(policy.env_kwargs.get("obs_history", 1))
    m = N_MEASUREMENTS
    old = ""
    if a % m:
        for width, since in OLDER_FRAMES:
            if a % width == 0:
                old = f" (an agent from before the {since} had {width} per frame: retrain it)"
                break
    return (f" (the env has {frames} frame(s) of {m} measurements + {b - frames * m} preview samples with "
            f"obs_history={frames}, preview_steps={steps}; the policy expects {a} values{old}: give it a card "
            "with the env_kwargs it was trained with)")
