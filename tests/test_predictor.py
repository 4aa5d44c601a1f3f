"""The vessel-motion predictor (ahc_env.sensors.predictor): identification, forecasts, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from ahc_env.envs.core import N_MEASUREMENTS
from ahc_env.sensors.predictor import (ARPredictor, ar_fit_nb, ar_forecast_nb, forecast_errors,
                                       householder_lstsq_nb, stabilise_ar_nb)


def _ar_process(coef: np.ndarray, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.standard_normal(n + 500)
    z = np.zeros(n + 500)
    p = coef.size
    for k in range(p, z.size):
        z[k] = coef @ z[k - p:k][::-1] + e[k]
    return z[500:]


def _ar_from_poles(poles) -> np.ndarray:
    return -np.real(np.poly(poles))[1:]


def _max_pole(coef: np.ndarray) -> float:
    return float(np.max(np.abs(np.roots(np.concatenate([[1.0], -coef])))))


def test_recovers_known_ar_coefficients():
    # two damped resonances (poles 0.95 e^{+-0.3i}, 0.9 e^{+-1.1i}): a stable AR(4)
    poles = [0.95 * np.exp(0.3j), 0.95 * np.exp(-0.3j), 0.9 * np.exp(1.1j), 0.9 * np.exp(-1.1j)]
    coef = _ar_from_poles(poles)
    z = _ar_process(coef, 40000, seed=3)
    pred = ARPredictor(order=4, dt_s=1.0).fit(z)
    np.testing.assert_allclose(pred.coef, coef, atol=0.01)
    assert pred.residual_rms == pytest.approx(1.0, rel=0.02)
    np.testing.assert_allclose(np.sort_complex(pred.poles()), np.sort_complex(np.array(poles)), atol=0.01)


def test_forecasts_a_pure_sinusoid_exactly():
    dt, w = 0.05, 0.7
    t = np.arange(2000) * dt
    z = 1.3 * np.sin(w * t + 0.4)
    pred = ARPredictor(order=2, dt_s=dt, refit_every=0).fit(z[:600])
    for k in range(600, 700):
        pred.update(z[k])
    f = pred.forecast(400)
    np.testing.assert_allclose(f, z[700:1100], atol=1e-9)
    np.testing.assert_allclose(pred.coef, [2 * np.cos(w * dt), -1.0], atol=1e-12)


def test_refit_tracks_a_changed_process_and_kernel_matches_class():
    a = np.array([1.6, -0.8])
    b = np.array([0.5, 0.3])
    z = np.concatenate([_ar_process(a, 3000, 1), _ar_process(b, 3000, 2)])
    pred = ARPredictor(order=2, dt_s=1.0, refit_every=500, window=2000).fit(z[:3000])
    np.testing.assert_allclose(pred.coef, a, atol=0.05)
    for s in z[3000:]:
        pred.update(s)
    np.testing.assert_allclose(pred.coef, b, atol=0.05)
    out = np.empty(7)
    ar_forecast_nb(pred.coef, pred.lags, out, np.empty(2))
    np.testing.assert_array_equal(out, pred.forecast(7))


def test_stabilise_reflects_poles_outside_the_unit_circle_and_leaves_stable_models_alone():
    stable = _ar_from_poles([0.95 * np.exp(0.3j), 0.95 * np.exp(-0.3j), 0.5])
    kept = stable.copy()
    stabilise_ar_nb(kept)
    np.testing.assert_array_equal(kept, stable)
    # a real pole at 1.25 and a complex pair of modulus 1.1: reflected to 0.8 and 1 / 1.1
    unstable = _ar_from_poles([1.25, 1.1 * np.exp(0.4j), 1.1 * np.exp(-0.4j), 0.5])
    stabilise_ar_nb(unstable)
    expected = [0.8, np.exp(0.4j) / 1.1, np.exp(-0.4j) / 1.1, 0.5]
    np.testing.assert_allclose(np.sort_complex(np.roots(np.concatenate([[1.0], -unstable]))),
                               np.sort_complex(np.array(expected)), atol=1e-12)


def _long_swell_z20(seed: int) -> np.ndarray:
    """The 20 Hz net heave of the 15 s swell (Hs 2.5 m, 150 deg) on which least squares went
    unstable (README "A defect found here")."""
    from eval.scenarios import get_scenario
    from eval.suite import prepare

    prepared = prepare([get_scenario("moderate", hs=2.5, tp=15.0, heading=150.0)], seed, 1000.0)[0]
    return np.asarray(prepared.inputs.z_winch)[:: int(round(0.05 / prepared.inputs.dt_s))]


def test_fit_of_a_long_swell_is_stable_where_least_squares_is_not():
    """The refit window of 870-990 s: the least-squares solution has a pole of modulus about 1.5,
    whose 6 s forecast runs to kilometres; the fit's model is stable, its 6 s forecast stays
    within the swell's own range, and its 4 s forecast is as close to the truth."""
    z = _long_swell_z20(10)
    window, order = z[17400:19800], 12
    X = np.column_stack([window[order - 1 - j:-1 - j] for j in range(order)])
    least_squares = householder_lstsq_nb(X.copy(), window[order:].copy())
    assert _max_pole(least_squares) > 1.4
    coef = np.zeros(order)
    ar_fit_nb(window.copy(), order, coef)
    assert _max_pole(coef) <= 1.0
    lags = window[::-1][:order].copy()
    stable, raw = np.empty(120), np.empty(120)
    ar_forecast_nb(coef, lags, stable, np.empty(order))
    ar_forecast_nb(least_squares, lags, raw, np.empty(order))
    truth = z[19800:19920]
    assert np.max(np.abs(raw)) > 1e3
    assert np.max(np.abs(stable)) < 2.0 * np.max(np.abs(window))
    assert np.sqrt(np.mean((stable[:80] - truth[:80]) ** 2)) < 0.05


