"""The command's reach (train/command_reach.py): a trained agent's clip widened, its commands kept
where the old clip did not bind, and the reach chosen by validation."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch as th
import yaml

from ahc_env.agent_card import load_agent
from train.command_reach import check_command_reach, reach_saved_agent, rescale_actor
from train.config import HYPERPARAMS_DIR, load_hyperparams, read_yaml
from train.policies import with_action_boost
from train.train import VALIDATION_SEAS

#: Short calm episodes: the stage's validation is the cost of these tests.
CALM = {"episode_s": 20.0, "command_scale": 20.0,
        "randomize": {"hs_m": [1.5, 2.5], "tp_s": [7.0, 10.0], "heading_deg": [0.0, 360.0]}}


@pytest.fixture(autouse=True)
def _one_thread():
    th.set_num_threads(1)


def _boosted_model(seed: int = 0):
    """A PPO of ``ppo-distill.yml`` as ``ahc-train`` starts it (the ``ff-pd`` law in its linear head),
    boosted past 0.05 as the shipped agent is."""
    from ahc_env.envs.sb3 import make_sb3_vec_env
    from train.train import new_model

    cfg = load_hyperparams("ppo", HYPERPARAMS_DIR / "ppo-distill.yml")
    cfg.env_kwargs = {**cfg.env_kwargs, **CALM}
    model = new_model(cfg, make_sb3_vec_env(2, seed=seed, **cfg.env_kwargs), seed)
    return with_action_boost(model, 0.05, 1.5)


def _obs(model, n=400, scale=2.0, seed=0):
    return (np.random.default_rng(seed).normal(size=(n, model.observation_space.shape[0])) * scale).astype(np.float32)


def _mean_and_std(model, obs):
    with th.no_grad():
        dist = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0]).distribution
    return dist.mean.numpy()[:, 0], dist.stddev.numpy()[:, 0]


def test_a_widened_actor_commands_the_same_inside_the_old_clip_and_more_where_it_bound(tmp_path):
    model = _boosted_model()
    obs = _obs(model)
    mean, std = _mean_and_std(model, obs)
    clipped = np.abs(mean) > 1.0
    assert 0.1 < clipped.mean() < 0.9  # the test reaches both sides of the old clip
    command = 20.0 * model.predict(obs, deterministic=True)[0][:, 0]

    rescale_actor(model, 20.0, 70.0)
    assert model.policy.boost_above == pytest.approx(0.05 * 20 / 70) and model.policy.boost == 1.5
    wide_mean, wide_std = _mean_and_std(model, obs)
    # The action mean is homogeneous in the head and the knee: the same command, to float rounding,
    # before any clip; so is the exploration's spread in command units.
    np.testing.assert_allclose(70.0 * wide_mean, 20.0 * mean, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(70.0 * wide_std, 20.0 * std, rtol=1e-5)
    wide = 70.0 * model.predict(obs, deterministic=True)[0][:, 0]
    np.testing.assert_allclose(wide[~clipped], command[~clipped], rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(wide[clipped]) > 20.0) and np.all(np.abs(wide) <= 70.0 + 1e-4)
    np.testing.assert_allclose(wide[clipped], np.clip(20.0 * mean[clipped], -70.0, 70.0), rtol=1e-5)

    path = tmp_path / "wide.zip"
    model.save(path)
    from stable_baselines3 import PPO

    loaded = PPO.load(path, device="cpu")  # the zip's policy_kwargs hold the new knee
    assert loaded.policy.boost_above == model.policy.boost_above
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])

    rescale_actor(model, 70.0, 20.0)  # and back, as ahc-train --resume narrows it to its config's scale
    np.testing.assert_allclose(20.0 * _mean_and_std(model, obs)[0], 20.0 * mean, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(_mean_and_std(model, obs)[1], std, rtol=1e-5)
    with pytest.raises(ValueError, match="scale_from and scale_to must be finite and > 0, got 70.0 and 0.0"):
        rescale_actor(model, 70.0, 0.0)


#: The validation conditions the stage's own tests validate on (two of :data:`VALIDATION_SEAS`:
#: the stage's cost is its validations).
FEW_SEAS = ("moderate", "offset")


def _validate_on_few_seas(patch):
    """``train.train.validate`` on :data:`FEW_SEAS` only (the stage looks it up when it runs)."""
    import train.train

    real = train.train.validate

    def validate(*args, **kwargs):
        return real(*args, **{**kwargs, "seas": {k: VALIDATION_SEAS[k] for k in FEW_SEAS}})

    patch.setattr(train.train, "validate", validate)
    return validate


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny agent ``ahc-train`` wrote with the stage in its config (one candidate, 40)."""
    from train.cli import main

    tmp = tmp_path_factory.mktemp("reach")
    cfg = read_yaml(HYPERPARAMS_DIR / "ppo-distill.yml")
    cfg["AHC-v0"].update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    cfg["AHC-v0"]["env_kwargs"].update(CALM)
    cfg["ahc-train"].update(distill=None, critic_warmup=0, action_boost=None, command_reach={"scales": [40]})
    conf = tmp / "reach.yml"
    conf.write_text(yaml.safe_dump(cfg))
    assert main(["--algo", "ppo", "--timesteps", "64", "--eval-seeds", "1", "--eval-scored-s", "1", "--quiet",
                 "--config", str(conf), "--out", str(tmp), "--name", "p"]) == 0
    return tmp


