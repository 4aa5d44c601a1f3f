"""Training side of ahc-gym: ``ahc-train`` (PPO, SAC...), the agent format, the shipped agents.

- :mod:`train.agent`: the agent file format (SB3 zip + JSON card), :func:`load_agent`,
  :func:`shipped_agents`, :func:`check_spaces`.
- :mod:`train.config`: zoo-format hyperparameter files (``train/hyperparams/*.yml``).
- :mod:`train.train`: the training loop, validation callback, checkpoints.
- :mod:`train.wrappers`: the reward shaping used in training.
"""

from train.agent import Agent, check_spaces, load_agent, shipped_agents

__all__ = ["Agent", "check_spaces", "load_agent", "shipped_agents"]
