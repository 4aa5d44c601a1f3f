"""The study's qualitative findings (SPEC section 5), each checked against our own runs.

Sections 5.1-5.3 of the study rank the four controllers by sea state, by disturbance
sensitivity and by noise behaviour. :func:`check_findings` runs PD, LQI, MPC and SMC on the
three seas, with the disturbance, and with low and high sensor noise, and says for each
finding whether it holds here, with the numbers behind the verdict.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

import baselines
from ahc_env.metrics import SCORED_S, Score, rms, welch_psd
from ahc_env.sea.noise import PAPER_NOISE
from baselines.base import LoopHistory, LoopInputs, episode_loop_inputs
from eval.policies import as_policy
from eval.reproduce import history_inputs, load_histories
from eval.runners import Prepared, run_controller
from eval.scenarios import eval_seed, get_scenario

PAPER_FOUR = ("pd", "lqi", "mpc", "smc")
CASES = ("slight", "moderate", "rough", "disturbance", "noise-low", "noise-high")


@dataclass(frozen=True)
class Finding:
    """One claim of the study and whether our runs bear it out."""

    claim: str
    holds: bool
    evidence: str

    def as_dict(self) -> dict[str, Any]:
        return {"claim": self.claim, "holds": self.holds, "evidence": self.evidence}


def case_inputs(case: str, scored_s: float, seed: int, histories: str | os.PathLike[str] | None) -> LoopInputs:
    """Loop inputs of one case: our scenario, or the authors' records where they have it."""
    if histories is None:
        scenario = get_scenario(case)
        config = scenario.config(scored_s)
        return episode_loop_inputs(scenario.episode(seed, scored_s, config), config.sim_dt, config.episode_s)
    arrays = load_histories(histories)
    if case in ("slight", "moderate", "rough"):
        return history_inputs(arrays, case, scored_s)
    if case == "disturbance":
        return history_inputs(arrays, "moderate", scored_s, disturbance=True)
    if case == "noise-low":
        return history_inputs(arrays, "moderate", scored_s, noise=True)
    # The authors ship no high-noise record: ours, at the plant rate, on their sea.
    base = history_inputs(arrays, "moderate", scored_s)
    noise = PAPER_NOISE["high"].sample(base.t_s[-1], base.dt_s, np.random.default_rng(eval_seed(seed)))
    return dataclasses.replace(base, noise=noise[: base.t_s.size])


def check_findings(histories: str | os.PathLike[str] | None = None, scored_s: float = SCORED_S,
                   seed: int = 0) -> tuple[list[Finding], dict[str, dict[str, Score]]]:
    """Run the four controllers on every case and test each finding; also return the scores.

    Each run goes through :func:`eval.runners.run_controller` and is scored by
    :func:`eval.metrics.run_metrics`, as on the leaderboard.
    """
    scores: dict[str, dict[str, Score]] = {}
    runs: dict[str, dict[str, LoopHistory]] = {}
    noise_rms: dict[str, float] = {}
    for case in CASES:
        inputs = case_inputs(case, scored_s, seed, histories)
        prepared = Prepared.records(inputs, get_scenario(case), scored_s)
        window = prepared.window
        noise_rms[case] = rms(inputs.noise)
        scores[case], runs[case] = {}, {}
        for name in PAPER_FOUR:
            record = run_controller(as_policy(baselines.make(name)), prepared, keep_plot=False, keep_history=True)
            runs[case][name] = record.history
            scores[case][name] = record.score

    def hc(case: str) -> dict[str, float]:
        return {n: s.heave_compensation_pct for n, s in scores[case].items()}

    def ranking(case: str) -> str:
        return ", ".join(f"{n.upper()} {v:.2f}" for n, v in sorted(hc(case).items(), key=lambda kv: -kv[1]))

    out = []
    for claim, cases, best in (("MPC compensates best in moderate and rough seas", ("moderate", "rough"), "mpc"),
                               ("SMC compensates best in slight seas", ("slight",), "smc")):
        holds = all(max(hc(c), key=hc(c).get) == best for c in cases)
        out.append(Finding(claim, holds, "; ".join(f"{c}: {ranking(c)}" for c in cases)))
    seas = ("slight", "moderate", "rough")
    out.append(Finding("LQI compensates worst in every sea state",
                       all(min(hc(c), key=hc(c).get) == "lqi" for c in seas),
                       "; ".join(f"{c}: {ranking(c)}" for c in seas)))
    lqi_sat, pd_sat = scores["rough"]["lqi"].saturation_fraction, scores["rough"]["pd"].saturation_fraction
    out.append(Finding("LQI is hurt by swash saturation in rough seas",
                       lqi_sat > max(pd_sat, 0.005) and hc("rough")["lqi"] < hc("rough")["pd"],
                       f"swash on its stops {100 * lqi_sat:.1f}% of the time under LQI vs {100 * pd_sat:.1f}% under PD"))
    drop = {n: hc("moderate")[n] - hc("disturbance")[n] for n in PAPER_FOUR}
    out.append(Finding("SMC is the most sensitive to the disturbance", max(drop, key=drop.get) == "smc",
                       "loss of compensation with the disturbance: " + ", ".join(f"{n.upper()} {v:.2f} pt" for n, v in drop.items())))
    band = {}
    for n in PAPER_FOUR:
        h = runs["noise-low"][n]
        w, s_noisy = welch_psd(h.payload[h.t_s >= window[0]], h.t_s[1] - h.t_s[0], 20.48)
        sel = (w > 3.14) & (w < 20)
        band[n] = float(np.mean(s_noisy[sel])) / PAPER_NOISE["low"].density
    out.append(Finding("MPC amplifies low measurement noise below 20 rad/s",
                       band["mpc"] > 1.0 and band["mpc"] == max(band.values()),
                       "payload PSD / noise PSD on 3.14-20 rad/s: " + ", ".join(f"{n.upper()} {v:.2f}" for n, v in band.items())))
    sat = {n: scores["noise-high"][n].saturation_fraction for n in PAPER_FOUR}
    out.append(Finding("PD and MPC saturate the swash under high noise; LQI and SMC much less",
                       min(sat["pd"], sat["mpc"]) > 0 and max(sat["lqi"], sat["smc"]) < min(sat["pd"], sat["mpc"]),
                       "swash on its stops: " + ", ".join(f"{n.upper()} {100 * v:.2f}%" for n, v in sat.items())))
    z_rms = scores["moderate"]["pd"].rms_uncompensated_m
    snr = {c: 20 * math.log10(z_rms / noise_rms[c]) for c in ("noise-low", "noise-high")}
    for case, quoted in (("noise-low", 1810.0), ("noise-high", 1.81)):
        out.append(Finding(f"The {case.split('-')[1]} noise has the SNR the paper quotes, {quoted:g} dB (eq. 38)",
                           abs(snr[case] - quoted) < 1.0,
                           f"{snr[case]:.2f} dB here (rms net heave {z_rms:.4f} m over rms noise "
                           f"{noise_rms[case]:.3g} m); SPEC: both quoted figures cannot follow from eq. 38"))
    return out, scores
