"""Native batched AHC-v0: ``gym.make_vec("AHC-v0", num_envs=N, vectorization_mode="vector_entry_point")``.

All N winches advance in one compiled call. Sub-env ``i`` reset with seed ``s + i`` follows the
same trajectory as a single ``AHC-v0`` reset with seed ``s + i`` (same core, same arithmetic).
Autoreset follows gymnasium's ``NEXT_STEP`` mode: the step after an episode ends resets that
sub-env (its action is ignored, reward 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ahc_env.envs.ahc_env import check_action, episode_seed
from ahc_env.envs.config import MEMORY_CAP_BYTES, AHCConfig, estimated_bytes
from ahc_env.envs.core import AHCCore


def check_vector_memory(num_envs: int, config: AHCConfig) -> None:
    """``ValueError`` before any allocation when ``num_envs`` episodes of ``config`` together
    need more than :data:`ahc_env.envs.config.MEMORY_CAP_BYTES` (each env alone may fit the cap,
    which the config checks, while the batch does not)."""
    c = config
    need = num_envs * estimated_bytes(c.episode_s, c.control_dt, c.sim_dt, c.preview_steps, c.record_s)
    if need > MEMORY_CAP_BYTES:
        raise ValueError(f"num_envs={num_envs} environments of episode_s={c.episode_s:g}, control_dt={c.control_dt:g}, "
                         f"sim_dt={c.sim_dt:g}, preview_steps={c.preview_steps} and record_s={c.record_s:g} need "
                         f"about {need / 2**30:.3g} GiB together, over the cap of {MEMORY_CAP_BYTES / 2**30:g} GiB "
                         "(ahc_env.envs.config.MEMORY_CAP_BYTES); use fewer envs or shorter episodes, preview "
                         "or record")


class AHCVectorEnv(VectorEnv):
    """``num_envs`` AHC-v0 environments stepped together (arguments as :class:`AHCEnv`)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("render_mode must be None for the vector env; render a single AHC-v0")
        self.num_envs = int(num_envs)
        self.config = AHCConfig.from_kwargs(**kwargs)
        check_vector_memory(self.num_envs, self.config)
        self._core = AHCCore(self.config, self.num_envs)
        bound = self._core.bounds
        self.single_observation_space = spaces.Box(-bound, bound, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._needs_reset = np.ones(self.num_envs, dtype=bool)
        self._action_shapes = ((self.num_envs, 1), (self.num_envs,))

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
        for i, s in enumerate(seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(s)[0]
            self._core.reset_one(i, episode_seed(self._rngs[i]))
        self._needs_reset[:] = False
        return self._core.obs.copy(), self._infos()

    def step(self, actions: Any):
        core = self._core
        a = check_action(actions, self._action_shapes)
        resetting = self._needs_reset
        for i in np.flatnonzero(resetting):
            self.reset_sub_env(i)
        core.step(a, ~resetting)
        reward = np.where(resetting, 0.0, core.reward)
        terminated = core.terminated & ~resetting
        truncated = core.truncated & ~resetting
        self._needs_reset = terminated | truncated
        return core.obs.copy(), reward, terminated, truncated, self._infos()

    @property
    def core(self) -> AHCCore:
        """The batched simulation that holds every sub-env (the object itself, not a copy)."""
        return self._core

    def reset_sub_env(self, i: int) -> None:
        """Start sub-env ``i`` at rest on a new episode drawn from its own generator."""
        self._core.reset_one(i, episode_seed(self._rngs[i]))

    def _infos(self) -> dict[str, np.ndarray]:
        return self._core.info_arrays()

    @property
    def plant_states(self) -> np.ndarray:
        """Copy of the true winch states, shape ``(num_envs, 4)``."""
        return self._core.x.copy()
