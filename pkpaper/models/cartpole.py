"""Partial model of gymnasium's CartPole (paper Table II, left)."""

from __future__ import annotations

import numpy as np
import torch

from pkpaper.models.base import PartialModel

TRUE_PARAMETERS = {"masscart": 1.0, "masspole": 0.1, "length": 0.5}
"""gymnasium CartPole-v1's cart mass m_c (kg), pole mass m_p (kg) and pole half-length l (m)."""


class CartPoleModel(PartialModel):
    """Cart-pole of Florian (2005) as gymnasium CartPole-v1 integrates it.

    State x = (x, ẋ, θ, θ̇) in gymnasium's order, input u = horizontal force in newtons. With
    temp = (u + m_p l θ̇² sin θ)/(m_c + m_p):

        θ̈ = (g sin θ − cos θ · temp) / (l (4/3 − m_p cos²θ / (m_c + m_p)))
        ẍ = temp − m_p l θ̈ cos θ / (m_c + m_p)

    The paper's table prints a "1/10" in the θ̈ denominator and the opposite sign on the θ̇²
    term; gymnasium's equations (θ positive clockwise) are the consistent reading, used here.

    Known: g = 9.8 m/s² and the structure. Unknown ψ: ``masscart``, ``masspole``, ``length``
    (true values in :data:`TRUE_PARAMETERS`).
    """

    state_dim = 4
    input_dim = 1

    def __init__(self, masscart: float = 1.0, masspole: float = 0.1, length: float = 0.5, gravity: float = 9.8):
        super().__init__(
            known={"gravity": gravity},
            unknown={"masscart": masscart, "masspole": masspole, "length": length},
        )

    def dynamics(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        g = self.parameter("gravity")
        m_c, m_p, l = self.parameter("masscart"), self.parameter("masspole"), self.parameter("length")
        total = m_c + m_p
        _, x_dot, theta, theta_dot = x.unbind(-1)
        sin, cos = torch.sin(theta), torch.cos(theta)
        temp = (u[..., 0] + m_p * l * theta_dot**2 * sin) / total
        theta_acc = (g * sin - cos * temp) / (l * (4.0 / 3.0 - m_p * cos**2 / total))
        x_acc = temp - m_p * l * theta_acc * cos / total
        return torch.stack([x_dot, x_acc, theta_dot, theta_acc], dim=-1)

    def jacobians_at(self, value, x_d, u_d, ops):
        """At the upright rest (θ = θ̇ = 0, u = 0, any x and ẋ), with M = m_c + m_p and
        D = l (4/3 − m_p/M), the θ̇² term and every derivative of the denominator vanish:

            ∂θ̈/∂θ = g/D,  ∂θ̈/∂u = −1/(M D),  ∂ẍ/∂θ = −m_p l g/(M D),  ∂ẍ/∂u = 1/M + m_p l/(M² D).

        Elsewhere ``None`` (autodiff)."""
        if x_d.ndim != 1 or bool(x_d[2:].any()) or bool(u_d.any()):
            return None
        g, m_c, m_p, l = (value(k) for k in ("gravity", "masscart", "masspole", "length"))
        total = m_c + m_p
        denominator = l * (4.0 / 3.0 - m_p / total)
        zero, one = ops.zeros_like(total), ops.ones_like(total)
        A = ops.stack([
            ops.stack([zero, one, zero, zero], -1),
            ops.stack([zero, zero, -m_p * l * g / (total * denominator), zero], -1),
            ops.stack([zero, zero, zero, one], -1),
            ops.stack([zero, zero, g / denominator, zero], -1),
        ], -2)
        B = ops.stack([zero, 1 / total + m_p * l / (total**2 * denominator), zero, -1 / (total * denominator)], -1)
        return A, B[..., None]

    @staticmethod
    def jacobians_kernel(psi, x_d, u_d, constants):
        """:meth:`jacobians_at` at the upright rest for rows of ψ (see
        :attr:`~pkpaper.models.PartialModel.jacobians_kernel`); `constants` = (g,)."""
        g = constants[0]
        D, G = psi.shape[0], x_d.shape[0]
        A = np.zeros((D, G, 4, 4), psi.dtype)
        B = np.zeros((D, G, 4, 1), psi.dtype)
        for d in range(D):
            m_c, m_p, l = psi[d, 0], psi[d, 1], psi[d, 2]
            total = m_c + m_p
            denominator = l * (4.0 / 3.0 - m_p / total)
            A[d, :, 0, 1] = 1.0
            A[d, :, 2, 3] = 1.0
            A[d, :, 1, 2] = -m_p * l * g / (total * denominator)
            A[d, :, 3, 2] = g / denominator
            B[d, :, 1, 0] = 1 / total + m_p * l / (total**2 * denominator)
            B[d, :, 3, 0] = -1 / (total * denominator)
        return A, B

    def jacobians_kernel_constants(self) -> np.ndarray:
        return np.array([float(self.parameter("gravity"))])


class ReactionlessCartPoleModel(PartialModel):
    """A structurally wrong model of the same cart-pole: the cart is an ideal acceleration source
    that the pole does not load (the pole's reaction force is ignored), i.e. the limit m_p → 0 of
    :class:`CartPoleModel`:

        ẍ = u / m_c,   θ̈ = (g sin θ − ẍ cos θ) / (4/3 · l)

    The pole's mass drops out, so ψ is ``masscart`` and ``length`` only. Same state, input and
    known g as :class:`CartPoleModel`.
    """

    state_dim = 4
    input_dim = 1

    def __init__(self, masscart: float = 1.0, length: float = 0.5, gravity: float = 9.8):
        super().__init__(known={"gravity": gravity}, unknown={"masscart": masscart, "length": length})

    def dynamics(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        g, m_c, l = self.parameter("gravity"), self.parameter("masscart"), self.parameter("length")
        _, x_dot, theta, theta_dot = x.unbind(-1)
        x_acc = u[..., 0] / m_c
        theta_acc = (g * torch.sin(theta) - x_acc * torch.cos(theta)) / (4.0 / 3.0 * l)
        return torch.stack([x_dot, x_acc, theta_dot, theta_acc], dim=-1)

    def jacobians_at(self, value, x_d, u_d, ops):
        """At the upright rest (θ = θ̇ = 0, u = 0): ∂θ̈/∂θ = 3g/(4l), ∂θ̈/∂u = −3/(4 m_c l),
        ∂ẍ/∂u = 1/m_c, every other entry of the acceleration rows zero. Elsewhere ``None``."""
        if x_d.ndim != 1 or bool(x_d[2:].any()) or bool(u_d.any()):
            return None
        g, m_c, l = value("gravity"), value("masscart"), value("length")
        zero, one = ops.zeros_like(m_c * l), ops.ones_like(m_c * l)
        A = ops.stack([
            ops.stack([zero, one, zero, zero], -1),
            ops.stack([zero, zero, zero, zero], -1),
            ops.stack([zero, zero, zero, one], -1),
            ops.stack([zero, zero, 3 * g / (4 * l), zero], -1),
        ], -2)
        B = ops.stack([zero, 1 / m_c, zero, -3 / (4 * m_c * l)], -1)
        return A, B[..., None]
