"""A shipped agent's zip is self-contained, and loading agents runs no code stored in them.

Plain ``PPO.load`` / ``SAC.load`` fed raw ``AHC-v0`` observations acts exactly as the project's
loader (what ``ahc-eval`` scores), and exactly as the card's :class:`ObsNormalizer` in front of the
bare network (the path the leaderboard scored before the statistics moved into the policy).
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import zipfile
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3 as sb3
import torch

import ahc_env  # noqa: F401  (registers AHC-v0)
from ahc_env import agent_card
from ahc_env.agent_card import IN_POLICY, ObsNormalizer, load_agent, shipped_agents
from ahc_env.sb3_zip import TRUST_FLAG, load_sb3_zip
from eval.scenarios import get_scenario
from train.policies import SkipMlpExtractor, normalizing_extractors, set_policy_normalization
from train.train import card_config_path, card_obs_stats

ROOT = Path(__file__).resolve().parents[1]

SHIPPED = ("ppo",)
#: Several scenarios' conditions; the offset run steps its setpoint inside the 1000 steps (a
#: component that was constant in training, so the normaliser's variance floor is exercised).
CONDITIONS = {"slight": get_scenario("slight").env_kwargs, "rough": get_scenario("rough").env_kwargs,
              "disturbance": get_scenario("disturbance").env_kwargs,
              "offset": {**get_scenario("offset-180").env_kwargs, "setpoint_step": (10.0, 30.0, 1.0)}}
STEPS = 1000


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


def _plain(name: str):
    return getattr(sb3, name.upper()).load(shipped_agents()[name], device="cpu")


def _card(name: str) -> dict:
    return json.loads(shipped_agents()[name].with_suffix(".json").read_text())


def _n_obs(name: str) -> int:
    """Observation length of a shipped agent's interface."""
    return int(gym.make("AHC-v0", **_card(name)["env_kwargs"]).observation_space.shape[0])


@pytest.mark.parametrize("name", SHIPPED)
def test_plain_sb3_load_acts_exactly_as_the_project_loader(name):
    card = _card(name)
    assert card["obs_normalization"] is None and card["normalization"] == IN_POLICY
    plain, agent = _plain(name), load_agent(name)  # load_agent: untrusted, rebuilt from text
    assert agent.normalizer is None
    # The bare network behind the card's own normaliser: what the leaderboard scored before.
    bare = load_sb3_zip(type(plain), shipped_agents()[name], **({"buffer_size": 1} if name == "sac" else {}))
    set_policy_normalization(bare.policy, None)
    norm = ObsNormalizer.from_stats(card_obs_stats(card))
    for label, condition in CONDITIONS.items():
        env = gym.make("AHC-v0", **{**condition, **card["env_kwargs"]}, episode_s=STEPS * 0.05 + 5.0)
        obs, _ = env.reset(seed=7)
        for step in range(STEPS):
            action, _ = plain.predict(obs, deterministic=True)
            ours, _ = agent.predict(obs)
            before, _ = bare.predict(norm(obs), deterministic=True)
            assert np.array_equal(action, ours) and np.array_equal(action, before), (label, step, action, ours, before)
            obs, _, terminated, truncated, _ = env.step(action)
            assert not (terminated or truncated), (label, step)


@pytest.mark.parametrize("algo", [sb3.PPO, sb3.SAC])
def test_the_loaders_step_is_sb3s_predict_action_for_action(algo):
    """The project's predictor answers a Box action without SB3's per-call switch to evaluation
    mode: the same actions as ``model.predict`` for one observation and a batch, from a policy
    left in training mode, and SAC's squashed actions rescaled as SB3 rescales them."""
    env = gym.make("AHC-v0", episode_s=5.0)
    model = algo("MlpPolicy", env, seed=3, device="cpu", **({"learning_starts": 0} if algo is sb3.SAC else {}))
    if algo is sb3.SAC:
        assert model.policy.squash_output
    predictor = agent_card.NormalizedModel(model, None, "fast")
    rng = np.random.default_rng(0)
    for shape in ((env.observation_space.shape[0],), (5, env.observation_space.shape[0])):
        obs = rng.normal(0.0, 3.0, shape).astype(np.float32)
        model.policy.set_training_mode(True)
        ours, state = predictor.predict(obs)
        assert state is None and not model.policy.training
        theirs, _ = model.predict(obs, deterministic=True)
        assert ours.shape == theirs.shape == (*shape[:-1], 1) and ours.dtype == theirs.dtype
        assert np.array_equal(ours, theirs)
        assert np.all(np.abs(ours) <= 1.0)


