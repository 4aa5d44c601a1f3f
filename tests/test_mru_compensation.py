"""The compensation of an MRU's heave filter (``ahc_env.sensors.compensation``), the causal
controllers and the env that use it, and the env's reward on the true heave under a real sensor.

Checked against closed forms (the filter's design transfer, ``scipy.signal``'s frequency
response and simulation) and against the truth the episode holds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

import baselines
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import AHCCore
from ahc_env.envs.episode import draw_episode, true_heave
from ahc_env.sensors.compensation import (DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S, chain_gain, compensate_heave,
                                          compensation_transfer, in_band_gain)
from ahc_env.sensors.mru import MRU_PRESETS, butterworth_highpass, heave_transfer
from baselines.ff_pd import FFPDConfig, FFPDController
from baselines.observation_stepper import StepperPolicy
from eval.policies import as_policy, resolve_policy
from eval.runners import run_controller, run_learned
from eval.scenarios import get_scenario
from eval.suite import prepare

REALISTIC = MRU_PRESETS["realistic"]


@pytest.mark.parametrize("order", [2, 3, 4])
def test_compensated_chain_is_one_in_the_wave_band_and_the_correction_vanishes_at_dc(order):
    """``H (1 + C)`` from the truth to the compensated output: within 1.5 % (magnitude and phase
    together) of 1 for waves of 4-6 s and about half or less of the error of ``H`` alone (up to 16 %) to 16 s,
    where the band edge's own lead starts to show; ``C`` is stable,
    ``C(0) = (w_c / w_b)^n``, so the chain keeps the unit's n-fold zero at DC (a bias stays out)."""
    unit = dataclasses.replace(REALISTIC, filter_order=order)
    num, den = compensation_transfer(unit)
    assert np.all(np.roots(den).real < 0)
    assert np.polyval(num, 0.0) / np.polyval(den, 0.0) == pytest.approx((unit.corner_rad_s / DEFAULT_BAND_RAD_S) ** order)
    w = 2 * np.pi / np.array([4.0, 6.0, 9.0, 12.0, 16.0])
    _, c = signal.freqs(num, den, worN=w)
    h = heave_transfer(unit, w, 2)  # the acceleration channel: H itself
    chain = np.abs(h * (1 + c) - 1)
    assert np.all(chain[:2] < 0.015)  # 4-6 s
    assert np.all(chain < 0.55 * np.abs(h - 1))
    assert np.abs(h[-1] - 1) > 0.1
    assert heave_transfer(unit, np.array([0.0]), 2)[0] == 0


def test_compensation_takes_the_filter_lead_out_of_a_filtered_sine():
    """A 12 s wave as the unit shows it in steady state (``H(i w)`` applied to the truth's heave,
    rate and acceleration, the closed form ``tests/test_mru.py`` checks against ``scipy.signal``):
    after the compensation's own start-up the heave follows the truth to 4 % of its amplitude
    where the unit's output is 12 % off, and rate and acceleration the same."""
    dt, w = 0.05, 2 * np.pi / 12.0
    t = np.arange(0, 600.0, dt)
    h = heave_transfer(REALISTIC, np.array([w]), 2)[0]
    phasor = np.exp(1j * w * t)
    truth = np.column_stack([np.imag(phasor), np.imag(1j * w * phasor), np.imag(-w**2 * phasor)])
    shown = np.column_stack([np.imag(h * phasor), np.imag(1j * w * h * phasor), np.imag(-w**2 * h * phasor)])
    comp = compensate_heave(shown, REALISTIC, dt)
    keep = t > 200.0
    amplitude = np.array([1.0, w, w**2])
    raw = np.max(np.abs(shown[keep] - truth[keep]), axis=0) / amplitude
    fixed = np.max(np.abs(comp[keep] - truth[keep]), axis=0) / amplitude
    assert np.all(raw > 0.1)
    assert np.all(fixed < 0.04)


