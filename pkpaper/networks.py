"""Actor and critic networks shared by every agent (Spinning Up's ``core.py`` conventions).

Actor contract (shapes for a batch of B observations of dimension d, actions of dimension k):

* :class:`DeterministicActor` — ``actor(obs) -> act`` of shape (B, k), inside the action box.
* :class:`SquashedGaussianActor` — ``actor(obs, deterministic, with_logprob) -> (act, logp)``,
  act of shape (B, k) inside the box, logp of shape (B,) (or None).
* :class:`GaussianActor` — ``actor.distribution(obs)`` is a diagonal Normal over (B, k);
  ``actor.log_prob(dist, act)`` sums over the action dimension. Actions are not squashed;
  the environment clips them (Spinning Up's VPG/PPO convention).

Every actor also offers ``actor.diagnostics(obs) -> dict`` for logging (see :func:`_diagnostics`),
``actor.residual(obs)``, the network's contribution to the mean (δu of a PK actor),
``actor.residual_parameters()``, the parameters only that contribution depends on, and the hooks
of :class:`ActorHooks` through which an actor adds to its agent's training (a PK actor's recipe,
:mod:`pkpaper.recipe`); a plain actor adds nothing.

Every actor accepts an optional ``prior``: a module mapping observations to a baseline action
in environment units (the PK controller û of paper eq. 16). With a prior, the network is the
residual δu of paper eq. 18, and the last layer of its mean head starts at zero, so the initial
policy *is* the prior (paper §IV-B: "we set the initial value of δu to 0"). Without a prior the
actor is the plain MLP actor of the baseline algorithm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.distributions import Normal

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


def mlp(sizes: Sequence[int], activation: type[nn.Module], output_activation: type[nn.Module] = nn.Identity) -> nn.Sequential:
    """Fully connected network with `activation` between layers."""
    layers: list[nn.Module] = []
    for j in range(len(sizes) - 1):
        layers += [nn.Linear(sizes[j], sizes[j + 1]), activation() if j < len(sizes) - 2 else output_activation()]
    return nn.Sequential(*layers)


def _zero_(layer: nn.Linear) -> None:
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)


def _diagnostics(residual: torch.Tensor, prior: torch.Tensor | None, std: torch.Tensor | None) -> dict[str, float]:
    """What an actor does on a batch of probe states, in the units its mean is formed in:
    ``residual_rms`` and ``residual_mean`` of the network's output (δu of a PK actor, the whole
    mean of a plain one), ``prior_rms`` of the prior's contribution û, ``std_mean`` of σ."""
    row = {"residual_rms": float(residual.pow(2).mean().sqrt()), "residual_mean": float(residual.mean())}
    if prior is not None:
        row["prior_rms"] = float(prior.pow(2).mean().sqrt())
    if std is not None:
        row["std_mean"] = float(std.mean())
    return row


class ActorHooks:
    """What an agent asks of its actor beyond acting; the answers of an actor that adds nothing.

    * ``regularizer(obs, scale, critic)`` — a term for the actor loss on the batch `obs`, given the
      objective's scale (SAC/TD3: mean |Q|; PG/PPO: mean |Â|) and, from SAC and TD3, the critic
      ``critic(actions) -> Q(obs, actions)`` of shape (B,) (``None`` from PG/PPO), or ``None``;
    * ``parameter_groups(lr)`` — the parameter groups of the actor's Adam optimiser;
    * ``calibrate_exploration(policy, env, seed)`` — a dict whose ``"sigma"`` (action units) is the
      exploration scale to start from, or ``None`` to keep the algorithm's own;
    * ``initial_policy()`` — while the actor acts as at its construction, a cheaper function with the same
      deterministic actions as the agent's (batch of observations → actions), or ``None``;
    * ``trains(updates)`` — whether an off-policy agent's update number `updates` (from 0) steps
      the actor (else only the critics learn);
    * ``fit_model(batch)`` — hands the actor the transitions of an update's batch (``obs``, ``act``
      the action sent to the environment, ``next_obs``) to fit its own model on; returns the fit's
      loss when it stepped, else ``None``.
    """

    def regularizer(self, obs: torch.Tensor, scale: torch.Tensor, critic=None) -> torch.Tensor | None:
        return None

    def parameter_groups(self, lr: float) -> list[dict]:
        return [{"params": list(self.parameters()), "lr": lr}]

    def calibrate_exploration(self, policy, env, seed: int) -> dict | None:
        return None

    def initial_policy(self):
        return None

    def trains(self, updates: int) -> bool:
        return True

    def fit_model(self, batch: dict[str, torch.Tensor]) -> float | None:
        return None

    def _bound_prior(self, prior: torch.Tensor) -> torch.Tensor:
        """The prior's contribution to the mean as applied, from û (over a_max for a squashed actor); a plain actor
        keeps it."""
        return prior

    def _saw_residual(self, obs: torch.Tensor, residual: torch.Tensor, prior: torch.Tensor) -> None:
        """Told by the forward pass which residual and prior (both in the units the mean is formed
        in; the prior before :meth:`_bound_prior`) it computed on `obs`, so that a regulariser on the
        same batch can reuse them instead of a second pass; a plain actor ignores it."""


