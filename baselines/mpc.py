"""Model predictive control of the winch (paper section 4.3, eq. 30, Table 3; SPEC section 4).

The controller
--------------
Every ``Ts`` (50 ms) the MPC takes the plant state at that instant, ``x = [x_p, dp, zw_dot, zw]``
(SPEC: full state known; the rope position is the *measured* one, ``zw + n``, the other states
are true), and solves

    min_U   sum_{j=1..Np} q (zw_j - r_j)^2  +  sum_{j in W} p u_j^2  +  sum_{j=0..Nc-1} r (u_j - u_{j-1})^2
    s.t.    x_{j+1} = Ad x_j + Bu u_j             (exact ZOH of the linear plant at Ts)
            u_j = u_{Nc-1} for j >= Nc           (the last move is held to the horizon's end)
            |u_j| <= 200,  j = 0..Nc-1           (the authors' command limit)
            |x_p,j| <= L,  j = 1..Np             (the swash end stops, on the predicted states)

over the ``Nc`` moves ``U``; ``u_{-1}`` is the command applied over the last period. ``W`` is the
set of steps whose command is weighted: the ``Nc`` moves (``input_weight="moves"``, eq. 30 as
printed) or all ``Np`` steps of the horizon with the held move counted ``Np - Nc + 1`` times
(``"horizon"``, MATLAB's MPC Toolbox). ``u_0`` is applied and held for ``Ts`` (receding horizon).
The reference ``r = -z_winch + setpoint`` is previewed, ``r_j = r(t + j Ts)`` (knowledge
``"preview"``, ``preview_s = Np Ts``), or held at its present value ``r_j = r(t)`` (``"causal"``).
Near the end of the record the preview holds the last sample.

What each sees. The causal MPC holds the reference *as the motion sensor shows it*
(``LoopInputs.measured_reference[0]``: under ``mru="realistic"`` the MRU's heave, never the
truth). The previewing MPC reads only future samples ``r(t + j Ts)``, ``j >= 1`` (its present
reference never enters its QP: the state carries the present, the rope through the encoder),
and those are the true future, which is what its ``preview`` class means
(``LoopInputs.reference``).

The swash equation is decoupled (``x_p' = (u - x_p) / Tw``) and, within a held step, ``x_p``
moves monotonically between its sample values, so ``|x_p,j| <= L`` at the samples keeps the
plant off its end stops between them too: the linear prediction is then exact.

The three configurations (:data:`CONFIGS`, :func:`make_mpc`):

* ``mpc``: Table 3 as eq. 30 prints it, the weights multiplying the squared terms
  (q 7, p 0.1, r 0.01), the reference previewed.
* ``mpc-causal``: the same without preview.
* ``mpc-tuned``: a preview MPC tuned here as the strongest classical baseline (see
  :data:`TUNED` for the weights and why; it previews 4 s, the paper's MPC 1 s).

The QP (:mod:`baselines.mpc_qp`: the configurations and the condensed QP) is built once, on the
controller's own nominal model, and solved every ``Ts``.

The closed loop (:meth:`MPCController.run`) is compiled as one numba function: the plant
(:func:`ahc_env.plant.step_inplace_nb`, 1 ms) and the MPC every ``Ts``; each solve is timed with
``clock_gettime(CLOCK_MONOTONIC)`` (``history.extra["solve_time_s"]``).
"""

from __future__ import annotations

import numba
import numpy as np

from ahc_env.numba_intrinsics import monotonic_ns
from ahc_env.plant import WinchParams, step_inplace_nb

from baselines.base import Controller, LoopHistory, LoopInputs, simulated_plant
from baselines.mpc_qp import CAUSAL, CONFIGS, PAPER, TUNED, CondensedQP, MPCConfig, condense
from baselines.qp import QP_OK, qp_workspace_nb, solve_qp_nb

__all__ = ["MPCConfig", "CondensedQP", "MPCController", "CONFIGS", "PAPER", "CAUSAL", "TUNED", "make_mpc",
           "condense", "simulate_mpc_nb"]


@numba.njit(cache=True)
def simulate_mpc_nb(ref, noise, dist, steps_per, n_p, preview, Fx, Fr, r_w, J, G, Gt, h0, hx,
                    plant_swash_limit, command, swash, rope, solve_ns, iters, status, n_active,
                    pred_viol, plant_coef):
    """The MPC closed loop: the true plant (``plant_coef``) every plant step, a QP every ``Ts``.

    ``Fx .. hx`` are the condensed QP (:class:`CondensedQP`, the controller's model);
    ``plant_coef`` and ``plant_swash_limit`` are the simulated (true) plant's, used only to
    step it and to count its steps beyond the end stop (returned). ``command .. pred_viol`` are
    filled in place (per plant instant, per MPC update).
    """
    n = dist.shape[0]
    nc = J.shape[0]
    m = G.shape[0]
    x = np.zeros(4)
    xm = np.zeros(4)
    rvec = np.zeros(n_p)
    g = np.zeros(nc)
    h = np.zeros(m)
    U, lam, active, work = qp_workspace_nb(nc, m)
    u = 0.0
    u_prev = 0.0
    plant_viol = 0
    k_mpc = 0
    for k in range(n):
        if k % steps_per == 0:
            for i in range(4):
                xm[i] = x[i]
            xm[3] = x[3] + noise[k]
            for j in range(n_p):
                if preview:
                    idx = min(k + (j + 1) * steps_per, n)
                else:
                    idx = k
                rvec[j] = ref[idx]
            for i in range(nc):
                s = 0.0
                for c in range(4):
                    s += Fx[i, c] * xm[c]
                for j in range(n_p):
                    s -= Fr[i, j] * rvec[j]
                g[i] = s
            g[0] -= r_w * u_prev
            for i in range(m):
                h[i] = h0[i] + hx[i] * xm[0]
            t0 = monotonic_ns()
            st, na, it = solve_qp_nb(J, G, Gt, h, g, U, lam, active, work, 50 * m)
            t1 = monotonic_ns()
            solve_ns[k_mpc] = t1 - t0
            status[k_mpc] = st
            iters[k_mpc] = it
            n_active[k_mpc] = na
            worst = -np.inf
            for i in range(m):
                s = -h[i]
                for j in range(nc):
                    s += G[i, j] * U[j]
                worst = max(worst, s)
            pred_viol[k_mpc] = worst
            if st == QP_OK:
                u = U[0]
            else:
                # No certified solution (never seen): keep the swash where it is (always feasible).
                u = xm[0]
            u_prev = u
            k_mpc += 1
        command[k] = u
        swash[k] = x[0]
        rope[k] = x[3]
        step_inplace_nb(x, u, dist[k], plant_coef)
        if abs(x[0]) > plant_swash_limit:
            plant_viol += 1
    command[n] = command[n - 1] if n > 0 else 0.0
    swash[n] = x[0]
    rope[n] = x[3]
    return plant_viol


