"""RAO tables, eqs. 5-6 net heave, and the spectral record (SPEC section 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from ahc_env.sea import SEA_STATES, SampledSignal
from ahc_env.vessel import (
    CraneGeometry, RaoTable, expected_net_heave_rms, from_capytaine, read_rao_csv, simulate_vessel_motion,
    vessel_motion, write_rao_csv,
)

REFERENCE_RMS = {"slight": 0.0326, "moderate": 0.2667, "rough": 0.7243}  # reference README


@pytest.fixture(scope="module")
def reference_rao(reference_rao_path):
    return read_rao_csv(reference_rao_path)


def test_crane_lever_arms_match_spec():
    crane = CraneGeometry()
    assert crane.lever_y_m == pytest.approx(4.869, abs=5e-4)
    assert crane.lever_x_m == pytest.approx(-0.623, abs=5e-4)


@pytest.mark.parametrize("name", sorted(REFERENCE_RMS))
def test_reference_table_expected_rms(reference_rao, name):
    rms = expected_net_heave_rms(reference_rao, SEA_STATES[name], 135.0)
    assert rms == pytest.approx(REFERENCE_RMS[name], rel=0.01)


def test_pipeline_record_rms_and_psd_follow_the_transfer(reference_rao):
    sea = SEA_STATES["moderate"]
    motion = simulate_vessel_motion(sea, 135.0, 10000.0, np.random.default_rng(3), reference_rao)
    z = motion.net_heave.samples
    assert z.size == 100001
    expected = expected_net_heave_rms(reference_rao, sea, 135.0)
    assert float(np.sqrt(np.mean(z**2))) == pytest.approx(expected, rel=0.05)
    # eq. 6 holds sample by sample in the time domain too
    crane = CraneGeometry()
    np.testing.assert_allclose(
        z, motion.heave.samples + crane.lever_y_m * motion.roll.samples
        - crane.lever_x_m * motion.pitch.samples, atol=1e-12)


def test_authors_histories_have_our_transfer(reference_rao, authors_histories):
    # The authors' 10000 s net-heave records (their own pipeline) carry the variance that eq. 6
    # predicts from the reference RAOs with our signs and phase convention; flipping the roll
    # term's sign misses slight and moderate by over 10%.
    crane = CraneGeometry()
    for name in ("slight", "moderate", "rough"):
        z = authors_histories[f"z_winch_{name}"]
        f, pxx = signal.welch(z, fs=10.0, nperseg=8192)
        w, measured = 2 * np.pi * f, pxx / (2 * np.pi)
        h = reference_rao.transfer(w, 135.0)
        s = SEA_STATES[name].spectrum(w)
        ours = np.abs(crane.net_heave_transfer(h["heave"], h["roll"], h["pitch"])) ** 2 * s
        assert np.trapezoid(measured, w) / np.trapezoid(ours, w) == pytest.approx(1.0, abs=0.03)
        band = ours > 0.1 * ours.max()
        assert np.median(measured[band] / ours[band]) == pytest.approx(1.0, abs=0.25)
        if name != "rough":
            flipped = np.abs(crane.net_heave_transfer(h["heave"], -h["roll"], h["pitch"])) ** 2 * s
            assert abs(np.trapezoid(measured, w) / np.trapezoid(flipped, w) - 1) > 0.1


def test_same_seed_same_motion(reference_rao):
    a = simulate_vessel_motion(SEA_STATES["slight"], 135.0, 500.0, np.random.default_rng(9), reference_rao)
    b = simulate_vessel_motion(SEA_STATES["slight"], 135.0, 500.0, np.random.default_rng(9), reference_rao)
    assert np.array_equal(a.net_heave.samples, b.net_heave.samples)


def test_heading_interpolation_and_mirror(reference_rao):
    at135 = reference_rao.at_heading(135.0)
    at225 = reference_rao.at_heading(225.0)
    np.testing.assert_allclose(at135["heave"], at225["heave"], atol=1e-5)
    np.testing.assert_allclose(at135["roll"], -at225["roll"], atol=1e-5)
    mid = reference_rao.at_heading(157.5)
    np.testing.assert_allclose(mid["pitch"], 0.5 * (at135["pitch"] + reference_rao.at_heading(180.0)["pitch"]))
    # a table with 0-180 only reaches 270 through the mirror of 90
    half = RaoTable(reference_rao.omega_rad_s, reference_rao.heading_deg[:3], reference_rao.heave[:3],
                    reference_rao.roll[:3], reference_rao.pitch[:3])
    np.testing.assert_allclose(half.at_heading(270.0)["roll"], -half.at_heading(90.0)["roll"])
    with pytest.raises(ValueError, match="heading_deg"):
        RaoTable(reference_rao.omega_rad_s, [135.0], reference_rao.heave[1:2],
                 reference_rao.roll[1:2], reference_rao.pitch[1:2]).at_heading(90.0)


def test_csv_round_trip(tmp_path, reference_rao):
    path = tmp_path / "rao.csv"
    write_rao_csv(reference_rao, path, header="test table\nunits: m/m, rad/m")
    text = path.read_text()
    assert text.startswith("# test table")
    back = read_rao_csv(path)
    np.testing.assert_allclose(back.roll, reference_rao.roll, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(back.heading_deg, reference_rao.heading_deg)


def _write(tmp_path, body: str):
    path = tmp_path / "bad.csv"
    header = ("omega_rad_s,heading_deg,heave_re_m_per_m,heave_im_m_per_m,roll_re_rad_per_m,"
              "roll_im_rad_per_m,pitch_re_rad_per_m,pitch_im_rad_per_m\n")
    path.write_text(header + body)
    return path


@pytest.mark.parametrize(
    "body, word",
    [("0.1,90,1,0,nan,0,0,0\n0.2,90,1,0,0,0,0,0\n", "NaN"),
     ("0.2,90,1,0,0,0,0,0\n0.1,90,1,0,0,0,0,0\n", "increasing"),
     ("0.1,90,1,0,0,0,0,0\n0.2,90,1,0,0,0,0,0\n0.1,135,1,0,0,0,0,0\n", "same frequencies"),
     ("0.1,90,1,0,0,0,0\n0.2,90,1,0,0,0,0,0\n", "missing|non-numeric"),
     ("", "no data")],
)
def test_malformed_tables_raise(tmp_path, body, word):
    with pytest.raises(ValueError, match=word):
        read_rao_csv(_write(tmp_path, body))


def test_missing_columns_named(tmp_path):
    path = tmp_path / "cols.csv"
    path.write_text("omega_rad_s,heading_deg\n0.1,90\n")
    with pytest.raises(ValueError, match="heave_re_m_per_m"):
        read_rao_csv(path)


def test_rao_table_validation(reference_rao):
    w = reference_rao.omega_rad_s
    good = reference_rao.heave[:1]
    with pytest.raises(ValueError, match="omega_rad_s"):
        RaoTable(w[::-1], [90.0], good, good, good)
    with pytest.raises(ValueError, match="roll"):
        RaoTable(w, [90.0], good, good[:, :-1], good)
    with pytest.raises(ValueError, match="heading_deg"):
        RaoTable(w, [400.0], good, good, good)


def test_spectral_derivatives_and_between_sample_values():
    # A record built as the pipeline builds them: a trigonometric polynomial over the record.
    n, dt = 2001, 0.1
    t = np.arange(n) * dt
    w = 2 * np.pi * np.array([13, 40, 71]) / (n * dt)
    amp, ph = np.array([0.3, 0.2, 0.05]), np.array([0.1, 1.0, 2.0])
    sig = SampledSignal(np.cos(np.outer(t, w) + ph) @ amp, dt)
    tq = np.random.default_rng(1).uniform(0, t[-1], 500)
    for order in range(5):
        exact = (np.cos(np.outer(tq, w) + ph + order * np.pi / 2) * w**order) @ amp
        scale = float(np.sum(amp * w**order))
        assert np.max(np.abs(sig.evaluate(tq, order) - exact)) < 1e-7 * scale
    with pytest.raises(ValueError, match="inside the record"):
        sig.evaluate(t[-1] + 1.0)
    with pytest.raises(ValueError, match="order"):
        sig.evaluate(1.0, order=5)


def test_vessel_motion_rejects_bad_input(reference_rao):
    with pytest.raises(ValueError, match="wave_m"):
        vessel_motion(np.array([0.0, np.nan, 1.0, 2.0]), 0.1, reference_rao, 135.0)
    with pytest.raises(ValueError, match="dt_s"):
        vessel_motion(np.zeros(10), -0.1, reference_rao, 135.0)
    with pytest.raises(ValueError, match="boom_length_m"):
        CraneGeometry(boom_length_m=-1.0)
    assert math.isfinite(expected_net_heave_rms(reference_rao, SEA_STATES["rough"], 90.0))


def test_shipped_kcs_table_against_the_study_panel_code(reference_rao):
    from ahc_env.vessel import kcs_rao

    ours = kcs_rao()
    np.testing.assert_array_equal(ours.heading_deg, np.arange(0.0, 181.0, 15.0))
    assert ours.omega_rad_s.size >= 50
    assert ours.omega_rad_s[0] <= 0.03 + 1e-9 and ours.omega_rad_s[-1] >= 1.5 - 1e-9
    w = np.linspace(0.1, 0.7, 61)
    diff = np.abs(np.abs(ours.transfer(w, 135.0)["heave"]) - np.abs(reference_rao.transfer(w, 135.0)["heave"]))
    assert diff.max() <= 0.1
    tolerance = {"slight": 0.35, "moderate": 0.15, "rough": 0.15}
    for name, rel in tolerance.items():
        rms = expected_net_heave_rms(ours, SEA_STATES[name], 135.0)
        assert rms == pytest.approx(REFERENCE_RMS[name], rel=rel)


def test_capytaine_rao_conversion(reference_rao):
    xr = pytest.importorskip("xarray", reason="xarray comes with the optional 'hydro' extra (Capytaine)")
    # A Capytaine-shaped RAO: exp(-i w t) convention, wave_direction in rad, radiating_dof names.
    beta = np.radians(reference_rao.heading_deg[:3])
    values = np.stack([np.conj(getattr(reference_rao, dof)[:3]) for dof in ("heave", "roll", "pitch")], axis=-1)
    values = np.concatenate([np.zeros_like(values[..., :1]), values], axis=-1)  # plus a Surge column
    da = xr.DataArray(values.transpose(1, 0, 2), dims=("omega", "wave_direction", "radiating_dof"),
                      coords={"omega": reference_rao.omega_rad_s, "wave_direction": beta,
                              "radiating_dof": ["Surge", "Heave", "Roll", "Pitch"]})
    table = from_capytaine(da)
    np.testing.assert_allclose(table.heading_deg, reference_rao.heading_deg[:3])
    np.testing.assert_allclose(table.roll, reference_rao.roll[:3])
    np.testing.assert_allclose(table.heave, reference_rao.heave[:3])
    with pytest.raises(ValueError, match="Pitch"):
        from_capytaine(da.sel(radiating_dof=["Surge", "Heave", "Roll"]))
    with pytest.raises(ValueError, match="dims"):
        from_capytaine(da.isel(wave_direction=0))
