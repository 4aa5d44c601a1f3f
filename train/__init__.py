"""Training side of ahc-gym: ``ahc-train`` (PPO, SAC...), the agent format, the shipped agents.

The agent file format (SB3 zip + JSON card), :func:`load_agent`, :func:`shipped_agents` and
:func:`check_spaces` live in :mod:`ahc_env.agent_card` (neutral ground for training and
evaluation) and are re-exported here.
- :mod:`train.config`: zoo-format hyperparameter files (``train/hyperparams/*.yml``).
- :mod:`train.train`: the training loop, validation callback, checkpoints.
- :mod:`train.wrappers`: the reward shaping used in training.
"""

from ahc_env.agent_card import Agent, check_spaces, load_agent, shipped_agents

__all__ = ["Agent", "check_spaces", "load_agent", "shipped_agents"]
