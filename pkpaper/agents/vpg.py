"""Vanilla policy gradient with a GAE-λ baseline (Spinning Up's VPG); PK-PG is the same code with
a :class:`~pkpaper.pk.PKGaussianActor` (paper §V-A)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from pkpaper.agents.on_policy import OnPolicyAgent, OnPolicyConfig


@dataclass
class VPGConfig(OnPolicyConfig):
    """VPG uses :class:`OnPolicyConfig` as it is: one policy-gradient step per epoch."""


class VPG(OnPolicyAgent):
    """One Adam step per epoch on −E[log π(a|s) Â] (plus the actor's regulariser; see :class:`OnPolicyAgent` for the arguments)."""

    def __init__(self, obs_dim: int, act_dim: int, act_low, act_high, config: VPGConfig | None = None,
                 actor: nn.Module | None = None):
        super().__init__(obs_dim, act_dim, act_low, act_high, config or VPGConfig(), actor)

    def update_policy(self, data: dict[str, torch.Tensor]) -> dict[str, float]:
        dist = self.actor.distribution(data["obs"])
        logp = self.actor.log_prob(dist, data["act"])
        loss_pi = self.policy_loss(-(logp * data["adv"]).mean(), data)
        self.pi_optimizer.zero_grad()
        loss_pi.backward()
        self.pi_optimizer.step()
        return {"loss_pi": float(loss_pi.detach()), "kl": float((data["logp"] - logp.detach()).mean())}
