"""PD controller of the study (section 4.1), with its loop analysis (Fig. 8).

``C(s) = Kp + Kd s / (Tf s + 1)`` on ``e = r - y_m`` (SPEC section 4: eq. 23 as printed is
wrong; this is the authors' parallel PD block with filter coefficient N = 1/Tf).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ahc_env.plant import WinchParams, state_space
from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs
from baselines.closed_loop import LAW_PD, run_law


@dataclass(frozen=True)
class PDConfig:
    """Gains as the paper tuned them: Kp 5.86, Kd 5.46 s, Tf 0.03 s."""

    kp: float = 5.86
    kd: float = 5.46
    tf: float = 0.03
    command_limit: float = COMMAND_LIMIT


def pd_transfer_function(config: PDConfig = PDConfig()) -> control.TransferFunction:
    """``C(s) = Kp + Kd s / (Tf s + 1)``."""
    s = control.tf("s")
    return config.kp + config.kd * s / (config.tf * s + 1)


def plant_transfer_function(params: WinchParams = WinchParams()) -> control.TransferFunction:
    """``G(s) = C (sI - A)^-1 B`` from command to rope length (eqs. 13-15)."""
    ss = state_space(params)
    return control.ss2tf(control.ss(ss.A, ss.B.reshape(4, 1), ss.C.reshape(1, 4), 0))


@dataclass(frozen=True)
class LoopAnalysis:
    """Classical margins of the PD loop ``L = C G``."""

    gain_margin: float
    phase_margin_deg: float
    crossover_rad_s: float
    phase_crossover_rad_s: float
    peak_sensitivity: float


def loop_analysis(config: PDConfig = PDConfig(), params: WinchParams = WinchParams()) -> LoopAnalysis:
    """Gain and phase margins, crossover and ``max |S|`` of the PD loop (python-control)."""
    loop = pd_transfer_function(config) * plant_transfer_function(params)
    gm, pm, wpc, wgc = control.margin(loop)
    w = np.logspace(-2, 3, 4000)
    sens = control.feedback(1, loop)
    mag = np.abs(sens(1j * w))
    return LoopAnalysis(float(gm), float(pm), float(wgc), float(wpc), float(mag.max()))


class PDController(Controller):
    """The paper's PD, continuous time, run at the plant step (1 kHz in the study setup)."""

    name = "pd"
    knowledge = "causal"

    def __init__(self, config: PDConfig = PDConfig()) -> None:
        self.config = config

    def run(self, inputs: LoopInputs) -> LoopHistory:
        c = self.config
        return run_law(LAW_PD, np.array([c.kp, c.kd, c.tf]), inputs, command_limit=c.command_limit)
