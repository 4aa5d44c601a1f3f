"""``ahc-train --seeds 0,1,2``: one agent per training seed, here one after another or as Ray tasks.

Agent ``NAME`` with seed ``s`` is ``NAME-s<s>`` (``OUT/NAME-s<s>.zip``, its card, its best model
and its learning curve). With ``executor="ray"`` each seed is one Ray task of one CPU
(:func:`eval.ray_support.ray_init`: a local instance or a cluster); the task trains in a
scratch folder where it runs and returns the files, which this process writes to ``OUT``, so
a cluster needs no shared file system. Both executors call the same :func:`train.train.train`:
an agent is the same whichever ran it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

#: The executors of ``ahc-train --seeds``.
EXECUTORS = ("local", "ray")


def seed_name(name: str, seed: int) -> str:
    """The agent name of training seed ``seed``: ``NAME-s<seed>``."""
    return f"{name}-s{int(seed)}"


def train_files(kwargs: dict[str, Any], seed: int, name: str) -> dict[str, bytes]:
    """Train one seed in a scratch folder and return its files (name -> bytes). Runs in a Ray task."""
    from train.train import train  # lazy: torch and SB3 load in the task, not in the driver

    with tempfile.TemporaryDirectory(prefix="ahc-train-") as scratch:
        train(**{**kwargs, "seed": int(seed), "name": name, "out": scratch, "tensorboard": None})
        return {p.name: p.read_bytes() for p in Path(scratch).iterdir() if p.is_file()}


def train_seeds(kwargs: dict[str, Any], seeds: list[int], executor: str = "local", ray_address: str | None = None,
                num_cpus: int | None = None) -> list[Path]:
    """Train one agent per seed with :func:`train.train.train` arguments ``kwargs``; return the zips.

    ``kwargs["name"]`` (default: the algorithm) is suffixed ``-s<seed>``; ``kwargs["out"]`` is
    where every agent lands.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    base = kwargs.get("name") or str(kwargs["algo"]).lower()
    out = Path(kwargs.get("out", "runs"))
    if executor == "local":
        from train.train import train  # lazy: torch and SB3 load when training starts

        return [train(**{**kwargs, "seed": int(s), "name": seed_name(base, s)}) for s in seeds]
    from eval.ray_support import ray_init  # lazy: the optional extra

    ray = ray_init(ray_address, num_cpus)
    task = ray.remote(num_cpus=1)(train_files)
    refs = {task.remote(kwargs, int(s), seed_name(base, s)): s for s in seeds}
    paths: dict[int, Path] = {}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        s = refs[ready[0]]
        out.mkdir(parents=True, exist_ok=True)
        for fname, data in ray.get(ready[0]).items():  # each agent as soon as it is trained
            tmp = out / (fname + ".tmp")
            tmp.write_bytes(data)
            tmp.replace(out / fname)
        paths[s] = out / f"{seed_name(base, s)}.zip"
        if kwargs.get("verbose"):
            print(f"seed {s}: saved {paths[s]}", flush=True)
    return [paths[int(s)] for s in seeds]


__all__ = ["EXECUTORS", "seed_name", "train_files", "train_seeds"]
