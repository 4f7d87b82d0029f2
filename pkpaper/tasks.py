"""Per-environment partial knowledge: the model, its initial ψ, the LQR weights and set point.

This is the one place where experiments, the CLI and the LQR baselines read how the PK module is
set up for each environment of the paper (§V-A, Table II).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Callable

import numpy as np
import torch

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM, MECANUM, PENDULUM
from pkpaper.envs import mecanum
from pkpaper.envs.cartpole import FORCE_SCALE
from pkpaper.models import (CartPoleModel, DoublePendulumModel, LumpedMassDoublePendulumModel, PartialModel,
                            PendulumModel, ReactionlessCartPoleModel, UnicycleModel)
from pkpaper.models.cartpole import TRUE_PARAMETERS as CARTPOLE_TRUE
from pkpaper.models.double_pendulum import GEAR, TRUE_PARAMETERS as IDP_TRUE, observation_to_state
from pkpaper.models import pendulum
from pkpaper.pk import PKController, PKTrackingController, identity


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
        tracking: for a reference-tracking task, the keyword arguments of
            :class:`~pkpaper.pk.PKTrackingController` beyond the model, Q, R, τ and observation map
            (``reference``, ``grid``, ``schedule``, ``period``, ``error``); ``None`` regulates to
            the origin.
        alternative_models: structurally wrong partial models of the same system, by name, for
            the model-knowledge study (:meth:`with_knowledge`, :attr:`pkpaper.runner.Job.model`).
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
    tracking: dict | None = None
    alternative_models: dict[str, Callable[..., PartialModel]] = field(default_factory=dict)

    def with_knowledge(self, model: str = "", initial_psi: dict | None = None) -> "Task":
        """This task with the partial model named `model` in :attr:`alternative_models` (empty: the
        task's own) and PK agents starting from `initial_psi`, which names every unknown parameter of
        that model (``None``: :attr:`initial_psi`; an alternative model needs it, since its ψ may
        differ). A ψ that does not fit the model is a ValueError."""
        if not model and initial_psi is None:
            return self
        if model and model not in self.alternative_models:
            raise ValueError(f"no alternative model {model!r} for this task; "
                             f"choose from {sorted(self.alternative_models) or 'none'}")
        if model and initial_psi is None:
            raise ValueError(f"the alternative model {model!r} needs its initial ψ (initial_psi)")
        task = replace(self, model=self.alternative_models[model]) if model else self
        psi = dict(self.initial_psi if initial_psi is None else initial_psi)
        name = model or getattr(self.model, "__name__", "of the task")
        try:
            missing = set(task.model(**psi).unknown_names) - set(psi)
        except TypeError as error:
            raise ValueError(f"initial ψ {psi} does not fit the model {name}: {error}") from None
        if missing:
            raise ValueError(f"initial ψ {psi} lacks the model {name}'s parameter(s) {sorted(missing)}")
        return replace(task, initial_psi=psi)

    def controller(self, psi: dict | None = None) -> PKController:
        """A PK controller whose model starts at `psi` (default: :attr:`initial_psi`)."""
        model = self.model(**(self.initial_psi if psi is None else psi))
        if self.tracking is not None:
            return PKTrackingController(model, self.Q, self.R, tau=self.tau, obs_to_state=self.obs_to_state,
                                        action_scale=self.action_scale, **self.tracking)
        n, m = model.state_dim, model.input_dim
        return PKController(model, self.Q, self.R, x_d=np.zeros(n), u_d=np.zeros(m), tau=self.tau,
                            obs_to_state=self.obs_to_state, action_scale=self.action_scale)


def _idp_state_weight(length1: float, length2: float) -> np.ndarray:
    """The paper's reward, linearised at the upright: x_tip ≈ x + L₁θ₁ + L₂θ₂, φ̇₂ = θ̇₂ − θ̇₁."""
    tip = np.array([1.0, length1, length2, 0, 0, 0])
    joint2 = np.array([0, 0, 0, 0, -1.0, 1.0])
    joint1 = np.array([0, 0, 0, 0, 1.0, 0])
    return np.outer(tip, tip) + 10 * np.outer(joint1, joint1) + 20 * np.outer(joint2, joint2) + 1e-3 * np.eye(6)


def _mecanum_reference(s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """x_d(s) = (s, 0.8 sin s, atan(0.8 cos s), 0.35, ω_d(s)); u_d(s) keeps ω on the reference as
    the path's curvature changes: δω_d = ω_d(s⁺) − ω_d(s), with s⁺ the abscissa one period later."""
    y_d, theta_d, v_d, w_d = mecanum.reference(s)
    *_, w_next = mecanum.reference(s + mecanum.CONTROL_PERIOD * v_d * torch.cos(theta_d))
    x_d = torch.stack([s, y_d, theta_d, v_d, w_d], dim=-1)
    u_d = torch.stack([torch.zeros_like(s), (w_next - w_d) / mecanum.DW_MAX], dim=-1)
    return x_d, u_d


def _mecanum_error(state: torch.Tensor, x_d: torch.Tensor) -> torch.Tensor:
    """x − x_d with the heading error wrapped to [−π, π)."""
    error = state - x_d
    return torch.cat([error[..., :2], mecanum.wrap(error[..., 2:3]), error[..., 3:]], dim=-1)


def _mecanum_effective_gains(config: mecanum.PlantConfig) -> dict:
    """The unicycle gains the plant behaves like on average: a_v = g (1 − s), a_ω = a_v / χ."""
    speed = config.gain[0] * (1 - config.slip[0])
    return {"speed_gain": speed, "turn_gain": speed / config.yaw_slip[0]}


TASKS: dict[str, Task] = {
    CARTPOLE: Task(
        model=CartPoleModel,
        # Chosen so that the classical LQR designed on this model fails early
        # (the paper's "values that render the system unstable under a classic LQR controller").
        initial_psi={"masscart": 0.1, "masspole": 0.01, "length": 0.2},
        true_psi=dict(CARTPOLE_TRUE),
        Q=np.diag([1.0, 1.0, 10.0, 1.0]),
        R=np.array([[0.01]]),
        tau=0.02,
        action_scale=FORCE_SCALE,
        alternative_models={"reactionless": ReactionlessCartPoleModel},
    ),
    DOUBLE_PENDULUM: Task(
        model=DoublePendulumModel,
        initial_psi={"mass_cart": 12.0, "mass_pole1": 3.5, "mass_pole2": 5.0, "length_pole1": 0.55, "length_pole2": 0.7},
        true_psi=dict(IDP_TRUE),
        # the paper's reward linearised at the upright (tip position, weight 1 on the cart only
        # through x_tip) and a tiny R; the cart's drift is lightly weighted, so from tilted starts
        # the cart can reach the ±1 m rail before it returns (see IDP_RAIL_AWARE)
        Q=_idp_state_weight(0.6, 0.6),
        R=np.array([[1e-4]]),
        tau=0.05,
        action_scale=GEAR,
        obs_to_state=observation_to_state,
        env_kwargs={"position_noise": 0.1, "velocity_noise": 0.3},
        alternative_models={"centre-mass": partial(LumpedMassDoublePendulumModel, 0.5),
                            "tip-mass": partial(LumpedMassDoublePendulumModel, 1.0)},
    ),
    MECANUM: Task(
        model=UnicycleModel,
        initial_psi={"speed_gain": 1.0, "turn_gain": 1.0},
        true_psi=_mecanum_effective_gains(mecanum.CONFIGS["sim"]),
        # the tracking cost's weights on e_y and e_θ, speed weighted 20× (with the cost's weight the
        # LQR corrects y with the speed and reverses from the upper start), a small ω weight, and a
        # token weight on x, whose error is zero by construction (x_d = x) but keeps the x mode
        # detectable for the DARE
        Q=np.diag([1e-3, 1.0, 1.0, 20.0, 0.01]),
        R=np.diag([0.1, 0.1]),
        tau=None,
        action_scale=1.0,
        env_kwargs={"config": "sim"},
        tracking={"reference": _mecanum_reference, "grid": np.linspace(0, 2 * math.pi, 64, endpoint=False),
                  "schedule": lambda state: state[..., 0], "period": 2 * math.pi, "error": _mecanum_error},
    ),
    # beyond the paper: a swing-up, which an LQR at the upright cannot do (a weak prior); the model and
    # weights of the README's quick start
    PENDULUM: Task(
        model=PendulumModel,
        initial_psi={"mass": 0.5, "length": 0.6},
        true_psi=dict(pendulum.TRUE_PARAMETERS),
        Q=np.diag([10.0, 1.0]),
        R=np.array([[0.1]]),
        tau=0.05,
        action_scale=1.0,
        obs_to_state=pendulum.observation_to_state,
    ),
}


RAIL_AWARE_CART_WEIGHT = 10.0
"""Extra weight on the cart position in :data:`IDP_RAIL_AWARE`'s Q (so Q[0, 0] = 11 instead of 1)."""

IDP_RAIL_AWARE = replace(TASKS[DOUBLE_PENDULUM],
                         Q=TASKS[DOUBLE_PENDULUM].Q + RAIL_AWARE_CART_WEIGHT * np.diag([1.0, 0, 0, 0, 0, 0]))
"""The double pendulum with a "rail-aware" LQR weight, a reference beyond the paper: a heavier cart
position term speeds up the slow cart mode, so that the cart stays off the rail from starts where
the task's own LQR hits it. The weight was the smallest of 3, 10, 30 and 100 with the highest
balance rate of the exact-ψ LQR on the widened starts (evaluation seeds 10 000–10 019); how it
fares is in :mod:`pkpaper.experiments.lqr_baselines`."""

