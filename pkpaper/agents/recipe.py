"""The PK training recipe: what keeps the LQR prior alive while an RL algorithm trains a PK actor.

The paper trains the PK actor with its algorithm's stock settings (§V-A). Measured on CartPole
(``notebooks/05_pk_ablation.ipynb``), that lets the residual δu override the prior within the
first actor updates (the zero-initialised residual becomes a near-constant offset: its mean on the
probe states about equals its rms, and PK-TD3's reaches ~100× the prior's rms), and the default
exploration noise (TD3's 0.1 a_max, SAC's initial σ ≈ 1) is wider than the prior tolerates on the
double pendulum (see :func:`calibrate_exploration`'s records in the runs' JSONs). The recipe adds three parts, each a field of
:class:`RecipeConfig` (inherited by every agent's config), each off in :data:`PAPER_AS_PRINTED`:

* ``residual_penalty`` β — a restoring force on δu: the actor loss gains β·s·mean(δu²);
* ``psi_penalty`` w — a restoring force on ψ: + w·s·Σ (log ψ − log ψ₀)², a Gaussian prior on
  log ψ around its initial value (the actor loss optimises a controller, not an identification);
* ``calibrate_exploration`` — before training, the largest exploration scale σ of
  :data:`EXPLORATION_GRID` under which the noisy prior keeps ``exploration_keep`` of its return
  (measured between the uniform-random policy and the noiseless prior) becomes the agent's
  initial exploration (:func:`calibrate_exploration`).

s is the batch's mean |Q| (SAC, TD3) or mean |Â| (PG, PPO), detached, so that the penalties are
relative to the objective's own scale and one β and w serve every reward scale (the
normalisation of TD3+BC, Fujimoto & Gu 2021). δu is measured in the units the actor forms its
mean in (pre-tanh multiples of a_max for SAC/TD3, action units for PG/PPO). Actors without a
prior have nothing to keep: the recipe is ignored for them.

For ablations two more switches freeze one part of the PK actor: ``freeze_psi`` (δu only) and
``freeze_residual`` (ψ only).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from pkpaper.agents.common import evaluate_policy


@dataclass
class RecipeConfig:
    """The recipe's fields (module docstring); the defaults are the recipe.

    The constants were chosen on CartPole in a development trial (2 seeds, 5 000 steps, PK-SAC and
    PK-TD3; β ∈ {0.03, 0.3, 1}, w ∈ {0, 1e-3, 1e-2}, keep ∈ {0.9, 0.75}, ψ's own learning rate
    3e-3 or 1e-2) whose code changed while it ran, so it is not a stored result: the ablation
    (``notebooks/05_pk_ablation.ipynb``) is the evidence. What the trial showed: with β = 0.03
    PK-TD3 fell to ≈ 10 at step 1 000 as without the recipe; with β = 0.3 the evaluations fell to
    0.3–0.4 of the prior's within 1 500 steps; with β = 1 and w = 1e-3 to no less than 0.7; w = 1e-2
    held ψ so firmly that PK-SAC reached 475 in 1 of 4 runs (2 of 2 without); keep = 0.9 chose
    σ = 0.02 a_max, with which no PK-TD3 run reached 475; ψ's own learning rate gave no clear gain.
    keep = 0.5 is the ablation's own criterion (never below half the prior's return).
    """

    residual_penalty: float = 1.0
    """β of the restoring penalty β·s·mean(δu²) on a PK actor's residual (s: mean |Q| or |Â|)."""
    psi_penalty: float = 1e-3
    """w of the restoring penalty w·s·Σ (log ψ − log ψ₀)² on a PK actor's unknown parameters."""
    calibrate_exploration: bool = True
    """Set a PK agent's exploration scale by :func:`calibrate_exploration` before training: TD3's
    noise std, SAC's σ (start and upper bound), PG/PPO's initial σ."""
    psi_lr: float | None = None
    """Adam learning rate of a PK actor's log ψ; ``None``: the actor's own."""
    exploration_keep: float = 0.5
    """Share of the prior's return (above the uniform-random policy's) that the noisy prior must keep."""
    freeze_psi: bool = False
    """Keep ψ at its initial value (ablation "δu only")."""
    freeze_residual: bool = False
    """Keep δu at zero (ablation "ψ only"); SAC's σ still trains."""


PAPER_AS_PRINTED = {"residual_penalty": 0.0, "psi_penalty": 0.0, "calibrate_exploration": False}
"""Config overrides that switch the recipe off: the PK agents with their algorithms' stock settings,
as the paper prints them."""

EXPLORATION_GRID = (0.3, 0.2, 0.1, 0.05, 0.02, 0.01)
"""Candidate exploration scales σ, as fractions of the action box's half-width, largest first."""

CALIBRATION_EPISODES = 10
"""Episodes per candidate σ (and for the noiseless and uniform-random references)."""


def has_prior(actor: nn.Module) -> bool:
    return getattr(actor, "prior", None) is not None


