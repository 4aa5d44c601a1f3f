"""Regression tests of the reliability issue, command-line part: a policy is its name and its
content, no worker outlives ``ahc-eval``, every argument is checked before any work starts (one
line naming it, exit 2), and hyperparameter strings run no code."""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import tracemalloc
import types
import zipfile
from pathlib import Path

import pytest

import eval.cli as cli
from ahc_env.agent_card import file_sha256, shipped_agents
from eval import report
from eval.db import open_db
from eval.policies import resolve_policy
from eval.runners import estimated_suite_bytes
from eval.scenarios import get_scenario
from eval.suite import SUITE, run_one, run_suite

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "train" / "agents"

POLICIES = '''
import numpy as np

class Const:
    supports_batch = False
    def __init__(self, value, name):
        self.value, self.name = value, name
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.value, state

class Raises:
    name = "raiser"
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        raise RuntimeError("sensor bus down")

def impostor():
    return Const(np.zeros(1), "pd")       # a callable calling itself like the PD baseline

def text_action():
    return Const("0.5", "text")

def raiser():
    return Raises()
'''


@pytest.fixture()
def mod(tmp_path_factory, monkeypatch) -> str:
    d = tmp_path_factory.mktemp("relpol")
    (d / "rel_cli_policies.py").write_text(POLICIES)
    monkeypatch.syspath_prepend(str(d))
    sys.modules.pop("rel_cli_policies", None)
    return "rel_cli_policies"


