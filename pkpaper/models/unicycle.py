"""Partial model of the Mecanum robot: a discrete unicycle with unknown effective gains (paper §V-B)."""

from __future__ import annotations

import torch

from pkpaper.models.base import PartialModel


class UnicycleModel(PartialModel):
    """What the tracking controller knows of the robot, discrete at period T (paper eq. 14):

        v⁺ = v + δv,  ω⁺ = ω + δω,
        x⁺ = x + T a_v v⁺ cos θ,  y⁺ = y + T a_v v⁺ sin θ,  θ⁺ = θ + T a_ω ω⁺.

    State (x, y, θ, v, ω); input u ∈ [−1, 1]², the normalised increments δv = dv_max u₁,
    δω = dw_max u₂. Known: T, dv_max, dw_max. Unknown ψ: the effective speed and turn gains a_v, a_ω
    (nominal 1); the wheels' lag, delay, slip and drift are the model bias f_bias.
    """

    state_dim = 5
    input_dim = 2

    def __init__(self, speed_gain: float = 1.0, turn_gain: float = 1.0, period: float = 0.1, dv_max: float = 0.05,
                 dw_max: float = 0.25):
        super().__init__(known={"period": period, "dv_max": dv_max, "dw_max": dw_max},
                         unknown={"speed_gain": speed_gain, "turn_gain": turn_gain}, discrete=True)

    def dynamics(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        T = self.parameter("period")
        a_v, a_w = self.parameter("speed_gain"), self.parameter("turn_gain")
        p_x, p_y, theta, v, w = x.unbind(-1)
        v_next = v + self.parameter("dv_max") * u[..., 0]
        w_next = w + self.parameter("dw_max") * u[..., 1]
        return torch.stack([p_x + T * a_v * v_next * torch.cos(theta), p_y + T * a_v * v_next * torch.sin(theta),
                            theta + T * a_w * w_next, v_next, w_next], dim=-1)

    def jacobians_at(self, value, x_d, u_d, ops):
        """Everywhere, batched: with v⁺ = v + dv_max u₁ and c, s = cos θ, sin θ,

            ∂x⁺/∂(θ, v, u₁) = T a_v (−v⁺ s, c, dv_max c),  ∂y⁺/∂(θ, v, u₁) = T a_v (v⁺ c, s, dv_max s),
            ∂θ⁺/∂(θ, ω, u₂) = (1, T a_ω, T a_ω dw_max),  ∂v⁺/∂(v, u₁) = (1, dv_max),  ∂ω⁺/∂(ω, u₂) = (1, dw_max)."""
        T, dv, dw = (value(k) for k in ("period", "dv_max", "dw_max"))
        a_v, a_w = value("speed_gain"), value("turn_gain")
        theta, v = x_d[..., 2], x_d[..., 3]
        v_next = v + dv * u_d[..., 0]
        cos, sin = ops.cos(theta), ops.sin(theta)
        speed = T * a_v * ops.ones_like(theta)  # broadcast against the set points (and ψ's directions)
        zero, one = ops.zeros_like(speed), ops.ones_like(speed)
        turn = T * a_w * one
        A = ops.stack([
            ops.stack([one, zero, -speed * v_next * sin, speed * cos, zero], -1),
            ops.stack([zero, one, speed * v_next * cos, speed * sin, zero], -1),
            ops.stack([zero, zero, one, zero, turn], -1),
            ops.stack([zero, zero, zero, one, zero], -1),
            ops.stack([zero, zero, zero, zero, one], -1),
        ], -2)
        B = ops.stack([
            ops.stack([speed * dv * cos, zero], -1),
            ops.stack([speed * dv * sin, zero], -1),
            ops.stack([zero, turn * dw], -1),
            ops.stack([dv * one, zero], -1),
            ops.stack([zero, dw * one], -1),
        ], -2)
        return A, B
