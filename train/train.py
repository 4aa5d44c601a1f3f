"""The training logic behind ``ahc-train``: envs, validation, checkpoints, the agent card.

Collection uses the native batched AHC-v0 (:func:`ahc_env.envs.sb3.make_sb3_vec_env`),
optionally wrapped in the reward shaping of :mod:`train.wrappers` and SB3's ``VecNormalize``.
A :class:`ValidationCallback` scores the deterministic policy on fixed *validation* seeds of the
slight, moderate and rough seas (the env's own ``reset(seed=...)`` seeding, so disjoint from the
leaderboard's evaluation seeds, which go through :data:`eval.scenarios.EVAL_ENTROPY`) through the
leaderboard's own runner and metric (:func:`eval.runners.drive`, :func:`eval.metrics.run_metrics`),
writes the learning curve as CSV and keeps the best model. Agents are saved in the format of
:mod:`ahc_env.agent_card` (SB3 zip + JSON card holding the observation statistics).

Training sits below evaluation: it imports :mod:`eval` (to score), never the other way round.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import stable_baselines3
import torch
from gymnasium.utils import seeding
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecNormalize

import ahc_env
from ahc_env.agent_card import (ALGOS, IN_POLICY, NormalizedModel, ObsNormalizer, algo_class, file_sha256,
                                previewed_s, verified_shipped, write_card as write_card_file)
from ahc_env.envs.ahc_env import episode_seed
from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import observation_scales
from ahc_env.envs.episode import draw_episode
from ahc_env.envs.sb3 import make_sb3_vec_env
from ahc_env.metrics import WARMUP_S, score_window
from ahc_env.sb3_zip import TRUST_FLAG
from baselines.observation_stepper import ResidualPolicy
from eval.metrics import run_metrics
from eval.policies import INTERFACE_KWARGS, as_policy
from eval.runners import drive
from train.checkpoint import apply_resume_hyperparams, checkpoint_timesteps, load_checkpoint
from train.config import AHC_TRAIN_SECTION, ENV_ID, TrainConfig, load_hyperparams, parse_entry, policy_argument
from train.distill import distill
from train.policies import baked_normalization, make_odd, normalizing_extractors, set_policy_normalization
from train.warm_start import CriticWarmup, apply_warm_start
from train.wrappers import VEC_EQUIVALENTS, ResidualVecEnv

#: Env arguments that define the agent's interface to the plant, as its card records them: the
#: leaderboard's (:data:`eval.policies.INTERFACE_KWARGS`) but the reward's command penalty,
#: which shapes training only (every other argument is the scenario's).
INTERFACE_KEYS = tuple(k for k in INTERFACE_KWARGS if k != "command_penalty")
#: Clip of the physical scaling, in scales: a 1 m payload error (10 scales of 0.1 m) reaches it.
PHYSICAL_CLIP = 10.0
#: Validation seas, name -> AHC-v0 condition: the paper's three seas and one of each hard condition the suite holds (a payload offset, high
#: encoder noise, the realistic MRU, a swash-saturating beam sea): on validation seeds, never
#: the evaluation seeds, so selecting the best model does not tune on the leaderboard.
VALIDATION_SEAS = {"slight": {"sea_state": "slight"}, "moderate": {"sea_state": "moderate"},
                   "rough": {"sea_state": "rough"},
                   "offset": {"sea_state": "moderate", "setpoint_step": (80.0, 130.0, 1.0)},
                   "noise-high": {"sea_state": "moderate", "noise": "high"},
                   "mru": {"sea_state": "moderate", "mru": "realistic"},
                   "beam": {"sea_state": {"Hs": 5.5, "Tp": 11.0}, "heading_deg": 95.0}}
#: Validation seeds are ``VALIDATION_SEED + i`` through the env's own reset seeding.
VALIDATION_SEED = 1_000_000


def interface_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The agent's interface arguments (defaults filled in) out of its training env arguments."""
    c = AHCConfig.from_kwargs(**{k: v for k, v in env_kwargs.items() if k in INTERFACE_KEYS})
    out = {"control_dt": c.control_dt, "command_scale": c.command_scale,
           "preview_steps": c.preview_steps, "preview_dt": c.preview_dt}
    # Written only when they differ from the default, so older cards read the same.
    if c.preview != "true":
        out["preview"] = c.preview
    if c.obs_history != 1:
        out["obs_history"] = c.obs_history
    if c.mru_band_rad_s != 0:
        out["mru_band_rad_s"] = c.mru_band_rad_s
    if c.mru_gain_window_s != 0:
        out["mru_gain_window_s"] = c.mru_gain_window_s
    if c.mru_history_s != 0:
        out["mru_history_s"] = c.mru_history_s
    return out


