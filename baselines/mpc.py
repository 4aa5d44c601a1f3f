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

The QP
------
The QP is condensed to the ``Nc`` moves (:func:`condense`: ``H`` constant, ``g`` and the bounds
affine in the state, the reference and ``u_{-1}``) and solved exactly (to round-off) by the dual
active-set solver of :mod:`baselines.qp`. It is built once, on the controller's own nominal
model (``MPCController.nominal``), never on the scenario's true plant.

The closed loop (:meth:`MPCController.run`) is compiled as one numba function: the plant
(:func:`ahc_env.plant.step_inplace_nb`, 1 ms) and the MPC every ``Ts``; each solve is timed with
``clock_gettime(CLOCK_MONOTONIC)`` (``history.extra["solve_time_s"]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numba
import numpy as np

from ahc_env.numba_intrinsics import monotonic_ns
from ahc_env.plant import WinchParams, discretize, step_inplace_nb
from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs, simulated_plant
from baselines.qp import QP_OK, solve_qp_nb

__all__ = ["MPCConfig", "CondensedQP", "MPCController", "CONFIGS", "PAPER", "CAUSAL", "TUNED", "make_mpc",
           "condense", "simulate_mpc_nb"]


@dataclass(frozen=True)
class MPCConfig:
    """Tuning of one MPC.

    Attributes
    ----------
    name : str
        Controller name (``"mpc"``, ``"mpc-causal"``, ``"mpc-tuned"``, or a user's).
    Ts : float
        Sample time, s (the paper: 0.05).
    Np, Nc : int
        Prediction and control horizons, steps (the paper: 20 and 4), ``1 <= Nc <= Np``.
    q, p, r : float
        Weights on the tracking error ``zw - r``, on the command ``u`` and on its move ``du``.
    squared_weights : bool
        ``False``: the weights multiply the squared terms, ``q e^2`` (eq. 30 as printed).
        ``True``: MATLAB's convention, ``(q e)^2``, i.e. effective weights ``q^2, p^2, r^2``.
    preview : bool
        Preview the reference over the horizon (``True``) or hold its present value.
    input_weight : str
        ``"moves"``: ``p`` weighs the ``Nc`` moves (eq. 30); ``"horizon"``: every one of the
        ``Np`` steps (MATLAB), so the held last move counts ``Np - Nc + 1`` times.
    command_limit : float
        ``|u| <= command_limit`` on every move (the authors clipped at 200).
    swash_limit : float or None
        ``|x_p| <= swash_limit`` on the predicted states; ``None``: the plant's own
        ``WinchParams.swash_limit`` of the controller's nominal model.
    """

    name: str = "mpc"
    Ts: float = 0.05
    Np: int = 20
    Nc: int = 4
    q: float = 7.0
    p: float = 0.1
    r: float = 0.01
    squared_weights: bool = False
    preview: bool = True
    input_weight: str = "moves"
    command_limit: float = COMMAND_LIMIT
    swash_limit: float | None = None

    def __post_init__(self):
        if not (isinstance(self.Np, (int, np.integer)) and isinstance(self.Nc, (int, np.integer))):
            raise ValueError(f"Np and Nc must be integers, got {self.Np!r}, {self.Nc!r}")
        if not 1 <= self.Nc <= self.Np:
            raise ValueError(f"need 1 <= Nc <= Np, got Nc={self.Nc}, Np={self.Np}")
        for name in ("Ts", "command_limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        for name in ("q", "p", "r"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if self.q == 0 or (self.p == 0 and self.r == 0):
            raise ValueError("need q > 0 and p + r > 0 (H must be positive definite)")
        if self.input_weight not in ("moves", "horizon"):
            raise ValueError(f"input_weight must be 'moves' or 'horizon', got {self.input_weight!r}")
        if self.swash_limit is not None and not (math.isfinite(self.swash_limit) and self.swash_limit > 0):
            raise ValueError(f"swash_limit must be None or finite > 0, got {self.swash_limit!r}")

    @property
    def weights(self) -> tuple[float, float, float]:
        """Effective ``(q, p, r)`` multiplying ``e^2, u^2, du^2``."""
        if self.squared_weights:
            return self.q**2, self.p**2, self.r**2
        return self.q, self.p, self.r

    @property
    def knowledge(self) -> str:
        return "preview" if self.preview else "causal"

    @property
    def preview_s(self) -> float:
        return self.Np * self.Ts if self.preview else 0.0


#: The paper's MPC (Table 3), weights as eq. 30 prints them, reference previewed.
PAPER = MPCConfig(name="mpc")
#: The same without preview: the future reference is held at its present value.
CAUSAL = replace(PAPER, name="mpc-causal", preview=False)
#: The strongest classical baseline: a preview MPC tuned here. Effective weights
#: ``49 e^2 + 1e-3 u^2 + 1e-4 du^2`` (``q`` and ``r`` are MATLAB's squared Table 3 values,
#: (7 e)^2 and (0.01 du)^2, which alone give 99.84% in moderate; ``p`` is 10x lighter), over a
#: 4 s horizon (Np 80) with 20 free moves (Nc 20, 1 s): the longer control horizon lifts slight
#: and moderate to ~99.99%, the longer prediction horizon lets it anticipate the swash limit in
#: rough seas (96.4% -> 97.7%, against the 97.8% full-preview optimum). Chosen by a small sweep
#: (Np 20-100, Nc 4-30, p 1e-4-1e-2, r 1e-6-1e-4) on the authors' three records, 60-1060 s.
TUNED = MPCConfig(name="mpc-tuned", Np=80, Nc=20, q=49.0, p=1e-3, r=1e-4)
CONFIGS = {c.name: c for c in (PAPER, CAUSAL, TUNED)}


# ----------------------------------------------------------------------------------------------
# Condensed QP
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CondensedQP:
    """The MPC's QP over the ``Nc`` moves: ``min 0.5 U'HU + g'U  s.t.  G U <= h``.

    ``g = Fx x0 - Fr rvec - r u_prev e_0`` and ``h = h0 + hx * x_p0``; rows of ``G`` are
    ``[+I; -I]`` (command) then ``+S_j; -S_j`` for ``j = 1..Np`` (predicted swash), each row
    scaled to unit norm (``h0``, ``hx`` scaled alike).

    Attributes
    ----------
    H : (Nc, Nc)   Hessian (constant, positive definite).
    Fx : (Nc, 4)   gradient per unit state.
    Fr : (Nc, Np)  gradient per unit previewed reference (enters with a minus sign).
    r_weight : float   effective move weight (``u_prev`` enters ``g[0]`` as ``-r u_prev``).
    G : (m, Nc), h0 : (m,), hx : (m,)   constraints, ``m = 2 Nc + 2 Np``.
    J : (Nc, Nc)   ``L^{-T}`` with ``H = L L^T`` (Goldfarb-Idnani's start).
    Gt : (m, Nc)   transformed normals ``L^{-1} G_i`` (rows).
    Phi_y, Gam_y, Phi_p, Gam_p : prediction of ``zw_j`` and ``x_p,j`` (``j = 1..Np``).
    """

    H: np.ndarray
    Fx: np.ndarray
    Fr: np.ndarray
    r_weight: float
    G: np.ndarray
    h0: np.ndarray
    hx: np.ndarray
    J: np.ndarray
    Gt: np.ndarray
    Phi_y: np.ndarray
    Gam_y: np.ndarray
    Phi_p: np.ndarray
    Gam_p: np.ndarray

    def problem(self, x0, rvec, u_prev: float):
        """``(H, g, G, h)`` for a state, a previewed reference (Np,) and the last command."""
        x0 = np.asarray(x0, dtype=float)
        g = self.Fx @ x0 - self.Fr @ np.asarray(rvec, dtype=float)
        g[0] -= self.r_weight * u_prev
        return self.H, g, self.G, self.h0 + self.hx * x0[0]


def condense(config: MPCConfig, model: WinchParams = WinchParams()) -> CondensedQP:
    """Build the condensed QP of ``config`` on the winch ``model`` (exact ZOH at ``Ts``)."""
    disc = discretize(model, config.Ts)
    Ad = np.array(disc.Ad)
    Bu = np.array(disc.Gamma_u)
    Np, Nc = config.Np, config.Nc
    qw, pw, rw = config.weights
    # x_j = Ad^j x0 + sum_i Ad^(j-1-i) Bu u_min(i, Nc-1)
    Phi = np.empty((Np, 4, 4))
    Gam = np.zeros((Np, 4, Nc))
    xk = np.eye(4)
    gk = np.zeros((4, Nc))
    for j in range(Np):
        xk = Ad @ xk
        gk = Ad @ gk
        gk[:, min(j, Nc - 1)] += Bu
        Phi[j], Gam[j] = xk, gk
    Phi_y, Gam_y = Phi[:, 3, :], Gam[:, 3, :]
    Phi_p, Gam_p = Phi[:, 0, :], Gam[:, 0, :]

    counts = np.ones(Nc)
    if config.input_weight == "horizon":
        counts[-1] = Np - Nc + 1
    D = np.eye(Nc) - np.eye(Nc, k=-1)
    H = qw * Gam_y.T @ Gam_y + pw * np.diag(counts) + rw * D.T @ D
    H = 0.5 * (H + H.T)
    Fx = qw * Gam_y.T @ Phi_y
    Fr = qw * Gam_y.T

    lim_u = float(config.command_limit)
    lim_p = float(model.swash_limit if config.swash_limit is None else config.swash_limit)
    eye = np.eye(Nc)
    G = np.vstack([eye, -eye, np.stack([Gam_p, -Gam_p], axis=1).reshape(2 * Np, Nc)])
    h0 = np.concatenate([np.full(2 * Nc, lim_u), np.full(2 * Np, lim_p)])
    a = Phi_p[:, 0]  # x_p,j depends on x_p0 only through Ad[0,0]^j
    hx = np.concatenate([np.zeros(2 * Nc), np.stack([-a, a], axis=1).reshape(-1)])
    norms = np.linalg.norm(G, axis=1)
    G, h0, hx = G / norms[:, None], h0 / norms, hx / norms

    L = np.linalg.cholesky(H)
    Linv = np.linalg.solve(L, np.eye(Nc))
    J = Linv.T
    Gt = G @ J  # rows: (L^{-1} G_i)^T

    def ro(x):
        x = np.ascontiguousarray(x, dtype=np.float64)
        x.setflags(write=False)
        return x

    return CondensedQP(ro(H), ro(Fx), ro(Fr), float(rw), ro(G), ro(h0), ro(hx), ro(J), ro(Gt),
                       ro(Phi_y), ro(Gam_y), ro(Phi_p), ro(Gam_p))


# ----------------------------------------------------------------------------------------------
# Closed loop (numba)
# ----------------------------------------------------------------------------------------------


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
    U = np.zeros(nc)
    lam = np.zeros(m)
    active = np.zeros(nc, dtype=np.int64)
    work = np.zeros((nc + 1, nc + 5))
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
