"""What VPG and PPO share (Spinning Up's ``vpg.py``/``ppo.py``): the epoch buffer with GAE-λ,
the value-function fit and the interaction loop.

An on-policy agent is an :class:`OnPolicyAgent`: a Gaussian actor (the default MLP
:class:`~pkpaper.networks.GaussianActor` or a :class:`~pkpaper.pk.PKGaussianActor`), a value
critic, and an :meth:`OnPolicyAgent.update_policy` that each algorithm defines. Nothing else
changes between "PG" and "PK-PG".

Actions: the Gaussian is unbounded (Spinning Up's convention); the environment receives the
sample clipped to its action box, while the buffer keeps the sample itself so that the stored
log-probabilities are those of the actions the policy drew.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pandas as pd
import scipy.signal
import torch
from torch import nn
from tqdm.auto import tqdm

from pkpaper.agents.common import COUNT, LAYERS, POSITIVE, UNIT, RunLog, adam, initial_exploration, validate
from pkpaper.agents.guard import GuardConfig, deployment_guard
from pkpaper.networks import GaussianActor, VCritic


@dataclass
class OnPolicyConfig(GuardConfig):
    """Hyperparameters common to VPG and PPO (Spinning Up defaults), and the deployment guard's."""

    gamma: float = 0.99
    """Discount factor."""
    lam: float = 0.97
    """λ of generalised advantage estimation."""
    steps_per_epoch: int = 4000
    """Environment steps collected between two updates."""
    pi_lr: float = 3e-4
    """Adam learning rate of the policy."""
    vf_lr: float = 1e-3
    """Adam learning rate of the value function."""
    train_v_iters: int = 80
    """Full-batch gradient steps on the value function per epoch."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer sizes (tanh) of the value function and of the default MLP actor."""

    def __post_init__(self):
        super().__post_init__()
        validate(self, gamma=UNIT, lam=UNIT, steps_per_epoch=COUNT, pi_lr=POSITIVE, vf_lr=POSITIVE,
                 train_v_iters=COUNT, hidden=LAYERS)


def discounted_cumsum(x: np.ndarray, discount: float) -> np.ndarray:
    """y[t] = Σ_k discount^k x[t + k]."""
    return scipy.signal.lfilter([1], [1, -discount], x[::-1])[::-1]


class RolloutBuffer:
    """One epoch of experience; :meth:`finish_path` computes GAE-λ advantages and returns-to-go.

    A path cut by a time limit or by the end of the epoch is bootstrapped with V of its last
    observation; a terminated path with 0.
    """

    def __init__(self, obs_dim: int, act_dim: int, size: int, gamma: float, lam: float):
        self.obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.act = np.zeros((size, act_dim), dtype=np.float32)
        self.applied = np.zeros((size, act_dim), dtype=np.float32)
        self.next_obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.rew = np.zeros(size, dtype=np.float32)
        self.val = np.zeros(size, dtype=np.float32)
        self.logp = np.zeros(size, dtype=np.float32)
        self.adv = np.zeros(size, dtype=np.float32)
        self.ret = np.zeros(size, dtype=np.float32)
        self.gamma, self.lam = gamma, lam
        self.pointer, self.path_start, self.capacity = 0, 0, size

    def store(self, obs, act, rew: float, val: float, logp: float, applied, next_obs) -> None:
        """One step: `act` the policy's sample, `applied` the action the environment received (clipped)."""
        i = self.pointer
        self.obs[i], self.act[i], self.rew[i], self.val[i], self.logp[i] = obs, act, rew, val, logp
        self.applied[i], self.next_obs[i] = applied, next_obs
        self.pointer += 1

    def finish_path(self, last_val: float) -> None:
        path = slice(self.path_start, self.pointer)
        rews = np.append(self.rew[path], last_val)
        vals = np.append(self.val[path], last_val)
        deltas = rews[:-1] + self.gamma * vals[1:] - vals[:-1]
        self.adv[path] = discounted_cumsum(deltas, self.gamma * self.lam)
        self.ret[path] = discounted_cumsum(rews, self.gamma)[:-1]
        self.path_start = self.pointer

    def get(self) -> dict[str, torch.Tensor]:
        """The epoch's data with advantages normalised to zero mean and unit std, and its transitions
        (``applied`` the actions the environment received, ``next_obs``); empties the buffer."""
        if self.pointer != self.capacity:
            raise RuntimeError(f"the epoch buffer holds {self.pointer} of {self.capacity} steps")
        self.pointer, self.path_start = 0, 0
        adv = (self.adv - self.adv.mean()) / (self.adv.std() + 1e-8)
        data = {"obs": self.obs, "act": self.act, "ret": self.ret, "adv": adv, "logp": self.logp,
                "applied": self.applied, "next_obs": self.next_obs}
        return {k: torch.as_tensor(v.copy()) for k, v in data.items()}