def interface_knowledge(interface: dict[str, Any]) -> str:
    """``preview`` for an agent that sees the true future, else ``causal`` (a forecast in the
    preview slots, ``preview="predicted"``, is computed from measurements so far)."""
    return "preview" if previewed_s(interface) > 0 else "causal"


def make_train_env(cfg: TrainConfig, n_envs: int, seed: int):
    """The SB3 VecEnv ``cfg`` describes: native batched AHC-v0, reward wrapper, the residual's base
    controller (:class:`~train.wrappers.ResidualVecEnv`), VecNormalize (none with the physical
    scaling, which the policy applies itself)."""
    if cfg.normalize and cfg.ahc["obs_scaling"] == "physical":
        raise ValueError(f"{cfg.source}: normalize and {AHC_TRAIN_SECTION}.obs_scaling: physical would both "
                         "normalise the observation; set normalize: false")
    env = make_sb3_vec_env(n_envs, seed=seed, **cfg.env_kwargs)
    if cfg.env_wrapper:
        env = VEC_EQUIVALENTS[cfg.env_wrapper](env)
    if cfg.ahc["residual"]:
        env = ResidualVecEnv(env, **cfg.ahc["residual"], config=AHCConfig.from_kwargs(**cfg.env_kwargs))
    if cfg.normalize:
        gamma = cfg.algo_kwargs.get("gamma", 0.99)
        env = VecNormalize(env, gamma=gamma, **cfg.normalize)
    return env


def find_vecnormalize(env: Any) -> VecNormalize | None:
    """The ``VecNormalize`` in a stack of VecEnv wrappers (None without one)."""
    while env is not None and not isinstance(env, VecNormalize):
        env = getattr(env, "venv", None)
    return env


def obs_stats(env: Any) -> dict[str, Any] | None:
    """The observation statistics of a ``VecNormalize`` (None without one), as JSON."""
    env = find_vecnormalize(env)
    if env is None or not env.norm_obs:
        return None
    return {"mean": env.obs_rms.mean.tolist(), "var": env.obs_rms.var.tolist(),
            "count": float(env.obs_rms.count), "clip": float(env.clip_obs), "epsilon": float(env.epsilon)}


def validation_seed(i: int) -> np.random.SeedSequence:
    """The episode seed of validation episode ``i``: what ``reset(seed=VALIDATION_SEED + i)`` draws
    (the env's own seeding, as sub-env ``i`` of a vector env reset with ``VALIDATION_SEED``)."""
    return episode_seed(seeding.np_random(VALIDATION_SEED + int(i))[0])


def validate(model: Any, stats: dict[str, Any] | None, interface: dict[str, Any], seeds: int = 2,
             scored_s: float = 100.0, seas: dict[str, dict[str, Any]] = VALIDATION_SEAS,
             extra_env_kwargs: dict[str, Any] | None = None,
             residual: dict[str, Any] | None = None) -> dict[str, float]:
    """Heave compensation (%) of the deterministic policy per validation sea.

    ``seeds`` episodes per sea (:func:`validation_seed`, never the evaluation seed space), each
    :data:`~ahc_env.metrics.WARMUP_S` + ``scored_s`` long, stepped through the leaderboard's runner
    (:func:`eval.runners.drive`, observations normalised by the card's
    :class:`~ahc_env.agent_card.ObsNormalizer`) and scored by its metric
    (:func:`eval.metrics.run_metrics` over :func:`~ahc_env.metrics.score_window`); the mean over
    the seeds. ``residual`` (``{"base", "scale"}``): the model is the correction on that controller
    (:class:`~baselines.observation_stepper.ResidualPolicy`).
    """
    knowledge = interface_knowledge(interface)
    network = NormalizedModel(model, ObsNormalizer.from_stats(stats), "validation", interface, knowledge)
    policy = as_policy(ResidualPolicy(network, **residual, env_kwargs=interface, name="validation")
                       if residual else network)
    window = score_window(scored_s)
    out = {}
    for name, condition in seas.items():
        config = AHCConfig.from_kwargs(episode_s=WARMUP_S + scored_s, rope_travel_m=1e3,
                                       **{**(extra_env_kwargs or {}), **condition, **interface})
        episodes = [draw_episode(config, validation_seed(i)) for i in range(seeds)]
        histories, _ = drive(policy, config, episodes)
        pct = [run_metrics(h, ep.setpoint, window, ep.winch.swash_limit, keep_plot=False)[0]["heave_compensation_pct"]
               for h, ep in zip(histories, episodes)]
        out[name] = float(np.mean(pct))
    return out


