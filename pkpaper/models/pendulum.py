"""Partial model of gymnasium's ``Pendulum-v1``: a task for a weak prior. The PK module's LQR is
designed at the upright, a local controller, while ``Pendulum-v1`` starts from any angle (θ uniform
on [−π, π)) and asks for a swing-up."""

from __future__ import annotations

import torch

from pkpaper.models.base import PartialModel

TRUE_PARAMETERS = {"mass": 1.0, "length": 1.0}
"""``Pendulum-v1``'s mass m (kg) and length l (m)."""


class PendulumModel(PartialModel):
    """θ̈ = 3g/(2l)·sin θ + 3/(m l²)·u, as ``Pendulum-v1`` integrates it (θ = 0 upright, u the torque).

    State x = (θ, θ̇), input u = torque (N m). Known: g = 10 m/s² and the structure. Unknown ψ:
    ``mass`` and ``length`` (true values in :data:`TRUE_PARAMETERS`)."""

    state_dim = 2
    input_dim = 1

    def __init__(self, mass: float = 1.0, length: float = 1.0, gravity: float = 10.0):
        super().__init__(known={"gravity": gravity}, unknown={"mass": mass, "length": length})

    def dynamics(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        g, m, l = self.parameter("gravity"), self.parameter("mass"), self.parameter("length")
        theta, theta_dot = x.unbind(-1)
        return torch.stack([theta_dot, 3 * g / (2 * l) * torch.sin(theta) + 3 / (m * l**2) * u[..., 0]], -1)


def observation_to_state(obs: torch.Tensor) -> torch.Tensor:
    """``Pendulum-v1`` observes (cos θ, sin θ, θ̇); the model state is (θ, θ̇) (batched)."""
    return torch.stack([torch.atan2(obs[..., 1], obs[..., 0]), obs[..., 2]], -1)
