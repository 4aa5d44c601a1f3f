"""Leaderboard ranking, the tables of a suite run, and its markdown report.

Composite score
---------------
A policy's **composite score** is the mean, over the scenarios of the suite
(:data:`eval.suite.SUITE`, v2: the three sea states, disturbance, two noise levels, three offsets
and six robustness conditions of v1, and the six "real sensors and hard seas" scenarios, each
weighted equally), of its heave compensation (%) floored at 0: a policy that moves the payload
more than doing nothing scores 0 in that scenario, not -300, so one catastrophic scenario costs
at most 1/21 of the range instead of swamping the rest. Beside the composite over all
(``composite_pct``) the ranking shows it over the 15 of suite v1
(``composite_paper_pct``, :data:`eval.scenarios.PAPER_SCENARIOS`; what a v1 leaderboard called
its composite, so old and new rows compare on it) and over the 6 added in v2
(``composite_hard_pct``, :data:`eval.scenarios.HARD_SCENARIOS`).
The plain mean is shown beside it (``mean_pct``). Scores are averaged over the seeds stored
for a scenario. Only rows at the standard conditions count (no ``--hs/--tp/--heading/
--payload-mass`` override) and at one scored duration (the longest stored, normally 1000 s).
A policy is ranked only if it has every scenario of the suite (all 21); others are listed with
their partial score and no rank (rows of a v1 run: their 15-scenario composite). Ranks are
within a knowledge class (``causal``, ``preview``, ``oracle``): a causal policy and a preview
policy are not rivals. ``gap_to_oracle_pp`` is the
oracle's composite minus the policy's, in percentage points: how far it is from the physical
limit on the same records.

The causal limit
----------------
:func:`causal_gaps` sets each learned causal policy (an agent or callable) against the best
causal classical controller (a shipped causal baseline) per scenario and in the composite
(:mod:`eval.gaps`); the report, the suite's summary and ``ahc-eval leaderboard --view gaps`` show it.

Statistics over seeds
---------------------
With several evaluation seeds (``ahc-eval --seeds 0-9``) each ranked policy also gets, over its
``seeds x scenarios`` score matrix (floored at 0; :mod:`eval.stats`), the interquartile mean
``iqm_pct`` and its 95 % stratified-bootstrap interval ``ci95_low_pct``..``ci95_high_pct``
(Agarwal et al. 2021), and ``ci_overlaps`` names the policies of its class whose interval
overlaps its own: the data cannot tell those apart. With one seed there is no interval.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from typing import Any

import ahc_env
from ahc_env.policy import KNOWLEDGE
from eval.formats import to_markdown
from eval.gaps import gap_lines, gap_matrix, gap_rows, headline_text
from eval.paper import PAPER_COMPENSATION_PCT, TABLE_LABELS
from eval.scenarios import HARD_SCENARIOS, PAPER_SCENARIOS, SCENARIOS, SEA_STATE_SCENARIOS, SUITE_VERSION
from eval.stats import (STATS_COLUMNS, add_seed_stats, compact_seeds, mean_over_seeds, overlap_lines,
                        training_seed_rows)

#: Scenarios of the composite score (every named scenario).
COMPOSITE_SCENARIOS = tuple(SCENARIOS)
DISTURBANCE_NOISE = ("disturbance", "noise-low", "noise-high")
OFFSETS = ("offset-90", "offset-135", "offset-180")
ROBUSTNESS = ("payload-500", "payload-2000", "friction-low", "friction-high", "bulk-low", "bulk-high")

#: Columns of the ranking, in order.
RANKING_COLUMNS = ("rank", "policy", "knowledge", "preview_s", "control_dt", "composite_pct", "gap_to_oracle_pp",
                   "composite_paper_pct", "composite_hard_pct", "mean_pct", "seeds", "iqm_pct", "ci95_low_pct",
                   "ci95_high_pct", "ci_overlaps", "sea_states_pct", "robustness_pct", "worst_scenario", "worst_pct",
                   "scenarios", "agent_sha256")
#: Columns of the per-run leaderboard rows as printed (JSON/CSV; the table drops the last 5), in
#: order (the database's columns are :data:`eval.db.RUN_COLUMNS`).
RUN_TABLE_COLUMNS = ("policy", "knowledge", "preview_s", "control_dt", "scenario", "seed", "duration_s",
               "heave_compensation_pct", "rms_uncompensated_m", "rms_compensated_m", "rms_command",
               "saturation_fraction", "peak_payload_m", "overshoot_m", "settling_time_s", "agent_sha256",
               "package_version", "created_utc", "scenario_version", "scenario_overrides", "sim_wall_s", "id")


def _mean(values: Iterable[float]) -> float | None:
    v = [x for x in values if x is not None]
    return sum(v) / len(v) if v else None


def standard_rows(rows: Sequence[dict[str, Any]], duration_s: float | None = None,
                  overrides: bool = False) -> tuple[list[dict[str, Any]], float | None]:
    """Rows at the standard conditions (or any, with ``overrides``) and one duration (the
    longest stored by default)."""
    std = [r for r in rows if overrides or not r.get("scenario_overrides")]
    if not std:
        return [], duration_s
    if duration_s is None:
        duration_s = max(float(r["duration_s"]) for r in std)
    return [r for r in std if abs(float(r["duration_s"]) - duration_s) < 1e-9], duration_s


def _group_composite(scores: dict[str, float], have: Sequence[str], group: Sequence[str]) -> float | None:
    """The composite over ``group`` (floored at 0), only where the policy has all of it there
    and ``group`` lies within the ranked scenarios (a partial group would not compare)."""
    if not all(s in have for s in group):
        return None
    return _mean(max(0.0, scores[s]) for s in group)


def per_scenario(rows: Sequence[dict[str, Any]], key: str = "heave_compensation_pct") -> dict[str, dict[str, float]]:
    """policy -> scenario -> ``key`` averaged over seeds."""
    acc: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        if r.get(key) is None:
            continue
        acc.setdefault(r["policy"], {}).setdefault(r["scenario"], []).append(float(r[key]))
    return {p: {s: sum(v) / len(v) for s, v in d.items()} for p, d in acc.items()}


def with_identities(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` with each policy named by its identity: a name stored with more than one
    ``agent_sha256`` (a retrained agent, or another policy that took a baseline's or a shipped
    agent's name before names were checked) becomes ``NAME@SHA8`` for each hash (plain ``NAME``
    for no hash), so rows of different content are never averaged together or shown under
    one name."""
    hashes: dict[str, set[str | None]] = {}
    for r in rows:
        hashes.setdefault(r["policy"], set()).add(r.get("agent_sha256"))
    out = []
    for r in rows:
        sha = r.get("agent_sha256")
        if len(hashes[r["policy"]]) > 1 and sha:
            r = {**r, "policy": f"{r['policy']}@{sha[:8]}"}
        out.append(r)
    return out