def check_finite(act: torch.Tensor, who: str) -> torch.Tensor:
    if not bool(torch.isfinite(act).all()):
        raise FloatingPointError(f"{who} produced a non-finite action {act.detach().flatten()[:8].tolist()}")
    return act


class DeterministicActor(ActorHooks, nn.Module):
    """a = a_max · tanh(z), z = net(obs) + prior(obs)/a_max (TD3).

    With a prior, tanh keeps the small-signal behaviour of the prior (slope 1 at 0: a ≈ û for
    |û| ≪ a_max) while its gradient never vanishes at the bounds, unlike clipping; large prior
    actions are compressed smoothly toward the bound.
    """

    def __init__(self, obs_dim: int, act_dim: int, act_limit: float, hidden: Sequence[int] = (256, 256),
                 activation: type[nn.Module] = nn.ReLU, prior: nn.Module | None = None):
        super().__init__()
        self.net = mlp([obs_dim, *hidden, act_dim], activation)
        self.act_limit = float(act_limit)
        self.prior = prior
        if prior is not None:
            _zero_(self.residual_head())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        z = self.net(obs)
        if self.prior is not None:
            prior = self.prior(obs) / self.act_limit
            self._saw_residual(obs, z, prior)
            z = z + self._bound_prior(prior)
        return check_finite(self.act_limit * torch.tanh(z), type(self).__name__)

    def residual(self, obs: torch.Tensor) -> torch.Tensor:
        """δu in pre-tanh units (multiples of a_max)."""
        return self.net(obs)

    def residual_head(self) -> nn.Linear:
        """The residual's last layer, zero at the start beside a prior."""
        return self.net[-2]

    def residual_parameters(self) -> list[nn.Parameter]:
        return list(self.net.parameters())

    @torch.no_grad()
    def diagnostics(self, obs: torch.Tensor) -> dict[str, float]:
        """:func:`_diagnostics` in pre-tanh units (multiples of a_max)."""
        prior = self._bound_prior(self.prior(obs) / self.act_limit) if self.prior is not None else None
        return _diagnostics(self.residual(obs), prior, None)


