"""Distil a causal controller into the actor before RL: DAgger on the training env.

Why. PPO from the ``ff-pd`` warm start stays near that law: in the offsets and the saturating
seas, where ``mpc-predict`` plans the swash's end stops on its forecast, it closed a quarter of
the gap at best (README "Tried"). The teacher's command is a function of what the observation
holds: its rope-length filter runs on the drum's odometer and the encoder (both observed since
0.5), its MPC previews the AR forecast of the net heave that ``preview="predicted"`` puts in the
observation (the same predictor, on the same samples), and the rest of its state (swash, pressure,
rope speed) is measured. That function is piecewise affine (a constrained QP's solution), which
0.2's linear clone could not follow where the end stops bind. An actor with a linear skip and a
ReLU MLP with biases is piecewise affine too (symmetrised to stay odd,
:class:`~train.policies.SkipMlpExtractor`); a bias-free tanh MLP only approximates the kinks
(0.6.0: 5.6 times the weighted squared error, README "Distillation, chosen by measurement").

How. DAgger (Ross, Gordon and Bagnell, 2011): iteration 0 rolls out the teacher, with a little
noise on the applied command so that its feedback directions are visited (DART, Laskey et al.,
2017); iteration ``i >= 1`` rolls out the student, the teacher in charge with probability
``beta_i = beta0 * decay^(i - 1)`` at each step. Every visited observation is labelled with the
teacher's action (:class:`~baselines.observation_stepper.CausalStepper`, stepped from the
observations as the residual agents' base is, so it sees what the student sees); the student's
action mean is then fitted to all labels so far by weighted least squares. The weights level the
seas: each episode's samples count ``1 / max(rms(teacher action), floor) ** weight_exponent``, so
a slight sea's small commands are fitted as closely, relatively, as a rough sea's large ones
(unweighted, the slight sea scored 95.2 % on validation after 6 iterations, weighted 99.7 % after
10; README "Distillation, chosen by measurement").

The student is causal as its teacher is: both read the same observation, and the teacher must be
a causal controller (one of :data:`baselines.observation_stepper.RESIDUAL_BASES`), designed on the
nominal winch.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch as th


@dataclass(frozen=True)
class DistillConfig:
    """One distillation (all counts are env steps over every training env together).

    Attributes
    ----------
    teacher : str
        The causal controller imitated (one of ``RESIDUAL_BASES``: ``ff-pd``, ``lqg``, the MPCs).
    iterations : int
        DAgger iterations (each one rollout, then one fit on every label so far).
    env_steps : int
        Env steps rolled out per iteration.
    epochs : int
        Passes over the labels per fit.
    batch_size : int
        Labels per gradient step.
    learning_rate, final_learning_rate : float
        Adam's step size; the last two iterations use the final one.
    beta0, beta_decay : float
        Probability that the teacher acts at a step of iteration 1, and its factor per iteration.
    explore_std : float
        Std of the Gaussian noise on the teacher's applied action in iteration 0 (action units).
    weight_exponent, weight_floor : float
        Per-episode weight ``1 / max(rms, floor) ** weight_exponent`` (rms of the teacher's
        action over the episode's labels, action units); exponent 0: every label alike.
    """

    teacher: str = "mpc-predict"
    iterations: int = 10
    env_steps: int = 64_000
    epochs: int = 10
    batch_size: int = 1024
    learning_rate: float = 1e-3
    final_learning_rate: float = 2e-4
    beta0: float = 0.5
    beta_decay: float = 0.5
    explore_std: float = 0.02
    weight_exponent: float = 1.0
    weight_floor: float = 0.003


def check_distill(value: Any, who: str) -> dict[str, Any]:
    """``value`` (a config's ``distill`` mapping) checked, as a plain dict of every field;
    ValueError naming the bad key or value."""
    from baselines.observation_stepper import RESIDUAL_BASES
    from train.config import real_in, settings_with_defaults, whole_number

    out = settings_with_defaults(value, DistillConfig(), who)
    if out["teacher"] not in RESIDUAL_BASES:
        raise ValueError(f"{who}.teacher must be one of {list(RESIDUAL_BASES)}, got {out['teacher']!r}")
    for key, low in (("iterations", 1), ("env_steps", 1), ("epochs", 1), ("batch_size", 1)):
        out[key] = whole_number(f"{who}.{key}", out[key], low)
    for key, low, high, ends in (("learning_rate", 0, 1, "(]"), ("final_learning_rate", 0, 1, "(]"),
                                 ("beta0", 0, 1, "[]"), ("beta_decay", 0, 1, "[]"), ("explore_std", 0, 1, "[]"),
                                 ("weight_exponent", 0, 4, "[]"), ("weight_floor", 0, 1, "(]")):
        out[key] = real_in(f"{who}.{key}", out[key], low, high, ends)
    return out


def actor_mean(policy: Any, obs: th.Tensor) -> th.Tensor:
    """The deterministic action (the Gaussian's mean, before clipping) of an SB3
    ``ActorCriticPolicy`` for observations ``obs`` (n, obs size), shape (n,)."""
    features = policy.pi_features_extractor(obs.float())  # a Box observation needs no other preprocessing
    return policy.action_net(policy.mlp_extractor.forward_actor(features))[:, 0]


def actor_parameters(policy: Any) -> list[th.nn.Parameter]:
    """The trainable parameters of an SB3 ``ActorCriticPolicy``'s actor: its features extractor,
    the actor's MLP and the action head (the value net and ``log_std`` excluded)."""
    return [p for m in (policy.pi_features_extractor, policy.mlp_extractor.policy_net, policy.action_net)
            for p in m.parameters() if p.requires_grad]


def episode_weights(groups: np.ndarray, labels: np.ndarray, exponent: float, floor: float) -> np.ndarray:
    """Weight of each label: ``1 / max(rms, floor) ** exponent``, ``rms`` that of the labels of
    its episode (``groups``: one id per episode), normalised to mean 1."""
    _, index = np.unique(groups, return_inverse=True)
    rms = np.sqrt(np.bincount(index, labels.astype(np.float64) ** 2) / np.bincount(index))
    w = (1.0 / np.maximum(rms, floor) ** exponent)[index]
    return w / w.mean()


def distill(model: Any, env: Any, env_config: Any, spec: dict[str, Any], seed: int,
            on_iteration: Any = None) -> dict[str, Any]:
    """Fit ``model``'s actor to ``spec["teacher"]`` by DAgger on ``env`` (an SB3 VecEnv of
    ``env_config``'s layout, at the teacher's control period); returns what the card records.

    ``on_iteration(i, info)`` is called after each fit. Same seed, same result: the rollouts'
    draws come from ``np.random.default_rng(seed)``, the minibatches from torch's generator
    seeded with ``seed``.
    """
    import baselines
    from baselines.observation_stepper import CausalStepper

    policy = model.policy
    if not hasattr(policy, "action_net") or getattr(policy, "lstm_actor", None) is not None:
        raise ValueError(f"distill needs a feed-forward actor-critic policy (PPO, A2C, TRPO), not {type(policy).__name__}")
    c = DistillConfig(**spec)
    n = env.num_envs
    teacher = CausalStepper(baselines.make(c.teacher), env_config, n)
    params = actor_parameters(policy)
    opt = th.optim.Adam(params, lr=c.learning_rate)
    rng = np.random.default_rng(seed)
    gen = th.Generator().manual_seed(int(seed))
    obs = env.reset()
    teacher.reset()
    steps = max(c.env_steps // n, 1)
    episode = np.zeros(n, dtype=np.int64)
    xs, ys, gs = [], [], []
    history = []
    t_start = time.perf_counter()
    for it in range(c.iterations):
        beta = 1.0 if it == 0 else c.beta0 * c.beta_decay ** (it - 1)
        x = np.empty((steps, n, obs.shape[1]), dtype=np.float32)
        y = np.empty((steps, n), dtype=np.float32)
        g = np.empty((steps, n), dtype=np.int64)
        for k in range(steps):
            label = teacher.action(obs)
            if beta < 1.0:
                with th.no_grad():
                    own = np.clip(actor_mean(policy, th.as_tensor(obs)).numpy(), -1.0, 1.0)
                applied = np.where(rng.random(n) < beta, label, own)
            else:
                applied = np.clip(label + c.explore_std * rng.standard_normal(n), -1.0, 1.0)
            x[k], y[k], g[k] = obs, label, episode * n + np.arange(n)
            obs, _, dones, _ = env.step(applied[:, None].astype(np.float32))
            teacher.reset(dones)
            episode += dones
        xs.append(x.reshape(-1, obs.shape[1]))
        ys.append(y.reshape(-1))
        gs.append(g.reshape(-1))
        X = th.as_tensor(np.concatenate(xs))
        Y = th.as_tensor(np.concatenate(ys))
        W = th.as_tensor(episode_weights(np.concatenate(gs), Y.numpy(), c.weight_exponent, c.weight_floor),
                         dtype=th.float32)
        for group in opt.param_groups:
            group["lr"] = c.final_learning_rate if it >= c.iterations - 2 else c.learning_rate
        for _ in range(c.epochs):
            order = th.randperm(len(Y), generator=gen)
            for b in range(0, len(Y), c.batch_size):
                idx = order[b:b + c.batch_size]
                loss = (W[idx] * (actor_mean(policy, X[idx]) - Y[idx]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        with th.no_grad():
            err = actor_mean(policy, X) - Y
        info = {"iteration": it, "beta": beta, "labels": int(len(Y)),
                "weighted_mse": float((W * err ** 2).mean()), "wall_s": round(time.perf_counter() - t_start, 1)}
        history.append(info)
        if on_iteration is not None:
            on_iteration(it, info)
    return {**asdict(c), "env_steps_total": int(steps * n * c.iterations),
            "wall_s": round(time.perf_counter() - t_start, 1), "final_weighted_mse": history[-1]["weighted_mse"]}


__all__ = ["DistillConfig", "actor_mean", "actor_parameters", "check_distill", "distill", "episode_weights"]
