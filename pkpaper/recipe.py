"""The PK training recipe: how a PK actor keeps its LQR prior while an RL algorithm trains it.

The paper trains the PK actor with its algorithm's stock settings (§V-A). The recipe adds parts, each
a field of :class:`Recipe`, all off in :data:`PAPER_AS_PRINTED` (``docs/recipe.md`` explains why;
``notebooks/05_pk_ablation.ipynb`` measures each part):

* ``residual_penalty`` β — a restoring force on δu: the actor loss gains β·s·mean((δu/f)²), f = 1 or,
  with ``residual_in_exploration_units``, the calibrated exploration scale;
* ``psi_penalty`` w — a restoring force on ψ: + w·s·Σ (log ψ − log ψ₀)², a Gaussian prior on
  log ψ around its initial value; ``psi_lr_scale`` slows ψ's learning rate;
* ``action_radius`` — a trust region on the policy's mean (or the prior's part of it) around the
  initial prior's (or, with ``region_anchor``, the prior's at the fitted ψ), held by a Lagrange multiplier;
* ``trust_scaled``, ``q_filter``, ``linear_region`` — how the forces let go where the prior is weak:
  scaled by the calibration's trust in the prior, only where the critic prefers the prior's action,
  or only where the prior acts inside its linear range;
* ``psi_fit`` — ψ also fitted to the observed transitions (the partial model's one-step error);
* ``critic_warmup`` — critic-only updates before the actor's first step;
* ``calibrate_exploration`` — before training, the largest exploration scale σ of
  :data:`EXPLORATION_GRID` under which the noisy prior keeps ``exploration_keep`` of its return
  (measured between the uniform-random policy and the noiseless prior) becomes the agent's
  initial exploration (:func:`calibrate_exploration`), times ``exploration_scale``.

s is the batch's mean |Q| (SAC, TD3) or mean |Â| (PG, PPO), detached, so that the penalties are
relative to the objective's own scale (the normalisation of TD3+BC, Fujimoto & Gu 2021). δu is
measured in the units the actor forms its mean in (pre-tanh multiples of a_max for SAC/TD3,
action units for PG/PPO).

The recipe belongs to the PK actor (:mod:`pkpaper.pk`), not to the algorithm: an actor offers
``regularizer(obs, scale, critic)``, ``parameter_groups(lr)``, ``calibrate_exploration(policy, env,
seed)``, ``initial_policy()``, ``trains(updates)`` and ``fit_model(batch)`` (see :mod:`pkpaper.networks`), which a plain MLP
actor answers with "nothing to add", so the agents in :mod:`pkpaper.agents` train any actor without
knowing of the recipe.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

from pkpaper import seeding
from pkpaper.agents.common import NON_NEGATIVE, OPEN_UNIT, POSITIVE, STEPS, evaluate_in_lockstep, validate
from pkpaper.networks import check_finite


@dataclass
class Recipe:
    """The recipe's settings for one PK actor; the defaults are the recipe (``docs/recipe.md``)."""

    residual_penalty: float = 1.0
    """β of the restoring penalty β·s·mean(δu²) on the residual (s: mean |Q| or |Â|); ≥ 0."""
    psi_penalty: float = 1e-3
    """w of the restoring penalty w·s·Σ (log ψ − log ψ₀)² on the unknown parameters; ≥ 0."""
    calibrate_exploration: bool = True
    """Set the agent's exploration scale by :func:`calibrate_exploration` before training: TD3's
    noise std, SAC's σ (start and upper bound), PG/PPO's initial σ."""
    exploration_keep: float = 0.5
    """Share of the prior's return (above the uniform-random policy's) that the noisy prior must
    keep; in (0, 1]."""
    exploration_scale: float = 1.0
    """The agent's exploration as a multiple of the calibrated σ, its fraction of the box capped at 1: the
    replay data then span wider actions around the prior, while δu's unit (``residual_in_exploration_units``) and
    the prior's bound (``prior_within_exploration``) stay the calibrated σ, so that the restoring forces keep their
    scale. Without a calibration it has no effect; > 0."""
    residual_in_exploration_units: bool = True
    """Measure δu in the penalty in units of the calibrated exploration scale (the fraction f = σ/a_max
    for SAC and TD3, σ itself for PG and PPO): β·s·mean((δu/f)²). The replay data spans about ±σ around
    the prior, so σ is the scale on which the critic has seen actions. Without a calibration the unit is 1."""
    exploration_reference: float = 1.0
    """With ``residual_in_exploration_units``, the exploration fraction that makes one unit: δu is
    measured in units of f / exploration_reference, so that a prior which tolerates this much
    exploration gets the penalty of ``residual_penalty`` unscaled, and a more fragile one a stronger
    one; in (0, 1]."""
    trust_scaled: bool = False
    """Multiply both penalties by the trust t = max(0, 2w − 1) in the prior, w the share of the
    calibration's episodes in which the noiseless prior's return beats the uniform-random policy's from
    the same start: 1 for a prior that always does better than chance, 0 for one no better than a coin
    flip. Without a calibration t = 1."""
    critic_warmup: int = 0
    """Gradient updates of the off-policy agents during which only the critics learn (the actor, ψ and
    SAC's α wait), so that the actor's first steps follow a critic fitted to the prior's data; ≥ 0.
    PG and PPO refit their value function on fresh data each epoch and do not use it."""
    q_filter: bool = False
    """Apply the δu penalty only on the states where the critic values the prior's action above the
    actor's (the Q-filter of Nair et al. 2018, "Overcoming exploration in RL with demonstrations"): the
    restoring force lets go wherever the critic has learnt that the residual does better, so that a
    weak prior does not cage the agent. SAC and TD3 only: PG and PPO have no critic of actions."""
    linear_region: bool = True
    """Weight each state's δu penalty by 1 − tanh²(p), p the prior's pre-tanh mean û/a_max (detached): the
    slope of the squashed prior's action. Where the LQR acts inside its linear range (|p| small) the force
    is whole; where it saturates the bound it vanishes, because there the controller is outside the regime
    its linearisation designed it for (a swing-up far from the upright), and δu must be free to learn what
    the prior cannot do. No effect on PG's and PPO's actors, whose actions are not squashed."""
    prior_within_exploration: bool = True
    """Bound the prior's pre-tanh mean to ±atanh(1 − f), f the calibrated exploration fraction σ/a_max, so that
    the squashed prior's action stays σ inside the box. A prior that asks for many times the available
    action (an LQR far from its set point) otherwise sits deep in tanh's saturation, where the gradient of
    Q reaches δu through a slope near zero, so that a deterministic actor (TD3) gets almost no gradient to
    override it. Until a calibration has measured f, the prior is not bounded. No effect on PG's and PPO's
    actors, whose actions are not squashed."""
    action_radius: float | None = None
    """If set, a trust region on the whole policy instead of separate forces: the actor's mean (prior
    and residual together) is held to rms((μ(s) − μ₀(s))/f) ≤ action_radius over each batch, μ₀ the
    initial prior's mean and f the calibrated exploration unit (as in ``residual_in_exploration_units``),
    by a Lagrange multiplier λ on λ·s·mean(((μ − μ₀)/f)²) that grows while the batch lies outside
    and shrinks while it lies inside (:data:`MULTIPLIER_RATE`); with ``trust_scaled`` the radius is
    action_radius / t (no bound where the prior is no better than chance). > 0."""
    region_of: str = "policy"
    """What the trust region of ``action_radius`` bounds: ``"policy"``, the whole mean (prior and δu), or
    ``"prior"``, the prior's change only (ψ's effect on the action, beside the δu penalty)."""
    region_anchor: str = "initial"
    """What the trust region of ``action_radius`` measures the change from: ``"initial"``, the initial prior's mean
    (the LQR at ψ₀); or ``"fit"``, with ``psi_fit`` and ``region_of="prior"``, the prior's mean at the fitted ψ̂. The
    fit then identifies ψ̂ on its own (its Gauss–Newton steps taken at ψ̂, which the RL gradient never moves) and moves
    ψ by the same steps, so that log ψ is log ψ̂ plus the RL gradient's offset, and the region bounds that offset's
    effect on the action while the fit still corrects a wrong ψ₀."""
    psi_fit: bool = True
    """Fit ψ to the transitions the agent trains on as well (:meth:`RecipeHooks.fit_model`): every
    :data:`FIT_TRANSITIONS` transitions of its updates' batches, one damped Gauss–Newton step of
    log ψ on the partial model's one-step prediction errors
    (:meth:`~pkpaper.pk.PKController.prediction_residuals`, the Euler step of paper eq. 13), with
    ψ₀ as a Gaussian prior where the data leave ψ undetermined. The RL gradient still reaches ψ
    through the DARE; the fit pulls ψ toward values that explain the data. It runs from the first
    update on, during a critic warm-up too; PG and PPO hand it each epoch's transitions."""
    psi_fit_steps: int | None = None
    """With ``psi_fit``, the Gauss–Newton steps after which the fit stops, leaving ψ to the RL gradient alone (counted
    from the actor's construction; a saved actor does not keep the count); ``None``: the fit never stops; ≥ 0."""
    psi_lr_scale: float = 1.0
    """ψ's Adam learning rate as a multiple of the actor's (one rule for every agent's learning rate); > 0."""
    freeze_psi: bool = False
    """Keep ψ at its initial value (ablation "δu only")."""
    freeze_residual: bool = False
    """Keep δu at zero (ablation "ψ only"); SAC's σ still trains."""
    without_prior: bool = False
    """Leave the prior's action out of the mean (û counts as 0, u_d included, wherever the actor and the recipe
    read it), so that the PK actor is its residual network alone, with its mean's last layer initialised at zero
    (ablation: what the prior's action adds)."""

    def __post_init__(self):
        validate(self, residual_penalty=NON_NEGATIVE, psi_penalty=NON_NEGATIVE, exploration_keep=OPEN_UNIT,
                 exploration_reference=OPEN_UNIT, exploration_scale=POSITIVE,
                 critic_warmup=STEPS, psi_lr_scale=POSITIVE)
        if self.action_radius is not None:
            validate(self, action_radius=POSITIVE)
        if self.psi_fit_steps is not None:
            validate(self, psi_fit_steps=STEPS)
        if self.region_of not in ("policy", "prior"):
            raise ValueError(f"Recipe.region_of must be 'policy' or 'prior', got {self.region_of!r}")
        if self.region_anchor not in ("initial", "fit"):
            raise ValueError(f"Recipe.region_anchor must be 'initial' or 'fit', got {self.region_anchor!r}")
        if self.region_anchor == "fit" and not (self.psi_fit and self.action_radius and self.region_of == "prior"):
            raise ValueError("Recipe.region_anchor='fit' anchors the trust region of the prior at the fitted ψ: it needs "
                             f"psi_fit=True, an action_radius and region_of='prior', got psi_fit={self.psi_fit}, "
                             f"action_radius={self.action_radius}, region_of={self.region_of!r}")


