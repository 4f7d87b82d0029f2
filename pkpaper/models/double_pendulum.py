"""Partial model of the cart with two poles of gymnasium's InvertedDoublePendulum (paper Table II, right)."""

from __future__ import annotations

import numpy as np
import torch

from pkpaper.models.base import PartialModel

TRUE_PARAMETERS = {"mass_cart": 10.471975511965976, "mass_pole1": 4.198738581377792,
                   "mass_pole2": 4.198738581377792, "length_pole1": 0.6, "length_pole2": 0.6}
"""MuJoCo's values in gymnasium's inverted_double_pendulum.xml (masses from the capsule geometry)."""

GEAR = 500.0
"""Actuator gear of the MuJoCo model: force in newtons per unit action."""

F_BIAS_TERMS = {"joint_damping": 0.05, "capsule_inertia_about_centre": 0.155, "uniform_rod_inertia": 0.126}
"""What MuJoCo contains and the paper's model leaves to f_bias (damping in N·m·s/rad; inertias in kg·m²)."""


class DoublePendulumModel(PartialModel):
    """Cart with two uniform rods, from Lagrangian mechanics, as in the paper's Table II.

    State x = (x, θ₁, θ₂, ẋ, θ̇₁, θ̇₂) with *absolute* angles from the vertical (θ = 0 upright,
    positive towards +x), input u = force on the cart in newtons. The equations of motion are
    M(q) q̈ = f(q, q̇, u), with q = (x, θ₁, θ₂), a = (m₁/2 + m₂) L₁ and b = m₂ L₂ / 2:

        M = [[m₀ + m₁ + m₂,  a cos θ₁,                b cos θ₂],
             [a cos θ₁,      (m₁/3 + m₂) L₁²,         b L₁ cos(θ₁ − θ₂)],
             [b cos θ₂,      b L₁ cos(θ₁ − θ₂),       m₂ L₂² / 3]]
        f = [u + a sin θ₁ θ̇₁² + b sin θ₂ θ̇₂²,
             −b L₁ sin(θ₁ − θ₂) θ̇₂² + g a sin θ₁,
             b L₁ sin(θ₁ − θ₂) θ̇₁² + g b sin θ₂]

    solved with :func:`torch.linalg.solve`. Known: g = 9.81 m/s² (MuJoCo's) and the structure.
    Unknown ψ: ``mass_cart`` m₀, ``mass_pole1`` m₁, ``mass_pole2`` m₂, ``length_pole1`` L₁,
    ``length_pole2`` L₂. Joint damping and the capsules' inertia (:data:`F_BIAS_TERMS`) are not
    modelled: they are part of f_bias.
    """

    state_dim = 6
    input_dim = 1

    def __init__(
        self,
        mass_cart: float = TRUE_PARAMETERS["mass_cart"],
        mass_pole1: float = TRUE_PARAMETERS["mass_pole1"],
        mass_pole2: float = TRUE_PARAMETERS["mass_pole2"],
        length_pole1: float = TRUE_PARAMETERS["length_pole1"],
        length_pole2: float = TRUE_PARAMETERS["length_pole2"],
        gravity: float = 9.81,
    ):
        super().__init__(
            known={"gravity": gravity},
            unknown={"mass_cart": mass_cart, "mass_pole1": mass_pole1, "mass_pole2": mass_pole2,
                     "length_pole1": length_pole1, "length_pole2": length_pole2},
        )

    centre_of_mass = 0.5
    """Where each pole's centre of mass lies, as a fraction c of its length from its lower joint."""
    gyration = 1 / 3
    """Each pole's moment of inertia about its lower joint as a multiple k of m L² (1/3: a uniform rod)."""

    def mass_distribution(self, m1, m2, L1, L2) -> tuple:
        """The coefficients of M(q) that depend on how the poles' mass is distributed:
        a = (c m₁ + m₂) L₁, b = c m₂ L₂ and the diagonal entries (k m₁ + m₂) L₁² and k m₂ L₂², with c
        :attr:`centre_of_mass` and k :attr:`gyration` (uniform rods: c = 1/2, k = 1/3)."""
        c, k = self.centre_of_mass, self.gyration
        return (c * m1 + m2) * L1, c * m2 * L2, (k * m1 + m2) * L1**2, k * m2 * L2**2

    def dynamics(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        g = self.parameter("gravity")
        m0, m1, m2 = (self.parameter(k) for k in ("mass_cart", "mass_pole1", "mass_pole2"))
        L1, L2 = self.parameter("length_pole1"), self.parameter("length_pole2")
        _, th1, th2, x_dot, w1, w2 = x.unbind(-1)
        a, b, inertia1, inertia2 = self.mass_distribution(m1, m2, L1, L2)
        c1, c2, c12 = torch.cos(th1), torch.cos(th2), torch.cos(th1 - th2)
        s1, s2, s12 = torch.sin(th1), torch.sin(th2), torch.sin(th1 - th2)
        total = (m0 + m1 + m2).expand_as(c1)
        mass_matrix = torch.stack([
            torch.stack([total, a * c1, b * c2], -1),
            torch.stack([a * c1, inertia1.expand_as(c1), b * L1 * c12], -1),
            torch.stack([b * c2, b * L1 * c12, inertia2.expand_as(c1)], -1),
        ], -2)
        forces = torch.stack([
            u[..., 0] + a * s1 * w1**2 + b * s2 * w2**2,
            -b * L1 * s12 * w2**2 + g * a * s1,
            b * L1 * s12 * w1**2 + g * b * s2,
        ], -1)
        accelerations = torch.linalg.solve(mass_matrix, forces)
        return torch.cat([torch.stack([x_dot, w1, w2], -1), accelerations], -1)

    def jacobians_at(self, value, x_d, u_d, ops):
        """At the upright rest (x_d = 0 but for the cart position, u = 0) the forces f are zero, so
        derivatives of M(q)⁻¹ drop out and the velocity-squared terms vanish:

            ∂q̈/∂q = M(0)⁻¹ diag(0, g a, g b),  ∂q̈/∂q̇ = 0,  ∂q̈/∂u = M(0)⁻¹ e₁.

        Elsewhere ``None`` (autodiff)."""
        if x_d.ndim != 1 or bool(x_d[1:].any()) or bool(u_d.any()):
            return None
        g = value("gravity")
        m0, m1, m2 = (value(k) for k in ("mass_cart", "mass_pole1", "mass_pole2"))
        L1, L2 = value("length_pole1"), value("length_pole2")
        a, b, inertia1, inertia2 = self.mass_distribution(m1, m2, L1, L2)
        zero, one = ops.zeros_like(a), ops.ones_like(a)
        mass_matrix = ops.stack([
            ops.stack([m0 + m1 + m2, a, b], -1),
            ops.stack([a, inertia1, b * L1], -1),
            ops.stack([b, b * L1, inertia2], -1),
        ], -2)
        stiffness_and_input = ops.stack([
            ops.stack([zero, zero, zero, one], -1),
            ops.stack([zero, g * a, zero, zero], -1),
            ops.stack([zero, zero, g * b, zero], -1),
        ], -2)
        response = ops.solve(mass_matrix, stiffness_and_input)  # [∂q̈/∂q | ∂q̈/∂u]
        zeros = ops.zeros_like(response[..., :3])
        A = ops.concatenate([ops.concatenate([zeros, zeros + ops.eye(3)], -1),
                             ops.concatenate([response[..., :3], zeros], -1)], -2)
        B = ops.concatenate([ops.zeros_like(response[..., 3:]), response[..., 3:]], -2)
        return A, B

    @staticmethod
    def jacobians_kernel(psi, x_d, u_d, constants):
        """:meth:`jacobians_at` at the upright rest for rows of ψ (see
        :attr:`~pkpaper.models.PartialModel.jacobians_kernel`); `constants` = (g, c, k)."""
        g, c, k = constants[0], constants[1], constants[2]
        D, G = psi.shape[0], x_d.shape[0]
        A = np.zeros((D, G, 6, 6), psi.dtype)
        B = np.zeros((D, G, 6, 1), psi.dtype)
        for d in range(D):
            m0, m1, m2, L1, L2 = psi[d, 0], psi[d, 1], psi[d, 2], psi[d, 3], psi[d, 4]
            a, b = (c * m1 + m2) * L1, c * m2 * L2
            mass_matrix = np.array([[m0 + m1 + m2, a, b], [a, (k * m1 + m2) * L1**2, b * L1],
                                    [b, b * L1, k * m2 * L2**2]])
            zero = 0 * a
            stiffness_and_input = np.array([[zero, zero, zero, 1 + zero], [zero, g * a, zero, zero],
                                            [zero, zero, g * b, zero]])
            response = np.linalg.solve(mass_matrix, stiffness_and_input)  # [∂q̈/∂q | ∂q̈/∂u]
            for i in range(3):
                A[d, :, i, 3 + i] = 1.0
                for j in range(3):
                    A[d, :, 3 + i, j] = response[i, j]
                B[d, :, 3 + i, 0] = response[i, 3]
        return A, B

    def jacobians_kernel_constants(self) -> np.ndarray:
        return np.array([float(self.parameter("gravity")), self.centre_of_mass, self.gyration])


class LumpedMassDoublePendulumModel(DoublePendulumModel):
    """A structurally wrong model of the same system: each pole's mass lumped into a point at
    `mass_position` × its length from its lower joint, on a massless rod (0.5: at the centre, so
    each rod's own inertia m L²/12 is missing; 1.0: at the tip, the textbook double pendulum, which
    also misplaces the centres of mass). Sets :meth:`DoublePendulumModel.mass_distribution`'s c and k:

        a = (c m₁ + m₂) L₁,  b = c m₂ L₂,  M₁₁ = (c² m₁ + m₂) L₁²,  M₂₂ = c² m₂ L₂²   (c = mass_position).

    Same ψ as :class:`DoublePendulumModel`; `mass_position` is known (a structural choice).
    """

    def __init__(self, mass_position: float, **psi: float):
        if not 0 < mass_position <= 1:
            raise ValueError(f"mass_position is a fraction of the pole's length in (0, 1], got {mass_position!r}")
        super().__init__(**psi)
        self.mass_position = float(mass_position)
        self.centre_of_mass, self.gyration = self.mass_position, self.mass_position**2

    def extra_repr(self) -> str:
        return f"mass_position={self.mass_position}, " + super().extra_repr()


def observation_to_state(obs: torch.Tensor) -> torch.Tensor:
    """Map InvertedDoublePendulum-v5 observations to the model state (batched).

    The observation is (x, sin φ₁, sin φ₂, cos φ₁, cos φ₂, ẋ, φ̇₁, φ̇₂, constraint force) with φ₂
    measured relative to the first pole, so θ₁ = φ₁ and θ₂ = φ₁ + φ₂. Velocities in the
    observation are clipped to ±10 by gymnasium.
    """
    angles = torch.atan2(obs[..., 1:3], obs[..., 3:5]).cumsum(-1)  # (θ₁, θ₂) = (φ₁, φ₁ + φ₂)
    rates = obs[..., 6:8].cumsum(-1)
    return torch.cat([obs[..., :1], angles, obs[..., 5:6], rates], -1)
