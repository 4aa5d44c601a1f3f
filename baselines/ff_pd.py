"""``ff-pd``: the industry's active-heave-compensation law (SPEC section 6), causal.

The MRU's heave velocity ``v`` and acceleration ``a`` are fed forward through the inverted swash
lag, and a PD loop holds the payload ``p = z + y_m`` on its setpoint ``s``::

    u = -(v + T a) / v_full - Kp (p - s) - Kd p'          p' = v + zw_dot (rope speed, measured)

Derivation on the nominal plant (``WinchParams()``), not fitted to any scenario:

* Feedforward. Below the hydraulic mode (-12.5 +- 41.4i rad/s) the rope speed is
  ``v_full x_p`` (``v_full`` = 1.125 m/s at full swash) and the swash follows the command through
  ``x_p + Tw x_p' = u`` (``Tw`` = 1 s). Holding the payload still needs ``zw_dot = -v``, so
  ``u = -(v + Tw a) / v_full``. The command is held over each control period ``Ts``, a delay of
  ``Ts / 2`` on average, which the acceleration term absorbs: ``T = Tw + Ts / 2``.
* Feedback. With the same low-frequency model the payload error obeys
  ``Tw e'' + e' = -v_full (Kp e + Kd e')``: ``Kp = wn^2 Tw / v_full`` and
  ``Kd = (2 zeta wn Tw - 1) / v_full``. ``wn`` = 2 rad/s (a decade below the hydraulic mode and
  ten times below the 20 Hz sampling) and ``zeta`` = 0.7 give Kp 3.56, Kd 1.60 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ahc_env.plant import WinchParams
from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs
from ahc_env.sensors.compensation import DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S, require_band_edge, require_gain_window
from ahc_env.sensors.estimator import require_history
from baselines.causal_loop import LAW_FF_PD, CausalLaw, run_causal


@dataclass(frozen=True)
class FFPDConfig:
    """Design choices of ``ff-pd``: control period (s), closed-loop ``wn`` (rad/s) and damping,
    command limit, and the band edge (rad/s) of the compensation of the fitted MRU's heave filter
    (:mod:`ahc_env.sensors.compensation`; 0 feeds the MRU's output as it is), the window (s) of
    its in-band gain correction (0: none; without the compensation there is no gain to correct)
    and the history (s) the heave and rate are then estimated from (0: none, ``ff-pd``; 10:
    ``ff-pd-history``; :mod:`ahc_env.sensors.estimator`)."""

    control_dt: float = 0.05
    wn_rad_s: float = 2.0
    zeta: float = 0.7
    command_limit: float = COMMAND_LIMIT
    mru_band_rad_s: float = DEFAULT_BAND_RAD_S
    mru_gain_window_s: float = DEFAULT_GAIN_WINDOW_S
    mru_history_s: float = 0.0

    def __post_init__(self):
        for name in ("control_dt", "wn_rad_s", "zeta", "command_limit"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        require_band_edge("mru_band_rad_s", self.mru_band_rad_s)
        require_gain_window("mru_gain_window_s", self.mru_gain_window_s)
        require_history("mru_history_s", self.mru_history_s, self.mru_band_rad_s)


#: ``ff-pd-history``: the same law on the heave and rate estimated from their last 10 s of
#: compensated samples (a length chosen on draws outside the evaluation seeds: README "Baselines").
HISTORY_CONFIG = FFPDConfig(mru_history_s=10.0)


def ff_pd_gains(config: FFPDConfig = FFPDConfig(), nominal: WinchParams = WinchParams()) -> np.ndarray:
    """``[T, v_full, Kp, Kd]`` of the law for the nominal winch (see the module docstring)."""
    tw = nominal.swash_time_constant_s
    v_full = nominal.max_rope_speed_m_s
    kp = config.wn_rad_s**2 * tw / v_full
    kd = (2 * config.zeta * config.wn_rad_s * tw - 1.0) / v_full
    return np.array([tw + 0.5 * config.control_dt, v_full, kp, kd])


class FFPDController(Controller):
    """MRU feedforward through the inverted swash lag plus PD on the payload error (causal)."""

    name = "ff-pd"
    knowledge = "causal"

    def __init__(self, config: FFPDConfig = FFPDConfig(), nominal: WinchParams | None = None,
                 name: str = "ff-pd") -> None:
        self.name = name
        self.config = config
        self.nominal = nominal if nominal is not None else WinchParams()
        self.control_dt = config.control_dt
        self.gains = ff_pd_gains(config, self.nominal)

    def causal_law(self) -> CausalLaw:
        """The law as :func:`baselines.causal_loop.causal_update` runs it."""
        return CausalLaw(LAW_FF_PD, self.gains, self.config.control_dt, self.config.command_limit,
                         mru_band_rad_s=self.config.mru_band_rad_s,
                         mru_gain_window_s=self.config.mru_gain_window_s,
                         mru_history_s=self.config.mru_history_s)

    def run(self, inputs: LoopInputs) -> LoopHistory:
        return run_causal(self.causal_law(), inputs)