def ranking(rows: Sequence[dict[str, Any]], scenarios: Sequence[str] = COMPOSITE_SCENARIOS,
            duration_s: float | None = None, overrides: bool = False) -> list[dict[str, Any]]:
    """The leaderboard: one row per policy identity (name and content, see
    :func:`with_identities`) with its composite score, ranked within its class.

    ``overrides`` counts rows run with condition overrides too (a suite run with ``--hs``...).
    """
    std, duration_s = standard_rows(with_identities(rows), duration_s, overrides)
    table = per_scenario(std)
    meta: dict[str, dict[str, Any]] = {}
    for r in std:
        meta[r["policy"]] = r  # the latest row describes the policy
    suite = list(scenarios)
    out = []
    for policy, scores in table.items():
        have = [s for s in suite if s in scores]
        if not have:
            continue
        worst = min(have, key=lambda s: scores[s])
        m = meta[policy]
        out.append({
            "rank": None, "policy": policy, "knowledge": m["knowledge"], "preview_s": m["preview_s"],
            "control_dt": m["control_dt"], "composite_pct": _mean(max(0.0, scores[s]) for s in have),
            "gap_to_oracle_pp": None,
            "composite_paper_pct": _group_composite(scores, have, PAPER_SCENARIOS),
            "composite_hard_pct": _group_composite(scores, have, HARD_SCENARIOS),
            "mean_pct": _mean(scores[s] for s in have),
            "sea_states_pct": _mean(scores[s] for s in have if base_name(s) in SEA_STATE_SCENARIOS),
            # v1's twelve conditions beyond the sea states (the v2 six have composite_hard_pct),
            # so the column compares with a v1 leaderboard's
            "robustness_pct": _mean(scores[s] for s in have if base_name(s) in PAPER_SCENARIOS
                                    and base_name(s) not in SEA_STATE_SCENARIOS),
            "worst_scenario": worst, "worst_pct": scores[worst],
            "scenarios": f"{len(have)}/{len(suite)}", "complete": len(have) == len(suite),
            "agent_sha256": (m.get("agent_sha256") or "")[:12] or None, "duration_s": duration_s,
        })
    add_seed_stats(out, std, suite)
    oracle = [r for r in out if r["knowledge"] == "oracle" and r["complete"]]
    limit = max((r["composite_pct"] for r in oracle), default=None)
    for r in out:
        if limit is not None and r["complete"]:
            r["gap_to_oracle_pp"] = limit - r["composite_pct"]
    out.sort(key=lambda r: (KNOWLEDGE.index(r["knowledge"]) if r["knowledge"] in KNOWLEDGE else 9,
                            not r["complete"], -r["composite_pct"]))
    counters: dict[str, int] = {}
    for r in out:
        if r["complete"]:
            counters[r["knowledge"]] = counters.get(r["knowledge"], 0) + 1
            r["rank"] = counters[r["knowledge"]]
    return out


