"""ahc-train: the CLI, zoo-format configs, the shipped agents, bad input (fast: no long training)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ahc_env
from ahc_env.envs.core import N_MEASUREMENTS
from ahc_env.agent_card import load_agent, shipped_agents
from ahc_env.envs.ahc_env import episode_seed
from eval.harness import run
from eval.scenarios import EVAL_ENTROPY, eval_seed, get_scenario
from train.checkpoint import check_model_spaces
from train.config import HYPERPARAMS_DIR, load_hyperparams, read_yaml
from train.train import train, validation_seed

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("ppo",)


@pytest.fixture(autouse=True)
def _one_thread():
    import torch

    torch.set_num_threads(1)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_cli_trains_a_loadable_agent(algo, tmp_path):
    from train.cli import main

    # A tiny rollout for PPO so a few hundred steps still include an update.
    cfg = read_yaml(HYPERPARAMS_DIR / f"{algo}.yml")
    entry = cfg["AHC-v0"]
    if algo == "ppo":
        entry.update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    else:
        entry.update(n_envs=2, learning_starts=100, batch_size=32)
    import yaml

    conf = tmp_path / f"{algo}.yml"
    conf.write_text(yaml.safe_dump(cfg))
    rc = main(["--algo", algo, "--config", str(conf), "--timesteps", "300", "--out", str(tmp_path), "--seed", "3",
               "--eval-freq", "200", "--eval-seeds", "1", "--eval-scored-s", "5", "--plot", "--quiet"])
    assert rc == 0
    zip_path = tmp_path / f"{algo}.zip"
    card = json.loads(zip_path.with_suffix(".json").read_text())
    assert card["algo"] == algo and card["env_id"] == "AHC-v0" and card["knowledge"] == "causal"
    assert card["env_kwargs"]["control_dt"] == 0.05 and "randomize" in card["training"]["env_kwargs"]
    assert card["training"]["timesteps"] >= 300 and card["training"]["seed"] == 3
    # The fixed physical scales are inside the policy; the card records them.
    n_obs = gym.make("AHC-v0", **card["env_kwargs"]).observation_space.shape[0]
    assert card["obs_normalization"] is None and card["normalization"] == "in-policy"
    assert card["training"]["obs_scaling"] == "physical" and len(card["training"]["obs_scales"]) == n_obs
    # Provenance without the machine's paths: the tmp config and --out are outside the repository
    # and the working directory, so only their names are kept.
    assert absolute_paths(card) == [], absolute_paths(card)
    assert card["training"]["config"] == f"{algo}.yml [AHC-v0]"
    assert card["training"]["package_version"] == ahc_env.__version__
    assert card["training"]["git_commit"] is None or len(card["training"]["git_commit"]) == 40
    assert (tmp_path / f"{algo}_curve.csv").read_text().startswith("timesteps,wall_s,slight,moderate,rough,offset,")
    assert (tmp_path / f"{algo}_curve.png").exists() and (tmp_path / f"{algo}_best.zip").exists()
    agent = load_agent(zip_path)
    action, _ = agent.predict(np.zeros(n_obs, dtype=np.float32))
    assert action.shape == (1,) and np.all(np.abs(action) <= 1)
    # Resume continues from the checkpoint's step count (a run's own zip: trusted explicitly).
    resume = ["--algo", algo, "--config", str(conf), "--timesteps", "400", "--out", str(tmp_path / "r"),
              "--resume", str(zip_path), "--eval-seeds", "1", "--eval-scored-s", "5", "--quiet"]
    assert main(resume) == 2  # without --trust-agent it unpickles nothing
    rc = main(resume + ["--trust-agent"])
    assert rc == 0
    resumed = json.loads((tmp_path / "r" / f"{algo}.json").read_text())
    assert resumed["training"]["timesteps"] >= 400 and resumed["training"]["resumed_from"]["timesteps"] >= 300


def test_validation_cadence_comes_from_the_config_unless_the_cli_sets_it(tmp_path):
    import yaml

    cfg = read_yaml(HYPERPARAMS_DIR / "ppo.yml")
    cfg["AHC-v0"].update(n_envs=2, n_steps=32, batch_size=64, n_epochs=1)
    cfg["ahc-train"]["eval_freq"] = 64
    conf = tmp_path / "cadence.yml"
    conf.write_text(yaml.safe_dump(cfg))

    def validated_at(out, **kw):
        train("ppo", config=conf, timesteps=192, seed=1, out=out, eval_seeds=1, eval_scored_s=1, verbose=0, **kw)
        return [int(line.split(",")[0]) for line in (out / "ppo_curve.csv").read_text().splitlines()[1:]]

    assert validated_at(tmp_path / "config") == [64, 128, 192]  # not timesteps // 20 (1000 at the least)
    assert validated_at(tmp_path / "cli", eval_freq=128) == [128, 192]  # and the last step's model


def test_seeds_reproducible(tmp_path):
    a = train("ppo", timesteps=128, seed=5, n_envs=2, out=tmp_path / "a", eval_seeds=1, eval_scored_s=2,
              overrides={"n_steps": 64, "batch_size": 64, "n_epochs": 1}, verbose=0)
    b = train("ppo", timesteps=128, seed=5, n_envs=2, out=tmp_path / "b", eval_seeds=1, eval_scored_s=2,
              overrides={"n_steps": 64, "batch_size": 64, "n_epochs": 1}, verbose=0)
    obs = np.linspace(-1, 1, load_agent(a).model.observation_space.shape[0]).astype(np.float32)
    assert np.array_equal(load_agent(a).predict(obs)[0], load_agent(b).predict(obs)[0])


#: Heave compensation (%) of the shipped agent on evaluation seed 0, 20 s scored, measured with
#: ``eval.harness.run`` (ppo 0.7: 99.91 / 99.98 / 99.97 in slight / moderate / rough); each
#: threshold is 0.5 point below, so a regression of the agent, its in-policy scaling or the runner fails.
SHIPPED_FLOORS = {"ppo": {"slight": 99.41, "moderate": 99.48, "rough": 99.47}}


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_agent_scores_what_it_was_measured_at(name):
    assert name in shipped_agents(), f"shipped agent {name!r} missing from train/agents/"
    agent = load_agent(name)
    assert agent.knowledge == "causal" and agent.preview_s == 0.0 and agent.control_dt > 0
    assert len(agent.sha256) == 64
    for sea, floor in SHIPPED_FLOORS[name].items():
        pct = run(agent, get_scenario(sea), seed=0, scored_s=20.0).score.heave_compensation_pct
        assert floor < pct < 100.0, (sea, pct)


def absolute_paths(card, where="card"):
    """Every string in a card that names an absolute path (a machine's folder)."""
    if isinstance(card, dict):
        return [p for k, v in card.items() for p in absolute_paths(v, f"{where}.{k}")]
    if isinstance(card, list):
        return [p for i, v in enumerate(card) for p in absolute_paths(v, f"{where}[{i}]")]
    if isinstance(card, str) and any(w.startswith(("/", "~")) for w in card.split()):
        return [f"{where}: {card}"]
    return []


def test_portable_paths_and_commands():
    from train.train import REPO_ROOT, portable_command, portable_path, portable_source

    assert portable_path(REPO_ROOT / "train" / "hyperparams" / "ppo.yml") == "train/hyperparams/ppo.yml"
    assert portable_path("/nowhere/runs/x/ppo.zip") == "ppo.zip"
    assert portable_path("runs/ppo") == "runs/ppo"
    assert portable_command("ahc-train --algo ppo --out /nowhere/runs/p1 --plot") == "ahc-train --algo ppo --out p1 --plot"
    assert portable_source(f"{REPO_ROOT}/train/hyperparams/sac.yml [AHC-v0] + overrides") == \
        "train/hyperparams/sac.yml [AHC-v0] + overrides"


def test_shipped_cards_are_complete():
    from train.train import REPO_ROOT

    for name, path in shipped_agents().items():
        card = json.loads(path.with_suffix(".json").read_text())
        assert absolute_paths(card) == [], absolute_paths(card)
        assert card["training"]["package_version"] and len(card["training"]["git_commit"]) == 40, name
        assert card["training"]["command"].startswith("ahc-train"), name
        # The card's command retrains it from the repository: its config is there, named in the
        # command, and still trains on the env the agent was trained on (a config edited after
        # shipping, or an agent trained from a copy outside the repository, fails here).
        config = card["training"]["config"].removesuffix(f" [{card['env_id']}]")
        assert (REPO_ROOT / config).is_file() and f"--config {config}" in card["training"]["command"], name
        trained_in = dict(card["training"]["env_kwargs"])
        reach = card["training"].get("command_reach")
        if reach:  # the last stage widened the command's reach from the config's scale (train/command_reach.py)
            assert trained_in["command_scale"] == reach["scale"] == card["env_kwargs"]["command_scale"], name
            trained_in["command_scale"] = reach["scale_from"]
        assert load_hyperparams(card["algo"], REPO_ROOT / config).env_kwargs == trained_in, name
        # RL steps, or the distillation's env steps for a best checkpoint taken before RL moved it
        trained = card["training"]["timesteps"] + card["training"].get("distill", {}).get("env_steps_total", 0)
        assert trained > 0 and card["training"]["wall_s"] > 0, name
        assert path.stat().st_size < 1_500_000, f"{name}.zip is {path.stat().st_size} bytes"
        assert path.with_name(f"{name}_curve.png").exists(), name


def test_unknown_algorithm_is_named(tmp_path):
    with pytest.raises(ValueError, match="unknown algorithm 'dqn'"):
        train("dqn", timesteps=10, out=tmp_path)
    from train.cli import main

    assert main(["--algo", "dqn", "--out", str(tmp_path)]) == 2


def test_unknown_config_key_is_named(tmp_path):
    conf = tmp_path / "bad.yml"
    conf.write_text("AHC-v0:\n  n_envs: 2\n  learning_rat: 0.001\n")
    with pytest.raises(ValueError, match="learning_rat"):
        load_hyperparams("sac", conf)
    conf.write_text("AHC-v0:\n  env_kwargs: {sea_stat: moderate}\n")
    with pytest.raises(ValueError, match="sea_stat"):
        load_hyperparams("sac", conf)
    conf.write_text("CartPole-v1:\n  n_envs: 2\n")
    with pytest.raises(ValueError, match="no entry for 'AHC-v0'"):
        load_hyperparams("ppo", conf)


def test_checkpoint_with_other_spaces_is_refused(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import SAC

    import ahc_env  # noqa: F401

    other = SAC("MlpPolicy", gym.make("AHC-v0", preview_steps=3), learning_starts=10, buffer_size=100, device="cpu")
    other.save(tmp_path / "preview.zip")
    with pytest.raises(ValueError, match=rf"observation shape \({N_MEASUREMENTS + 3},\) \(checkpoint\) vs \({N_MEASUREMENTS},\)"):
        train("sac", timesteps=10, out=tmp_path / "o", resume=tmp_path / "preview.zip", verbose=0, trust=True)
    with pytest.raises(ValueError, match="observation"):
        check_model_spaces(other, gym.make("AHC-v0").observation_space, other.action_space, "x")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_zoo_format_parses(algo):
    data = read_yaml(HYPERPARAMS_DIR / f"{algo}.yml")
    assert set(data) <= {"AHC-v0", "ahc-train"}  # rl_zoo3 reads the env id's entry only
    entry = data["AHC-v0"]
    for key in ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs"):
        assert key in entry
    cfg = load_hyperparams(algo)
    assert cfg.normalize is None and cfg.ahc["obs_scaling"] == "physical"  # fixed scales, no VecNormalize
    assert cfg.env_kwargs["randomize"]["hs_m"] == [1.0, 6.5]
    assert cfg.env_kwargs["randomize"]["heading_deg"] == [0.0, 360.0]  # headings all round
    assert set(cfg.env_kwargs["randomize"]["mru"]) == {"ideal", "realistic"}
    assert cfg.algo_kwargs["policy_kwargs"]["net_arch"]


def _stream(ss: np.random.SeedSequence) -> tuple[int, ...]:
    """What an episode draws from: the seed's pool (first 128 bits of its output) and spawn key."""
    return (*ss.generate_state(4).tolist(), *ss.spawn_key)


def test_training_and_validation_seeds_never_replay_an_evaluation_sea():
    """Over the first 10^4 seeds of each: the episode seeds that training resets draw (sub-env
    seed s, its first three episodes), the validation episodes and the evaluation seeds share no
    random stream (every signal of an episode is spawned from that root, so a distinct root means
    a distinct sea, disturbance and noise)."""
    import gymnasium.utils.seeding as seeding

    n = 10_000
    evaluation = {_stream(eval_seed(j)) for j in range(n)}
    assert len(evaluation) == n
    validation = {_stream(validation_seed(i)) for i in range(n)}
    assert len(validation) == n and not validation & evaluation
    training = set()
    for s in range(n):
        rng = seeding.np_random(s)[0]
        training.update(_stream(episode_seed(rng)) for _ in range(3))
    assert len(training) == 3 * n and not training & evaluation
    # The comparison does see a shared stream: an integer root that spells [EVAL_ENTROPY, j] in
    # SeedSequence's 32-bit words is evaluation seed j.
    assert _stream(np.random.SeedSequence(EVAL_ENTROPY | (7 << 32))) in evaluation


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None,
                    reason="rl_zoo3 is not installed (pip install rl_zoo3) - the outside-client smoke test needs it")
@pytest.mark.parametrize("algo", ["sac"])
def test_rl_zoo3_trains_on_ahc(algo, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", "AHC-v0", "--gym-packages", "ahc_env",
           "-conf", str(HYPERPARAMS_DIR / f"{algo}.yml"), "-n", "200", "-f", str(tmp_path), "--eval-freq", "-1",
           "--seed", "1", "--vec-env", "dummy", "-params", "n_envs:1", "learning_starts:50", "batch_size:32"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert list(tmp_path.rglob("AHC-v0.zip")), proc.stdout[-2000:]


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None,
                    reason="rl_zoo3 is not installed (pip install rl_zoo3) - the outside-client smoke test needs it")
@pytest.mark.parametrize("name", SHIPPED)
def test_rl_zoo3_enjoy_runs_a_shipped_agent(name, tmp_path):
    import gymnasium as gym
    import stable_baselines3 as sb3

    from train.ship import ZOO_EXP_ID, write_zoo_layout

    write_zoo_layout(name, tmp_path / "zoo")
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", name, "--env", "AHC-v0", "--gym-packages", "ahc_env",
           "-f", str(tmp_path / "zoo"), "--exp-id", str(ZOO_EXP_ID), "-n", "250", "--no-render", "--deterministic",
           "--device", "cpu", "--seed", "0", "--env-kwargs", "episode_s:10.0"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("Episode Reward:")]
    assert lines, proc.stdout[-2000:]
    # The zoo's episode (its env seeded 0, the card's interface, no vecnormalize.pkl) is the one
    # plain SB3 gets from the shipped zip on raw observations.
    card = json.loads(shipped_agents()[name].with_suffix(".json").read_text())
    model = getattr(sb3, name.upper()).load(shipped_agents()[name], device="cpu")
    ahc = gym.make("AHC-v0", **card["env_kwargs"], episode_s=10.0)
    obs, _ = ahc.reset(seed=0)
    total, done = np.float32(0.0), False
    while not done:
        obs, reward, terminated, truncated, _ = ahc.step(model.predict(obs, deterministic=True)[0])
        total, done = total + np.float32(reward), terminated or truncated
    assert float(lines[0].split(":")[1]) == pytest.approx(float(total), abs=0.006)


