"""The physical-limit oracle's QP: its build, its solve and its model (SPEC section 5).

:class:`baselines.oracle.OracleController` (the policy) solves :class:`OracleProblem` on each
record and plays its answer through the plant kernel.

The oracle knows the whole record in advance (``knowledge = "oracle"``) and the plant exactly.
It is the one policy that reads the true signals: the true net heave ``LoopInputs.z_winch`` (and
the true plant ``LoopInputs.plant``), never the motion sensor's ``measured_reference``, so the
sensor model (``mru=``) does not change its score: it stays the limit on the same sea.
It solves one large sparse convex QP over the record and plays the optimal command back through
the real plant kernel.

Formulation
-----------
With ``S`` plant steps of ``h = inputs.dt_s`` per control period ``Ts = S h`` (0.05 s = 50 ms by
default), the decision variables are the held commands ``u_k`` (``k = 0 .. N-1``) and the plant
states ``x_k`` at the control instants ``t_k = k Ts`` (``k = 1 .. N``; ``x_0 = 0``, the plant at
rest at ``t = 0``)::

    minimise    sum over plant instants t_i in the scored window of (z_winch(t_i) + zw(t_i))^2
                  (normalised by the window's sum of z_winch^2, so the optimum is
                   (rms payload / rms z_winch)^2), plus rho * mean(u_k^2)
    subject to  x_{k+1} = Ad x_k + Gamma_u u_k        (exact ZOH over Ts; equality constraints)
                |x_p,k| <= L                         (swash end stop, at every control instant)
                |u_k| <= COMMAND_LIMIT

The objective is "scored between samples too": inside step ``k`` the rope at the plant instant
``t_k + j h`` is ``C (Phi_j x_k + Gam_j u_k)`` with the exact partial-step transition matrices
``Phi_j = Ad_h^j``, ``Gam_j = sum_{i<j} Ad_h^i Gamma_u,h`` of the plant's own step ``h``, so by
default (``quadrature_stride = 1``) the quadrature is every plant instant, i.e. exactly the sum
that :func:`ahc_env.metrics.score` takes the root mean of. Each step then contributes a dense 5x5
block ``sum_j a_j a_j^T`` on ``(x_k, u_k)`` to the Hessian (the same block for every step fully
inside the window) and ``sum_j z_kj a_j`` to the linear term.

Why the linear model is exact here. With ``u`` held over a step the free swash response
``x_p(t) = u + (x_p,k - u) exp(-(t - t_k) / Tw)`` is monotone, so its largest ``|x_p|`` over the
step is at one of the two control instants. ``|x_p| <= L`` at the instants therefore implies it
over the whole step, the end stops never engage, and the plant with end stops *equals* the linear
model on every feasible command sequence. The QP's predicted payload is then the plant's, up to
round-off (checked by the tests). An interior-point optimum sits a hair inside active bounds;
where it overshoots by round-off the kernel's end stop trims it (an effect of that size).
``swash_margin`` (default 0) tightens the bound if wanted.

Disturbance. The oracle knows it (it knows the whole record). The disturbance enters ``zw_dot``
only and cannot move ``x_p``, so by superposition its effect is the free response ``zw_d(t)`` of
the linear plant from rest to ``d`` alone (``u = 0``), computed with the plant kernel at ``h`` with
``d`` held per plant step exactly as the plant sees it; the QP then compensates
``z_winch - setpoint + zw_d``. Measurement noise does not concern the oracle (it knows the true
state). The relief-valve option makes the plant nonlinear and is refused. With a setpoint (offset
scenarios) the objective is the tracking error ``z_winch + zw - setpoint``.

Scaling. The pressure state is about 1e7 times the others (SPEC: scale it before any solver): the
QP works in ``x / diag(1, pressure_scale_pa, 1, 1)``. The objective is normalised to O(1).

Short records. The scored window is clipped to the record: ``[start, min(end, T))``; a record
that ends before the window starts is refused. The QP spans the whole record (the last control
step may be partial); commands after the window's end only meet the regulariser (and the bounds),
so they come out near 0.

Solver: Clarabel (interior point); a first-order solver (OSQP) needed minutes and stopped short
of the accuracy. A 1060 s record is 21200 steps, 106000 variables, 84800 equalities.

Measured (authors' histories, default plant and config, 1 ms plant, 60-1060 s,
``ahc_env.metrics.score`` on the plant history; Clarabel 0.11, 2 shared cores): slight 100.0000%,
moderate 99.9998%, rough 97.79% (|x_p| within 1e-6 of the stop 1.19% of the scored time), in
8-14 iterations, 1-2 s of solve and about 0.3 s of setup each. SPEC quotes 99.97 / 99.98 / 97.8;
scoring the QP at the control instants only (``quadrature_stride = 50``) gives 99.997 / 99.985 /
97.79: the ripple between the 20 Hz instants is what the sub-step quadrature removes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import clarabel
import numba
import numpy as np
import scipy.sparse as sp

from ahc_env.metrics import SCORE_WINDOW_S, window_mask
from ahc_env.plant import discretize, step_inplace_nb

from baselines.base import COMMAND_LIMIT, LoopInputs

__all__ = ["OracleConfig", "OracleSolution", "OracleProblem", "simulate_held_nb"]


@dataclass(frozen=True)
class OracleConfig:
    """Settings of the physical-limit oracle.

    Attributes
    ----------
    control_dt : float
        Period of the held command, s (20 Hz: 0.05). A whole multiple of the plant step.
    window_s : (float, float)
        Scored window ``[start, end)``, s (SPEC: 60-1060), clipped to the record.
    command_limit : float
        ``|u_k| <= command_limit`` (the authors clipped outputs at 200).
    quadrature_stride : int
        Objective quadrature: every ``stride``-th plant instant (1: every instant, the metric's own
        samples). Must divide the plant steps per control period.
    pressure_scale_pa : float
        Scale of the pressure state in the QP (Pa).
    command_regularization : float
        ``rho`` of the ``rho * mean(u_k^2)`` term (the main term is O(rms ratio^2); keep tiny).
    swash_margin : float
        The QP bounds ``|x_p| <= swash_limit - swash_margin`` at the instants.
    tol : float
        Clarabel's gap and feasibility tolerances.
    max_iter : int
        Clarabel's iteration limit.
    verbose : bool
        Print Clarabel's log.
    """

    control_dt: float = 0.05
    window_s: tuple[float, float] = SCORE_WINDOW_S
    command_limit: float = COMMAND_LIMIT
    quadrature_stride: int = 1
    pressure_scale_pa: float = 1e7
    command_regularization: float = 1e-12
    swash_margin: float = 0.0
    tol: float = 1e-10
    max_iter: int = 200
    verbose: bool = False

    def __post_init__(self):
        for name in ("control_dt", "command_limit", "pressure_scale_pa", "tol"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"OracleConfig.{name} must be finite and > 0, got {getattr(self, name)!r}")
        for name in ("command_regularization", "swash_margin"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"OracleConfig.{name} must be finite and >= 0, got {getattr(self, name)!r}")
        start, end = (float(w) for w in self.window_s)
        if not (math.isfinite(start) and math.isfinite(end) and 0 <= start < end):
            raise ValueError(f"OracleConfig.window_s must be (start, end) with 0 <= start < end, got {self.window_s!r}")
        object.__setattr__(self, "window_s", (start, end))
        if int(self.quadrature_stride) != self.quadrature_stride or self.quadrature_stride < 1:
            raise ValueError(f"OracleConfig.quadrature_stride must be an integer >= 1, got {self.quadrature_stride!r}")
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ValueError(f"OracleConfig.max_iter must be an integer >= 1, got {self.max_iter!r}")


@dataclass(frozen=True, eq=False)
class OracleSolution:
    """The QP's answer on one record.

    Attributes
    ----------
    command : ndarray, shape (N,)
        Optimal held command per control period, ``N = ceil(n / S)``.
    states : ndarray, shape (N + 1, 4)
        Predicted plant states ``[x_p, dp, zw_dot, zw]`` at the control instants (physical units,
        disturbance response included).
    payload : ndarray, shape (n + 1,)
        Predicted payload ``z_winch + zw`` at every plant instant.
    objective : float
        Normalised objective at the optimum (``(rms payload / rms z_winch)^2`` over the window
        plus the regulariser), evaluated from the solution.
    tracking : float
        The objective without the regulariser: ``(rms payload / rms z_winch)^2`` over the window
        as the QP's model predicts it (equal to the metric's on the plant history).
    status : str
        Clarabel's status.
    solve_time_s : float
        Clarabel's solve time, s.
    setup_time_s : float
        Time to build the QP, s.
    iterations : int
    window_s : (float, float)
        The window actually scored (clipped to the record).
    """

    command: np.ndarray
    states: np.ndarray
    payload: np.ndarray
    objective: float
    tracking: float
    status: str
    solve_time_s: float
    setup_time_s: float
    iterations: int
    window_s: tuple[float, float]


@numba.njit(cache=True)
def simulate_held_nb(u_steps, steps_per, d, x_out, *kernel_args):
    """Plant from rest: command ``u_steps[i // steps_per]`` and disturbance ``d[i]`` over plant step ``i``.

    States at every plant instant into ``x_out`` (n + 1, 4); ``kernel_args`` are
    ``WinchDiscretization.kernel_args()``, forwarded as they are.
    """
    x = np.zeros(4)
    for j in range(4):
        x_out[0, j] = 0.0
    for i in range(d.shape[0]):
        step_inplace_nb(x, u_steps[i // steps_per], d[i], *kernel_args)
        for j in range(4):
            x_out[i + 1, j] = x[j]


class OracleProblem:
    """Everything about one record the QP and the evaluations share."""

    def __init__(self, config: OracleConfig, inputs: LoopInputs):
        winch = inputs.plant
        if winch.relief_pressure_pa is not None:
            raise ValueError(
                "the oracle's QP is exact for the paper's linear plant with swash end stops; the "
                "relief-valve option (relief_pressure_pa) makes it nonlinear and is not supported"
            )
        self.config = config
        self.inputs = inputs
        h = inputs.dt_s
        S = inputs.steps_per(config.control_dt)
        if S % config.quadrature_stride:
            raise ValueError(
                f"quadrature_stride {config.quadrature_stride} must divide the {S} plant steps per control period"
            )
        n = inputs.n_steps
        T = n * h
        start, end = config.window_s
        end = min(end, T)
        if not start < end:
            raise ValueError(f"the record ({T} s) ends before the scored window starts ({start} s)")
        self.window_s = (start, end)
        mask_all = window_mask(inputs.t_s, self.window_s)
        self.S, self.n, self.h = S, n, h
        self.N = N = -(-n // S)  # control steps over the record (the last may be partial)

        disc = discretize(winch, h)
        self.kernel_args = disc.kernel_args()
        Ad_h, Bu_h = np.asarray(disc.Ad), np.asarray(disc.Gamma_u)
        # Partial-step transitions Phi_j, Gam_j for j = 0..S (j = S: one control step).
        Phi = np.empty((S + 1, 4, 4))
        Gam = np.empty((S + 1, 4))
        Phi[0], Gam[0] = np.eye(4), 0.0
        for j in range(S):
            Phi[j + 1] = Ad_h @ Phi[j]
            Gam[j + 1] = Ad_h @ Gam[j] + Bu_h
        self.Ad, self.Bu = Phi[S], Gam[S]
        self.scale = np.array([1.0, config.pressure_scale_pa, 1.0, 1.0])
        # Output rows: zw at sub-point j = a_j . [x_k / scale, u_k].
        self.a = np.concatenate([Phi[:S, 3, :] * self.scale, Gam[:S, 3:4]], axis=1)  # (S, 5)

        # Disturbance response by superposition (d cannot move x_p; see the module docstring).
        xd = np.zeros((n + 1, 4))
        if np.any(inputs.disturbance != 0.0):
            simulate_held_nb(np.zeros(N), S, np.ascontiguousarray(inputs.disturbance, dtype=float), xd,
                           *self.kernel_args)
        self.zw_d = xd[:, 3].copy()
        # At the control instants (the one past the record's end, if any, repeats the last).
        self.xd_instants = xd[np.minimum(S * np.arange(N + 1), n)]

        # Target per sub-point, padded to N * S instants; quadrature weights (window x stride).
        L = N * S
        z_eff = np.zeros(L)
        m = min(L, n + 1)
        z_eff[:m] = (inputs.z_winch - inputs.setpoint + self.zw_d)[:m]
        w = np.zeros(L)
        w[:m] = mask_all[:m]
        stride = config.quadrature_stride
        if stride > 1:
            keep = np.zeros(L, dtype=bool)
            keep[::stride] = True
            w = np.where(keep, w * stride, 0.0)
        self.z_eff = z_eff.reshape(N, S)
        self.w = w.reshape(N, S)
        zr = inputs.z_winch[mask_all]
        self.norm = float(np.sum(zr * zr))  # the metric's sum z_winch^2 over the window
        if self.norm == 0.0:
            raise ValueError("z_winch is identically zero over the window: nothing to compensate")
        self.n_scored = int(mask_all.sum())

    # -- the QP ------------------------------------------------------------------------------

    def blocks(self):
        """Per-step Hessian blocks H (N, 5, 5), linear terms g (N, 5), constant c (objective/norm)."""
        a = self.a
        outer = np.einsum("ja,jb->jab", a, a)
        H = np.einsum("kj,jab->kab", self.w, outer) / self.norm
        g = np.einsum("kj,ja->ka", self.w * self.z_eff, a) / self.norm
        c = float(np.sum(self.w * self.z_eff**2)) / self.norm
        rho = self.config.command_regularization / self.N
        H[:, 4, 4] += rho
        return H, g, c

    def solve(self) -> OracleSolution:
        cfg, N = self.config, self.N
        t0 = time.perf_counter()
        H, g, c = self.blocks()
        nv = 5 * N  # [u_0, x_1, u_1, x_2, ..., u_{N-1}, x_N]; x_k at 5k-4..5k-1, u_k at 5k
        # Hessian (upper triangle): step k's block on (x_k, u_k) = columns 5k-4..5k (k >= 1);
        # step 0 sees u_0 only (x_0 = 0).
        ia, ib = np.triu_indices(5)
        base = 5 * np.arange(1, N) - 4
        P_rows = np.concatenate([[0], (base[:, None] + ia).ravel()])
        P_cols = np.concatenate([[0], (base[:, None] + ib).ravel()])
        P_vals = np.concatenate([[2 * H[0, 4, 4]], (2 * H[1:, ia, ib]).ravel()])
        P = sp.csc_matrix((P_vals, (P_rows, P_cols)), shape=(nv, nv))
        q = np.zeros(nv)
        q[0] = 2 * g[0, 4]
        if N > 1:
            q[base[:, None] + np.arange(5)] = 2 * g[1:]
        # Dynamics in scaled states: x~_{k+1} - Ad~ x~_k - Bu~ u_k = 0.
        s = self.scale
        Ad_s = self.Ad * s[None, :] / s[:, None]
        Bu_s = self.Bu / s
        k = np.arange(N)
        rows, cols, vals = [], [], []
        r0 = 4 * k
        for i in range(4):
            rows.append(r0 + i); cols.append(5 * k + 1 + i); vals.append(np.ones(N))
            rows.append(r0 + i); cols.append(5 * k); vals.append(np.full(N, -Bu_s[i]))
            for j in range(4):
                if Ad_s[i, j] != 0.0:
                    rows.append(r0[1:] + i); cols.append(5 * k[1:] - 4 + j); vals.append(np.full(N - 1, -Ad_s[i, j]))
        A_eq = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(4 * N, nv))
        b_eq = np.zeros(4 * N)
        # Bounds: x_p,k (k = 1..N) and u_k (k = 0..N-1), both signs.
        lim = self.inputs.plant.swash_limit - cfg.swash_margin
        xp_cols = 5 * np.arange(1, N + 1) - 4
        u_cols = 5 * k
        bc = np.concatenate([xp_cols, xp_cols, u_cols, u_cols])
        bv = np.concatenate([np.ones(N), -np.ones(N), np.ones(N), -np.ones(N)])
        A_in = sp.csc_matrix((bv, (np.arange(4 * N), bc)), shape=(4 * N, nv))
        b_in = np.concatenate([np.full(2 * N, lim), np.full(2 * N, cfg.command_limit)])
        A = sp.vstack([A_eq, A_in]).tocsc()
        b = np.concatenate([b_eq, b_in])
        settings = clarabel.DefaultSettings()
        settings.verbose = cfg.verbose
        settings.tol_gap_abs = cfg.tol
        settings.tol_gap_rel = cfg.tol
        settings.tol_feas = cfg.tol
        settings.max_iter = int(cfg.max_iter)
        cones = [clarabel.ZeroConeT(4 * N), clarabel.NonnegativeConeT(4 * N)]
        solver = clarabel.DefaultSolver(P, q, A, b, cones, settings)
        t1 = time.perf_counter()
        sol = solver.solve()
        t2 = time.perf_counter()
        status = str(sol.status)
        if "Solved" not in status:  # Solved or AlmostSolved
            raise RuntimeError(f"oracle QP: Clarabel stopped with status {status}")
        z = np.asarray(sol.x)
        u = np.clip(z[0::5], -cfg.command_limit, cfg.command_limit)
        ev = self.evaluate(u)
        return OracleSolution(
            command=u, states=ev["states"], payload=ev["payload"], objective=ev["objective"],
            tracking=ev["tracking"], status=status, solve_time_s=float(getattr(sol, "solve_time", t2 - t1)),
            setup_time_s=t1 - t0, iterations=int(sol.iterations), window_s=self.window_s,
        )

    # -- evaluation of any command sequence under the QP's model ------------------------------

    def evaluate(self, command: np.ndarray) -> dict:
        """Linear-model states, payload and normalised objective of a held command sequence."""
        N = self.N
        u = np.asarray(command, dtype=float).reshape(-1)
        if u.shape != (N,):
            raise ValueError(f"command must have shape ({N},), got {u.shape}")
        xs = np.zeros((N + 1, 4))  # u-driven states, scaled
        s = self.scale
        Ad_s = self.Ad * s[None, :] / s[:, None]
        Bu_s = self.Bu / s
        for k in range(N):
            xs[k + 1] = Ad_s @ xs[k] + Bu_s * u[k]
        v = np.concatenate([xs[:N], u[:, None]], axis=1)  # (N, 5)
        zw = v @ self.a.T  # (N, S): u-driven rope at every sub-point
        e = self.z_eff + zw
        tracking = float(np.sum(self.w * e * e)) / self.norm
        objective = tracking + self.config.command_regularization * float(np.mean(u * u))
        n = self.n
        rope = np.concatenate([zw.ravel(), [xs[N, 3] * s[3]]])[: n + 1] + self.zw_d
        states = xs * s + self.xd_instants
        return {"states": states, "payload": self.inputs.z_winch + rope, "objective": objective,
                "tracking": tracking, "swash": states[:, 0]}
