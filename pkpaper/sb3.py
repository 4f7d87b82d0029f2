"""PK policies for Stable-Baselines3: the paper's actor u = û(ψ) + δu(x) (eq. 16–18) inside SB3's
SAC, TD3 and PPO/A2C, trained by SB3's own algorithms unchanged (paper §IV-B: "any mainstream RL
algorithm").

SB3's ``policy_kwargs`` can resize networks but not change the action formula, so these classes
subclass SB3's policies and add the prior of a :class:`~pkpaper.pk.PKController` to the mean::

    from stable_baselines3 import SAC
    from pkpaper.sb3 import PKSACPolicy
    model = SAC(PKSACPolicy, env, policy_kwargs={"controller": controller})

Conventions, the same as :mod:`pkpaper.pk`'s heads:

* The residual's last layer (SAC's ``mu``, TD3's last ``mu`` layer, PPO's ``action_net``) starts at
  zero, so the untrained policy is the prior.
* ψ is a parameter of the actor: SB3's actor optimiser trains it through the actor loss, and
  ``model.save`` / ``load`` store it with δu. Each actor holds its own deep copy of the controller
  (TD3's target actor needs one that lags), so read the learned ψ from
  ``model.policy.actor.controller.model.psi()`` (PPO: ``model.policy.controller``), not from the
  object passed in.
* Squashing. SB3's off-policy actors work in actions rescaled to [−1, 1]; the prior enters before
  the tanh in those units, mean = δμ + (û − c)/h with c, h the centre and half-width of the action
  box, so for the symmetric boxes of this package the deterministic action is a_max·tanh((û + δu)
  /a_max), exactly as :class:`~pkpaper.pk.PKDeterministicActor` and
  :class:`~pkpaper.pk.PKSquashedGaussianActor`. PPO/A2C use an unsquashed Gaussian with mean
  û + δμ, clipped by the environment wrapper, as :class:`~pkpaper.pk.PKGaussianActor`.
* The prior reads the raw observation: do not normalise observations (``VecNormalize(norm_obs=
  False)`` is fine), since the controller's model expects physical states.
"""

from __future__ import annotations

import copy

import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.sac.policies import Actor as SACActor
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import Actor as TD3Actor
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from pkpaper.pk import PKController

__all__ = ["PKActorCriticPolicy", "PKSACPolicy", "PKTD3Policy"]


class _Prior(nn.Module):
    """û(obs) of a PK controller in SB3's rescaled action units, (û − centre)/half-width."""

    def __init__(self, controller: PKController, action_space: spaces.Box, rescale: bool):
        super().__init__()
        if not isinstance(controller, PKController):
            raise TypeError(f"controller must be a pkpaper.pk.PKController, got {type(controller).__name__}")
        if not isinstance(action_space, spaces.Box) or action_space.shape != (controller.model.input_dim,):
            raise ValueError(f"the PK controller of {type(controller.model).__name__} gives {controller.model.input_dim} "
                             f"action(s), but the action space is {action_space}")
        self.controller = copy.deepcopy(controller)
        low, high = (torch.as_tensor(b, dtype=torch.float32) for b in (action_space.low, action_space.high))
        self.register_buffer("centre", (high + low) / 2 if rescale else torch.zeros_like(low))
        self.register_buffer("half_width", (high - low) / 2 if rescale else torch.ones_like(low))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (self.controller(obs.float()) - self.centre) / self.half_width


def _zero_(layer: nn.Linear) -> None:
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)


def _controller_before_init(policy: nn.Module, controller: PKController) -> None:
    # SB3 builds its actors inside the policy's __init__, before a module may be assigned to it;
    # keep the template as a plain attribute (not registered: each actor registers its own copy)
    object.__setattr__(policy, "_pk_template", controller)