class MPCController(Controller):
    """Linear MPC of the winch with swash and command constraints (see the module docstring).

    Parameters
    ----------
    config : MPCConfig or str
        A configuration or the name of one in :data:`CONFIGS`.
    nominal : WinchParams
        The model the QP is built on (the paper's winch by default); the simulated plant is the
        run's ``inputs.plant``, which the controller never reads.
    """

    def __init__(self, config: MPCConfig | str = PAPER, nominal: WinchParams = WinchParams()):
        if isinstance(config, str):
            if config not in CONFIGS:
                _unknown(config)
            config = CONFIGS[config]
        self.config = config
        self.nominal = nominal
        self.name = config.name
        self.knowledge = config.knowledge
        self.control_dt = config.Ts
        self.preview_s = config.preview_s
        self._qp: CondensedQP | None = None

    def __repr__(self) -> str:
        return f"MPCController({self.config!r}, nominal={self.nominal!r})"

    @property
    def qp(self) -> CondensedQP:
        """The condensed QP on :attr:`nominal` (built on first use)."""
        if self._qp is None:
            self._qp = condense(self.config, self.nominal)
        return self._qp

    def reset(self) -> None:
        """Stateless between runs (each run starts from rest with ``u_{-1} = 0``)."""

    def run(self, inputs: LoopInputs) -> LoopHistory:
        """Closed loop over ``inputs``: plant at ``inputs.dt_s``, the MPC every ``Ts``.

        The history's ``extra`` holds, per MPC update: ``solve_time_s``, ``qp_iterations``,
        ``qp_status`` (0 solved), ``n_active`` (active constraints at the optimum),
        ``predicted_violation`` (max of ``G U - h`` at the solution, unit-norm rows, <= 0 up to
        round-off); and ``constraint_violations`` (shape (1,)): updates whose solution violates
        a predicted constraint by more than 1e-9, plus plant steps with ``|x_p|`` beyond the stop.
        """
        cfg = self.config
        qp = self.qp
        steps_per = inputs.steps_per(cfg.Ts)
        n = inputs.n_steps
        n_mpc = (n + steps_per - 1) // steps_per
        plant = simulated_plant(inputs)
        command = np.empty(n + 1)
        swash = np.empty(n + 1)
        rope = np.empty(n + 1)
        solve_ns = np.zeros(n_mpc, dtype=np.int64)
        iters = np.zeros(n_mpc, dtype=np.int64)
        status = np.zeros(n_mpc, dtype=np.int64)
        n_active = np.zeros(n_mpc, dtype=np.int64)
        pred_viol = np.zeros(n_mpc)
        # Preview: the true future (its class); causal: the reference the motion sensor shows.
        ref = inputs.reference[0] if cfg.preview else inputs.measured_reference[0]
        plant_viol = simulate_mpc_nb(
            np.ascontiguousarray(ref), np.ascontiguousarray(inputs.noise),
            np.ascontiguousarray(inputs.disturbance), steps_per, cfg.Np, cfg.preview,
            qp.Fx, qp.Fr, qp.r_weight, qp.J, qp.G, qp.Gt, qp.h0, qp.hx, plant.swash_limit,
            command, swash, rope, solve_ns, iters, status, n_active, pred_viol, plant.coef,
        )
        violations = int(np.count_nonzero(pred_viol > 1e-9)) + int(plant_viol)
        extra = {
            "solve_time_s": solve_ns * 1e-9,
            "qp_iterations": iters,
            "qp_status": status,
            "n_active": n_active,
            "predicted_violation": pred_viol,
            "constraint_violations": np.array([violations]),
        }
        return LoopHistory(inputs.t_s, inputs.z_winch, rope, command, swash, extra)


def _unknown(name: str):
    raise ValueError(f"unknown MPC configuration {name!r}; known: {', '.join(CONFIGS)}")


def make_mpc(name: str, nominal: WinchParams = WinchParams()) -> MPCController:
    """One of the named MPCs (``"mpc"``, ``"mpc-causal"`` or ``"mpc-tuned"``) on ``nominal``."""
    if name not in CONFIGS:
        _unknown(name)
    return MPCController(CONFIGS[name], nominal)
