"""Sliding mode controller of the study (section 4.4, eqs. 31-37; SPEC section 4).

``S = e''' + 3k e'' + 3k^2 e' + k^3 e`` (eq. 35 lost a prime) with ``e = r - y`` and the
exponential reaching law ``S' = -kp sgn(S) - alpha S``. The equivalent control comes from the
model: ``e^(i) = r^(i) - C A^i x`` for ``i < 4`` (relative degree 4) and
``S' = r'''' - C A^4 x - C A^3 B u + 3k e''' + 3k^2 e'' + k^3 e'``, so
``u = [r'''' - C A^4 x + 3k e''' + 3k^2 e'' + k^3 e' + kp sgn(S) + alpha S] / (C A^3 B)``.

Variants: ``smc-eq37`` is the law as printed in eq. 37 (and the authors' code), which never
divides by ``C A^3 B`` (= 2106); ``smc-fd`` takes the reference derivatives by backward
finite differences instead of exactly from its spectrum, the practical caveat the paper
raises: the reference is known only as samples every ``fd_sample_s`` (0.1 s, the record's
step), linearly interpolated between them as a Simulink "From Workspace" block does, and
differentiated at the plant step.

What each variant sees. ``smc`` and ``smc-eq37`` need the reference's derivatives up to the
fourth, which no motion sensor gives (an MRU shows heave, rate and acceleration): they are
classed ``preview`` and read the true ``LoopInputs.reference`` whatever the sensor, as a
controller with a perfect short-horizon motion predictor would. ``smc-fd`` is causal: it
differentiates the heave the motion sensor shows (``LoopInputs.measured_reference[0]``), so
under ``mru="realistic"`` it differentiates the MRU's output, as a real SMC would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ahc_env.plant import WinchParams, state_space
from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs
from baselines.closed_loop import LAW_SMC, run_law, smc_law_params


@dataclass(frozen=True)
class SMCConfig:
    """The paper's tuning: k 27, kp 70, alpha 1."""

    k: float = 27.0
    kp: float = 70.0
    alpha: float = 1.0
    divide_by_ca3b: bool = True
    derivatives: str = "exact"  # "exact" (spectral) or "finite-difference"
    fd_sample_s: float = 0.1
    command_limit: float = COMMAND_LIMIT

    def __post_init__(self) -> None:
        if self.derivatives not in ("exact", "finite-difference"):
            raise ValueError(f"derivatives must be 'exact' or 'finite-difference', got {self.derivatives!r}")


def output_derivative_rows(model: WinchParams = WinchParams()) -> np.ndarray:
    """``[C, C A, C A^2, C A^3, C A^4]`` (5x4) of the winch ``model``: ``y^(i) = C A^i x`` below
    the relative degree."""
    ss = state_space(model)
    rows, row = [], np.asarray(ss.C, dtype=float)
    for _ in range(5):
        rows.append(row)
        row = row @ ss.A
    return np.array(rows)


def finite_difference_derivatives(r: np.ndarray, dt_s: float, sample_s: float) -> np.ndarray:
    """``r`` seen through samples every ``sample_s`` (linear in between) and its derivatives
    1..4 by repeated causal backward differences at ``dt_s``; shape (5, n)."""
    r = np.asarray(r, dtype=float)
    every = max(1, int(round(sample_s / dt_s)))
    k = np.arange(r.size)
    knots = k[::every]
    out = [np.interp(k, knots, r[knots])]
    for _ in range(4):
        prev = out[-1]
        d = np.empty_like(prev)
        d[1:] = np.diff(prev) / dt_s
        d[0] = 0.0
        out.append(d)
    return np.stack(out)


class SMCController(Controller):
    """Model-based SMC; see the module docstring for the variants.

    With exact derivatives it is classed ``preview``: no sensor measures the reference's third
    and fourth derivatives, so a real vessel needs a motion predictor to supply them; it reads
    the true reference. The finite-difference variant uses only the measured heave's samples up
    to now (``LoopInputs.measured_reference``): ``causal``. The model
    rows ``C A^i`` and the divisor ``C A^3 B`` come from ``nominal``, never from a run's plant.
    """

    def __init__(self, config: SMCConfig = SMCConfig(), nominal: WinchParams = WinchParams(),
                 name: str = "smc") -> None:
        self.config = config
        self.nominal = nominal
        self.name = name
        self.knowledge = "causal" if config.derivatives == "finite-difference" else "preview"
        rows = output_derivative_rows(nominal)
        ca3b = float(rows[3] @ state_space(nominal).B)
        divisor = ca3b if config.divide_by_ca3b else 1.0
        self.law_params = smc_law_params(config.k, config.kp, config.alpha, divisor, rows)

    def run(self, inputs: LoopInputs) -> LoopHistory:
        reference = None
        if self.config.derivatives == "finite-difference":
            reference = finite_difference_derivatives(inputs.measured_reference[0], inputs.dt_s,
                                                      self.config.fd_sample_s)
        return run_law(LAW_SMC, self.law_params, inputs, reference, self.config.command_limit)