def trainable_parameters(actor: nn.Module, config: RecipeConfig, lr: float) -> list:
    """The actor's parameters in their usual order, minus those `config` freezes, as Adam's
    parameter groups: one at `lr`, or, with ``config.psi_lr``, ψ in a second group at that rate."""
    frozen: set[int] = set()
    if has_prior(actor):
        if config.freeze_psi:
            frozen |= {id(p) for p in actor.prior.parameters()}
        if config.freeze_residual:
            frozen |= {id(p) for p in actor.residual_parameters()}
    elif config.freeze_psi or config.freeze_residual:
        raise ValueError("freeze_psi and freeze_residual need a PK actor (one with a prior)")
    trained = [p for p in actor.parameters() if id(p) not in frozen]
    if config.psi_lr is None or not has_prior(actor):
        return [{"params": trained, "lr": lr}]
    psi = {id(p) for p in actor.prior.parameters()}
    return [{"params": [p for p in trained if id(p) not in psi], "lr": lr},
            {"params": [p for p in trained if id(p) in psi], "lr": config.psi_lr}]


class RestoringForce:
    """The recipe's penalties for one actor: ``force(obs, scale)`` is β·s·mean(δu²) + w·s·Σ(log ψ − log ψ₀)²,
    or ``None`` when both weights are 0 or the actor has no prior (so the loss is left untouched
    and a run is identical to the paper's). ψ₀ is ψ when the force is created."""

    def __init__(self, actor: nn.Module, config: RecipeConfig):
        self.actor = actor
        self.residual_weight = config.residual_penalty if has_prior(actor) else 0.0
        self.psi_weight = config.psi_penalty if has_prior(actor) else 0.0
        self.log_psi = list(actor.prior.model.log_psi.values()) if self.psi_weight else []
        self.log_psi0 = [p.detach().clone() for p in self.log_psi]

    def __call__(self, obs: torch.Tensor, scale: torch.Tensor) -> torch.Tensor | None:
        if not (self.residual_weight or self.psi_weight):
            return None
        penalty = torch.zeros((), dtype=torch.float64)
        if self.residual_weight:
            penalty = penalty + self.residual_weight * self.actor.residual(obs).pow(2).mean()
        if self.psi_weight:
            drift = sum((p - p0).pow(2) for p, p0 in zip(self.log_psi, self.log_psi0))
            penalty = penalty + self.psi_weight * drift
        return (scale.detach() * penalty).to(torch.float32)


def calibrate_exploration(act, env: gym.Env, keep: float, seed: int, episodes: int = CALIBRATION_EPISODES) -> dict:
    """The largest σ of :data:`EXPLORATION_GRID` (× the box's half-width) whose noisy policy keeps `keep`
    of the noiseless policy's return above the uniform-random policy's.

    `act(obs)` is the deterministic policy; the noisy one adds N(0, σ²) per action dimension and
    clips to the box (TD3's exploration; SAC's and PG's are the same to first order). Every
    candidate runs `episodes` episodes from the same seeds (``seed`` onwards) with its own seeded
    noise. If the policy is no better than uniform random, exploration cannot spoil it: the
    largest σ is taken. If none keeps enough, the smallest is taken.

    Returns ``{"sigma": σ in action units, "fraction": σ / half-width, "prior_return", "random_return",
    "returns": {fraction: mean return}}``.
    """
    if not 0 < keep <= 1:
        raise ValueError(f"exploration_keep must be in (0, 1], got {keep}")
    space = env.action_space
    half_width = float(np.max((space.high - space.low) / 2))
    random_space = gym.spaces.Box(space.low, space.high, dtype=space.dtype, seed=seed)
    reference = evaluate_policy(act, env, episodes, seed)["return"]
    floor = evaluate_policy(lambda obs: random_space.sample(), env, episodes, seed)["return"]
    returns = {}
    chosen = EXPLORATION_GRID[-1]
    for k, fraction in enumerate(EXPLORATION_GRID):
        noise = np.random.default_rng([seed, k])
        noisy = lambda obs: np.clip(act(obs) + fraction * half_width * noise.standard_normal(space.shape),  # noqa: E731
                                    space.low, space.high).astype(space.dtype)
        returns[fraction] = evaluate_policy(noisy, env, episodes, seed)["return"]
        if reference <= floor or returns[fraction] - floor >= keep * (reference - floor):
            chosen = fraction
            break
    return {"sigma": chosen * half_width, "fraction": chosen, "prior_return": reference, "random_return": floor,
            "returns": returns}


CALIBRATION_SEED_OFFSET = 30_000
"""Calibration episodes start from seeds ``seed + 30_000`` onwards, apart from evaluation's."""


def apply_calibration(agent, env: gym.Env, seed: int) -> dict | None:
    """If `agent` has a PK actor and ``agent.config.calibrate_exploration``, calibrate on `env`
    (:func:`calibrate_exploration` of its deterministic policy), hand σ to ``agent.set_exploration``
    and keep the result as ``agent.exploration_calibration``; return it (else ``None``)."""
    config = agent.config
    if not (config.calibrate_exploration and has_prior(getattr(agent, "actor", None))):
        return None
    result = calibrate_exploration(lambda obs: agent.act(obs, deterministic=True), env, config.exploration_keep,
                                   seed + CALIBRATION_SEED_OFFSET)
    agent.set_exploration(result["sigma"])
    agent.exploration_calibration = result
    return result
