"""Hyperparameter files in rl-baselines3-zoo's format, keyed by env id.

``train/hyperparams/ALGO.yml`` holds ``AHC-v0: {n_envs, n_timesteps, policy, normalize,
env_kwargs, env_wrapper, <algorithm arguments>...}``, exactly as ``rl_zoo3.train -conf`` reads
it. :func:`load_hyperparams` parses one entry the way the zoo does (schedules ``lin_X``,
``policy_kwargs`` strings, ``normalize`` as bool, string or mapping) and rejects any key that is
neither a zoo key nor an argument of the algorithm, naming it. Unlike the zoo, which ``eval``s
the ``policy_kwargs``/``normalize`` strings, it runs no code from them: see :func:`_eval_python`.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import math
import numbers
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ahc_env.agent_card import algo_class

#: Where the shipped hyperparameter files live.
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ENV_ID = "AHC-v0"
#: Zoo keys ahc-train understands (beyond the algorithm's own arguments).
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "env_wrapper", "noise_type", "noise_std")
#: Zoo keys that are valid for rl_zoo3 but that ahc-train does not implement.
UNSUPPORTED_ZOO_KEYS = ("frame_stack", "callback", "vec_env_wrapper", "monitor_kwargs", "replay_buffer_class",
                        "replay_buffer_kwargs", "normalize_kwargs")
#: Top-level section of a hyperparameter file that only ahc-train reads (rl_zoo3 reads the env
#: id's entry alone, so the file stays the zoo's): settings with no zoo equivalent.
AHC_TRAIN_SECTION = "ahc-train"


@dataclass(frozen=True)
class WholeNumberKey:
    """An ``ahc-train`` key whose value is a whole number ``>= low``."""

    low: int


#: Keys of that section and their allowed values (None: off).
AHC_TRAIN_KEYS = {
    # "physical": the policy divides each input by its physical scale (ahc_env.envs.core.OBS_SCALES),
    # a fixed normaliser held in the policy, instead of VecNormalize's running statistics.
    "obs_scaling": (None, "physical"),
    # "ff-pd": the actor's linear head starts as the ff-pd law (train/warm_start.py); "zero": at
    # zero (a residual agent then starts as its base controller).
    "warm_start": (None, "ff-pd", "zero"),
    # true: the actor's head has no bias (fixed at zero) over an odd extractor (features_extractor_kwargs
    # bias=False with tanh, or symmetric=True): the action is an odd function of the inputs.
    "odd_policy": (None, False, True),
    # env steps during which only the critic learns (the actor frozen): a warm-started actor
    # is not moved by the advantages of an untrained value function.
    "critic_warmup": WholeNumberKey(0),
    # env steps between validations (the best checkpoint is chosen among them); default
    # max(n_timesteps // 20, 1000). ahc-train's --eval-freq overrides it.
    "eval_freq": WholeNumberKey(1),
    # {base: NAME, scale: FRACTION[, mru: SENSOR]}: a residual agent; the env applies the causal
    # controller NAME (baselines.observation_stepper.RESIDUAL_BASES, stepped from the observation)
    # plus FRACTION times the agent's action (baselines/observation_stepper.py,
    # train/wrappers.py::ResidualVecEnv); with mru, the correction is for that motion sensor alone
    # (every training episode must have it).
    "residual": dict,
    # {teacher: NAME[, iterations, env_steps, ...]}: before RL, the actor is fitted to the causal
    # controller NAME by DAgger on the training env (train/distill.py, DistillConfig's fields).
    "distill": dict,
    # {above: [...], boost: [...], episodes, scored_s}: after training, the slope of the actor's
    # large actions is chosen on draws of the training mix (train/action_boost.py, BoostSearch's
    # fields), for the last model and the best checkpoint alike.
    "action_boost": dict,
    # {iterations, learning_rate, ...}: last, the actor (boost included) is stepped along the
    # gradient of the compensation metric through the nominal winch, on rollouts of the training
    # mix, and its best validation kept (train/pathwise.py, PathwiseConfig's fields); on the best
    # checkpoint only.
    "pathwise": dict,
    # {scales: [...]}: last of all, the clip on the swash command is widened to each scale and the
    # actor narrowed to command the same below the old clip; the best validation is kept
    # (train/command_reach.py); on the best checkpoint only.
    "command_reach": dict,
}
#: Arguments of the algorithm that ahc-train sets itself.
RESERVED = ("env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model")


@dataclass
class TrainConfig:
    """One parsed hyperparameter entry."""

    algo: str
    source: str
    n_envs: int = 1
    n_timesteps: int = 100_000
    policy: str = "MlpPolicy"
    normalize: dict[str, Any] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_wrapper: str | None = None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict)
    #: The file's :data:`AHC_TRAIN_SECTION` (every key of :data:`AHC_TRAIN_KEYS`, None when off).
    ahc: dict[str, Any] = field(default_factory=lambda: dict.fromkeys(AHC_TRAIN_KEYS))


def read_yaml(path: str | Path) -> dict[str, Any]:
    """The whole file as a mapping (ValueError if it is not one)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"config file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except Exception as exc:  # yaml.YAMLError and friends
        raise ValueError(f"config file {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config file {path} must map env ids to hyperparameters, got {type(data).__name__}")
    return data