PAPER_AS_PRINTED = {"residual_penalty": 0.0, "psi_penalty": 0.0, "action_radius": None, "calibrate_exploration": False,
                    "critic_warmup": 0, "psi_lr_scale": 1.0, "psi_fit": False, "prior_within_exploration": False}
"""Recipe overrides that switch it off: the PK agents with their algorithms' stock settings, as
the paper prints them (with no force and no trust region, the fields that only shape them do nothing)."""

EXPLORATION_GRID = (0.3, 0.2, 0.1, 0.05, 0.02, 0.01)
"""Candidate exploration scales σ, as fractions of the action box's half-width, largest first."""

FIT_TRANSITIONS = 4000
"""Transitions per step of ``psi_fit``: the batches of 40 off-policy updates of 100, one epoch of
Spinning Up's on-policy agents."""

FIT_STEP = 0.5
"""Share of the Gauss–Newton step that ``psi_fit`` takes, so that one batch's noise moves ψ only partly."""

FIT_DAMPING = 0.1
"""Levenberg–Marquardt damping μ of ``psi_fit`` relative to the mean curvature tr(JᵀJ)/p: directions of
log ψ in which the data curve the squared error less than μ are held near ψ₀ (the Gaussian prior μ|log ψ − log ψ₀|²)."""

