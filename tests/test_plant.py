"""Tests of the hydraulic winch plant (SPEC section 2; paper eqs. 7-15, Table 2)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ahc_env.plant import kernel
from ahc_env.plant import (
    WinchParams,
    discretize,
    simulate,
    state_space,
    step,
    step_inplace_nb,
)

P = WinchParams()
SS = state_space(P)
# Balancing scale of the kernel: dp is ~1e7 times the other states, so matrices are compared in
# coordinates x / scale, where every entry is O(1).
SCALE = discretize(P, 1e-3).scale


# ---------------------------------------------------------------------------------- model facts


def test_total_inertia():
    assert P.total_inertia_kg_m2 == pytest.approx(150.0 + 1000.0 * 0.5**2)


def test_markov_parameter_and_poles():
    A, B, C = SS.A, SS.B, SS.C
    assert C @ np.linalg.matrix_power(A, 3) @ B == pytest.approx(2106.0, rel=1e-3)
    for k in range(3):  # relative degree 4
        assert C @ np.linalg.matrix_power(A, k) @ B == 0.0
    poles = control.ss(A, B.reshape(4, 1), C.reshape(1, 4), 0).poles()
    expected = [0.0, -1.0, -12.5 + 41.42j, -12.5 - 41.42j]
    for e in expected:
        assert np.min(np.abs(poles - e)) < 0.01


def test_full_swash_steady_state():
    assert P.max_rope_speed_m_s == pytest.approx(1.125, rel=1e-12)
    x = simulate(P, np.zeros(4), np.full(600, 1.5), 0.05)[-1]
    assert x[0] == 1.0
    assert x[2] == pytest.approx(1.125, rel=1e-9)
    dp_expected = -P.viscous_friction * x[2] / (
        P.drum_radius_m * P.motor_displacement_m3 * P.gear_ratio * P.efficiency
    )
    assert x[1] == pytest.approx(dp_expected, rel=1e-9)
    assert x[1] == pytest.approx(-4.327e7, rel=1e-3)
    assert P.steady_pressure_at_full_swash_pa == pytest.approx(dp_expected, rel=1e-12)


# ------------------------------------------------------------------------ exact linear discretisation


@pytest.mark.parametrize("dt", [1e-3, 0.05, 0.37])
def test_linear_part_matches_control_c2d(dt):
    sys_c = control.ss(SS.A, np.stack([SS.B, SS.B_dist], axis=1), SS.C.reshape(1, 4), 0)
    sys_d = control.c2d(sys_c, dt, method="zoh")
    disc = discretize(P, dt)
    s = np.diag(SCALE)
    si = np.diag(1.0 / SCALE)
    np.testing.assert_allclose(si @ disc.Ad @ s, si @ sys_d.A @ s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(si @ disc.Gamma_u, si @ sys_d.B[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(si @ disc.Gamma_d, si @ sys_d.B[:, 1], rtol=0, atol=1e-12)


def test_coefficient_layout_names_match_the_model():
    # The kernel reads coef through the named layout; each name must address what it says.
    disc = discretize(P.with_overrides(relief_pressure_pa=4e7), 0.05)
    c = disc.coef
    assert c.size == kernel.COEF_SIZE and not c.flags.writeable
    assert c[kernel.A_DP_PER_XP] == SS.A[1, 0] and c[kernel.A_DP_PER_ZW_DOT] == SS.A[1, 2]
    assert (c[kernel.DT], c[kernel.TW], c[kernel.SWASH_LIMIT], c[kernel.RELIEF]) == (0.05, 1.0, 1.0, 4e7)
    np.testing.assert_array_equal(disc.a_modes[0], SS.A)
    np.testing.assert_array_equal(disc.b_modes[0], np.stack([SS.B, SS.B_dist], axis=1))
    for mode in range(kernel.N_MODES):
        held = [row for flag, row in ((kernel.MODE_SWASH_STOPPED, 0), (kernel.MODE_RELIEF_OPEN, 1))
                if mode & flag]
        for i in range(4):
            want_a = 0.0 if i in held else SS.A[i]
            np.testing.assert_array_equal(disc.a_modes[mode, i], want_a)
            for j in range(4):
                assert c[kernel.phi_at(mode, i, j)] == disc.phi[mode, i, j]
                assert c[kernel.a_at(mode, i, j)] == disc.a_modes[mode, i, j]
            for k in range(2):
                assert c[kernel.gam_at(mode, i, k)] == disc.gam[mode, i, k]
                assert c[kernel.b_at(mode, i, k)] == disc.b_modes[mode, i, k]
        # A held state does not move over a step.
        for i in held:
            np.testing.assert_array_equal(disc.phi[mode, i], np.eye(4)[i])
            np.testing.assert_array_equal(disc.gam[mode, i], 0.0)
    np.testing.assert_array_equal(disc.Gamma_u, disc.gam[0, :, 0])
    np.testing.assert_array_equal(disc.Gamma_d, disc.gam[0, :, 1])


def test_interior_step_is_linear_update():
    disc = discretize(P, 0.05)
    rng = np.random.default_rng(1)
    x = np.column_stack(
        [rng.uniform(-0.5, 0.5, 64), rng.normal(0, 1e7, 64), rng.normal(0, 0.5, 64), rng.normal(0, 1, 64)]
    )
    u = rng.uniform(-0.9, 0.9, 64)
    d = rng.normal(0, 0.1, 64)
    expected = x @ disc.Ad.T + np.outer(u, disc.Gamma_u) + np.outer(d, disc.Gamma_d)
    got = step(disc, x, u, d)
    np.testing.assert_allclose(got / SCALE, expected / SCALE, rtol=0, atol=1e-13)


# ------------------------------------------------------------- end stops against a reference ODE


HOLD_S = 0.05
HORIZON_S = 100.0


def _reference(params, x0, u_hold, d_hold):
    """States at the end of each hold, by solve_ivp with the swash angle solved analytically.

    Within a hold ``x_p(t) = u + (x_p0 - u) exp(-t/Tw)`` until it reaches a stop, then stays there;
    the integration is split at that instant so the kink does not cost accuracy.
    """
    tw, lim = params.swash_time_constant_s, params.swash_limit
    a = state_space(params).A
    atol = np.array([1e-5, 1e-13, 1e-13])
    out = [np.array(x0, dtype=float)]
    x = np.array(x0, dtype=float)
    for u, d in zip(u_hold, d_hold):
        xp0 = x[0]
        t_hit, stop = math.inf, None
        if u > lim and u + (xp0 - u) * math.exp(-HOLD_S / tw) > lim:
            t_hit, stop = tw * math.log((u - xp0) / (u - lim)), lim
        elif u < -lim and u + (xp0 - u) * math.exp(-HOLD_S / tw) < -lim:
            t_hit, stop = tw * math.log((xp0 - u) / (-lim - u)), -lim

        def rhs(t, y, xp_of_t):
            xp = xp_of_t(t)
            return [
                a[1, 0] * xp + a[1, 2] * y[1],
                a[2, 1] * y[0] + a[2, 2] * y[1] + d,
                y[1],
            ]

        def free(t):
            return u + (xp0 - u) * math.exp(-t / tw)

        y = x[1:]
        t_split = min(t_hit, HOLD_S)
        if t_split > 0:
            y = solve_ivp(rhs, (0, t_split), y, args=(free,), method="DOP853", rtol=1e-10, atol=atol).y[:, -1]
        if stop is not None:
            if HOLD_S - t_split > 0:
                y = solve_ivp(
                    rhs, (t_split, HOLD_S), y, args=(lambda t: stop,), method="DOP853", rtol=1e-10, atol=atol
                ).y[:, -1]
            xp_end = stop
        else:
            xp_end = free(HOLD_S)
        x = np.concatenate([[xp_end], y])
        out.append(x)
    return np.array(out)


@pytest.fixture(scope="module")
def saturating_case():
    rng = np.random.default_rng(2024)
    n = int(round(HORIZON_S / HOLD_S))
    # Uniform [-3, 3] noise alone averages out through the 1 s swash lag; a slow swing on top
    # drives the swash onto both stops and back.
    t = np.arange(n) * HOLD_S
    u = np.clip(2.5 * np.sin(2 * np.pi * t / 9.0) + rng.uniform(-3.0, 3.0, n), -3.0, 3.0)
    d = rng.uniform(-2.0, 2.0, n)
    ref = _reference(P, np.zeros(4), u, np.zeros(n))
    ref_d = _reference(P, np.zeros(4), u, d)
    return u, d, ref, ref_d


@pytest.mark.parametrize("with_disturbance", [False, True])
@pytest.mark.parametrize("dt", [HOLD_S, 1e-3])
def test_end_stops_match_solve_ivp(saturating_case, dt, with_disturbance):
    u, d, ref, ref_d = saturating_case
    if not with_disturbance:
        d, target = np.zeros_like(d), ref
    else:
        target = ref_d
        assert np.max(np.abs(ref_d[:, 3] - ref[:, 3])) > 1e-3  # the disturbance is felt
    sub = int(round(HOLD_S / dt))
    states = simulate(P, np.zeros(4), np.repeat(u, sub), dt, np.repeat(d, sub))[::sub]
    at_stop = np.abs(target[:, 0]) == 1.0
    assert 0.2 < at_stop.mean() < 0.9  # the case really exercises both stops and the interior
    assert np.all(np.abs(states[:, 0]) <= 1.0)
    assert np.max(np.abs(states[:, 3] - target[:, 3])) < 1e-6
    assert np.max(np.abs(states[:, 2] - target[:, 2])) < 1e-6
    assert np.max(np.abs(states[:, 0] - target[:, 0])) < 1e-9


def test_hit_step_cases():
    """One step per case of the end-stop logic, against the reference."""
    disc = discretize(P, HOLD_S)
    cases = [
        ([0.5, 0.0, 0.0, 0.0], 0.9),  # interior, no hit
        ([0.99, 0.0, 0.3, 0.0], 3.0),  # interior, hits +1 within the step
        ([-0.99, 1e6, -0.3, 0.0], -3.0),  # interior, hits -1 within the step
        ([1.0, -4e7, 1.0, 2.0], 2.0),  # at +1, pushed outward: whole step on the stop
        ([1.0, -4e7, 1.0, 2.0], 0.2),  # at +1, pulled inward: leaves at once
        ([-1.0, 4e7, -1.0, 2.0], -1.0 - 1e-9),  # at -1, pushed outward by a hair
    ]
    for x0, u in cases:
        got = step(disc, x0, u)
        ref = _reference(P, x0, [u], [0.0])[-1]
        np.testing.assert_allclose(got / SCALE, ref / SCALE, rtol=0, atol=1e-10, err_msg=str((x0, u)))
    assert step(disc, [1.0, -4e7, 1.0, 2.0], 2.0)[0] == 1.0
    assert step(disc, [1.0, -4e7, 1.0, 2.0], 0.2)[0] < 1.0


def test_state_beyond_stop_is_projected():
    disc = discretize(P, 0.01)
    np.testing.assert_array_equal(step(disc, [1.5, 0, 0, 0], 2.0), step(disc, [1.0, 0, 0, 0], 2.0))


# ------------------------------------------------------------------ batch, kernel, properties


def _random_states(rng, n):
    return np.column_stack(
        [rng.uniform(-1, 1, n), rng.normal(0, 2e7, n), rng.normal(0, 0.7, n), rng.normal(0, 2, n)]
    )


def test_batched_step_equals_per_row():
    disc = discretize(P, 1e-3)
    rng = np.random.default_rng(7)
    x = _random_states(rng, 200)
    x[:50, 0] = np.sign(x[:50, 0])  # some on the stops
    x[50:100, 0] = 0.999 * np.sign(x[50:100, 0])  # some that reach them within the step
    u = rng.uniform(-5, 5, 200)
    d = rng.normal(0, 1, 200)
    batched = step(disc, x, u, d)
    rows = np.array([step(disc, x[i], u[i], d[i]) for i in range(200)])
    np.testing.assert_array_equal(batched, rows)
    assert batched is not x and not np.shares_memory(batched, x)
    # scalar u and d broadcast over the batch
    np.testing.assert_array_equal(step(disc, x, 0.3), step(disc, x, np.full(200, 0.3), np.zeros(200)))


def test_numba_kernel_matches_step():
    disc = discretize(P, 0.01)
    args = disc.kernel_args()
    rng = np.random.default_rng(11)
    t = np.arange(2000) * 0.01
    us = 2.5 * np.sin(2 * np.pi * t / 6.0) + rng.uniform(-2, 2, 2000)
    x = np.zeros(4)
    xs = np.zeros(4)
    stops = 0
    for u, d in zip(us, rng.normal(0, 0.5, 2000)):
        step_inplace_nb(x, u, d, *args)
        xs = step(disc, xs, u, d)
        np.testing.assert_array_equal(x, xs)  # one implementation: bit-identical
        stops += abs(x[0]) == 1.0
    assert stops > 100


@settings(max_examples=60, deadline=None)
@given(
    u=st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=30),
    xp0=st.floats(-1.0, 1.0),
    dt=st.sampled_from([1e-3, 0.05, 0.37]),
)
def test_swash_stays_within_limits(u, xp0, dt):
    states = simulate(P, [xp0, 0.0, 0.0, 0.0], u, dt)
    assert np.all(np.isfinite(states))
    assert np.all(np.abs(states[:, 0]) <= P.swash_limit)


def test_relief_valve_limits_pressure_and_speed():
    p = P.with_overrides(relief_pressure_pa=4e7)
    x = simulate(p, np.zeros(4), np.ones(20000), 1e-3)
    assert np.all(np.abs(x[:, 1]) <= 4e7)
    assert x[-1, 1] == -4e7
    assert x[-1, 2] == pytest.approx(p.max_rope_speed_m_s, rel=1e-6)
    assert p.max_rope_speed_m_s == pytest.approx(1.04, rel=1e-9)
    # the valve closes when the flow reverses, and the opposite one opens
    y = simulate(p, x[-1], np.full(20000, -1.5), 1e-3)
    assert np.any(y[:, 1] > -4e7)
    assert y[-1, 1] == 4e7
    assert y[-1, 2] == pytest.approx(-1.04, rel=1e-6)


# ------------------------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "field, value",
    [
        ("bulk_modulus_pa", -1.8e9),
        ("efficiency", 1.2),
        ("efficiency", 0.0),
        ("line_volume_m3", float("nan")),
        ("drum_radius_m", float("inf")),
        ("swash_limit", 0.0),
        ("relief_pressure_pa", -4e7),
        ("payload_mass_kg", "heavy"),
    ],
)
def test_bad_params_raise(field, value):
    with pytest.raises(ValueError, match=field):
        WinchParams(**{field: value})
    with pytest.raises(ValueError, match=field):
        P.with_overrides(**{field: value})


def test_unknown_override_lists_fields():
    with pytest.raises(ValueError, match="bulk_modulus_pa"):
        P.with_overrides(bulk_modulus=1e9)
    assert P.with_overrides(payload_mass_kg=2000).total_inertia_kg_m2 == pytest.approx(650.0)


def test_bad_inputs_raise():
    disc = discretize(P, 1e-3)
    with pytest.raises(ValueError, match="u"):
        step(disc, np.zeros(4), float("nan"))
    with pytest.raises(ValueError, match="d"):
        step(disc, np.zeros(4), 0.0, float("inf"))
    with pytest.raises(ValueError, match="x"):
        step(disc, np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="x"):
        step(disc, np.zeros((2, 5)), 0.0)
    with pytest.raises(ValueError, match="u"):
        step(disc, np.zeros((2, 4)), np.zeros(3))
    with pytest.raises(ValueError, match="u"):
        step(disc, np.zeros(4), np.zeros(2))
    with pytest.raises(ValueError, match="dt_s"):
        discretize(P, 0.0)
    with pytest.raises(ValueError, match="dt_s"):
        discretize(P, float("nan"))
