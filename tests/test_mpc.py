"""MPC baselines (paper section 4.3; SPEC section 4): QP solver, constraints, scores, determinism."""

from __future__ import annotations

import dataclasses

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from ahc_env.metrics import score
from ahc_env.plant import WinchParams, discretize, step_inplace_nb
from ahc_env.sea import SampledSignal
from baselines.base import COMMAND_LIMIT, loop_inputs
from baselines.mpc import (
    CAUSAL,
    CONFIGS,
    PAPER,
    TUNED,
    MPCConfig,
    MPCController,
    condense,
    make_mpc,
)
from baselines.qp import QP_OK, solve_qp

PAPER_MODERATE_PCT = 92.38  # Table 5


def clarabel_qp(H, g, G, h):
    """Reference solution of ``min 0.5 x'Hx + g'x s.t. G x <= h``: Clarabel, then polished.

    The interior-point answer identifies the (nearly) active set; the equality-constrained KKT
    system on that set is then solved directly, and the set corrected until the KKT conditions
    hold, which removes the interior-point tolerance (Clarabel's raw answer is up to ~1e-3 off
    on the tuned MPC's Hessian, condition ~3e6, at a cost that is higher than ours).
    Returns the polished minimiser and Clarabel's raw one.
    """
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(sp.csc_matrix(np.triu(H)), np.asarray(g, float), sp.csc_matrix(G),
                                    np.asarray(h, float), [clarabel.NonnegativeConeT(len(h))], settings)
    sol = solver.solve()
    assert str(sol.status) == "Solved", sol.status
    raw = np.array(sol.x)
    # Polish: start from the constraints Clarabel holds (nearly) tight and correct that set
    # until the KKT conditions hold (drop negative multipliers, add violated constraints).
    n = H.shape[0]
    act = list(np.flatnonzero(h - G @ raw <= 1e-7 * (1.0 + np.abs(h))))
    for _ in range(100):
        k = len(act)
        kkt = np.block([[H, G[act].T], [G[act], np.zeros((k, k))]])
        sol_kkt = np.linalg.lstsq(kkt, np.concatenate([-g, h[act]]), rcond=None)[0]
        x, lam = sol_kkt[:n], sol_kkt[n:]
        viol = G @ x - h
        if k and lam.min() < -1e-10:
            act.pop(int(np.argmin(lam)))
        elif viol.max() > 1e-10 * (1.0 + np.abs(h).max()):
            act.append(int(np.argmax(viol)))
        else:
            return x, raw
    raise AssertionError("polishing the Clarabel solution did not converge")


def assert_kkt(H, g, G, h, x, lam, tol=1e-8):
    scale = 1.0 + np.abs(g).max() + np.abs(H).max() * np.abs(x).max()
    assert np.all(lam >= 0)
    assert np.all(G @ x - h <= tol * (1 + np.abs(h)))
    assert np.max(np.abs(H @ x + g + G.T @ lam)) <= tol * scale
    assert np.max(np.abs(lam * (G @ x - h))) <= tol * scale


def test_qp_matches_clarabel_on_random_problems():
    rng = np.random.default_rng(1)
    n_active = []
    for _ in range(200):
        n = int(rng.integers(1, 8))
        m = int(rng.integers(1, 40))
        M = rng.normal(size=(n, n))
        H = M @ M.T + 0.1 * np.eye(n)
        g = 3.0 * rng.normal(size=n)
        G = rng.normal(size=(m, n))
        h = G @ rng.normal(size=n) + rng.uniform(0.0, 1.0, m)  # feasible by construction
        x, lam, status, _ = solve_qp(H, g, G, h)
        assert status == QP_OK
        ref, raw = clarabel_qp(H, g, G, h)
        np.testing.assert_allclose(x, ref, atol=1e-6, rtol=0)
        np.testing.assert_allclose(x, raw, atol=1e-6, rtol=0)
        assert_kkt(H, g, G, h, x, lam)
        n_active.append(int(np.count_nonzero(lam)))
    assert sum(a >= 2 for a in n_active) > 30  # plenty of problems with several active constraints


@pytest.mark.parametrize("config", [PAPER, TUNED], ids=lambda c: c.name)
def test_condensed_mpc_qp_matches_clarabel(config):
    rng = np.random.default_rng(2)
    qp = condense(config, WinchParams())
    n_active = []
    for _ in range(150):
        x0 = np.array([rng.uniform(-1, 1), 2e7 * rng.normal(), 0.5 * rng.normal(), 0.5 * rng.normal()])
        rvec = rng.uniform(0.0, 3.0) * rng.normal(size=config.Np)
        H, g, G, h = qp.problem(x0, rvec, 10.0 * rng.normal())
        x, lam, status, _ = solve_qp(H, g, G, h)
        assert status == QP_OK
        ref, raw = clarabel_qp(H, g, G, h)
        np.testing.assert_allclose(x, ref, atol=1e-6, rtol=0)
        assert_kkt(H, g, G, h, x, lam)
        # never worse than the interior-point answer (which is feasible to its tolerance)
        f = lambda u: 0.5 * u @ H @ u + g @ u  # noqa: E731
        assert f(x) <= f(raw) + 1e-9 * (1.0 + abs(f(raw)))
        n_active.append(int(np.count_nonzero(lam)))
    assert sum(a >= 1 for a in n_active) > 40
    assert max(n_active) >= 2


