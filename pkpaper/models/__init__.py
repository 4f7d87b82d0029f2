"""Partial-knowledge models f_app(x, u; ψ) (paper §IV-A), and structurally wrong variants of them
for the model-knowledge study (:mod:`pkpaper.experiments.model_knowledge`)."""

from pkpaper.models.base import PartialModel
from pkpaper.models.cartpole import CartPoleModel, ReactionlessCartPoleModel
from pkpaper.models.double_pendulum import DoublePendulumModel, LumpedMassDoublePendulumModel
from pkpaper.models.pendulum import PendulumModel
from pkpaper.models.unicycle import UnicycleModel

__all__ = ["PartialModel", "CartPoleModel", "ReactionlessCartPoleModel", "DoublePendulumModel",
           "LumpedMassDoublePendulumModel", "PendulumModel", "UnicycleModel"]
