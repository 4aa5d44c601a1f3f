"""Reproduce Tables 4-6 of the study: the four controllers (and variants) on the three seas.

With ``histories`` the net-heave records are the study authors' own (an ``.npz`` with ``t`` and
``z_winch_slight|moderate|rough`` at a uniform step; optional ``disturbance``/``noise`` with
their own ``*_t``); without, they are this package's (evaluation seed ``seed``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

import baselines
from ahc_env.metrics import SCORED_S, WARMUP_S
from ahc_env.plant import WinchParams
from ahc_env.sea.record import SampledSignal
from baselines.base import LoopInputs, loop_inputs
from eval.paper import PAPER_COMPENSATION_PCT, TABLE_LABELS
from eval.policies import as_policy
from eval.runners import Prepared, RunRecord, run_controller
from eval.scenarios import EVAL_SIM_DT, SEA_STATE_SCENARIOS, get_scenario
from eval.suite import run_one

#: Controllers of the reproduction: the paper's four, the variants SPEC asks for, the limit.
REPRODUCE_CONTROLLERS = ("pd", "lqi", "mpc", "smc", "mpc-causal", "mpc-tuned", "smc-eq37", "smc-fd", "oracle")
HISTORY_ARRAYS = ("t",) + tuple(f"z_winch_{s}" for s in SEA_STATE_SCENARIOS)


def load_histories(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read the authors' histories, checking that every array the reproduction needs is there."""
    try:
        with np.load(path) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except FileNotFoundError:
        raise ValueError(f"histories file {os.fspath(path)!r} does not exist") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"histories file {os.fspath(path)!r} is not a readable .npz archive ({exc})") from None
    missing = [k for k in HISTORY_ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"histories file {os.fspath(path)!r} lacks arrays {missing}; it needs {list(HISTORY_ARRAYS)}")
    for key in ("disturbance", "noise"):
        if key in arrays and f"{key}_t" not in arrays:
            raise ValueError(f"histories file has {key!r} but not its time axis {key + '_t'!r}")
    return arrays


def _uniform_step(t: np.ndarray, name: str) -> float:
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0 or not np.allclose(dt, dt[0], rtol=1e-6, atol=1e-9) or dt[0] <= 0:
        raise ValueError(f"{name} must be uniformly spaced and increasing")
    return float(dt[0])


def _held(values: np.ndarray, t: np.ndarray, n: int, dt_s: float) -> np.ndarray:
    """``values`` sampled at ``t`` held (zero-order) onto the plant grid of ``n`` points."""
    step = _uniform_step(t, "the disturbance/noise time axis")
    idx = np.minimum((np.arange(n) * dt_s / step + 1e-9).astype(np.int64), values.size - 1)
    if n * dt_s > t[-1] + step:
        raise ValueError(f"the histories' disturbance/noise cover {t[-1]:g} s; the run needs {n * dt_s:g} s")
    return np.asarray(values, dtype=float)[idx]


def history_inputs(arrays: dict[str, np.ndarray], sea: str, scored_s: float, disturbance: bool = False,
                   noise: bool = False, dt_s: float = EVAL_SIM_DT) -> LoopInputs:
    """Loop inputs at the plant step from the authors' record of ``sea``."""
    z = SampledSignal(arrays[f"z_winch_{sea}"], _uniform_step(arrays["t"], "t"))
    run_s = WARMUP_S + scored_s
    if run_s > z.end_s:
        raise ValueError(f"the histories cover {z.end_s:g} s; --duration {scored_s:g} needs {run_s:g} s")
    n = int(round(run_s / dt_s))
    d = _held(arrays["disturbance"], arrays["disturbance_t"], n, dt_s) if disturbance else None
    m = _held(arrays["noise"], arrays["noise_t"], n + 1, dt_s) if noise else None
    return loop_inputs(z, WinchParams(), dt_s, run_s, disturbance=d, noise=m)


def row(result: RunRecord, sea: str) -> dict[str, Any]:
    """A reproduction row with the paper's figure beside ours."""
    label = TABLE_LABELS.get(result.policy.name, result.policy.name)
    paper = PAPER_COMPENSATION_PCT.get(sea, {}).get(label)
    s = result.score
    return {
        "sea_state": sea, "controller": label,
        "rms_uncompensated_m": s.rms_uncompensated_m, "rms_compensated_m": s.rms_compensated_m,
        "heave_compensation_pct": s.heave_compensation_pct,
        "paper_heave_compensation_pct": paper,
        "difference_pct": None if paper is None else s.heave_compensation_pct - paper,
        "saturation_fraction": s.saturation_fraction, "rms_command": s.rms_command,
        "sim_wall_s": result.sim_wall_s,
    }


def reproduce(histories: str | os.PathLike[str] | None = None, scored_s: float = SCORED_S, seed: int = 0,
              controllers: Iterable[str] = REPRODUCE_CONTROLLERS,
              progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Rows of Tables 4-6 (ours next to the paper's), one per sea state and controller."""
    arrays = load_histories(histories) if histories is not None else None
    names = [str(c).lower() for c in controllers]
    for name in names:
        if name not in baselines.NAMES:
            raise ValueError(f"unknown controller {name!r}; valid names: {', '.join(baselines.NAMES)}")
    rows = []
    for sea in SEA_STATE_SCENARIOS:
        scenario = get_scenario(sea)
        inputs = history_inputs(arrays, sea, scored_s) if arrays is not None else None
        for name in names:
            if progress:
                progress(f"{sea} {name}")
            policy = as_policy(baselines.make(name))
            if inputs is None:
                result = run_one(policy, scenario, seed, scored_s)
            else:
                result = run_controller(policy, Prepared.records(inputs, scenario, scored_s), keep_plot=False)
            rows.append(row(result, sea))
    return rows
