"""Every policy sees what the sensor option gives: causal controllers feed on the motion sensor.

Under ``mru="realistic"`` the causal classical controllers (PD, LQI, mpc-causal, smc-fd) must
track the heave as the MRU shows it and never receive the true net heave; the preview
controllers read the true reference (their class: the true future over a horizon, or
derivatives no sensor gives) and the oracle the whole truth. Two independent checks, in the
manner of ``tests/test_truth_model.py``:

1. **Reads of the truth are recorded.** A causal controller gets a ``LoopInputs`` whose
   ``reference`` attribute (the truth's reference and exact derivatives) records every read.
2. **What the compiled loops receive.** The loops' entry points are wrapped to record their
   arguments; every argument is compared with the true heave and its derivatives (none may
   equal any of them for a causal controller) and the reference argument with the signal the
   sensor shows (bit for bit), for ff-pd, lqg and mpc-predict after the compensation of its
   heave filter (:func:`baselines.causal_loop.compensated_measurement`), which reads only it.

With the ideal sensor nothing may change: the measured reference is the exact signal bit for bit
and the histories equal those of the reference path.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import sys

import numpy as np
import pytest

import baselines
import baselines.causal_loop
import baselines.closed_loop
import baselines.mpc
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import draw_episode, measured_heave
from ahc_env.sensors.compensation import DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S
from baselines.base import LoopInputs, episode_loop_inputs, loop_inputs
from baselines.causal_loop import compensated_measurement
from baselines.oracle import OracleConfig, OracleController
from baselines.smc import finite_difference_derivatives

SIM_DT = 1e-3
EPISODE_S = 20.0
MODULES = {"simulate_law_nb": baselines.closed_loop, "simulate_mpc_nb": baselines.mpc,
           "causal_loop": baselines.causal_loop}
# The argument holding the reference the loop tracks, per compiled loop.
REFERENCE_ARG = {"simulate_law_nb": "ref", "simulate_mpc_nb": "ref", "causal_loop": "ref"}
OUTPUT_ARGS = {"rope", "command", "swash", "solve_ns", "iters", "status", "n_active", "pred_viol"}
CAUSAL = [n for n in baselines.NAMES if baselines.make(n).knowledge == "causal"]
# The controllers whose closed loop is one of MODULES' (a new controller with its own compiled
# loop is still covered by the reads of the truth, check 1).
LOOP_CAUSAL = ["pd", "lqi", "mpc-causal", "smc-fd", "ff-pd", "ff-pd-history", "lqg", "mpc-predict", "mpc-predict-6s",
               "mpc-predict-6s-history"]
LOOP_PREVIEW = ["mpc", "mpc-tuned", "smc", "smc-eq37"]
# The causal controllers that compensate the fitted MRU's heave filter before their law reads it.
COMPENSATING = ["ff-pd", "lqg", "mpc-predict", "mpc-predict-6s"]


def _config(mru: str, setpoint: bool = False) -> AHCConfig:
    return AHCConfig.from_kwargs(sea_state="moderate", mru=mru, episode_s=EPISODE_S, control_dt=0.05,
                                 sim_dt=SIM_DT, record_s=400.0, rope_travel_m=1e3,
                                 setpoint_step=(5.0, 12.0, 0.5) if setpoint else None)


def _inputs(mru: str, setpoint: bool = False, seed: int = 3) -> tuple[LoopInputs, object]:
    episode = draw_episode(_config(mru, setpoint), np.random.SeedSequence(seed))
    return episode_loop_inputs(episode, SIM_DT, EPISODE_S, setpoint=episode.setpoint), episode


@pytest.fixture(scope="module")
def realistic():
    return _inputs("realistic", setpoint=True)


@pytest.fixture(scope="module")
def ideal():
    return _inputs("ideal", setpoint=True)


class TruthWatched(LoopInputs):
    """LoopInputs that records every read of the true ``reference``."""

    def __getattribute__(self, name):
        if name == "reference":
            caller = sys._getframe(1)
            object.__getattribute__(self, "reads").append(f"{caller.f_code.co_filename}:{caller.f_lineno}")
        return object.__getattribute__(self, name)


def watched(inputs: LoopInputs) -> TruthWatched:
    w = TruthWatched(**{f.name: getattr(inputs, f.name) for f in dataclasses.fields(LoopInputs)})
    object.__setattr__(w, "reads", [])
    return w


@pytest.fixture
def recorder(monkeypatch):
    """Record a copy of every argument of every compiled-loop call."""
    calls = []
    for fname, module in MODULES.items():
        original = getattr(module, fname)
        sig = inspect.signature(original.py_func)

        def wrapper(*args, _original=original, _sig=sig, _fname=fname):
            bound = _sig.bind(*args).arguments
            calls.append((_fname, {k: copy.deepcopy(v) for k, v in bound.items() if k not in OUTPUT_ARGS}))
            return _original(*args)

        monkeypatch.setattr(module, fname, wrapper)
    return calls


def _truth_rows(inputs: LoopInputs) -> list[np.ndarray]:
    """The true heave in every form a loop could be handed: z_winch, the reference and its
    derivatives (with and without the setpoint)."""
    rows = [inputs.z_winch, -inputs.z_winch, inputs.reference[0] - inputs.setpoint]
    rows += [inputs.reference[i] for i in range(inputs.reference.shape[0])]
    return [np.asarray(r) for r in rows]


def _contains(arg: np.ndarray, row: np.ndarray) -> bool:
    a = np.asarray(arg)
    if a.dtype.kind != "f" or a.ndim == 0 or a.shape[-1] != row.size:
        return False
    return any(np.array_equal(r, row) for r in a.reshape(-1, row.size))


def test_realistic_sensor_differs_from_truth(realistic):
    inputs, episode = realistic
    t = inputs.t_s
    m = measured_heave(episode, t)
    assert episode.mru_output is not None
    assert np.array_equal(inputs.measured_reference[0], -m[:, 0] + inputs.setpoint)
    assert np.array_equal(inputs.measured_reference[1:], -m[:, 1:].T)
    # The MRU's error is centimetres: far from round-off, well below the heave itself.
    err = np.abs(inputs.measured_reference[0] - inputs.reference[0])
    assert 1e-4 < err.max() < 0.3 * np.abs(inputs.z_winch).max()


def test_the_loops_lists_are_the_registry():
    assert set(LOOP_CAUSAL) <= set(CAUSAL)
    assert all(baselines.make(n).knowledge == "preview" for n in LOOP_PREVIEW)


@pytest.mark.parametrize("name", CAUSAL)
def test_causal_controllers_never_read_the_true_reference(name, realistic):
    inputs, _ = realistic
    w = watched(inputs)
    baselines.make(name).run(w)
    assert w.reads == [], f"{name} read the true reference at {w.reads}"


@pytest.mark.parametrize("name", LOOP_CAUSAL)
def test_causal_loops_never_receive_the_true_heave(name, realistic, recorder):
    inputs, _ = realistic
    start = len(recorder)
    baselines.make(name).run(inputs)
    calls = recorder[start:]
    assert calls, f"{name} ran no recorded compiled loop"
    truth = _truth_rows(inputs)
    for fname, args in calls:
        for key, value in args.items():
            for row in truth:
                assert not _contains(value, row), f"{name}: {fname} argument {key!r} is the true heave"
        ref = np.asarray(args[REFERENCE_ARG[fname]])
        if name == "smc-fd":
            expected = finite_difference_derivatives(inputs.measured_reference[0], inputs.dt_s, 0.1)
        elif name.endswith("-history"):  # the heave estimated from its last 10 s of compensated samples
            expected = compensated_measurement(inputs, inputs.steps_per(0.05), DEFAULT_BAND_RAD_S,
                                               DEFAULT_GAIN_WINDOW_S, 10.0)[0]
        elif name in COMPENSATING:
            expected = compensated_measurement(inputs, inputs.steps_per(0.05), DEFAULT_BAND_RAD_S,
                                                  DEFAULT_GAIN_WINDOW_S)[0]
        else:
            expected = inputs.measured_reference[0]
        got = ref if ref.ndim == expected.ndim else ref[0]
        assert np.array_equal(got, expected), f"{name} does not track the measured heave"


@pytest.mark.parametrize("name", LOOP_PREVIEW)
def test_preview_controllers_read_the_true_reference(name, realistic, recorder):
    inputs, _ = realistic
    start = len(recorder)
    baselines.make(name).run(inputs)
    (fname, args), = recorder[start:]
    ref = np.asarray(args[REFERENCE_ARG[fname]])
    truth = inputs.reference if ref.ndim == 2 else inputs.reference[0]
    assert np.array_equal(ref, truth)


def test_sensor_moves_causal_scores_only(realistic, ideal):
    """Same sea (the MRU draws from its own seed): the causal controllers' histories change with
    the sensor, the preview controllers' and the oracle's are the same bit for bit."""
    (real, _), (ide, _) = realistic, ideal
    assert np.array_equal(real.z_winch, ide.z_winch) and np.array_equal(real.reference, ide.reference)
    for name in CAUSAL:
        a, b = baselines.make(name).run(real), baselines.make(name).run(ide)
        assert not np.array_equal(a.rope, b.rope), f"{name} ignores the sensor"
    for name in LOOP_PREVIEW:
        a, b = baselines.make(name).run(real), baselines.make(name).run(ide)
        assert np.array_equal(a.rope, b.rope) and np.array_equal(a.command, b.command), name
    oracle = OracleController(OracleConfig(window_s=(5.0, EPISODE_S)))
    a, b = oracle.run(real), oracle.run(ide)
    assert np.array_equal(a.command, b.command)


def test_ideal_measured_is_the_exact_signal_bit_for_bit(ideal):
    inputs, episode = ideal
    assert episode.mru_output is None
    exact = np.stack([episode.net_heave.evaluate(inputs.t_s, order) for order in range(3)])
    assert np.array_equal(inputs.measured_reference[0], -exact[0] + inputs.setpoint)
    assert np.array_equal(inputs.measured_reference[1:], -exact[1:])
    assert np.array_equal(inputs.measured_reference, inputs.reference[:3])


@pytest.mark.parametrize("name", ["pd", "lqi", "mpc-causal", "smc-fd"])
def test_ideal_sensor_runs_unchanged(name, ideal):
    """Handing the ideal sensor's signals explicitly (``measured=``) or not at all gives the same
    history bit for bit: the ideal-sensor leaderboard rows do not move."""
    inputs, episode = ideal
    explicit = loop_inputs(episode.net_heave, episode.winch, SIM_DT, EPISODE_S, episode.disturbance,
                           episode.noise, episode.setpoint, measured=measured_heave(episode, inputs.t_s))
    assert explicit.measured_reference is not inputs.measured_reference
    a, b = baselines.make(name).run(inputs), baselines.make(name).run(explicit)
    assert np.array_equal(a.rope, b.rope) and np.array_equal(a.command, b.command)


def test_measured_shape_is_checked(ideal):
    inputs, episode = ideal
    with pytest.raises(ValueError, match="measured must have shape"):
        loop_inputs(episode.net_heave, episode.winch, SIM_DT, EPISODE_S, measured=np.zeros((10, 3)))
    bad = np.zeros((inputs.t_s.size, 3))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="measured contains NaN"):
        loop_inputs(episode.net_heave, episode.winch, SIM_DT, EPISODE_S, measured=bad)
    with pytest.raises(ValueError, match="reference must have shape"):
        baselines.closed_loop.run_law(baselines.closed_loop.LAW_SMC, baselines.make("smc").law_params, inputs,
                                      inputs.measured_reference)
