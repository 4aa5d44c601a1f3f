"""Wave spectra, random-phase synthesis and band-limited noise (paper eqs. 1-4, SPEC 1 and 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from ahc_env.sea import (
    PAPER_NOISE, SEA_STATES, FlatBand, SeaState, draw_components, jonswap, pierson_moskowitz,
    sea_state_from, synthesize_elevation,
)
from ahc_env.sea.spectra import spectral_moment

W = np.linspace(1e-3, 40.0, 400001)


@pytest.mark.parametrize("name", sorted(SEA_STATES))
def test_pm_significant_height(name):
    sea = SEA_STATES[name]
    m0 = spectral_moment(W, pierson_moskowitz(W, sea.hs_m, sea.tp_s))
    assert 4 * math.sqrt(m0) == pytest.approx(sea.hs_m, rel=1e-3)


def test_pm_peak_at_tp():
    w = np.linspace(0.2, 2.0, 180001)
    s = pierson_moskowitz(w, 4.0, 9.0)
    assert w[np.argmax(s)] == pytest.approx(2 * np.pi / 9.0, rel=1e-4)


@pytest.mark.parametrize("gamma", [1.0, 2.0, 3.3, 7.0])
def test_jonswap_keeps_hs_and_sharpens_peak(gamma):
    s = jonswap(W, 4.0, 9.0, gamma)
    assert 4 * math.sqrt(spectral_moment(W, s)) == pytest.approx(4.0, rel=1e-3)
    wp = 2 * np.pi / 9.0
    peak_ratio = np.interp(wp, W, s) / np.interp(wp, W, pierson_moskowitz(W, 4.0, 9.0))
    assert peak_ratio >= 1.0 - 1e-9 and (gamma == 1.0) == (abs(peak_ratio - 1) < 1e-9)


def test_jonswap_gamma_one_is_pm_exactly():
    np.testing.assert_array_equal(jonswap(W, 3.0, 8.0, 1.0), pierson_moskowitz(W, 3.0, 8.0))


def _paper_components(seed: int, sea: str = "moderate"):
    return draw_components(SEA_STATES[sea], 10000.0, np.random.default_rng(seed), 100001)


def test_paper_record_equals_direct_sum():
    comps = _paper_components(7)
    eta = synthesize_elevation(comps, 0.1)
    assert eta.shape == (100001,)
    rng = np.random.default_rng(0)
    idx = np.unique(np.r_[0, 1, 2, 50000, 99999, 100000, rng.integers(0, 100001, 200)])
    np.testing.assert_allclose(eta[idx], comps.direct_sum(idx * 0.1), rtol=0, atol=1e-9)


def test_synthesis_on_a_coarse_grid_with_folded_components():
    # More components than grid steps: frequencies above the grid fold (alias) exactly as the
    # direct sum does.
    comps = draw_components(SEA_STATES["slight"], 200.0, np.random.default_rng(3), 5000)
    eta = synthesize_elevation(comps, 0.5)
    t = np.arange(eta.size) * 0.5
    np.testing.assert_allclose(eta, comps.direct_sum(t), rtol=0, atol=1e-9)


def test_components_follow_eqs_2_and_3():
    comps = _paper_components(1)
    dw = 2 * np.pi / 10000.0
    n = np.arange(1, 100002)
    jitter = comps.omega_rad_s / dw - n
    assert np.all(np.abs(jitter) <= 0.5) and abs(jitter.mean()) < 0.01
    np.testing.assert_allclose(comps.amplitude_m, np.sqrt(2 * SEA_STATES["moderate"].spectrum(n * dw) * dw))
    assert np.all((comps.phase_rad >= -np.pi) & (comps.phase_rad < np.pi))


def test_same_seed_same_record_bit_for_bit_and_seeds_differ():
    a = synthesize_elevation(_paper_components(11), 0.1)
    b = synthesize_elevation(_paper_components(11), 0.1)
    c = synthesize_elevation(_paper_components(12), 0.1)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("name", sorted(SEA_STATES))
def test_record_welch_psd_follows_spectrum(name):
    sea = SEA_STATES[name]
    eta = synthesize_elevation(_paper_components(5, name), 0.1)
    f, pxx = signal.welch(eta, fs=10.0, nperseg=4096)
    w, s_est = 2 * np.pi * f, pxx / (2 * np.pi)  # one-sided per Hz -> per rad/s
    assert 4 * math.sqrt(spectral_moment(w, s_est)) == pytest.approx(sea.hs_m, rel=0.05)
    band = (sea.spectrum(w) > 0.2 * sea.spectrum(np.array([2 * np.pi / sea.tp_s]))[0])
    ratio = s_est[band] / sea.spectrum(w[band])
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)
    assert np.all((ratio > 0.5) & (ratio < 1.6))


@pytest.mark.parametrize(
    "kwargs, word",
    [({"hs_m": 0.0, "tp_s": 9}, "hs_m"), ({"hs_m": -1, "tp_s": 9}, "hs_m"),
     ({"hs_m": 4, "tp_s": 0}, "tp_s"), ({"hs_m": 4, "tp_s": -2}, "tp_s"),
     ({"hs_m": float("nan"), "tp_s": 9}, "hs_m"), ({"hs_m": 4, "tp_s": 9, "gamma": 0.5}, "gamma")],
)
def test_bad_sea_state_raises(kwargs, word):
    with pytest.raises(ValueError, match=word):
        SeaState(**kwargs)


def test_bad_names_and_records_raise():
    with pytest.raises(ValueError, match=r"slight.*moderate.*rough|moderate.*rough.*slight"):
        sea_state_from("stormy")
    with pytest.raises(ValueError, match="Hs and Tp"):
        sea_state_from({"Hs": 2.0})
    assert sea_state_from({"Hs": 2.0, "Tp": 7.0}) == SeaState(2.0, 7.0)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="duration_s"):
        draw_components(SEA_STATES["slight"], -5.0, rng, 10)
    with pytest.raises(ValueError, match="n_components"):
        draw_components(SEA_STATES["slight"], 100.0, rng, 0)
    comps = draw_components(SEA_STATES["slight"], 100.0, rng, 100)
    with pytest.raises(ValueError, match="dt_s"):
        synthesize_elevation(comps, 0.0)
    with pytest.raises(ValueError, match="whole number"):
        synthesize_elevation(comps, 0.3)


def test_flat_band_noise_variance_psd_and_rate():
    band = PAPER_NOISE["high"]
    x = band.sample(1500.0, 0.01, np.random.default_rng(2))
    assert x.size == 150001
    assert x.var() == pytest.approx(band.variance, rel=0.01)
    f, pxx = signal.welch(x, fs=100.0, nperseg=8192)
    w, s_est = 2 * np.pi * f, pxx / (2 * np.pi)
    inside = (w > 5) & (w < 45)
    outside = (w < 2) | (w > 60)
    assert np.median(s_est[inside]) == pytest.approx(band.density, rel=0.1)
    assert np.all(s_est[outside] < 0.05 * band.density)


def test_flat_band_reproducible_and_validated():
    band = FlatBand(1e-3, 0.0, 0.5)
    a = band.sample(100.0, 0.01, np.random.default_rng(4))
    b = band.sample(100.0, 0.01, np.random.default_rng(4))
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="Nyquist"):
        PAPER_NOISE["low"].sample(100.0, 0.1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="omega_low_rad_s"):
        FlatBand(1e-3, 2.0, 1.0)
    with pytest.raises(ValueError, match="density"):
        FlatBand(-1.0, 0.0, 1.0)
