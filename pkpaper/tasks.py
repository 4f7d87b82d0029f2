"""Per-environment partial knowledge: the model, its initial ψ, the LQR weights and set point.

This is the one place where experiments, the CLI and the LQR baselines read how the PK module is
set up for each environment of the paper (§V-A, Table II).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.envs.cartpole import FORCE_SCALE
from pkpaper.models import CartPoleModel, DoublePendulumModel, PartialModel
from pkpaper.models.cartpole import TRUE_PARAMETERS as CARTPOLE_TRUE
from pkpaper.models.double_pendulum import GEAR, TRUE_PARAMETERS as IDP_TRUE, observation_to_state
from pkpaper.pk import PKController, identity


@dataclass(frozen=True)
class Task:
    """How the PK module is built for one environment.

    Attributes:
        model: partial model class; called with ψ as keyword arguments.
        initial_psi: the values ψ starts from in PK agents (and the "wrong-parameter" LQR).
        true_psi: the environment's true values (for the exact-parameter LQR and for reporting).
        Q, R: LQR weights; R in the model's input units.
        tau: Euler step of the discretisation (the environment's control period).
        action_scale: model input units per unit of environment action.
        obs_to_state: observation → model state.
        env_kwargs: keyword arguments for ``gymnasium.make`` in the paper's setting.
    """

    model: Callable[..., PartialModel]
    initial_psi: dict
    true_psi: dict
    Q: np.ndarray
    R: np.ndarray
    tau: float
    action_scale: float
    obs_to_state: Callable = identity
    env_kwargs: dict = field(default_factory=dict)

    def controller(self, psi: dict | None = None) -> PKController:
        """A PK controller whose model starts at `psi` (default: :attr:`initial_psi`)."""
        model = self.model(**(self.initial_psi if psi is None else psi))
        n, m = model.state_dim, model.input_dim
        return PKController(model, self.Q, self.R, x_d=np.zeros(n), u_d=np.zeros(m), tau=self.tau,
                            obs_to_state=self.obs_to_state, action_scale=self.action_scale)


def _idp_state_weight(length1: float, length2: float) -> np.ndarray:
    """The paper's reward, linearised at the upright: x_tip ≈ x + L₁θ₁ + L₂θ₂, φ̇₂ = θ̇₂ − θ̇₁."""
    tip = np.array([1.0, length1, length2, 0, 0, 0])
    joint2 = np.array([0, 0, 0, 0, -1.0, 1.0])
    joint1 = np.array([0, 0, 0, 0, 1.0, 0])
    return np.outer(tip, tip) + 10 * np.outer(joint1, joint1) + 20 * np.outer(joint2, joint2) + 1e-3 * np.eye(6)


TASKS: dict[str, Task] = {
    CARTPOLE: Task(
        model=CartPoleModel,
        # Chosen so that the classical LQR designed on this model fails within about 100 steps
        # (the paper's "values that render the system unstable under a classic LQR controller").
        initial_psi={"masscart": 0.1, "masspole": 0.01, "length": 0.2},
        true_psi=dict(CARTPOLE_TRUE),
        Q=np.diag([1.0, 1.0, 10.0, 1.0]),
        R=np.array([[0.01]]),
        tau=0.02,
        action_scale=FORCE_SCALE,
    ),
    DOUBLE_PENDULUM: Task(
        model=DoublePendulumModel,
        initial_psi={"mass_cart": 12.0, "mass_pole1": 3.5, "mass_pole2": 5.0, "length_pole1": 0.55, "length_pole2": 0.7},
        true_psi=dict(IDP_TRUE),
        Q=_idp_state_weight(0.6, 0.6),
        R=np.array([[1e-4]]),
        tau=0.05,
        action_scale=GEAR,
        obs_to_state=observation_to_state,
        env_kwargs={"position_noise": 0.1, "velocity_noise": 0.3},
    ),
}