def test_compensation_is_causal_and_leaves_the_ideal_unit_alone():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 3))
    y = compensate_heave(x, REALISTIC, 0.05)
    x2 = x.copy()
    x2[250:] = rng.normal(size=(150, 3))  # a different future
    np.testing.assert_array_equal(compensate_heave(x2, REALISTIC, 0.05)[:250], y[:250])
    np.testing.assert_array_equal(compensate_heave(x, MRU_PRESETS["ideal"], 0.05), x)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_bad_band_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="band_rad_s"):
        compensation_transfer(REALISTIC, bad)
    with pytest.raises(ValueError, match="mru_band_rad_s"):
        FFPDConfig(mru_band_rad_s=bad if bad != 0.0 else -1.0)  # 0 is allowed there: no compensation
    if bad != 0.0:
        with pytest.raises(ValueError, match="mru_band_rad_s"):
            AHCConfig.from_kwargs(mru="realistic", mru_band_rad_s=bad)


def test_chain_gain_is_the_frequency_response_of_the_unit_and_its_compensation():
    """``chain_gain`` against ``scipy.signal.freqs`` of ``H`` and ``1 + C``: the overshoot of the
    module docstring, about ``a_1 b_1 / w^2`` in the wave band (6 % at a 16 s swell)."""
    w = np.array([0.075, 0.2, 2 * np.pi / 16.0, 2 * np.pi / 9.0, 1.5])
    num, den = compensation_transfer(REALISTIC)
    _, c = signal.freqs(num, den, worN=w)
    _, h = signal.freqs(*butterworth_highpass(REALISTIC.filter_order, REALISTIC.corner_rad_s), worN=w)
    np.testing.assert_allclose(chain_gain(REALISTIC, DEFAULT_BAND_RAD_S, w), np.abs(h * (1 + c)), rtol=1e-12)
    a1, b1 = 2 * REALISTIC.corner_rad_s, 2 * DEFAULT_BAND_RAD_S
    assert chain_gain(REALISTIC, DEFAULT_BAND_RAD_S, w[2:3])[0] == pytest.approx(1 + a1 * b1 / w[2] ** 2, abs=3e-3)


@pytest.mark.parametrize("period_s", [9.0, 16.0])
def test_in_band_gain_takes_the_chain_overshoot_out_of_a_sine(period_s):
    """A wave as the unit shows it in steady state, compensated: without the in-band gain its
    amplitude is ``|H (1 + C)|`` of the truth's (2-6 % over), with it 1 to 0.3 %; the frequency
    the gain reads is the wave's."""
    dt, w = 0.05, 2 * np.pi / period_s
    t = np.arange(0, 900.0, dt)
    h = heave_transfer(REALISTIC, np.array([w]), 2)[0]
    phasor = np.exp(1j * w * t)
    shown = np.column_stack([np.imag(h * phasor), np.imag(1j * w * h * phasor), np.imag(-w**2 * h * phasor)])
    keep = t > 400.0
    rms = lambda x: np.sqrt(np.mean(x[keep] ** 2))  # noqa: E731
    over = chain_gain(REALISTIC, DEFAULT_BAND_RAD_S, np.array([w]))[0]
    assert rms(compensate_heave(shown, REALISTIC, dt)[:, 0]) * np.sqrt(2) == pytest.approx(over, rel=2e-3)
    assert over > 1.015
    fixed = compensate_heave(shown, REALISTIC, dt, gain_window_s=DEFAULT_GAIN_WINDOW_S)
    assert rms(fixed[:, 0]) * np.sqrt(2) == pytest.approx(1.0, abs=3e-3)
    gain = in_band_gain(compensate_heave(shown, REALISTIC, dt), REALISTIC, dt, DEFAULT_BAND_RAD_S, 30.0)
    assert np.median(gain[keep]) == pytest.approx(1 / over, rel=2e-3)


