"""The outcome's gradient (train/pathwise.py): its model of the closed loop checked against the env
itself, its gradient against finite differences of the env's own score, and the stage's run."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch as th
import yaml

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import N_MEASUREMENTS, OBS_NAMES, measurement_state_jacobian, observation_names
from ahc_env.envs.sb3 import make_sb3_vec_env
from ahc_env.envs.vector import AHCVectorEnv
from train.config import HYPERPARAMS_DIR, load_hyperparams, read_yaml
from train.distill import actor_parameters
from train.pathwise import (check_pathwise, control_period_transitions, fit_linear_head, head_sensitivity,
                            outcome_loss, pathwise, roll_out)
from train.train import VALIDATION_SEAS, new_model

#: A calm sea, short episodes: no end stop is reached, so the linearised closed loop is the env's.
CALM = {"episode_s": 20.0, "command_scale": 20.0, "preview": "predicted", "preview_steps": 8, "preview_dt": 0.25,
        "randomize": {"hs_m": [1.5, 2.5], "tp_s": [7.0, 10.0], "heading_deg": [0.0, 360.0]}}
#: Saturating seas (the detuned warm start holds the swash on a stop a tenth of the time).
ROUGH = {**CALM, "episode_s": 30.0, "randomize": {"hs_m": [5.0, 6.0], "tp_s": [9.0, 11.0], "heading_deg": [80.0, 100.0]}}


@pytest.fixture(autouse=True)
def _one_thread():
    th.set_num_threads(1)


def warm_model(env_kwargs, seed=0, gain=1.0):
    """A PPO of ``ppo-distill.yml`` as ``ahc-train`` starts it (the ``ff-pd`` law in its linear head,
    the MLP beside it at zero), its head scaled by ``gain`` (detuned below 1)."""
    cfg = load_hyperparams("ppo", HYPERPARAMS_DIR / "ppo-distill.yml")
    cfg.env_kwargs = {**cfg.env_kwargs, **env_kwargs}
    model = new_model(cfg, make_sb3_vec_env(2, seed=seed, **cfg.env_kwargs), seed)
    with th.no_grad():
        model.policy.action_net.weight.mul_(gain)
    return model, cfg.env_kwargs


def newest_frame(obs, config):
    return obs[:, (config.obs_history - 1) * N_MEASUREMENTS:]


def test_the_measurements_move_with_the_winch_state_as_the_jacobian_says_and_nothing_else_does():
    """Two envs on the same draw (encoder noise, a setpoint step, the realistic MRU read through its
    compensation and history estimate), their commands apart for the last half second: the newest
    frame differs by ``J (x2 - x1)`` (the env's own states), and the heave, the setpoint and the
    forecast not at all: the commands reach the observation only through the winch."""
    kwargs = {**ROUGH, "noise": "high", "setpoint_step": (5.0, 25.0, 1.0), "mru": "realistic", "mru_band_rad_s": 0.075,
              "mru_gain_window_s": 30.0, "mru_history_s": 10.0}
    config = AHCConfig.from_kwargs(**kwargs)
    envs = [AHCVectorEnv(num_envs=1, **kwargs) for _ in range(2)]
    for env in envs:
        env.reset(seed=[3])
    rng = np.random.default_rng(0)
    for k in range(300):
        a = rng.uniform(-0.04, 0.04, 1)
        for j, env in enumerate(envs):
            env.core.step(a + (0.03 if (j == 1 and k >= 290) else 0.0))
    x1, x2 = envs[0].core.x[0], envs[1].core.x[0]
    assert abs(x2[3] - x1[3]) > 1e-3  # the rope moved apart
    d_obs = newest_frame(envs[1].core.obs, config)[0].astype(float) - newest_frame(envs[0].core.obs, config)[0]
    jac = measurement_state_jacobian(envs[0].core.per_env[0, 1])
    predicted = jac @ (x2 - x1)
    np.testing.assert_allclose(d_obs[:N_MEASUREMENTS], predicted, rtol=2e-3, atol=2e-6)
    state_free = [OBS_NAMES.index(n) for n in ("net_heave", "net_heave_velocity", "net_heave_acceleration", "setpoint")]
    assert np.all(d_obs[state_free] == 0.0) and np.all(d_obs[N_MEASUREMENTS:] == 0.0)  # the preview too


def _score(model, kwargs, seeds):
    env = AHCVectorEnv(num_envs=len(seeds), **kwargs)
    env.reset(seed=list(seeds))
    config = AHCConfig.from_kwargs(**kwargs)
    r = roll_out(model.policy, env, observation_names(config).index("swash_angle"), config.winch.swash_limit)
    return r, config


def _loss_gradient(model, kwargs, seeds, first):
    rollout, config = _score(model, kwargs, seeds)
    phi, gam = control_period_transitions(config)
    params = actor_parameters(model.policy)
    loss, pct = outcome_loss(model.policy, rollout, first, phi, gam, config.command_scale, 0)
    grads = th.autograd.grad(loss, params)
    return pct, params, grads


@pytest.mark.parametrize("kwargs", [CALM, ROUGH], ids=["calm", "saturating"])
def test_the_gradient_is_the_derivative_of_the_envs_own_score(kwargs):
    """Along the gradient's direction, the change of the summed rms ratio (1 - compensation / 100)
    that the env's own rollouts give (central differences) is what the gradient predicts, to 2 %
    (measured: 0.01 % in the calm sea; 0.15 % in the saturating one, where the swash is held on a
    stop a tenth of the time): the nominal winch's linearisation along the trajectory, the stops'
    switching instants held, is the closed loop's derivative."""
    rtol = 0.02
    model, kwargs = warm_model(kwargs, gain=0.8)
    config = AHCConfig.from_kwargs(**kwargs)
    first = int(round(5.0 / config.control_dt))
    seeds = [11, 12, 13]
    pct, params, grads = _loss_gradient(model, kwargs, seeds, first)
    norm = float(th.sqrt(sum((g ** 2).sum() for g in grads)))
    assert norm > 0
    h = 1e-5 / norm
    scores = []
    for sign in (1.0, -1.0):
        with th.no_grad():
            for p, g in zip(params, grads):
                p.add_(sign * h * g)
        r, _ = _score(model, kwargs, seeds)
        e, z = r.error_m[first:], r.heave_m[first:]
        scores.append(np.sum(np.sqrt(np.mean(e ** 2, 0)) / np.sqrt(np.mean(z ** 2, 0))))
        with th.no_grad():
            for p, g in zip(params, grads):
                p.sub_(sign * h * g)
    measured = (scores[0] - scores[1]) / (2 * h)
    predicted = norm ** 2  # d loss / d step along the gradient
    assert measured > 0
    assert abs(measured - predicted) <= rtol * predicted, (measured, predicted)


def _cheap_validation(kwargs):
    def validate(model):
        r, config = _score(model, {**kwargs, "randomize": {"hs_m": [2.0, 2.0], "tp_s": [8.0, 8.0],
                                                             "heading_deg": [180.0, 180.0]}}, [101, 102])
        e, z = r.error_m[100:], r.heave_m[100:]
        return {"calm": float(np.mean(100 * (1 - np.sqrt((e ** 2).mean(0)) / np.sqrt((z ** 2).mean(0)))))}
    return validate


def test_the_stage_raises_a_detuned_actor_keeps_its_best_and_is_reproducible():
    spec = check_pathwise({"iterations": 6, "n_envs": 3, "learning_rate": 3e-3, "scored_from_s": 5.0, "validate_every": 3}, "test")
    weights, records = [], []
    for _ in range(2):
        model, kwargs = warm_model(CALM, seed=1, gain=0.6)
        validate = _cheap_validation(kwargs)
        start = validate(model)["calm"]
        found = pathwise(model, kwargs, spec, seed=5, validate=validate)
        weights.append(th.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy())
        records.append(found)
    assert np.array_equal(weights[0], weights[1])
    assert records[0]["table"] == records[1]["table"]
    table = records[0]["table"]
    assert [row[0] for row in table] == [0, 3, 6] and table[0][1] == start
    assert records[0]["iteration"] > 0 and max(row[1] for row in table) > start + 0.5
    assert _cheap_validation(kwargs)(model)["calm"] == max(row[1] for row in table)  # the best is kept


def test_the_refinement_starts_from_the_best_and_equals_refining_the_saved_result():
    """A stage with a second run (``refine_iterations``) is the first run followed by a stage of no
    iterations of its own and the same second run on its result: what ``python -m train.pathwise
    ZIP --iterations 0 --refine-iterations N`` does to an agent trained without one."""
    first = {"n_envs": 3, "learning_rate": 3e-3, "scored_from_s": 5.0, "validate_every": 3}
    refine = {"refine_iterations": 3, "refine_learning_rate": 1e-3}
    model, kwargs = warm_model(CALM, seed=1, gain=0.6)
    validate = _cheap_validation(kwargs)
    whole = pathwise(model, kwargs, check_pathwise({**first, "iterations": 6, **refine}, "test"), seed=5, validate=validate)
    table = whole["table"]
    assert [row[0] for row in table] == [0, 3, 6, 9]
    start_of_refinement = max(row[1] for row in table[:3])
    assert max(row[1] for row in table) >= start_of_refinement and whole["iteration"] in (0, 3, 6, 9)
    weights = th.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()

    split, _ = warm_model(CALM, seed=1, gain=0.6)
    one = pathwise(split, kwargs, check_pathwise({**first, "iterations": 6}, "test"), seed=5, validate=validate)
    assert one["table"] == table[:3]  # the first run is the stage without a second, bit for bit
    two = pathwise(split, kwargs, check_pathwise({**first, "iterations": 0, **refine}, "test"), seed=5, validate=validate)
    assert [row[0] for row in two["table"]] == [0, 3] and two["table"][0][1] == start_of_refinement
    assert two["table"][1][1:] == table[3][1:]
    assert np.array_equal(th.cat([p.detach().flatten() for p in split.policy.parameters()]).numpy(), weights)



def test_the_heads_sensitivity_is_the_envs_own_change_and_its_fit_lowers_the_loss():
    """In a calm sea (no stop reached), moving the linear head's weights by ``dw`` moves the
    true payload error by ``G dw`` (:func:`head_sensitivity`), as the env's own rollout with the
    moved head shows (to 5e-3 of the largest change; measured 8e-4: the env's exact winch against
    the nominal one the tangent runs on); and the Gauss-Newton step of
    :func:`fit_linear_head` lowers the summed rms ratio on the env's rollout as it predicts."""
    model, kwargs = warm_model(CALM, seed=1, gain=0.8)
    config = AHCConfig.from_kwargs(**kwargs)
    phi, gam = control_period_transitions(config)
    first = int(round(5.0 / config.control_dt))
    seeds = [21, 22, 23]
    r0, _ = _score(model, kwargs, seeds)
    sens, x = head_sensitivity(model.policy, r0, phi, gam, config.command_scale, 0)
    assert r0.modes.max() == 0 and sens.shape == r0.obs.shape and x.shape == (r0.obs.shape[0] * 3, r0.obs.shape[2])
    head = model.policy.action_net
    start = head.weight.detach().clone()

    def moved(dw):
        with th.no_grad():
            head.weight.copy_(start)
            head.weight[0, :dw.size] += th.as_tensor(dw, dtype=head.weight.dtype)
        return _score(model, kwargs, seeds)[0]

    dw = 1e-5 * np.random.default_rng(0).standard_normal(sens.shape[2])
    change = moved(dw).error_m - r0.error_m
    predicted = sens @ dw
    assert np.abs(change).max() > 1e-5
    assert np.abs(change - predicted).max() <= 5e-3 * np.abs(change).max()

    def loss(r):
        e, z = r.error_m[first:], r.heave_m[first:]
        return float(np.sum(np.sqrt(np.mean(e ** 2, 0)) / np.sqrt(np.mean(z ** 2, 0))))

    fit = fit_linear_head(sens[first:], r0.error_m[first:], r0.heave_m[first:], x, trust=0.1)
    e_model = r0.error_m[first:] + sens[first:] @ fit
    predicted_loss = float(np.sum(np.sqrt(np.mean(e_model ** 2, 0)) / np.sqrt(np.mean(r0.heave_m[first:] ** 2, 0))))
    after = loss(moved(fit))
    assert after < 0.1 * loss(r0)  # the detuned head's loss falls (measured 0.132 -> 0.0081, 0.0094 predicted)
    assert abs(after - predicted_loss) <= 0.05 * (loss(r0) - predicted_loss)
    firmer = fit_linear_head(sens[first:], r0.error_m[first:], r0.heave_m[first:], x, trust=1.0)
    assert np.sqrt(firmer @ (x.T @ x) @ firmer) < np.sqrt(fit @ (x.T @ x) @ fit)  # more trust, a smaller step
    # The model is first-order: too little trust and the step destabilises the loop it was fitted
    # on (measured 0.132 -> 1.47), which is why the stage validates each candidate.
    loose = fit_linear_head(sens[first:], r0.error_m[first:], r0.heave_m[first:], x, trust=1e-3)
    assert loss(moved(loose)) > loss(r0)


def test_the_linear_fit_keeps_its_best_candidate_only_where_it_validates_higher():
    """The stage's last step (``linear_fit_draws``): each trust weight is one candidate from the best
    actor, validated; the best is kept where it beats that actor, otherwise the actor is kept
    as it was. Same seed, same result."""
    spec = check_pathwise({"iterations": 0, "n_envs": 3, "scored_from_s": 5.0, "linear_fit_draws": 3,
                           "linear_fit_trust": [1.0, 1e-3]}, "test")
    runs = []
    for _ in range(2):
        model, kwargs = warm_model(CALM, seed=1, gain=0.8)
        validate = _cheap_validation(kwargs)
        start = validate(model)["calm"]
        found = pathwise(model, kwargs, spec, seed=5, validate=validate)
        runs.append((found, _weights(model)))
    (found, weights), (again, weights_again) = runs
    assert found["linear_fit"] == again["linear_fit"] and np.array_equal(weights, weights_again)
    fit = found["linear_fit"]
    assert [row[0] for row in fit["table"]] == [1.0, 1e-3]
    best = max(fit["table"], key=lambda row: row[1])
    assert best[1] > start + 0.5 and fit["kept"] == best[0]
    assert validate(model)["calm"] == best[1] == max(found["validation"].values())

    model, _ = warm_model(CALM, seed=1, gain=0.8)
    before = _weights(model)

    def only_the_start_scores(m):  # every candidate validates below the actor it started from
        return {"calm": 0.0 if np.array_equal(_weights(m), before) else -1.0}

    worse = pathwise(model, kwargs, spec, seed=5, validate=only_the_start_scores)
    assert worse["linear_fit"]["kept"] is None and len(worse["linear_fit"]["table"]) == 2
    assert np.array_equal(_weights(model), before)


def _weights(model):
    return th.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()

@pytest.mark.parametrize("value, match", [
    ({"iterations": -1}, "iterations must be a whole number >= 0"),
    ({"learning_rate": 0.0}, r"learning_rate must be a real number in \(0, 1\]"),
    ({"refine_iterations": 2.5}, "refine_iterations must be a whole number >= 0"),
    ({"refine_learning_rate": 2.0}, r"refine_learning_rate must be a real number in \(0, 1\]"),
    ({"linear_fit_draws": -1}, "linear_fit_draws must be a whole number >= 0"),
    ({"linear_fit_trust": []}, "linear_fit_trust must list at least one value"),
    ({"linear_fit_trust": [1e-2, 0.0]}, r"linear_fit_trust must be a real number in \(0, 1e\+06\], got 0.0"),
    ({"window_s": 5}, "unknown key 'window_s'"),
    ([1, 2], "must be a mapping"),
])
def test_bad_pathwise_settings_are_named(value, match):
    with pytest.raises(ValueError, match=match):
        check_pathwise(value, "ppo.yml: ahc-train.pathwise")


def test_a_config_that_cannot_run_the_stage_is_refused_by_name(tmp_path):
    cfg = read_yaml(HYPERPARAMS_DIR / "ppo-distill.yml")
    cfg["ahc-train"].update(obs_scaling=None, pathwise={"iterations": 1})
    conf = tmp_path / "stats.yml"
    conf.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match="pathwise differentiates .* needs algo ppo and obs_scaling physical"):
        load_hyperparams("ppo", conf)


