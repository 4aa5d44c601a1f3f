"""Load a Stable-Baselines3 zip without running code stored in it.

An SB3 zip keeps its non-JSON attributes (policy class, spaces, schedules, buffers) as
cloudpickle blobs under ``:serialized:`` in its ``data`` JSON, and ``BaseAlgorithm.load``
unpickles every one: a blob placed in any field (``ep_info_buffer``, say) runs its code as soon
as the zip is loaded. :func:`load_sb3_zip` unpickles nothing unless told to trust the file: each
``:serialized:`` entry goes to SB3 through ``custom_objects`` (so SB3 never decodes it), rebuilt
from the plain-text description SB3 writes beside the blob where prediction needs it (policy
class, ``policy_kwargs``, observation and action spaces) and reset where it does not (buffers,
last observations, training schedules). A zip whose needed entries cannot be rebuilt from their
description is refused with a one-line ValueError naming ``--trust-agent``.

The network weights (``*.pth``) are read by SB3 with ``torch.load(..., weights_only=True)``
(SB3 >= 2.2), which loads tensors only; :func:`load_sb3_zip` refuses an SB3 that does not.
A model loaded untrusted is for prediction: its training state (replay or rollout buffer class,
episode statistics, schedules that are not constant or linear) is not the stored one.
"""

from __future__ import annotations

import ast
import collections
import functools
import importlib
import inspect
import json
import os
import re
import zipfile
import zlib
from typing import Any

import numpy as np
from gymnasium import spaces

#: Command-line flag that allows unpickling (named in every refusal).
TRUST_FLAG = "--trust-agent"
#: Modules (and their submodules) from which ``policy_kwargs`` may name classes.
SAFE_CLASS_MODULES = ("torch.nn", "torch.optim", "stable_baselines3", "sb3_contrib", "train.policies")
_CLASS_RE = re.compile(r"<class '([A-Za-z_][\w.]*)'>")
_CALL_RE = re.compile(r"(\w+)\((.*)\)")


def load_sb3_zip(algo_cls: type, path: str | os.PathLike[str], *, trust: bool = False, device: str = "cpu",
                 class_modules: tuple[str, ...] = SAFE_CLASS_MODULES, **kwargs: Any) -> Any:
    """``algo_cls.load(path, ...)`` that runs no code stored in the zip unless ``trust``.

    Parameters
    ----------
    algo_cls : type
        The SB3 algorithm class (``stable_baselines3.PPO``, ...).
    path : str or PathLike
        The zip.
    trust : bool
        Unpickle the zip's ``:serialized:`` entries as SB3 does (only for files you trust).
    device : str
        Torch device of the model ("cpu").
    class_modules : tuple of str
        Modules whose classes ``policy_kwargs`` may name (an untrusted load imports nothing else).
    **kwargs
        Passed to ``algo_cls.load`` (``env``, ``custom_objects``, attribute overrides).

    Raises
    ------
    ValueError
        One line: the file is not a readable zip, is not an SB3 model, or (untrusted) holds an
        entry prediction needs that cannot be rebuilt without unpickling (names ``--trust-agent``).
    """
    where = os.fspath(path)
    data = read_sb3_data(where)
    if trust:
        return _load(algo_cls, where, device, kwargs)
    if not sb3_reads_weights_only():
        raise ValueError(f"{where}: this stable_baselines3 reads .pth files without torch.load(weights_only=True); "
                         f"upgrade it, or pass {TRUST_FLAG} if you trust the file")
    custom = {}
    for key, item in data.items():
        if isinstance(item, dict) and ":serialized:" in item:
            custom[key] = _rebuild(key, item, data, algo_cls, class_modules, where)
    custom.update(kwargs.pop("custom_objects", None) or {})
    return _load(algo_cls, where, device, {**kwargs, "custom_objects": custom})


def _refuse(where: str, why: str) -> ValueError:
    return ValueError(f"{where}: {why}; loading it would run code stored in the file: "
                      f"pass {TRUST_FLAG} only if you trust it")