def test_in_band_gain_is_causal_and_refuses_bad_windows_by_name():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(400, 3))
    y = compensate_heave(x, REALISTIC, 0.05, gain_window_s=30.0)
    x2 = x.copy()
    x2[250:] = rng.normal(size=(150, 3))
    np.testing.assert_array_equal(compensate_heave(x2, REALISTIC, 0.05, gain_window_s=30.0)[:250], y[:250])
    for bad in (-1.0, float("nan"), True, "30"):
        with pytest.raises(ValueError, match="gain_window_s"):
            compensate_heave(x, REALISTIC, 0.05, gain_window_s=bad)
        with pytest.raises(ValueError, match="mru_gain_window_s"):
            FFPDConfig(mru_gain_window_s=bad)
        with pytest.raises(ValueError, match="mru_gain_window_s"):
            AHCConfig.from_kwargs(mru="realistic", mru_band_rad_s=DEFAULT_BAND_RAD_S, mru_gain_window_s=bad)
    with pytest.raises(ValueError, match="needs mru_band_rad_s > 0"):
        AHCConfig.from_kwargs(mru="realistic", mru_gain_window_s=30.0)
    with pytest.raises(ValueError, match="heave and heave rate"):
        compensate_heave(x[:, :1], REALISTIC, 0.05, gain_window_s=30.0)


def test_env_shows_the_compensated_samples_and_rewards_the_true_payload():
    """With ``mru_band_rad_s`` the observation's heave columns are ``compensate_heave`` of what
    the unit shows at the control instants; the reward and ``info`` use the true net heave under
    any sensor (under the ideal one that is the observed heave, bit for bit)."""
    kwargs = dict(sea_state="moderate", episode_s=20.0, mru="realistic", rope_travel_m=1e3)
    raw = draw_episode(AHCConfig.from_kwargs(**kwargs), np.random.SeedSequence(7))
    config = AHCConfig.from_kwargs(**kwargs, mru_band_rad_s=DEFAULT_BAND_RAD_S)
    comp = draw_episode(config, np.random.SeedSequence(7))
    np.testing.assert_array_equal(comp.mru, compensate_heave(raw.mru, REALISTIC, 0.05))
    truth = true_heave(comp, 0.05)
    np.testing.assert_array_equal(truth, comp.net_heave.evaluate(np.arange(comp.mru.shape[0]) * 0.05))
    assert np.max(np.abs(truth - raw.mru[:, 0])) > 1e-3

    core = AHCCore(config, 1)
    core.load_episode(0, comp)
    np.testing.assert_array_equal(core.obs[0, 4:7], comp.mru[0].astype(np.float32))
    for k in range(5):
        core.step(np.array([0.1 * (-1) ** k]))
        info = core.info(0)
        assert info["z_winch"] == truth[k + 1]
        expected = -((truth[k + 1] + info["rope"]) / comp.heave_scale_m) ** 2 - config.command_penalty * 0.01
        assert core.reward[0] == pytest.approx(expected, rel=1e-12)

    ideal = AHCConfig.from_kwargs(sea_state="moderate", episode_s=20.0, mru_band_rad_s=DEFAULT_BAND_RAD_S)
    ep = draw_episode(ideal, np.random.SeedSequence(7))
    assert ep.mru_output is None
    np.testing.assert_array_equal(true_heave(ep, 0.05), ep.mru[:, 0])


@pytest.fixture(scope="module")
def mru_run():
    """mru-moderate, 60 s warm-up + 200 s scored."""
    return prepare([get_scenario("mru-moderate")], seed=0, scored_s=200.0)[0]


def test_compensating_controllers_score_higher_under_the_realistic_mru(mru_run):
    """The band-limited inverse takes most of the heave filter's lead out: ff-pd gains more than
    2 points on the moderate sea under the realistic unit (README: 89 to 94 %)."""
    on = run_controller(resolve_policy("ff-pd"), mru_run).metrics["heave_compensation_pct"]
    off = run_controller(as_policy(FFPDController(FFPDConfig(mru_band_rad_s=0.0))), mru_run)
    assert on > off.metrics["heave_compensation_pct"] + 2.0


