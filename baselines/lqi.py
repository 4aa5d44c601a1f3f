"""LQI controller of the study (section 4.2, eqs. 24-29).

Augmented state ``[x, xi]`` with ``xi' = r - y``; ``K`` from ``control.lqr`` on
``A_aug = [[A, 0], [-C, 0]]``, ``B_aug = [B; 0]`` with Q = diag(1, 1e-7, 1, 1, 1e12), R = 10,
which gives eq. 29. Its fastest closed-loop poles sit near -401 +- 404i, so it runs in
continuous time at the plant step (1 ms), not at an MPC rate (SPEC section 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ahc_env.plant import WinchParams, state_space
from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs
from baselines.closed_loop import LAW_LQI, run_law

#: Eq. 29 as printed.
PAPER_GAIN = np.array([814.2, -1.0256e-4, 1260.3, 61239.0, -316228.0])


@dataclass(frozen=True)
class LQIConfig:
    """Weights as the paper tuned them."""

    q_diag: tuple[float, ...] = (1.0, 1e-7, 1.0, 1.0, 1e12)
    r: float = 10.0
    command_limit: float = COMMAND_LIMIT


def augmented_system(model: WinchParams = WinchParams()) -> tuple[np.ndarray, np.ndarray]:
    """``A_aug`` (5x5) and ``B_aug`` (5x1) of the integral-augmented winch ``model`` (eq. 26)."""
    ss = state_space(model)
    a = np.zeros((5, 5))
    a[:4, :4] = ss.A
    a[4, :4] = -ss.C
    b = np.zeros((5, 1))
    b[:4, 0] = ss.B
    return a, b


def lqi_gain(config: LQIConfig = LQIConfig(), model: WinchParams = WinchParams()) -> np.ndarray:
    """State-feedback gain ``K`` (5,) of ``u = -K [x; xi]`` from ``control.lqr`` on ``model``."""
    a, b = augmented_system(model)
    k, _, _ = control.lqr(a, b, np.diag(config.q_diag), np.array([[config.r]]))
    return np.asarray(k).reshape(5)


class LQIController(Controller):
    """The paper's LQI; its gain ``K`` is designed at construction on ``nominal`` (the true
    plant of a run is simulated, never read). Causal: its integrator runs on the reference as
    the motion sensor shows it (``LoopInputs.measured_reference``)."""

    name = "lqi"
    knowledge = "causal"

    def __init__(self, config: LQIConfig = LQIConfig(), nominal: WinchParams = WinchParams()) -> None:
        self.config = config
        self.nominal = nominal
        self.gain = lqi_gain(config, nominal)
        self.law_params = self.gain  # the compiled law's parameters: K itself

    def run(self, inputs: LoopInputs) -> LoopHistory:
        return run_law(LAW_LQI, self.law_params, inputs, command_limit=self.config.command_limit)
