"""Inverted double pendulum with the paper's quadratic reward (§V-A), on gymnasium's MuJoCo model."""

from __future__ import annotations

import numpy as np
from gymnasium.envs.mujoco.inverted_double_pendulum_v5 import InvertedDoublePendulumEnv

TIP_HEIGHT = 1.2
"""Height of the tip of the upright pendulum (two 0.6 m poles)."""


class InvertedDoublePendulumQuadraticEnv(InvertedDoublePendulumEnv):
    """gymnasium InvertedDoublePendulum-v5 without the alive bonus and with the paper's reward

        r = −(x_tip² + 2 (y_tip − 1.2)² + 10 φ̇₁² + 20 φ̇₂²),

    (x_tip, y_tip) the tip of the second pole and φ̇₁, φ̇₂ the joint velocities (φ₂ relative to the
    first pole), as in gymnasium's own reward terms.

    Horizon and termination. With r ≤ 0 and gymnasium's termination at y_tip ≤ 1, ending the
    episode early stops the cost, so falling *maximises* return and an agent learns to fall. The
    default is therefore a fixed horizon (1000 steps from the registration) with no early
    termination: a fallen pendulum keeps costing about 11.5 per step (2 · 2.4² with the tip hanging
    at −1.2), which is the scale of the paper's LQR costs (≈ −10⁴ per episode).
    ``terminate_when_fallen=True`` restores gymnasium's termination.

    Initial states. Positions are drawn U(±position_noise) and velocities N(0, velocity_noise²), as in
    gymnasium (both 0.1 there); the paper widens this range so that LQR struggles. ``reset(options=
    {"initial_velocity": (ẋ, φ̇₁, φ̇₂)})`` starts from the upright, centred configuration (all
    positions zero) with exactly that velocity, the setting of the paper's cost table.

    ``info["rail_hit"]`` tells whether the cart is against the ±1 m rail limit (inside the joint's
    0.01 m margin, where MuJoCo's limit constraint acts); the paper's model does not contain this
    constraint. ``info["fallen"]`` tells whether y_tip ≤ 1.
    """

    def __init__(self, position_noise: float = 0.1, velocity_noise: float = 0.1, terminate_when_fallen: bool = False,
                 **kwargs):
        super().__init__(healthy_reward=0.0, **kwargs)
        self.position_noise = float(position_noise)
        self.velocity_noise = float(velocity_noise)
        self.terminate_when_fallen = bool(terminate_when_fallen)
        self._rail = float(self.model.jnt_range[0, 1] - self.model.jnt_margin[0])
        self._initial_velocity: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        velocity = None if options is None else options.get("initial_velocity")
        self._initial_velocity = None if velocity is None else np.asarray(velocity, dtype=np.float64).reshape(3)
        return super().reset(seed=seed, options=options)

    def reset_model(self):
        if self._initial_velocity is not None:
            self.set_state(self.init_qpos.copy(), self._initial_velocity.copy())
        else:
            self.set_state(
                self.init_qpos + self.np_random.uniform(-self.position_noise, self.position_noise, size=self.model.nq),
                self.init_qvel + self.np_random.standard_normal(self.model.nv) * self.velocity_noise,
            )
        return self._get_obs()

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if not np.all(np.isfinite(action)):
            raise ValueError(f"InvertedDoublePendulumQuadratic received a non-finite action {action!r}")
        self.do_simulation(action, self.frame_skip)
        x, _, y = self.data.site_xpos[0]
        v1, v2 = self.data.qvel[1:3]
        distance_penalty = x**2 + 2.0 * (y - TIP_HEIGHT) ** 2
        velocity_penalty = 10.0 * v1**2 + 20.0 * v2**2
        fallen = bool(y <= 1.0)
        info = {
            "distance_penalty": -distance_penalty,
            "velocity_penalty": -velocity_penalty,
            "rail_hit": bool(abs(self.data.qpos[0]) >= self._rail),
            "fallen": fallen,
        }
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(-(distance_penalty + velocity_penalty)), fallen and self.terminate_when_fallen, False, info
