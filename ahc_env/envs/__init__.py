"""The AHC-v0 environment: configuration, episode signals, the batched core, single and vector envs."""

from ahc_env.envs.ahc_env import AHCEnv
from ahc_env.envs.config import AHCConfig

__all__ = ["AHCConfig", "AHCEnv"]