class PKSACActor(SACActor):
    """SB3's SAC actor with pre-tanh mean δμ(x) + û(x) (rescaled); δμ's layer starts at zero."""

    def __init__(self, *args, controller: PKController, **kwargs):
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ValueError("PKSACPolicy does not support use_sde=True: its mean head differs")
        self.controller_prior = _Prior(controller, self.action_space, rescale=True)
        _zero_(self.mu)

    @property
    def controller(self) -> PKController:
        return self.controller_prior.controller

    def get_action_dist_params(self, obs):
        mean, log_std, kwargs = super().get_action_dist_params(obs)
        return mean + self.controller_prior(obs), log_std, kwargs


class PKTD3Actor(TD3Actor):
    """SB3's TD3 actor a = tanh(δu(x) + û(x)) (rescaled); δu's last layer starts at zero."""

    def __init__(self, *args, controller: PKController, **kwargs):
        super().__init__(*args, **kwargs)
        self.controller_prior = _Prior(controller, self.action_space, rescale=True)
        *_, last, squash = self.mu
        if not (isinstance(last, nn.Linear) and isinstance(squash, nn.Tanh)):
            raise TypeError("unexpected SB3 TD3 actor layout: expected a Linear layer followed by Tanh")
        _zero_(last)

    @property
    def controller(self) -> PKController:
        return self.controller_prior.controller

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        features = self.extract_features(obs, self.features_extractor)
        return torch.tanh(self.mu[:-1](features) + self.controller_prior(obs))


class _PKOffPolicyMixin:
    """What SB3's SAC and TD3 policies need to build PK actors: the controller kept for
    ``make_actor`` (every actor, TD3's target included, gets its own copy) and saved with the policy."""

    actor_class: type

    def __init__(self, *args, controller: PKController, **kwargs):
        _controller_before_init(self, controller)
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor=None):
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return self.actor_class(**actor_kwargs, controller=self._pk_template).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "controller": self._pk_template}


class PKSACPolicy(_PKOffPolicyMixin, SACPolicy):
    """SB3 SAC policy whose actor is :class:`PKSACActor`; pass ``policy_kwargs={"controller": …}``."""

    actor_class = PKSACActor


class PKTD3Policy(_PKOffPolicyMixin, TD3Policy):
    """SB3 TD3 policy whose actor and target actor are :class:`PKTD3Actor`\\ s (each with its own ψ)."""

    actor_class = PKTD3Actor


class PKActorCriticPolicy(ActorCriticPolicy):
    """SB3 policy for PPO/A2C with Gaussian mean û(x) + δμ(x) (unsquashed, environment units) and
    SB3's state-independent log σ; δμ's ``action_net`` starts at zero. Box actions, no gSDE."""

    def __init__(self, observation_space, action_space, lr_schedule, *args, controller: PKController, **kwargs):
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("PKActorCriticPolicy needs a Box action space and use_sde=False")
        self.controller_prior = _Prior(controller, action_space, rescale=False)
        _zero_(self.action_net)
        # _build made the optimiser before the controller existed: remake it so that it trains ψ too
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    @property
    def controller(self) -> PKController:
        return self.controller_prior.controller

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "controller": self.controller}

    def _latents(self, obs) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.extract_features(obs)
        if self.share_features_extractor:
            return self.mlp_extractor(features)
        pi_features, vf_features = features
        return self.mlp_extractor.forward_actor(pi_features), self.mlp_extractor.forward_critic(vf_features)

    def _distribution(self, obs, latent_pi: torch.Tensor) -> DiagGaussianDistribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi) + self.controller_prior(obs), self.log_std)

    def forward(self, obs, deterministic: bool = False):
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._distribution(obs, latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), self.value_net(latent_vf), log_prob

    def evaluate_actions(self, obs, actions: torch.Tensor):
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._distribution(obs, latent_pi)
        return self.value_net(latent_vf), distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs) -> DiagGaussianDistribution:
        features = super(ActorCriticPolicy, self).extract_features(obs, self.pi_features_extractor)
        return self._distribution(obs, self.mlp_extractor.forward_actor(features))
