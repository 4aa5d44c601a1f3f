"""Benchmark: real-time factor of the causal controllers (ff-pd, lqg, the MPCs) on a 1060 s
record (1 ms plant), against the paper's PD in the same run, and the predictor's update cost.

Real-time factor = simulated seconds / wall seconds of the closed loop (best of ``--repeats``
after a warm-up run that loads the compiled loops). Goals (the causal-limit issue): ff-pd and
lqg >= 10000x, mpc-predict >= 1000x; a predictor update <= 20 us per sample (the compiled
kernel as the loops call it, refits included, and the Python method).

``--forecast`` prints instead the README's forecast-accuracy table: the predictor run causally
over each sea's 1060 s record at 20 Hz (evaluation seed 0; first fit after 30 s, refit every
60 s on the last 120 s), rms forecast error as % of the signal's rms per horizon.

Run: ``python benchmarks/bench_causal.py [--sea moderate] [--repeats 3] [--forecast]``.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import baselines
from ahc_env.envs.episode import measured_heave
from ahc_env.sensors.compensation import DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S, compensate_heave
from ahc_env.sensors.predictor import ARPredictor, ar_refit_nb, ar_update_nb, forecast_errors
from baselines.base import episode_loop_inputs
from eval.scenarios import HARD_SCENARIOS, SEA_STATE_SCENARIOS, get_scenario

#: Horizons of the forecast-accuracy table, s.
FORECAST_HORIZONS_S = (0.5, 1.0, 2.0, 4.0, 8.0)


@numba.njit(cache=True)
def _updates(z, coef, lags, ring, scratch, refit_every):
    count = 0
    for k in range(z.shape[0]):
        ar_update_nb(coef, lags, ring, count, z[k])
        count += 1
        if refit_every > 0 and count % refit_every == 0:
            ar_refit_nb(coef, ring, count, coef.shape[0], scratch)
    return count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sea", default="moderate")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--forecast", action="store_true", help="print the forecast-accuracy table")
    args = parser.parse_args()
    if args.forecast:
        forecast_table()
        return
    scenario = get_scenario(args.sea)
    config = scenario.config(1000.0)
    episode = scenario.episode(0)
    inputs = episode_loop_inputs(episode, config.sim_dt, config.episode_s)
    simulated = inputs.t_s[-1]
    print(f"{args.sea}, {simulated:g} s simulated at a {inputs.dt_s * 1e3:g} ms plant step")
    print(f"{'controller':<14} {'wall s':>8} {'real-time x':>12} {'vs pd':>7}")
    rtf = {}
    for name in ("pd", "ff-pd", "lqg", "mpc-predict", "mpc-predict-6s"):
        controller = baselines.make(name)
        controller.run(inputs)
        walls = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            controller.run(inputs)
            walls.append(time.perf_counter() - t0)
        rtf[name] = simulated / min(walls)
        print(f"{name:<14} {min(walls):8.4f} {rtf[name]:12.0f} {rtf[name] / rtf['pd']:7.2f}")

    z = episode.net_heave.evaluate(np.arange(0.0, simulated, 0.05), 0)
    pred = ARPredictor()
    pred.fit(z[:600])
    coef, lags = pred.coef.copy(), pred.lags.copy()
    ring, scratch = np.zeros(pred.window), np.zeros(pred.window)
    _updates(z[:1300], coef.copy(), lags.copy(), ring.copy(), scratch, pred.refit_every)
    t0 = time.perf_counter()
    n = _updates(z, coef, lags, ring, scratch, pred.refit_every)
    kernel_us = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for s in z[600:]:
        pred.update(s)
    method_us = (time.perf_counter() - t0) / (z.size - 600) * 1e6
    print(f"predictor update (AR({pred.order}), refit every {pred.refit_every}): compiled kernel "
          f"{kernel_us:.3f} us/sample, ARPredictor.update {method_us:.2f} us/sample")


def forecast_table() -> None:
    """Markdown table of the predictor's rms forecast error (% of the signal's rms).

    The predictor forecasts what it is fed: the motion sensor's heave (the exact net heave under
    the ideal sensor), under a real MRU compensated for its heave filter as the causal controllers
    compensate it (:func:`ahc_env.sensors.compensation.compensate_heave`); the error is that of
    its own signal, so the sensor's remaining error comes on top (``python -m eval.sensor_table``).
    """
    print("| scenario | " + " | ".join(f"{h:g} s" for h in FORECAST_HORIZONS_S) + " |")
    print("|---|" + "---:|" * len(FORECAST_HORIZONS_S))
    for name in SEA_STATE_SCENARIOS + HARD_SCENARIOS:
        scenario = get_scenario(name)
        episode = scenario.episode(0)
        z = measured_heave(episode, np.arange(0.0, scenario.window()[1], 0.05))
        if episode.mru_output is not None:
            z = compensate_heave(z, episode.mru_output.params, 0.05, DEFAULT_BAND_RAD_S, DEFAULT_GAIN_WINDOW_S)
        z = z[:, 0]
        err = forecast_errors(z, 0.05, 600, FORECAST_HORIZONS_S)
        print(f"| {name} | " + " | ".join(f"{100 * err[h]:.2g}" for h in FORECAST_HORIZONS_S) + " |")


if __name__ == "__main__":
    main()
