"""RL agents that take any actor module: an MLP actor gives the baseline, a PK actor its PK variant."""

from pkpaper.agents.off_policy import seed_everything, train_off_policy
from pkpaper.agents.sac import SAC, SACConfig
from pkpaper.agents.td3 import TD3, TD3Config

__all__ = ["SAC", "SACConfig", "TD3", "TD3Config", "seed_everything", "train_off_policy"]