def validation_env_kwargs(train_env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The training env's arguments that validation keeps (its winch, sensors, interface): all but
    what draws the episode, which each validation sea sets itself."""
    return {k: v for k, v in train_env_kwargs.items() if k not in ("randomize", "sea_state", "episode_s", "setpoint_step")}


def write_card(zip_path: Path, algo: str, name: str, stats: dict[str, Any] | None, train_env_kwargs: dict[str, Any],
               training: dict[str, Any], in_policy: bool = False) -> dict[str, Any]:
    """Write the card of ``zip_path`` (:mod:`ahc_env.agent_card`'s format) and return it.

    ``in_policy``: the zip's policy holds ``stats`` itself (the card's ``obs_normalization`` is
    then null and the statistics are kept in ``training.obs_stats`` for a resumed run).
    """
    interface = interface_kwargs(train_env_kwargs)
    card = {
        "name": name, "algo": algo, "env_id": ENV_ID, "env_kwargs": interface, "knowledge": interface_knowledge(interface),
        "preview_s": previewed_s(interface),
        "obs_normalization": None if in_policy else stats,
        **({"normalization": IN_POLICY} if in_policy else {}),
        **({"residual": training["residual"]} if training.get("residual") else {}),
        "training": {**training, "env_kwargs": train_env_kwargs, "sha256": file_sha256(zip_path),
                     **({"obs_stats": stats} if in_policy else {})},
    }
    write_card_file(zip_path, card)
    return card


def physical_normalizer(env_kwargs: dict[str, Any]) -> ObsNormalizer:
    """The fixed normaliser of ``obs_scaling: physical``: each input over its physical scale
    (:func:`ahc_env.envs.core.observation_scales`), clipped at :data:`PHYSICAL_CLIP`."""
    scales = observation_scales(AHCConfig.from_kwargs(**env_kwargs))
    return ObsNormalizer(np.zeros(scales.size), scales, PHYSICAL_CLIP)


def save_agent(model, env, path: str | os.PathLike[str], algo: str, train_env_kwargs: dict[str, Any],
               training: dict[str, Any]) -> Path:
    """Write ``path`` (.zip) and its card ``.json`` beside it.

    The ``VecNormalize`` statistics go into the saved policy when it can hold them
    (:func:`train.policies.baked_normalization`: the zip alone then takes raw observations);
    the live model keeps normalising nothing itself, as training goes on through ``VecNormalize``.
    """
    path = Path(path).with_suffix(".zip")
    path.parent.mkdir(parents=True, exist_ok=True)
    stats = obs_stats(env)
    partial = path.with_name(path.stem + ".partial.zip")  # a crash mid-write leaves the old zip whole
    with baked_normalization(model, ObsNormalizer.from_stats(stats)) as baked:
        model.save(partial)
    os.replace(partial, path)
    # Baked just now, or held all along (the physical scaling lives in the policy from the start).
    in_policy = baked or any(not ex.is_identity() for ex in normalizing_extractors(model.policy))
    write_card(path, algo, path.stem, stats, train_env_kwargs, training, in_policy)
    return path


def card_obs_stats(card: dict[str, Any]) -> dict[str, Any] | None:
    """The observation statistics a card records, in ``VecNormalize``'s form (in-policy agents keep
    them in ``training``); for the physical scaling the equivalent statistics, mean 0 and variance
    the squared scale (``epsilon`` 0: :class:`~ahc_env.agent_card.ObsNormalizer` gets the scales
    back exactly)."""
    training = card.get("training", {})
    if training.get("obs_scaling") == "physical" and "obs_scales" in training:
        scales = np.asarray(training["obs_scales"], dtype=np.float64)
        return {"mean": [0.0] * scales.size, "var": (scales**2).tolist(), "epsilon": 0.0,
                "clip": float(training.get("obs_clip", PHYSICAL_CLIP))}
    if card.get("normalization") == IN_POLICY:
        return training.get("obs_stats")
    return card.get("obs_normalization")


class ValidationCallback(BaseCallback):
    """Every ``eval_freq`` env steps: validate, append to the CSV curve, keep the best model."""

    def __init__(self, interface: dict[str, Any], cfg: TrainConfig, out: Path, name: str, eval_freq: int,
                 eval_seeds: int, eval_scored_s: float, training: dict[str, Any], t_start: float,
                 verbose: int, on_validation: Callable[[dict[str, float]], None] | None = None,
                 validate_start: bool = False) -> None:
        super().__init__(verbose)
        self.validate_start = validate_start
        self.on_validation = on_validation
        self.interface, self.cfg, self.out, self.name = interface, cfg, out, name
        self.eval_freq, self.eval_seeds, self.eval_scored_s = eval_freq, eval_seeds, eval_scored_s
        self.training_info, self.t_start = training, t_start
        self.curve = out / f"{name}_curve.csv"
        self.best = -np.inf
        self.last = 0
        self.rows: list[dict[str, float]] = []

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps
        if not self.curve.exists() or self.num_timesteps == 0:
            with open(self.curve, "w", newline="") as fh:
                csv.writer(fh).writerow(["timesteps", "wall_s", *VALIDATION_SEAS, "mean"])
        else:  # resumed: keep the earlier rows and their best
            with open(self.curve) as fh:
                rows = list(csv.DictReader(fh))
            if rows:
                self.best = max(float(r["mean"]) for r in rows)
        if self.validate_start and self.num_timesteps == 0:  # a distilled actor is a candidate before RL moves it
            self.evaluate()

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.eval_freq:
            self.last = self.num_timesteps
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.num_timesteps > self.last or not self.rows:
            self.evaluate()

    def evaluate(self) -> None:
        stats = obs_stats(self.training_env)
        scores = validate(self.model, stats, self.interface, self.eval_seeds, self.eval_scored_s,
                          extra_env_kwargs=validation_env_kwargs(self.cfg.env_kwargs), residual=self.cfg.ahc["residual"])
        mean = float(np.mean(list(scores.values())))
        wall = time.perf_counter() - self.t_start + self.training_info.get("wall_s_before", 0.0)
        row = {"timesteps": self.num_timesteps, "wall_s": round(wall, 1), **scores, "mean": mean}
        self.rows.append(row)
        with open(self.curve, "a", newline="") as fh:
            csv.writer(fh).writerow([row["timesteps"], row["wall_s"], *(f"{scores[k]:.4f}" for k in VALIDATION_SEAS),
                                     f"{mean:.4f}"])
        for k, v in scores.items():
            self.logger.record(f"validation/{k}_pct", v)
        self.logger.record("validation/mean_pct", mean)
        if self.verbose:
            print(f"[validation] {self.num_timesteps} steps, {wall:.0f} s: "
                  + ", ".join(f"{k} {v:.2f}%" for k, v in scores.items()), flush=True)
        if mean > self.best:
            self.best = mean
            save_agent(self.model, self.training_env, self.out / f"{self.name}_best.zip", self.cfg.algo,
                       self.cfg.env_kwargs, {**self.training_info, "timesteps": self.num_timesteps, "wall_s": wall, "validation": scores})
        if self.on_validation is not None:  # after the curve and the best model are on disk
            self.on_validation(dict(row))


def provenance(cfg: TrainConfig, command: str) -> dict[str, Any]:
    """What a card's ``training`` records of how an agent was made from ``cfg`` by ``command``: the
    command and config (portable), package version and git commit, the hyperparameters, the
    library versions and the machine, the ``ahc-train`` section and the physical scales."""
    out: dict[str, Any] = {
        "command": portable_command(command), "config": portable_source(cfg.source),
        "package_version": ahc_env.__version__, "git_commit": git_commit(), "hyperparams": cfg.raw,
        "sb3": stable_baselines3.__version__, "torch": torch.__version__, "python": platform.python_version(),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, 1 torch thread",
        **{key: value for key, value in cfg.ahc.items() if value is not None},
    }
    if cfg.ahc["obs_scaling"] == "physical":
        physical = physical_normalizer(cfg.env_kwargs)
        out.update(obs_scales=physical.scale.tolist(), obs_clip=physical.clip)
    return out


def distill_actor(model: Any, env: Any, cfg: TrainConfig, seed: int, verbose: int) -> dict[str, Any]:
    """Run the config's ``distill`` (:func:`train.distill.distill`) on the fresh ``model``; what the
    card records of it (the config refuses it beside residual or normalize, :func:`train.config.parse_entry`)."""

    def report(i: int, info: dict[str, Any]) -> None:
        if verbose:
            print(f"[distill] iteration {i}: {info['labels']} labels, teacher share {info['beta']:.3f}, "
                  f"weighted mse {info['weighted_mse']:.2e}, {info['wall_s']:.0f} s", flush=True)

    return distill(model, env, AHCConfig.from_kwargs(**cfg.env_kwargs), cfg.ahc["distill"], seed, report)


def new_model(cfg: TrainConfig, env: Any, seed: int, tensorboard: str | None = None) -> Any:
    """A fresh model of ``cfg`` on ``env``: the physical scaling in its policy, the odd actor and
    the warm start, as the config's ``ahc-train`` section asks."""
    model = algo_class(cfg.algo)(policy_argument(cfg.policy), env, seed=seed, device="cpu", verbose=0,
                                 tensorboard_log=tensorboard, **cfg.algo_kwargs)
    if cfg.ahc["obs_scaling"] == "physical":
        set_policy_normalization(model.policy, physical_normalizer(cfg.env_kwargs))
    if cfg.ahc["odd_policy"]:
        make_odd(model)
    if cfg.ahc["warm_start"]:
        apply_warm_start(model, cfg.ahc["warm_start"], AHCConfig.from_kwargs(**cfg.env_kwargs))
    return model


