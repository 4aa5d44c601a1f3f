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
from typing import Any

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


def add_stage_arguments(parser: Any, out_help: str = "where to write the result (a .zip path; its card beside it)"
                        ) -> None:
    """The arguments of a stage's command on a saved agent (:func:`saved_ppo_agent`): the agent and
    ``--out``; :func:`add_validation_arguments` adds the validation's."""
    parser.add_argument("agent", help="a PPO agent's zip written by ahc-train (its card beside it)")
    parser.add_argument("--out", required=True, help=out_help)


def add_validation_arguments(parser: Any) -> None:
    """``--eval-seeds`` and ``--eval-scored-s``, as ``ahc-train``'s validation takes them."""
    parser.add_argument("--eval-seeds", type=int, default=2, help="validation episodes per condition (as ahc-train's)")
    parser.add_argument("--eval-scored-s", type=float, default=100.0, help="validation seconds scored (as ahc-train's)")


def check_validation_arguments(args: Any) -> None:
    """ValueError naming both unless ``--eval-seeds >= 1`` and ``--eval-scored-s > 0``."""
    if args.eval_seeds < 1 or not args.eval_scored_s > 0:
        raise ValueError(f"--eval-seeds must be >= 1 and --eval-scored-s > 0, got {args.eval_seeds} and "
                         f"{args.eval_scored_s}")


def saved_ppo_agent(src: str | os.PathLike[str], dest: str | os.PathLike[str] | None, stage: str):
    """A PPO agent ``ahc-train`` saved, for a stage that rewrites it (the action boost, pathwise):
    ``(src, dest, card, model)``, ``dest`` the zip path to write (``src`` itself by default).

    ValueError, naming ``stage``, if ``dest`` is in the shipped agents' folder, the card is missing
    or lacks ``training.env_kwargs``, the observations are normalised outside the policy, or the
    agent is not a PPO agent's own action (another algorithm, or a residual agent).
    """
    import json

    from stable_baselines3 import PPO

    from ahc_env.agent_card import agents_dir
    from ahc_env.sb3_zip import load_sb3_zip

    src = Path(src).with_suffix(".zip")
    dest = src if dest is None else Path(dest).with_suffix(".zip")
    if dest.resolve().parent == agents_dir().resolve():
        raise ValueError(f"the {stage}'s output {dest} is in the shipped agents' folder; write it elsewhere and ship "
                         "it with python -m train.ship")
    try:
        card = json.loads(src.with_suffix(".json").read_text())
        card["training"]["env_kwargs"]
    except (OSError, ValueError, KeyError, TypeError):
        raise ValueError(f"agent {src}: needs the card ahc-train writes beside it ({src.with_suffix('.json').name}, "
                         "with training.env_kwargs)") from None
    if card.get("obs_normalization"):
        raise ValueError(f"agent {src}: its card normalises the observations outside the policy; the {stage} needs "
                         "an agent whose policy normalises them itself (obs_scaling: physical)")
    if str(card.get("algo", "")).lower() != "ppo" or card.get("residual"):
        raise ValueError(f"agent {src}: the {stage} is for a PPO agent's own action, not "
                         f"{'a residual agent' if card.get('residual') else str(card.get('algo')).upper()}")
    return src, dest, card, load_sb3_zip(PPO, src)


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
