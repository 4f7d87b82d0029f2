"""The interaction loop shared by the off-policy agents (SAC, TD3), Spinning Up style.

An agent provides ``act(obs, deterministic) -> action`` (numpy, inside the action box),
``update(batch) -> dict`` and ``config``, an :class:`OffPolicyConfig`. The loop owns the environment, the replay
buffer and the log; it knows nothing of the agent's networks, so an MLP actor and a PK actor run
through exactly the same code.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from pkpaper.agents.replay import ReplayBuffer


@dataclass
class OffPolicyConfig:
    """Hyperparameters common to SAC and TD3 (Spinning Up defaults)."""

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


def evaluate_policy(act: Callable[[np.ndarray], np.ndarray], env: gym.Env, episodes: int, seed: int) -> float:
    """Mean undiscounted return of `act` over `episodes` episodes reset with seeds seed, seed + 1, …"""
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def train_off_policy(agent, env: gym.Env, eval_env: gym.Env, total_steps: int, seed: int, eval_every: int = 1000,
                     eval_episodes: int = 5, psi: Callable[[], dict] | None = None, progress: bool = True) -> pd.DataFrame:
    """Run `agent` for `total_steps` environment steps; return the tidy log.

    The first ``config.start_steps`` actions are uniform random (Spinning Up's warm-up; 0 for PK
    agents, whose point is to act well from the first step). Every ``update_every`` steps after
    ``update_after``, ``update_every`` gradient updates are made. A deterministic evaluation runs
    at step 0 and every `eval_every` steps on `eval_env` (seeded apart from the training env).

    Log rows: ``step``, ``kind`` ("train" per finished episode, "eval" per evaluation),
    ``return``, ``length``, ``wall_time`` and, if `psi` is given, its values as ``psi_<name>``.
    """
    config = agent.config
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    buffer = ReplayBuffer(env.observation_space.shape[0], env.action_space.shape[0], min(config.buffer_size, total_steps))
    rows: list[dict] = []
    start = time.perf_counter()

    def log(step: int, kind: str, ret: float, length: int | None) -> None:
        row = {"step": step, "kind": kind, "return": ret, "length": length, "wall_time": time.perf_counter() - start}
        if psi is not None:
            row.update({f"psi_{k}": v for k, v in psi().items()})
        rows.append(row)

    def deterministic(obs):
        return agent.act(obs, deterministic=True)

    log(0, "eval", evaluate_policy(deterministic, eval_env, eval_episodes, seed + 10_000), None)
    obs, _ = env.reset(seed=seed)
    episode_return, episode_length = 0.0, 0
    for step in tqdm(range(1, total_steps + 1), disable=not progress, desc=type(agent).__name__, mininterval=1.0):
        action = env.action_space.sample() if step <= config.start_steps else agent.act(obs, deterministic=False)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.store(obs, action, reward, next_obs, terminated)
        episode_return += float(reward)
        episode_length += 1
        obs = next_obs
        if terminated or truncated:
            log(step, "train", episode_return, episode_length)
            obs, _ = env.reset()
            episode_return, episode_length = 0.0, 0
        if step >= config.update_after and step % config.update_every == 0:
            for _ in range(config.update_every):
                agent.update(buffer.sample(config.batch_size, rng))
        if step % eval_every == 0:
            log(step, "eval", evaluate_policy(deterministic, eval_env, eval_episodes, seed + 10_000), None)
    return pd.DataFrame(rows)


def seed_everything(seed: int) -> None:
    """Seed torch's and numpy's global generators (the loop seeds its own and the env's)."""
    torch.manual_seed(seed)
    np.random.seed(seed)