@pytest.mark.parametrize("name, extra, tol", [("ff-pd", {}, 1e-6), ("ff-pd-history", {"mru_history_s": 10.0}, 1e-6),
                                             ("mpc-predict-6s-history", {"mru_history_s": 10.0}, 2e-3)])
def test_stepped_from_the_compensated_observation_scores_as_the_compiled_loop(mru_run, name, extra, tol):
    """The env's compensation (and history estimate) and the compiled loop's are the same filter
    on the same samples: ff-pd stepped from ``mru_band_rad_s`` observations scores as ``ff-pd``
    itself, and from ``mru_history_s`` observations as ``ff-pd-history``; the MPC, whose
    predictor reads the compensated samples and whose law the estimate, as
    ``mpc-predict-6s-history`` (to the float32 the observation holds, which its QP amplifies
    more than ff-pd's three terms)."""
    compiled = run_controller(resolve_policy(name), mru_run).metrics["heave_compensation_pct"]
    policy = as_policy(StepperPolicy(baselines.make(name), {"mru_band_rad_s": DEFAULT_BAND_RAD_S,
                                                             "mru_gain_window_s": DEFAULT_GAIN_WINDOW_S, **extra}))
    stepped = run_learned(policy, [mru_run])[0].metrics["heave_compensation_pct"]
    assert stepped == pytest.approx(compiled, abs=tol)


def test_follower_bound_is_the_sensor_error_and_bounds_the_causal_controllers(mru_run):
    """The perfect follower's score is 100 (1 - rms(z - mru) / rms(z)) over the scored window,
    100 for the ideal sensor. Under the realistic unit the compensation raises it, its in-band
    gain more; the compensating mpc-predict, which takes the compensated heave for the truth,
    ends within a point below it (README: the causal controllers sit at it)."""
    from ahc_env.sensors.accuracy import follower_bound_pct

    sc = get_scenario("mru-moderate")
    window = sc.window(200.0)

    def bound(**interface):
        config = sc.config(200.0, **interface)
        return follower_bound_pct(sc.episode(0, config=config), config.control_dt, window), config

    chain, config = bound(mru_band_rad_s=DEFAULT_BAND_RAD_S)
    ep = sc.episode(0, config=config)
    t = np.arange(ep.mru.shape[0]) * config.control_dt
    inside = (t >= 60.0 - 1e-9) & (t < 260.0 - 1e-9)
    z = ep.net_heave.evaluate(t[inside])
    direct = 100.0 * (1.0 - np.sqrt(np.mean((z - ep.mru[inside, 0]) ** 2)) / np.sqrt(np.mean(z ** 2)))
    assert chain == pytest.approx(direct, abs=1e-9)
    gain, _ = bound(mru_band_rad_s=DEFAULT_BAND_RAD_S, mru_gain_window_s=DEFAULT_GAIN_WINDOW_S)
    assert bound()[0] < chain - 2.0 and gain > chain + 0.3
    ideal = get_scenario("moderate")
    assert follower_bound_pct(ideal.episode(0, 200.0), 0.05, window) == pytest.approx(100.0, abs=1e-9)
    mpc = run_controller(resolve_policy("mpc-predict"), mru_run).metrics["heave_compensation_pct"]
    assert gain - 1.0 < mpc < gain + 0.1