def test_prediction_matches_the_plant():
    """The condensed prediction is the exact plant response to the held moves (no stop hit)."""
    params = WinchParams()
    cfg = PAPER
    qp = condense(cfg, params)
    disc = discretize(params, 1e-3)
    x0 = np.array([0.2, -1.5e7, 0.3, -0.4])
    U = np.array([0.5, -0.3, 0.1, 0.2])
    x = x0.copy()
    zw, xp = [], []
    for j in range(cfg.Np):
        u = U[min(j, cfg.Nc - 1)]
        for _ in range(50):
            step_inplace_nb(x, u, 0.0, *disc.kernel_args())
        zw.append(x[3])
        xp.append(x[0])
    np.testing.assert_allclose(qp.Phi_y @ x0 + qp.Gam_y @ U, zw, atol=1e-10)
    np.testing.assert_allclose(qp.Phi_p @ x0 + qp.Gam_p @ U, xp, atol=1e-12)


@pytest.fixture(scope="module")
def records(authors_histories):
    params = WinchParams()
    return {
        sea: loop_inputs(SampledSignal(authors_histories[f"z_winch_{sea}"], 0.1), params, 1e-3, 1060.0)
        for sea in ("moderate", "rough")
    }


@pytest.fixture(scope="module")
def moderate_runs(records):
    return {name: make_mpc(name).run(records["moderate"]) for name in CONFIGS}


def hc(history, window=(60.0, 1060.0)):
    return score(history.t_s, history.z_winch, history.rope, history.command, history.swash,
                 window_s=window).heave_compensation_pct


@pytest.mark.parametrize("name", ["mpc", "mpc-tuned"])
def test_constraints_hold_every_step_in_rough_sea(records, name):
    h = make_mpc(name).run(records["rough"])
    ex = h.extra
    limit = WinchParams().swash_limit
    assert np.all(ex["qp_status"] == 0)
    assert np.all(np.abs(h.command) <= COMMAND_LIMIT)
    assert ex["predicted_violation"].max() <= 1e-9  # u and predicted x_p within their limits
    assert np.all(np.abs(h.swash) <= limit)
    assert ex["constraint_violations"][0] == 0
    # not vacuous: the swash limit binds in this record
    assert np.count_nonzero(ex["n_active"]) > 20
    assert np.mean(np.abs(h.swash) >= limit - 1e-9) > 0.002


def test_scores_on_the_authors_moderate_record(moderate_runs):
    got = {name: hc(h) for name, h in moderate_runs.items()}
    assert abs(got["mpc"] - PAPER_MODERATE_PCT) <= 2.0, got
    assert got["mpc-causal"] < got["mpc"] - 15.0, got  # SPEC: ~68% without preview
    assert got["mpc-tuned"] >= 99.0, got


def test_runs_are_bit_identical(records, moderate_runs):
    again = make_mpc("mpc").run(records["moderate"])
    first = moderate_runs["mpc"]
    for field in ("rope", "command", "swash"):
        assert np.array_equal(getattr(first, field), getattr(again, field))
    assert np.array_equal(first.extra["qp_iterations"], again.extra["qp_iterations"])


def test_history_layout_and_solve_time_record(records, moderate_runs):
    inp = records["moderate"]
    h = moderate_runs["mpc"]
    n = inp.n_steps
    for a in (h.rope, h.command, h.swash):
        assert a.shape == (n + 1,)
    assert h.command[-1] == h.command[-2]
    # the command is held over each 50 ms period
    blocks = h.command[:n].reshape(-1, 50)
    assert np.all(blocks == blocks[:, :1])
    st = h.extra["solve_time_s"]
    assert st.shape == (n // 50,)
    # Recorded for benchmarks/bench_mpc.py; speed itself is never asserted in tests.
    assert np.all(st >= 0) and np.all(np.isfinite(st))


def test_measurement_noise_enters_the_rope_position(authors_histories):
    sig = SampledSignal(authors_histories["z_winch_moderate"], 0.1)
    noise = 1e-3 * np.random.default_rng(3).normal(size=20001)
    clean = make_mpc("mpc").run(loop_inputs(sig, WinchParams(), 1e-3, 20.0))
    noisy = make_mpc("mpc").run(loop_inputs(sig, WinchParams(), 1e-3, 20.0, noise=noise))
    assert not np.array_equal(clean.command[:50], noisy.command[:50])
    assert np.max(np.abs(clean.rope - noisy.rope)) < 0.05


def test_names_knowledge_and_config():
    assert set(CONFIGS) == {"mpc", "mpc-causal", "mpc-tuned"}
    for name in CONFIGS:
        c = make_mpc(name)
        assert c.name == name and c.control_dt == 0.05
    assert make_mpc("mpc").knowledge == "preview" and make_mpc("mpc").preview_s == pytest.approx(1.0)
    assert make_mpc("mpc-causal").knowledge == "causal" and make_mpc("mpc-causal").preview_s == 0.0
    assert make_mpc("mpc-tuned").knowledge == "preview"
    assert (PAPER.q, PAPER.p, PAPER.r, PAPER.Np, PAPER.Nc) == (7.0, 0.1, 0.01, 20, 4)
    assert PAPER.weights == (7.0, 0.1, 0.01) and not CAUSAL.preview
    assert dataclasses.replace(PAPER, squared_weights=True).weights == pytest.approx((49.0, 0.01, 1e-4))
    with pytest.raises(ValueError):
        make_mpc("mpc-unknown")
    with pytest.raises(ValueError):
        MPCConfig(Nc=30, Np=20)
    with pytest.raises(ValueError):
        MPCConfig(p=0.0, r=0.0)
    with pytest.raises(NotImplementedError):
        make_mpc("mpc").predict(np.zeros(4))
    with pytest.raises(ValueError):  # Ts must be a whole number of plant steps
        MPCController(MPCConfig(Ts=0.0505)).run(
            loop_inputs(SampledSignal(np.sin(np.arange(100) * 0.1), 0.1), WinchParams(), 1e-3, 1.0))
