"""The PK actor for Stable-Baselines3: the paper's actor u = û(ψ) + δu(x) (eq. 16–18) as SB3 policies
of SAC, TD3 and PPO/A2C, and SB3 algorithms that also apply the PK training recipe
(:mod:`pkpaper.recipe`).

SB3's ``policy_kwargs`` can resize networks but not change the action formula, so these classes
subclass SB3's policies and add the prior of a :class:`~pkpaper.pk.PKController` to the mean. Two
ways to train them:

* :class:`PKSAC`, :class:`PKTD3`, :class:`PKPPO` — SB3's algorithms with the recipe: the exploration
  calibrated on the prior before the first ``learn``, the restoring penalties in the actor loss at the
  scale of our agents (mean |Q| or mean |Â| of the batch), ψ fitted to the transitions, and the critic
  warm-up, through the same actor hooks as :mod:`pkpaper.agents` (every SB3 argument is accepted)::

      from pkpaper.sb3 import PKSAC
      model = PKSAC(env, controller=controller)   # = PKSAC(PKSACPolicy, env, policy_kwargs={"controller": …})

* SB3's own ``SAC``, ``TD3``, ``PPO`` with :class:`PKSACPolicy`, :class:`PKTD3Policy`,
  :class:`PKActorCriticPolicy` train the actor as the paper prints it: no restoring forces, no
  calibrated exploration and no fit of ψ, the configuration that loses a fragile prior
  (``docs/recipe.md``)::

      from stable_baselines3 import SAC
      model = SAC(PKSACPolicy, env, policy_kwargs={"controller": controller})

Where SB3's design makes the recipe differ from our agents (one line each): the δu penalty evaluates
the residual in a second pass (SB3's losses do not hand it over); during a critic warm-up SB3's SAC
still tunes its entropy coefficient; SB3's PPO clips the gradient norm of its own loss before the
recipe's term is added; SB3's TD3 explores with no noise by default, so without a calibration PKTD3
explores as stock TD3 does.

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
import dataclasses
import math
from contextlib import contextmanager

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.sac.policies import LOG_STD_MAX, SACPolicy
from stable_baselines3.sac.policies import Actor as SACActor
from stable_baselines3.td3.policies import Actor as TD3Actor
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from pkpaper.pk import PKController
from pkpaper.recipe import Recipe, RecipeHooks

__all__ = ["PKPPO", "PKSAC", "PKTD3", "PKActorCriticPolicy", "PKSACPolicy", "PKTD3Policy"]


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


class _SB3RecipeHooks(RecipeHooks):
    """The recipe's hooks for SB3's modules: the prior is the module's own copy of the controller,
    and the mean is formed in SB3's units (rescaled to [−1, 1] for SAC and TD3, environment units
    for PPO), which for this package's symmetric boxes are our actors' units."""

    @property
    def prior(self) -> PKController:
        return self.controller_prior.controller

    def _unbounded_prior_mean(self, obs: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        prior = self.controller_prior
        mean = prior(obs) if K is None else (prior.controller.apply(obs.float(), K) - prior.centre) / prior.half_width
        return torch.zeros_like(mean) if self.recipe.without_prior else mean


def _zero_(layer: nn.Linear) -> None:
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)


def _controller_before_init(policy: nn.Module, controller: PKController) -> None:
    # SB3 builds its actors inside the policy's __init__, before a module may be assigned to it;
    # keep the template as a plain attribute (not registered: each actor registers its own copy)
    object.__setattr__(policy, "_pk_template", controller)


class PKSACActor(_SB3RecipeHooks, SACActor):
    """SB3's SAC actor with pre-tanh mean δμ(x) + û(x) (rescaled); δμ's layer starts at zero; `recipe`
    (default :class:`~pkpaper.recipe.Recipe`'s) is used by :class:`PKSAC`, ignored by SB3's ``SAC``."""

    act_limit = 1.0  # SB3's critics take actions rescaled to [−1, 1]

    def __init__(self, *args, controller: PKController, recipe: Recipe | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ValueError("PKSACPolicy does not support use_sde=True: its mean head differs")
        self.controller_prior = _Prior(controller, self.action_space, rescale=True)
        _zero_(self.mu)
        # the calibrated σ's upper bound, saved with the policy (SB3's own bound is LOG_STD_MAX)
        self.register_buffer("log_std_bound", torch.tensor(float(LOG_STD_MAX)))
        self._init_recipe(recipe)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        state_dict.setdefault(prefix + "log_std_bound", self.log_std_bound.clone())  # saved before the recipe
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    @property
    def controller(self) -> PKController:
        return self.controller_prior.controller

    def get_action_dist_params(self, obs):
        mean, log_std, kwargs = super().get_action_dist_params(obs)
        return mean + self._bound_prior(self.controller_prior(obs)), log_std.clamp(max=self.log_std_bound), kwargs

    def residual(self, obs: torch.Tensor) -> torch.Tensor:
        """δμ, pre-tanh in SB3's rescaled units."""
        return self.mu(self.latent_pi(self.extract_features(obs, self.features_extractor)))

    def residual_parameters(self) -> list[nn.Parameter]:
        return list(self.mu.parameters())

    @torch.no_grad()
    def set_std(self, std: float) -> None:
        """σ (pre-tanh, rescaled units) `std` in every state and its upper bound, as
        :meth:`pkpaper.networks.SquashedGaussianActor.set_std`."""
        nn.init.zeros_(self.log_std.weight)
        nn.init.constant_(self.log_std.bias, math.log(std))
        self.log_std_bound.fill_(math.log(std))


class PKTD3Actor(_SB3RecipeHooks, TD3Actor):
    """SB3's TD3 actor a = tanh(δu(x) + û(x)) (rescaled); δu's last layer starts at zero; `recipe` as
    in :class:`PKSACActor`."""

    act_limit = 1.0  # SB3's critics take actions rescaled to [−1, 1]

    def __init__(self, *args, controller: PKController, recipe: Recipe | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.controller_prior = _Prior(controller, self.action_space, rescale=True)
        *_, last, squash = self.mu
        if not (isinstance(last, nn.Linear) and isinstance(squash, nn.Tanh)):
            raise TypeError("unexpected SB3 TD3 actor layout: expected a Linear layer followed by Tanh")
        _zero_(last)
        self._init_recipe(recipe)

    def residual(self, obs: torch.Tensor) -> torch.Tensor:
        """δu, pre-tanh in SB3's rescaled units."""
        return self.mu[:-1](self.extract_features(obs, self.features_extractor))

    def residual_parameters(self) -> list[nn.Parameter]:
        return list(self.mu.parameters())

    @property
    def controller(self) -> PKController:
        return self.controller_prior.controller

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        features = self.extract_features(obs, self.features_extractor)
        return torch.tanh(self.mu[:-1](features) + self._bound_prior(self.controller_prior(obs)))


class _PKOffPolicyMixin:
    """What SB3's SAC and TD3 policies need to build PK actors: the controller kept for
    ``make_actor`` (every actor, TD3's target included, gets its own copy) and saved with the policy."""

    actor_class: type

    def __init__(self, *args, controller: PKController, recipe: Recipe | None = None, **kwargs):
        _controller_before_init(self, controller)
        object.__setattr__(self, "_pk_recipe", recipe)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        # the recipe's parameter groups (ψ or δu frozen by an ablation) instead of all the actor's
        self.actor.optimizer = self.optimizer_class(self.actor.parameter_groups(lr_schedule(1)), lr=lr_schedule(1),
                                                    **self.optimizer_kwargs)

    def make_actor(self, features_extractor=None):
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return self.actor_class(**actor_kwargs, controller=self._pk_template, recipe=self._pk_recipe).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "controller": self._pk_template, "recipe": self._pk_recipe}


class PKSACPolicy(_PKOffPolicyMixin, SACPolicy):
    """SB3 SAC policy whose actor is :class:`PKSACActor`; pass ``policy_kwargs={"controller": …}``."""

    actor_class = PKSACActor


class PKTD3Policy(_PKOffPolicyMixin, TD3Policy):
    """SB3 TD3 policy whose actor and target actor are :class:`PKTD3Actor`\\ s (each with its own ψ)."""

    actor_class = PKTD3Actor


class PKActorCriticPolicy(_SB3RecipeHooks, ActorCriticPolicy):
    """SB3 policy for PPO/A2C with Gaussian mean û(x) + δμ(x) (unsquashed, environment units) and
    SB3's state-independent log σ; δμ's ``action_net`` starts at zero. Box actions, no gSDE. `recipe`
    is used by :class:`PKPPO`, ignored by SB3's ``PPO`` and ``A2C``."""

    _MEAN_IN_ACTION_UNITS = True

    def __init__(self, observation_space, action_space, lr_schedule, *args, controller: PKController,
                 recipe: Recipe | None = None, **kwargs):
        _controller_before_init(self, controller)
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("PKActorCriticPolicy needs a Box action space and use_sde=False")
        self.controller_prior = _Prior(controller, action_space, rescale=False)
        _zero_(self.action_net)
        self._init_recipe(recipe)
        # _build made the optimiser before the controller existed: remake it so that it trains ψ too
        # (in the recipe's parameter groups: ψ or δu frozen by an ablation, ψ's own learning rate)
        self.optimizer = self.optimizer_class(self.parameter_groups(lr_schedule(1)), lr=lr_schedule(1),
                                              **self.optimizer_kwargs)

    @property
    def controller(self) -> PKController:
        return self.controller_prior.controller

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "controller": self._pk_template, "recipe": self.recipe}

    def residual(self, obs: torch.Tensor) -> torch.Tensor:
        """δμ in environment action units."""
        return self.action_net(self._latents(obs)[0])

    def residual_parameters(self) -> list[nn.Parameter]:
        return list(self.action_net.parameters())

    @torch.no_grad()
    def set_std(self, std: float) -> None:
        """Start σ at `std` (environment units), to be learned from there."""
        self.log_std.fill_(math.log(std))

    def _latents(self, obs) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.extract_features(obs)
        if self.share_features_extractor:
            return self.mlp_extractor(features)
        pi_features, vf_features = features
        return self.mlp_extractor.forward_actor(pi_features), self.mlp_extractor.forward_critic(vf_features)

    def _distribution(self, obs, latent_pi: torch.Tensor) -> DiagGaussianDistribution:
        return self.action_dist.proba_distribution(self.action_net(latent_pi) + self._bound_prior(self.controller_prior(obs)),
                                                  self.log_std)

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


