"""Copy a trained agent into ``train/agents/`` (the shipped agents), with its curve.

``python -m train.ship RUN/NAME_best.zip SHIPPED_NAME [--curve RUN/NAME_curve.csv]``

The zip is re-saved with the optimisers' moment estimates dropped (they are only needed to
continue training; ``ahc-train --resume`` restarts them), which halves its size. The card is
copied with its ``name`` set; the learning-curve CSV and its PNG plot are written beside it.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import torch

from ahc_env.agent_card import agents_dir, algo_class, file_sha256, write_card
from train.train import plot_curve


def ship(src: str | Path, name: str, curve: str | Path | None = None, dest: Path | None = None) -> Path:
    torch.set_num_threads(1)
    src = Path(src)
    card = json.loads(src.with_suffix(".json").read_text())
    model = algo_class(card["algo"]).load(src, device="cpu")
    for module in (model.policy, getattr(model.policy, "actor", None), getattr(model.policy, "critic", None)):
        opt = getattr(module, "optimizer", None) if module is not None else None
        if opt is not None:
            opt.state.clear()
    if getattr(model, "ent_coef_optimizer", None) is not None:
        model.ent_coef_optimizer.state.clear()
    dest = agents_dir() if dest is None else Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = dest / f"{name}.zip"
    model.save(out)
    card["name"] = name
    card["training"]["sha256"] = file_sha256(out)
    card["training"]["shipped_from"] = src.name
    write_card(out, card)
    if curve is not None:
        shutil.copyfile(curve, dest / f"{name}_curve.csv")
        plot_curve(dest / f"{name}_curve.csv", dest / f"{name}_curve.png", f"{name}: validation heave compensation")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("src")
    p.add_argument("name")
    p.add_argument("--curve", default=None)
    args = p.parse_args(argv)
    print(ship(args.src, args.name, args.curve))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
