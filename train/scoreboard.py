"""Score agents next to the baselines on the leaderboard's scenarios (for the README table).

``python -m train.scoreboard [--agents ppo] [--baselines pd mpc mpc-tuned] [--scored-s 1000]
[--seed 0] [--json OUT.json]`` prints a markdown table of heave compensation (%) per scenario,
scored by :func:`eval.harness.run` on the held-out evaluation seed.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

import baselines
from ahc_env.agent_card import load_agent
from ahc_env.metrics import SCORED_S
from eval.harness import run
from eval.scenarios import get_scenario

DEFAULT_SCENARIOS = ("slight", "moderate", "rough", "disturbance", "noise-low", "noise-high", "payload-500",
                     "payload-2000", "friction-low", "friction-high")


def score_all(agents, baselines_, scenarios, scored_s: float, seed: int) -> dict[str, dict[str, float]]:
    table: dict[str, dict[str, float]] = {}
    for name in baselines_:
        ctrl = baselines.make(name)
        table[name] = {sc: run(ctrl, get_scenario(sc), seed, scored_s).score.heave_compensation_pct for sc in scenarios}
    for spec in agents:
        agent = load_agent(spec)
        label = agent.name if agent.name not in table else str(spec)
        table[label] = {sc: run(agent, get_scenario(sc), seed, scored_s, name=agent.name,
                                     agent_kwargs=agent.env_kwargs).score.heave_compensation_pct
                             for sc in scenarios}
    return table


def main(argv=None) -> int:
    torch.set_num_threads(1)
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--agents", nargs="*", default=["ppo"])
    p.add_argument("--baselines", nargs="*", default=["pd", "mpc", "mpc-tuned"])
    p.add_argument("--scenarios", nargs="*", default=list(DEFAULT_SCENARIOS))
    p.add_argument("--scored-s", type=float, default=SCORED_S)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    table = score_all(args.agents, args.baselines, args.scenarios, args.scored_s, args.seed)
    print(f"| policy | {' | '.join(args.scenarios)} |")
    print("|---|" + "---|" * len(args.scenarios))
    for name, row in table.items():
        print(f"| {name} | " + " | ".join(f"{row[s]:.2f}" for s in args.scenarios) + " |")
    print(f"(heave compensation %, evaluation seed {args.seed}, {args.scored_s:g} s scored; {time.perf_counter() - t0:.0f} s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(table, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
