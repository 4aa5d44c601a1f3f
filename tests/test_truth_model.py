"""Truth and model apart: no controller but the oracle reads the scenario's true plant.

A controller designs on its own nominal model (``Controller.nominal``); ``LoopInputs.plant`` is
the truth, and the closed loop simulates it through one helper,
:func:`baselines.base.simulated_plant`. Two independent checks:

1. **Reads of the truth are recorded.** The controller gets a :class:`WatchedInputs`, a
   ``LoopInputs`` whose ``plant`` attribute records every read made while
   ``simulated_plant`` is not on the call stack (it walks the frames). A controller that
   designs anything on ``inputs.plant`` (a gain, a QP, a cache keyed on it, or a copy passed
   on) has to read that attribute somewhere else, so this catches future controllers too, with
   whatever compiled loop they bring, without knowing their internals.
2. **Design artefacts do not move with the truth.** The compiled loops' entry points
   (:func:`baselines.closed_loop.simulate_law_nb`, :func:`baselines.mpc.simulate_mpc_nb`,
   :func:`baselines.causal_loop.causal_loop`) are
   wrapped to record the arguments they receive. For two runs whose inputs differ ONLY in
   ``plant`` (the paper's winch vs heavier, more viscous, with a tighter swash stop), every
   argument that is a law parameter (gains, SMC rows, QP matrices, limits) must be identical,
   while the simulated plant's arguments and the histories differ (the truth did change).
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
from ahc_env.plant import WinchParams
from ahc_env.sea import SampledSignal
from baselines.base import LoopInputs, loop_inputs, simulated_plant
from baselines.lqi import LQIController, lqi_gain

NOMINAL = WinchParams()
# A truth that differs from the nominal in every way a model-based design would notice.
TRUTH = NOMINAL.with_overrides(viscous_friction=1.3e4, payload_mass_kg=2000.0, swash_limit=0.9)
# The arguments of each compiled loop that belong to the simulation (the true plant) or are
# output buffers; every other argument is designed by the controller.
SIMULATION_ARGS = {
    "simulate_law_nb": {"plant_coef", "rope", "command", "swash"},
    "simulate_mpc_nb": {"plant_coef", "plant_swash_limit", "command", "swash", "rope", "solve_ns",
                        "iters", "status", "n_active", "pred_viol"},
    "causal_loop": {"plant_coef", "command", "swash", "rope", "solve_ns"},
}
MODULES = {"simulate_law_nb": baselines.closed_loop, "simulate_mpc_nb": baselines.mpc,
           "causal_loop": baselines.causal_loop}
HELPER_CODE = simulated_plant.__code__


class WatchedInputs(LoopInputs):
    """LoopInputs that records reads of ``plant`` made outside :func:`simulated_plant`."""

    def __getattribute__(self, name):
        if name == "plant":
            frame = sys._getframe(1)
            allowed = False
            while frame is not None:
                if frame.f_code is HELPER_CODE:
                    allowed = True
                    break
                frame = frame.f_back
            if not allowed:
                caller = sys._getframe(1)
                object.__getattribute__(self, "reads").append(f"{caller.f_code.co_filename}:{caller.f_lineno}")
        return object.__getattribute__(self, name)


def watched(inputs: LoopInputs, plant: WinchParams) -> WatchedInputs:
    values = {f.name: getattr(inputs, f.name) for f in dataclasses.fields(LoopInputs)}
    values["plant"] = plant
    w = WatchedInputs(**values)
    object.__setattr__(w, "reads", [])
    return w


@pytest.fixture(scope="module")
def base_inputs():
    t = np.arange(301) * 0.1
    z = 0.8 * np.sin(2 * np.pi * t / 9.0) + 0.3 * np.sin(2 * np.pi * t / 5.3 + 1.0)
    noise = 1e-4 * np.random.default_rng(0).normal(size=20001)
    return loop_inputs(SampledSignal(z, 0.1), NOMINAL, 1e-3, 20.0, noise=noise)


@pytest.fixture
def recorder(monkeypatch):
    """Record (a copy of) the designed arguments and the simulation arguments of every loop call."""
    calls = []
    for fname, module in MODULES.items():
        original = getattr(module, fname)
        sig = inspect.signature(original.py_func)

        def wrapper(*args, _original=original, _sig=sig, _fname=fname):
            bound = _sig.bind(*args).arguments
            design = {k: copy.deepcopy(v) for k, v in bound.items() if k not in SIMULATION_ARGS[_fname]}
            sim = {k: copy.deepcopy(v) for k, v in bound.items() if k in ("plant_coef", "plant_swash_limit")}
            calls.append((_fname, design, sim))
            return _original(*args)

        monkeypatch.setattr(module, fname, wrapper)
    return calls


def run_recorded(controller, inputs, calls):
    start = len(calls)
    history = controller.run(inputs)
    return history, calls[start:]


def assert_same_design(a, b):
    assert len(a) == len(b) >= 1
    for (fa, da, _), (fb, db, _) in zip(a, b):
        assert fa == fb and da.keys() == db.keys()
        for key in da:
            assert np.array_equal(np.asarray(da[key]), np.asarray(db[key])), f"{fa}: {key} follows the true plant"


NON_ORACLE = [n for n in baselines.NAMES if baselines.make(n).knowledge != "oracle"]


def test_only_the_oracle_is_excluded():
    assert [n for n in baselines.NAMES if n not in NON_ORACLE] == ["oracle"]


@pytest.mark.parametrize("nominal", [None, TRUTH.with_overrides(payload_mass_kg=1500.0)], ids=["default", "user"])
@pytest.mark.parametrize("name", NON_ORACLE)
def test_controllers_never_read_the_true_plant(base_inputs, recorder, name, nominal):
    controller = baselines.make(name, nominal=nominal)
    assert controller.nominal == (NOMINAL if nominal is None else nominal)
    moderate, heavy = watched(base_inputs, NOMINAL), watched(base_inputs, TRUTH)
    h_mod, calls_mod = run_recorded(controller, moderate, recorder)
    h_heavy, calls_heavy = run_recorded(controller, heavy, recorder)
    assert moderate.reads == [] and heavy.reads == [], moderate.reads + heavy.reads
    assert_same_design(calls_mod, calls_heavy)
    # ... while the simulated plant and what it did follow the truth
    assert not np.array_equal(calls_mod[0][2]["plant_coef"], calls_heavy[0][2]["plant_coef"])
    assert np.max(np.abs(h_mod.rope - h_heavy.rope)) > 1e-6


@pytest.mark.parametrize("name", [n for n in NON_ORACLE if n != "pd"])
def test_the_nominal_model_is_what_they_design_on(base_inputs, recorder, name):
    # Not vacuous: the model-based designs do change with the nominal model.
    _, default = run_recorded(baselines.make(name), base_inputs, recorder)
    _, other = run_recorded(baselines.make(name, nominal=TRUTH), base_inputs, recorder)
    with pytest.raises(AssertionError, match="follows the true plant"):
        assert_same_design(default, other)


def test_a_controller_that_reads_the_truth_is_caught(base_inputs, recorder):
    class Cheater(LQIController):
        name = "lqi-cheat"

        def run(self, inputs):
            self.law_params = lqi_gain(self.config, inputs.plant)
            return super().run(inputs)

    moderate, heavy = watched(base_inputs, NOMINAL), watched(base_inputs, TRUTH)
    _, calls_mod = run_recorded(Cheater(), moderate, recorder)
    _, calls_heavy = run_recorded(Cheater(), heavy, recorder)
    assert len(heavy.reads) == 1 and __file__ in heavy.reads[0]
    with pytest.raises(AssertionError, match="law_params follows the true plant"):
        assert_same_design(calls_mod, calls_heavy)


def test_the_oracle_reads_the_truth(base_inputs):
    # The oracle's class is to know the truth: it designs its QP on inputs.plant.
    long_inputs = loop_inputs(SampledSignal(np.sin(np.arange(800) * 0.1), 0.1), NOMINAL, 1e-3, 70.0)
    w = watched(long_inputs, TRUTH)
    oracle = baselines.make("oracle")
    assert oracle.knowledge == "oracle"
    oracle.run(w)
    assert len(w.reads) > 0
