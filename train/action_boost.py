"""The action boost: the slope of a trained actor's large actions, chosen by the outcome.

A student fitted to a constrained MPC's labels (:mod:`train.distill`) gives its largest commands,
the swash plate's stop-to-stop reversals in saturating seas, at about 0.6 of the label's size:
the squared error's mean rounds a sharp reversal down where the student cannot place it exactly,
and the closed loop pays for it (README "Trained agents"). PPO's gradient did not find the way
back. This stage does, with one or two numbers: the actor's action ``a`` becomes
:func:`train.policies.boosted`, ``a + boost * (a - clip(a, -above, above))``, and ``(above,
boost)`` is the grid point that maximises the mean heave compensation over ``episodes`` draws of
the config's own training mix, scored as the leaderboard scores (:func:`eval.runners.drive`,
:func:`eval.metrics.run_metrics`), every candidate on the same draws (common random numbers).

The draws come from their own seed space (:data:`BOOST_ENTROPY`), disjoint from the validation,
selection and evaluation seeds, so nothing is chosen on a seed that scores the agent. The boosted
actor is a :class:`train.policies.BoostedActorCriticPolicy`: ``PPO.load`` of the zip acts boosted,
and the zip's ``policy_kwargs`` hold ``boost_above`` and ``boost``.

In a config's ``ahc-train`` section (``train/hyperparams/ppo-distill-6s.yml``)::

    action_boost: {above: [0.05, 0.1], boost: [0.5, 1.0, 1.5, 2.0], episodes: 128, scored_s: 200}

``ahc-train`` then runs it on the last model and on the best checkpoint after training; the card
records the table under ``training.action_boost``. On an agent already trained::

    python -m train.action_boost runs/ppo/ppo-s2_best.zip --out runs/ppo/ppo-s2_boosted.zip
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ahc_env.agent_card import NormalizedModel
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode
from ahc_env.metrics import WARMUP_S, score_window

#: Entropy of the search's draws (episode ``i``: ``SeedSequence(BOOST_ENTROPY, spawn_key=(i,))``).
BOOST_ENTROPY = 0xB0057


@dataclass(frozen=True)
class BoostSearch:
    """The grid and the draws of the search (a config's ``action_boost`` mapping).

    Attributes
    ----------
    above : tuple of float
        Candidate thresholds, action units (0, 1): the action is unchanged up to ``|a| = above``.
    boost : tuple of float
        Candidate extra slopes beyond the threshold, >= 0 (0, the actor as trained, is always a
        candidate and wins ties).
    episodes : int
        Draws of the training mix every candidate is scored on.
    scored_s : float
        Seconds scored per draw, after the warm-up :data:`~ahc_env.metrics.WARMUP_S`, s.
    """

    above: tuple[float, ...] = (0.05, 0.1)
    boost: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)
    episodes: int = 128
    scored_s: float = 200.0


def check_action_boost(value: Any, who: str) -> dict[str, Any]:
    """``value`` (a config's ``action_boost`` mapping) checked, as a plain dict of every field;
    ValueError naming the bad key or value."""
    from train.config import real_in, settings_with_defaults, whole_number

    out = settings_with_defaults(value, BoostSearch(), who)
    for key, low, high, ends in (("above", 0.0, 1.0, "()"), ("boost", 0.0, 10.0, "[]")):
        items = out[key] if isinstance(out[key], (list, tuple)) else [out[key]]
        if not items:
            raise ValueError(f"{who}.{key} must list at least one value")
        out[key] = [real_in(f"{who}.{key}", v, low, high, ends) for v in items]
    out["episodes"] = whole_number(f"{who}.episodes", out["episodes"], 1)
    out["scored_s"] = real_in(f"{who}.scored_s", out["scored_s"], 0.0, 1e5, "(]")
    return out


def search_draws(env_kwargs: dict[str, Any], episodes: int, scored_s: float) -> tuple[AHCConfig, list[Any]]:
    """The env layout and the ``episodes`` draws of its training mix that every candidate is scored on."""
    config = AHCConfig.from_kwargs(**{**env_kwargs, "episode_s": WARMUP_S + scored_s, "rope_travel_m": 1e3})
    return config, [draw_episode(config, np.random.SeedSequence(BOOST_ENTROPY, spawn_key=(i,))) for i in range(episodes)]


def search_boost(model: Any, env_kwargs: dict[str, Any], settings: dict[str, Any]) -> dict[str, Any]:
    """Choose the boost of ``model`` (an SB3 PPO whose policy normalises its own observations) on
    draws of ``env_kwargs``'s training mix; ``model`` is left boosted with the choice.

    Returns what a card records: the choice (``above``, ``boost``), the mean heave compensation
    of the actor as trained (``base_pct``) and boosted (``pct``), every candidate's
    (``table``: ``[above, boost, pct]``), the draws and the wall time, s.
    """
    # Lazy: eval's runner and SB3's policies import torch; the config parser imports this module.
    from eval.metrics import run_metrics
    from eval.policies import as_policy, interface_kwargs
    from eval.runners import drive
    from train.policies import with_action_boost

    settings = check_action_boost(settings, "action_boost")
    t0 = time.perf_counter()
    interface = interface_kwargs(env_kwargs)
    config, draws = search_draws(env_kwargs, settings["episodes"], settings["scored_s"])
    window = score_window(settings["scored_s"])
    with_action_boost(model, settings["above"][0], 0.0)
    policy = as_policy(NormalizedModel(model, None, "boost-search", interface))

    def score(above: float, boost: float) -> float:
        model.policy.boost_above, model.policy.boost = float(above), float(boost)
        histories, _ = drive(policy, config, draws)
        return float(np.mean([run_metrics(h, ep.setpoint, window, ep.winch.swash_limit, keep_plot=False)[0]
                              ["heave_compensation_pct"] for h, ep in zip(histories, draws)]))

    base = score(settings["above"][0], 0.0)
    table = [[a, b, score(a, b)] for a in settings["above"] for b in settings["boost"] if b > 0]
    above, boost, pct = max([[settings["above"][0], 0.0, base], *table], key=lambda row: row[2])  # first wins ties
    with_action_boost(model, above, boost)
    return {"above": above, "boost": boost, "base_pct": base, "pct": pct, "table": table,
            "episodes": settings["episodes"], "scored_s": settings["scored_s"], "entropy": BOOST_ENTROPY,
            "wall_s": round(time.perf_counter() - t0, 1)}


def boost_saved_agent(src: str | Path, settings: dict[str, Any], dest: str | Path | None = None,
                      eval_seeds: int = 2, eval_scored_s: float = 100.0) -> dict[str, Any]:
    """Run the search on the PPO agent saved at ``src`` (a zip with its ``ahc-train`` card) and save
    it boosted at ``dest`` (default: in its place), card and all; returns what the card records
    under ``training.action_boost``, the boosted actor's validation scores among it (``eval_seeds``
    and ``eval_scored_s`` as ``ahc-train``'s validation takes them)."""
    from train.checkpoint import saved_ppo_agent
    from train.train import save_agent, validate, validation_env_kwargs

    src, dest, card, model = saved_ppo_agent(src, dest, "action boost")
    env_kwargs = card["training"]["env_kwargs"]
    found = search_boost(model, env_kwargs, settings)
    interface = card["env_kwargs"]
    found["validation"] = validate(model, None, interface, eval_seeds, eval_scored_s,
                                   extra_env_kwargs=validation_env_kwargs(env_kwargs))
    training = {k: v for k, v in card["training"].items() if k not in ("env_kwargs", "sha256", "obs_stats")}
    save_agent(model, None, dest, "ppo", env_kwargs, {**training, "action_boost": found})
    return found


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys

    from train.checkpoint import add_stage_arguments, add_validation_arguments, check_validation_arguments

    parser = argparse.ArgumentParser(prog="python -m train.action_boost", description=__doc__.split("\n\n")[0])
    add_stage_arguments(parser, "where to write the boosted agent (a .zip path; its card beside it)")
    defaults = BoostSearch()
    parser.add_argument("--above", default=",".join(map(str, defaults.above)), help="candidate thresholds, comma-separated")
    parser.add_argument("--boost", default=",".join(map(str, defaults.boost)), help="candidate extra slopes, comma-separated")
    parser.add_argument("--episodes", type=int, default=defaults.episodes)
    parser.add_argument("--scored-s", type=float, default=defaults.scored_s, help="seconds scored per draw")
    add_validation_arguments(parser)
    args = parser.parse_args(argv)
    try:
        settings = {"above": _numbers(args.above, "--above"), "boost": _numbers(args.boost, "--boost"),
                    "episodes": args.episodes, "scored_s": args.scored_s}
        check_validation_arguments(args)
        found = boost_saved_agent(args.agent, check_action_boost(settings, "action_boost"), args.out,
                                  args.eval_seeds, args.eval_scored_s)
    except ValueError as exc:
        print(f"action_boost: error: {exc}", file=sys.stderr)
        return 2
    print(f"above {found['above']:g}, boost {found['boost']:g}: {found['base_pct']:.3f} -> {found['pct']:.3f} % on "
          f"{found['episodes']} training draws ({found['wall_s']:.0f} s); validation mean "
          f"{np.mean(list(found['validation'].values())):.2f} %; saved {Path(args.out).with_suffix('.zip')}")
    return 0


def _numbers(text: str, flag: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{flag} must be comma-separated numbers, got {text!r}") from None


__all__ = ["BOOST_ENTROPY", "BoostSearch", "boost_saved_agent", "check_action_boost", "search_boost", "search_draws"]


if __name__ == "__main__":
    raise SystemExit(main())