def test_the_history_estimate_reads_only_the_past_and_fitted_on_the_truth_is_the_truth():
    """``apply_history_estimate`` at instant j reads samples j, j-1, ... only (a change at j+1
    leaves it as it was) and is the closed form; fitted where the samples are the truth, the
    estimate is the truth to rounding; the acceleration column is left as shown."""
    from ahc_env.sensors.estimator import apply_history_estimate, fit_history_weights, lagged_samples

    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 3))
    w = rng.normal(size=(80, 2))
    y = apply_history_estimate(x, w)
    changed = x.copy()
    changed[151:] += 5.0
    np.testing.assert_array_equal(apply_history_estimate(changed, w)[:151], y[:151])
    lags = np.concatenate([x[100 - np.arange(40), 0], x[100 - np.arange(40), 1]])
    np.testing.assert_allclose(y[100, :2], lags @ w, atol=1e-12)
    np.testing.assert_array_equal(y[:, 2], x[:, 2])
    assert np.all(lagged_samples(x[:, 0], 3)[0] == x[0, 0])  # before the start: the first sample
    config = AHCConfig.from_kwargs(sea_state="rough", episode_s=260.0, control_dt=0.05)
    shown, truth = [], []
    for i in range(2):
        ep = draw_episode(config, np.random.SeedSequence(7, spawn_key=(i,)))
        truth.append(ep.mru[:, :2].copy())
        truth[-1][:1200] = np.nan  # the warm-up, left out of the fit
        shown.append(ep.mru)
    weights = fit_history_weights(shown, truth, 20, ridge=0.0)
    for ep in shown:
        est = apply_history_estimate(ep, weights)[1200:, :2]
        assert np.max(np.abs(est - ep[1200:, :2])) < 1e-6 * np.max(np.abs(ep[1200:, :2]))


def test_the_history_estimate_beats_the_follower_on_draws_it_was_not_fitted_on():
    """The follower's bound takes the compensated measurement for the truth; the env's 10 s
    estimate (``mru_history_s``, fitted on its own draws) is followed more closely, on average,
    on the realistic MRU's draws of other seeds (README, "The causal controllers sit at the sensor's
    bound"): the bound is not a limit for a causal policy with memory. Under the ideal sensor
    the option changes nothing, bit for bit."""
    from ahc_env.sensors.accuracy import follower_bound_pct

    window = (60.0, 260.0)
    kwargs = dict(mru="realistic", mru_band_rad_s=DEFAULT_BAND_RAD_S, mru_gain_window_s=DEFAULT_GAIN_WINDOW_S,
                  episode_s=260.0, control_dt=0.05, randomize={"hs_m": [1.0, 6.5], "tp_s": [5.5, 17.0],
                                                               "heading_deg": [0.0, 360.0]})
    plain, history = AHCConfig.from_kwargs(**kwargs), AHCConfig.from_kwargs(**kwargs, mru_history_s=10.0)
    def seed(i):  # a fresh one per draw: drawing spawns its children
        return np.random.SeedSequence(11, spawn_key=(i,))

    gains = [follower_bound_pct(draw_episode(history, seed(i)), 0.05, window)
             - follower_bound_pct(draw_episode(plain, seed(i)), 0.05, window) for i in range(6)]
    assert np.mean(gains) > 0.1, gains  # on average: a draw's 200 s can go either way (-0.7 to +2.7 here)
    ideal = {**kwargs, "mru": "ideal"}
    np.testing.assert_array_equal(draw_episode(AHCConfig.from_kwargs(**ideal, mru_history_s=10.0), seed(0)).mru,
                                  draw_episode(AHCConfig.from_kwargs(**ideal), seed(0)).mru)


@pytest.mark.parametrize("base", ["ff-pd", "mpc-predict-6s"])
def test_a_law_on_the_history_estimate_beats_its_base_under_the_realistic_mru_and_is_it_under_the_ideal_sensor(base):
    """The same law on the estimate (``BASE-history``): above its base in the moderate and swell
    MRU seas on a seed outside the evaluation's (40, 200 s; README "Baselines": +0.3 to +0.6 over
    seeds 40-42, the full 1000 s), and the same run, bit for bit, under the ideal sensor."""
    scores = {}
    for scenario in ("mru-moderate", "swell", "moderate"):
        prepared, = prepare([get_scenario(scenario)], 40, 200.0)
        for name in (base, f"{base}-history"):
            scores[scenario, name] = run_controller(resolve_policy(name), prepared).metrics["heave_compensation_pct"]
    for scenario in ("mru-moderate", "swell"):
        assert scores[scenario, f"{base}-history"] > scores[scenario, base] + 0.05, (scenario, scores)
    assert scores["moderate", f"{base}-history"] == scores["moderate", base]


