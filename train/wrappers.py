"""Training wrappers: reward shaping, and the residual agents' base controller (the env and its
leaderboard metric are untouched).

AHC-v0 rewards ``r = -(e / sigma)^2 - p a^2``: at 99 % heave compensation a step earns about
``-1e-4``, so the squared error leaves almost no signal to tell a 98 % policy from a 99.5 % one.
:class:`AbsErrorReward` gives ``-sqrt(-r)`` instead, ``-|e| / sigma`` when the command penalty
``p`` is 0: the same optimum, ranked the same way, with a gradient that does not vanish near it.

Each comes as a gymnasium wrapper (for ``rl_zoo3``'s ``env_wrapper``, RLlib, a hand loop) and a
``VecEnvWrapper`` (for the native batched SB3 env ``ahc-train`` collects with); the two compute
the same thing.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from baselines.observation_stepper import residual_action, residual_stepper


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


class ResidualAction(gym.Wrapper):
    """Training side of :class:`baselines.observation_stepper.ResidualPolicy` for one env (for
    rl_zoo3's ``env_wrapper`` with ``env_wrapper_kwargs``, RLlib, a hand loop): ``step(action)``
    applies ``clip(base + scale * action, -1, 1)``, ``base`` the causal controller stepped from the
    last observation, restarted at every ``reset``."""

    def __init__(self, env, base: str = "mpc-predict", scale: float = 0.1, mru: str | None = None) -> None:
        super().__init__(env)
        self.scale = float(scale)
        self.stepper = residual_stepper({"base": base, "scale": scale, "mru": mru}, env.unwrapped.config, 1,
                                        "ResidualAction")
        self._last_obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.stepper.reset()
        self._last_obs = obs
        return obs, info

    def step(self, action):
        applied = residual_action(self.stepper.action(self._last_obs[None]), action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(applied.astype(np.float32))
        self._last_obs = obs
        return obs, reward, terminated, truncated, info


class ResidualVecEnv(VecEnvWrapper):
    """:class:`ResidualAction` on an SB3 ``VecEnv`` (what ``ahc-train`` collects with for a config's
    ``residual``). Each sub-env's controller restarts with its episode (the observation after a
    done is the new episode's)."""

    def __init__(self, venv, base: str, scale: float, config, mru: str | None = None) -> None:
        super().__init__(venv)
        self.scale = float(scale)
        self.stepper = residual_stepper({"base": base, "scale": scale, "mru": mru}, config, venv.num_envs,
                                        "ResidualVecEnv")
        self._last_obs = None

    def reset(self):
        obs = self.venv.reset()
        self.stepper.reset()
        self._last_obs = obs
        return obs

    def step_async(self, actions):
        applied = residual_action(self.stepper.action(self._last_obs), actions, self.scale)
        self.venv.step_async(applied.astype(np.float32)[:, None])

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.stepper.reset(dones)
        self._last_obs = obs
        return obs, rewards, dones, infos
