"""Proximal policy optimisation with the clipped objective (Spinning Up's PPO); PK-PPO is the
same code with a :class:`~pkpaper.pk.PKGaussianActor` (the paper's method applies to any
policy-gradient algorithm, §IV-B)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from pkpaper.agents.common import COUNT, POSITIVE, validate
from pkpaper.agents.on_policy import OnPolicyAgent, OnPolicyConfig


@dataclass
class PPOConfig(OnPolicyConfig):
    """Hyperparameters of PPO beyond :class:`OnPolicyConfig` (Spinning Up defaults)."""

    clip_ratio: float = 0.2
    """ε of the clipped surrogate: the probability ratio is kept within [1 − ε, 1 + ε]."""
    train_pi_iters: int = 80
    """Maximum full-batch policy steps per epoch."""
    target_kl: float = 0.01
    """Policy steps stop early once the approximate KL to the data's policy exceeds 1.5 × this."""

    def __post_init__(self):
        super().__post_init__()
        validate(self, clip_ratio=POSITIVE, train_pi_iters=COUNT, target_kl=POSITIVE)


class PPO(OnPolicyAgent):
    """Up to `train_pi_iters` Adam steps per epoch on the clipped surrogate (see :class:`OnPolicyAgent`)."""

    def __init__(self, obs_dim: int, act_dim: int, act_low, act_high, config: PPOConfig | None = None,
                 actor: nn.Module | None = None):
        super().__init__(obs_dim, act_dim, act_low, act_high, config or PPOConfig(), actor)

    def update_policy(self, data: dict[str, torch.Tensor]) -> dict[str, float]:
        c = self.config
        obs, act, adv, logp_old = data["obs"], data["act"], data["adv"], data["logp"]
        for iteration in range(c.train_pi_iters):
            logp = self.actor.log_prob(self.actor.distribution(obs), act)
            ratio = torch.exp(logp - logp_old)
            loss_pi = -torch.min(ratio * adv, ratio.clamp(1 - c.clip_ratio, 1 + c.clip_ratio) * adv).mean()
            kl = float((logp_old - logp.detach()).mean())
            if kl > 1.5 * c.target_kl:
                break
            self.pi_optimizer.zero_grad()
            self.policy_loss(loss_pi, data).backward()
            self.pi_optimizer.step()
        return {"loss_pi": float(loss_pi.detach()), "kl": kl, "pi_iters": iteration}
