"""Environments of the paper, registered with gymnasium when this package is imported.

* ``pkpaper/CartPoleContinuous-v0`` — :class:`~pkpaper.envs.cartpole.CartPoleContinuousEnv`, 500 steps.
* ``pkpaper/InvertedDoublePendulumQuadratic-v0`` —
  :class:`~pkpaper.envs.double_pendulum.InvertedDoublePendulumQuadraticEnv`, 1000 steps.
* ``pkpaper/MecanumTrack-v0`` — :class:`~pkpaper.envs.mecanum.MecanumTrackEnv`, 200 steps.
"""

from gymnasium.envs.registration import register, registry

from pkpaper.envs.mecanum import EPISODE_STEPS as MECANUM_STEPS

CARTPOLE = "pkpaper/CartPoleContinuous-v0"
DOUBLE_PENDULUM = "pkpaper/InvertedDoublePendulumQuadratic-v0"
MECANUM = "pkpaper/MecanumTrack-v0"
PENDULUM = "Pendulum-v1"
"""gymnasium's own pendulum swing-up (not registered here), a task beyond the paper."""

_ENVIRONMENTS = {
    CARTPOLE: ("pkpaper.envs.cartpole:CartPoleContinuousEnv", 500),
    DOUBLE_PENDULUM: ("pkpaper.envs.double_pendulum:InvertedDoublePendulumQuadraticEnv", 1000),
    MECANUM: ("pkpaper.envs.mecanum:MecanumTrackEnv", MECANUM_STEPS),
}

for _id, (_entry_point, _steps) in _ENVIRONMENTS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry_point, max_episode_steps=_steps)

__all__ = ["CARTPOLE", "DOUBLE_PENDULUM", "MECANUM", "PENDULUM"]
