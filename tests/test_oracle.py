"""The physical-limit oracle (baselines/oracle.py, SPEC section 5)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from ahc_env.metrics import score
from ahc_env.plant import WinchParams, discretize, step_inplace_nb
from ahc_env.sea import SampledSignal
from baselines.base import COMMAND_LIMIT, loop_inputs
from baselines.oracle import OracleConfig, OracleController

SHORT_S = 200.0
WINDOW = (60.0, SHORT_S)


@numba.njit(cache=True)
def _pd_loop(r, d, kp, kd, tf, limit, h, rope, swash, command, *kernel_args):
    # Continuous PD C(s) = Kp + Kd s / (Tf s + 1) on e = r - zw, at the plant step, exact
    # first-order filter; output clipped like every baseline's.
    x = np.zeros(4)
    f = r[0]
    a = 1.0 - np.exp(-h / tf)
    rope[0] = 0.0
    swash[0] = 0.0
    for i in range(d.shape[0]):
        e = r[i] - x[3]
        u = kp * e + kd * (e - f) / tf
        f += a * (e - f)
        u = min(max(u, -limit), limit)
        command[i] = u
        step_inplace_nb(x, u, d[i], *kernel_args)
        rope[i + 1] = x[3]
        swash[i + 1] = x[0]
    command[d.shape[0]] = command[d.shape[0] - 1]


def _pd(inputs):
    n = inputs.n_steps
    rope, swash, command = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    disc = discretize(inputs.plant, inputs.dt_s)
    _pd_loop(inputs.reference[0], inputs.disturbance, 5.86, 5.46, 0.03, COMMAND_LIMIT, inputs.dt_s,
             rope, swash, command, *disc.kernel_args())
    return rope, swash, command


def _inputs(authors_histories, sea, duration=SHORT_S, start_s=0.0, **kw):
    k = int(round(start_s / 0.1))
    z = SampledSignal(authors_histories[f"z_winch_{sea}"][k:], 0.1)
    return loop_inputs(z, WinchParams(), 1e-3, duration, **kw)


@pytest.fixture(scope="module")
def short_runs(authors_histories):
    out = {}
    # The rough record from 200 s on: its swash bound binds near 300 s (100 s into the run).
    for sea, start in (("moderate", 0.0), ("rough", 200.0)):
        inputs = _inputs(authors_histories, sea, start_s=start)
        oracle = OracleController()
        history = oracle.run(inputs)
        out[sea] = (inputs, oracle, history, oracle.last_solution)
    return out


def _score(inputs, rope, command, swash):
    return score(inputs.t_s, inputs.z_winch, rope, command, swash, window_s=WINDOW)


@pytest.mark.parametrize("sea", ["moderate", "rough"])
def test_oracle_beats_pd_respects_limits_and_model_is_exact(short_runs, sea):
    inputs, oracle, h, sol = short_runs[sea]
    assert "Solved" in sol.status
    assert sol.window_s == WINDOW  # the 60-1060 s window clipped to the 200 s record
    n = inputs.n_steps
    for a in (h.t_s, h.rope, h.command, h.swash):
        assert a.shape == (n + 1,)
    assert oracle.name == "oracle" and oracle.knowledge == "oracle" and oracle.control_dt == 0.05
    # Held at 20 Hz, within the limits; the plant never leaves the stops' range.
    u = h.command[:n].reshape(-1, 50)
    assert np.all(u == u[:, :1])
    assert np.max(np.abs(h.command)) <= COMMAND_LIMIT
    assert np.max(np.abs(h.swash)) <= inputs.plant.swash_limit
    # The QP's payload is the plant's: the linear model is exact on feasible sequences.
    np.testing.assert_allclose(sol.payload, h.payload, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h.extra["qp_payload"], h.payload, rtol=0, atol=1e-9)
    # The metric's rms ratio is the QP's objective (same quadrature: every plant instant).
    s_or = _score(inputs, h.rope, h.command, h.swash)
    ratio = s_or.rms_compensated_m / s_or.rms_uncompensated_m
    assert ratio**2 == pytest.approx(sol.tracking, rel=1e-6, abs=1e-16)
    # Better than a feedback controller.
    rope, swash, command = _pd(inputs)
    s_pd = _score(inputs, rope, command, swash)
    assert s_or.heave_compensation_pct >= s_pd.heave_compensation_pct
    assert s_or.heave_compensation_pct > 97.0


def _feasible_sequences(oracle, inputs, n_ctrl, rng, sol):
    """Feasible held sequences under the QP's model: zero, random ones and the PD's, scaled."""
    lim = inputs.plant.swash_limit
    seqs = [np.zeros(n_ctrl)]
    _, _, command = _pd(inputs)
    pd_held = command[: inputs.n_steps].reshape(-1, 50).mean(axis=1)
    for base in [pd_held] + [sol.command + 0.3 * rng.standard_normal(n_ctrl) for _ in range(3)]:
        xp = np.max(np.abs(oracle.evaluate(inputs, base)["swash"]))
        seqs.append(base * min(1.0, lim / xp, COMMAND_LIMIT / np.max(np.abs(base))))
    return seqs


@pytest.mark.parametrize("sea", ["moderate", "rough"])
def test_optimality_along_feasible_directions(short_runs, sea):
    inputs, oracle, h, sol = short_runs[sea]
    rng = np.random.default_rng(7)
    n_ctrl = sol.command.size
    assert n_ctrl == oracle.n_control_steps(inputs) == 4000
    j0 = oracle.evaluate(inputs, sol.command)["objective"]
    assert j0 == pytest.approx(sol.objective, rel=1e-12)
    tol = 1e-9 * j0 + 1e-15
    for uf in _feasible_sequences(oracle, inputs, n_ctrl, rng, sol):
        ev = oracle.evaluate(inputs, uf)
        assert np.max(np.abs(ev["swash"])) <= inputs.plant.swash_limit + 1e-12
        # The oracle is no worse than any feasible sequence under the same quadrature ...
        assert ev["objective"] >= j0 - tol
        # ... nor anywhere on the segment towards it (a feasible direction, by convexity).
        for t in (1e-4, 1e-3, 1e-2, 0.1, 0.5):
            assert oracle.evaluate(inputs, sol.command + t * (uf - sol.command))["objective"] >= j0 - tol


def test_stationary_in_the_interior(short_runs):
    # Moderate sea: no bound is active, so the gradient vanishes in every direction.
    inputs, oracle, h, sol = short_runs["moderate"]
    assert np.max(np.abs(sol.states[:, 0])) < 0.9
    rng = np.random.default_rng(3)
    j0 = sol.objective
    for _ in range(3):
        d = rng.standard_normal(sol.command.size)
        d *= 1e-4 / np.sqrt(np.mean(d * d))
        jp = oracle.evaluate(inputs, sol.command + d)["objective"]
        jm = oracle.evaluate(inputs, sol.command - d)["objective"]
        curvature = 0.5 * (jp + jm) - j0
        slope = 0.5 * (jp - jm)
        assert jp >= j0 and jm >= j0
        assert curvature > 0
        assert abs(slope) <= 1e-3 * curvature


def test_rough_sea_hits_the_swash_bound(short_runs):
    inputs, oracle, h, sol = short_runs["rough"]
    assert np.max(np.abs(sol.states[:, 0])) == pytest.approx(1.0, abs=1e-6)
    assert 0.0 < float(h.extra["swash_at_bound_fraction"]) < 0.2


def test_disturbance_is_known_and_modelled_exactly(authors_histories):
    n = int(round(100.02 / 1e-3))  # also a partial last control step
    t = np.arange(n) * 1e-3
    d = 0.03 * np.sin(0.3 * t) + 0.02 * np.sin(0.11 * t + 1.0)
    inputs = _inputs(authors_histories, "moderate", 100.02, disturbance=d)
    oracle = OracleController()
    h = oracle.run(inputs)
    sol = oracle.last_solution
    assert sol.command.size == 2001 and sol.window_s == (60.0, 100.02)
    np.testing.assert_allclose(sol.payload, h.payload, rtol=0, atol=1e-9)
    s = score(h.t_s, h.z_winch, h.rope, h.command, h.swash, window_s=sol.window_s)
    assert s.heave_compensation_pct > 99.9


def test_refusals(authors_histories):
    with pytest.raises(ValueError, match="ends before"):
        OracleController().run(_inputs(authors_histories, "slight", 50.0))
    z = SampledSignal(authors_histories["z_winch_slight"], 0.1)
    relief = loop_inputs(z, WinchParams(relief_pressure_pa=4e7), 1e-3, 80.0)
    with pytest.raises(ValueError, match="relief"):
        OracleController().run(relief)
    with pytest.raises(ValueError):
        OracleController(OracleConfig(control_dt=0.0123)).run(_inputs(authors_histories, "slight", 80.0))
    for bad in ({"window_s": (10.0, 5.0)}, {"quadrature_stride": 0}, {"tol": -1.0}, {"swash_margin": -1.0}):
        with pytest.raises(ValueError):
            OracleConfig(**bad)


@pytest.mark.slow
def test_physical_limit_on_the_authors_histories(authors_histories):
    """SPEC section 5: slight 99.97, moderate 99.98, rough 97.8% (within 0.1 point)."""
    target = {"slight": 99.97, "moderate": 99.98, "rough": 97.8}
    for sea, want in target.items():
        inputs = _inputs(authors_histories, sea, 1060.0)
        oracle = OracleController()
        h = oracle.run(inputs)
        sol = oracle.last_solution
        assert "Solved" in sol.status
        s = score(h.t_s, h.z_winch, h.rope, h.command, h.swash)
        assert abs(s.heave_compensation_pct - want) <= 0.1, (sea, s.heave_compensation_pct)
        np.testing.assert_allclose(sol.payload, h.payload, rtol=0, atol=1e-8)
        if sea == "rough":  # the end stops bind about 1.2% of the time
            assert float(h.extra["swash_at_bound_fraction"]) == pytest.approx(0.012, abs=0.002)