#: Classes a ``policy_kwargs`` / ``normalize`` string may name, by module: the project's own
#: extractors (written as rl-baselines3-zoo reads them, ``__import__('train.policies',
#: fromlist=['X']).X``, or bare ``X``) and torch's activations (``nn.X``).
PYTHON_REGISTRY = {
    "train.policies": ("SkipMlpExtractor",),
    "torch.nn": ("ReLU", "Tanh", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid", "Softplus", "SELU", "Mish",
                 "Identity"),
}
#: Callables a string may call: plain containers only.
PYTHON_CALLS = {"dict": dict, "list": list, "tuple": tuple}


def _registered(module: str, name: str, text: str, key: str, source: str) -> Any:
    if name not in PYTHON_REGISTRY.get(module, ()):
        allowed = "; ".join(f"{m}: {', '.join(n)}" for m, n in PYTHON_REGISTRY.items())
        raise ValueError(f"{source}: {key} {text!r} names {module}.{name}, which is not in ahc-train's registry "
                         f"({allowed})")
    return getattr(importlib.import_module(module), name)


def _eval_python(text: str, key: str, source: str) -> Any:
    """A ``policy_kwargs`` / ``normalize`` string as a value, evaluated without ``eval``.

    rl-baselines3-zoo ``eval``s these strings as Python: a hyperparameter file is code to it.
    ahc-train reads the same files but walks the expression itself and allows only literals,
    ``dict``/``list``/``tuple`` calls and the classes of :data:`PYTHON_REGISTRY` (``nn.X``,
    ``__import__('train.policies', fromlist=[...]).X`` or bare ``X``); anything else (another
    ``__import__``, an attribute, any other call) is refused naming it, and nothing is run.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"{source}: {key} {text!r} is not a valid expression: {exc.msg}") from None

    def refuse(node: ast.AST, what: str) -> ValueError:
        return ValueError(f"{source}: {key} {text!r}: {what} ({ast.unparse(node)!r}) is not allowed; a "
                          "hyperparameter string holds literals, dict/list/tuple and the registry's classes "
                          "(train.config.PYTHON_REGISTRY)")

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            inner = value(node.operand)
            if isinstance(inner, (int, float)) and not isinstance(inner, bool):
                return -inner if isinstance(node.op, ast.USub) else inner
            raise refuse(node, "a sign on a non-number")
        if isinstance(node, (ast.Tuple, ast.List)):
            items = [value(e) for e in node.elts]
            return tuple(items) if isinstance(node, ast.Tuple) else items
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise refuse(node, "** in a dict")
            return {value(k): value(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.Name):
            for module, names in PYTHON_REGISTRY.items():
                if module != "torch.nn" and node.id in names:
                    return _registered(module, node.id, text, key, source)
            raise refuse(node, f"the name {node.id!r}")
        if isinstance(node, ast.Attribute):
            base = node.value
            if isinstance(base, ast.Name) and base.id == "nn":
                return _registered("torch.nn", node.attr, text, key, source)
            if (isinstance(base, ast.Call) and isinstance(base.func, ast.Name) and base.func.id == "__import__"
                    and len(base.args) == 1 and isinstance(base.args[0], ast.Constant)
                    and isinstance(base.args[0].value, str) and all(k.arg == "fromlist" for k in base.keywords)):
                return _registered(base.args[0].value, node.attr, text, key, source)
            raise refuse(node, "the attribute")
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id in PYTHON_CALLS):
                raise refuse(node, "the call")
            if any(k.arg is None for k in node.keywords):
                raise refuse(node, "** in a call")
            return PYTHON_CALLS[node.func.id](*[value(a) for a in node.args],
                                              **{k.arg: value(k.value) for k in node.keywords})
        raise refuse(node, f"a {type(node).__name__}")

    try:
        return value(tree.body)
    except ValueError:
        raise
    except (TypeError, ImportError, AttributeError) as exc:
        raise ValueError(f"{source}: {key} {text!r} is not a valid expression: {exc}") from None


def _schedule(value: Any, key: str, source: str):
    # Lazy: SB3 brings torch (about 1.1 s); ahc-train and ahc-tune parse their arguments first.
    from stable_baselines3.common.utils import LinearSchedule

    if isinstance(value, str):
        kind, _, initial = value.partition("_")
        if kind != "lin":
            raise ValueError(f"{source}: {key} must be a number or 'lin_<initial>', got {value!r}")
        try:
            return LinearSchedule(float(initial), 0.0, 1.0)
        except ValueError:
            raise ValueError(f"{source}: {key} must be a number or 'lin_<initial>', got {value!r}") from None
    return value


def parse_ahc_section(section: Any, source: str) -> dict[str, Any]:
    """The :data:`AHC_TRAIN_SECTION` of a file, every key present (ValueError names a bad one)."""
    if section is None:
        section = {}
    if not isinstance(section, dict):
        raise ValueError(f"{source}: {AHC_TRAIN_SECTION} must be a mapping, got {section!r}")
    out = dict.fromkeys(AHC_TRAIN_KEYS)
    for key, value in section.items():
        if key not in AHC_TRAIN_KEYS:
            raise ValueError(f"{source}: {AHC_TRAIN_SECTION} got unknown key {key!r}; allowed: {list(AHC_TRAIN_KEYS)}")
        if value is None:  # off (a parsed section lists every key)
            pass
        elif isinstance(AHC_TRAIN_KEYS[key], WholeNumberKey):
            value = whole_number(f"{source}: {AHC_TRAIN_SECTION}.{key}", value, AHC_TRAIN_KEYS[key].low)
        elif key == "residual":
            from baselines.observation_stepper import check_residual

            value = check_residual(value, f"{source}: {AHC_TRAIN_SECTION}.{key}")
        elif key == "distill":
            from train.distill import check_distill

            value = check_distill(value, f"{source}: {AHC_TRAIN_SECTION}.{key}")
        elif key == "action_boost":
            from train.action_boost import check_action_boost

            value = check_action_boost(value, f"{source}: {AHC_TRAIN_SECTION}.{key}")
        elif key == "pathwise":
            from train.pathwise import check_pathwise

            value = check_pathwise(value, f"{source}: {AHC_TRAIN_SECTION}.{key}")
        elif key == "command_reach":
            from train.command_reach import check_command_reach

            value = check_command_reach(value, f"{source}: {AHC_TRAIN_SECTION}.{key}")
        elif value not in AHC_TRAIN_KEYS[key]:
            raise ValueError(f"{source}: {AHC_TRAIN_SECTION}.{key} must be one of {list(AHC_TRAIN_KEYS[key])}, "
                             f"got {value!r}")
        out[key] = value
    return out


def policy_argument(name: str) -> Any:
    """What SB3's ``policy`` argument gets for the config's ``policy``: the algorithm's own alias
    (``MlpPolicy``, ``MlpLstmPolicy``) as it is, or one of the project's policy classes by name
    (:func:`ahc_env.sb3_zip.project_policy_classes`, e.g. ``SkipLstmPolicy``), imported."""
    from ahc_env.sb3_zip import project_policy_classes

    found = project_policy_classes(name=name)
    return found[0] if found else name


def parse_entry(algo: str, entry: dict[str, Any], source: str, ahc: dict[str, Any] | None = None) -> TrainConfig:
    """Validate and parse one env's hyperparameters for ``algo`` (``ahc``: the file's
    :data:`AHC_TRAIN_SECTION`)."""
    cls = algo_class(algo)  # ValueError for an unknown algorithm
    if not isinstance(entry, dict):
        raise ValueError(f"{source}: the {ENV_ID} entry must be a mapping, got {type(entry).__name__}")
    params = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", *RESERVED}
    unknown = sorted(k for k in entry if k not in ZOO_KEYS and k not in params and k not in UNSUPPORTED_ZOO_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown} for {algo}; valid keys: zoo keys {list(ZOO_KEYS)} "
                         f"and the arguments of {cls.__name__}: {sorted(params)}")
    unsupported = sorted(k for k in entry if k in UNSUPPORTED_ZOO_KEYS)
    if unsupported:
        raise ValueError(f"{source}: zoo key(s) {unsupported} are not supported by ahc-train")
    reserved = sorted(k for k in entry if k in RESERVED)
    if reserved:
        raise ValueError(f"{source}: key(s) {reserved} are set by ahc-train's command line, not the config")
    cfg = TrainConfig(algo=algo, source=source, raw=dict(entry), ahc=parse_ahc_section(ahc, source))
    cfg.n_envs = whole_number(f"{source}: n_envs", entry.get("n_envs", 1), 1)
    steps = entry.get("n_timesteps", cfg.n_timesteps)
    if isinstance(steps, str):  # YAML 1.1 reads 1e6 (without !!float) as text
        try:
            steps = float(steps)
        except ValueError:
            pass
    cfg.n_timesteps = whole_number(f"{source}: n_timesteps", steps, 1)
    check_algo_kwargs({k: v for k, v in entry.items() if k in params}, source)
    cfg.policy = str(entry.get("policy", "MlpPolicy"))
    norm = entry.get("normalize", False)
    if isinstance(norm, str):
        norm = _eval_python(norm, "normalize", source)
    if norm is True:
        norm = {"norm_obs": True, "norm_reward": True}
    if norm:
        if not isinstance(norm, dict):
            raise ValueError(f"{source}: normalize must be a bool, a mapping or a dict(...) string, got {norm!r}")
        bad = sorted(set(norm) - {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon"})
        if bad:
            raise ValueError(f"{source}: normalize got unknown key(s) {bad}")
        cfg.normalize = dict(norm)
    if cfg.ahc["distill"] and (cfg.ahc["residual"] or cfg.normalize):
        raise ValueError(f"{source}: {AHC_TRAIN_SECTION}.distill fits the actor to a controller's actions on raw "
                         "observations: it cannot be combined with residual or normalize")
    if cfg.ahc["action_boost"] and (algo != "ppo" or cfg.normalize or cfg.ahc["residual"]
                                    or cfg.policy != "MlpPolicy"):
        raise ValueError(f"{source}: {AHC_TRAIN_SECTION}.action_boost boosts a PPO MlpPolicy's own action on raw "
                         "observations: it needs algo ppo and cannot be combined with residual or normalize")
    if cfg.ahc["command_reach"] and (algo != "ppo" or cfg.normalize or cfg.ahc["residual"]
                                     or cfg.policy != "MlpPolicy"):
        raise ValueError(f"{source}: {AHC_TRAIN_SECTION}.command_reach rescales a PPO MlpPolicy's own action on raw "
                         "observations: it needs algo ppo and cannot be combined with residual or normalize")
    if cfg.ahc["pathwise"] and (algo != "ppo" or cfg.normalize or cfg.ahc["residual"] or cfg.policy != "MlpPolicy"
                                or cfg.ahc["obs_scaling"] != "physical"):
        raise ValueError(f"{source}: {AHC_TRAIN_SECTION}.pathwise differentiates a PPO MlpPolicy's own action on raw "
                         "observations: it needs algo ppo and obs_scaling physical, and cannot be combined with "
                         "residual or normalize")
    env_kwargs = entry.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{source}: env_kwargs must be a mapping, got {env_kwargs!r}")
    check_env_kwargs(env_kwargs, source)
    cfg.env_kwargs = dict(env_kwargs)
    wrapper = entry.get("env_wrapper")
    if wrapper is not None:
        from train.wrappers import VEC_EQUIVALENTS  # lazy: it imports SB3 and torch (about 1.1 s)

        if wrapper not in VEC_EQUIVALENTS:
            raise ValueError(f"{source}: env_wrapper {wrapper!r} is not one ahc-train knows: {sorted(VEC_EQUIVALENTS)}")
        cfg.env_wrapper = wrapper
    kwargs = {k: v for k, v in entry.items() if k in params}
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key], key, source)
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = _eval_python(kwargs["policy_kwargs"], "policy_kwargs", source)
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    if entry.get("noise_type"):
        # Lazy: SB3 brings torch (about 1.1 s), needed only by an entry with action noise.
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        std = float(entry.get("noise_std", 0.1))
        noise = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(entry["noise_type"])
        if noise is None:
            raise ValueError(f"{source}: noise_type must be 'normal' or 'ornstein-uhlenbeck', got {entry['noise_type']!r}")
        kwargs["action_noise"] = noise(mean=np.zeros(1), sigma=std * np.ones(1))
    cfg.algo_kwargs = kwargs
    return cfg


def check_env_kwargs(env_kwargs: dict[str, Any], source: str = "env_kwargs") -> None:
    """ValueError naming a bad or unknown AHC-v0 argument."""
    # Lazy: the ahc_env.envs package costs about 0.9 s (the env, its kernels, its registration),
    # and ahc-tune imports this module before it parses its arguments.
    from ahc_env.envs.config import AHCConfig

    try:
        AHCConfig.from_kwargs(**env_kwargs)
    except TypeError as exc:
        allowed = sorted(set(inspect.signature(AHCConfig.from_kwargs).parameters) - {"cls"})
        unknown = sorted(set(env_kwargs) - set(allowed))
        raise ValueError(f"{source}: unknown AHC-v0 argument(s) {unknown or exc}; allowed: {allowed}") from None
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID) -> TrainConfig:
    """The ``env_id`` entry of ``path`` (default: the shipped ``hyperparams/ALGO.yml``)."""
    algo = str(algo).lower()
    algo_class(algo)
    if path is None:
        path = HYPERPARAMS_DIR / f"{algo}.yml"
        if not path.exists():
            raise ValueError(f"no shipped hyperparameters for {algo!r}; give --config FILE "
                             f"(shipped: {', '.join(p.stem for p in sorted(HYPERPARAMS_DIR.glob('*.yml')))})")
    data = read_yaml(path)
    if env_id not in data:
        raise ValueError(f"config file {path} has no entry for {env_id!r} (keys: {sorted(data)})")
    return parse_entry(algo, data[env_id], f"{path} [{env_id}]", data.get(AHC_TRAIN_SECTION))


#: Algorithm arguments that must be whole numbers, with their least value.
WHOLE_KEYS = {"batch_size": 1, "n_steps": 1, "n_epochs": 1, "buffer_size": 1, "learning_starts": 0,
              "target_update_interval": 1, "stats_window_size": 1, "policy_delay": 1, "sde_sample_freq": -1}
#: Algorithm arguments that must be real numbers in ``(low, high)``, each end open or closed.
REAL_KEYS = {"gamma": (0.0, 1.0, "(]"), "gae_lambda": (0.0, 1.0, "[]"), "tau": (0.0, 1.0, "(]"),
             "vf_coef": (0.0, math.inf, "[)"), "max_grad_norm": (0.0, math.inf, "()"),
             "target_policy_noise": (0.0, math.inf, "[)"), "target_noise_clip": (0.0, math.inf, "[)"),
             "noise_std": (0.0, math.inf, "[)"), "rms_prop_eps": (0.0, math.inf, "()")}
#: Algorithm arguments that must be booleans.
BOOL_KEYS = ("use_sde", "normalize_advantage", "optimize_memory_usage", "use_sde_at_warmup", "use_rms_prop")


def settings_with_defaults(value: Any, defaults: Any, who: str) -> dict[str, Any]:
    """A stage's settings mapping (``distill``, ``action_boost``, ``pathwise``) over the fields of
    ``defaults`` (a dataclass instance): every field, the given ones replacing its defaults;
    ValueError naming ``who`` if ``value`` is not a mapping or has a key that is not a field."""
    fields = list(type(defaults).__dataclass_fields__)
    if not isinstance(value, dict):
        raise ValueError(f"{who} must be a mapping of {fields}, got {value!r}")
    unknown = [k for k in value if k not in fields]
    if unknown:
        raise ValueError(f"{who} got unknown key {unknown[0]!r}; allowed: {fields}")
    return {**asdict(defaults), **value}


def whole_number(name: str, value: Any, low: int) -> int:
    """``value`` as int, or ValueError naming ``name`` unless it is a whole number ``>= low``."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value) \
        and float(value) == math.floor(value) and value >= low
    if not ok:
        raise ValueError(f"{name} must be a whole number >= {low}, got {value!r}")
    return int(value)


