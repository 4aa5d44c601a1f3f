"""Copy a trained agent into ``train/agents/`` (the shipped agents), with its curve.

``python -m train.ship RUN/NAME_best.zip SHIPPED_NAME [--curve RUN/NAME_curve.csv]``

The zip is re-saved with the optimisers' moment estimates dropped (they are only needed to
continue training; ``ahc-train --resume`` restarts them), which halves its size, and with the
observation statistics inside its policy (:func:`train.policies.baked_normalization`), so the
zip alone acts as the leaderboard scores it: a card from before that (statistics in
``obs_normalization``) is rewritten with ``obs_normalization: null``, ``normalization:
"in-policy"`` and the statistics kept in ``training.obs_stats``. The card is copied with its
``name`` and ``sha256`` set; the learning-curve CSV and its PNG plot are written beside it.
``python -m train.ship train/agents/ppo.zip ppo`` re-saves a shipped agent in place.

``python -m train.ship ppo --zoo FOLDER`` writes the layout rl-baselines3-zoo's ``enjoy`` reads
(:func:`write_zoo_layout`), so that ``python -m rl_zoo3.enjoy --algo ppo --env AHC-v0
--gym-packages ahc_env -f FOLDER --exp-id 1`` runs the agent.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path
from typing import Any

import torch
import yaml

from ahc_env.agent_card import (IN_POLICY, ObsNormalizer, agents_dir, algo_class, file_sha256, read_card,
                                shipped_agents, write_card)
from ahc_env.sb3_zip import load_sb3_zip
from train.policies import baked_normalization, normalizing_extractors
from train.train import plot_curve


def in_policy_card(card: dict[str, Any], model: Any) -> tuple[dict[str, Any], ObsNormalizer | None]:
    """The card with its statistics moved into the policy, and the normaliser to bake (None when
    there is nothing to bake: no statistics, already baked, or a policy that cannot hold them)."""
    stats = card.get("obs_normalization")
    if not stats or not normalizing_extractors(model.policy):
        return card, None
    if any(not ex.is_identity() for ex in normalizing_extractors(model.policy)):
        raise ValueError("the policy already holds a normaliser and the card has obs_normalization too")
    training = {**card.get("training", {}), "obs_stats": stats}
    return {**card, "obs_normalization": None, "normalization": IN_POLICY, "training": training}, \
        ObsNormalizer.from_stats(stats)


def ship(src: str | Path, name: str, curve: str | Path | None = None, dest: Path | None = None) -> Path:
    torch.set_num_threads(1)
    src = Path(src)
    card = json.loads(src.with_suffix(".json").read_text())
    # A run's own checkpoint (or a shipped agent being re-saved): the developer's file.
    model = load_sb3_zip(algo_class(card["algo"]), src, trust=True, device="cpu")
    for module in (model.policy, getattr(model.policy, "actor", None), getattr(model.policy, "critic", None)):
        opt = getattr(module, "optimizer", None) if module is not None else None
        if opt is not None:
            opt.state.clear()
    if getattr(model, "ent_coef_optimizer", None) is not None:
        model.ent_coef_optimizer.state.clear()
    dest = agents_dir() if dest is None else Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = dest / f"{name}.zip"
    in_place = out.resolve() == src.resolve()
    card, normalizer = in_policy_card(card, model)
    partial = out.with_name(out.stem + ".partial.zip")  # the shipped zip is replaced in one step
    with baked_normalization(model, normalizer):
        model.save(partial)
    os.replace(partial, out)
    card["name"] = name
    card["training"]["sha256"] = file_sha256(out)
    if not in_place:
        card["training"]["shipped_from"] = src.name
    write_card(out, card)
    if curve is not None:
        shutil.copyfile(curve, dest / f"{name}_curve.csv")
        plot_curve(dest / f"{name}_curve.csv", dest / f"{name}_curve.png", f"{name}: validation heave compensation")
    return out


#: Experiment number of the zoo layout (``--exp-id 1``).
ZOO_EXP_ID = 1


def write_zoo_layout(agent: str | Path, folder: str | Path) -> Path:
    """Lay out an agent (a shipped name or a zip with its card) as rl-baselines3-zoo's ``enjoy``
    finds a trained model: ``FOLDER/ALGO/ENV_1/ENV.zip`` and ``FOLDER/ALGO/ENV_1/ENV/config.yml``
    (the card's interface ``env_kwargs``, ``normalize: false``). Only an agent that normalises
    inside its policy qualifies (the zoo would need a pickled ``vecnormalize.pkl`` otherwise);
    returns the zip written.
    """
    shipped = shipped_agents()
    src = shipped[str(agent)] if str(agent) in shipped else Path(agent)
    card = read_card(src)
    if not card or card.get("obs_normalization"):
        raise ValueError(f"agent {agent}: needs a card and its normalisation inside the policy "
                         f"(re-save it with python -m train.ship {src} NAME)")
    env_id = card.get("env_id", "AHC-v0")
    run = Path(folder) / card["algo"] / f"{env_id}_{ZOO_EXP_ID}"
    (run / env_id).mkdir(parents=True, exist_ok=True)
    out = run / f"{env_id}.zip"
    shutil.copyfile(src, out)
    config = {"env_kwargs": dict(card.get("env_kwargs", {})), "normalize": False}
    (run / env_id / "config.yml").write_text(yaml.safe_dump(config, sort_keys=True))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("src", help="the run's zip (or, with --zoo, a shipped agent's name or a zip)")
    p.add_argument("name", nargs="?", help="the shipped name")
    p.add_argument("--curve", default=None)
    p.add_argument("--zoo", metavar="FOLDER", help="write the rl-baselines3-zoo layout of SRC into FOLDER instead")
    args = p.parse_args(argv)
    if args.zoo:
        print(write_zoo_layout(args.src, args.zoo))
        return 0
    if not args.name:
        p.error("NAME is required (unless --zoo)")
    print(ship(args.src, args.name, args.curve))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