def test_pathwise_refuses_what_it_cannot_differentiate():
    model, kwargs = warm_model(CALM)
    spec = check_pathwise({"iterations": 1}, "test")
    with pytest.raises(ValueError, match=r"obs_history 1"):
        pathwise(model, {**kwargs, "obs_history": 2}, spec, 0, _cheap_validation(kwargs))
    with pytest.raises(ValueError, match="leaves nothing of the training episode"):
        pathwise(model, kwargs, {**spec, "scored_from_s": 20.0}, 0, _cheap_validation(kwargs))


def test_ahc_train_runs_the_stage_on_its_best_checkpoint_and_the_card_records_it(tmp_path):
    from train.cli import main

    cfg = read_yaml(HYPERPARAMS_DIR / "ppo-distill.yml")
    cfg["AHC-v0"].update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    cfg["AHC-v0"]["env_kwargs"].update(CALM)
    cfg["ahc-train"].update(distill=None, critic_warmup=0, action_boost=None,
                            pathwise={"iterations": 2, "n_envs": 2, "scored_from_s": 5.0, "validate_every": 2})
    conf = tmp_path / "pathwise.yml"
    conf.write_text(yaml.safe_dump(cfg))
    assert main(["--algo", "ppo", "--timesteps", "64", "--eval-seeds", "1", "--eval-scored-s", "1", "--quiet",
                 "--config", str(conf), "--out", str(tmp_path), "--name", "p"]) == 0
    found = json.loads((tmp_path / "p_best.json").read_text())["training"]["pathwise"]
    assert [row[0] for row in found["table"]] == [0, 2] and found["iterations"] == 2
    assert found["iteration"] in (0, 2) and set(found["validation"]) == set(VALIDATION_SEAS)
    from ahc_env.agent_card import load_agent
    from train.policies import actor_head

    best = load_agent(tmp_path / "p_best.zip").model
    assert found["iteration"] == 0 or np.any(best.policy.action_net.weight.detach().numpy() != 0.0)
    assert np.all(actor_head(best).bias.detach().numpy() == 0.0)  # the odd actor stays odd
    last = json.loads((tmp_path / "p.json").read_text())["training"]["pathwise"]
    assert "table" not in last and last["iterations"] == 2  # the last model as trained: the settings only
