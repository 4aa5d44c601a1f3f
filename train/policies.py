"""A features extractor with a linear skip, ``[x, MLP(x)]``, behind a fixed observation normaliser.

With an empty ``net_arch`` for the actor, the action mean is then ``W x + V MLP(x)``: a learned
linear map of the normalised observation ``x`` plus a learned nonlinear correction. Heave
compensation is close to linear in the measurements (swash ~ rope speed ~ minus the crane-tip
velocity, led by the swash lag), and an MLP alone learns a linear map only approximately; the
skip lets the linear part be exact. Nothing physical is built in: all weights are learned.

The normaliser makes a saved zip self-contained: ``x = clip((obs - mean) / scale, -clip, clip)``
with ``mean``, ``scale`` and ``clip`` fixed buffers (saved in ``policy.pth``, never trained),
computed in float64 and rounded to float32 exactly as :class:`ahc_env.agent_card.ObsNormalizer`
does, so ``PPO.load(zip)`` fed raw ``AHC-v0`` observations acts bit for bit as the agent card's
normaliser would. They are the identity while training (``VecNormalize`` normalises then) and
hold the ``VecNormalize`` statistics in a saved agent (:func:`baked_normalization`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

#: Buffer names of the normaliser (``policy.pth`` keys end with them).
NORM_BUFFERS = ("obs_mean", "obs_scale", "obs_clip")
#: The MLP's activations by name.
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


class SkipMlpExtractor(BaseFeaturesExtractor):
    """``features = [x, MLP(x)]``, ``x`` the normalised observation, ``MLP`` of ``hidden`` units
    per layer (tanh).

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
        A flat Box (its length sizes the normaliser's buffers).
    hidden : tuple of int
        Widths of the MLP's layers.
    bias : bool
        Whether the MLP's layers have biases. Without (``bias=False``) the features are an odd
        function of the normalised observation (tanh is odd): with an actor head whose bias is
        fixed at zero (ahc-train's ``odd_policy``) the action is then odd too, ``a(-x) = -a(x)``,
        as the linearised winch is symmetric. Such a policy cannot learn a constant command
        offset, which no reward gradient would correct in big seas and which a slight sea
        cannot afford (a 3 mm payload offset is 10 % of its heave).
    activation : str
        ``"tanh"`` or ``"relu"``. A ReLU MLP with biases is piecewise affine, the form of a
        constrained linear MPC's law (its kinks where a constraint becomes active, away from the
        origin), which a bias-free tanh MLP can only approximate.
    symmetric : bool
        Features ``(MLP(x) - MLP(-x)) / 2``: odd in ``x`` whatever the activation and the biases,
        so an actor on them is odd as ``bias=False`` makes a tanh actor (at twice the MLP's cost).
    """

    def __init__(self, observation_space: gym.spaces.Box, hidden: tuple[int, ...] = (64, 64),
                 bias: bool = True, activation: str = "tanh", symmetric: bool = False) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {list(ACTIVATIONS)}, got {activation!r}")
        n_in = int(np.prod(observation_space.shape))
        super().__init__(observation_space, n_in + (hidden[-1] if hidden else 0))
        self.register_buffer("obs_mean", th.zeros(n_in, dtype=th.float64))
        self.register_buffer("obs_scale", th.ones(n_in, dtype=th.float64))
        self.register_buffer("obs_clip", th.tensor(np.inf, dtype=th.float64))
        layers: list[nn.Module] = []
        last = n_in
        for width in hidden:
            layers += [nn.Linear(last, width, bias=bias), ACTIVATIONS[activation]()]
            last = width
        self.mlp = nn.Sequential(*layers)
        self.symmetric = bool(symmetric)

    def is_odd(self) -> bool:
        """Whether the features are an odd function of the normalised observation."""
        if self.symmetric or not len(self.mlp):
            return True
        return all(layer.bias is None if isinstance(layer, nn.Linear) else isinstance(layer, nn.Tanh)
                   for layer in self.mlp)

    def normalize(self, observations: th.Tensor) -> th.Tensor:
        """``clip((obs - mean) / scale)`` in float64, returned as float32 (the identity by default)."""
        flat = observations.flatten(1)
        x = (flat.double() - self.obs_mean) / self.obs_scale
        return th.clamp(x, min=-self.obs_clip, max=self.obs_clip).to(th.float32)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        x = self.normalize(observations)
        if not len(self.mlp):  # hidden=(): the normalised observation alone (an empty MLP is the identity)
            return x
        if self.symmetric:
            return th.cat([x, 0.5 * (self.mlp(x) - self.mlp(-x))], dim=1)
        return th.cat([x, self.mlp(x)], dim=1)

    def set_normalization(self, mean: Any, scale: Any, clip: float) -> None:
        """Set the fixed normaliser (``mean``/``scale`` of the observation's length)."""
        for name, value in (("obs_mean", mean), ("obs_scale", scale)):
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != tuple(self.obs_mean.shape):
                raise ValueError(f"{name} must have shape {tuple(self.obs_mean.shape)}, got {arr.shape}")
            getattr(self, name).copy_(th.from_numpy(arr))
        self.obs_clip.fill_(float(clip))

    def is_identity(self) -> bool:
        return bool(th.all(self.obs_mean == 0) and th.all(self.obs_scale == 1) and th.isinf(self.obs_clip))

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                              error_msgs) -> None:
        # A zip saved before the normaliser existed has no buffers: it loads as the identity
        # (its card still holds the statistics, which the loader then applies).
        for name in NORM_BUFFERS:
            state_dict.setdefault(prefix + name, getattr(self, name).clone())
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                                      error_msgs)


def boosted(action: Any, above: float, boost: float) -> Any:
    """``a + boost * (a - clip(a, -above, above))``: the action as it is up to ``|a| = above``, its
    slope ``1 + boost`` beyond (odd, continuous, monotone); numpy arrays or torch tensors.

    Why (README "Trained agents"): a student fitted to a constrained MPC's labels gives its
    largest commands, the stop-to-stop reversals of the swash plate in saturating seas, at about
    0.6 of the label's size, and the closed loop pays for it. A slope beyond ``above``, chosen by
    the outcome on training draws (:mod:`train.action_boost`), gives them back their size.
    """
    if isinstance(action, th.Tensor):
        return action + boost * (action - th.clamp(action, -above, above))
    a = np.asarray(action, dtype=np.float64)
    return a + boost * (a - np.clip(a, -above, above))


class BoostedActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` whose Gaussian mean goes through :func:`boosted` (the same
    arguments, plus ``boost_above`` and ``boost``, which the zip's ``policy_kwargs`` then hold).
    With ``boost`` 0 it is ``ActorCriticPolicy`` itself; the value function is untouched."""

    def __init__(self, *args: Any, boost_above: float = 0.1, boost: float = 0.0, **kwargs: Any) -> None:
        if not (np.isfinite(boost_above) and boost_above > 0 and np.isfinite(boost) and boost >= 0):
            raise ValueError(f"boost_above must be > 0 and boost >= 0 (finite), got {boost_above!r} and {boost!r}")
        self.boost_above, self.boost = float(boost_above), float(boost)
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError(f"BoostedActorCriticPolicy needs a Box action space without gSDE "
                             f"(a Gaussian mean), got {type(self.action_dist).__name__}")

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Any:
        mean = boosted(self.action_net(latent_pi), self.boost_above, self.boost)
        return self.action_dist.proba_distribution(mean, self.log_std)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "boost_above": self.boost_above, "boost": self.boost}


def with_action_boost(model: Any, above: float, boost: float) -> Any:
    """``model`` (an SB3 on-policy model with an ``ActorCriticPolicy``) with its policy replaced,
    in place, by a :class:`BoostedActorCriticPolicy` holding the same weights; returned."""
    old = model.policy
    if type(old) not in (ActorCriticPolicy, BoostedActorCriticPolicy):  # a subclass may change what the boost wraps
        raise ValueError(f"an action boost needs a model with SB3's ActorCriticPolicy, got {type(old).__name__}")
    kwargs = {k: v for k, v in model.policy_kwargs.items() if k not in ("boost_above", "boost")}
    # Built as SB3's _setup_model builds a policy (policy_kwargs hold share_features_extractor,
    # which _get_constructor_parameters omits), then given the same weights.
    new = BoostedActorCriticPolicy(model.observation_space, model.action_space, model.lr_schedule,
                                   use_sde=model.use_sde, **kwargs, boost_above=above, boost=boost)
    new.load_state_dict(old.state_dict())
    new.action_net.bias.requires_grad_(old.action_net.bias.requires_grad)
    model.policy = new.to(old.device)
    model.policy_class = BoostedActorCriticPolicy
    model.policy_kwargs = {**model.policy_kwargs, "boost_above": float(above), "boost": float(boost)}
    return model


def actor_head(model: Any) -> nn.Linear:
    """The linear layer that gives an SB3 model's action mean: PPO's ``action_net``, SAC's
    ``actor.mu`` (before the tanh squash)."""
    policy = model.policy
    if hasattr(policy, "action_net"):
        return policy.action_net
    actor = getattr(policy, "actor", None)
    if actor is not None and hasattr(actor, "mu"):
        return actor.mu
    raise ValueError(f"{type(policy).__name__} has no linear action head (PPO or SAC policies have one)")


def make_odd(model: Any) -> None:
    """Fix the actor head's bias at zero (not trained) so that, over odd extractors, the action
    mean is odd in the observation (:meth:`SkipMlpExtractor.is_odd`); ValueError if an
    extractor is not odd."""
    extractors = normalizing_extractors(model.policy)
    if not extractors:
        raise ValueError("odd_policy needs the SkipMlpExtractor features extractor (policy_kwargs)")
    if not all(ex.is_odd() for ex in extractors):
        raise ValueError("odd_policy needs odd extractors: features_extractor_kwargs=dict(..., bias=False) "
                         "with tanh, or symmetric=True")
    head = actor_head(model)
    with th.no_grad():
        head.bias.zero_()
    head.bias.requires_grad_(False)


def normalizing_extractors(policy: nn.Module) -> list[SkipMlpExtractor]:
    """Every :class:`SkipMlpExtractor` of an SB3 policy (actor, critic, their targets)."""
    return [m for m in policy.modules() if isinstance(m, SkipMlpExtractor)]


def set_policy_normalization(policy: nn.Module, normalizer: Any | None) -> None:
    """Put ``normalizer`` (an :class:`~ahc_env.agent_card.ObsNormalizer`, or None for the
    identity) into every extractor of ``policy``; ValueError if the policy has none to hold it."""
    extractors = normalizing_extractors(policy)
    if not extractors:
        raise ValueError(f"{type(policy).__name__} has no SkipMlpExtractor to hold the observation normaliser")
    n = int(extractors[0].obs_mean.shape[0])
    for ex in extractors:
        if normalizer is None:
            ex.set_normalization(np.zeros(n), np.ones(n), np.inf)
        else:
            ex.set_normalization(normalizer.mean, normalizer.scale, normalizer.clip)


@contextmanager
def baked_normalization(model: Any, normalizer: Any | None) -> Iterator[bool]:
    """Within the block, ``model``'s policy normalises raw observations with ``normalizer``
    (then back to the identity, as training with ``VecNormalize`` needs). Yields whether the
    policy holds it (False: no :class:`SkipMlpExtractor`, nothing changed)."""
    if normalizer is None or not normalizing_extractors(model.policy):
        yield False
        return
    set_policy_normalization(model.policy, normalizer)
    try:
        yield True
    finally:
        set_policy_normalization(model.policy, None)


__all__ = ["NORM_BUFFERS", "BoostedActorCriticPolicy", "SkipMlpExtractor", "actor_head", "baked_normalization",
           "boosted", "make_odd", "normalizing_extractors", "set_policy_normalization", "with_action_boost"]