def test_forecasts_are_made_from_the_compensated_samples_and_moved_to_the_estimate():
    """The AR predictor fits the history estimate badly (its high-frequency part, which the
    compensated samples lack): with ``mru_history_s`` the env's ``preview="predicted"`` is the
    forecast of the compensated samples moved by the estimate's correction now, which is closer
    to the true heave 1 s ahead than the forecast of the estimate itself (README "The samples'
    history": 0.016 against 0.068 m). The observation's ``net_heave`` is the compensated sample,
    the payload's estimate (heave + measured rope) holds the estimated heave."""
    from ahc_env.envs.core import observation_names
    from ahc_env.sensors.predictor import predicted_preview

    kwargs = dict(sea_state="moderate", heading_deg=135.0, mru="realistic", mru_band_rad_s=DEFAULT_BAND_RAD_S,
                  mru_gain_window_s=DEFAULT_GAIN_WINDOW_S, episode_s=400.0, preview="predicted", preview_steps=4,
                  preview_dt=0.25, rope_travel_m=1e3)
    plain = draw_episode(AHCConfig.from_kwargs(**kwargs), np.random.SeedSequence(5))
    config = AHCConfig.from_kwargs(**kwargs, mru_history_s=10.0)
    ep = draw_episode(config, np.random.SeedSequence(5))
    np.testing.assert_array_equal(ep.forecast_heave, plain.mru[:, 0])
    np.testing.assert_array_equal(plain.forecast_heave, plain.mru[:, 0])
    assert np.max(np.abs(ep.mru[:, 0] - plain.mru[:, 0])) > 1e-3
    np.testing.assert_allclose(ep.preview, plain.preview + (ep.mru[:, 0] - plain.mru[:, 0])[:, None], atol=1e-12)

    t = np.arange(ep.mru.shape[0]) * 0.05
    ahead = slice(1200, ep.mru.shape[0] - 20)  # after the warm-up, where the 1 s target lies in the record
    truth = ep.net_heave.evaluate(t[ahead] + 1.0)
    made_here = np.sqrt(np.mean((ep.preview[ahead, 3] - truth) ** 2))
    of_estimate = np.sqrt(np.mean((predicted_preview(ep.mru[:, 0], 0.05, np.array([1.0]))[ahead, 0] - truth) ** 2))
    assert made_here < 0.5 * of_estimate, (made_here, of_estimate)

    core = AHCCore(config, 1)
    core.load_episode(0, ep)
    names = observation_names(config)
    for k in range(3):
        core.step(np.array([0.2]))
        obs = core.obs[0].astype(float)
        assert obs[names.index("net_heave")] == np.float32(ep.forecast_heave[k + 1])
        z = obs[names.index("payload_estimate")] - obs[names.index("rope_measured")]
        assert z == pytest.approx(ep.mru[k + 1, 0], abs=1e-6)