# ---------------------------------------------------------------------------------------------
# SB3's algorithms with the recipe


class _Transitions(BaseCallback):
    """Keeps every step's (obs, action sent to the environment, next obs) of an on-policy rollout,
    the terminal observation where an episode ended, for the recipe's fit of ψ."""

    def __init__(self):
        super().__init__()
        self.kept: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def _on_step(self) -> bool:
        next_obs = np.array(self.locals["new_obs"], copy=True)
        for i, (done, info) in enumerate(zip(self.locals["dones"], self.locals["infos"])):
            if done and info.get("terminal_observation") is not None:
                next_obs[i] = info["terminal_observation"]
        self.kept.append((self.locals["obs_tensor"].cpu().numpy(), np.asarray(self.locals["clipped_actions"]),
                          next_obs))
        return True

    def take(self) -> dict[str, torch.Tensor] | None:
        """The kept transitions as one batch (and forget them), or ``None`` if there are none."""
        if not self.kept:
            return None
        batch = {key: torch.as_tensor(np.concatenate(part), dtype=torch.float32)
                 for key, part in zip(("obs", "act", "next_obs"), zip(*self.kept))}
        self.kept = []
        return batch


@contextmanager
def _replaced(obj, name: str, value):
    """`obj.name` is `value` inside the block (an instance attribute over the class's)."""
    setattr(obj, name, value)
    try:
        yield
    finally:
        delattr(obj, name)


