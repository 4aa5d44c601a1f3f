"""``mpc-predict``: the constrained MPC with the vessel-motion predictor's forecast as its preview.

The MPC is :mod:`baselines.mpc`'s (condensed QP over the moves, swash end stops and command limit
as constraints, the dual active-set solver :func:`baselines.qp.solve_qp_nb`), built on the
*nominal* winch with the ``mpc-tuned`` weights (``49 e^2 + 1e-3 u^2 + 1e-4 du^2``) and 4 s
horizon, but 40 free moves (Np 80, Nc 40): ``mpc-tuned``'s 20 moves hold the last one for 3 s,
which costs 0.3 point in rough seas (99.63 against 99.95 %, seed 7); on the saturating beam sea
(Hs 5 m, Tp 10.5 s, 100 deg, seed 7) Np 80 / Nc 40 scores 82.8 %, Np 60 / Nc 30 81.2 %.
What differs is what it knows: the reference it previews is
``r_j = s - z_hat(t + j Ts)``, the setpoint commanded now and the AR forecast of the net heave
(:mod:`ahc_env.sensors.predictor`, identified during the run from the MRU samples seen so far), and
the rope length is the Kalman estimate of :mod:`baselines.lqg`. So it is causal: it anticipates
the swash limit on a forecast rather than on the true future. Until the predictor is fitted the
``ff-pd`` law runs.
"""

from __future__ import annotations

from dataclasses import replace

from ahc_env.plant import WinchParams
from baselines.base import Controller, LoopHistory, LoopInputs
from baselines.causal_loop import LAW_MPC, CausalLaw, run_causal
from baselines.ff_pd import FFPDConfig, ff_pd_gains
from baselines.lqg import LQGConfig, kalman_gain
from baselines.mpc_qp import TUNED, MPCConfig, condense

#: The MPC of ``mpc-predict``: ``mpc-tuned``'s weights, 40 free moves over its 4 s horizon.
PREDICT = replace(TUNED, name="mpc-predict", preview=True, Np=80, Nc=40)
#: The same MPC planning 6 s ahead (Np 120, Nc 60): where the sea drives the swash onto its end
#: stops, seeing them further ahead pays. Chosen on selection seeds 20-21 (neither the evaluation
#: seeds 0-9 nor the other seeds 10-14), rough-beam / beam-saturation / offset-90: Np 80, Nc 40
#: 67.68 / 78.57 / 83.87 %; Np 120, Nc 60 68.70 / 78.87 / 83.93; Np 160, Nc 80 68.44 / 78.71 /
#: 84.05; Np 120, Nc 40 68.49 / 78.39 / 82.95. The weights (``r`` 0 to 1e-4, ``q`` 1 to 49) moved
#: rough-beam by under 0.03. Its QP has 60 moves against 40: 2.3 times the compute in a moderate
#: sea, 4-5 times where the stops bind (``benchmarks/bench_causal.py``).
PREDICT_6S = replace(PREDICT, name="mpc-predict-6s", Np=120, Nc=60)
#: The 6 s MPC on the heave and rate estimated from their last 10 s of compensated samples
#: (``LQGConfig.mru_history_s``, :mod:`ahc_env.sensors.estimator`): under the realistic MRU it
#: gained 0.6 point in mru-moderate and 0.45 in swell on seeds 40-42 (README "Baselines").
PREDICT_6S_HISTORY = replace(PREDICT_6S, name="mpc-predict-6s-history")
#: The registered ``mpc-predict`` variants by name.
CONFIGS = {c.name: c for c in (PREDICT, PREDICT_6S, PREDICT_6S_HISTORY)}
#: Each variant's predictor and filter settings (default ``LQGConfig()``).
ESTIMATORS = {PREDICT_6S_HISTORY.name: LQGConfig(mru_history_s=10.0)}


class MPCPredictController(Controller):
    """Constrained MPC previewing the predictor's forecast (causal).

    Parameters
    ----------
    config : MPCConfig
        Weights, horizons and limits (default :data:`PREDICT`).
    estimator : LQGConfig
        Control period, predictor and Kalman-filter settings (shared with ``lqg``).
    nominal : WinchParams, optional
        The design model (default ``WinchParams()``); never the scenario's winch.
    """

    name = "mpc-predict"
    knowledge = "causal"

    def __init__(self, config: MPCConfig = PREDICT, estimator: LQGConfig = LQGConfig(),
                 nominal: WinchParams | None = None) -> None:
        if abs(config.Ts - estimator.control_dt) > 1e-12:
            raise ValueError(f"config.Ts ({config.Ts}) must equal estimator.control_dt ({estimator.control_dt})")
        self.name = config.name
        self.config = config
        self.estimator = estimator
        self.nominal = nominal if nominal is not None else WinchParams()
        self.control_dt = config.Ts
        self.qp = condense(config, self.nominal)
        self.kf_gain = kalman_gain(estimator)
        self.ff = ff_pd_gains(FFPDConfig(control_dt=config.Ts), self.nominal)

    def causal_law(self) -> CausalLaw:
        """The law as :func:`baselines.causal_loop.causal_update` runs it."""
        c, e, qp = self.config, self.estimator, self.qp
        return CausalLaw(LAW_MPC, self.ff, c.Ts, c.command_limit, n_fit=e.samples(e.fit_s),
                         refit_every=e.samples(e.refit_s), order=e.order, window=e.samples(e.window_s),
                         horizon=c.Np, kalman=self.kf_gain, mru_band_rad_s=e.mru_band_rad_s,
                         mru_gain_window_s=e.mru_gain_window_s, mru_history_s=e.mru_history_s,
                         mpc=(qp.Fx, qp.Fr, qp.r_weight, qp.J, qp.G, qp.Gt, qp.h0, qp.hx))

    def run(self, inputs: LoopInputs) -> LoopHistory:
        """Closed loop over ``inputs``; ``extra["control_time_s"]``: compute time per update."""
        return run_causal(self.causal_law(), inputs)
