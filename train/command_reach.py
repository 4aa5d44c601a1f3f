"""The command's reach: the clip on a trained agent's swash command widened, its actions kept.

A PPO agent commands ``u_p = command_scale * a`` with ``a`` clipped to [-1, 1]. Trained at a
scale ``S``, its clip binds where its law asks for more, and the classical controllers have no
such clip: at a 1 m setpoint step ``lqg`` commands about 70, and the swash reaches its end stop
within 16 ms instead of the 38 ms a command of 30 takes, so that the payload is 2 cm nearer its
new setpoint through the whole step (README "The command's reach (0.18)").

:func:`rescale_actor` sets the scale to ``S' > S`` and multiplies the actor's linear head, the
action boost's knee (:func:`train.policies.boosted` is homogeneous: ``boosted(c a, c above, b)
= c boosted(a, above, b)``) and its exploration's standard deviation by ``c = S / S'``. The
agent then commands what it did, to float rounding, wherever ``|a| < 1``, and up to ``S'``
where its clip bound. Each candidate reach is validated as ``ahc-train`` validates; the best is
kept only where it validates above the agent as it is.

In a config's ``ahc-train`` section (``train/hyperparams/ppo-distill-6s-history.yml``)::

    command_reach: {scales: [45, 70, 100]}

``ahc-train`` then runs it last, on the best checkpoint after the outcome's gradient; the card
records the table under ``training.command_reach`` and the agent's interface the scale kept. On
an agent already trained::

    python -m train.command_reach runs/ppo/ppo-s2_best.zip --out runs/ppo/ppo-s2_reach.zip
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class ReachSearch:
    """The candidates of the search (a config's ``command_reach`` mapping).

    Attributes
    ----------
    scales : tuple of float
        Candidate command scales, swash command units per unit of action; each one above the
        agent's own is validated, and the agent's own scale is always a candidate (it wins ties).
    """

    scales: tuple[float, ...] = (45.0, 70.0, 100.0)


def check_command_reach(value: Any, who: str) -> dict[str, Any]:
    """``value`` (a config's ``command_reach`` mapping) checked, as a plain dict of every field;
    ValueError naming the bad key or value."""
    from train.config import real_in, settings_with_defaults

    out = settings_with_defaults(value, ReachSearch(), who)
    scales = out["scales"] if isinstance(out["scales"], (list, tuple)) else [out["scales"]]
    if not scales:
        raise ValueError(f"{who}.scales must list at least one value")
    out["scales"] = [real_in(f"{who}.scales", v, 0.0, 1e4, "(]") for v in scales]
    return out


def rescale_actor(model: Any, scale_from: float, scale_to: float) -> None:
    """Rescale ``model``'s actor in place from command scale ``scale_from`` to ``scale_to``.

    Parameters
    ----------
    model : stable_baselines3.PPO
        An agent whose action mean is its linear head's output, boosted or not
        (:class:`train.policies.BoostedActorCriticPolicy`).
    scale_from, scale_to : float
        The agent's command scale and the new one, swash command units per unit of action.

    The head's weights and bias, the boost's knee and the Gaussian's standard deviation are
    multiplied by ``c = scale_from / scale_to``, so that ``scale_to * a`` is the old command
    wherever neither clip binds: a wider reach (``c < 1``) commands more only where the old clip
    bound, a narrower one clips sooner. ``ahc-train --resume`` narrows a widened agent (its card
    records ``training.command_reach``) back to its config's scale this way.
    """
    import torch as th

    from train.policies import actor_head

    if not all(math.isfinite(s) and s > 0 for s in (scale_from, scale_to)):
        raise ValueError(f"scale_from and scale_to must be finite and > 0, got {scale_from!r} and {scale_to!r}")
    c = scale_from / scale_to
    policy = model.policy
    with th.no_grad():
        head = actor_head(model)
        head.weight.mul_(c)
        head.bias.mul_(c)
        policy.log_std.add_(math.log(c))  # the exploration stays the same in command units
    if hasattr(policy, "boost_above"):
        policy.boost_above = policy.boost_above * c
        model.policy_kwargs = {**model.policy_kwargs, "boost_above": policy.boost_above}


def reach_saved_agent(src: str | Path, settings: dict[str, Any], dest: str | Path | None = None,
                      eval_seeds: int = 2, eval_scored_s: float = 100.0, verbose: int = 0) -> dict[str, Any]:
    """Choose the reach of the PPO agent saved at ``src`` (a zip with its ``ahc-train`` card) by
    validation and save it at ``dest`` (default: in its place), card and all.

    Returns what the card records under ``training.command_reach``: the scale before
    (``scale_from``) and kept (``scale``), each candidate's validation mean (``table``:
    ``[scale, mean]``, the agent as it is first), the kept agent's validation and the wall time,
    s. Only a candidate that validates strictly above the agent as it is replaces it.
    """
    import numpy as np

    from train.checkpoint import saved_ppo_agent
    from train.policies import make_odd
    from train.train import save_agent, validate, validation_env_kwargs

    settings = check_command_reach(settings, "command_reach")
    t0 = time.perf_counter()
    src, dest, card, model = saved_ppo_agent(src, dest, "command reach")
    env_kwargs = card["training"]["env_kwargs"]
    if card["training"].get("odd_policy"):
        make_odd(model)  # a loaded zip does not keep the head's bias frozen; an odd actor must stay odd
    interface, extra = card["env_kwargs"], validation_env_kwargs(env_kwargs)
    scale_from = float(interface["command_scale"])
    state = {k: v.clone() for k, v in model.policy.state_dict().items()}
    above = getattr(model.policy, "boost_above", None)

    def set_scale(scale: float) -> None:
        model.policy.load_state_dict(state)
        if above is not None:
            model.policy.boost_above = above
            model.policy_kwargs = {**model.policy_kwargs, "boost_above": above}
        rescale_actor(model, scale_from, scale)

    table, validation = [], {}
    for scale in [scale_from, *sorted(s for s in set(settings["scales"]) if s > scale_from)]:
        set_scale(scale)
        validation[scale] = validate(model, None, {**interface, "command_scale": scale}, eval_seeds, eval_scored_s,
                                     extra_env_kwargs=extra)
        table.append([scale, float(np.mean(list(validation[scale].values())))])
        if verbose:
            print(f"[command reach] scale {scale:g}: validation mean {table[-1][1]:.3f} %", flush=True)
    scale = max(table, key=lambda row: row[1])[0]  # the first (the agent as it is) wins ties
    set_scale(scale)
    found = {"scale_from": scale_from, "scale": scale, "table": table, "validation": validation[scale],
             "wall_s": round(time.perf_counter() - t0, 1)}
    training = {k: v for k, v in card["training"].items() if k not in ("env_kwargs", "sha256", "obs_stats")}
    save_agent(model, None, dest, "ppo", {**env_kwargs, "command_scale": scale}, {**training, "command_reach": found})
    return found


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys

    import numpy as np

    from train.checkpoint import add_stage_arguments, add_validation_arguments, check_validation_arguments

    parser = argparse.ArgumentParser(prog="python -m train.command_reach", description=__doc__.split("\n\n")[0])
    add_stage_arguments(parser)
    parser.add_argument("--scales", type=float, nargs="+", default=list(ReachSearch().scales),
                        help="candidate command scales (the agent's own is always one)")
    add_validation_arguments(parser)
    args = parser.parse_args(argv)
    import torch as th

    th.set_num_threads(1)  # as ahc-train validates: the same choice on any machine's thread count
    try:
        check_validation_arguments(args)
        found = reach_saved_agent(args.agent, {"scales": args.scales}, args.out, args.eval_seeds, args.eval_scored_s,
                                  verbose=1)
    except ValueError as exc:
        print(f"command_reach: error: {exc}", file=sys.stderr)
        return 2
    print(f"command scale {found['scale_from']:g} -> {found['scale']:g}: validation mean "
          f"{np.mean(list(found['validation'].values())):.3f} % ({found['wall_s']:.0f} s); "
          f"saved {Path(args.out).with_suffix('.zip')}")
    return 0


__all__ = ["ReachSearch", "check_command_reach", "reach_saved_agent", "rescale_actor"]


if __name__ == "__main__":
    raise SystemExit(main())