def _fails(argv: list[str], capsys, match: str) -> str:
    """``ahc-eval argv`` exits 2 with one stderr line matching ``match``."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert __import__("re").search(match, err), err
    return err


def _row(policy: str, sha: str | None, scenario: str, pct: float, **over) -> dict:
    row = {"suite_id": "t", "policy": policy, "policy_spec": policy, "knowledge": "causal", "preview_s": 0.0,
           "control_dt": 0.05, "agent_sha256": sha, "scenario": scenario, "scenario_version": 1,
           "scenario_overrides": {}, "seed": 0, "duration_s": 1000.0, "package_version": "0",
           "rms_uncompensated_m": 1.0, "rms_compensated_m": 0.1, "heave_compensation_pct": pct, "rms_command": 0.1,
           "saturation_fraction": 0.0, "peak_payload_m": 0.3, "overshoot_m": None, "settling_time_s": None,
           "sim_wall_s": 0.1}
    row.update(over)
    return row


# --------------------------------------------------------------------------- identity


def test_a_zip_under_a_shipped_agents_name_is_listed_with_its_hash(tmp_path):
    """Reproduction: an ahc-train run keeps the card name ``ppo``; it must not become the shipped ppo."""
    run = tmp_path / "ppo.zip"
    shutil.copy(AGENTS / "ppo.zip", run)
    shutil.copy(AGENTS / "ppo.json", run.with_suffix(".json"))
    with zipfile.ZipFile(run, "a") as zf:  # other bytes (another training run), same card
        zf.comment = b"a 2000-step run"
    sha = file_sha256(run)
    assert sha != file_sha256(AGENTS / "ppo.zip")
    entry = resolve_policy(f"ppo:{run}")
    assert entry.name == f"ppo@{sha[:8]}" and entry.sha256 == sha
    # the shipped agent itself, by name or by path, keeps its name
    assert resolve_policy("ppo").name == "ppo"
    assert resolve_policy(f"ppo:{shipped_agents()['ppo']}").name == "ppo"


def test_a_callable_named_like_a_baseline_is_listed_with_its_hash(mod, monkeypatch):
    entry = resolve_policy(f"{mod}:impostor")
    assert entry.name.startswith("pd@") and entry.name == f"pd@{entry.sha256[:8]}"
    assert resolve_policy("pd").name == "pd"
    # without a file to hash it cannot be told apart: refused
    ghost = types.ModuleType("rel_ghost")
    exec("import types\ndef make():\n    return types.SimpleNamespace(name='mpc', predict=lambda o, **k: (0.0, None))",
         ghost.__dict__)
    monkeypatch.setitem(sys.modules, "rel_ghost", ghost)
    with pytest.raises(ValueError, match="calls itself 'mpc', the name of a baseline"):
        resolve_policy("rel_ghost:make")


def test_stored_rows_of_one_name_and_two_hashes_are_never_averaged(tmp_path):
    """Both reproductions in a store written before names were checked: ppo 99.26 % beside a
    run under its name at -14.1 %, pd 92.3 % beside a callable named pd at 0 %."""
    shipped, run, fake = "a" * 64, "b" * 64, "c" * 64
    scenarios = list(report.COMPOSITE_SCENARIOS)
    with open_db(tmp_path / "r.db") as db:
        for sc in scenarios:
            db.insert_run(_row("ppo", shipped, sc, 99.26))
            db.insert_run(_row("pd", None, sc, 92.3, control_dt=0.001))
        for sc in scenarios:  # later rows, same names and keys, other content
            db.insert_run(_row("ppo", run, sc, -14.1))
            db.insert_run(_row("pd", fake, sc, 0.0))
        rows = db.rows()
    assert len(rows) == 4 * len(scenarios)  # the latest rows of each identity, none hidden
    by = {r["policy"]: r for r in report.ranking(rows)}
    assert set(by) == {"ppo@aaaaaaaa", "ppo@bbbbbbbb", "pd", "pd@cccccccc"}
    assert by["ppo@aaaaaaaa"]["mean_pct"] == pytest.approx(99.26)
    assert by["ppo@bbbbbbbb"]["mean_pct"] == pytest.approx(-14.1)
    assert by["pd"]["composite_pct"] == pytest.approx(92.3) and by["pd@cccccccc"]["composite_pct"] == 0.0
    # one identity per name: the plain name
    assert {r["policy"] for r in report.ranking([r for r in rows if r["agent_sha256"] in (None, shipped)])} \
        == {"ppo", "pd"}


def test_the_suite_stores_an_impostor_beside_the_baseline(mod, tmp_path, capsys):
    db = tmp_path / "r.db"
    assert cli.main(["--db", str(db), "--out", str(tmp_path / "out"), "--policies", f"pd,{mod}:impostor",
                     "--scenarios", "slight", "--duration", "20", "--quiet", "--no-plots", "--jobs", "1"]) == 0
    capsys.readouterr()
    with open_db(db, create=False) as d:
        rows = d.rows()
    names = sorted(r["policy"] for r in rows)
    assert names[0] == "pd" and names[1].startswith("pd@")
    pcts = {r["policy"]: r["heave_compensation_pct"] for r in rows}
    assert pcts["pd"] > 50.0 and abs(pcts[names[1]]) < 1e-9  # a zero command compensates nothing


# --------------------------------------------------------------------------- interrupts


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _default_sigint() -> None:
    # As a terminal's foreground job has it. A test run started in the background of a
    # non-interactive shell ignores SIGINT, the child inherits that, and Python then installs no
    # KeyboardInterrupt handler: the signal would not reach ahc-eval's own handling.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_killing_ahc_eval_leaves_no_worker(sig, tmp_path):
    db = tmp_path / "r.db"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "eval.cli", "suite", "--db", str(db), "--out", str(tmp_path / "o"),
                             "--policies", "pd,lqi,oracle", "--scenarios", "slight,moderate,rough,disturbance",
                             "--duration", "1000", "--jobs", "2", "--quiet", "--no-plots"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path,
                            preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while not workers and time.monotonic() < deadline and proc.poll() is None:
            workers = [c for c in _children(proc.pid) if _alive(c)]
            time.sleep(0.05)
        assert workers, "the worker never started"
        time.sleep(0.5)  # the worker is in its first oracle run
        assert all(_alive(w) for w in workers)
        os.kill(proc.pid, sig)
        proc.wait(30)
        gone = time.monotonic() + 5
        while any(_alive(w) for w in workers) and time.monotonic() < gone:
            time.sleep(0.05)
        assert not any(_alive(w) for w in workers), f"worker(s) {workers} outlived the parent ({sig!r})"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = proc.stderr.read().decode()
    if sig != signal.SIGKILL:
        assert proc.returncode == (143 if sig == signal.SIGTERM else 130), err
        assert "Traceback" not in err and "every finished run is stored" in err, err
    # what was finished is stored whole; the store is sound
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert con.execute("SELECT COUNT(*) FROM runs WHERE heave_compensation_pct IS NULL").fetchone()[0] == 0
    con.close()


class _Sleepy:
    """A 'controller' whose run takes 30 s: the worker is busy when it is looked at and ended."""

    def run(self, inputs):
        time.sleep(30.0)


def _pipe_ends(pid: int, inode: int) -> list[int]:
    """Access modes (0 read, 1 write) of the fds of ``pid`` open on the pipe ``inode``."""
    modes = []
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            if os.readlink(f"/proc/{pid}/fd/{fd}") != f"pipe:[{inode}]":
                continue
            info = Path(f"/proc/{pid}/fdinfo/{fd}").read_text()
        except OSError:
            continue
        flags = int(next(line.split()[1] for line in info.splitlines() if line.startswith("flags:")), 8)
        modes.append(flags & os.O_ACCMODE)
    return modes


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_worker_holds_only_its_writing_end_and_is_ended_by_close():
    """With the pipe's reading end only in the parent, a send after the parent's death fails
    (EPIPE) instead of blocking forever on a full pipe nobody reads."""
    from eval.parallel import Worker
    from eval.policies import PolicyEntry
    from eval.suite import prepare

    entry = PolicyEntry(name="sleepy", spec="sleepy", kind="controller", obj=_Sleepy(), knowledge="oracle",
                        control_dt=0.05)
    worker = Worker([entry], prepare([get_scenario("slight")], 0, 5.0), keep_plot=False)
    try:
        inode = os.fstat(worker.fileno()).st_ino
        deadline = time.monotonic() + 10
        while _pipe_ends(worker.pid, inode) != [os.O_WRONLY] and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _pipe_ends(worker.pid, inode) == [os.O_WRONLY]
        assert _alive(worker.pid)
    finally:
        t0 = time.monotonic()
        worker.close()
    assert not _alive(worker.pid) and time.monotonic() - t0 < 5.0


# --------------------------------------------------------------------------- arguments


def test_an_unknown_policy_touches_no_database(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _fails(["suite", "--policies", "pd,nosuch", "--db", "x.db", "--quiet"], capsys, "unknown policy 'nosuch'")
    _fails(["--policies", "pd,pd", "--db", "x.db", "--quiet"], capsys, "given twice: pd")
    assert list(tmp_path.iterdir()) == []


def test_top_level_db_and_out_are_not_overridden_by_the_subcommand(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ["--policies", "pd", "--scenarios", "slight", "--duration", "20", "--quiet", "--no-plots"]
    assert cli.main(["--db", "top.db", "--out", "top-out", "--seed", "3", "suite", *base]) == 0
    assert (tmp_path / "top.db").exists() and (tmp_path / "top-out" / "report.md").exists()
    assert not (tmp_path / "ahc-eval.db").exists() and not (tmp_path / cli.DEFAULT_OUT).exists()
    with open_db("top.db", create=False) as db:
        assert [r["seed"] for r in db.rows()] == [3]
    # given after the command, it counts the same
    assert cli.main(["suite", "--db", "sub.db", "--out", "sub-out", *base]) == 0
    assert (tmp_path / "sub.db").exists() and (tmp_path / "sub-out" / "report.md").exists()
    assert cli.main(["--db", "top.db", "run", "--policy", "pd", "--scenario", "slight", "--duration", "10"]) == 0
    with open_db("top.db", create=False) as db:
        assert db.count() == 2  # run --db from the top level: stored there too
    capsys.readouterr()
    assert cli.main(["--db", "top.db", "leaderboard", "--format", "json", "--view", "runs"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 2


def test_read_only_commands_open_the_store_read_only(tmp_path, capsys, monkeypatch):
    with open_db(tmp_path / "r.db") as db:
        db.insert_run(_row("pd", None, "slight", 90.0))
    seen = []

    def spy(*args, **kwargs):
        seen.append(kwargs.get("readonly"))
        return open_db(*args, **kwargs)

    monkeypatch.setattr(cli, "open_db", spy)
    assert cli.main(["leaderboard", "--db", str(tmp_path / "r.db")]) == 0
    assert seen == [True]


@pytest.mark.parametrize("out", ["FILE", "FILE/sub", "/proc/self/ahc-report"])
def test_a_bad_out_is_refused_before_the_suite_runs(out, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FILE").write_text("not a folder")

    def no_work(*args, **kwargs):
        raise AssertionError("the suite ran")

    monkeypatch.setattr(cli, "run_suite_seeds", no_work)
    _fails(["--out", out, "--db", "r.db", "--policies", "pd", "--quiet"], capsys, r"--out .*(a file|cannot write)")
    assert not (tmp_path / "r.db").exists()


def test_a_duration_that_cannot_fit_memory_is_refused_up_front(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _fails(["run", "--policy", "pd", "--scenario", "moderate", "--duration", "1e9", "--db", "r.db"], capsys,
           r"need about [0-9.e+]+ GiB")
    # the suite's 1 ms signals beyond this machine's memory (here: a 2 GiB machine)
    monkeypatch.setattr("eval.runners.physical_memory_bytes", lambda: 2 * 2**30)
    _fails(["--policies", "pd", "--duration", "10000", "--db", "r.db", "--quiet"], capsys,
           rf"--duration 10000 s on {len(SUITE)} scenario\(s\) needs about [0-9.]+ GiB .* 2 GiB")
    _fails(["reproduce", "--duration", "40000"], capsys, r"--duration 40000 s on 3 scenario\(s\) needs about")
    assert not (tmp_path / "r.db").exists()


def test_the_suite_memory_estimate_bounds_the_measured_peak(mod):
    zero = resolve_policy(f"{mod}:impostor")
    run_suite(["pd"], ["slight"], 0, 10.0, keep_plot=False)  # imports and kernels out of the measurement
    for specs, names, learned in ((["pd"], ["slight", "moderate", "noise-low"], False),
                                  ([zero], ["slight", "offset-90"], True), (["ppo"], ["moderate"], True)):
        tracemalloc.start()
        run_suite(specs, names, 0, 200.0, keep_plot=True)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        need = estimated_suite_bytes(len(names), 200.0, learned)
        assert peak <= need < 4 * peak, (specs, peak, need)


def test_a_policy_whose_predict_raises_is_one_line(mod, tmp_path, capsys):
    err = _fails(["run", "--policy", f"{mod}:raiser", "--scenario", "slight", "--duration", "10"], capsys,
                 r"policy 'raiser': predict raised RuntimeError: sensor bus down")
    assert "Traceback" not in err


def test_a_text_action_is_refused_naming_the_policy(mod):
    with pytest.raises(ValueError, match=r"policy 'text' returned a bad action: action must be real numbers"):
        run_one(f"{mod}:text_action", get_scenario("slight"), 0, 5.0)


def _agent_copy(tmp_path: Path, card: dict | None = None, algo: str = "ppo") -> Path:
    """The shipped ppo (or, for ``algo="sac"``, a tiny untrained SAC with ppo's card saying
    sac: no SAC is shipped) at ``tmp_path/agent.zip``, with ``card``'s fields over its card."""
    z = tmp_path / "agent.zip"
    base = json.loads((AGENTS / "ppo.json").read_text())
    if algo == "sac":
        import gymnasium as gym
        from stable_baselines3 import SAC

        SAC("MlpPolicy", gym.make("AHC-v0"), buffer_size=10, learning_starts=1, device="cpu").save(z)
        base["algo"] = "sac"
    else:
        shutil.copy(AGENTS / f"{algo}.zip", z)
    if card is not None:
        base.update(card)
        z.with_suffix(".json").write_text(json.dumps(base))
    return z