def train(algo: str, config: str | os.PathLike[str] | None = None, timesteps: int | None = None, seed: int = 0,
          n_envs: int | None = None, out: str | os.PathLike[str] = "runs", name: str | None = None,
          resume: str | os.PathLike[str] | None = None, tensorboard: str | None = None, progress_bar: bool = False,
          eval_freq: int | None = None, eval_seeds: int = 2, eval_scored_s: float = 100.0,
          overrides: dict[str, Any] | None = None, verbose: int = 1, command: str | None = None,
          trust: bool = False, on_validation: Callable[[dict[str, float]], None] | None = None) -> Path:
    """Train ``algo`` on AHC-v0 and save ``OUT/NAME.zip`` + card; return the zip path.

    ``overrides`` replace hyperparameters of the config entry (same keys as the YAML).
    ``resume`` loads the whole checkpoint (its pickled objects included), so it needs ``trust``
    unless the checkpoint is a shipped agent that matches its card's sha256.
    ``on_validation(row)`` is called after every validation with its curve row (``timesteps``,
    ``wall_s``, one key per validation sea and ``mean``, %): ``ahc-tune`` reports it to Ray Tune,
    whose early stopping may end the trial from inside it.
    """
    algo = str(algo).lower()
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    if resume is not None and not trust and not verified_shipped(resume):
        raise ValueError(f"--resume {os.fspath(resume)}: resuming loads the whole checkpoint, which runs code stored "
                         f"in it; pass {TRUST_FLAG} only if you trust the file")
    if tensorboard:
        if importlib.util.find_spec("tensorboard") is None:
            raise ValueError("--tensorboard needs the tensorboard package (pip install tensorboard)")
    cfg = load_hyperparams(algo, config)
    if overrides:
        cfg = parse_entry(algo, {**cfg.raw, **overrides}, cfg.source + " + overrides", cfg.ahc)
    torch.set_num_threads(1)
    set_random_seed(seed)
    n_envs = int(n_envs or cfg.n_envs)
    total = int(timesteps if timesteps is not None else cfg.n_timesteps)
    if resume is not None:
        done = checkpoint_timesteps(resume)
        if done is not None and total <= done:
            asked = f"--timesteps {total}" if timesteps is not None else f"the config's n_timesteps {total}"
            raise ValueError(f"--resume {os.fspath(resume)} has {done} steps already and {asked} is the total to "
                             f"reach, so it would train 0 steps; ask for more than {done}")
    name = name or algo
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()  # the wall time counts a distillation too
    env = make_train_env(cfg, n_envs, seed)
    cls = algo_class(algo)
    training: dict[str, Any] = {"seed": seed, "n_envs": n_envs,
                                **provenance(cfg, command or f"ahc-train --algo {algo}")}
    if resume is not None:
        model = load_checkpoint(cls, resume, env)
        apply_resume_hyperparams(model, cfg)
        card_path = Path(resume).with_suffix(".json")
        if card_path.exists():
            card = json.loads(card_path.read_text())
            stats = card_obs_stats(card)
            vn = find_vecnormalize(env)
            if stats and vn is not None:
                vn.obs_rms.mean = np.asarray(stats["mean"])
                vn.obs_rms.var = np.asarray(stats["var"])
                vn.obs_rms.count = float(stats.get("count", 1e4))
                if card.get("normalization") == IN_POLICY:
                    set_policy_normalization(model.policy, None)  # VecNormalize normalises now, not twice
            training["wall_s_before"] = float(card.get("training", {}).get("wall_s", 0.0))
            reach = card.get("training", {}).get("command_reach")
            if isinstance(reach, dict) and "scale" in reach:
                from train.command_reach import rescale_actor

                # A PPO agent whose reach was widened (train/command_reach.py) trains on at its
                # config's scale, commanding what it did below it.
                rescale_actor(model, float(card["env_kwargs"]["command_scale"]),
                              interface_kwargs(cfg.env_kwargs)["command_scale"])
            training["resumed_from"] = {"path": portable_path(resume),
                                        "timesteps": card.get("training", {}).get("timesteps")}
        if find_vecnormalize(env) is not None and any(not ex.is_identity() for ex in normalizing_extractors(model.policy)):
            raise ValueError(f"checkpoint {resume} normalises inside its policy but has no card with the statistics "
                             f"beside it; VecNormalize would normalise a second time")
        if cfg.ahc["odd_policy"]:
            make_odd(model)
        remaining = max(total - model.num_timesteps, 0)
        reset = False
    else:
        model = new_model(cfg, env, seed, tensorboard)
        remaining, reset = total, True
        if cfg.ahc["distill"]:
            training["distill"] = distill_actor(model, env, cfg, seed, verbose)
    if tensorboard and resume is not None:
        model.tensorboard_log = tensorboard
    interface = interface_kwargs(cfg.env_kwargs)
    eval_freq = int(eval_freq or cfg.ahc["eval_freq"] or max(total // 20, 1000))
    callback = ValidationCallback(interface, cfg, out, name, eval_freq, eval_seeds, eval_scored_s, training, t0, verbose,
                                  on_validation, validate_start="distill" in training)
    callbacks = [CriticWarmup(cfg.ahc["critic_warmup"]), callback] if cfg.ahc["critic_warmup"] else callback
    t_rl = time.perf_counter()
    model.learn(remaining, callback=callbacks, progress_bar=progress_bar, reset_num_timesteps=reset, tb_log_name=name)
    wall = time.perf_counter() - t0 + training.pop("wall_s_before", 0.0)
    training.update({"timesteps": int(model.num_timesteps), "wall_s": round(wall, 1),
                     "steps_per_s": round((model.num_timesteps - (0 if reset else total - remaining)) /
                                          max(time.perf_counter() - t_rl, 1e-9), 1),
                     "validation": callback.rows[-1] if callback.rows else None,
                     "best_validation_mean": callback.best})
    path = save_agent(model, env, out / f"{name}.zip", algo, cfg.env_kwargs, training)
    if cfg.ahc["action_boost"]:
        boost_after_training(cfg, [path, out / f"{name}_best.zip"], eval_seeds, eval_scored_s, verbose)
    if cfg.ahc["pathwise"] and (out / f"{name}_best.zip").exists():
        from train.pathwise import pathwise_saved_agent

        found = pathwise_saved_agent(out / f"{name}_best.zip", cfg.ahc["pathwise"], seed=seed, eval_seeds=eval_seeds,
                                     eval_scored_s=eval_scored_s, verbose=verbose)
        if verbose:
            print(f"[pathwise] {name}_best.zip: iteration {found['iteration']} kept, validation mean "
                  f"{found['table'][0][1]:.3f} -> {np.mean(list(found['validation'].values())):.3f} % "
                  f"({found['wall_s']:.0f} s)", flush=True)
    if cfg.ahc["command_reach"] and (out / f"{name}_best.zip").exists():
        from train.command_reach import reach_saved_agent

        found = reach_saved_agent(out / f"{name}_best.zip", cfg.ahc["command_reach"], eval_seeds=eval_seeds,
                                  eval_scored_s=eval_scored_s, verbose=verbose)
        if verbose:
            print(f"[command reach] {name}_best.zip: command scale {found['scale_from']:g} -> {found['scale']:g}, "
                  f"validation mean {found['table'][0][1]:.3f} -> {np.mean(list(found['validation'].values())):.3f} % "
                  f"({found['wall_s']:.0f} s)", flush=True)
    env.close()
    if verbose:
        print(f"saved {path} ({model.num_timesteps} steps, {wall:.0f} s); best model {out / (name + '_best.zip')}")
    return path


def boost_after_training(cfg: TrainConfig, paths: list[Path], eval_seeds: int, eval_scored_s: float,
                         verbose: int) -> None:
    """The config's ``action_boost`` (:mod:`train.action_boost`) on each saved agent of ``paths``
    (the last model, the best checkpoint), each saved boosted in its place."""
    from train.action_boost import boost_saved_agent

    for path in (p for p in paths if p.exists()):
        found = boost_saved_agent(path, cfg.ahc["action_boost"], eval_seeds=eval_seeds, eval_scored_s=eval_scored_s)
        if verbose:
            print(f"[action boost] {path.name}: above {found['above']:g}, boost {found['boost']:g}: "
                  f"{found['base_pct']:.3f} -> {found['pct']:.3f} % on {found['episodes']} training draws "
                  f"({found['wall_s']:.0f} s); validation mean {np.mean(list(found['validation'].values())):.2f} %",
                  flush=True)


def plot_curve(csv_path: str | os.PathLike[str], png_path: str | os.PathLike[str], title: str = "") -> Path:
    """Training curve PNG (validation heave compensation vs env steps) from the CSV."""
    # Lazy: only the curve plot needs matplotlib (about a second to import), and the backend must
    # be chosen before pyplot is imported.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(csv_path) as fh:
        rows = list(csv.DictReader(fh))
    steps = np.array([float(r["timesteps"]) for r in rows])
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=100)
    for key in VALIDATION_SEAS:
        ax.plot(steps, [float(r[key]) for r in rows], marker=".", label=key)
    wall = [float(r["wall_s"]) for r in rows]
    if wall:
        ax.text(0.01, 0.02, f"wall {wall[-1]:.0f} s at {int(steps[-1]):,} steps", transform=ax.transAxes, fontsize=8)
    ax.set_xlabel("env steps")
    ax.set_ylabel("heave compensation, % (validation seeds)")
    late = [float(r[k]) for r in rows[len(rows) // 2:] for k in VALIDATION_SEAS]
    bottom = min(max(min(late) - 3.0, 50.0), 95.0) if late else 50.0
    ax.set_ylim(bottom, 100)  # early points below the axis are off the chart (see the CSV)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title or Path(csv_path).stem)
    fig.tight_layout()
    fig.savefig(png_path)
    plt.close(fig)
    return Path(png_path)


def command_line() -> str:
    return "ahc-train " + " ".join(shlex.quote(a) for a in sys.argv[1:])


#: The repository (or site-packages) folder that holds the ``train`` package: cards record paths
#: relative to it, so a card says the same on every machine.
REPO_ROOT = Path(__file__).resolve().parent.parent


def portable_path(path: str | os.PathLike[str]) -> str:
    """``path`` as a card records it: relative to the repository root, else to the working
    directory, else its file name alone (an agent's card must not carry a machine's paths)."""
    p = Path(path)
    if not p.is_absolute():
        return os.fspath(p)
    for base in (REPO_ROOT, Path.cwd().resolve()):
        try:
            return os.fspath(p.resolve().relative_to(base))
        except ValueError:
            continue
    return p.name


def portable_command(command: str) -> str:
    """``command`` with every absolute path in it made :func:`portable_path`."""
    try:
        words = shlex.split(command)
    except ValueError:
        return command
    return " ".join(shlex.quote(portable_path(w)) if w.startswith("/") else shlex.quote(w) for w in words)


def portable_source(source: str) -> str:
    """A config's source (``PATH [AHC-v0]``, maybe ``+ overrides``) with its path made portable."""
    path, sep, rest = source.partition(" [")
    return portable_path(path) + sep + rest


def card_config_path(card: dict[str, Any]) -> Path:
    """The hyperparameter file a card's agent was trained from (its ``training.config``, written by
    :func:`portable_source`), resolved against the repository root."""
    return REPO_ROOT / card["training"]["config"].partition(" [")[0]


def git_commit() -> str | None:
    """The commit of the checkout the package runs from (None outside a git checkout)."""
    try:
        out = subprocess.run(["git", "-C", os.fspath(REPO_ROOT), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and len(commit) == 40 else None
