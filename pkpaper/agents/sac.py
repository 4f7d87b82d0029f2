"""Soft actor-critic (Haarnoja et al. 2018) with Spinning Up's defaults; PK-SAC is the same code
with a :class:`~pkpaper.pk.PKSquashedGaussianActor` (paper §V-A)."""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pkpaper.agents.common import POSITIVE, adam, validate
from pkpaper.agents.off_policy import OffPolicyConfig, actor_step, critic_step, frozen
from pkpaper.networks import QCritic, SquashedGaussianActor


@dataclass
class SACConfig(OffPolicyConfig):
    """Hyperparameters of SAC beyond :class:`OffPolicyConfig` (Spinning Up defaults)."""

    alpha: float = 0.2
    """Entropy coefficient (initial value when `autotune_alpha`)."""
    autotune_alpha: bool = False
    """Adapt α toward the target entropy −dim(A) (Haarnoja et al. 2018b)."""

    def __post_init__(self):
        super().__post_init__()
        validate(self, alpha=POSITIVE)


class SAC:
    """SAC agent around any actor obeying the :class:`SquashedGaussianActor` contract (and its
    :class:`~pkpaper.networks.ActorHooks`: a PK actor's recipe enters the actor loss and optimiser
    through them).

    Args:
        obs_dim, act_dim: observation and action dimensions.
        act_limit: the symmetric action bound a_max.
        config: hyperparameters.
        actor: the policy; default a plain MLP :class:`SquashedGaussianActor`.
    """

    def __init__(self, obs_dim: int, act_dim: int, act_limit: float, config: SACConfig | None = None,
                 actor: nn.Module | None = None):
        self.config = config = config or SACConfig()
        self.act_limit = float(act_limit)
        self.actor = actor if actor is not None else SquashedGaussianActor(obs_dim, act_dim, act_limit, config.hidden)
        self.q1, self.q2 = QCritic(obs_dim, act_dim, config.hidden), QCritic(obs_dim, act_dim, config.hidden)
        self.q1_targ, self.q2_targ = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        for p in itertools.chain(self.q1_targ.parameters(), self.q2_targ.parameters()):
            p.requires_grad_(False)
        self.q_params = list(itertools.chain(self.q1.parameters(), self.q2.parameters()))
        self.pi_optimizer = adam(self.actor.parameter_groups(config.lr))
        self.q_optimizer = adam(self.q_params, config.lr)
        self.log_alpha = torch.tensor(float(np.log(config.alpha)), requires_grad=config.autotune_alpha)
        self.alpha_optimizer = adam([self.log_alpha], config.lr) if config.autotune_alpha else None
        self.target_entropy = -float(act_dim)
        self.updates = 0

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        with torch.no_grad():
            action, _ = self.actor(torch.as_tensor(obs, dtype=torch.float32), deterministic, with_logprob=False)
        return action.numpy()

    def diagnostics(self, obs: torch.Tensor) -> dict[str, float]:
        """The actor's :meth:`~pkpaper.networks.SquashedGaussianActor.diagnostics` and α."""
        return {**self.actor.diagnostics(obs), "alpha": float(self.log_alpha.detach().exp())}

    def set_exploration(self, sigma: float) -> None:
        """Explore with σ = `sigma` (action units, pre-tanh) at most
        (:meth:`~pkpaper.networks.SquashedGaussianActor.set_std`); α stays as configured."""
        self.actor.set_std(sigma / self.act_limit)

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        c = self.config
        alpha = self.log_alpha.exp().detach()
        o, r, o2, d = batch["obs"], batch["rew"], batch["next_obs"], batch["done"]
        with torch.no_grad():
            a2, logp2 = self.actor(o2)
            q_targ = torch.min(self.q1_targ(o2, a2), self.q2_targ(o2, a2))
            backup = r + c.gamma * (1 - d) * (q_targ - alpha * logp2)
        info = critic_step(self, batch, backup)
        if self.actor.trains(self.updates):
            info.update(self._update_actor(o, alpha))
        self.updates += 1
        self._update_targets()
        return info

    def _update_actor(self, o: torch.Tensor, alpha: torch.Tensor) -> dict[str, float]:
        with frozen(self.q_params):
            pi, logp = self.actor(o)
            q_pi = torch.min(self.q1(o, pi), self.q2(o, pi))
            loss_pi = actor_step(self.actor, self.pi_optimizer, (alpha * logp - q_pi).mean(), o, q_pi,
                                 lambda act: torch.min(self.q1(o, act), self.q2(o, act)))

        if self.alpha_optimizer is not None:
            loss_alpha = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
            self.alpha_optimizer.zero_grad()
            loss_alpha.backward()
            self.alpha_optimizer.step()
        return {"loss_pi": loss_pi}

    def _update_targets(self) -> None:
        polyak = self.config.polyak
        with torch.no_grad():
            for net, targ in ((self.q1, self.q1_targ), (self.q2, self.q2_targ)):
                for p, p_targ in zip(net.parameters(), targ.parameters()):
                    p_targ.mul_(polyak).add_((1 - polyak) * p)