class _PKAlgorithm:
    """What :class:`PKSAC`, :class:`PKTD3` and :class:`PKPPO` add to SB3's algorithm: the recipe of
    the policy's PK module (:mod:`pkpaper.recipe`), applied through its hooks as our agents apply it.

    ``PKSAC(env, controller=c)`` builds the default policy; ``PKSAC(PKSACPolicy, env,
    policy_kwargs={"controller": c, "recipe": r})`` is the same; every other SB3 argument is passed on."""

    default_policy: type

    def __init__(self, policy=None, env=None, *args, controller: PKController | None = None,
                 recipe: Recipe | None = None, **kwargs):
        if env is None and policy is not None and not isinstance(policy, type) and policy not in self.policy_aliases:
            policy, env = None, policy  # PKSAC(env, controller=…)
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        if controller is not None:
            policy_kwargs["controller"] = controller
        if recipe is not None:
            policy_kwargs["recipe"] = recipe
        self.exploration_calibration: dict | None = None
        super().__init__(policy or self.default_policy, env, *args, policy_kwargs=policy_kwargs or None, **kwargs)

    @property
    def pk_module(self):
        """The module whose hooks carry the recipe: the actor (SAC, TD3) or the whole policy (PPO)."""
        return self.policy

    def _update_learning_rate(self, optimizers) -> None:
        """SB3's schedule sets every parameter group's rate (``update_learning_rate``); then ψ's own group, which the
        PK module's optimiser has with ``psi_lr_scale`` ≠ 1 (:meth:`~pkpaper.recipe.RecipeHooks.parameter_groups`),
        gets that multiple of the scheduled rate."""
        super()._update_learning_rate(optimizers)
        module = self.pk_module
        if module.recipe.psi_lr_scale != 1:
            rate = self.lr_schedule(self._current_progress_remaining)
            psi = {id(p) for p in module.prior.parameters()}
            for group in module.optimizer.param_groups:
                if {id(p) for p in group["params"]} <= psi:
                    group["lr"] = module.recipe.psi_lr_scale * rate

    def learn(self, total_timesteps: int, callback=None, **kwargs):
        """SB3's ``learn``, after the recipe's exploration calibration on the first call (a loaded
        model keeps the one it was saved with)."""
        if self.exploration_calibration is None:
            self._calibrate_exploration()
        return super().learn(total_timesteps, callback=callback, **kwargs)

    def _calibrate_exploration(self) -> None:
        # a fresh copy of the training environment, without SB3's Monitor (which gymnasium cannot remake)
        spec = self.env.get_attr("spec", [0])[0]
        if spec is None:
            raise ValueError("the recipe's exploration calibration needs an environment made by gymnasium.make")
        env = gym.make(dataclasses.replace(spec, additional_wrappers=()))
        try:
            result = self.pk_module.calibrate_exploration(lambda obs: self.predict(obs, deterministic=True)[0], env,
                                                          self.seed or 0)
        finally:
            env.close()
        if result is not None:
            self._set_exploration(result)
            # SB3 saves attributes as JSON, whose keys are strings: the same form before and after a load
            self.exploration_calibration = {**result, "returns": {str(k): v for k, v in result["returns"].items()}}