def test_the_extractor_normalises_as_the_one_normaliser():
    space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    ex = SkipMlpExtractor(space, hidden=(4,))
    obs = np.array([[0.3, -7.0, 2e-6], [1e3, 0.0, -1e-6]], dtype=np.float32)
    # The identity by default: training through VecNormalize sees its observations unchanged.
    assert ex.is_identity() and np.array_equal(ex.normalize(torch.from_numpy(obs)).numpy(), obs)
    norm = ObsNormalizer.from_stats({"mean": [0.1, -2.0, 0.0], "var": [0.7, 3.0, 1e-12], "clip": 5.0, "epsilon": 1e-8})
    ex.set_normalization(norm.mean, norm.scale, norm.clip)
    assert np.array_equal(ex.normalize(torch.from_numpy(obs)).numpy(), norm(obs))
    with pytest.raises(ValueError, match="obs_mean must have shape"):
        ex.set_normalization([0.0], [1.0], 1.0)


def test_the_normaliser_survives_the_untrusted_load():
    for name in SHIPPED:
        model = load_agent(name).model
        extractors = normalizing_extractors(model.policy)
        assert extractors and not any(ex.is_identity() for ex in extractors)
        norm = ObsNormalizer.from_stats(card_obs_stats(_card(name)))
        for ex in extractors:
            assert np.array_equal(ex.obs_mean.numpy(), norm.mean) and np.array_equal(ex.obs_scale.numpy(), norm.scale)


