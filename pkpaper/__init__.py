"""pkpaper: a differentiable LQR module inside RL policies, the companion package of "Guiding
Reinforcement Learning with Incomplete System Dynamics" (Wang et al., IROS 2024).

The pieces a user needs, from the bottom up:

* :func:`dare`, :func:`lqr_gain` — the batched, differentiable DARE and LQR gain (paper §III);
* :class:`PartialModel` and the paper's models — f_app(x, u; ψ) with known and unknown parameters (§IV-A);
* :class:`PKController`, :class:`PKTrackingController` — û(ψ) = −K(ψ)(x − x_d) + u_d (§IV-B);
* the PK actors (û + δu for TD3, SAC, PG/PPO) and their training :class:`Recipe`;
* the agents (:class:`SAC`, :class:`TD3`, :class:`VPG`, :class:`PPO`), which train any actor, and
  their loops :func:`train_off_policy`, :func:`train_on_policy`;
* :data:`TASKS` — how the PK module is set up for each of the paper's environments (registered
  with gymnasium on import as ``pkpaper/CartPoleContinuous-v0``,
  ``pkpaper/InvertedDoublePendulumQuadratic-v0`` and ``pkpaper/MecanumTrack-v0``).
"""

from importlib import metadata

from pkpaper.agents import (PPO, SAC, TD3, VPG, PPOConfig, SACConfig, TD3Config, VPGConfig, train_off_policy,
                            train_on_policy)
from pkpaper.dlqr import DareError, dare, lqr_gain
from pkpaper.models import (CartPoleModel, DoublePendulumModel, LumpedMassDoublePendulumModel, PartialModel,
                            ReactionlessCartPoleModel, UnicycleModel)
from pkpaper.pk import PKController, PKDeterministicActor, PKGaussianActor, PKSquashedGaussianActor, PKTrackingController
from pkpaper.recipe import PAPER_AS_PRINTED, Recipe
from pkpaper.tasks import TASKS

try:
    __version__ = metadata.version("pkpaper")
except metadata.PackageNotFoundError:  # a source tree on sys.path without installation
    __version__ = "0+unknown"

__all__ = ["CartPoleModel", "DareError", "DoublePendulumModel", "LumpedMassDoublePendulumModel", "PAPER_AS_PRINTED",
           "PKController", "PKDeterministicActor", "PKGaussianActor", "PKSquashedGaussianActor", "PKTrackingController",
           "PPO", "PPOConfig", "PartialModel", "ReactionlessCartPoleModel", "Recipe", "SAC", "SACConfig", "TASKS", "TD3",
           "TD3Config", "UnicycleModel", "VPG", "VPGConfig", "__version__", "dare", "lqr_gain", "train_off_policy",
           "train_on_policy"]