def test_a_truncated_zip_is_one_line(tmp_path, capsys):
    z = _agent_copy(tmp_path)
    z.write_bytes(z.read_bytes()[: z.stat().st_size // 2])
    _fails(["run", "--policy", f"ppo:{z}", "--scenario", "slight", "--duration", "10"], capsys,
           r"agent.zip.*(not a readable|cannot load)")


def test_an_algorithm_that_is_not_the_zips_is_one_line(tmp_path, capsys):
    z = _agent_copy(tmp_path)
    _fails(["run", "--policy", f"sac:{z}", "--scenario", "slight", "--duration", "10"], capsys,
           r"holds a PPO(/A2C/TRPO)? policy .* not SAC as the spec says")
    z = _agent_copy(tmp_path, {"algo": "sac"})
    _fails(["run", "--policy", str(z), "--scenario", "slight", "--duration", "10"], capsys,
           r"holds a PPO(/A2C/TRPO)? policy .* not SAC as its card says")
    _fails(["run", "--policy", f"ppo:{z}", "--scenario", "slight", "--duration", "10"], capsys,
           r"the spec says PPO but the card .* says SAC")
    z = _agent_copy(tmp_path, {}, algo="sac")
    _fails(["run", "--policy", f"td3:{z}", "--scenario", "slight", "--duration", "10"], capsys,
           r"the spec says TD3 but the card")


@pytest.mark.parametrize("card, match", [
    ({"env_kwargs": [0.05, 0]}, "env_kwargs must be a mapping"),
    ({"obs_normalization": {"mean": [0.0] * 9, "var": [1.0] * 8 + [-1.0]}},
     r"var must be finite and >= 0, got \[-1.0\] at index \[8\]"),
    ({"obs_normalization": {"mean": [0.0] * 9, "var": [float("nan")] + [1.0] * 8}},
     r"var must be finite and >= 0, got \[nan\] at index \[0\]"),
])
def test_a_bad_card_is_one_line(card, match, tmp_path, capsys):
    z = _agent_copy(tmp_path, card)
    _fails(["run", "--policy", str(z), "--scenario", "slight", "--duration", "10"], capsys, match)


# --------------------------------------------------------------------------- hyperparameter strings


@pytest.mark.parametrize("text", [
    "__import__('os').system('touch {marker}')",
    "dict(net_arch=[64], x=__import__('pathlib').Path('{marker}').touch())",
    "dict(features_extractor_class=__import__('os', fromlist=['system']).system)",
    "dict(activation_fn=nn.Module)",
    "dict(a=(lambda: open('{marker}', 'w'))())",
    "dict(**{{'a': 1}})",
])
def test_a_policy_kwargs_string_runs_no_code(text, tmp_path, capsys, monkeypatch):
    from train import cli as train_cli

    marker = tmp_path / "PWNED"
    monkeypatch.setattr("train.train.train", lambda *a, **k: (_ for _ in ()).throw(AssertionError("trained")))
    config = tmp_path / "evil.yml"
    config.write_text("AHC-v0:\n  n_envs: 1\n  policy_kwargs: " + json.dumps(text.format(marker=marker)) + "\n")
    rc = train_cli.main(["--algo", "ppo", "--config", str(config), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "policy_kwargs" in err and ("not allowed" in err or "not in ahc-train's registry" in err), err
    assert not marker.exists()


def test_the_shipped_hyperparameters_still_name_their_extractor():
    from train.config import load_hyperparams
    from train.policies import SkipMlpExtractor

    for algo in ("ppo", "sac"):
        cfg = load_hyperparams(algo)
        assert cfg.algo_kwargs["policy_kwargs"]["features_extractor_class"] is SkipMlpExtractor
        assert cfg.normalize is None and cfg.ahc["obs_scaling"] == "physical"  # the policy's fixed scales
    # the same strings as rl-baselines3-zoo evaluates them (plain eval) give the same values
    text = textwrap.dedent((ROOT / "train" / "hyperparams" / "ppo.yml").read_text())
    import yaml

    raw = yaml.safe_load(text)["AHC-v0"]["policy_kwargs"]
    import torch.nn as nn

    assert eval(raw, {"nn": nn}) == load_hyperparams("ppo").algo_kwargs["policy_kwargs"]
