"""The anchored actor-critic policy: an SB3 ``MlpPolicy`` whose mean action is exactly zero when
the chosen observation entries are zero.

A residual policy (``control="residual"``) adds its action to the FLC's outputs.  An ordinary
MLP has no reason to output exactly zero on the reference, so the FLC plus the residual hover
off the point: their equilibrium is where the FLC's correction cancels the residual's bias.  The
anchored policy's mean action is

    mu(o) = W (h(o) - h(o*)),

where ``h`` is the actor's hidden layers, ``W`` its output layer (without a bias) and ``o*`` is
``o`` with the entries ``anchored_entries`` set to the (normalised) value of zero.  With the
tracking errors as those entries, the residual vanishes wherever the vehicle is on its
reference, whatever the rest of the observation (attitude, applied thrust, reference velocity),
and the FLC's own equilibrium is kept; off the reference the policy acts as freely as an MLP.
The critic is the plain MLP.

``policy_kwargs: {anchored_entries: [0, 1, ...]}`` in ``train/hyperparams/ppo.yml`` selects it.
With VecNormalize the policy sees normalised observations: :func:`sync_anchor` sets the anchor
to the normalisation of zero from the running statistics (the training callback does it at the
start of every rollout, :func:`train.models.save_model` before saving).  ``PPO.load`` restores
the class, its ``anchored_entries`` and its anchor (a buffer of the state dict).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor


class AnchoredMlpExtractor(MlpExtractor):
    """An ``MlpExtractor`` whose actor latent is ``h(o) - h(o*)`` (see the module docstring)."""

    def __init__(self, feature_dim: int, net_arch, activation_fn, device, anchored_entries: Sequence[int]) -> None:
        super().__init__(feature_dim, net_arch=net_arch, activation_fn=activation_fn, device=device)
        self.register_buffer("anchor_index", torch.as_tensor(list(anchored_entries), dtype=torch.long, device=device))
        self.register_buffer("anchor_value", torch.zeros(len(anchored_entries), dtype=torch.float32, device=device))

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        anchor = features.clone()
        anchor[..., self.anchor_index] = self.anchor_value
        return self.policy_net(features) - self.policy_net(anchor)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)


class AnchoredMlpPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` (an ``ActorCriticPolicy``) with an anchored actor: the mean action is
    zero at every observation whose ``anchored_entries`` are zero (their normalised value of
    zero: :func:`sync_anchor`).  ``anchored_entries``: distinct indices of the flat observation."""

    def __init__(self, observation_space, action_space, lr_schedule, *args: Any, anchored_entries: Sequence[int] = (),
                 **kwargs: Any) -> None:
        size = int(np.prod(observation_space.shape))
        entries = [int(i) for i in anchored_entries]
        if not entries or len(set(entries)) != len(entries) or not all(0 <= i < size for i in entries):
            raise ValueError(f"anchored_entries must be distinct observation indices in 0..{size - 1}, got {list(anchored_entries)!r}")
        self.anchored_entries = entries
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = AnchoredMlpExtractor(self.features_dim, self.net_arch, self.activation_fn, self.device,
                                                  self.anchored_entries)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        # no output bias: the mean action is W (h(o) - h(o*)), zero at o = o*
        bias = self.action_net.bias
        with torch.no_grad():
            bias.zero_()
        bias.requires_grad_(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "anchored_entries": self.anchored_entries}


def sync_anchor(policy, obs_normalization: dict[str, Any] | None) -> None:
    """Set an anchored policy's anchor to the normalisation of zero under ``obs_normalization``
    (``train.models.obs_stats``: mean, var, epsilon, clip_obs; None: raw observations, anchor 0).
    Other policies are left alone."""
    if not isinstance(policy, AnchoredMlpPolicy):
        return
    idx = np.asarray(policy.anchored_entries)
    if obs_normalization is None:
        value = np.zeros(len(idx))
    else:
        mean = np.asarray(obs_normalization["mean"], dtype=np.float64)[idx]
        var = np.asarray(obs_normalization["var"], dtype=np.float64)[idx]
        clip = float(obs_normalization["clip_obs"])
        value = np.clip(-mean / np.sqrt(var + float(obs_normalization["epsilon"])), -clip, clip)
    extractor = policy.mlp_extractor
    with torch.no_grad():
        extractor.anchor_value.copy_(torch.as_tensor(value, dtype=extractor.anchor_value.dtype))
