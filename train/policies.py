"""A features extractor with a linear skip: ``[obs, MLP(obs)]``.

With an empty ``net_arch`` for the actor, the action mean is then ``W obs + V MLP(obs)``: a
learned linear map of the (normalised) observation plus a learned nonlinear correction. Heave
compensation is close to linear in the measurements (swash ~ rope speed ~ minus the crane-tip
velocity, led by the swash lag), and an MLP alone learns a linear map only approximately; the
skip lets the linear part be exact. Nothing physical is built in: all weights are learned.
"""

from __future__ import annotations

import gymnasium as gym
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class SkipMlpExtractor(BaseFeaturesExtractor):
    """``features = [obs, MLP(obs)]`` with ``MLP`` of ``hidden`` units per layer (tanh)."""

    def __init__(self, observation_space: gym.spaces.Box, hidden: tuple[int, ...] = (64, 64)) -> None:
        n_in = int(observation_space.shape[0])
        super().__init__(observation_space, n_in + (hidden[-1] if hidden else 0))
        layers: list[nn.Module] = []
        last = n_in
        for width in hidden:
            layers += [nn.Linear(last, width), nn.Tanh()]
            last = width
        self.mlp = nn.Sequential(*layers)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        flat = observations.flatten(1)
        return th.cat([flat, self.mlp(flat)], dim=1)
