"""Inverted double pendulum with the paper's quadratic reward (§V-A), on gymnasium's MuJoCo model."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium.envs.mujoco.inverted_double_pendulum_v5 import InvertedDoublePendulumEnv

TIP_HEIGHT = 1.2
"""Height of the tip of the upright pendulum (two 0.6 m poles)."""

FALLEN_HEIGHT = 1.0
"""y_tip at or below which the pendulum counts as fallen (gymnasium's termination threshold)."""

FALL_COST = 2.0 * (2 * TIP_HEIGHT) ** 2
"""11.52: the paper's cost of the state a fallen pendulum comes to rest in, tip hanging straight
down at y = −1.2 under a centred cart: 2 (−1.2 − 1.2)², no velocity terms."""

PROTOCOLS = ("charged", "gymnasium", "fixed_horizon")
"""Names accepted by the ``protocol`` argument (see :class:`InvertedDoublePendulumQuadraticEnv`)."""


def _vector(options: dict, name: str) -> np.ndarray | None:
    """``options[name]`` as a finite 3-vector (cart, pole 1, pole 2), or None when it is absent."""
    value = options.get(name)
    if value is None:
        return None
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (3,):
        raise ValueError(f"reset option {name!r} needs 3 values (cart, pole 1, pole 2), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"reset option {name!r} has non-finite values: {array.tolist()}")
    return array


class InvertedDoublePendulumQuadraticEnv(InvertedDoublePendulumEnv):
    """gymnasium InvertedDoublePendulum-v5 without the alive bonus and with the paper's reward

        r = −(x_tip² + 2 (y_tip − 1.2)² + 10 φ̇₁² + 20 φ̇₂²),

    (x_tip, y_tip) the tip of the second pole and φ̇₁, φ̇₂ the joint velocities (φ₂ relative to the
    first pole), as in gymnasium's own reward terms.

    Protocol (what happens when the pendulum falls, y_tip ≤ 1). Since r ≤ 0, how a fall is
    scored decides what an agent learns; ``protocol`` picks one of :data:`PROTOCOLS`:

    * ``"charged"`` (default): the episode terminates at the fall, and the terminal reward adds
      :data:`FALL_COST` for every step left until ``horizon``, the cost of resting fallen (tip
      hanging down) for the rest of the episode: falling is never cheaper than staying fallen.
    * ``"gymnasium"``: gymnasium's rule, termination at the fall with no charge. Hazard: an
      early fall costs only what was spent before it, so it can score better than balancing.
    * ``"fixed_horizon"``: no termination, every step costs its reward. Hazard: after a fall a
      saturated controller keeps pumping energy into the swinging poles, and one failed episode
      dominates any average.

    What each protocol pays the classical LQRs and zero force is measured by
    :mod:`pkpaper.experiments.lqr_baselines` (``docs/results.md``).

    ``horizon`` must equal the ``max_episode_steps`` of the time limit (1000 in the registration):
    pass both when changing either.

    Initial states. Positions are drawn U(±position_noise) and velocities N(0, velocity_noise²), as in
    gymnasium (both 0.1 there); the paper widens this range so that LQR struggles. ``reset(options=
    {"initial_velocity": (ẋ, φ̇₁, φ̇₂), "initial_position": (x, φ₁, φ₂)})`` starts from exactly that
    state instead (MuJoCo's joint coordinates; φ₂ relative to pole 1, angles in rad); a missing
    ``initial_position`` means upright and centred, a missing ``initial_velocity`` means at rest.
    Either option with a wrong length or non-finite values raises ``ValueError``.

    ``info["rail_hit"]`` tells whether the cart is against the ±1 m rail limit (inside the joint's
    0.01 m margin, where MuJoCo's limit constraint acts); the paper's model does not contain this
    constraint. ``info["fallen"]`` tells whether y_tip ≤ 1.
    """

    def __init__(self, position_noise: float = 0.1, velocity_noise: float = 0.1, protocol: str = "charged",
                 horizon: int = 1000, **kwargs):
        if protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")
        if horizon < 1:
            raise ValueError(f"horizon must be positive, got {horizon}")
        super().__init__(healthy_reward=0.0, **kwargs)
        self.position_noise = float(position_noise)
        self.velocity_noise = float(velocity_noise)
        self.protocol, self.horizon = protocol, int(horizon)
        self._rail = float(self.model.jnt_range[0, 1] - self.model.jnt_margin[0])
        self._initial_state: tuple[np.ndarray, np.ndarray] | None = None
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = options or {}
        position, velocity = _vector(options, "initial_position"), _vector(options, "initial_velocity")
        if position is None and velocity is None:
            self._initial_state = None
        else:
            self._initial_state = (self.init_qpos.copy() if position is None else position,
                                   np.zeros(self.model.nv) if velocity is None else velocity)
        self._steps = 0
        return super().reset(seed=seed, options=options)

    def reset_model(self):
        if self._initial_state is not None:
            self.set_state(*(value.copy() for value in self._initial_state))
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
        self._steps += 1
        x, _, y = self.data.site_xpos[0]
        v1, v2 = self.data.qvel[1:3]
        distance_penalty = x**2 + 2.0 * (y - TIP_HEIGHT) ** 2
        velocity_penalty = 10.0 * v1**2 + 20.0 * v2**2
        fallen = bool(y <= FALLEN_HEIGHT)
        terminated = fallen and self.protocol != "fixed_horizon"
        fall_charge = FALL_COST * max(self.horizon - self._steps, 0) if terminated and self.protocol == "charged" else 0.0
        info = {
            "distance_penalty": -distance_penalty,
            "velocity_penalty": -velocity_penalty,
            "fall_charge": -fall_charge,
            "rail_hit": bool(abs(self.data.qpos[0]) >= self._rail),
            "fallen": fallen,
        }
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(-(distance_penalty + velocity_penalty + fall_charge)), terminated, False, info


def tilted_start(tilt: float, velocity: Sequence[float]) -> dict:
    """Reset options for a start with both poles tilted by `tilt` rad (pole 1 at `tilt`, pole 2
    aligned with it), the cart centred, and the joint velocities `velocity` (ẋ, φ̇₁, φ̇₂)."""
    return {"initial_position": (0.0, float(tilt), 0.0), "initial_velocity": tuple(float(v) for v in velocity)}
