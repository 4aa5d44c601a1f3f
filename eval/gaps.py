"""The causal limit: each learned policy against the best causal classical controller.

A *causal classical controller* is a causal policy of :data:`baselines.NAMES` run as the
package ships it (stored without an ``agent_sha256``); every other causal policy (a trained
agent, a user callable, or one that took a baseline's name, ``lqg@1234abcd``) is *learned* here.

For each learned policy and scenario the table gives its heave compensation, the causal
classical controller best in that scenario (name and value) and ``gap_pp``, the best one's
value minus the policy's in percentage points (positive: the policy trails; same sign as
``gap_to_oracle_pp``). Per scenario the values are the raw heave compensation (a scenario made
worse than doing nothing shows its negative figure), averaged over the stored seeds. The
``composite`` row compares the policy's composite (:func:`eval.report.ranking`) with the causal
classical controller best by composite, so its gap is not the mean of the scenario gaps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import baselines

#: Columns of the gap table, in order.
GAP_COLUMNS = ("policy", "scenario", "policy_pct", "best_causal_classical", "best_causal_classical_pct", "gap_pp",
               "beats")
#: The ``scenario`` of the row comparing composites.
COMPOSITE_ROW = "composite"


def is_causal_classical(rank_row: dict[str, Any]) -> bool:
    """A causal controller of :data:`baselines.NAMES` as shipped (no agent content hash)."""
    return (rank_row["knowledge"] == "causal" and rank_row["policy"] in baselines.NAMES
            and not rank_row.get("agent_sha256"))


def is_learned(rank_row: dict[str, Any]) -> bool:
    """A causal policy that is not a shipped classical controller (an agent or callable)."""
    return rank_row["knowledge"] == "causal" and not is_causal_classical(rank_row)


def _best(scores: dict[str, dict[str, float]], names: Sequence[str], scenario: str) -> tuple[str, float] | None:
    """The name and value of the best of ``names`` in ``scenario`` (a tie: the first named)."""
    best: tuple[str, float] | None = None
    for n in names:
        value = scores.get(n, {}).get(scenario)
        if value is not None and (best is None or value > best[1]):
            best = (n, value)
    return best


def gap_rows(rank_rows: Sequence[dict[str, Any]], table: dict[str, dict[str, float]],
             scenarios: Sequence[str]) -> list[dict[str, Any]]:
    """The gap table: per learned policy, one row per scenario it and a classical controller
    have, then its ``composite`` row.

    Parameters
    ----------
    rank_rows
        :func:`eval.report.ranking` output (policy names with identities).
    table
        policy -> scenario -> heave compensation (%), :func:`eval.report.per_scenario` of the
        same rows (same identities).
    scenarios
        The scenarios in table order.
    """
    classical = [r["policy"] for r in rank_rows if is_causal_classical(r)]
    best_composite = max((r for r in rank_rows if is_causal_classical(r) and r["complete"]),
                         key=lambda r: r["composite_pct"], default=None)
    out: list[dict[str, Any]] = []
    for r in rank_rows:
        if not is_learned(r):
            continue
        mine = table.get(r["policy"], {})
        for sc in scenarios:
            best = _best(table, classical, sc)
            if sc not in mine or best is None:
                continue
            gap = best[1] - mine[sc]
            out.append({"policy": r["policy"], "scenario": sc, "policy_pct": mine[sc],
                        "best_causal_classical": best[0], "best_causal_classical_pct": best[1],
                        "gap_pp": gap, "beats": gap < 0})
        if best_composite is not None and r["complete"]:
            gap = best_composite["composite_pct"] - r["composite_pct"]
            out.append({"policy": r["policy"], "scenario": COMPOSITE_ROW, "policy_pct": r["composite_pct"],
                        "best_causal_classical": best_composite["policy"],
                        "best_causal_classical_pct": best_composite["composite_pct"], "gap_pp": gap,
                        "beats": gap < 0})
    return out


def gap_summary(gaps: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per learned policy: its composite gap and in how many scenarios it beats the best causal
    classical controller of that scenario (``wins`` of ``scenarios``)."""
    out: dict[str, dict[str, Any]] = {}
    for g in gaps:
        s = out.setdefault(g["policy"], {"policy": g["policy"], "wins": 0, "scenarios": 0, "composite": None})
        if g["scenario"] == COMPOSITE_ROW:
            s["composite"] = g
        else:
            s["scenarios"] += 1
            s["wins"] += bool(g["beats"])
    return list(out.values())