def test_forecast_error_grows_with_horizon_on_a_wave_like_record():
    rng = np.random.default_rng(0)
    t = np.arange(6000) * 0.05
    w = rng.uniform(0.4, 1.2, 30)
    z = sum(np.sin(wi * t + ph) for wi, ph in zip(w, rng.uniform(0, 2 * np.pi, 30))) / 5
    err = forecast_errors(z, 0.05, 1200, (0.5, 2.0, 8.0))
    assert err[0.5] < err[2.0] < err[8.0]
    assert err[0.5] < 1e-3


def test_bad_input_raises_value_error():
    pred = ARPredictor(order=12)
    with pytest.raises(ValueError, match="before fit"):
        pred.forecast(10)
    with pytest.raises(ValueError, match="before fit"):
        pred.update(0.1)
    with pytest.raises(ValueError, match="needs at least 48"):
        pred.fit(np.zeros(20))
    z = np.sin(np.arange(200) * 0.05)
    bad = z.copy()
    bad[50] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        pred.fit(bad)
    pred.fit(z)
    with pytest.raises(ValueError, match="finite"):
        pred.update(float("nan"))
    with pytest.raises(ValueError, match="horizon"):
        pred.forecast(0)
    with pytest.raises(ValueError, match="order"):
        ARPredictor(order=0)


def test_env_predicted_preview_is_the_causal_forecast():
    from ahc_env.envs.ahc_env import AHCEnv

    env = AHCEnv(preview="predicted", preview_steps=4, preview_dt=0.5, episode_s=120.0)
    obs, _ = env.reset(seed=4)
    ep = env.episode
    z = ep.mru[:, 0]
    pred = ARPredictor(dt_s=0.05).fit(z[:600])  # row k uses the samples 0..k
    np.testing.assert_array_equal(ep.preview[599], pred.forecast(40)[[9, 19, 29, 39]])
    for k in range(600, 1500):
        pred.update(z[k])
        if k in (600, 901, 1499):
            f = pred.forecast(40)
            np.testing.assert_array_equal(ep.preview[k], f[[9, 19, 29, 39]])
    # before the fit the slots hold the present sample; the observation carries the slots
    np.testing.assert_array_equal(ep.preview[100], np.full(4, z[100]))
    np.testing.assert_allclose(obs[N_MEASUREMENTS:], ep.preview[0].astype(np.float32))
    for _ in range(3):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    np.testing.assert_allclose(obs[N_MEASUREMENTS:], ep.preview[3].astype(np.float32))
    # the forecast is close to the true future once fitted
    truth = ep.net_heave.evaluate(np.arange(ep.mru.shape[0])[:, None] * 0.05 + np.array([0.5, 1.0, 1.5, 2.0]))
    assert np.sqrt(np.mean((ep.preview[700:2000] - truth[700:2000]) ** 2)) < 0.01 * np.std(z)


def test_env_predicted_preview_bad_input():
    from ahc_env.envs.config import AHCConfig

    with pytest.raises(ValueError, match="preview_steps >= 1"):
        AHCConfig.from_kwargs(preview="predicted", preview_steps=0)
    with pytest.raises(ValueError, match="preview must be one of"):
        AHCConfig.from_kwargs(preview="oracle", preview_steps=3)
    assert AHCConfig.from_kwargs(preview_steps=2).preview == "true"