class OnPolicyAgent:
    """Actor, value critic and their optimisers; subclasses implement :meth:`update_policy`.

    Args:
        obs_dim, act_dim: observation and action dimensions.
        act_low, act_high: the environment's action box (acting clips to it).
        config: hyperparameters.
        actor: the policy, obeying the :class:`~pkpaper.networks.GaussianActor` contract;
            default a plain MLP Gaussian actor. Its :class:`~pkpaper.networks.ActorHooks` add to
            the policy loss and set the optimiser's parameter groups.
    """

    def __init__(self, obs_dim: int, act_dim: int, act_low, act_high, config: OnPolicyConfig,
                 actor: nn.Module | None = None):
        self.config = config
        self.actor = actor if actor is not None else GaussianActor(obs_dim, act_dim, config.hidden)
        self.critic = VCritic(obs_dim, config.hidden)
        self.pi_optimizer = adam(self.actor.parameter_groups(config.pi_lr))
        self.vf_optimizer = adam(self.critic.parameters(), config.vf_lr)
        self.act_low = np.asarray(act_low, dtype=np.float32)
        self.act_high = np.asarray(act_high, dtype=np.float32)

    def step(self, obs: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Sample an action; return (sample, V(obs), log π(sample | obs))."""
        with torch.no_grad():
            o = torch.as_tensor(obs, dtype=torch.float32)
            dist = self.actor.distribution(o)
            a = dist.sample()
            return a.numpy(), float(self.critic(o)), float(self.actor.log_prob(dist, a))

    def diagnostics(self, obs: torch.Tensor) -> dict[str, float]:
        """The actor's :meth:`~pkpaper.networks.GaussianActor.diagnostics`."""
        return self.actor.diagnostics(obs)

    def set_exploration(self, sigma: float) -> None:
        """Start the policy's σ at `sigma` (action units)."""
        self.actor.set_std(sigma)

    def policy_loss(self, loss_pi: torch.Tensor, data: dict[str, torch.Tensor]) -> torch.Tensor:
        """`loss_pi` plus the actor's regulariser, relative to the batch's mean |Â|."""
        penalty = self.actor.regularizer(data["obs"], data["adv"].abs().mean())
        return loss_pi if penalty is None else loss_pi + penalty

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The action sent to the environment: the mean (deterministic) or a sample, clipped to the box."""
        with torch.no_grad():
            o = torch.as_tensor(obs, dtype=torch.float32)
            a = self.actor.mean(o) if deterministic else self.actor.distribution(o).sample()
        return np.clip(a.numpy(), self.act_low, self.act_high)

    def value(self, obs: np.ndarray) -> float:
        with torch.no_grad():
            return float(self.critic(torch.as_tensor(obs, dtype=torch.float32)))

    def update_policy(self, data: dict[str, torch.Tensor]) -> dict[str, float]:
        raise NotImplementedError

    def update_value(self, data: dict[str, torch.Tensor]) -> float:
        """`train_v_iters` full-batch steps of mean squared error to the returns-to-go."""
        for _ in range(self.config.train_v_iters):
            loss_v = ((self.critic(data["obs"]) - data["ret"]) ** 2).mean()
            self.vf_optimizer.zero_grad()
            loss_v.backward()
            self.vf_optimizer.step()
        return float(loss_v.detach())

    def update(self, data: dict[str, torch.Tensor]) -> dict[str, float]:
        info = self.update_policy(data)
        info["loss_v"] = self.update_value(data)
        fit = self.actor.fit_model({"obs": data["obs"], "act": data["applied"], "next_obs": data["next_obs"]})
        if fit is not None:
            info["loss_fit"] = fit
        return info


def train_on_policy(agent: OnPolicyAgent, env: gym.Env, eval_env: gym.Env, total_steps: int, seed: int,
                    eval_every: int = 4000, eval_episodes: int = 5, psi: Callable[[], dict] | None = None,
                    progress: bool = True) -> pd.DataFrame:
    """Run `agent` for `total_steps` environment steps (whole epochs are completed); return the tidy log.

    A PK agent's initial σ is first set as in :func:`~pkpaper.agents.off_policy.train_off_policy`.
    Each epoch collects ``config.steps_per_epoch`` steps with the current stochastic policy, then
    updates the policy and the value function once. A deterministic evaluation (the mean action)
    runs at step 0 and at every multiple of `eval_every`, as in
    :func:`~pkpaper.agents.off_policy.train_off_policy`; the log has the same columns. A deployment guard
    (``config.guard_every``) tests the actor after the update of every epoch that ends on a multiple of
    ``guard_every``, otherwise as in :func:`~pkpaper.agents.off_policy.train_off_policy`.
    """
    config = agent.config
    env.action_space.seed(seed)
    epoch_steps = config.steps_per_epoch
    buffer = RolloutBuffer(env.observation_space.shape[0], env.action_space.shape[0], epoch_steps, config.gamma, config.lam)
    initial_exploration(agent, eval_env, seed)
    guard = deployment_guard(agent, env, seed)
    log = RunLog(guard or agent, eval_env, eval_episodes, seed, psi)
    log.evaluate(0)
    obs, _ = env.reset(seed=seed)
    episode_return, episode_length = 0.0, 0
    epochs = -(-total_steps // epoch_steps)
    for step in tqdm(range(1, epochs * epoch_steps + 1), disable=not progress, desc=type(agent).__name__, mininterval=1.0):
        sample, value, logp = agent.step(obs)
        applied = np.clip(sample, agent.act_low, agent.act_high)
        next_obs, reward, terminated, truncated, _ = env.step(applied)
        buffer.store(obs, sample, reward, value, logp, applied, next_obs)
        episode_return += float(reward)
        episode_length += 1
        obs = next_obs
        epoch_end = step % epoch_steps == 0
        if terminated or truncated or epoch_end:
            buffer.finish_path(0.0 if terminated else agent.value(obs))
            if terminated or truncated:
                log.episode(step, episode_return, episode_length)
                obs, _ = env.reset()
                episode_return, episode_length = 0.0, 0
        if epoch_end:
            agent.update(buffer.get())
            if guard is not None and step % config.guard_every == 0:
                guard.test(step)
        if step % eval_every == 0:
            log.evaluate(step)
    if guard is not None:
        agent.deployed_actor = guard.actor
    return log.frame()
