"""RL agents that take any actor module: an MLP actor gives the baseline, a PK actor its PK variant."""

from pkpaper.agents.common import evaluate_policy, seed_everything
from pkpaper.agents.off_policy import OffPolicyConfig, train_off_policy
from pkpaper.agents.on_policy import OnPolicyConfig, train_on_policy
from pkpaper.agents.ppo import PPO, PPOConfig
from pkpaper.agents.sac import SAC, SACConfig
from pkpaper.agents.td3 import TD3, TD3Config
from pkpaper.agents.vpg import VPG, VPGConfig

__all__ = ["OffPolicyConfig", "OnPolicyConfig", "PPO", "PPOConfig", "SAC", "SACConfig", "TD3", "TD3Config", "VPG",
           "VPGConfig", "evaluate_policy", "seed_everything", "train_off_policy", "train_on_policy"]