def real_in(name: str, value: Any, low: float, high: float, ends: str = "[]") -> float:
    """``value`` as float, or ValueError naming ``name`` unless it lies in the stated interval."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value >= low if ends[0] == "[" else value > low) and (value <= high if ends[1] == "]" else value < high)
    if not ok:
        raise ValueError(f"{name} must be a real number in {ends[0]}{low:g}, {high:g}{ends[1]}, got {value!r}")
    return float(value)


def check_algo_kwargs(kwargs: dict[str, Any], source: str) -> None:
    """ValueError naming the first algorithm argument of a config with a wrong type or range.

    Checked here so a bad value stops ahc-train before any env or model is built (SB3 would
    fail deep inside the model's construction, or not at all).
    """
    for key, value in kwargs.items():
        name = f"{source}: {key}"
        if key in WHOLE_KEYS:
            whole_number(name, value, WHOLE_KEYS[key])
        elif key == "gradient_steps":
            if value != -1:
                whole_number(name + " (or -1)", value, 1)
        elif key in REAL_KEYS:
            real_in(name, value, *REAL_KEYS[key])
        elif key in BOOL_KEYS:
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be true or false, got {value!r}")
        elif key in ("learning_rate", "clip_range") or (key == "clip_range_vf" and value is not None):
            if isinstance(value, str):
                if not re.fullmatch(r"lin_[0-9.eE+-]+", value):
                    raise ValueError(f"{name} must be a number > 0 or 'lin_<initial>', got {value!r}")
                value = float(value[4:]) if _is_float(value[4:]) else math.nan
            real_in(name, value, 0.0, math.inf, "()")
        elif key == "target_kl" and value is not None:
            real_in(name, value, 0.0, math.inf, "()")
        elif key == "ent_coef":
            if isinstance(value, str):
                if not (value == "auto" or (value.startswith("auto_") and _is_float(value[5:]) and float(value[5:]) > 0)):
                    raise ValueError(f"{name} must be a number >= 0, 'auto' or 'auto_<initial>', got {value!r}")
            else:
                real_in(name, value, 0.0, math.inf, "[)")
        elif key == "target_entropy" and value != "auto":
            real_in(name, value, -math.inf, math.inf, "()")
        elif key == "train_freq":
            if isinstance(value, (list, tuple)):
                if len(value) != 2 or value[1] not in ("step", "episode"):
                    raise ValueError(f"{name} must be N or [N, 'step' | 'episode'], got {value!r}")
                whole_number(name, value[0], 1)
            else:
                whole_number(name, value, 1)


def _is_float(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False