def test_the_one_normaliser_floors_constant_components_and_names_bad_stats():
    from ahc_env.agent_card import ObsNormalizer

    norm = ObsNormalizer.from_stats({"mean": [1.0, 2.0], "var": [4.0, 0.0], "clip": 3.0, "epsilon": 0.0})
    # (obs - mean) / sqrt(var); a component constant in training keeps unit scale; clipped at +-3.
    assert np.array_equal(norm(np.array([3.0, 2.5], dtype=np.float32)), np.array([1.0, 0.5], dtype=np.float32))
    assert np.array_equal(norm(np.array([100.0, -100.0], dtype=np.float32)), np.array([3.0, -3.0], dtype=np.float32))
    assert ObsNormalizer.from_stats(None) is None
    with pytest.raises(ValueError, match="lacks 'var'"):
        ObsNormalizer.from_stats({"mean": [0.0]})
    with pytest.raises(ValueError, match="one length"):
        ObsNormalizer.from_stats({"mean": [0.0, 1.0], "var": [1.0]})


def test_a_bad_card_is_named(tmp_path):
    zip_path = tmp_path / "agent.zip"
    zip_path.write_bytes(b"not a model")
    zip_path.with_suffix(".json").write_text('{"algo": "dqn"}')
    with pytest.raises(ValueError, match="unknown algorithm 'dqn'"):
        load_agent(zip_path)
    zip_path.with_suffix(".json").write_text('{"algo": "sac", "knowledge": "psychic"}')
    with pytest.raises(ValueError, match="knowledge 'psychic'"):
        load_agent(zip_path)
    zip_path.with_suffix(".json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="must hold a JSON object"):
        load_agent(zip_path)