class _PKOffPolicyAlgorithm(_PKAlgorithm):
    """SAC's and TD3's training step with the recipe: each sampled batch is handed to ``fit_model``
    (actions in environment units), and the actor step adds ``regularizer(obs, mean |Q|, critic)``'s
    gradient to SB3's actor loss, unless ``trains`` holds the actor during a critic warm-up."""

    recipe_updates = 0
    """Batches sampled so far: the update count that the recipe's ``trains`` (critic warm-up) reads."""

    @property
    def pk_module(self):
        return self.actor

    def _q_for_actor_loss(self) -> tuple[str, callable]:
        """The critic method SB3's actor loss calls, and Q(obs, a) of shape (B,) from its output."""
        raise NotImplementedError

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        actor, critic = self.actor, self.critic
        low, high = (torch.as_tensor(b, dtype=torch.float32) for b in (self.action_space.low, self.action_space.high))
        method, q_of = self._q_for_actor_loss()
        sample, critic_call, actor_step = self.replay_buffer.sample, getattr(critic, method), actor.optimizer.step
        seen = {}

        def sample_and_fit(*args, **kwargs):
            data = sample(*args, **kwargs)
            seen.update(obs=data.observations, updates=self.recipe_updates)
            self.recipe_updates += 1
            actor.fit_model({"obs": data.observations, "act": low + (data.actions + 1) * (high - low) / 2,
                             "next_obs": data.next_observations})
            return data

        def critic_and_keep(*args, **kwargs):
            out = critic_call(*args, **kwargs)
            seen["q"] = q_of(out).detach()
            return out

        def step_with_recipe(*args, **kwargs):
            obs = seen["obs"]
            penalty = actor.regularizer(obs, seen["q"].abs().mean(), lambda act: q_of(critic_call(obs, act)))
            if penalty is not None:
                penalty.backward()
            if actor.trains(seen["updates"]):
                actor_step(*args, **kwargs)

        with (_replaced(self.replay_buffer, "sample", sample_and_fit), _replaced(critic, method, critic_and_keep),
              _replaced(actor.optimizer, "step", step_with_recipe)):
            super().train(gradient_steps, batch_size)


class PKSAC(_PKOffPolicyAlgorithm, SAC):
    """SB3's SAC with the PK recipe (:class:`_PKAlgorithm`); the calibrated σ is the actor's σ in
    every state and its upper bound (:meth:`PKSACActor.set_std`)."""

    default_policy = PKSACPolicy

    def _q_for_actor_loss(self):
        return "forward", lambda values: torch.min(torch.cat(values, dim=1), dim=1).values

    def _set_exploration(self, result: dict) -> None:
        self.actor.set_std(result["fraction"])


