"""FIFO replay buffer for off-policy agents (SAC, TD3)."""

from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    """Stores (obs, act, rew, next_obs, done) with `done` = *terminated* only.

    A truncated episode (time limit) is stored with done = 0, so its last transition is
    bootstrapped from the next observation; a terminated one is not. `act` is the action actually
    sent to the environment.
    """

    def __init__(self, obs_dim: int, act_dim: int, size: int):
        self.obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((size, obs_dim), dtype=np.float32)
        self.act = np.zeros((size, act_dim), dtype=np.float32)
        self.rew = np.zeros(size, dtype=np.float32)
        self.done = np.zeros(size, dtype=np.float32)
        self.pointer, self.size, self.capacity = 0, 0, size

    def store(self, obs, act, rew: float, next_obs, terminated: bool) -> None:
        i = self.pointer
        self.obs[i], self.act[i], self.rew[i], self.next_obs[i], self.done[i] = obs, act, rew, next_obs, float(terminated)
        self.pointer = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        index = rng.integers(0, self.size, size=batch_size)
        return {k: torch.as_tensor(getattr(self, k)[index]) for k in ("obs", "act", "rew", "next_obs", "done")}
