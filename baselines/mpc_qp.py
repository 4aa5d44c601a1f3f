"""The MPC's tuning and its condensed QP (paper eq. 30, Table 3; SPEC section 4).

The problem each solve poses and the three named configurations are described in
:mod:`baselines.mpc`; this module holds :class:`MPCConfig`, the presets and
:func:`condense`, which turns a configuration and a model into the QP the compiled
closed loop solves.

The QP
------
The QP is condensed to the ``Nc`` moves (:func:`condense`: ``H`` constant, ``g`` and the bounds
affine in the state, the reference and ``u_{-1}``) and solved exactly (to round-off) by the dual
active-set solver of :mod:`baselines.qp`. It is built once, on the controller's own nominal
model (``MPCController.nominal``), never on the scenario's true plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ahc_env.plant import WinchParams, discretize

from baselines.base import COMMAND_LIMIT

__all__ = ["MPCConfig", "CondensedQP", "CONFIGS", "PAPER", "CAUSAL", "TUNED", "condense"]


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
