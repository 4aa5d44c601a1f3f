"""Dense convex QP ``min 0.5 x'Hx + g'x  s.t.  G x <= h`` by Goldfarb & Idnani's dual active set.

The method (Goldfarb & Idnani 1983) starts from the unconstrained minimum, adds the most violated
constraint, takes the dual/primal steps in the metric of ``H`` and drops constraints whose
multipliers would turn negative. ``H`` must be positive definite, so no phase 1 is needed and it
ends in a handful of iterations on the MPC's QPs (about a microsecond with 4 moves and 48
constraints). The projections use a Householder QR of the active normals (recomputed per
iteration; at most ``n`` of them), not normal equations, because the MPC's swash rows of
neighbouring steps are nearly parallel. :func:`solve_qp_nb` is the allocation-free kernel for
compiled loops; :func:`solve_qp` wraps it for arbitrary problems. Tests compare it with Clarabel.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["QP_OK", "QP_INFEASIBLE", "QP_MAX_ITER", "qp_workspace_nb", "solve_qp_nb", "solve_qp"]

#: Status codes returned by :func:`solve_qp_nb` and :func:`solve_qp`: solved.
QP_OK = 0
#: The constraints admit no point.
QP_INFEASIBLE = 1
#: The iteration cap was reached first.
QP_MAX_ITER = 2


@numba.njit(cache=True)
def qp_workspace_nb(n, m):
    """Zeroed output and scratch buffers of :func:`solve_qp_nb` for ``n`` variables, ``m`` constraints.

    Returns ``(x, lam, active, work)`` of shapes ``(n,)``, ``(m,)``, ``(n,)`` int64 and
    ``(n + 1, n + 5)``: allocate them once, outside a compiled loop's solves.
    """
    return np.zeros(n), np.zeros(m), np.zeros(n, dtype=np.int64), np.zeros((n + 1, n + 5))


@numba.njit(cache=True)
def _project(Gt, active, k, v, w, rr, qr, diag):
    """Split ``v`` (transformed normal) against the span of the ``k`` active transformed normals.

    Householder QR of ``N = [Gt[active[0]], ..., Gt[active[k-1]]]`` (n x k) in ``qr``; on return
    ``w = v - N N^+ v`` (component orthogonal to the span) and ``rr = N^+ v`` (coefficients),
    i.e. ``v = N rr + w``.
    """
    n = v.shape[0]
    # qr[:n, :k] <- N, then reduced in place: R above the diagonal (its diagonal in ``diag``),
    # the Householder vectors on and below it, their squared norms in row n.
    for j in range(k):
        for i in range(n):
            qr[i, j] = Gt[active[j], i]
    for i in range(n):
        w[i] = v[i]
    for j in range(k):
        # Householder on column j, rows j..n-1
        sigma = 0.0
        for i in range(j, n):
            sigma += qr[i, j] * qr[i, j]
        norm = math.sqrt(sigma)
        alpha = -norm if qr[j, j] >= 0.0 else norm
        diag[j] = alpha
        # Householder vector v = x - alpha e_1, ||v||^2 = sigma - 2 alpha x_j + alpha^2
        vnorm2 = sigma - 2.0 * alpha * qr[j, j] + alpha * alpha
        qr[j, j] -= alpha
        qr[n, j] = vnorm2
        if vnorm2 <= 0.0:  # zero column (cannot happen: the normals are nonzero)
            continue
        # apply I - 2 v v' / ||v||^2 to the remaining columns and to w
        for c in range(j + 1, k):
            s = 0.0
            for i in range(j, n):
                s += qr[i, j] * qr[i, c]
            s *= 2.0 / vnorm2
            for i in range(j, n):
                qr[i, c] -= s * qr[i, j]
        s = 0.0
        for i in range(j, n):
            s += qr[i, j] * w[i]
        s *= 2.0 / vnorm2
        for i in range(j, n):
            w[i] -= s * qr[i, j]
    # now w = Q^T v ; coefficients: R rr = (Q^T v)[:k]
    for j in range(k - 1, -1, -1):
        s = w[j]
        for c in range(j + 1, k):
            s -= qr[j, c] * rr[c]
        rr[j] = s / diag[j]
    # orthogonal part: Q [0; (Q^T v)[k:]]
    for j in range(k):
        w[j] = 0.0
    for j in range(k - 1, -1, -1):
        vnorm2 = qr[n, j]
        if vnorm2 <= 0.0:
            continue
        s = 0.0
        for i in range(j, n):
            s += qr[i, j] * w[i]
        s *= 2.0 / vnorm2
        for i in range(j, n):
            w[i] -= s * qr[i, j]


@numba.njit(cache=True)
def solve_qp_nb(J, G, Gt, h, g, x, lam, active, work, max_iter):
    """Solve ``min 0.5 x'Hx + g'x  s.t.  G x <= h`` (Goldfarb-Idnani), ``H^{-1} = J J'``.

    Parameters
    ----------
    J : (n, n)      ``L^{-T}`` with ``H = L L^T``.
    G : (m, n)      constraint normals (rows; best scaled to unit norm).
    Gt : (m, n)     ``G @ J`` (rows ``L^{-1} G_i``).
    h : (m,)        bounds.
    g : (n,)        linear term.
    x : (n,)        out: the minimiser.
    lam : (m,)      out: multipliers (``>= 0``, zero off the active set).
    active : (n,) int64   out: indices of the active constraints (first ``n_active``).
    work : (n + 1, n + 5) float64 scratch.
    max_iter : int  cap on the iterations (adds plus drops).

    Returns
    -------
    (status, n_active, iterations): status 0 solved, 1 infeasible, 2 iteration cap.
    """
    n = J.shape[0]
    m = G.shape[0]
    qr = work[:, :n]
    v = work[:n, n]
    w = work[:n, n + 1]
    rr = work[:n, n + 2]
    diag = work[:n, n + 3]
    z = work[:n, n + 4]
    # unconstrained minimum x = -J J' g
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += J[j, i] * g[j]
        w[i] = s
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += J[i, j] * w[j]
        x[i] = -s
    for i in range(m):
        lam[i] = 0.0
    k = 0
    it = 0
    while True:
        # most violated constraint
        p = -1
        worst = 0.0
        for i in range(m):
            s = -h[i]
            for j in range(n):
                s += G[i, j] * x[j]
            tol = 1e-12 * (1.0 + abs(h[i]))
            if s > tol and s > worst and lam[i] == 0.0:
                worst = s
                p = i
        if p < 0:
            return QP_OK, k, it
        lam_p = 0.0
        while True:
            it += 1
            if it > max_iter:
                return QP_MAX_ITER, k, it
            for i in range(n):
                v[i] = Gt[p, i]
            _project(Gt, active, k, v, w, rr, qr, diag)
            wn2 = 0.0
            for i in range(n):
                wn2 += w[i] * w[i]
            # primal direction z = J w ; violation of p falls at rate wn2 per unit step
            vn2 = 0.0
            for i in range(n):
                vn2 += v[i] * v[i]
            t2 = np.inf
            if wn2 > 1e-24 * vn2:
                s = -h[p]
                for j in range(n):
                    s += G[p, j] * x[j]
                t2 = max(s, 0.0) / wn2
            t1 = np.inf
            drop = -1
            for j in range(k):
                if rr[j] > 0.0:
                    ratio = lam[active[j]] / rr[j]
                    if ratio < t1:
                        t1 = ratio
                        drop = j
            if t2 == np.inf and t1 == np.inf:
                return QP_INFEASIBLE, k, it
            t = min(t1, t2)
            for j in range(k):
                lam[active[j]] -= t * rr[j]
            lam_p += t
            if t2 < np.inf:
                for i in range(n):
                    s = 0.0
                    for j in range(n):
                        s += J[i, j] * w[j]
                    z[i] = s
                for i in range(n):
                    x[i] -= t * z[i]
            if t2 <= t1:
                lam[p] = lam_p
                active[k] = p
                k += 1
                break
            # partial step: drop the blocking constraint and try p again
            lam[active[drop]] = 0.0
            for j in range(drop, k - 1):
                active[j] = active[j + 1]
            k -= 1


def solve_qp(H, g, G, h, max_iter: int = 200):
    """Convenience wrapper of :func:`solve_qp_nb` for arbitrary ``(H, g, G, h)``.

    Returns ``(x, lam, status, iterations)``; rows of ``G`` are used as given.
    """
    H = np.asarray(H, dtype=float)
    G = np.ascontiguousarray(G, dtype=float)
    n = H.shape[0]
    L = np.linalg.cholesky(0.5 * (H + H.T))
    J = np.ascontiguousarray(np.linalg.solve(L, np.eye(n)).T)
    Gt = np.ascontiguousarray(G @ J)
    x, lam, active, work = qp_workspace_nb(n, G.shape[0])
    status, _, it = solve_qp_nb(J, G, Gt, np.ascontiguousarray(h, dtype=float),
                                np.ascontiguousarray(g, dtype=float), x, lam, active, work, max_iter)
    return x, lam, int(status), int(it)
