"""Output formats of the leaderboard's tables: JSON, CSV, markdown and rich tables.

One place decides how a value prints (``fmt_value``: percentages and gaps to two decimals,
durations to one, small magnitudes to four significant digits, ``-`` for none), so the CLI, the
report and the README's tables agree.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from typing import Any

from rich.table import Table

from eval.scenarios import SCENARIOS


def fmt_value(value: Any, column: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if column.endswith("_pct") or column.endswith("_pp") or column in SCENARIOS:
            return f"{value:.2f}"
        if column.endswith("_s") and abs(value) >= 1:
            return f"{value:.1f}"
        return f"{value:.4g}" if abs(value) < 1 else f"{value:.2f}"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True) if value else "-"
    return str(value)


def to_json(rows: Sequence[dict[str, Any]]) -> str:
    return json.dumps(list(rows), indent=2, default=_json_default)


def _json_default(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def to_csv(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for r in rows:
        writer.writerow(["" if r.get(c) is None else
                         (json.dumps(r[c], sort_keys=True) if isinstance(r.get(c), dict) else r.get(c))
                         for c in columns])
    return buf.getvalue()


def to_markdown(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(fmt_value(r.get(c), c).replace("|", "\\|") for c in columns) + " |")
    return "\n".join(lines) + "\n"


def rich_table(rows: Sequence[dict[str, Any]], columns: Sequence[str], title: str = "") -> Any:
    left = {"sea_state", "controller", "policy", "scenario", "knowledge", "worst_scenario", "agent_sha256",
            "best_causal_classical"}
    table = Table(title=title or None)
    for c in columns:
        table.add_column(c, justify="left" if c in left else "right")
    for r in rows:
        table.add_row(*(fmt_value(r.get(c), c) for c in columns))
    return table


def format_rows(rows: Sequence[dict[str, Any]], fmt: str, columns: Sequence[str]) -> str:
    """``rows`` as ``json`` (all keys), ``csv`` or ``markdown`` (``columns``)."""
    if fmt == "json":
        return to_json(rows)
    if fmt == "csv":
        return to_csv(rows, columns)
    if fmt == "markdown":
        return to_markdown(rows, columns)
    raise ValueError(f"unknown format {fmt!r}")
