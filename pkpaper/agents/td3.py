"""Twin delayed DDPG (Fujimoto et al. 2018) with Spinning Up's defaults; PK-TD3 is the same code
with a :class:`~pkpaper.pk.PKDeterministicActor` (paper §V-A)."""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pkpaper.agents.common import COUNT, NON_NEGATIVE, OPEN_UNIT, adam, validate
from pkpaper.agents.off_policy import OffPolicyConfig, actor_step, critic_step, frozen
from pkpaper.networks import DeterministicActor, QCritic


@dataclass
class TD3Config(OffPolicyConfig):
    """Hyperparameters of TD3 beyond :class:`OffPolicyConfig` (Spinning Up defaults)."""

    act_noise: float = 0.1
    """Std of the Gaussian exploration noise, as a fraction of a_max."""
    target_noise: float = 0.2
    """Std of the target-policy smoothing noise, as a fraction of a_max."""
    noise_clip: float = 0.5
    """Bound on the target-policy smoothing noise, as a fraction of a_max."""
    policy_delay: int = 2
    """Critic updates per actor (and target) update."""

    def __post_init__(self):
        super().__post_init__()
        validate(self, act_noise=OPEN_UNIT, target_noise=NON_NEGATIVE, noise_clip=NON_NEGATIVE, policy_delay=COUNT)


class TD3:
    """TD3 agent around any actor obeying the :class:`DeterministicActor` contract (and its
    :class:`~pkpaper.networks.ActorHooks`)."""

    def __init__(self, obs_dim: int, act_dim: int, act_limit: float, config: TD3Config | None = None,
                 actor: nn.Module | None = None, seed: int = 0):
        self.config = config = config or TD3Config()
        self.act_limit = float(act_limit)
        self.actor = actor if actor is not None else DeterministicActor(obs_dim, act_dim, act_limit, config.hidden)
        self.actor_targ = copy.deepcopy(self.actor)
        self.q1, self.q2 = QCritic(obs_dim, act_dim, config.hidden), QCritic(obs_dim, act_dim, config.hidden)
        self.q1_targ, self.q2_targ = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        for p in itertools.chain(self.actor_targ.parameters(), self.q1_targ.parameters(), self.q2_targ.parameters()):
            p.requires_grad_(False)
        self.q_params = list(itertools.chain(self.q1.parameters(), self.q2.parameters()))
        self.pi_optimizer = adam(self.actor.parameter_groups(config.lr))
        self.q_optimizer = adam(self.q_params, config.lr)
        self.noise_rng = np.random.default_rng(seed)
        self.act_noise = config.act_noise
        self.updates = 0

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        with torch.no_grad():
            action = self.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy()
        if not deterministic:
            action = action + self.act_noise * self.act_limit * self.noise_rng.standard_normal(action.shape)
        return np.clip(action, -self.act_limit, self.act_limit).astype(np.float32)

    def diagnostics(self, obs: torch.Tensor) -> dict[str, float]:
        """The actor's :meth:`~pkpaper.networks.DeterministicActor.diagnostics` and the exploration
        noise's std ``act_noise`` (fraction of a_max)."""
        return {**self.actor.diagnostics(obs), "act_noise": self.act_noise}

    def set_exploration(self, sigma: float) -> None:
        """Explore with Gaussian noise of std `sigma` (action units) instead of ``config.act_noise``."""
        self.act_noise = sigma / self.act_limit

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        c = self.config
        o, r, o2, d = batch["obs"], batch["rew"], batch["next_obs"], batch["done"]
        with torch.no_grad():
            a_targ = self.actor_targ(o2)
            noise = (c.target_noise * self.act_limit * torch.randn_like(a_targ)).clamp(
                -c.noise_clip * self.act_limit, c.noise_clip * self.act_limit)
            a2 = (a_targ + noise).clamp(-self.act_limit, self.act_limit)
            backup = r + c.gamma * (1 - d) * torch.min(self.q1_targ(o2, a2), self.q2_targ(o2, a2))
        info = critic_step(self, batch, backup)
        trains = self.actor.trains(self.updates)
        self.updates += 1
        if self.updates % c.policy_delay == 0:
            if trains:
                info["loss_pi"] = self._update_actor(o)
            with torch.no_grad():
                for net, targ in ((self.actor, self.actor_targ), (self.q1, self.q1_targ), (self.q2, self.q2_targ)):
                    for p, p_targ in zip(net.parameters(), targ.parameters()):
                        p_targ.mul_(c.polyak).add_((1 - c.polyak) * p)
        return info

    def _update_actor(self, o: torch.Tensor) -> float:
        with frozen(self.q_params):
            q_pi = self.q1(o, self.actor(o))
            return actor_step(self.actor, self.pi_optimizer, -q_pi.mean(), o, q_pi, lambda act: self.q1(o, act))
