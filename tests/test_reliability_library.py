"""Regression tests of the reliability issue's leftovers, for library callers as much as for the
command line: a card's normalisation statistics are checked wherever an agent loads, a resume
that would train nothing is refused, a suite that raises leaves no worker, and a vector env that
cannot fit the memory cap is refused before it allocates."""

from __future__ import annotations

import json
import multiprocessing
import shutil
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ahc_env  # noqa: F401  (registers AHC-v0)
from ahc_env.agent_card import ObsNormalizer, check_obs_stats, load_agent
from ahc_env.envs.config import MEMORY_CAP_BYTES, estimated_bytes
from ahc_env.envs.vector import AHCVectorEnv
from eval.parallel import can_fork
from eval.suite import run_suite
from train.checkpoint import checkpoint_timesteps

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "train" / "agents"

# --------------------------------------------------------------------------- (a) card statistics

BAD_STATS = [
    ({"mean": [0.0, 0.0], "var": [1.0, -0.5]}, r"^obs_normalization var must be finite and >= 0, got \[-0.5\] at "
                                                r"index \[1\]$"),
    ({"mean": [0.0, 0.0], "var": [float("nan"), 1.0]}, r"^obs_normalization var must be finite and >= 0, got \[nan\]"),
    ({"mean": [0.0, 0.0], "var": [1.0, float("inf")]}, r"^obs_normalization var must be finite and >= 0, got \[inf\]"),
    ({"mean": [float("nan"), 0.0], "var": [1.0, 1.0]}, r"^obs_normalization mean must be finite, got \[nan\] at "
                                                       r"index \[0\]$"),
    ({"mean": [0.0], "var": ["x"]}, r"^obs_normalization mean and var must be lists of numbers$"),
    ({"var": [1.0]}, r"^obs_normalization lacks 'mean'"),
    ([1.0, 2.0], r"^obs_normalization must be a mapping"),
]


@pytest.mark.parametrize("stats, match", BAD_STATS)
def test_from_stats_itself_refuses_bad_statistics(stats, match):
    with pytest.raises(ValueError, match=match) as err:
        ObsNormalizer.from_stats(stats)
    assert "\n" not in str(err.value)


def test_good_statistics_still_normalise():
    mean, var = check_obs_stats({"mean": [1.0, 2.0], "var": [4.0, 0.0]})
    assert mean.tolist() == [1.0, 2.0] and var.tolist() == [4.0, 0.0]
    norm = ObsNormalizer.from_stats({"mean": [1.0, 2.0], "var": [4.0, 0.0], "epsilon": 0.0})
    np.testing.assert_array_equal(norm(np.array([3.0, 5.0])), np.array([1.0, 3.0], dtype=np.float32))


def _card_copy(tmp_path: Path, stats: dict) -> Path:
    z = tmp_path / "agent.zip"
    shutil.copy(AGENTS / "ppo.zip", z)
    card = json.loads((AGENTS / "ppo.json").read_text())
    card["obs_normalization"] = stats
    card["normalization"] = "vecnormalize"
    z.with_suffix(".json").write_text(json.dumps(card))
    return z


def test_a_direct_load_agent_refuses_a_negative_variance(tmp_path):
    # load_agent without eval's check_card: the normaliser's own check must catch it
    z = _card_copy(tmp_path, {"mean": [0.0] * 9, "var": [1.0] * 8 + [-1.0]})
    with pytest.raises(ValueError, match=r"obs_normalization var must be finite and >= 0, got \[-1.0\] at index \[8\]"):
        load_agent(z, trust=True)


# --------------------------------------------------------------------------- (b) resume


def test_a_resume_that_would_train_nothing_is_refused(tmp_path, capsys, monkeypatch):
    from train import cli as train_cli

    # The shipped zip with 50k steps on its counter (the shipped agent's best checkpoint is its
    # distilled actor, at step 0); a changed zip is no longer the shipped one, hence the trust flag.
    import zipfile

    steps = 50_000
    checkpoint = tmp_path / "ppo.zip"
    with zipfile.ZipFile(AGENTS / "ppo.zip") as zin, zipfile.ZipFile(checkpoint, "w") as zout:
        for member in zin.namelist():
            blob = zin.read(member)
            if member == "data":
                blob = json.dumps({**json.loads(blob), "num_timesteps": steps}).encode()
            zout.writestr(member, blob)
    assert checkpoint_timesteps(checkpoint) == steps
    monkeypatch.setattr("train.train.make_train_env",
                        lambda *a, **k: (_ for _ in ()).throw(AssertionError("an env was built")))
    out = tmp_path / "out"
    for asked in (1000, steps):
        rc = train_cli.main(["--algo", "ppo", "--resume", str(checkpoint), "--timesteps", str(asked),
                             "--out", str(out), "--quiet", "--trust-agent"])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1, err
        assert f"has {steps} steps already and --timesteps {asked} is the total" in err, err
    assert not out.exists()  # refused before any work


def test_checkpoint_timesteps_of_a_file_that_is_no_zip(tmp_path):
    bad = tmp_path / "x.zip"
    bad.write_bytes(b"not a zip")
    assert checkpoint_timesteps(bad) is None


# --------------------------------------------------------------------------- (c) suite worker

RAISES = '''
class Raises:
    name = "raiser"
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        raise RuntimeError("sensor bus down")

def raiser():
    return Raises()
'''


@pytest.mark.skipif(not can_fork(), reason="the worker process needs fork")
def test_a_suite_that_raises_leaves_no_worker(tmp_path, monkeypatch):
    (tmp_path / "lib_raising_policy.py").write_text(RAISES)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("lib_raising_policy", None)
    assert not multiprocessing.active_children()
    # the oracle goes to the forked worker (jobs=2) while this process runs the raising policy
    with pytest.raises(Exception, match="sensor bus down") as err:
        run_suite(["oracle", "lib_raising_policy:raiser"], ["slight", "moderate", "rough"], 0, 200.0,
                  keep_plot=False, jobs=2)
    assert err is not None  # the traceback (and the suite's frame) is still held here
    assert multiprocessing.active_children() == []


# --------------------------------------------------------------------------- (d) vector env memory


def test_a_vector_env_over_the_memory_cap_is_refused_up_front():
    kwargs = {"episode_s": 3600.0, "sim_dt": 0.001, "preview_steps": 20, "record_s": 10000.0}
    one = estimated_bytes(3600.0, 0.05, 0.001, 20, 10000.0)
    assert one < MEMORY_CAP_BYTES  # one env fits: only the batch does not
    n = MEMORY_CAP_BYTES // one + 1
    with pytest.raises(ValueError, match=rf"^num_envs={n} environments .* need about "
                                         rf"{n * one / 2**30:.3g} GiB together, over the cap of 4 GiB") as err:
        AHCVectorEnv(num_envs=n, **kwargs)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=rf"^num_envs={n} "):
        gym.make_vec("AHC-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    AHCVectorEnv(num_envs=2, episode_s=10.0, record_s=20.0).close()  # a small batch still builds