def test_ahc_train_runs_the_stage_on_its_best_checkpoint_and_the_card_and_interface_record_it(trained):
    card = json.loads((trained / "p_best.json").read_text())
    found = card["training"]["command_reach"]
    assert [row[0] for row in found["table"]] == [20.0, 40.0]  # the agent as it is first
    best = max(found["table"], key=lambda row: row[1])
    assert found["scale_from"] == 20.0 and found["scale"] == best[0]
    assert set(found["validation"]) == set(VALIDATION_SEAS)
    assert np.mean(list(found["validation"].values())) == pytest.approx(best[1], abs=1e-12)
    assert card["env_kwargs"]["command_scale"] == found["scale"] == card["training"]["env_kwargs"]["command_scale"]
    assert load_agent(trained / "p_best.zip").env_kwargs["command_scale"] == found["scale"]
    last = json.loads((trained / "p.json").read_text())
    assert last["training"]["command_reach"] == {"scales": [40.0]}  # the last model as trained: the settings
    assert last["env_kwargs"]["command_scale"] == 20.0


def test_the_reach_is_kept_only_where_it_validates_higher_and_the_same_run_gives_the_same_agent(trained, tmp_path,
                                                                                                 monkeypatch):
    src = tmp_path / "src.zip"
    shutil.copy(trained / "p.zip", src)
    shutil.copy(trained / "p.json", tmp_path / "src.json")
    before = src.read_bytes()
    validate = _validate_on_few_seas(monkeypatch)
    runs = [reach_saved_agent(src, {"scales": [400, 40, 40, 10]}, tmp_path / f"r{k}.zip", eval_seeds=1,
                              eval_scored_s=1) for k in range(2)]
    assert [{k: v for k, v in r.items() if k != "wall_s"} for r in runs][0] == \
        {k: v for k, v in runs[1].items() if k != "wall_s"}
    assert src.read_bytes() == before  # the source is kept
    assert [row[0] for row in runs[0]["table"]] == [20.0, 40.0, 400.0]  # as it is, then each wider one ascending
    assert runs[0]["scale"] == max(runs[0]["table"], key=lambda row: row[1])[0]
    agent, wide = load_agent(src), load_agent(tmp_path / "r0.zip")
    obs = _obs(agent.model, 200, 0.5)
    scale = runs[0]["scale"]
    inside = np.abs(_mean_and_std(agent.model, obs)[0]) < 1.0
    np.testing.assert_allclose(scale * wide.predict(obs)[0][inside, 0], 20.0 * agent.predict(obs)[0][inside, 0],
                               rtol=1e-5, atol=1e-6)

    import train.train

    def wider_scores_lower(model, stats, interface, *args, **kwargs):
        scores = validate(model, stats, interface, *args, **kwargs)
        return {k: v - (interface["command_scale"] > 20.0) for k, v in scores.items()}

    monkeypatch.setattr(train.train, "validate", wider_scores_lower)
    kept = reach_saved_agent(src, {"scales": [40]}, tmp_path / "kept.zip", eval_seeds=1, eval_scored_s=1)
    assert kept["scale"] == 20.0 and kept["table"][1][1] < kept["table"][0][1]
    np.testing.assert_array_equal(load_agent(tmp_path / "kept.zip").predict(obs)[0], agent.predict(obs)[0])


@pytest.mark.parametrize("value, match", [
    ({"scales": []}, r"command_reach\.scales must list at least one value"),
    ({"scales": [0.0]}, r"command_reach\.scales must be a real number in \(0, 10000\], got 0.0"),
    ({"scales": ["wide"]}, r"command_reach\.scales"),
    ({"scale": [70]}, "unknown key 'scale'"),
    ([70], "must be a mapping"),
])
def test_bad_reach_settings_are_named(value, match):
    with pytest.raises(ValueError, match=match):
        check_command_reach(value, "ppo.yml: ahc-train.command_reach")


def test_the_reach_refuses_what_it_cannot_rescale():
    from train.config import parse_entry

    raw = read_yaml(HYPERPARAMS_DIR / "sac.yml")
    with pytest.raises(ValueError, match="command_reach rescales .* needs algo ppo"):
        parse_entry("sac", raw["AHC-v0"], "x.yml", {**(raw.get("ahc-train") or {}), "command_reach": {}})
    raw = read_yaml(HYPERPARAMS_DIR / "ppo-residual.yml")
    with pytest.raises(ValueError, match="cannot be combined with residual"):
        parse_entry("ppo", raw["AHC-v0"], "x.yml", {**raw["ahc-train"], "command_reach": {}})


def test_the_command_on_a_saved_agent_is_the_stage_and_names_bad_arguments(trained, tmp_path, monkeypatch, capsys):
    from train.command_reach import main

    _validate_on_few_seas(monkeypatch)
    assert main([str(trained / "p.zip"), "--out", str(tmp_path / "cli.zip"), "--scales", "40", "--eval-seeds", "1",
                 "--eval-scored-s", "1"]) == 0
    cli = json.loads((tmp_path / "cli.json").read_text())["training"]["command_reach"]
    stage = reach_saved_agent(trained / "p.zip", {"scales": [40]}, tmp_path / "stage.zip", eval_seeds=1, eval_scored_s=1)
    assert {k: v for k, v in cli.items() if k != "wall_s"} == {k: v for k, v in stage.items() if k != "wall_s"}
    assert main([str(trained / "p.zip"), "--out", str(tmp_path / "x.zip"), "--eval-seeds", "0"]) == 2
    assert "--eval-seeds must be >= 1 and --eval-scored-s > 0, got 0 and 100.0" in capsys.readouterr().err
