"""Statistics over evaluation seeds: interquartile mean and stratified-bootstrap intervals.

RL results vary across seeds, so one figure per policy cannot say whether two policies differ.
Following Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS 2021), a
policy's runs form a score matrix ``(seeds, scenarios)`` and it is summarised by

- the **interquartile mean** (IQM): the mean of the middle 50 % of all its ``seeds x scenarios``
  scores (``scipy.stats.trim_mean(x, 0.25)``), robust to one catastrophic scenario and more
  efficient than the median;
- a **95 % stratified-bootstrap confidence interval** of the IQM: resample the seeds with
  replacement *within each scenario* (the strata), recompute the IQM, take the 2.5 and 97.5
  percentiles of ``BOOTSTRAP_REPS`` replicates (percentile method, as ``rliable`` does).

Scores are the heave compensation floored at 0, as the composite is (:mod:`eval.report`).
The bootstrap draws from its own fixed seed, so the same rows give the same interval bit for
bit. ``rliable`` itself is not used: its 1.2 release imports ``arch``, which fails under the
pandas this project installs; the computation is a few lines of numpy.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.stats import trim_mean

#: Bootstrap replicates of every interval.
BOOTSTRAP_REPS = 2000
#: Seed of the bootstrap's own generator (fixed: intervals are reproducible).
BOOTSTRAP_SEED = 20211207
#: Two-sided confidence level of the intervals.
CONFIDENCE = 0.95
#: Columns the statistics over seeds add to a leaderboard ranking row (:mod:`eval.report`).
STATS_COLUMNS = ("seeds", "iqm_pct", "ci95_low_pct", "ci95_high_pct", "ci_overlaps")


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all entries of ``scores`` (the mean of the middle 50 %)."""
    a = np.asarray(scores, dtype=float).ravel()
    if a.size == 0:
        raise ValueError("iqm of no scores")
    return float(trim_mean(a, 0.25))