def test_the_mpc_on_the_estimate_does_not_lose_where_its_forecast_of_the_estimate_failed():
    """Two 100 s validation episodes of the realistic MRU (``ahc-train``'s, not the evaluation's)
    on which ``mpc-predict-6s-history`` lost 15 and 22 points to ``mpc-predict-6s`` while its
    predictor read the estimate (0.10.0): with the forecast made from the compensated samples
    it is above its base on both."""
    from ahc_env.metrics import score_window
    from baselines.base import episode_loop_inputs
    from eval.metrics import run_metrics
    from train.train import VALIDATION_SEAS, validation_seed

    config = AHCConfig.from_kwargs(episode_s=160.0, rope_travel_m=1e3, **VALIDATION_SEAS["mru"])
    for i in (12, 14):
        ep = draw_episode(config, validation_seed(i))
        inputs = episode_loop_inputs(ep, config.sim_dt, config.episode_s, ep.setpoint)
        pct = {name: run_metrics(baselines.make(name).run(inputs), ep.setpoint, score_window(100.0),
                                 ep.winch.swash_limit, keep_plot=False)[0]["heave_compensation_pct"]
               for name in ("mpc-predict-6s", "mpc-predict-6s-history")}
        assert pct["mpc-predict-6s-history"] > pct["mpc-predict-6s"], (i, pct)


def test_history_weights_are_kept_on_disk_whole_and_fitted_again_when_not(tmp_path, monkeypatch):
    """A second process reads the weights the first fitted (here: the in-process cache cleared),
    bit for bit, without fitting; a file that is not whole weights is fitted again and rewritten;
    other settings get another file, and ``AHC_GYM_CACHE=off`` keeps none."""
    from ahc_env.envs import history

    monkeypatch.setenv(history.CACHE_ENV, str(tmp_path))
    real_fit, fits = history._fit, []
    monkeypatch.setattr(history, "_fit", lambda *a: fits.append(a) or real_fit(*a))
    args = (REALISTIC, 0.05, DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S, 20)
    history.history_weights.cache_clear()
    try:
        fitted = history.history_weights(*args)
        path = history.weights_cache_file(*args)
        assert path.parent == tmp_path and len(fits) == 1
        np.testing.assert_array_equal(np.load(path), fitted)
        history.history_weights.cache_clear()
        np.testing.assert_array_equal(history.history_weights(*args), fitted)
        assert len(fits) == 1
        path.write_bytes(b"\x93NUMPY half a file")
        history.history_weights.cache_clear()
        np.testing.assert_array_equal(history.history_weights(*args), fitted)
        assert len(fits) == 2
        np.testing.assert_array_equal(np.load(path), fitted)
        assert history.weights_cache_file(*args[:-1], 21) != path
        assert not list(tmp_path.glob("*.tmp"))
        monkeypatch.setenv(history.CACHE_ENV, "off")
        assert history.weights_cache_file(*args) is None
    finally:
        history.history_weights.cache_clear()


@pytest.mark.parametrize("call, message", [
    (lambda: AHCConfig.from_kwargs(mru="realistic", mru_band_rad_s=0.075, mru_history_s=-1.0),
     "mru_history_s must be a finite history length >= 0 s"),
    (lambda: AHCConfig.from_kwargs(mru="realistic", mru_history_s=10.0), "mru_history_s > 0 .* needs mru_band_rad_s > 0"),
    (lambda: FFPDConfig(mru_history_s="10"), "mru_history_s must be a finite history length"),
    (lambda: FFPDConfig(mru_band_rad_s=0.0, mru_gain_window_s=0.0, mru_history_s=10.0), "needs mru_band_rad_s > 0"),
    (lambda: _estimator().lagged_samples(np.zeros(5), 0), "taps must be a whole number >= 1"),
    (lambda: _estimator().apply_history_estimate(np.zeros((5, 1)), np.zeros((4, 2))), "samples must have shape"),
    (lambda: _estimator().apply_history_estimate(np.zeros((5, 3)), np.zeros((3, 2))), "weights must be finite"),
    (lambda: _estimator().fit_history_weights([], [], 10), "equally many"),
    (lambda: _estimator().fit_history_weights([np.zeros((5, 3))], [np.zeros((5, 2))], 1, ridge=-1.0), "ridge must be"),
    (lambda: _estimator().fit_history_weights([np.zeros((5, 3))], [np.zeros((5, 2))], 10), "fewer than the 20 weights"),
])
def test_bad_history_settings_are_named(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def _estimator():
    import ahc_env.sensors.estimator as estimator

    return estimator
