"""Stable-Baselines3 adapter: the native batched AHC-v0 as an SB3 ``VecEnv``.

``make_sb3_vec_env(n_envs, seed=0, **env_kwargs)`` gives SB3 algorithms N winches stepped in one
compiled call. SB3's own ``make_vec_env("AHC-v0", n_envs)`` works too (a ``DummyVecEnv`` of
single envs) and gives the same trajectories, only slower. SB3 resets a finished sub-env
inside the same ``step`` and puts its last observation in ``infos[i]["terminal_observation"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from ahc_env.envs.ahc_env import check_action
from ahc_env.envs.vector import AHCVectorEnv


class AHCSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over an :class:`AHCVectorEnv` (arguments as ``AHC-v0``)."""

    def __init__(self, num_envs: int = 1, **env_kwargs: Any) -> None:
        self.venv = AHCVectorEnv(num_envs=num_envs, **env_kwargs)
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions = np.zeros(num_envs)
        self._episode_return = np.zeros(num_envs)
        self._episode_length = np.zeros(num_envs, dtype=np.int64)

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._episode_return[:] = 0.0
        self._episode_length[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = check_action(actions, ((self.num_envs, 1), (self.num_envs,)))

    def step_wait(self):
        core = self.venv.core
        core.step(self._actions)
        obs = core.obs.copy()
        rewards = core.reward.astype(np.float32)
        terminated, truncated = core.terminated.copy(), core.truncated.copy()
        done = terminated | truncated
        self._episode_return += rewards
        self._episode_length += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i] = {
                "terminal_observation": obs[i].copy(),
                "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                "episode": {"r": float(self._episode_return[i]), "l": int(self._episode_length[i])},
            }
            self.venv.reset_sub_env(i)
            obs[i] = core.obs[i]
            self._episode_return[i] = 0.0
            self._episode_length[i] = 0
        return obs, rewards, done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"AHCSB3VecEnv sub-envs share one configuration; cannot set {attr_name!r}")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_sb3_vec_env(n_envs: int = 1, seed: int | None = None, **env_kwargs: Any) -> AHCSB3VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` AHC-v0 winches; sub-env ``i`` is seeded ``seed + i``."""
    venv = AHCSB3VecEnv(n_envs, **env_kwargs)
    if seed is not None:
        venv.seed(seed)
    return venv
