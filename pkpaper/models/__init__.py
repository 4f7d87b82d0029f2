"""Partial-knowledge models f_app(x, u; ψ) (paper §IV-A)."""

from pkpaper.models.base import PartialModel
from pkpaper.models.cartpole import CartPoleModel
from pkpaper.models.double_pendulum import DoublePendulumModel
from pkpaper.models.unicycle import UnicycleModel

__all__ = ["PartialModel", "CartPoleModel", "DoublePendulumModel", "UnicycleModel"]