def headline(rank_rows: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]] | None = None,
             overrides: bool = False, scenarios: Sequence[str] = COMPOSITE_SCENARIOS) -> str:
    """The best causal policy against the best preview one and the limit, then each learned
    policy's composite gap to the best causal classical controller and (given the run ``rows``)
    in how many of ``scenarios`` it beats that controller (:func:`eval.gaps.headline_text`)."""
    table = None if rows is None else _scenario_table(rank_rows, rows, overrides, scenarios)
    return headline_text(rank_rows, table)


def _scenario_table(rank_rows: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]], overrides: bool,
                    scenarios: Sequence[str]) -> dict[str, dict[str, float]]:
    """policy -> scenario -> heave compensation of the rows ``rank_rows`` ranked, in ``scenarios``."""
    duration_s = next((r.get("duration_s") for r in rank_rows), None)
    table = per_scenario(standard_rows(with_identities(rows), duration_s, overrides)[0])
    keep = set(scenarios)
    return {p: {sc: v for sc, v in d.items() if sc in keep} for p, d in table.items()}


def causal_gaps(rank_rows: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]], overrides: bool = False,
                scenarios: Sequence[str] = COMPOSITE_SCENARIOS) -> list[dict[str, Any]]:
    """Each learned causal policy against the best causal classical controller, per scenario and
    in the composite (:func:`eval.gaps.gap_rows`; columns :data:`eval.gaps.GAP_COLUMNS`)."""
    return gap_rows(rank_rows, _scenario_table(rank_rows, rows, overrides, scenarios), scenarios)


def training_seed_table(rank_rows: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]],
                        scenarios: Sequence[str] = COMPOSITE_SCENARIOS) -> list[dict[str, Any]]:
    """Agents trained on several seeds: the composite's spread and the pooled IQM
    (:func:`eval.stats.training_seed_rows`, over the rows' standard scenarios)."""
    duration_s = next((r.get("duration_s") for r in rank_rows), None)
    standard = standard_rows(with_identities(rows), duration_s, False)[0]
    return training_seed_rows(rank_rows, standard, scenarios)


# --------------------------------------------------------------------------- suite tables


def _label(policy: str) -> str:
    return TABLE_LABELS.get(policy, policy)


def base_name(scenario: str) -> str:
    """The named scenario a row is of (``moderate+custom`` -> ``moderate``)."""
    return str(scenario).split("+", 1)[0]


def sea_state_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Tables 4-6: every policy on the three sea states, the paper's figure beside ours."""
    out = []
    for sea in SEA_STATE_SCENARIOS:
        for r in rows:
            if base_name(r["scenario"]) != sea:
                continue
            custom = r["scenario"] != sea
            paper = None if custom else PAPER_COMPENSATION_PCT.get(sea, {}).get(_label(r["policy"]))
            out.append({"sea_state": sea, "policy": r["policy"], "knowledge": r["knowledge"],
                        "rms_uncompensated_m": r["rms_uncompensated_m"], "rms_compensated_m": r["rms_compensated_m"],
                        "heave_compensation_pct": r["heave_compensation_pct"], "paper_pct": paper,
                        "saturation_fraction": r["saturation_fraction"], "rms_command": r["rms_command"]})
    return out


