"""The causal controllers (ff-pd, lqg, mpc-predict, mpc-predict-6s): design checks, causality, bad input."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

import baselines
from ahc_env.plant import WinchParams
from baselines.causal_loop import preview_on_lags
from baselines.ff_pd import FFPDController
from baselines.lqg import PRESSURE_SCALE_PA, LQGConfig, LQGController, kalman_gain, nominal_discrete
from baselines.mpc_predict import MPCPredictController
from eval.scenarios import get_scenario
from eval.suite import prepare

CAUSAL = ("ff-pd", "lqg", "mpc-predict", "mpc-predict-6s")


@pytest.fixture(scope="module")
def moderate_inputs():
    """150 s of the moderate sea (seed 5, not an evaluation figure): 90 s scored after the warm-up."""
    return prepare([get_scenario("moderate")], seed=5, scored_s=90.0)[0].inputs


def test_registered_and_causal():
    for name in CAUSAL:
        assert name in baselines.NAMES
        assert baselines.make(name).knowledge == "causal"


def test_lq_gain_matches_dlqr_on_the_plant_augmented_with_the_ar_model():
    cfg = LQGConfig()
    ctrl = LQGController(cfg)
    poles = [0.999 * np.exp(0.04j), 0.999 * np.exp(-0.04j), 0.99 * np.exp(0.06j), 0.99 * np.exp(-0.06j)]
    ar = -np.real(np.poly(poles))[1:]
    p = ar.size
    Ad, Bd = nominal_discrete(WinchParams(), cfg.control_dt)
    S = np.diag([1.0, 1.0 / PRESSURE_SCALE_PA, 1.0, 1.0])
    A = S @ Ad @ np.linalg.inv(S)
    Aw = np.zeros((p, p))
    Aw[0] = ar
    Aw[1:, :-1] = np.eye(p - 1)
    A_aug = np.block([[A, np.zeros((4, p))], [np.zeros((p, 4)), Aw]])
    B_aug = np.concatenate([S @ Bd, np.zeros(p)]).reshape(-1, 1)
    # payload error: (zw - s) + z_k, z_k the newest lag
    E = np.zeros((1, 4 + p))
    E[0, 3] = 1.0
    E[0, 4] = 1.0
    K_aug, _, _ = control.dlqr(A_aug, B_aug, cfg.q * E.T @ E, np.array([[cfg.rho]]))
    K_aug = np.asarray(K_aug).ravel()
    np.testing.assert_allclose(ctrl.K, K_aug[:4] @ S, rtol=1e-6)
    kw = np.zeros(p)
    preview_on_lags(ar, ctrl.Kf, kw, np.zeros(p), np.zeros(ctrl.Kf.size), np.zeros(p))
    np.testing.assert_allclose(kw, K_aug[4:], rtol=1e-5, atol=1e-8 * np.abs(K_aug[4:]).max())


def test_kalman_gain_matches_dlqe():
    cfg = LQGConfig(encoder_std_m=0.03, odometer_std_m=2e-5)
    L, _, _ = control.dlqe(np.ones((1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.array([[cfg.odometer_std_m**2]]),
                           np.array([[cfg.encoder_std_m**2]]))
    # with A = 1 the predictor-form gain of dlqe equals the current-form gain
    assert kalman_gain(cfg) == pytest.approx(float(np.asarray(L).ravel()[0]), rel=1e-9)


@pytest.mark.parametrize("name", CAUSAL)
def test_causal_future_changes_do_not_change_past_commands(name, moderate_inputs):
    inp = moderate_inputs
    cut = int(round(100.0 / inp.dt_s))
    ref = inp.reference.copy()
    ref[:, cut:] *= 1.5
    altered = dataclasses.replace(inp, reference=ref, z_winch=-ref[0] + inp.setpoint)
    a = baselines.make(name).run(inp)
    b = baselines.make(name).run(altered)
    np.testing.assert_array_equal(a.command[:cut], b.command[:cut])
    assert not np.array_equal(a.command[cut + 100:], b.command[cut + 100:])


@pytest.mark.parametrize("cls", [FFPDController, LQGController, MPCPredictController])
def test_designs_on_nominal_not_on_the_true_plant(cls, moderate_inputs):
    truth = WinchParams(viscous_friction=1.3e4, swash_time_constant_s=1.2)
    inp = dataclasses.replace(moderate_inputs, plant=truth)
    default = cls().run(inp)
    explicit = cls(nominal=WinchParams()).run(inp)
    informed = cls(nominal=truth).run(inp)
    np.testing.assert_array_equal(default.command, explicit.command)
    assert not np.array_equal(default.command, informed.command)


@pytest.mark.parametrize("name,floor", [("ff-pd", 97.0), ("lqg", 99.9), ("mpc-predict", 99.9),
                                        ("mpc-predict-6s", 99.9)])
def test_short_moderate_run_compensates(name, floor, moderate_inputs):
    from ahc_env.metrics import score

    h = baselines.make(name).run(moderate_inputs)
    s = score(h.t_s, h.z_winch, h.rope, h.command, h.swash, (60.0, 150.0), 1.0)
    assert s.heave_compensation_pct > floor


def test_longer_horizon_pays_where_the_end_stops_bind():
    """``mpc-predict-6s`` exists because planning the swash's end stops 6 s ahead beats 4 s in a
    saturating beam sea (seed 23, neither an evaluation, other nor selection seed, 200 s scored:
    measured 73.22 % against 74.01); in a moderate sea, where no stop binds, the two agree."""
    from eval.policies import resolve_policy
    from eval.runners import run_controller

    def scored(name, prepared):
        return run_controller(resolve_policy(name), prepared, keep_plot=False).metrics["heave_compensation_pct"]

    beam = prepare([get_scenario("rough-beam")], seed=23, scored_s=200.0)[0]
    assert scored("mpc-predict-6s", beam) > scored("mpc-predict", beam) + 0.3
    calm = prepare([get_scenario("moderate")], seed=23, scored_s=90.0)[0]
    assert scored("mpc-predict-6s", calm) == pytest.approx(scored("mpc-predict", calm), abs=0.01)


def test_predictive_mpcs_ride_through_the_long_swell_that_broke_least_squares():
    """In a 17 s swell (Hs 2 m, head seas, other seed 12) the predictor's refit at 990 s went
    unstable before its fit was made stable (a pole of modulus 1.74): ``mpc-predict`` scored
    -203 % and ``mpc-predict-6s`` -243 % (README "A defect found here"); ``lqg`` 99.99."""
    from eval.policies import resolve_policy
    from eval.runners import run_controller

    swell = prepare([get_scenario("moderate", hs=2.0, tp=17.0, heading=180.0)], seed=12, scored_s=1000.0)[0]
    for name in ("mpc-predict", "mpc-predict-6s"):
        assert run_controller(resolve_policy(name), swell, keep_plot=False).metrics["heave_compensation_pct"] > 99.0


@pytest.mark.parametrize("name", CAUSAL)
def test_nan_measurements_raise(name, moderate_inputs):
    noise = moderate_inputs.noise.copy()
    noise[1234] = np.nan
    with pytest.raises(ValueError, match="noise contains NaN"):
        baselines.make(name).run(dataclasses.replace(moderate_inputs, noise=noise))


def test_bad_config_raises():
    with pytest.raises(ValueError, match="rho"):
        LQGConfig(rho=0.0)
    with pytest.raises(ValueError, match="window_s"):
        LQGConfig(fit_s=200.0, window_s=100.0)
