"""Short-crested seas: the cos-2s spreading, its variance, and its long-crested limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode
from ahc_env.sea.spectra import SEA_STATES, spectral_moment
from ahc_env.sea.spreading import cos2s_density, cos2s_normalisation, direction_bins, draw_directions
from ahc_env.vessel import expected_net_heave_rms, kcs_rao, simulate_vessel_motion
from ahc_env.vessel.motion import expected_short_crested_rms, vessel_motion

SEA = SEA_STATES["moderate"]


@pytest.mark.parametrize("s", [0.5, 1.0, 2.0, 10.0, 75.0, 1e4])
def test_cos2s_is_normalised_exactly(s):
    total = quad(lambda t: cos2s_density(t, s), -math.pi, math.pi, points=[0.0], limit=400, epsabs=1e-13)[0]
    assert total == pytest.approx(1.0, abs=1e-9)
    # Integer s has the textbook constant (2s)!! / (2 pi (2s - 1)!!); s = 1: 1 / pi.
    if s == 1.0:
        assert cos2s_normalisation(s) == pytest.approx(1 / math.pi, rel=1e-14)


@pytest.mark.parametrize("s", [1.0, 10.0, 75.0])
def test_direction_bins_and_draws_have_the_analytic_mean_cosine(s):
    # For D ~ cos^2s(theta / 2): E[cos theta] = s / (s + 1).
    centres, p = direction_bins(s)
    assert np.sum(p * np.cos(np.radians(centres))) == pytest.approx(s / (s + 1), abs=2e-5)
    draws = draw_directions(400000, s, np.random.default_rng(3))
    assert np.mean(np.cos(np.radians(draws))) == pytest.approx(s / (s + 1), abs=4e-3)
    assert abs(np.mean(draws)) < 0.5  # symmetric about the mean direction


def test_spreading_preserves_the_elevation_and_its_variance():
    rao = kcs_rao()
    long = simulate_vessel_motion(SEA, 135.0, 2000.0, np.random.default_rng(5), rao, 0.1)
    short = simulate_vessel_motion(SEA, 135.0, 2000.0, np.random.default_rng(5), rao, 0.1, spreading_s=10.0)
    # Each component keeps its amplitude and phase; its frequency is synthesised on the record's
    # grid (eq. 3's jitter removed), so the record wraps without a jump, as a SampledSignal's
    # periodic interpolation assumes: no glitch in the derivatives at t = 0...
    assert abs(short.wave.samples[-1] - short.wave.samples[0]) > 0  # ...periodic over K + 1 samples
    assert abs(long.wave.samples[-1] - long.wave.samples[0]) > 0.1  # the exact jittered sum does not wrap
    t = np.arange(0.0, 200.0, 0.05)
    for signal in (short.net_heave, short.heave, short.roll):
        for order in (1, 2):
            values = signal.evaluate(t, order)
            assert np.max(np.abs(values[:20])) < 4 * np.std(values)
    np.testing.assert_allclose(np.var(short.wave.samples), np.var(long.wave.samples), rtol=0.02)
    w = np.linspace(1e-3, 6.0, 200001)
    assert np.var(short.wave.samples) == pytest.approx(spectral_moment(w, SEA.spectrum(w)), rel=0.1)
    # ...while the motions follow the directional spectrum's expectation.
    rms = [np.std(simulate_vessel_motion(SEA, 135.0, 2000.0, np.random.default_rng(k), rao, 0.1,
                                         spreading_s=10.0).net_heave.samples) for k in range(4)]
    assert math.sqrt(np.mean(np.square(rms))) == pytest.approx(expected_short_crested_rms(rao, SEA, 135.0, 10.0), rel=0.1)
    assert expected_short_crested_rms(rao, SEA, 135.0, 10.0) > 1.3 * expected_net_heave_rms(rao, SEA, 135.0)


def test_reduces_to_long_crested_as_s_grows():
    rao = kcs_rao()
    long_rms = expected_net_heave_rms(rao, SEA, 135.0, n_points=4001)
    gaps = [abs(expected_short_crested_rms(rao, SEA, 135.0, s) - long_rms) for s in (10.0, 100.0, 1e3, 1e4, 1e7)]
    assert all(a > b for a, b in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-6 * long_rms
    long = simulate_vessel_motion(SEA, 135.0, 1000.0, np.random.default_rng(2), rao, 0.1)
    narrow = simulate_vessel_motion(SEA, 135.0, 1000.0, np.random.default_rng(2), rao, 0.1, spreading_s=1e7)
    # The spread sea is synthesised on the record's frequency grid (so that it wraps), its
    # transfers taken at the jittered frequencies: with s -> infinity it is the long-crested FFT
    # route (RAOs at the grid's frequencies) applied to its own elevation, to the RAOs' change
    # over half a frequency bin.
    via_fft = vessel_motion(narrow.wave.samples, 0.1, rao, 135.0)
    diff = narrow.net_heave.samples - via_fft.net_heave.samples
    assert np.std(diff) < 0.03 * np.std(via_fft.net_heave.samples)
    assert np.std(narrow.net_heave.samples) == pytest.approx(np.std(long.net_heave.samples), rel=0.15)


def test_env_option_keeps_the_default_and_changes_only_the_sea():
    seed = 17
    base = draw_episode(AHCConfig.from_kwargs(), np.random.SeedSequence(seed))
    none = draw_episode(AHCConfig.from_kwargs(spreading_s=None), np.random.SeedSequence(seed))
    spread = draw_episode(AHCConfig.from_kwargs(spreading_s=10.0, disturbance="paper"), np.random.SeedSequence(seed))
    np.testing.assert_array_equal(base.net_heave.samples, none.net_heave.samples)
    assert not np.allclose(base.net_heave.samples, spread.net_heave.samples)
    assert spread.heave_scale_m == pytest.approx(expected_short_crested_rms(kcs_rao(), SEA, 135.0, 10.0, n_points=4001))


@pytest.mark.parametrize("bad", [-1.0, 0.0, float("inf"), float("nan"), True, "wide"])
def test_bad_spreading_names_the_key(bad):
    with pytest.raises(ValueError, match="spreading_s"):
        AHCConfig.from_kwargs(spreading_s=bad)
    with pytest.raises(ValueError, match="spreading_s"):
        simulate_vessel_motion(SEA, 135.0, 100.0, np.random.default_rng(0), kcs_rao(), 0.1, spreading_s=bad)