class PKTD3(_PKOffPolicyAlgorithm, TD3):
    """SB3's TD3 with the PK recipe (:class:`_PKAlgorithm`); the calibrated σ becomes its Gaussian
    action noise (SB3 adds it to the rescaled action)."""

    default_policy = PKTD3Policy

    def _q_for_actor_loss(self):
        return "q1_forward", lambda value: value.squeeze(-1)

    def _set_exploration(self, result: dict) -> None:
        dim = self.action_space.shape[0]
        self.action_noise = NormalActionNoise(np.zeros(dim), np.full(dim, result["fraction"]))
        # the calibration's measurements are buffers, which SB3's polyak update does not carry to the target
        self.actor_target.load_state_dict(self.actor.state_dict())


class PKPPO(_PKAlgorithm, PPO):
    """SB3's PPO with the PK recipe (:class:`_PKAlgorithm`): each minibatch's policy step adds
    ``regularizer(obs, mean |Â|)``'s gradient (Â normalised as SB3 normalises it), each rollout's
    transitions go to ``fit_model``, and the calibrated σ is the policy's initial σ."""

    default_policy = PKActorCriticPolicy

    def learn(self, total_timesteps: int, callback=None, **kwargs):
        self._transitions = _Transitions()
        callbacks = [c for c in (callback if isinstance(callback, list) else [callback]) if c is not None]
        return super().learn(total_timesteps, callback=[*callbacks, self._transitions], **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_transitions"]

    def _set_exploration(self, result: dict) -> None:
        self.policy.set_std(result["sigma"])

    def train(self) -> None:
        policy = self.policy
        batch = self._transitions.take()
        if batch is not None:
            policy.fit_model(batch)
        get, policy_step = self.rollout_buffer.get, policy.optimizer.step
        seen = {}

        def get_and_keep(*args, **kwargs):
            for data in get(*args, **kwargs):
                seen["data"] = data
                yield data

        def step_with_recipe(*args, **kwargs):
            data = seen["data"]
            advantages = data.advantages
            if self.normalize_advantage and len(advantages) > 1:
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
            penalty = policy.regularizer(data.observations, advantages.abs().mean())
            if penalty is not None:
                penalty.backward()
            policy_step(*args, **kwargs)

        with _replaced(self.rollout_buffer, "get", get_and_keep), _replaced(policy.optimizer, "step", step_with_recipe):
            super().train()


# ---------------------------------------------------------------------------------------------
# SB3's SAC and TD3 in this package's runs (pkpaper.runner: algorithms ``sb3-sac``, ``sb3-td3`` and their ``pk-`` forms)


@dataclasses.dataclass
class SB3TD3Config:
    """The arguments of SB3's TD3 that a :class:`~pkpaper.runner.Job` may set, at SB3's defaults; every
    other one keeps SB3's default too (no action noise, for one)."""

    learning_starts: int = 100
    """Steps of uniform random actions before the first update (SB3's default; PK jobs default to 0,
    as our agents' ``start_steps``)."""
    learning_rate: float = 1e-3
    """Adam's learning rate of the actor and the critics."""
    batch_size: int = 256
    """Transitions per gradient update."""
    train_freq: int = 1
    """Environment steps between update phases."""
    gradient_steps: int = 1
    """Gradient updates per update phase (Spinning Up's schedule: 50 and 50)."""

    def __post_init__(self):
        name = type(self).__name__
        if self.learning_starts < 0:
            raise ValueError(f"{name}.learning_starts must be ≥ 0, got {self.learning_starts}")
        if not self.learning_rate > 0:
            raise ValueError(f"{name}.learning_rate must be > 0, got {self.learning_rate}")
        for field in ("batch_size", "train_freq", "gradient_steps"):
            if getattr(self, field) < 1:
                raise ValueError(f"{name}.{field} must be ≥ 1, got {getattr(self, field)}")


@dataclasses.dataclass
class SB3SACConfig(SB3TD3Config):
    """The arguments of SB3's SAC that a :class:`~pkpaper.runner.Job` may set, at SB3's defaults."""

    learning_rate: float = 3e-4
    """Adam's learning rate of the actor, the critics and the entropy coefficient."""
    ent_coef: str | float = "auto"
    """The entropy coefficient α: ``"auto"`` (SB3's default: tuned towards the target entropy −dim A) or
    a fixed value (Spinning Up's: 0.2)."""

    def __post_init__(self):
        super().__post_init__()
        if not (self.ent_coef == "auto" or (isinstance(self.ent_coef, (int, float)) and self.ent_coef > 0)):
            raise ValueError(f"SB3SACConfig.ent_coef must be 'auto' or a positive number, got {self.ent_coef!r}")


class SB3Agent:
    """An SB3 model behind the interface :mod:`pkpaper.runner` and :class:`~pkpaper.agents.common.RunLog`
    ask of an agent: ``act``, ``config``, ``actor`` (the module whose state is saved) and
    ``exploration_calibration``."""

    def __init__(self, model, config: SB3TD3Config):
        self.model, self.config = model, config

    @classmethod
    def sac(cls, env: gym.Env, config: SB3SACConfig, seed: int, controller: PKController | None = None,
            recipe: Recipe | None = None) -> SB3Agent:
        """SB3's SAC with its MLP policy, or with the PK actor of `controller`: :class:`PKSAC` with
        `recipe` (:data:`~pkpaper.recipe.PAPER_AS_PRINTED`: SB3's SAC with :class:`PKSACPolicy` as printed)."""
        if controller is None:
            return cls(SAC("MlpPolicy", env, seed=seed, **dataclasses.asdict(config)), config)
        return cls(PKSAC(env, controller=controller, recipe=recipe, seed=seed, **dataclasses.asdict(config)), config)

    @classmethod
    def td3(cls, env: gym.Env, config: SB3TD3Config, seed: int, controller: PKController | None = None,
            recipe: Recipe | None = None) -> SB3Agent:
        """SB3's TD3 with its MLP policy, or :class:`PKTD3` with the PK actor of `controller` and `recipe`."""
        if controller is None:
            return cls(TD3("MlpPolicy", env, seed=seed, **dataclasses.asdict(config)), config)
        return cls(PKTD3(env, controller=controller, recipe=recipe, seed=seed, **dataclasses.asdict(config)), config)

    @property
    def actor(self) -> nn.Module:
        return self.model.policy

    @property
    def exploration_calibration(self) -> dict | None:
        return getattr(self.model, "exploration_calibration", None)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        return self.model.predict(obs, deterministic=deterministic)[0]


class _RunLogging(BaseCallback):
    """Feeds SB3's training into a :class:`~pkpaper.agents.common.RunLog`: each finished episode
    (from SB3's ``Monitor``) and an evaluation every `eval_every` steps."""

    def __init__(self, log, eval_every: int, progress):
        super().__init__()
        self.log, self.eval_every, self.progress = log, eval_every, progress

    def _on_step(self) -> bool:
        step = self.num_timesteps
        for info in self.locals["infos"]:
            if "episode" in info:
                self.log.episode(step, float(info["episode"]["r"]), int(info["episode"]["l"]))
        if step % self.eval_every == 0:
            self.log.evaluate(step)
        self.progress.update(1)
        return True


def train_sb3(agent: SB3Agent, env: gym.Env, eval_env: gym.Env, total_steps: int, seed: int, eval_every: int = 1000,
              eval_episodes: int = 5, psi=None, progress: bool = True):
    """Run `agent`'s SB3 model for `total_steps` environment steps on the environment it was built on
    (`env`; SB3 wraps its own copy) and return the tidy log of :class:`~pkpaper.agents.common.RunLog`,
    with the evaluations of :func:`~pkpaper.agents.off_policy.train_off_policy`: at step 0 (after a
    :class:`PKSAC`'s calibration) and every `eval_every` steps on `eval_env`."""
    from tqdm.auto import tqdm

    from pkpaper.agents.common import RunLog

    model = agent.model
    if isinstance(model, _PKAlgorithm) and model.exploration_calibration is None:
        model._calibrate_exploration()  # before the evaluation at step 0, as our agents calibrate
    log = RunLog(agent, eval_env, eval_episodes, seed, psi)
    log.evaluate(0)
    # a logger without outputs: SB3's default (utils.configure_logger) makes an empty SB3-<date> folder per learn()
    model.set_logger(Logger(folder=None, output_formats=[]))
    with tqdm(total=total_steps, disable=not progress, desc=type(model).__name__, mininterval=1.0) as bar:
        model.learn(total_steps, callback=_RunLogging(log, eval_every, bar))
    return log.frame()