class _Touch:
    """Unpickling this creates ``path``: stands in for any code a zip could run."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def _evil(dst: Path, marker: Path) -> Path:
    """The shipped ppo zip with a code-running pickle in two of its ``data`` fields, and its card."""
    with zipfile.ZipFile(shipped_agents()["ppo"]) as zin, zipfile.ZipFile(dst, "w") as zout:
        for member in zin.namelist():
            blob = zin.read(member)
            if member == "data":
                data = json.loads(blob)
                payload = base64.b64encode(cloudpickle.dumps(_Touch(os.fspath(marker)))).decode()
                for field in ("ep_info_buffer", "observation_space"):
                    data[field][":serialized:"] = payload
                blob = json.dumps(data).encode()
            zout.writestr(member, blob)
    # the shipped card beside it: the interface it was trained with (the env's arguments)
    shutil.copyfile(shipped_agents()["ppo"].with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def test_ahc_eval_runs_an_evil_zip_without_running_its_code(tmp_path, capsys):
    from eval.cli import main

    marker = tmp_path / "pwned"
    evil = _evil(tmp_path / "evil.zip", marker)
    argv = ["run", "--policy", f"ppo:{evil}", "--scenario", "moderate", "--duration", "2", "--format", "json"]
    assert main(argv) == 0 and not marker.exists()
    # The same weights: it scores what the shipped ppo does.
    ours = json.loads(capsys.readouterr().out)["heave_compensation_pct"]
    assert main(["run", "--policy", "ppo", "--scenario", "moderate", "--duration", "2", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["heave_compensation_pct"] == ours
    # Trusted, SB3 unpickles what the file holds (here: the payload runs, then the load fails).
    main(argv + [TRUST_FLAG])
    assert marker.exists()


def test_ahc_train_refuses_to_resume_an_unverified_zip(tmp_path, capsys):
    from train.cli import main

    marker = tmp_path / "pwned"
    evil = _evil(tmp_path / "evil.zip", marker)
    rc = main(["--algo", "ppo", "--resume", str(evil), "--out", str(tmp_path / "out"), "--timesteps", "10", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and TRUST_FLAG in err and len(err.splitlines()) == 1 and not marker.exists()


def test_a_shipped_agent_that_does_not_match_its_card_is_refused_unless_trusted(tmp_path, monkeypatch):
    for suffix in (".zip", ".json"):
        shutil.copyfile(shipped_agents()["ppo"].with_suffix(suffix), tmp_path / f"ppo{suffix}")
    card = json.loads((tmp_path / "ppo.json").read_text())
    card["training"]["sha256"] = "0" * 64
    (tmp_path / "ppo.json").write_text(json.dumps(card))
    monkeypatch.setattr(agent_card, "agents_dir", lambda: tmp_path)
    with pytest.raises(ValueError, match=f"does not match its card.*{TRUST_FLAG}") as info:
        load_agent("ppo")
    assert "\n" not in str(info.value) and not agent_card.verified_shipped(tmp_path / "ppo.zip")
    assert load_agent("ppo", trust=True).sha256 == agent_card.file_sha256(tmp_path / "ppo.zip")


def test_resuming_a_shipped_agent_needs_no_flag_and_normalises_once(tmp_path):
    from train.cli import main

    assert agent_card.verified_shipped(shipped_agents()["ppo"])
    out = tmp_path / "r"
    # One more rollout at a negligible learning rate (a --timesteps at or below its steps is
    # refused): the weights stay the shipped ones, then one validation, a save; no boost search,
    # no pathwise stage.
    config = tmp_path / "ppo-lr0.yml"
    text = card_config_path(_card("ppo")).read_text()  # the file it was trained from
    text = re.sub(r"(?m)^  learning_rate: .*$", "  learning_rate: !!float 1e-12", text)
    text = re.sub(r"(?m)^  action_boost: .*$", "", text)  # its boost travels in the zip; a new search is another test's
    text = re.sub(r"(?m)^  pathwise: \{[^}]*\}", "", text)  # tests/test_pathwise.py runs that stage (a flow mapping, maybe on two lines)
    text = re.sub(r"(?m)^  command_reach: .*$", "", text)  # tests/test_command_reach.py runs that stage
    config.write_text(re.sub(r"(?m)^  n_epochs: .*$", "  n_epochs: 1", text))
    done = int(_card("ppo")["training"]["timesteps"])
    rc = main(["--algo", "ppo", "--resume", str(shipped_agents()["ppo"]), "--out", str(out), "--config", str(config),
               "--timesteps", str(done + 1), "--eval-seeds", "1", "--eval-scored-s", "20", "--quiet"])
    assert rc == 0
    card = json.loads((out / "ppo.json").read_text())
    assert card["normalization"] == IN_POLICY and card["obs_normalization"] is None
    # Validated with the live model: normalising twice (or not at all) would wreck this.
    assert min(card["training"]["validation"][s] for s in ("slight", "moderate", "rough")) > 90.0
    assert card_obs_stats(card) == card_obs_stats(_card("ppo"))  # the fixed scales travel on
    resumed, shipped = load_agent(out / "ppo.zip"), load_agent("ppo")
    obs = np.random.default_rng(1).normal(size=(64, _n_obs("ppo"))).astype(np.float32)
    # the shipped weights after one update at a negligible rate: the same commands to float rounding,
    # where normalising twice would be off by the order of the command itself. The shipped agent's
    # reach was widened past its config's scale; resumed, it trains on at the config's, narrowed back.
    scales = resumed.env_kwargs["command_scale"], shipped.env_kwargs["command_scale"]
    assert scales[0] < scales[1]
    np.testing.assert_allclose(scales[0] * resumed.predict(obs)[0], np.clip(scales[1] * shipped.predict(obs)[0],
                                                                           -scales[0], scales[0]), atol=1e-3)


def _strip_normaliser(src: Path, dst: Path) -> Path:
    """``src`` as a zip saved before the normaliser existed: no ``obs_*`` buffers in policy.pth."""
    import io

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for member in zin.namelist():
            blob = zin.read(member)
            if member == "policy.pth":
                state = torch.load(io.BytesIO(blob), weights_only=True)
                buf = io.BytesIO()
                torch.save({k: v for k, v in state.items() if not k.rsplit(".", 1)[-1].startswith("obs_")}, buf)
                blob = buf.getvalue()
            zout.writestr(member, blob)
    # the shipped card beside it: the interface it was trained with (the env's arguments)
    shutil.copyfile(shipped_agents()["ppo"].with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def test_a_zip_from_before_the_normaliser_loads_with_its_cards_statistics(tmp_path):
    from stable_baselines3 import PPO

    old = _strip_normaliser(shipped_agents()["ppo"], tmp_path / "old.zip")
    model = PPO.load(old, device="cpu")
    assert all(ex.is_identity() for ex in normalizing_extractors(model.policy))
    card = {**_card("ppo"), "obs_normalization": card_obs_stats(_card("ppo"))}
    card.pop("normalization")
    old.with_suffix(".json").write_text(json.dumps(card))
    agent = load_agent(old)
    assert agent.normalizer is not None
    obs = (np.random.default_rng(3).normal(size=(200, _n_obs("ppo"))) * 2).astype(np.float32)
    assert np.array_equal(agent.predict(obs)[0], load_agent("ppo").predict(obs)[0])
    # Both the policy's normaliser and the card's would normalise twice: refused, naming why.
    card["normalization"] = IN_POLICY
    old.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="normalise twice"):
        load_agent(old)


def test_ship_bakes_an_old_cards_statistics_into_the_policy(tmp_path):
    from train.ship import ship

    run = tmp_path / "run"
    run.mkdir()
    old = _strip_normaliser(shipped_agents()["ppo"], run / "ppo_best.zip")
    card = {**_card("ppo"), "obs_normalization": card_obs_stats(_card("ppo"))}
    card.pop("normalization")
    old.with_suffix(".json").write_text(json.dumps(card))
    out = ship(old, "ppo2", dest=tmp_path / "agents")
    shipped = json.loads(out.with_suffix(".json").read_text())
    assert shipped["obs_normalization"] is None and shipped["normalization"] == IN_POLICY
    assert shipped["training"]["obs_stats"] == card["obs_normalization"]
    assert shipped["training"]["sha256"] == agent_card.file_sha256(out)
    obs = (np.random.default_rng(4).normal(size=(200, _n_obs("ppo"))) * 2).astype(np.float32)
    plain = sb3.PPO.load(out, device="cpu")
    assert np.array_equal(plain.predict(obs, deterministic=True)[0], load_agent("ppo").predict(obs)[0])
