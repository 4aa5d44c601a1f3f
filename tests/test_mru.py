"""The motion reference unit: heave filter, noise propagation, sampling, the realistic preset."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode, measured_heave
from ahc_env.sea.record import SampledSignal
from ahc_env.sea.spectra import SEA_STATES
from ahc_env.sensors import (
    MRU_PRESETS,
    MRUParams,
    accelerometer_error,
    butterworth_highpass,
    heave_transfer,
    mru_measure,
    mru_params_from,
    noise_heave_variance,
)
from ahc_env.sensors.accuracy import heave_error, heave_spec_m
from ahc_env.vessel import kcs_rao, simulate_vessel_motion

REALISTIC = MRU_PRESETS["realistic"]
NOISELESS = dataclasses.replace(REALISTIC, accel_noise_density=0.0, accel_bias_m_s2=0.0, latency_s=0.0,
                                output_rate_hz=10.0)


@pytest.mark.parametrize("order", [2, 3, 4])
def test_butterworth_design_matches_scipy(order):
    wc = 2 * math.pi / 200.0
    b, a = butterworth_highpass(order, wc)
    b_ref, a_ref = signal.butter(order, wc, "highpass", analog=True)
    w = wc * np.array([0.1, 0.5, 1.0, 2.0, 10.0, 100.0])
    np.testing.assert_allclose(signal.freqs(b, a, w)[1], signal.freqs(b_ref, a_ref, w)[1], rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("period_s", [12.5, 25.0, 100.0, 200.0, 500.0])
def test_heave_filter_response_to_a_sine_is_the_design_transfer(period_s):
    # A sinusoidal crane-tip motion on the record's grid: the unit's heave, rate and acceleration
    # must be H(iw) times the true ones, H from scipy's own Butterworth design.
    dt, n = 0.1, 100000
    w = 2 * math.pi / period_s
    t = np.arange(n) * dt
    z = SampledSignal(0.7 * np.cos(w * t + 0.3), dt)
    out = mru_measure(z, NOISELESS, 2000.0, np.random.default_rng(0))
    b, a = signal.butter(3, 2 * math.pi / NOISELESS.filter_period_s, "highpass", analog=True)
    h = signal.freqs(b, a, [w])[1][0]
    ts = out.sample_t_s
    for order in range(3):
        truth = 0.7 * w**order * np.cos(w * ts + 0.3 + order * math.pi / 2)
        expected = 0.7 * abs(h) * w**order * np.cos(w * ts + 0.3 + np.angle(h) + order * math.pi / 2)
        np.testing.assert_allclose(out.values[:, order], expected, atol=1e-8 * 0.7 * w**order)
        if period_s == 500.0:  # far below the corner the filter must really act
            assert np.max(np.abs(out.values[:, order] - truth)) > 0.3 * 0.7 * w**order


def test_periodic_steady_state_equals_a_time_domain_simulation():
    # Independent check of the closed-form filtering: scipy's lsim of H(s)/s^2 on the true
    # acceleration from rest; once its start-up transient has decayed the two agree.
    z = simulate_vessel_motion(SEA_STATES["moderate"], 135.0, 6000.0, np.random.default_rng(4), kcs_rao(), 0.1).net_heave
    params = dataclasses.replace(NOISELESS, output_rate_hz=10.0)
    out = mru_measure(z, params, 5000.0, np.random.default_rng(0))
    b, a = butterworth_highpass(3, params.corner_rad_s)
    system = signal.lti(b[:-2], a)  # s^3 / A(s) / s^2 = s / A(s)
    t = z.t_s[:50001]
    _, y, _ = signal.lsim(system, z.derivative_samples(2)[:50001], t)
    late = t >= 3000.0
    err = y[late] - out.values[::1][: t.size][late, 0]
    assert np.sqrt(np.mean(err**2)) < 2e-3 * np.std(z.samples)


@pytest.mark.parametrize("output", [0, 1, 2])
def test_noise_statistics_match_analytic_propagation(output):
    params = dataclasses.replace(REALISTIC, output_rate_hz=10.0, accel_bias_m_s2=0.0)
    expected = noise_heave_variance(params, output)
    rng = np.random.default_rng(11)
    samples = np.concatenate([accelerometer_error(params, 10000.0, rng)[:, output] for _ in range(40)])
    assert np.mean(samples**2) == pytest.approx(expected, rel=0.08)
    # The quadrature itself against the closed form for an order-3 heave: with x = w / w_c,
    # D^2 / (2 pi) integral |H|^2 / w^4 dw = D^2 / (2 pi w_c^3) integral x^2 / (1 + x^6) dx
    # = D^2 / (2 pi w_c^3) pi / 6 (the band above Nyquist adds nothing measurable).
    if output == 0:
        wc = params.corner_rad_s
        closed = params.accel_noise_density**2 / (2 * math.pi) * (math.pi / 6) / wc**3
        assert expected == pytest.approx(closed, rel=1e-3)


def test_whole_unit_on_a_still_ship_shows_only_its_propagated_noise():
    # The full chain (record, filter, noise, hold, latency) on a motionless crane tip: what the
    # unit shows is its noise, with the analytic variance, plus an order-2 filter's bias offset.
    still = SampledSignal(np.zeros(100001), 0.1)
    params = dataclasses.replace(REALISTIC, output_rate_hz=10.0, filter_order=2, accel_bias_m_s2=1e-4)
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 9990.0, 0.05)
    shown = np.concatenate([mru_measure(still, params, 9999.0, rng).at(t) for _ in range(20)])
    offset = 1e-4 / params.corner_rad_s**2
    assert np.mean(shown[:, 0]) == pytest.approx(offset, abs=0.3 * math.sqrt(noise_heave_variance(params) - offset**2))
    for output in range(3):
        assert np.var(shown[:, output]) == pytest.approx(noise_heave_variance(params, output) - (offset if output == 0 else 0.0) ** 2,
                                                         rel=0.1)


def test_bias_reaches_heave_only_through_an_order_two_filter():
    bias = 2e-3
    for order, offset in ((2, bias / (2 * math.pi / 200.0) ** 2), (3, 0.0), (4, 0.0)):
        params = dataclasses.replace(REALISTIC, accel_noise_density=0.0, accel_bias_m_s2=bias, filter_order=order)
        err = accelerometer_error(params, 1000.0, np.random.default_rng(0))
        np.testing.assert_allclose(err[:, 0], offset, atol=1e-12)
        np.testing.assert_allclose(err[:, 2], 0.0, atol=1e-12)  # the filtered acceleration drops DC
        assert noise_heave_variance(params) == pytest.approx(offset**2, rel=1e-12, abs=1e-15)


def test_sample_and_hold_with_latency():
    z = SampledSignal(np.sin(2 * np.pi * np.arange(20000) * 0.1 / 9.0), 0.1)
    params = dataclasses.replace(NOISELESS, output_rate_hz=20.0, latency_s=0.0123)
    out = mru_measure(z, params, 100.0, np.random.default_rng(0))
    t = np.arange(0.0, 90.0, 1e-3)
    held_at = np.floor((t - 0.0123) * 20.0 + 1e-9) / 20.0
    held_at = np.maximum(held_at, 0.0)
    filtered = mru_measure(z, dataclasses.replace(params, output_rate_hz=1000.0, latency_s=0.0), 100.0,
                           np.random.default_rng(0))
    ref = filtered.values[np.rint(held_at * 1000.0).astype(int)]
    np.testing.assert_allclose(out.at(t), ref, atol=1e-9)
    with pytest.raises(ValueError, match="last sample"):
        out.at(np.array([150.0]))


@pytest.mark.parametrize("name", ["slight", "moderate", "rough"])
def test_realistic_preset_meets_its_specification(name):
    # "5 cm or 5 %, whichever is larger", the percentage of the significant heave (4 rms), on
    # evaluation-length episodes of seeds the preset was not chosen on (a 2000 s record keeps
    # the test short; the README's table uses the evaluation seeds and 10000 s records).
    config = AHCConfig.from_kwargs(sea_state=name, mru="realistic", episode_s=1060.0, control_dt=0.01,
                                   sim_dt=0.01, record_s=2000.0)
    for seed in (101, 202):
        e = heave_error(draw_episode(config, np.random.SeedSequence([77, seed])), config.control_dt)
        assert e.heave_m <= heave_spec_m(e.truth_m) == max(0.05, 0.2 * e.truth_m)
        if name == "moderate":
            assert 0.01 <= e.heave_m <= 0.05


def test_turning_the_mru_on_keeps_the_sea_and_is_reproducible():
    seed = np.random.SeedSequence(99)
    ideal = draw_episode(AHCConfig.from_kwargs(noise="low", disturbance="paper"), seed)
    real = draw_episode(AHCConfig.from_kwargs(noise="low", disturbance="paper", mru="realistic"), np.random.SeedSequence(99))
    again = draw_episode(AHCConfig.from_kwargs(noise="low", disturbance="paper", mru="realistic"), np.random.SeedSequence(99))
    np.testing.assert_array_equal(ideal.net_heave.samples, real.net_heave.samples)
    np.testing.assert_array_equal(ideal.noise, real.noise)
    np.testing.assert_array_equal(ideal.disturbance, real.disturbance)
    np.testing.assert_array_equal(real.mru, again.mru)
    assert ideal.mru_output is None and real.mru_output is not None
    assert not np.allclose(ideal.mru, real.mru, atol=1e-3)
    t = np.arange(ideal.mru.shape[0]) * 0.05
    for order in range(3):
        np.testing.assert_array_equal(ideal.mru[:, order], ideal.net_heave.evaluate(t, order))
    np.testing.assert_array_equal(measured_heave(ideal, t), ideal.mru)
    np.testing.assert_array_equal(measured_heave(real, t), real.mru)  # the env shows what a controller gets


@pytest.mark.parametrize("spec, key", [
    ("fancy", "mru"),
    ({"filter_period": 20.0}, "filter_period"),
    ({"filter_period_s": -20.0}, "filter_period_s"),
    ({"filter_period_s": 0.0}, "filter_period_s"),
    ({"filter_order": 5}, "filter_order"),
    ({"accel_noise_density": -1e-4}, "accel_noise_density"),
    ({"latency_s": -0.01}, "latency_s"),
    ({"output_rate_hz": 0.0}, "output_rate_hz"),
    ({"accel_bias_m_s2": float("nan")}, "accel_bias_m_s2"),
])
def test_bad_mru_input_names_the_key(spec, key):
    with pytest.raises(ValueError, match=key):
        mru_params_from(spec)
    with pytest.raises(ValueError, match=key):
        AHCConfig.from_kwargs(mru=spec)


def test_output_rate_above_the_plant_rate_is_refused():
    with pytest.raises(ValueError, match="output_rate_hz"):
        AHCConfig.from_kwargs(mru="realistic", sim_dt=0.05)
    with pytest.raises(ValueError, match="output_rate_hz"):
        AHCConfig.from_kwargs(mru={"output_rate_hz": 500.0})
    assert AHCConfig.from_kwargs(mru="realistic").sim_dt == pytest.approx(0.01)


def test_filter_transfer_limits_and_ideal_unit():
    assert MRUParams().is_ideal and not REALISTIC.is_ideal
    w = np.array([0.0, 0.5])
    np.testing.assert_allclose(heave_transfer(MRUParams(), w, 0), [0.0, -4.0])
    with pytest.raises(ValueError, match="filter_order"):
        MRUParams(accel_noise_density=1e-4, output_rate_hz=10.0)