class SquashedGaussianActor(ActorHooks, nn.Module):
    """Tanh-squashed Gaussian policy of SAC; pre-tanh mean μ = net_μ(obs) + prior(obs)/a_max."""

    def __init__(self, obs_dim: int, act_dim: int, act_limit: float, hidden: Sequence[int] = (256, 256),
                 activation: type[nn.Module] = nn.ReLU, prior: nn.Module | None = None):
        super().__init__()
        self.trunk = mlp([obs_dim, *hidden], activation, activation)
        self.mu_layer = nn.Linear(hidden[-1], act_dim)
        self.log_std_layer = nn.Linear(hidden[-1], act_dim)
        self.act_limit = float(act_limit)
        self.log_std_max = LOG_STD_MAX
        self.prior = prior
        if prior is not None:
            _zero_(self.residual_head())

    def forward(self, obs: torch.Tensor, deterministic: bool = False, with_logprob: bool = True):
        features = self.trunk(obs)
        mu = self.mu_layer(features)
        if self.prior is not None:
            prior = self.prior(obs) / self.act_limit
            self._saw_residual(obs, mu, prior)
            mu = mu + self._bound_prior(prior)
        log_std = self.log_std_layer(features).clamp(LOG_STD_MIN, self.log_std_max)
        std = log_std.exp()
        u = mu if deterministic else mu + std * torch.randn_like(mu)
        logp = None
        if with_logprob:
            # log N(u) − Σ log(1 − tanh²u) − k log a_max, the tanh term in its stable form
            logp = Normal(mu, std).log_prob(u).sum(-1)
            logp = logp - (2 * (math.log(2) - u - nn.functional.softplus(-2 * u))).sum(-1)
            logp = logp - u.shape[-1] * math.log(self.act_limit)
        act = check_finite(self.act_limit * torch.tanh(u), type(self).__name__)
        return act, logp

    def residual(self, obs: torch.Tensor) -> torch.Tensor:
        """δμ in pre-tanh units (multiples of a_max)."""
        return self.mu_layer(self.trunk(obs))

    def residual_head(self) -> nn.Linear:
        """The mean head, zero at the start beside a prior."""
        return self.mu_layer

    def residual_parameters(self) -> list[nn.Parameter]:
        """The mean head's last layer: with it fixed at zero δμ is zero, while the trunk still
        serves log σ."""
        return list(self.mu_layer.parameters())

    @torch.no_grad()
    def set_std(self, std: float) -> None:
        """Make σ (pre-tanh) `std` in every state and its upper bound: learning may shrink σ, not
        widen it, so that SAC's entropy bonus cannot take exploration back beyond what the prior
        tolerates. The bound is not part of the state dict."""
        nn.init.zeros_(self.log_std_layer.weight)
        nn.init.constant_(self.log_std_layer.bias, math.log(std))
        self.log_std_max = math.log(std)

    @torch.no_grad()
    def diagnostics(self, obs: torch.Tensor) -> dict[str, float]:
        """:func:`_diagnostics` in pre-tanh units (multiples of a_max); σ of the pre-tanh Gaussian."""
        features = self.trunk(obs)
        prior = self._bound_prior(self.prior(obs) / self.act_limit) if self.prior is not None else None
        std = self.log_std_layer(features).clamp(LOG_STD_MIN, self.log_std_max).exp()
        return _diagnostics(self.mu_layer(features), prior, std)


class GaussianActor(ActorHooks, nn.Module):
    """Diagonal Gaussian policy of VPG/PPO: mean = net(obs) + prior(obs), state-independent log σ."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64),
                 activation: type[nn.Module] = nn.Tanh, prior: nn.Module | None = None, log_std_init: float = -0.5):
        super().__init__()
        self.net = mlp([obs_dim, *hidden, act_dim], activation)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))
        self.prior = prior
        if prior is not None:
            _zero_(self.residual_head())

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        mu = self.net(obs)
        if self.prior is not None:
            prior = self.prior(obs)
            self._saw_residual(obs, mu, prior)
            mu = mu + self._bound_prior(prior)
        return check_finite(mu, type(self).__name__)

    def distribution(self, obs: torch.Tensor) -> Normal:
        return Normal(self.mean(obs), self.log_std.exp())

    @staticmethod
    def log_prob(dist: Normal, act: torch.Tensor) -> torch.Tensor:
        return dist.log_prob(act).sum(-1)

    def residual(self, obs: torch.Tensor) -> torch.Tensor:
        """δμ in environment action units."""
        return self.net(obs)

    def residual_head(self) -> nn.Linear:
        """The residual's last layer, zero at the start beside a prior."""
        return self.net[-2]

    def residual_parameters(self) -> list[nn.Parameter]:
        return list(self.net.parameters())

    @torch.no_grad()
    def set_std(self, std: float) -> None:
        """Make σ the constant `std`, to be learned from there."""
        self.log_std.fill_(math.log(std))

    @torch.no_grad()
    def diagnostics(self, obs: torch.Tensor) -> dict[str, float]:
        """:func:`_diagnostics` in environment action units."""
        prior = self._bound_prior(self.prior(obs)) if self.prior is not None else None
        return _diagnostics(self.residual(obs), prior, self.log_std.exp())


class QCritic(nn.Module):
    """Q(obs, act) → (B,)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (256, 256), activation: type[nn.Module] = nn.ReLU):
        super().__init__()
        self.q = mlp([obs_dim + act_dim, *hidden, 1], activation)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.q(torch.cat([obs, act], dim=-1)).squeeze(-1)


class VCritic(nn.Module):
    """V(obs) → (B,)."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (64, 64), activation: type[nn.Module] = nn.Tanh):
        super().__init__()
        self.v = mlp([obs_dim, *hidden, 1], activation)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.v(obs).squeeze(-1)
