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
