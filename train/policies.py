"""The anchored actor-critic policy: an SB3 ``MlpPolicy`` whose mean action is exactly zero when
the chosen observation entries are zero.

A residual policy (``control="residual"``) adds its action to the FLC's outputs.  An ordinary
MLP has no reason to output exactly zero on the reference, so the FLC plus the residual hover
off the point: their equilibrium is where the FLC's correction cancels the residual's bias.  The
anchored policy's mean action is

    mu(o) = (W h(o) + b) - (W h(o*) + b),

where ``h`` is the actor's hidden layers, ``W, b`` its output layer and ``o*`` is
``o`` with the entries ``anchored_entries`` set to the (normalised) value of zero.  With the
tracking errors as those entries, the residual vanishes wherever the vehicle is on its
reference, whatever the rest of the observation (attitude, applied thrust, reference velocity),
and the FLC's own equilibrium is kept; off the reference the policy acts as freely as an MLP.
``anchored_actions`` chooses the actions so anchored; the others are the plain MLP's (the
altitude loop's, say, which must hold a bias on a vehicle heavier than the FLC is told).  The
critic is the plain MLP.

``policy_kwargs: {anchored_entries: [0, 1, ...]}`` in ``train/hyperparams/ppo.yml`` selects it.
With VecNormalize the policy sees normalised observations: :func:`sync_anchor` sets the anchor
to the normalisation of zero from the running statistics (the training callback does it at the
start of every rollout, :func:`train.models.save_model` before saving).  :func:`train.models.load_model`
(and ``PPO.load`` with ``train.sb3_guard.LOAD_ANYWAY``) restores the class, its
``anchored_entries`` and its anchor (a buffer of the state dict).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import MlpExtractor


class AnchoredMlpExtractor(MlpExtractor):
    """An ``MlpExtractor`` whose actor latent is ``[h(o), h(o*)]`` (see the module docstring); its
    ``latent_dim_pi`` stays the width of ``h``, which the policy's output layer takes."""

    def __init__(self, feature_dim: int, net_arch, activation_fn, device, anchored_entries: Sequence[int]) -> None:
        super().__init__(feature_dim, net_arch=net_arch, activation_fn=activation_fn, device=device)
        self.register_buffer("anchor_index", torch.as_tensor(list(anchored_entries), dtype=torch.long, device=device))
        self.register_buffer("anchor_value", torch.zeros(len(anchored_entries), dtype=torch.float32, device=device))

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        anchor = features.clone()
        anchor[..., self.anchor_index] = self.anchor_value
        return torch.cat([self.policy_net(features), self.policy_net(anchor)], dim=-1)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)


class AnchoredMlpPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` (an ``ActorCriticPolicy``, Gaussian actions) with an anchored actor: the
    mean of each action of ``anchored_actions`` (default: all) is ``mu_i(o) - mu_i(o*)``, zero at
    every observation whose ``anchored_entries`` are zero (their normalised value of zero:
    :func:`sync_anchor`); the other actions are the plain MLP's ``mu_i(o)``, free to hold a bias
    there.  ``anchored_entries``, ``anchored_actions``: distinct indices of the flat observation
    and of the action."""

    def __init__(self, observation_space, action_space, lr_schedule, *args: Any, anchored_entries: Sequence[int] = (),
                 anchored_actions: Sequence[int] | None = None, **kwargs: Any) -> None:
        size = int(np.prod(observation_space.shape))
        n_actions = int(np.prod(action_space.shape)) if isinstance(action_space, spaces.Box) else 0
        if not n_actions:
            raise ValueError(f"AnchoredMlpPolicy takes Box action spaces, got {action_space}")
        self.anchored_entries = _indices("anchored_entries", anchored_entries, size, "observation")
        self.anchored_actions = (list(range(n_actions)) if anchored_actions is None
                                 else _indices("anchored_actions", anchored_actions, n_actions, "action"))
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)
        mask = torch.zeros(n_actions, dtype=torch.float32)
        mask[self.anchored_actions] = 1.0
        self.register_buffer("action_mask", mask.to(self.device))

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = AnchoredMlpExtractor(self.features_dim, self.net_arch, self.activation_fn, self.device,
                                                  self.anchored_entries)

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor):
        own, anchor = latent_pi.chunk(2, dim=-1)
        # (bit for bit zero where own == anchor: the same layer on the same numbers, subtracted)
        mean = self.action_net(own) - self.action_mask * self.action_net(anchor)
        return self.action_dist.proba_distribution(mean, self.log_std)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "anchored_entries": self.anchored_entries,
                "anchored_actions": self.anchored_actions}


def _indices(name: str, values: Sequence[int], size: int, what: str) -> list[int]:
    out = [int(i) for i in values]
    if not out or len(set(out)) != len(out) or not all(0 <= i < size for i in out):
        raise ValueError(f"{name} must be distinct {what} indices in 0..{size - 1}, got {list(values)!r}")
    return out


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
