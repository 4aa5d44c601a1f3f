"""Tests of the KCS-like hull geometry (pure numpy) and a tiny Capytaine solve."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

try:
    import ahc_env  # noqa: F401
except ImportError:  # running plain ``pytest`` without the repo root on sys.path
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from ahc_env.vessel.hydro import kcs_hull as kh  # noqa: E402

P = kh.DEFAULT_KCS
DISPLACEMENT_M3 = 52030.0
LCB_M = -3.404


def test_main_dimensions() -> None:
    assert P.lpp == 230.0 and P.lwl == 232.5 and P.beam == 32.0
    assert P.draft == 10.8 and P.depth == 19.0
    x = np.linspace(P.x_transom, P.x_stem, 2001)
    b = kh.waterline_half_breadth(P, x)
    assert np.isclose(2.0 * b.max(), P.beam)
    assert np.isclose(P.x_stem - P.x_transom, P.lwl)
    assert np.isclose(kh.local_draft(P, np.array([0.0]))[0], P.draft)
    # transom: nonzero beam and immersion; stem: zero beam
    assert b[0] > 0.25 * P.beam and b[-1] == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < kh.local_draft(P, np.array([P.x_transom]))[0] < P.draft


def test_displacement_and_lcb() -> None:
    v = kh.displacement(P)
    assert abs(v / DISPLACEMENT_M3 - 1.0) < 0.01
    xb, zb = kh.centre_of_buoyancy(P)
    assert abs(xb - LCB_M) < 1.0
    assert -P.draft < zb < 0.0


def test_form_coefficients() -> None:
    c = kh.form_coefficients(P)
    assert abs(c["cb"] - 0.65) < 0.01
    assert abs(c["cm"] - 0.985) < 0.01
    assert 0.75 < c["cwp"] < 0.9
    w = kh.waterplane_properties(P)
    assert w["area"] == pytest.approx(c["cwp"] * P.lwl * P.beam)
    assert w["x_f"] < 0.0  # fuller aft waterplane


def test_panel_mesh_consistent_with_analytic_volume() -> None:
    v_full, f_full = kh.hull_panels(P, n_x=48, n_girth=10, n_transom=3)
    v_half, f_half = kh.hull_panels(P, n_x=48, n_girth=10, n_transom=3, half=True)
    assert f_full.shape[1] == 4 and np.all(v_full[:, 2] <= 1e-9)
    vol = kh.panel_mesh_volume(v_full, f_full)
    assert abs(vol / kh.displacement(P) - 1.0) < 0.01
    assert kh.panel_mesh_volume(v_half, f_half) == pytest.approx(0.5 * vol, rel=1e-6)
    assert np.all(v_half[:, 1] >= -1e-9)
    area = kh.panel_mesh_area(v_full, f_full)
    assert 8500.0 < area < 10500.0  # KCS wetted surface ~9.4e3 m^2


@pytest.mark.hydro
def test_tiny_capytaine_solve_heave_tends_to_one() -> None:
    pytest.importorskip("capytaine", reason="capytaine (BEM) not installed")
    from ahc_env.vessel.hydro import compute_kcs_rao as ck

    res = ck.solve(
        omegas=[0.05, 0.6, 1.2],
        headings_deg=[135.0, 180.0],
        mesh_resolution=ck.MESH_PRESETS["coarse"],
    )
    rao = res["rao"]
    assert rao.shape == (2, 3, 6)
    assert np.all(np.isfinite(rao))
    assert abs(rao[:, 0, 2] - 1.0).max() < 0.02
    # exp(+i w t) convention: pitch -> +i k cos(heading) = -i k in head seas
    k = 0.05**2 / ck.G
    assert rao[1, 0, 4].imag == pytest.approx(-k, rel=0.2)
    assert rao[1, :, 3] == pytest.approx(0.0)
