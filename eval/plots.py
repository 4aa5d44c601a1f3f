"""PNG figures of a suite run: analogues of the study's Figs. 10-14, 16, 17 and a leaderboard chart.

They are drawn from the plot data each run keeps in memory (:class:`eval.metrics.PlotData`:
time series every 0.1 s, PSDs of the 10 ms block-averaged compensated motion), never from the
database. A figure whose scenario was not run is skipped.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import baselines
from ahc_env.metrics import welch_psd
from ahc_env.policy import KNOWLEDGE
from baselines.pd import loop_analysis, pd_transfer_function, plant_transfer_function
from eval.report import base_name, ranking

#: Baselines drawn in the per-policy figures (the study's four); variants appear only in tables.
FIGURE_BASELINES = ("pd", "lqi", "mpc", "smc")
KNOWLEDGE_COLOURS = {"causal": "tab:blue", "preview": "tab:orange", "oracle": "tab:green"}


def _plt():
    # Lazy: matplotlib takes about a second to import, and only the figures need it.
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def figure_policies(suite: Any) -> list[str]:
    """Policies drawn in the figures: the study's four, every agent or user policy, the oracle."""
    names = [p.name for p in suite.policies]
    keep = [n for n in names if n in FIGURE_BASELINES or n not in baselines.NAMES]
    keep += [n for n in names if n == "oracle"]
    return list(dict.fromkeys(keep))


def _records(suite: Any, scenario: str, policies: Sequence[str]) -> list[Any]:
    """The records drawn for ``scenario``: the first evaluation seed's, over several seeds."""
    seeds = [r.prepared.seed for r in suite.records if r.prepared.seed is not None]
    first = min(seeds) if seeds else None
    by = {r.policy.name: r for r in suite.records
          if base_name(r.prepared.scenario.name) == scenario and r.plot is not None and r.prepared.seed == first}
    return [by[p] for p in policies if p in by]


def _save(fig: Any, out: Path, name: str, written: list[str]) -> None:
    path = out / name
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    written.append(name)


def _psd_figure(suite: Any, scenario: str, policies: Sequence[str], title: str, out: Path, name: str,
                written: list[str], band: tuple[float, float] | None = None) -> None:
    recs = _records(suite, scenario, policies)
    if not recs:
        return
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.8))
    p0 = recs[0].plot
    lo, hi = recs[0].prepared.window
    mask = (p0.t_s >= lo) & (p0.t_s < hi)
    dt = float(p0.t_s[1] - p0.t_s[0])
    w, s = welch_psd(p0.z_winch[mask], dt)
    ax.loglog(w[1:], s[1:], color="0.6", lw=1.2, label="uncompensated")
    for r in recs:
        ax.loglog(r.plot.omega[1:], np.maximum(r.plot.psd[1:], 1e-30), lw=0.9, label=r.policy.name)
    if band:
        ax.axvspan(*band, color="0.9", zorder=0, label="injected band")
    ax.set_xlim(0.05, 100.0)
    ax.set_ylim(bottom=max(1e-20, ax.get_ylim()[0]))
    ax.set_xlabel("frequency, rad/s")
    ax.set_ylabel("PSD of compensated motion, m$^2$ s/rad")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    _save(fig, out, name, written)


