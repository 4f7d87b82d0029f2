"""A deployment guard: the policy an agent deploys changes only when its own test episodes show the trained one better.

Safe policy improvement in the sense of Thomas et al. 2015 ("High confidence policy improvement", ICML): the agent
trains as it would without the guard, and the policy it deploys, the one its evaluations play and its run saves, is
the last snapshot of its actor that passed the guard's test (at first the actor as built: a PK actor's prior). Each
test plays the trained actor and the deployed one deterministically from the same fresh starts of the training
distribution (the run's :data:`~pkpaper.seeding.GUARD` seeds, disjoint from its evaluation starts), and the trained
one replaces the deployed one when the one-sided Wilcoxon signed-rank test on the paired returns finds it better.

The test episodes are environment interaction beyond the training steps, like the recipe's calibration: none of their
transitions enters the agent's data, so the agent's training is the same with the guard as without it, and the guard
counts their steps (``guard_steps`` in the run's evaluation rows).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from scipy import stats

from pkpaper import seeding
from pkpaper.agents.common import COUNT, OPEN_UNIT, STEPS, evaluate_in_lockstep, validate


@dataclass
class GuardConfig:
    """The deployment guard's settings, shared by the off-policy and on-policy loops' configs."""

    guard_every: int = 0
    """Steps between the guard's tests (:class:`DeploymentGuard`; off-policy agents from ``update_after`` on,
    on-policy ones after an epoch's update): the policy the run evaluates and saves is then the last snapshot of the
    actor that passed a test, at first the actor as built; 0 for no guard, the policy evaluated being the one trained."""
    guard_episodes: int = 6
    """Starts per guard test, each policy playing one episode from each: six is the fewest from which the one-sided
    signed-rank test at level 0.05 passes with one pair against (its p-value then 2/64)."""
    guard_level: float = 0.05
    """The guard test's level: the trained actor is deployed when the test's p-value is at most this."""

    def __post_init__(self):
        validate(self, guard_every=STEPS, guard_episodes=COUNT, guard_level=OPEN_UNIT)


def improvement_p_value(new: np.ndarray, old: np.ndarray) -> float:
    """The one-sided Wilcoxon signed-rank test's p-value that the returns `new` exceed the returns `old` paired with
    them (episode i of both from the same start); 1 where every pair ties, which is no evidence of a change."""
    differences = np.asarray(new, dtype=float) - np.asarray(old, dtype=float)
    if not np.any(differences):
        return 1.0
    return float(stats.wilcoxon(differences, alternative="greater").pvalue)


class DeploymentGuard:
    """The policy deployed beside an agent that trains (``act``, ``diagnostics`` and ``actor``).

    ``act(obs, deterministic)`` and ``diagnostics(obs)`` are the deployed snapshot's, so a
    :class:`~pkpaper.agents.common.RunLog` built on the guard evaluates what the agent deploys; the diagnostics also carry
    ``deployed_step``, the training step of the deployed snapshot (0: the actor as built), and ``guard_steps``, the
    environment steps all tests so far played.

    Args:
        agent: the training agent; a snapshot is a shallow copy of it with a deep copy of its ``actor``.
        env: an environment whose spec makes the test environments (the training environment: its starts).
        seed: the run's seed, whose :data:`~pkpaper.seeding.GUARD` block seeds the tests' starts.
        episodes: starts per test; each policy plays one episode from each.
        level: the test's level: a snapshot is deployed when the p-value of :func:`improvement_p_value` is at most it.
    """

    def __init__(self, agent, env: gym.Env, seed: int, episodes: int, level: float):
        self.agent, self.level = agent, level
        self.envs = [gym.make(env.spec) for _ in range(episodes)]
        self.starts = seeding.episode_seeds(seeding.GUARD, seed, seeding.STRIDE)
        self.deployed, self.deployed_step = self._snapshot(), 0
        self.tests, self.steps = 0, 0

    @property
    def actor(self):
        """The deployed snapshot's actor."""
        return self.deployed.actor

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        return self.deployed.act(obs, deterministic)

    def diagnostics(self, obs) -> dict[str, float]:
        own = self.deployed.diagnostics(obs) if hasattr(self.deployed, "diagnostics") else {}
        return {**own, "deployed_step": self.deployed_step, "guard_steps": self.steps}

    def test(self, step: int) -> bool:
        """Test the agent's actor at training step `step` against the deployed one; deploy it if it passes. Returns
        whether it did."""
        first = self.tests * len(self.envs)
        if first + len(self.envs) > len(self.starts):
            raise ValueError(f"the deployment guard has used its {len(self.starts)} seeds after {self.tests} tests: "
                             "test less often or with fewer episodes")
        self.tests += 1
        candidate = self._snapshot()
        trained, deployed = (evaluate_in_lockstep(lambda obs, _: policy.act(obs, deterministic=True), self.envs,
                                                  self.starts[first]) for policy in (candidate, self.deployed))
        self.steps += int(trained["lengths"].sum() + deployed["lengths"].sum())
        better = improvement_p_value(trained["returns"], deployed["returns"]) <= self.level
        if better:
            self.deployed, self.deployed_step = candidate, step
        return better

    def _snapshot(self):
        snapshot = copy.copy(self.agent)
        snapshot.actor = copy.deepcopy(self.agent.actor)
        return snapshot


def deployment_guard(agent, env: gym.Env, seed: int) -> DeploymentGuard | None:
    """The :class:`DeploymentGuard` that `agent`'s config (a :class:`GuardConfig`) asks for, on `env`'s spec and the
    run's `seed`; ``None`` where ``guard_every`` is 0."""
    config = agent.config
    return DeploymentGuard(agent, env, seed, config.guard_episodes, config.guard_level) if config.guard_every else None