MULTIPLIER_RATE = 0.01
"""Per update, the action trust region's multiplier is multiplied by exp(rate·(D/r² − 1)), D the batch's
mean squared deviation and r the radius: ×e per 100 updates at D = 2r², ÷e per 100 updates at D = 0."""

CALIBRATION_EPISODES = 10
"""Episodes per candidate σ (and for the noiseless and uniform-random references)."""


def _residuals_and_jacobian(function: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(function(x), ∂function/∂x) for a vector x of p entries and an output of N, by the double-backward trick:
    g(v) = Jᵀv is one backward pass, linear in v, so its own backward at the p unit vectors (one batched pass)
    gives the rows of Jᵀ. Exact like forward mode (``torch.func.jacfwd``), without its per-operation batching;
    an output that does not depend on x gives J = 0. Shapes: (p,) → ((N,), (N, p))."""
    with torch.enable_grad():
        x = x.detach().requires_grad_()
        y = function(x)
        v = torch.zeros_like(y, requires_grad=True)
        g = torch.autograd.grad(y, x, v, create_graph=True, allow_unused=True)[0] if y.requires_grad else None
        if g is None or not g.requires_grad:
            return y.detach(), torch.zeros(len(y), len(x), dtype=y.dtype)
        (jacobian_t,) = torch.autograd.grad(g, v, torch.eye(len(x), dtype=g.dtype), is_grads_batched=True)
    return y.detach(), jacobian_t.mT


class RecipeHooks:
    """The recipe's side of the actor contract, mixed into the PK actors of :mod:`pkpaper.pk`
    before their network base class. The actor provides ``prior`` (a
    :class:`~pkpaper.pk.PKController`), ``residual(obs)`` and ``residual_parameters()``; call
    :meth:`_init_recipe` at the end of ``__init__``, which takes ψ₀ as ψ is then (buffer ``recipe_log_psi0``)."""

    _MEAN_IN_ACTION_UNITS = False
    """Whether the actor forms its mean in action units (PG/PPO) rather than pre-tanh multiples of a_max."""

    def _init_recipe(self, recipe: Recipe | None) -> None:
        self.recipe = recipe if recipe is not None else Recipe()
        self._seen_residual: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None
        self._fit_pending: list[dict[str, torch.Tensor]] = []
        self._fit_steps_taken = 0
        # what the calibration measured, kept with the actor's state: δu's unit and the trust in the prior
        self.register_buffer("recipe_unit", torch.ones((), dtype=torch.float64))
        self.register_buffer("recipe_trust", torch.ones((), dtype=torch.float64))
        self.register_buffer("recipe_multiplier", torch.ones((), dtype=torch.float64))
        # the trust region's anchor: the initial gain, or with region_anchor="fit" the gain at the fitted ψ̂
        self.register_buffer("recipe_gain0", self.prior.gain().detach().clone())
        # the anchor of the ψ penalty and of the fit's prior, kept with the actor's state
        self.register_buffer("recipe_log_psi0", self.prior.model.log_psi.detach().clone())
        # the fitted ψ̂ of region_anchor="fit" (else unused)
        self.register_buffer("recipe_log_psi_fit", self.prior.model.log_psi.detach().clone())

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # actors saved before the calibration's measurements and the anchor were kept: the defaults
        for name in ("recipe_unit", "recipe_trust", "recipe_multiplier", "recipe_gain0", "recipe_log_psi0",
                     "recipe_log_psi_fit"):
            state_dict.setdefault(prefix + name, getattr(self, name).clone())
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def _bound_prior(self, prior: torch.Tensor) -> torch.Tensor:
        """With ``without_prior``, zero; with ``prior_within_exploration``, a squashed actor and a calibrated fraction
        f < 1, the prior's pre-tanh mean clamped to ±atanh(1 − f); else unchanged."""
        if self.recipe.without_prior:
            return torch.zeros_like(prior)
        if not self.recipe.prior_within_exploration or self._MEAN_IN_ACTION_UNITS:
            return prior
        fraction = float(self.recipe_unit)
        if fraction >= 1:
            return prior
        bound = math.atanh(1 - fraction)
        return prior.clamp(-bound, bound)

    def _saw_residual(self, obs: torch.Tensor, residual: torch.Tensor, prior: torch.Tensor) -> None:
        # the actor loss's own forward pass: its residual, in the graph, serves the δu penalty (`prior`: û/a_max
        # before _bound_prior)
        grad = torch.is_grad_enabled() and residual.requires_grad
        prior = torch.zeros_like(prior) if self.recipe.without_prior else prior
        self._seen_residual = (obs, residual, prior) if grad else None

    def __getstate__(self) -> dict:
        # a residual in the graph cannot be copied or pickled; a copy's fit starts afresh
        return {**super().__getstate__(), "_seen_residual": None, "_fit_pending": []}

    def regularizer(self, obs: torch.Tensor, scale: torch.Tensor, critic=None) -> torch.Tensor | None:
        """s·(t·(β·mean(m·(δu(obs)/f)²) + w·Σ(log ψ − log ψ₀)²) + λ·mean(((μ − μ₀)/f)²)) with s = `scale`
        detached, as float32, or ``None`` when the recipe adds nothing (so the loss is left untouched:
        the paper's algorithm). f is δu's unit and t the trust (both 1 unless the recipe asks for them
        and a calibration measured them); m is 1, or with ``q_filter`` and a `critic` the indicator
        Q(s, a_prior) > Q(s, a), times, with ``linear_region`` on a squashed actor, the prior's slope 1 − tanh²(û/a_max) (of the
        prior before ``prior_within_exploration`` bounds it); the last term is the trust region of ``action_radius``.

        δu(obs) is the one the actor's last forward pass with autograd computed, when that pass
        was on this very batch (the actor loss's own), so the residual network runs once per update."""
        beta, weight, radius = self.recipe.residual_penalty, self.recipe.psi_penalty, self.recipe.action_radius
        seen, self._seen_residual = self._seen_residual, None
        if not (beta or weight or radius):
            return None
        residual = raw = None
        if beta or radius:
            residual, raw = seen[1:] if seen is not None and seen[0] is obs else (self.residual(obs), None)
        # the prior's part of the mean as applied, for the forces that compare actions
        prior = self._bound_prior(raw) if raw is not None and (self.recipe.q_filter or radius) else None
        forces = []
        if beta:
            unit = (float(self.recipe_unit) / self.recipe.exploration_reference
                    if self.recipe.residual_in_exploration_units else 1.0)
            squares = residual.pow(2)
            if self.recipe.q_filter and critic is not None:
                squares = squares * self._prior_preferred(obs, residual, prior, critic)[:, None]
            if self.recipe.linear_region and not self._MEAN_IN_ACTION_UNITS:
                with torch.no_grad():
                    slope = 1 - torch.tanh(self._unbounded_prior_mean(obs) if raw is None else raw).pow(2)
                squares = squares * slope
            forces.append(squares.mean() * (beta / unit**2))
        if weight:
            forces.append((self.prior.model.log_psi - self.recipe_log_psi0).pow(2).sum() * weight)
        penalty = sum(forces[1:], forces[0]) if forces else torch.zeros((), dtype=torch.float64)
        if self.recipe.trust_scaled:
            penalty = self.recipe_trust * penalty
        if radius:
            penalty = penalty + self._trust_region(obs, residual, prior)
        return (scale.detach() * penalty).to(torch.float32)

    def _unbounded_prior_mean(self, obs: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        """The prior's contribution to the mean before :meth:`_bound_prior`, in the units the actor forms
        it in, with gain `K` (default K(ψ))."""
        action = self.prior(obs) if K is None else self.prior.apply(obs, K)
        action = torch.zeros_like(action) if self.recipe.without_prior else action
        return action if self._MEAN_IN_ACTION_UNITS else action / self.act_limit

    def _prior_mean(self, obs: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        """The prior's contribution to the mean as the actor applies it (:meth:`_unbounded_prior_mean`, bounded)."""
        return self._bound_prior(self._unbounded_prior_mean(obs, K))

    def initial_policy(self) -> Callable[[np.ndarray], np.ndarray] | None:
        """While δu is zero (its last layer zero, as before training), a squashed actor's deterministic action from the
        prior alone (:meth:`_prior_policy`), which SAC's and TD3's deterministic action then equals, without the
        residual network's forward pass; else ``None``, and always for PG's and PPO's actors, whose agents clip the
        mean to the box."""
        head = self.residual_head()
        if self._MEAN_IN_ACTION_UNITS or head.weight.any() or head.bias.any():
            return None
        return self._prior_policy

    @torch.no_grad()
    def _prior_policy(self, obs: np.ndarray) -> np.ndarray:
        """a_max·tanh of the prior's bounded pre-tanh mean, in float32 as the agents act."""
        mean = self._prior_mean(torch.as_tensor(obs, dtype=torch.float32))
        return check_finite(self.act_limit * torch.tanh(mean), type(self).__name__).numpy()

    def _trust_region(self, obs, residual, prior) -> torch.Tensor:
        """λ·mean(((μ − μ₀)/f)²), after stepping λ by the batch's deviation (``action_radius``); μ the
        whole mean or the prior's part (``region_of``)."""
        if prior is None:
            prior = self._prior_mean(obs)
        with torch.no_grad():
            initial = self._prior_mean(obs, self.recipe_gain0)
        moved = prior - initial if self.recipe.region_of == "prior" else prior + residual - initial
        deviation = (moved / self.recipe_unit).pow(2).mean()
        trust = float(self.recipe_trust) if self.recipe.trust_scaled else 1.0
        if trust == 0:  # a prior no better than chance: no bound
            return deviation * 0.0
        radius = self.recipe.action_radius / trust
        self.recipe_multiplier.mul_(math.exp(MULTIPLIER_RATE * (float(deviation.detach()) / radius**2 - 1)))
        return self.recipe_multiplier * deviation

    @torch.no_grad()
    def _prior_preferred(self, obs, residual, prior, critic) -> torch.Tensor:
        """1 where the critic values the prior's deterministic action above the actor's, else 0
        (the Q-filter of Nair et al. 2018); actions are a_max·tanh of the pre-tanh mean."""
        if prior is None:
            prior = self._prior_mean(obs)
        prior_action = self.act_limit * torch.tanh(prior)
        actor_action = self.act_limit * torch.tanh(prior + residual)
        return (critic(prior_action) > critic(actor_action)).to(residual.dtype)

    @torch.no_grad()
    def drop_residual(self, reset_psi: bool = False) -> None:
        """Remove δu in place (every parameter of ``residual_parameters()`` zeroed, so that the network adds 0 to the
        mean), so that the actor acts as its prior does at its current ψ (bounded as the calibration set it); with
        `reset_psi`, ψ back to ψ₀ too, so that it acts as it did at step 0. For taking a trained actor apart
        (:mod:`~pkpaper.experiments.idp_cost_table`'s parts); SAC's σ, which deterministic actions do not use,
        keeps its trunk."""
        for parameter in self.residual_parameters():
            parameter.zero_()
        if reset_psi:
            self.prior.model.log_psi.copy_(self.recipe_log_psi0)

    def trains(self, updates: int) -> bool:
        """Whether the agent's update number `updates` (counted from 0) steps the actor: not during
        the recipe's critic warm-up."""
        return updates >= self.recipe.critic_warmup

    def fit_model(self, batch: dict[str, torch.Tensor]) -> float | None:
        """With ``psi_fit`` (and ψ not frozen), keep the transitions ``batch["obs"], batch["act"],
        batch["next_obs"]``; once :data:`FIT_TRANSITIONS` are kept, step log ψ on all of them
        (:meth:`_fit_step`) and return the mean squared prediction error before the step; else ``None``, and
        always once ``psi_fit_steps`` steps are taken."""
        if not self.recipe.psi_fit or self.recipe.freeze_psi or self._fit_steps_taken == self.recipe.psi_fit_steps:
            return None
        self._fit_pending.append({key: batch[key].detach() for key in ("obs", "act", "next_obs")})
        if sum(len(part["obs"]) for part in self._fit_pending) < FIT_TRANSITIONS:
            return None
        data = {key: torch.cat([part[key] for part in self._fit_pending]) for key in ("obs", "act", "next_obs")}
        self._fit_pending = []
        self._fit_steps_taken += 1
        return self._fit_step(data["obs"], data["act"], data["next_obs"])

    @torch.no_grad()
    def _fit_step(self, obs: torch.Tensor, act: torch.Tensor, next_obs: torch.Tensor) -> float:
        """log ψ ← log ψ + η·δ with δ = −(JᵀJ + μI)⁻¹(Jᵀr + μ(log ψ − log ψ₀)), the damped Gauss–Newton
        (Levenberg–Marquardt) step of the maximum a posteriori fit: r the prediction residuals, J their
        Jacobian in log ψ (:func:`_residuals_and_jacobian`), μ = :data:`FIT_DAMPING`·tr(JᵀJ)/p, η = :data:`FIT_STEP`;
        no step where J = 0 (transitions whose prediction does not depend on ψ). With ``region_anchor="fit"`` the step
        is taken at the fitted ψ̂ instead of ψ, and moves both ψ̂ and ψ, then the trust region's anchor to K(ψ̂)."""
        log_psi = self.prior.model.log_psi
        anchored = self.recipe.region_anchor == "fit"

        def residuals(value: torch.Tensor) -> torch.Tensor:
            return self.prior.prediction_residuals(obs, act, next_obs, value).reshape(-1)
        current = (self.recipe_log_psi_fit if anchored else log_psi).detach().clone()
        r, J = _residuals_and_jacobian(residuals, current)
        curvature = J.mT @ J
        if not bool(torch.trace(curvature) > 0):  # these transitions say nothing about ψ
            return float(r.pow(2).mean())
        damping = FIT_DAMPING * torch.trace(curvature) / len(current)
        step = torch.linalg.solve(curvature + damping * torch.eye(len(current), dtype=curvature.dtype),
                                  -(J.mT @ r) - damping * (current - self.recipe_log_psi0))
        if not bool(torch.isfinite(step).all()):
            raise FloatingPointError(f"the fit of ψ to the transitions gave a non-finite step {step.tolist()} "
                                     f"(ψ = {self.prior.model.psi()})")
        log_psi.add_(FIT_STEP * step)
        if anchored:
            self.recipe_log_psi_fit.add_(FIT_STEP * step)
            self.recipe_gain0.copy_(self._gain_at(self.recipe_log_psi_fit))
        return float(r.pow(2).mean())

    @torch.no_grad()
    def _gain_at(self, log_psi: torch.Tensor) -> torch.Tensor:
        """K at log ψ = `log_psi`, without autograd, leaving the model's ψ as it was."""
        parameter = self.prior.model.log_psi
        current = parameter.detach().clone()
        parameter.copy_(log_psi)
        try:
            return self.prior.gain().detach().clone()
        finally:
            parameter.copy_(current)

    def parameter_groups(self, lr: float) -> list[dict]:
        """Adam's parameter groups: the parameters in their usual order minus those the recipe
        freezes, at `lr`; with ``psi_lr_scale`` ≠ 1, ψ in a second group at ``psi_lr_scale``·`lr`."""
        frozen: set[int] = set()
        if self.recipe.freeze_psi:
            frozen |= {id(p) for p in self.prior.parameters()}
        if self.recipe.freeze_residual:
            frozen |= {id(p) for p in self.residual_parameters()}
        trained = [p for p in self.parameters() if id(p) not in frozen]
        if self.recipe.psi_lr_scale == 1:
            return [{"params": trained, "lr": lr}]
        psi = {id(p) for p in self.prior.parameters()}
        return [{"params": [p for p in trained if id(p) not in psi], "lr": lr},
                {"params": [p for p in trained if id(p) in psi], "lr": self.recipe.psi_lr_scale * lr}]

    def calibrate_exploration(self, policy: Callable[[np.ndarray], np.ndarray], env: gym.Env, seed: int) -> dict | None:
        """:func:`calibrate_exploration` of the deterministic `policy` on `env` if the recipe asks
        for it (from the run's :data:`~pkpaper.seeding.CALIBRATION` seeds), else ``None``. Keeps δu's unit (σ in
        the units the actor forms its mean in) and the trust in the prior from it. With ``exploration_scale`` ≠ 1 the
        result's ``sigma`` and ``fraction``, which the agent explores with, are scaled (the fraction capped at 1) and
        ``calibrated_fraction`` keeps the measured one."""
        if not self.recipe.calibrate_exploration:
            return None
        first = seeding.episode_seeds(seeding.CALIBRATION, seed, CALIBRATION_EPISODES).start
        result = calibrate_exploration(policy, env, self.recipe.exploration_keep, first)
        self.recipe_unit.fill_(result["sigma"] if self._MEAN_IN_ACTION_UNITS else result["fraction"])
        self.recipe_trust.fill_(max(0.0, 2 * result["prior_wins"] - 1))
        if self.recipe.exploration_scale == 1:
            return result
        fraction = min(1.0, self.recipe.exploration_scale * result["fraction"])
        return {**result, "calibrated_fraction": result["fraction"], "fraction": fraction,
                "sigma": result["sigma"] / result["fraction"] * fraction}


def calibrate_exploration(act, env: gym.Env, keep: float, seed: int, episodes: int = CALIBRATION_EPISODES) -> dict:
    """The largest σ of :data:`EXPLORATION_GRID` (× the box's half-width) whose noisy policy keeps `keep`
    of the noiseless policy's return above the uniform-random policy's.

    `act(obs)` is the deterministic policy, called on a batch of observations (k, d); the noisy
    one adds N(0, σ²) per action dimension and clips to the box (TD3's exploration; SAC's and PG's
    are the same to first order). Every candidate runs `episodes` episodes from the same seeds
    (``seed`` onwards), episode i with its own seeded noise, the episodes in lockstep on copies of
    `env` (:func:`~pkpaper.agents.common.evaluate_in_lockstep`: one policy call per step for all of
    them). If the policy is no better than uniform random, exploration cannot spoil it: the
    largest σ is taken. If none keeps enough, the smallest is taken.

    Returns ``{"sigma": σ in action units, "fraction": σ / half-width, "prior_return", "random_return",
    "prior_wins": share of the episodes whose noiseless return beats the random policy's from the same
    start, "returns": {fraction: mean return}, "steps": the environment steps all its episodes took}``; those steps
    are taken before training, and no transition of them enters the agent's data or its count of training steps.
    """
    if not 0 < keep <= 1:
        raise ValueError(f"exploration_keep must be in (0, 1], got {keep}")
    if env.spec is None:
        raise ValueError("calibrate_exploration makes copies of the environment: it needs one made by gymnasium.make")
    space = env.action_space
    half_width = float(np.max((space.high - space.low) / 2))
    # copies without the order and API checks, which cost per step and check nothing new here
    spec = dataclasses.replace(env.spec, order_enforce=False, disable_env_checker=True)
    envs = [gym.make(spec) for _ in range(episodes)]
    steps = 0

    def evaluate(noise_key: int | None, scale: float = 0.0, uniform: bool = False) -> np.ndarray:
        """Each episode's return under the policy plus seeded noise (`noise_key` picks the
        generators), or under uniform random actions."""
        rngs = [np.random.default_rng([seed, noise_key, i]) for i in range(episodes)] if noise_key is not None else []

        def policy(obs, running):
            if uniform:
                return np.stack([rngs[i].uniform(space.low, space.high).astype(space.dtype) for i in running])
            actions = np.broadcast_to(np.asarray(act(obs)), (len(running), *space.shape))
            if scale:
                actions = actions + scale * np.stack([rngs[i].standard_normal(space.shape) for i in running])
            return np.clip(actions, space.low, space.high).astype(space.dtype)
        nonlocal steps
        result = evaluate_in_lockstep(policy, envs, seed)
        steps += int(result["lengths"].sum())
        return result["returns"]

    try:
        prior, uniform = evaluate(None), evaluate(len(EXPLORATION_GRID), uniform=True)
        reference, floor = float(prior.mean()), float(uniform.mean())
        returns = {}
        chosen = EXPLORATION_GRID[-1]
        for k, fraction in enumerate(EXPLORATION_GRID):
            returns[fraction] = float(evaluate(k, fraction * half_width).mean())
            if reference <= floor or returns[fraction] - floor >= keep * (reference - floor):
                chosen = fraction
                break
    finally:
        for copy in envs:
            copy.close()
    return {"sigma": chosen * half_width, "fraction": chosen, "prior_return": reference, "random_return": floor,
            "prior_wins": float(np.mean(prior > uniform)), "returns": returns, "steps": steps}

