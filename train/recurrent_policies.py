"""A recurrent policy that can start as a linear law: sb3-contrib's ``RecurrentPPO`` policy with
the features beside the LSTM's output.

``MlpLstmPolicy``'s heads read only the LSTM's output, so no law of the observation can be
written into them, and a recurrent agent starts at random. :class:`SkipLstmPolicy`'s heads read
``[features, LSTM(features)]``: with :class:`~train.policies.SkipMlpExtractor` (``hidden=()``)
the features are the normalised observation itself, so :func:`train.warm_start.apply_warm_start`
writes the ``ff-pd`` law into the action head exactly as for PPO, the LSTM's part of the head
starts at zero, and training adds what memory brings. Needs sb3-contrib (a separate module so
that :mod:`train.policies`, which every agent zip names, does not).
"""

from __future__ import annotations

import torch as th
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy


class SkipLstmPolicy(RecurrentActorCriticPolicy):
    """``RecurrentActorCriticPolicy`` whose action and value heads read ``[features, LSTM output]``
    (same arguments; the critic needs an LSTM of its own or the shared one)."""

    def __init__(self, *args, **kwargs) -> None:
        if not kwargs.get("enable_critic_lstm", True) and not kwargs.get("shared_lstm", False):
            raise ValueError("SkipLstmPolicy needs enable_critic_lstm=True or shared_lstm=True (its value head reads "
                             "[features, LSTM output] too)")
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.lstm_output_dim += self.features_dim  # the heads' input: features, then the LSTM's output
        super()._build_mlp_extractor()

    @staticmethod
    def _process_sequence(features: th.Tensor, lstm_states: tuple[th.Tensor, th.Tensor], episode_starts: th.Tensor,
                          lstm: th.nn.LSTM) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        # The LSTM's output comes back in the batch order of ``features``.
        out, states = RecurrentActorCriticPolicy._process_sequence(features, lstm_states, episode_starts, lstm)
        return th.cat([features, out], dim=1), states


__all__ = ["SkipLstmPolicy"]