def scenario_matrix(rows: Sequence[dict[str, Any]], scenarios: Sequence[str], key: str = "heave_compensation_pct",
                    extra: Sequence[tuple[str, str]] = ()) -> list[dict[str, Any]]:
    """One row per policy, one column per scenario (``key``), plus ``(scenario, metric)`` extras."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        name = base_name(r["scenario"])
        if name not in scenarios:
            continue
        row = out.setdefault(r["policy"], {"policy": r["policy"], "knowledge": r["knowledge"]})
        row[name] = r.get(key)
        for sc, metric in extra:
            if name == sc:
                row[f"{sc} {metric}"] = r.get(metric)
    return list(out.values())


def offset_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Offset tracking (Fig. 13): compensation of the tracking error, overshoot, settling."""
    out = []
    for r in rows:
        if base_name(r["scenario"]) in OFFSETS:
            out.append({"policy": r["policy"], "scenario": r["scenario"],
                        "heave_compensation_pct": r["heave_compensation_pct"], "overshoot_m": r["overshoot_m"],
                        "settling_time_s": r["settling_time_s"], "peak_payload_m": r["peak_payload_m"]})
    return out


# --------------------------------------------------------------------------- the report


GAP_TITLE = ("The causal limit: each learned policy against the best causal classical controller "
             "(heave compensation %; gap_pp = best minus policy, positive: the policy trails)")
SEA_COLUMNS = ("sea_state", "policy", "knowledge", "rms_uncompensated_m", "rms_compensated_m",
               "heave_compensation_pct", "paper_pct", "saturation_fraction")
OFFSET_COLUMNS = ("policy", "scenario", "heave_compensation_pct", "overshoot_m", "settling_time_s")


def suite_tables(rows: Sequence[dict[str, Any]], scenarios: Sequence[str] | None = None
                 ) -> list[tuple[str, list[dict[str, Any]], Sequence[str]]]:
    """(title, rows, columns) of every table of a suite run, in report order; the ranking is
    over ``scenarios`` (default: the whole suite)."""
    tables = []
    chosen = list(scenarios or COMPOSITE_SCENARIOS)
    rank = ranking(rows, chosen, overrides=True)
    what = "the suite" if set(chosen) == set(COMPOSITE_SCENARIOS) else f"{len(chosen)} scenarios"
    seeds = {r.get("seed") for r in rows}
    cols = RANKING_COLUMNS[:-1] if len(seeds) > 1 else tuple(c for c in RANKING_COLUMNS[:-1] if c not in STATS_COLUMNS)
    tables.append((f"Leaderboard (composite = mean over {what} of heave compensation % floored at 0, "
                   "ranked within class" + (f"; IQM and 95 % interval over {len(seeds)} seeds" if len(seeds) > 1 else "")
                   + ")", rank, cols))
    gaps = causal_gaps(rank, rows, overrides=True, scenarios=chosen)
    if gaps:
        matrix, gap_cols = gap_matrix(gaps)
        tables.append((GAP_TITLE, matrix, gap_cols))
    if len(seeds) > 1:
        rows = mean_over_seeds(rows)
    for sea in SEA_STATE_SCENARIOS:
        sub = [r for r in sea_state_rows(rows) if r["sea_state"] == sea]
        if sub:
            n = {"slight": 4, "moderate": 5, "rough": 6}[sea]
            tables.append((f"Table {n}: {sea} sea (heave compensation %, paper's beside ours)", sub, SEA_COLUMNS))
    present = {base_name(r["scenario"]) for r in rows}
    for title, names, extra in (
            ("Disturbance and sensor noise (heave compensation %)", DISTURBANCE_NOISE,
             [("noise-high", "saturation_fraction")]),
            ("Robustness: payload mass, friction, bulk modulus (heave compensation %)", ROBUSTNESS, []),
            ("Suite v2: real sensors (realistic MRU) and hard seas (heave compensation %)", HARD_SCENARIOS,
             [("beam-saturation", "saturation_fraction")])):
        cols = [s for s in names if s in present]
        if cols:
            matrix = scenario_matrix(rows, cols, extra=[e for e in extra if e[0] in present])
            tables.append((title, matrix, ["policy", "knowledge", *cols,
                                           *[f"{sc} {m}" for sc, m in extra if sc in present]]))
    offs = offset_rows(rows)
    if offs:
        tables.append(("Offset tracking, 1 m step on at 300 s and off at 600 s (Fig. 13)", offs, OFFSET_COLUMNS))
    return tables


