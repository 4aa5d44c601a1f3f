"""ahc-gym: active heave compensation as a gymnasium environment.

``import ahc_env`` registers ``AHC-v0`` (``gym.make("AHC-v0", **kwargs)``; a native batched
version through ``gym.make_vec("AHC-v0", num_envs=N, vectorization_mode="vector_entry_point")``).
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.18.0"

if "AHC-v0" not in registry:
    register(
        id="AHC-v0",
        entry_point="ahc_env.envs.ahc_env:AHCEnv",
        vector_entry_point="ahc_env.envs.vector:AHCVectorEnv",
    )