def read_sb3_data(where: str) -> dict[str, Any]:
    """An SB3 zip's ``data`` JSON (plain text: nothing is unpickled), after checking every
    member's CRC; a one-line ValueError for a file that is missing, damaged or no SB3 zip."""
    if not os.path.isfile(where):
        raise ValueError(f"agent zip {where!r} is not a file")
    try:
        with zipfile.ZipFile(where) as archive:
            bad = archive.testzip()
            if bad is not None:
                raise ValueError(f"{where}: member {bad!r} is corrupt (CRC mismatch)")
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                raise ValueError(f"{where}: not a Stable-Baselines3 model (needs 'data' and 'policy.pth', has {names})")
            text = archive.read("data").decode("utf-8")
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, zlib.error, OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{where}: not a readable zip ({type(exc).__name__}: {exc}); truncated or damaged?") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: its 'data' is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{where}: its 'data' is not a JSON object")
    return data


def _load(algo_cls: type, where: str, device: str, kwargs: dict[str, Any]) -> Any:
    try:
        return algo_cls.load(where, device=device, **kwargs)
    except ValueError:
        raise
    except (KeyError, AssertionError, RuntimeError, TypeError, AttributeError, zipfile.BadZipFile, EOFError,
            zlib.error) as exc:
        raise ValueError(f"{where}: cannot load as {algo_cls.__name__} ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None


@functools.lru_cache(maxsize=None)
def sb3_reads_weights_only() -> bool:
    """True when SB3's zip loader unpickles its tensors with ``torch.load(weights_only=True)``.

    Read from the installed SB3's source, once per process.
    """
    # Lazy: SB3 brings torch (about 1.1 s), and ahc-eval imports this module at start-up.
    from stable_baselines3.common import save_util

    try:
        source = inspect.getsource(save_util.load_from_zip_file)
    except (OSError, TypeError):
        return False
    calls = re.findall(r"th\.load\(([^)]*)\)", source)
    return bool(calls) and all("weights_only=True" in c for c in calls)


def _rebuild(key: str, item: dict[str, Any], data: dict[str, Any], algo_cls: type,
             class_modules: tuple[str, ...], where: str) -> Any:
    """A stand-in for one ``:serialized:`` entry, built from its description only."""
    desc = {k: v for k, v in item.items() if k not in (":serialized:", ":type:")}
    kind = _class_name(item.get(":type:", ""))
    if key == "policy_class":
        return _policy_class(desc, algo_cls, where)
    if key == "policy_kwargs":
        if kind != "dict":
            raise _refuse(where, f"policy_kwargs is a pickled {kind!r}, not a dict")
        return {k: _plain_or_class(v, f"policy_kwargs[{k!r}]", class_modules, where) for k, v in desc.items()}
    if key in ("observation_space", "action_space"):
        return _space(key, kind, desc, where)
    if key in ("ep_info_buffer", "ep_success_buffer"):
        return collections.deque(maxlen=int(data.get("_stats_window_size", 100)))
    if key in ("lr_schedule", "learning_rate", "clip_range", "clip_range_vf"):
        return _schedule(kind, desc)
    if key == "train_freq":
        return 1  # SB3 rebuilds TrainFreq(1, "step"): it only paces training
    if key == "target_entropy":
        # A numpy scalar in TQC's zips ("auto" would read the env, absent at load). The entropy
        # target only steers training, and training resumes load with trust (the stored value).
        return -1.0
    # _last_obs, _last_episode_starts, _last_original_obs, rollout/replay_buffer_class,
    # action_noise and whatever else SB3 pickles: training state that predict does not read (a
    # model that did need one fails to build, which _load reports in one line)
    return None


def _class_name(text: str) -> str:
    m = _CLASS_RE.fullmatch(str(text))
    return m.group(1).rsplit(".", 1)[-1] if m else ""


#: The project's own policy classes a zip or a config may name, ``(module, class name, algorithm)``:
#: imported by name, as the algorithms' policy aliases are, never unpickled.
PROJECT_POLICY_CLASSES = (("train.recurrent_policies", "SkipLstmPolicy", "recurrentppo"),
                          ("train.policies", "BoostedActorCriticPolicy", "ppo"))


def project_policy_classes(name: str | None = None, module: str | None = None) -> list[type]:
    """The classes of :data:`PROJECT_POLICY_CLASSES` called ``name`` (bare or ``module.Name``)
    or defined in ``module``, imported; only a matching entry's module is imported."""
    return [getattr(importlib.import_module(mod), cls) for mod, cls, _ in PROJECT_POLICY_CLASSES
            if (name is not None and name in (cls, f"{mod}.{cls}")) or (module is not None and module == mod)]


def _policy_class(desc: dict[str, Any], algo_cls: type, where: str) -> type:
    """The one class among ``algo_cls.policy_aliases`` (or :data:`PROJECT_POLICY_CLASSES`) that
    the description names."""
    module = desc.get("__module__")
    project = project_policy_classes(module=module) if isinstance(module, str) else []
    for cls in dict.fromkeys([*getattr(algo_cls, "policy_aliases", {}).values(), *project]):
        if cls.__module__ != module:
            continue
        init = str(desc.get("__init__", ""))
        if f"{cls.__qualname__}.__init__ " in init or set(desc) == set(vars(cls)):
            return cls
    raise _refuse(where, f"its policy class (module {module!r}) is not one of {algo_cls.__name__}'s own policies")


def _plain_or_class(value: Any, name: str, class_modules: tuple[str, ...], where: str) -> Any:
    """A JSON value as stored, or the class a ``"<class 'x.y.Z'>"`` string names (safe modules)."""
    if not isinstance(value, str):
        return value
    m = _CLASS_RE.fullmatch(value)
    if m is None:
        if value.startswith("<") and value.endswith(">"):
            raise _refuse(where, f"{name} is a pickled object ({value[:60]})")
        return value
    dotted = m.group(1)
    module_name, _, attr = dotted.rpartition(".")
    if not any(module_name == p or module_name.startswith(p + ".") for p in class_modules):
        raise _refuse(where, f"{name} names class {dotted!r} outside {list(class_modules)}")
    try:
        obj = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError):
        raise _refuse(where, f"{name} names class {dotted!r}, which does not exist here") from None
    if not isinstance(obj, type):
        raise _refuse(where, f"{name} names {dotted!r}, which is not a class")
    return obj


