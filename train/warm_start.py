"""Warm start: the actor's linear head begins as the ``ff-pd`` law, then training changes it freely;
:class:`CriticWarmup` keeps the actor still while the critic first learns its returns.

``ff-pd`` (:mod:`baselines.ff_pd`) is linear in AHC-v0's observation::

    u = -(v + T a) / v_full - Kp e - Kd (v + v_full r)

with ``v``, ``a`` the MRU's heave rate and acceleration (observations 5, 6), ``e`` the payload
error (9) and ``r`` the rope speed in full-swash units (3); the action is ``u / command_scale``.
The policies of :mod:`train.policies` compute their action mean as ``W x + V MLP(x)`` (``x`` the
normalised observation), so ``W`` can hold that law exactly and ``V`` starts at zero: the first
policy is the industry's controller, designed on the nominal winch (never the scenario's), and
every weight is then trained. What the agent learns is the improvement on that law; the card
records the warm start. PPO's head is the action mean; SAC's is the mean before its tanh squash
(``tanh(W x) ~ W x`` for the small actions of compensation).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.core import N_MEASUREMENTS, OBS_NAMES
from ahc_env.plant import WinchParams
from baselines.ff_pd import FFPDConfig, ff_pd_gains
from train.policies import actor_head, normalizing_extractors

#: The warm starts ahc-train knows (the ``ahc-train`` section's ``warm_start``).
WARM_STARTS = ("ff-pd", "zero")
#: SAC's log standard deviation at a warm start (before the squash): 0.05 of full action, as
#: PPO's ``log_std_init=-3``; SB3's default head starts near 1, which would bury the law in noise.
SAC_LOG_STD_INIT = -3.0


def ff_pd_observation_weights(config: AHCConfig, nominal: WinchParams | None = None) -> np.ndarray:
    """``w`` with ``action = w . obs`` equal to ``ff-pd``'s command over ``command_scale`` (before
    clipping), for the observation layout of ``config`` (the newest frame; nothing on older frames
    or the preview). Its payload error is the odometer's (``payload_error_odometer``): the same
    law, without the encoder's noise, which the causal controllers also keep out through the
    odometer (the compiled ``ff-pd`` reads the encoder)."""
    tw, v_full, kp, kd = ff_pd_gains(FFPDConfig(control_dt=config.control_dt), nominal or WinchParams())
    newest = (config.obs_history - 1) * N_MEASUREMENTS
    w = np.zeros(config.obs_history * N_MEASUREMENTS + config.preview_steps)
    index = {name: newest + j for j, name in enumerate(OBS_NAMES)}
    w[index["net_heave_velocity"]] = -(1.0 / v_full + kd)
    w[index["net_heave_acceleration"]] = -tw / v_full
    w[index["payload_error_odometer"]] = -kp
    w[index["rope_speed"]] = -kd * v_full
    return w / config.command_scale


def apply_warm_start(model: Any, kind: str, config: AHCConfig) -> None:
    """Set ``model``'s linear action head to the ``kind`` law (:data:`WARM_STARTS`: ``ff-pd``, or
    ``zero`` for no action at all) on the normalised inputs its policy computes, the nonlinear
    part's weights to zero.

    ValueError unless the policy has a :class:`~train.policies.SkipMlpExtractor` (whose first
    features are the normalised observation) and an actor head without hidden layers
    (``net_arch`` ``pi=[]``).
    """
    if kind not in WARM_STARTS:
        raise ValueError(f"warm_start must be one of {list(WARM_STARTS)}, got {kind!r}")
    extractors = normalizing_extractors(model.policy)
    head = actor_head(model)
    if not extractors:
        raise ValueError("warm start needs the SkipMlpExtractor features extractor (policy_kwargs)")
    n = int(extractors[0].obs_mean.shape[0])
    if head.in_features < n or head.out_features != 1:
        raise ValueError(f"warm start needs the actor's head to read the normalised observation directly "
                         f"(net_arch pi=[]); its input has {head.in_features} features for {n} observations")
    w = ff_pd_observation_weights(config) if kind == "ff-pd" else np.zeros(n)
    if w.size != n:
        raise ValueError(f"warm start: the policy takes {n} observations, the env gives {w.size}")
    if bool(th.any(extractors[0].obs_mean != 0)) or extractors[0].is_identity():
        raise ValueError("warm start needs the fixed physical scaling in the policy (ahc-train section "
                         "obs_scaling: physical): the law is written on obs / scale")
    scale = extractors[0].obs_scale.cpu().numpy()
    with th.no_grad():
        head.weight.zero_()
        head.weight[0, :n] = th.as_tensor(w * scale, dtype=head.weight.dtype)
        if head.bias.requires_grad:  # an odd policy's head has its bias fixed at zero already
            head.bias.zero_()
        log_std = getattr(getattr(model.policy, "actor", None), "log_std", None)
        if isinstance(log_std, th.nn.Linear):  # SAC: a state-dependent spread, started small and even
            log_std.weight.zero_()
            log_std.bias.fill_(SAC_LOG_STD_INIT)


def actor_parameters(model: Any) -> list[th.nn.Parameter]:
    """The parameters that shape the actor's action (PPO: its extractor, head and log std, and a
    recurrent policy's actor LSTM; SAC: the actor network), not the critic's."""
    policy = model.policy
    if hasattr(policy, "actor"):
        return list(policy.actor.parameters())
    modules = [getattr(policy, "pi_features_extractor", None), getattr(policy, "lstm_actor", None),
               getattr(policy, "action_net", None)]
    params = [p for m in modules if m is not None for p in m.parameters()]
    if getattr(policy, "log_std", None) is not None:
        params.append(policy.log_std)
    if getattr(policy, "share_features_extractor", False):
        raise ValueError("critic_warmup needs share_features_extractor=False (a shared extractor is the critic's too)")
    return params


class CriticWarmup(BaseCallback):
    """Freeze the actor until ``steps`` env steps have been taken (SB3 then skips its parameters:
    they get no gradient), so only the critic learns at first."""

    def __init__(self, steps: int) -> None:
        super().__init__(0)
        self.steps = int(steps)
        self.frozen: list[th.nn.Parameter] = []

    def _on_training_start(self) -> None:
        if self.num_timesteps < self.steps:  # what is fixed anyway (an odd head's bias) stays fixed
            self.frozen = [p for p in actor_parameters(self.model) if p.requires_grad]
            for p in self.frozen:
                p.requires_grad_(False)

    def _on_step(self) -> bool:
        if self.frozen and self.num_timesteps >= self.steps:
            self._thaw()
        return True

    def _on_training_end(self) -> None:  # a run shorter than the warm-up leaves nothing frozen
        self._thaw()

    def _thaw(self) -> None:
        for p in self.frozen:
            p.requires_grad_(True)
        self.frozen = []


__all__ = ["WARM_STARTS", "CriticWarmup", "actor_parameters", "apply_warm_start", "ff_pd_observation_weights"]