def write_figures(suite: Any, out_dir: str | os.PathLike[str]) -> list[str]:
    """Write every figure the suite's scenarios allow into ``out_dir``; return the file names."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    policies = figure_policies(suite)
    written: list[str] = []

    # Fig. 10: compensated motion per policy per sea state.
    seas = [s for s in ("slight", "moderate", "rough") if _records(suite, s, policies)]
    if seas:
        fig, axes = plt.subplots(len(seas), 1, figsize=(10, 2.8 * len(seas)), squeeze=False)
        for ax, sea in zip(axes[:, 0], seas):
            recs = _records(suite, sea, policies)
            p0 = recs[0].plot
            lo, hi = recs[0].prepared.window
            m = (p0.t_s >= lo) & (p0.t_s < hi)
            ax.plot(p0.t_s[m], p0.z_winch[m], color="0.7", lw=0.6, label="uncompensated")
            for r in recs:
                ax.plot(r.plot.t_s[m], r.plot.payload[m], lw=0.6, label=r.policy.name)
            ax.set_title(f"{sea} sea: payload motion", fontsize=10)
            ax.set_ylabel("m")
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("time, s")
        axes[0, 0].legend(fontsize=7, ncol=4, loc="upper right")
        fig.tight_layout()
        _save(fig, out, "fig10_time_series.png", written)

    # Fig. 11: swash angle in the rough sea, 250-470 s.
    recs = _records(suite, "rough", policies)
    if recs:
        fig, ax = plt.subplots(figsize=(10, 4))
        for r in recs:
            m = (r.plot.t_s >= 250.0) & (r.plot.t_s <= 470.0)
            ax.plot(r.plot.t_s[m], r.plot.swash[m], lw=0.8, label=r.policy.name)
        ax.axhline(1.0, color="k", ls=":", lw=0.8)
        ax.axhline(-1.0, color="k", ls=":", lw=0.8)
        ax.set_xlabel("time, s")
        ax.set_ylabel("swash angle (normalised)")
        ax.set_title("Swash angle, rough sea, 250-470 s (Fig. 11)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=4)
        fig.tight_layout()
        _save(fig, out, "fig11_swash_rough.png", written)

    _psd_figure(suite, "moderate", policies, "PSD of compensated motion, moderate sea (Fig. 12)", out,
                "fig12_psd_moderate.png", written)

    # Fig. 13: offset tracking at 90, 135, 180 deg.
    heads = [s for s in ("offset-90", "offset-135", "offset-180") if _records(suite, s, policies)]
    if heads:
        fig, axes = plt.subplots(len(heads), 1, figsize=(10, 2.8 * len(heads)), squeeze=False)
        for ax, sc in zip(axes[:, 0], heads):
            recs = _records(suite, sc, policies)
            for r in recs:
                m = (r.plot.t_s >= 250.0) & (r.plot.t_s <= 700.0)
                ax.plot(r.plot.t_s[m], r.plot.payload[m], lw=0.7, label=r.policy.name)
            p0 = recs[0].plot
            m = (p0.t_s >= 250.0) & (p0.t_s <= 700.0)
            ax.plot(p0.t_s[m], p0.setpoint[m], "k--", lw=1.0, label="commanded")
            ax.set_title(f"{sc}: payload position", fontsize=10)
            ax.set_ylabel("m")
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("time, s")
        axes[0, 0].legend(fontsize=7, ncol=4, loc="upper right")
        fig.tight_layout()
        _save(fig, out, "fig13_offsets.png", written)

    _psd_figure(suite, "disturbance", policies, "PSD of compensated motion with the rope disturbance (Fig. 14)",
                out, "fig14_psd_disturbance.png", written, band=(0.01, 0.5))
    _psd_figure(suite, "noise-low", policies, "PSD of compensated motion, low encoder noise (Fig. 16)",
                out, "fig16_psd_noise_low.png", written, band=(3.14, 50.0))
    _psd_figure(suite, "noise-high", policies, "PSD of compensated motion, high encoder noise (Fig. 17)",
                out, "fig17_psd_noise_high.png", written, band=(3.14, 50.0))

    if any(p.name == "pd" for p in suite.policies):
        pd_loop_figure(out / "fig8_pd_loop.png")
        written.append("fig8_pd_loop.png")

    rank = ranking(suite.rows(), [sc.name for sc in suite.scenarios], overrides=True)
    if rank:
        written.append(leaderboard_chart(rank, out / "leaderboard.png"))
    return written


def pd_loop_figure(path: str | os.PathLike[str]) -> str:
    """Fig. 8 analogue: |S| and |T| of the paper's PD loop, with its margins (python-control)."""
    plt = _plt()
    loop = pd_transfer_function() * plant_transfer_function()
    w = np.logspace(-2, 3, 800)
    ell = loop(1j * w)
    sens, comp = 1 / (1 + ell), ell / (1 + ell)
    la = loop_analysis()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.loglog(w, np.abs(sens), label="|S|")
    ax.loglog(w, np.abs(comp), label="|T|")
    ax.axvline(la.crossover_rad_s, color="0.6", ls="--", lw=0.8)
    ax.set_title(f"PD loop (Fig. 8): crossover {la.crossover_rad_s:.2f} rad/s, GM {la.gain_margin:.2f}, "
                 f"PM {la.phase_margin_deg:.1f} deg", fontsize=9)
    ax.set_xlabel("omega, rad/s")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def leaderboard_chart(rank_rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> str:
    """Bars of the composite score (left) and of the residual motion ``100 - composite`` on a log
    scale (right, where the differences near 100 % show), coloured by knowledge class."""
    plt = _plt()
    rows = list(rank_rows)[::-1]
    names = [f"{r['policy']}" + ("" if r["complete"] else f" ({r['scenarios']})") for r in rows]
    colours = [KNOWLEDGE_COLOURS.get(r["knowledge"], "0.5") for r in rows]
    score = np.array([r["composite_pct"] for r in rows], dtype=float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 0.35 * len(rows) + 1.6), sharey=True)
    y = np.arange(len(rows))
    a1.barh(y, score, color=colours)
    a1.set_yticks(y, names, fontsize=8)
    low = np.array([np.nan if r.get("ci95_low_pct") is None else r["ci95_low_pct"] for r in rows], dtype=float)
    high = np.array([np.nan if r.get("ci95_high_pct") is None else r["ci95_high_pct"] for r in rows], dtype=float)
    mid = np.array([np.nan if r.get("iqm_pct") is None else r["iqm_pct"] for r in rows], dtype=float)
    has = np.isfinite(low) & np.isfinite(high) & np.isfinite(mid)
    if has.any():  # the IQM over seeds and its 95 % stratified-bootstrap interval (eval.stats)
        err = np.vstack([mid[has] - low[has], high[has] - mid[has]])
        a1.errorbar(mid[has], y[has], xerr=err, fmt="o", color="k", ms=3, capsize=3, lw=1,
                    label="IQM, 95 % CI over seeds")
    a1.set_xlim(0.0, 100.0)
    a1.set_xlabel("composite: mean heave compensation floored at 0, %")
    a1.grid(axis="x", alpha=0.3)
    residual = np.clip(100.0 - score, 1e-6, None)
    a2.barh(y, residual, color=colours)
    if has.any():
        r_mid = np.clip(100.0 - mid[has], 1e-6, None)
        r_err = np.vstack([r_mid - np.clip(100.0 - high[has], 1e-6, None), np.clip(100.0 - low[has], 1e-6, None) - r_mid])
        a2.errorbar(r_mid, y[has], xerr=r_err, fmt="o", color="k", ms=3, capsize=3, lw=1)
    a2.set_xscale("log")
    # plain numbers at 1-2-5 steps: the default minor labels of a short decade overlap
    a2.xaxis.set_major_locator(plt.LogLocator(subs=(1.0, 2.0, 5.0)))
    a2.xaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
    a2.xaxis.set_minor_formatter(plt.NullFormatter())
    a2.set_xlabel("residual motion, 100 - composite (%), log")
    a2.grid(axis="x", alpha=0.3, which="both")
    for k in KNOWLEDGE:
        a1.bar(0, 0, color=KNOWLEDGE_COLOURS[k], label=k)
    handles, labels = a1.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=len(labels), frameon=False)
    fig.suptitle("Leaderboard: composite heave compensation over the suite")
    fig.tight_layout(rect=(0.0, 0.05, 1.0, 1.0))  # room for the legend below the panels
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path).name