def _space(key: str, kind: str, desc: dict[str, Any], where: str) -> Any:
    """A gymnasium Box or Discrete from SB3's description of it (shape, dtype, bounds as text)."""
    if kind == "Discrete" and isinstance(desc.get("n"), int):
        return spaces.Discrete(desc["n"], start=int(desc.get("start", 0)))
    if kind != "Box":
        raise _refuse(where, f"its {key} is a pickled {kind or 'object'!r}; only Box and Discrete are rebuilt")
    try:
        shape = tuple(int(n) for n in desc["_shape"])
        dtype = np.dtype(desc["dtype"])
        bounds = [_array_text(desc[b], shape, dtype) for b in ("low", "high")]
    except (KeyError, TypeError, ValueError) as exc:
        raise _refuse(where, f"its {key} description cannot be read ({exc})") from None
    box = spaces.Box(bounds[0], bounds[1], shape, dtype)
    if str(box.low) != desc["low"] or str(box.high) != desc["high"]:
        raise _refuse(where, f"its {key} bounds do not survive a text round trip")
    return box


def _array_text(text: Any, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """An array from numpy's ``str()`` of it (refused when numpy elided values with '...')."""
    if not isinstance(text, str) or "..." in text:
        raise ValueError(f"bounds {text!r} are not a full array print")
    values = [float(v) for v in text.replace("[", " ").replace("]", " ").split()]
    if len(values) != int(np.prod(shape)):
        raise ValueError(f"{len(values)} bounds for shape {shape}")
    return np.array(values, dtype=dtype).reshape(shape)


def _schedule(kind: str, desc: dict[str, Any]) -> Any:
    """Constant/linear SB3 schedules rebuilt from their printed fields; else a constant 0."""
    # Lazy: SB3 brings torch (about 1.1 s), and ahc-eval imports this module at start-up.
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

    text = str(desc.get("value_schedule", "")) if kind == "FloatSchedule" else ""
    if kind in ("ConstantSchedule", "LinearSchedule"):
        text = f"{kind}({', '.join(f'{k}={v}' for k, v in desc.items())})"
    m = _CALL_RE.fullmatch(text)
    if m:
        try:
            fields = {k.strip(): float(ast.literal_eval(v.strip()))
                      for k, v in (part.split("=", 1) for part in m.group(2).split(",") if "=" in part)}
            if m.group(1) == "ConstantSchedule":
                return FloatSchedule(ConstantSchedule(fields["val"]))
            if m.group(1) == "LinearSchedule":
                return FloatSchedule(LinearSchedule(fields["start"], fields["end"], fields["end_fraction"]))
        except (KeyError, ValueError, SyntaxError, TypeError):
            pass
    return FloatSchedule(0.0)
