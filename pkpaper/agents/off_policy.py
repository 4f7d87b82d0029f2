"""The interaction loop shared by the off-policy agents (SAC, TD3), Spinning Up style.

An agent provides ``act(obs, deterministic) -> action`` (numpy, inside the action box),
``update(batch) -> dict`` and ``config``, an :class:`OffPolicyConfig`. The loop owns the environment, the replay
buffer and the log; it knows nothing of the agent's networks, so an MLP actor and a PK actor run
through exactly the same code.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from pkpaper.agents.common import COUNT, LAYERS, POSITIVE, STEPS, UNIT, RunLog, initial_exploration, validate
from pkpaper.agents.guard import GuardConfig, deployment_guard
from pkpaper.agents.replay import ReplayBuffer


@dataclass
class OffPolicyConfig(GuardConfig):
    """Hyperparameters common to SAC and TD3 (Spinning Up defaults), and the deployment guard's."""

    gamma: float = 0.99
    """Discount factor."""
    polyak: float = 0.995
    """Target networks: θ_targ ← polyak θ_targ + (1 − polyak) θ."""
    lr: float = 1e-3
    """Adam learning rate of the actor and of the critics."""
    batch_size: int = 100
    """Minibatch size of each gradient update."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (transitions)."""
    start_steps: int = 10_000
    """Steps of uniform random actions before the policy acts. Set 0 for PK agents: random
    warm-up throws away the prior the PK module brings."""
    update_after: int = 1000
    """Environment steps collected before the first update."""
    update_every: int = 50
    """Steps between update phases; each phase makes this many updates (ratio 1)."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of the critics (and of the default MLP actor)."""
    cut_at_horizon: bool = False
    """Cut training episodes at the discount's horizon, 1/(1 − gamma) steps rounded (a truncation: the critics
    bootstrap through the cut, so the values they learn are those of the uncut task), so that a policy that rarely
    fails still starts many episodes, and the replay data hold many initial states; evaluation episodes are never
    cut."""

    def __post_init__(self):
        super().__post_init__()
        validate(self, gamma=UNIT, polyak=UNIT, lr=POSITIVE, batch_size=COUNT, buffer_size=COUNT, start_steps=STEPS,
                 update_after=STEPS, update_every=COUNT, hidden=LAYERS)

    @property
    def episode_cut(self) -> int | None:
        """The training episodes' length limit of ``cut_at_horizon``, 1/(1 − gamma) rounded; ``None`` without it."""
        return round(1 / (1 - self.gamma)) if self.cut_at_horizon else None


@contextmanager
def frozen(parameters: Iterable[torch.nn.Parameter]) -> Iterator[None]:
    """The critics' parameters without gradients while the actor's loss is formed (Spinning Up's
    trick: the actor step must not pay for, or touch, the critics' gradients)."""
    parameters = list(parameters)
    for p in parameters:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in parameters:
            p.requires_grad_(True)


def critic_step(agent, batch: dict[str, torch.Tensor], backup: torch.Tensor) -> dict[str, float]:
    """One step of the agent's ``q_optimizer`` on its twin critics' squared error to `backup`, then the
    actor's ``fit_model(batch)`` (:class:`~pkpaper.networks.ActorHooks`: a PK actor's fit of ψ; nothing for
    an MLP actor); returns ``{"loss_q"}`` and, when the fit stepped, ``"loss_fit"``."""
    o, a = batch["obs"], batch["act"]
    loss_q = ((agent.q1(o, a) - backup) ** 2).mean() + ((agent.q2(o, a) - backup) ** 2).mean()
    agent.q_optimizer.zero_grad()
    loss_q.backward()
    agent.q_optimizer.step()
    info = {"loss_q": float(loss_q.detach())}
    fit = agent.actor.fit_model(batch)
    if fit is not None:
        info["loss_fit"] = fit
    return info


def actor_step(actor, optimizer: torch.optim.Optimizer, loss: torch.Tensor, obs: torch.Tensor, q: torch.Tensor,
               critic: Callable[[torch.Tensor], torch.Tensor]) -> float:
    """One step of `optimizer` on the actor's `loss` plus the actor's own ``regularizer(obs, mean |q|,
    critic)`` (:class:`~pkpaper.networks.ActorHooks`: a PK actor's recipe; nothing for an MLP actor);
    returns the loss."""
    penalty = actor.regularizer(obs, q.abs().mean(), critic)
    if penalty is not None:
        loss = loss + penalty
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def train_off_policy(agent, env: gym.Env, eval_env: gym.Env, total_steps: int, seed: int, eval_every: int = 1000,
                     eval_episodes: int = 5, psi: Callable[[], dict] | None = None, progress: bool = True) -> pd.DataFrame:
    """Run `agent` for `total_steps` environment steps; return the tidy log.

    The actor may first set the agent's exploration scale on `eval_env`
    (:func:`~pkpaper.agents.common.initial_exploration`; a PK actor's recipe calibrates it). The first ``config.start_steps``
    actions are uniform random (Spinning Up's warm-up; 0 for PK agents, whose point is to act well
    from the first step). Every ``update_every`` steps after
    ``update_after``, ``update_every`` gradient updates are made. A deterministic evaluation runs
    at step 0 and every `eval_every` steps on `eval_env` (seeded apart from the training env).

    With ``config.guard_every``, a :class:`~pkpaper.agents.guard.DeploymentGuard` tests the actor every
    ``guard_every`` steps from ``update_after`` on (before that step's evaluation), the evaluations play the policy it
    deploys, and at the end ``agent.deployed_actor`` is that policy's actor (the one :func:`~pkpaper.runner.run`
    saves); the training itself is the same as without it.

    Returns the tidy log of :class:`~pkpaper.agents.common.RunLog`.
    """
    config = agent.config
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    buffer = ReplayBuffer(env.observation_space.shape[0], env.action_space.shape[0], min(config.buffer_size, total_steps))
    initial_exploration(agent, eval_env, seed)
    guard = deployment_guard(agent, env, seed)
    log = RunLog(guard or agent, eval_env, eval_episodes, seed, psi)
    log.evaluate(0)
    obs, _ = env.reset(seed=seed)
    episode_return, episode_length = 0.0, 0
    cut = config.episode_cut
    for step in tqdm(range(1, total_steps + 1), disable=not progress, desc=type(agent).__name__, mininterval=1.0):
        action = env.action_space.sample() if step <= config.start_steps else agent.act(obs, deterministic=False)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.store(obs, action, reward, next_obs, terminated)
        episode_return += float(reward)
        episode_length += 1
        obs = next_obs
        if terminated or truncated or episode_length == cut:
            log.episode(step, episode_return, episode_length)
            obs, _ = env.reset()
            episode_return, episode_length = 0.0, 0
        if step >= config.update_after and step % config.update_every == 0:
            for _ in range(config.update_every):
                agent.update(buffer.sample(config.batch_size, rng))
        if guard is not None and step >= config.update_after and step % config.guard_every == 0:
            guard.test(step)
        if step % eval_every == 0:
            log.evaluate(step)
    if guard is not None:
        agent.deployed_actor = guard.actor
    return log.frame()
