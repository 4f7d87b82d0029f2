"""CartPole with a continuous force (paper §V-A), on gymnasium's own CartPole-v1 dynamics."""

from __future__ import annotations

import numpy as np
from gymnasium import Env, spaces
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

FORCE_SCALE = 10.0
"""Newtons per unit action: gymnasium's ``force_mag``."""


class CartPoleContinuousEnv(Env):
    """gymnasium CartPole-v1 with action a ∈ [−1, 1] and force = 10 N · clip(a, −1, 1).

    Everything else is gymnasium's ``CartPoleEnv`` unchanged, which this environment drives: masses
    1.0 and 0.1 kg, half-length 0.5 m, τ = 0.02 s explicit Euler, the alive bonus of 1 per step,
    termination at |x| > 2.4 or |θ| > 12°, reset U(±0.05); the 500-step limit comes from the
    registration. The magnitude of the force is passed by setting the inner environment's
    ``force_mag`` before a step with the matching discrete action, so a = ±1 reproduces
    CartPole-v1's actions 1 and 0 bit for bit.
    """

    metadata = CartPoleEnv.metadata

    def __init__(self, render_mode: str | None = None):
        self._cartpole = CartPoleEnv(render_mode=render_mode)
        self.render_mode = render_mode
        self.observation_space = self._cartpole.observation_space
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self._cartpole.reset(seed=seed, options=options)

    def step(self, action):
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        if not np.isfinite(a):
            raise ValueError(f"CartPoleContinuous received a non-finite action {action!r}")
        self._cartpole.force_mag = FORCE_SCALE * abs(a)
        return self._cartpole.step(1 if a >= 0 else 0)

    def render(self):
        return self._cartpole.render()

    def close(self):
        self._cartpole.close()