def _pct(value: float) -> str:
    return f"{value:.2f}%"


def headline_text(rank_rows: Sequence[dict[str, Any]], table: dict[str, dict[str, float]] | None = None) -> str:
    """The headline of a ranking: the best causal policy against the best preview one and the
    oracle, then each learned policy's composite gap to the best causal classical controller and
    (given the per-scenario ``table``, as for :func:`gap_rows`) in how many scenarios it beats
    that controller."""
    best: dict[str, dict[str, Any]] = {}
    for r in rank_rows:
        if r["complete"] and r["knowledge"] not in best:
            best[r["knowledge"]] = r
    parts = []
    c, p, o = best.get("causal"), best.get("preview"), best.get("oracle")
    if c:
        text = f"Best causal policy {c['policy']} ({_pct(c['composite_pct'])})"
        if p:
            verb = "beats" if c["composite_pct"] > p["composite_pct"] else "trails"
            text += (f" {verb} the best preview policy {p['policy']} ({_pct(p['composite_pct'])}, "
                     f"{p['preview_s']:g} s preview)")
        parts.append(text + ".")
    if o:
        parts.append(f"Physical limit (oracle): {_pct(o['composite_pct'])}.")
    ref = max((r for r in rank_rows if is_causal_classical(r) and r["complete"]),
              key=lambda r: r["composite_pct"], default=None)
    learned = [r for r in rank_rows if is_learned(r) and r["complete"]]
    if ref is None or not learned:
        return " ".join(parts)
    each = []
    for r in learned:
        gap = ref["composite_pct"] - r["composite_pct"]
        text = (f"{r['policy']} {_pct(r['composite_pct'])}, "
                + (f"{gap:.2f} pp behind" if gap > 0 else f"{-gap:.2f} pp ahead"))
        if table is not None:
            mine, theirs = table.get(r["policy"], {}), table.get(ref["policy"], {})
            common = [sc for sc in mine if sc in theirs]
            wins = sum(mine[sc] > theirs[sc] for sc in common)
            text += f", better than it in {wins} of {len(common)} scenarios"
        each.append(text)
    parts.append(f"Learned policies against the best causal classical controller {ref['policy']} "
                 f"({_pct(ref['composite_pct'])}): " + "; ".join(each) + ".")
    return " ".join(parts)


def gap_matrix(gaps: Sequence[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[str]]:
    """The gap table one row per scenario (then ``composite``): the best causal classical
    controller and its value, and per learned policy ``P_pct`` and ``P_gap_pp``; with its columns."""
    policies = list(dict.fromkeys(g["policy"] for g in gaps))
    rows: dict[str, dict[str, Any]] = {}
    for g in gaps:
        row = rows.setdefault(g["scenario"], {"scenario": g["scenario"],
                                              "best_causal_classical": g["best_causal_classical"],
                                              "best_causal_classical_pct": g["best_causal_classical_pct"]})
        row[f"{g['policy']}_pct"] = g["policy_pct"]
        row[f"{g['policy']}_gap_pp"] = g["gap_pp"]
    ordered = [r for k, r in rows.items() if k != COMPOSITE_ROW] + ([rows[COMPOSITE_ROW]] if COMPOSITE_ROW in rows else [])
    columns = ["scenario", "best_causal_classical", "best_causal_classical_pct"]
    for p in policies:
        columns += [f"{p}_pct", f"{p}_gap_pp"]
    return ordered, columns


def gap_lines(gaps: Sequence[dict[str, Any]]) -> list[str]:
    """One line per learned policy: its composite gap and in how many scenarios it beats the
    best causal classical controller of each (:func:`gap_summary`)."""
    out = []
    for s in gap_summary(gaps):
        c = s["composite"]
        text = f"{s['policy']}: better than the best causal classical controller of a scenario in {s['wins']} of " \
               f"{s['scenarios']} scenarios"
        if c is not None:
            text += (f"; composite {c['policy_pct']:.2f}% against {c['best_causal_classical']}'s "
                     f"{c['best_causal_classical_pct']:.2f}% ({c['gap_pp']:+.2f} pp gap)")
        out.append(text + ".")
    return out