def markdown_report(suite: Any, figures: Sequence[str] = (), db_path: str | None = None,
                    total_wall_s: float | None = None) -> str:
    """The markdown report of a :class:`eval.suite.SuiteResult`."""
    rows = suite.rows()
    first = suite.records[0].prepared if suite.records else None
    lines = ["# ahc-eval report", ""]
    lines.append(f"- suite id `{suite.suite_id}` (suite v{SUITE_VERSION}), ahc-gym {ahc_env.__version__}")
    if first is not None:
        seeds = sorted({r.prepared.seed for r in suite.records if r.prepared.seed is not None})
        what = f"seed {first.seed}" if len(seeds) <= 1 else f"seeds {compact_seeds(seeds)} ({len(seeds)})"
        lines.append(f"- evaluation {what}, scored {first.window[0]:g}-{first.window[1]:g} s "
                     f"({first.scored_s:g} s) at the 1 ms plant step"
                     + (f", overrides {json.dumps(first.overrides, sort_keys=True)}" if first.overrides else ""))
    lines.append(f"- {len(suite.policies)} policies x {len(suite.scenarios)} scenarios = {len(rows)} runs; "
                 f"suite wall time {suite.wall_s:.1f} s (signals {suite.prepare_s:.1f} s)"
                 + (f", with figures {total_wall_s:.1f} s" if total_wall_s else ""))
    if db_path:
        lines.append(f"- results stored in `{db_path}` (`ahc-eval leaderboard --db {db_path}`)")
    lines += ["", "Knowledge classes: **causal** (measurements up to now), **preview** (the future reference "
              "over `preview_s`, which a real vessel needs a motion predictor for), **oracle** (the whole record: "
              "the physical limit). Ranks are within a class.", ""]
    names = [sc.name for sc in suite.scenarios]
    rank = ranking(rows, names, overrides=True)
    head = headline(rank, rows, overrides=True, scenarios=names)
    if head:
        lines += [f"**{head}**", ""]
    lines += [f"- {line}" for line in gap_lines(causal_gaps(rank, rows, overrides=True, scenarios=names))]
    lines += [""] if lines[-1] else []
    overlaps = overlap_lines(rank)
    if overlaps:
        lines += ["Policies whose 95 % intervals overlap (stratified bootstrap of the IQM over seeds):", ""]
        lines += [f"- {line}" for line in overlaps] + [""]
    lines += [f"Composite score: the mean over the scenarios run (each weighted equally; the leaderboard "
              f"ranks only policies with all {len(COMPOSITE_SCENARIOS)} of suite v{SUITE_VERSION}) of the heave "
              "compensation (%) floored at 0, so a scenario a policy makes worse than doing nothing counts 0; "
              f"`composite_paper_pct` is the same over the {len(PAPER_SCENARIOS)} scenarios of suite v1 (the "
              f"paper's conditions and robustness set), `composite_hard_pct` over the {len(HARD_SCENARIOS)} "
              "added in v2 (realistic MRU, swell, short-crested and saturating seas); `mean_pct` is the plain "
              "mean. In the offset "
              "scenarios the compensated motion is the payload's deviation from the commanded position. "
              "`gap_to_oracle_pp`: the oracle's composite minus the policy's. The causal-limit table sets each "
              "learned causal policy (an agent or callable) against the best causal classical controller (a "
              "shipped causal baseline) of each scenario, raw heave compensation averaged over seeds; its "
              "`composite` row against the causal classical controller best by composite.", ""]
    for title, trows, cols in suite_tables(rows, names):
        lines += [f"## {title}", "", to_markdown(trows, cols)]
    lines += ["Offset metrics: overshoot is how far the payload goes past the new commanded position in the "
              "step's direction within 100 s of the step (worst of the on and off steps); settling time is "
              "from the step to the last instant the payload is more than 5 % of the step (0.05 m) from "
              "it; `-` means it had not settled (residual wave motion over 5 cm counts).", ""]
    lines += ["## Policies", ""]
    prow = [{"policy": p.name, "spec": p.spec, "kind": p.kind, "knowledge": p.knowledge, "control_dt": p.control_dt,
             "preview_s": p.preview_s, "sha256": (p.sha256 or "")[:16] or None} for p in suite.policies]
    lines += [to_markdown(prow, ["policy", "spec", "kind", "knowledge", "control_dt", "preview_s", "sha256"])]
    if figures:
        lines += ["## Figures", ""]
        for f in figures:
            lines += [f"![{f}]({f})", ""]
    return "\n".join(lines)
