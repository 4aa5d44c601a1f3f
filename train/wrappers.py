"""Reward shaping used in training (the env and its leaderboard metric are untouched).

AHC-v0 rewards ``r = -(e / sigma)^2 - p a^2``: at 99 % heave compensation a step earns about
``-1e-4``, so the squared error leaves almost no signal to tell a 98 % policy from a 99.5 % one.
:class:`AbsErrorReward` gives ``-sqrt(-r)`` instead, ``-|e| / sigma`` when the command penalty
``p`` is 0: the same optimum, ranked the same way, with a gradient that does not vanish near it.

Both a gymnasium wrapper (for ``rl_zoo3``'s ``env_wrapper``) and a ``VecEnvWrapper`` (for the
native batched SB3 env ``ahc-train`` collects with) are given; they compute the same thing.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper


def abs_error_reward(reward):
    """``-sqrt(-r)``: the rms-like reward (``-|e|/sigma`` with no command penalty)."""
    return -np.sqrt(np.maximum(-np.asarray(reward, dtype=np.float64), 0.0))


class AbsErrorReward(gym.RewardWrapper):
    """Single-env version (``env_wrapper: train.wrappers.AbsErrorReward`` in a zoo YAML)."""

    def reward(self, reward):
        return float(abs_error_reward(reward))


class VecAbsErrorReward(VecEnvWrapper):
    """The same transform on an SB3 ``VecEnv``."""

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, abs_error_reward(rewards).astype(np.float32), dones, infos


#: Gym wrapper name (as a zoo YAML writes it) -> the VecEnv wrapper ``ahc-train`` applies.
VEC_EQUIVALENTS = {
    "train.wrappers.AbsErrorReward": VecAbsErrorReward,
}


class ResidualVecEnv(VecEnvWrapper):
    """Training side of :class:`baselines.observation_stepper.ResidualPolicy`: the env applies
    ``clip(base + scale * action, -1, 1)``, ``base`` the causal controller stepped from each
    sub-env's last observation, so the agent learns only the correction. Each sub-env's
    controller restarts with its episode (the observation after a done is the new episode's)."""

    def __init__(self, venv, base: str, scale: float, config, mru: str | None = None) -> None:
        # Imported here: rl_zoo3 imports this module for AbsErrorReward alone.
        import baselines
        from ahc_env.sensors.mru import MRU_PRESETS
        from baselines.observation_stepper import CausalStepper, check_residual, episode_sensors

        super().__init__(venv)
        spec = check_residual({"base": base, "scale": scale, "mru": mru}, "ResidualVecEnv")
        self.base, self.scale = spec["base"], spec["scale"]
        if mru is not None and any(unit != MRU_PRESETS[mru] for unit in episode_sensors(config)):
            raise ValueError(f"residual mru {mru!r}: the correction is for that motion sensor alone, so every "
                             f"training episode must have it (env_kwargs mru, or randomize mru: [{mru}])")
        self.stepper = CausalStepper(baselines.make(self.base), config, venv.num_envs)
        self._last_obs = None

    def reset(self):
        obs = self.venv.reset()
        self.stepper.reset()
        self._last_obs = obs
        return obs

    def step_async(self, actions):
        base = self.stepper.action(self._last_obs)
        applied = np.clip(base + self.scale * np.asarray(actions, dtype=np.float64).reshape(base.shape), -1.0, 1.0)
        self.venv.step_async(applied.astype(np.float32)[:, None])

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.stepper.reset(dones)
        self._last_obs = obs
        return obs, rewards, dones, infos
