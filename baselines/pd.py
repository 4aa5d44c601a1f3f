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
from baselines.closed_loop import LAW_PD, PD_KD, PD_KP, PD_SIZE, PD_TF, run_law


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


def plant_transfer_function(model: WinchParams = WinchParams()) -> control.TransferFunction:
    """``G(s) = C (sI - A)^-1 B`` of the winch ``model`` from command to rope length (eqs. 13-15)."""
    ss = state_space(model)
    return control.ss2tf(control.ss(ss.A, ss.B.reshape(4, 1), ss.C.reshape(1, 4), 0))


@dataclass(frozen=True)
class LoopAnalysis:
    """Classical margins of the PD loop ``L = C G``."""

    gain_margin: float
    phase_margin_deg: float
    crossover_rad_s: float
    phase_crossover_rad_s: float
    peak_sensitivity: float


def loop_analysis(config: PDConfig = PDConfig(), model: WinchParams = WinchParams()) -> LoopAnalysis:
    """Gain and phase margins, crossover and ``max |S|`` of the PD loop on ``model`` (python-control)."""
    loop = pd_transfer_function(config) * plant_transfer_function(model)
    gm, pm, wpc, wgc = control.margin(loop)
    w = np.logspace(-2, 3, 4000)
    sens = control.feedback(1, loop)
    mag = np.abs(sens(1j * w))
    return LoopAnalysis(float(gm), float(pm), float(wgc), float(wpc), float(mag.max()))


def pd_law_params(config: PDConfig = PDConfig()) -> np.ndarray:
    """The compiled PD law's parameters ``[Kp, Kd, Tf]`` (layout of :mod:`baselines.closed_loop`)."""
    out = np.empty(PD_SIZE)
    out[[PD_KP, PD_KD, PD_TF]] = config.kp, config.kd, config.tf
    return out


class PDController(Controller):
    """The paper's PD, continuous time, run at the plant step (1 kHz in the study setup).

    Its law uses no model; ``nominal`` is only the model of its loop analysis
    (:meth:`loop_analysis`). Causal: it tracks the reference as the motion sensor shows it
    (``LoopInputs.measured_reference``, the MRU's heave under ``mru="realistic"``).
    """

    name = "pd"
    knowledge = "causal"

    def __init__(self, config: PDConfig = PDConfig(), nominal: WinchParams = WinchParams()) -> None:
        self.config = config
        self.nominal = nominal
        self.law_params = pd_law_params(config)

    def loop_analysis(self) -> LoopAnalysis:
        """Margins of this PD's loop on its nominal model."""
        return loop_analysis(self.config, self.nominal)

    def run(self, inputs: LoopInputs) -> LoopHistory:
        return run_law(LAW_PD, self.law_params, inputs, command_limit=self.config.command_limit)
