"""PD, LQI and SMC as the paper tuned them, the shared closed loop, and the registry."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.optimize import brentq

import baselines
from ahc_env.metrics import score
from ahc_env.plant import WinchParams, state_space
from ahc_env.sea import SampledSignal
from baselines.base import loop_inputs
from baselines.closed_loop import LAW_LQI, LAW_PD, run_law
from baselines.lqi import PAPER_GAIN, LQIController, augmented_system, lqi_gain
from baselines.pd import (
    PDConfig,
    PDController,
    loop_analysis,
    pd_law_params,
    pd_transfer_function,
    plant_transfer_function,
)
from baselines.smc import SMCConfig, SMCController, finite_difference_derivatives, output_derivative_rows


@pytest.fixture(scope="module")
def records(authors_histories):
    return {sea: SampledSignal(authors_histories[f"z_winch_{sea}"], 0.1) for sea in ("slight", "moderate", "rough")}


@pytest.fixture(scope="module")
def full_inputs(records):
    return {sea: loop_inputs(sig, WinchParams(), 1e-3, 1060.0) for sea, sig in records.items()}


def _pct(history, window=(60.0, 1060.0)):
    return score(history.t_s, history.z_winch, history.rope, history.command, history.swash, window).heave_compensation_pct


def test_lqi_gain_reproduces_eq_29():
    np.testing.assert_allclose(lqi_gain(), PAPER_GAIN, rtol=1e-3)


def test_lqi_closed_loop_poles_need_continuous_time():
    a, b = augmented_system()
    poles = np.linalg.eigvals(a - b @ lqi_gain().reshape(1, 5))
    fastest = poles[np.argmin(poles.real)]
    assert fastest.real == pytest.approx(-401, rel=0.02) and abs(fastest.imag) == pytest.approx(404, rel=0.02)
    assert np.all(poles.real < 0)


def test_pd_loop_analysis_matches_expected_margins():
    la = loop_analysis()
    assert la.crossover_rad_s == pytest.approx(6.3, abs=0.1)
    assert la.gain_margin == pytest.approx(4.4, abs=0.1)
    assert la.phase_margin_deg == pytest.approx(74, abs=1.0)
    assert 1.0 < la.peak_sensitivity < 2.0  # the sensitivity peak is modest (Fig. 8)


def _loop_response(w):
    """``L(jw) = C(jw) G(jw)`` straight from the state space, without python-control."""
    ss, c = state_space(WinchParams()), PDConfig()
    g = np.array([ss.C @ np.linalg.solve(1j * wi * np.eye(4) - ss.A, ss.B) for wi in w])
    return (c.kp + c.kd * 1j * w / (c.tf * 1j * w + 1)) * g


def test_pd_loop_analysis_against_its_own_frequency_response():
    # Margins, crossovers and the sensitivity peak of loop_analysis (python-control's margin
    # on the transfer functions) against root-finding on L(jw) computed from (A, B, C).
    la = loop_analysis()
    wgc = brentq(lambda w: abs(_loop_response(np.array([w]))[0]) - 1.0, 1.0, 50.0, xtol=1e-12)
    assert la.crossover_rad_s == pytest.approx(wgc, rel=1e-6)
    assert la.phase_margin_deg == pytest.approx(180.0 + np.degrees(np.angle(_loop_response(np.array([wgc]))[0])),
                                                abs=1e-4)
    # phase crossover: Im L = 0 with Re L < 0 (the phase passes -180 deg)
    wpc = brentq(lambda w: _loop_response(np.array([w]))[0].imag, la.crossover_rad_s, 1e3, xtol=1e-12)
    assert _loop_response(np.array([wpc]))[0].real < 0
    assert la.phase_crossover_rad_s == pytest.approx(wpc, rel=1e-6)
    assert la.gain_margin == pytest.approx(1.0 / abs(_loop_response(np.array([wpc]))[0]), rel=1e-6)
    w = np.logspace(-2, 3, 4000)
    loop = _loop_response(w)
    assert la.peak_sensitivity == pytest.approx(np.max(np.abs(1.0 / (1.0 + loop))), rel=1e-9)
    # the closed loop T = L / (1 + L) python-control builds, against the hand-made one
    t_cl = control.feedback(pd_transfer_function() * plant_transfer_function(), 1)
    np.testing.assert_allclose(t_cl(1j * w), loop / (1.0 + loop), rtol=1e-6)


def test_plant_transfer_function_high_frequency_gain_is_ca3b():
    g = plant_transfer_function()
    w = 1e5
    assert abs(g(1j * w)) * w**4 == pytest.approx(2106, rel=1e-2)


def test_pd_loop_against_python_control_linear_simulation(records):
    # Small signals stay off the end stops, so the 1 kHz loop must follow the continuous
    # closed loop T(s) = CG / (1 + CG) that python-control simulates independently.
    sig = records["slight"]
    inputs = loop_inputs(sig, WinchParams(), 1e-3, 60.0)
    history = PDController().run(inputs)
    assert np.max(np.abs(history.swash)) < 1.0
    loop = pd_transfer_function() * plant_transfer_function()
    t_cl = control.feedback(loop, 1)
    response = control.forced_response(t_cl, inputs.t_s, inputs.reference[0])
    err = np.abs(np.asarray(response.outputs) - history.rope)
    assert err.max() < 0.01 * np.max(np.abs(inputs.reference[0]))


def test_lqi_loop_against_python_control_linear_simulation(records):
    inputs = loop_inputs(records["slight"], WinchParams(), 1e-3, 30.0)
    history = LQIController().run(inputs)
    a, b = augmented_system()
    k = lqi_gain().reshape(1, 5)
    br = np.zeros((5, 1))
    br[4, 0] = 1.0  # xi' = r - y
    closed = control.ss(a - b @ k, br, np.array([[0, 0, 0, 1, 0]]), 0)
    response = control.forced_response(closed, inputs.t_s, inputs.reference[0])
    assert np.max(np.abs(np.asarray(response.outputs) - history.rope)) < 0.01 * np.max(np.abs(inputs.reference[0]))


@pytest.mark.parametrize("sea, pd_paper, lqi_paper", [("slight", 86.64, 82.82), ("moderate", 89.77, 87.09),
                                                      ("rough", 92.10, 89.98)])
def test_pd_and_lqi_against_tables_4_to_6(full_inputs, sea, pd_paper, lqi_paper):
    pd = _pct(PDController().run(full_inputs[sea]))
    lqi = _pct(LQIController().run(full_inputs[sea]))
    assert pd == pytest.approx(pd_paper, abs=2.0)
    if sea == "rough":
        # Measured here: the swash end stops drive this LQI into a bang-bang limit cycle near
        # 700 s of the authors' rough record (README: reproduction notes); it is the worst
        # controller there, as the paper finds, but far below its 89.98%.
        assert lqi < pd
    else:
        assert lqi == pytest.approx(lqi_paper, abs=2.0)


def test_smc_model_based_tracks_exactly_and_variants_degrade(full_inputs):
    inputs = full_inputs["moderate"]
    exact = _pct(SMCController().run(inputs))
    printed = _pct(SMCController(SMCConfig(divide_by_ca3b=False), name="smc-eq37").run(inputs))
    fd = _pct(SMCController(SMCConfig(derivatives="finite-difference"), name="smc-fd").run(inputs))
    assert exact > 99.9  # an exact inverse of the model with exact reference derivatives
    assert printed < exact - 50 and fd < exact - 50


def test_smc_uses_model_derivatives():
    rows = output_derivative_rows()
    ss = state_space(WinchParams())
    for i in range(3):
        assert rows[i] @ ss.B == 0.0  # relative degree 4
    assert rows[3] @ ss.B == pytest.approx(2106, rel=1e-3)
    r = np.sin(np.arange(2001) * 1e-3)
    d = finite_difference_derivatives(r, 1e-3, 1e-3)
    np.testing.assert_allclose(d[1][10:], np.cos(np.arange(2001) * 1e-3)[10:], atol=2e-3)


def test_command_limit_changes_tables_by_under_a_tenth_of_a_point(full_inputs):
    inputs = full_inputs["moderate"]
    for law, law_params in ((LAW_PD, pd_law_params()), (LAW_LQI, lqi_gain())):
        limited = _pct(run_law(law, law_params, inputs, command_limit=200.0))
        free = _pct(run_law(law, law_params, inputs, command_limit=np.inf))
        assert abs(limited - free) < 0.1


def test_runs_are_bit_for_bit_reproducible(full_inputs):
    inputs = full_inputs["slight"]
    for name in ("pd", "lqi", "smc"):
        a, b = baselines.make(name).run(inputs), baselines.make(name).run(inputs)
        assert np.array_equal(a.rope, b.rope) and np.array_equal(a.command, b.command)


def test_registry_names_and_errors():
    for name in baselines.NAMES:
        controller = baselines.make(name.upper())
        assert controller.knowledge in ("causal", "preview", "oracle")
        assert controller.control_dt > 0
    with pytest.raises(ValueError, match="valid names: pd, lqi"):
        baselines.make("pid")
    with pytest.raises(NotImplementedError, match="run"):
        PDController().predict(np.zeros(9))
    with pytest.raises(ValueError, match="derivatives"):
        SMCConfig(derivatives="spline")
    assert PDConfig().tf == 0.03


def test_run_law_holds_a_sampled_law_and_refuses_bad_arguments(records):
    inputs = loop_inputs(records["slight"], WinchParams(), 1e-3, 10.0)
    gains = pd_law_params()
    held = run_law(LAW_PD, gains, inputs, steps_per=50)
    blocks = held.command[:-1].reshape(-1, 50)
    assert np.all(blocks == blocks[:, :1]) and not np.array_equal(held.rope, run_law(LAW_PD, gains, inputs).rope)
    with pytest.raises(ValueError, match="steps_per"):
        run_law(LAW_PD, gains, inputs, steps_per=0)
    with pytest.raises(ValueError, match="law_params must have shape"):
        run_law(LAW_LQI, gains, inputs)
    with pytest.raises(ValueError, match="law must be one of"):
        run_law(7, gains, inputs)
    with pytest.raises(ValueError, match="nominal must be a WinchParams"):
        baselines.make("lqi", nominal={"payload_mass_kg": 500.0})