def stratified_bootstrap_ci(matrix: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED,
                            confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile interval of the IQM of ``matrix`` (shape ``(seeds, scenarios)``).

    Each replicate draws ``seeds`` rows with replacement independently in every column (the
    scenario is the stratum), so every scenario keeps its weight. With one seed the interval
    collapses to the point estimate (nothing to resample).
    """
    m = np.asarray(matrix, dtype=float)
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"matrix must be (seeds, scenarios) with at least one entry, got shape {m.shape}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    n_seeds, n_scen = m.shape
    if n_seeds == 1:
        point = iqm(m)
        return point, point
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_seeds, size=(reps, n_seeds, n_scen))
    samples = np.take_along_axis(np.broadcast_to(m, (reps, n_seeds, n_scen)), idx, axis=1)
    values = trim_mean(samples.reshape(reps, -1), 0.25, axis=1)
    alpha = 0.5 * (1.0 - confidence)
    low, high = np.quantile(values, [alpha, 1.0 - alpha])
    return float(low), float(high)


def score_matrix(per_seed: Mapping[str, Mapping[int, float]], scenarios: Sequence[str]) -> np.ndarray | None:
    """``(seeds, scenarios)`` of scores floored at 0 from ``scenario -> seed -> score``.

    Only seeds present in every scenario count (a stratified bootstrap needs a full matrix);
    ``None`` if no seed is.
    """
    if not scenarios or any(s not in per_seed for s in scenarios):
        return None
    common = sorted(set.intersection(*(set(per_seed[s]) for s in scenarios)))
    if not common:
        return None
    return np.array([[max(0.0, float(per_seed[s][k])) for s in scenarios] for k in common])


def summarize(matrix: np.ndarray) -> dict[str, float | int]:
    """Mean, IQM and its 95 % interval of one policy's score matrix (percent), and its seeds."""
    low, high = stratified_bootstrap_ci(matrix)
    return {"seeds": int(matrix.shape[0]), "mean_pct": float(np.mean(matrix)), "iqm_pct": iqm(matrix),
            "ci95_low_pct": low, "ci95_high_pct": high}


def intervals_overlap(a: Mapping[str, float], b: Mapping[str, float]) -> bool:
    """Whether two summaries' 95 % intervals overlap (then the data cannot tell them apart)."""
    return a["ci95_low_pct"] <= b["ci95_high_pct"] and b["ci95_low_pct"] <= a["ci95_high_pct"]


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-9"``, ``"0,3,7"`` or ``"0-4,10,20-22"`` (inclusive ranges, no repeats).

    Raises ``ValueError`` naming ``--seeds`` and the accepted forms for anything else.
    """
    forms = "give non-negative integers and inclusive ranges, e.g. 0-9 or 0,3,7 or 0-4,10"
    raw = str(text).strip()
    if not raw:
        raise ValueError(f"--seeds is empty; {forms}")
    seeds: list[int] = []
    for part in raw.split(","):
        item = part.strip()
        lo, sep, hi = item.partition("-")
        try:
            if sep:
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                chunk = list(range(a, b + 1))
            else:
                chunk = [int(item)]
        except ValueError:
            raise ValueError(f"--seeds: {item!r} is not a seed or range; {forms}") from None
        seeds.extend(chunk)
    if len(seeds) > 100_000:
        raise ValueError(f"--seeds names {len(seeds)} seeds; at most 100000")
    twice = sorted(s for s, n in Counter(seeds).items() if n > 1)
    if twice:
        raise ValueError(f"--seeds names some seeds twice ({', '.join(map(str, twice[:5]))}); {forms}")
    return seeds


# --------------------------------------------------------------------------- leaderboard rows


def _mean_of(values: Sequence[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return sum(v) / len(v) if v else None


def per_seed_scores(rows: Sequence[dict[str, Any]], key: str = "heave_compensation_pct"
                    ) -> dict[str, dict[str, dict[int, float]]]:
    """policy -> scenario -> seed -> ``key`` (the latest row of each wins; rows come oldest first)."""
    acc: dict[str, dict[str, dict[int, float]]] = {}
    for r in rows:
        if r.get(key) is not None and r.get("seed") is not None:
            acc.setdefault(r["policy"], {}).setdefault(r["scenario"], {})[int(r["seed"])] = float(r[key])
    return acc


def add_seed_stats(rank_rows: list[dict[str, Any]], rows: Sequence[dict[str, Any]], scenarios: Sequence[str]) -> None:
    """Fill :data:`STATS_COLUMNS` of every ranking row (in place) from the run ``rows``.

    The matrix is over the scenarios the policy has of ``scenarios`` and the seeds it has in all
    of them; intervals need two seeds or more, and overlaps are within a knowledge class.
    """
    table = per_seed_scores(rows)
    for r in rank_rows:
        have = [s for s in scenarios if s in table.get(r["policy"], {})]
        matrix = score_matrix(table[r["policy"]], have) if have else None
        r.update({c: None for c in STATS_COLUMNS})
        if matrix is None:
            continue
        summary = summarize(matrix)
        r["seeds"], r["iqm_pct"] = summary["seeds"], summary["iqm_pct"]
        if summary["seeds"] >= 2:
            r["ci95_low_pct"], r["ci95_high_pct"] = summary["ci95_low_pct"], summary["ci95_high_pct"]
    with_ci = [r for r in rank_rows if r["ci95_low_pct"] is not None]
    for r in with_ci:
        r["ci_overlaps"] = ",".join(o["policy"] for o in with_ci if o is not r and o["knowledge"] == r["knowledge"]
                                    and intervals_overlap(r, o)) or None


def overlap_lines(rank_rows: Sequence[dict[str, Any]]) -> list[str]:
    """One sentence per pair of policies of one class whose 95 % intervals overlap."""
    out = []
    with_ci = [r for r in rank_rows if r.get("ci95_low_pct") is not None]
    for i, a in enumerate(with_ci):
        for b in with_ci[i + 1:]:
            if a["knowledge"] == b["knowledge"] and intervals_overlap(a, b):
                out.append(f"{a['policy']} [{a['ci95_low_pct']:.2f}, {a['ci95_high_pct']:.2f}] and {b['policy']} "
                           f"[{b['ci95_low_pct']:.2f}, {b['ci95_high_pct']:.2f}]: 95 % intervals of the IQM overlap "
                           f"over {min(a['seeds'], b['seeds'])} seeds; the data cannot tell them apart")
    return out


#: How an agent of one training seed is named (``ahc-train --seeds``: ``NAME-s<seed>``).
TRAINING_SEED_PATTERN = re.compile(r"^(?P<family>.+)-s(?P<seed>[0-9]+)$")
#: Columns of :func:`training_seed_rows`.
TRAINING_SEED_COLUMNS = ("agent", "training_seeds", "median_seed", "composite_min_pct", "composite_median_pct",
                         "composite_max_pct", "runs", "iqm_pct", "ci95_low_pct", "ci95_high_pct")


def training_seed_rows(rank_rows: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]],
                       scenarios: Sequence[str]) -> list[dict[str, Any]]:
    """One row per agent trained on several seeds (policies ``NAME-s<k>``, two or more).

    The spread of the members' composites (min, median, max; ``median_seed`` names the member
    at the median), and the IQM with its 95 % stratified-bootstrap interval of all their runs
    pooled: each (training seed, evaluation seed) pair is one row of the score matrix, so the
    interval holds both sources of variation.
    """
    table = per_seed_scores(rows)
    families: dict[str, list[dict[str, Any]]] = {}
    for r in rank_rows:
        m = TRAINING_SEED_PATTERN.match(str(r["policy"]))
        if m and r.get("composite_pct") is not None:
            families.setdefault(m["family"], []).append(r)
    out = []
    for family, members in sorted(families.items()):
        if len(members) < 2:
            continue
        members = sorted(members, key=lambda r: r["composite_pct"])
        matrices = [m for r in members if (m := score_matrix(table.get(r["policy"], {}), scenarios)) is not None]
        pooled = np.vstack(matrices) if matrices else None
        row = {"agent": family, "training_seeds": len(members), "median_seed": members[(len(members) - 1) // 2]["policy"],
               "composite_min_pct": members[0]["composite_pct"],
               "composite_median_pct": float(np.median([r["composite_pct"] for r in members])),
               "composite_max_pct": members[-1]["composite_pct"], "runs": 0,
               "iqm_pct": None, "ci95_low_pct": None, "ci95_high_pct": None}
        if pooled is not None:
            summary = summarize(pooled)
            row.update(runs=int(pooled.shape[0]), iqm_pct=summary["iqm_pct"], ci95_low_pct=summary["ci95_low_pct"],
                       ci95_high_pct=summary["ci95_high_pct"])
        out.append(row)
    return out


def compact_seeds(seeds: Sequence[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2,5"`` (the form ``--seeds`` reads)."""
    parts, run = [], []
    for s in sorted(seeds):
        if run and s == run[-1] + 1:
            run.append(s)
            continue
        if run:
            parts.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [s]
    if run:
        parts.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(parts)


def mean_over_seeds(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (policy, scenario): every number averaged over its seeds (the tables of a
    suite over several seeds); the first row's other fields."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["scenario"]), []).append(r)
    out = []
    for members in groups.values():
        row = dict(members[0])
        for k, v in row.items():
            if isinstance(v, float) and k not in ("preview_s", "control_dt", "duration_s"):
                row[k] = _mean_of([m.get(k) for m in members])
        row["seeds"] = len(members)
        out.append(row)
    return out
