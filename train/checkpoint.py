"""Checkpoints ``ahc-train --resume`` continues: their step count, their spaces, the
hyperparameters a resumed run takes from its config.

Reading the step count opens only the zip's plain-JSON ``data`` (nothing is unpickled), so a
resume that would train no step is refused before any work; loading the whole model for further
training unpickles it, which is why ``--resume`` asks for ``--trust-agent`` (see
:mod:`train.train`).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from stable_baselines3.common.utils import FloatSchedule

from ahc_env.agent_card import space_mismatches
from ahc_env.sb3_zip import read_sb3_data
from train.config import ENV_ID, TrainConfig


#: Hyperparameters a resumed run takes from its config (the rest stay the checkpoint's).
RESUMABLE = ("learning_rate", "batch_size", "tau", "gamma", "gradient_steps", "n_epochs", "clip_range", "ent_coef",
             "target_entropy")


def apply_resume_hyperparams(model, cfg: TrainConfig) -> None:
    for key in RESUMABLE:
        if key not in cfg.algo_kwargs or not hasattr(model, key):
            continue
        value = cfg.algo_kwargs[key]
        if key == "learning_rate":
            model.learning_rate = value
            model._setup_lr_schedule()
        elif key == "clip_range":
            model.clip_range = FloatSchedule(value)
        elif key == "ent_coef":
            if isinstance(value, (int, float)) and getattr(model, "log_ent_coef", None) is None:
                model.ent_coef_tensor = torch.tensor(float(value))
        elif key == "target_entropy":
            model.target_entropy = float(value)
        else:
            setattr(model, key, value)


def checkpoint_timesteps(path: str | os.PathLike[str]) -> int | None:
    """The env steps a checkpoint was trained for (its zip's ``data`` ``num_timesteps``, plain
    JSON: nothing is unpickled), or ``None`` where the zip does not say; a file that is not a
    readable zip is left to the loader's own one-line error."""
    try:
        data = read_sb3_data(os.fspath(path))
    except ValueError:
        return None
    steps = data.get("num_timesteps")
    return int(steps) if isinstance(steps, (int, float)) and not isinstance(steps, bool) else None


def load_checkpoint(cls, path, env):
    """Load ``path`` for further training on ``env``; ValueError if its spaces differ from the env's."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"checkpoint {path} does not exist")
    try:
        model = cls.load(path, device="cpu")
    except (ValueError, KeyError, RuntimeError, OSError) as exc:
        raise ValueError(f"checkpoint {path} cannot be loaded as {cls.__name__}: {exc}") from None
    check_model_spaces(model, env.observation_space, env.action_space, str(path))
    model.set_env(env)
    return model


def check_model_spaces(model, observation_space, action_space, label: str) -> None:
    """ValueError naming what differs between a model's spaces and an env's."""
    problems = space_mismatches(model, observation_space, action_space, "checkpoint")
    if problems:
        raise ValueError(f"checkpoint {label} was trained on other spaces than this {ENV_ID}: " + "; ".join(problems))
