"""What every training loop shares: seeding, config validation, deterministic evaluation, the
actor's initial exploration and the tidy run log."""

from __future__ import annotations

import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from pkpaper import seeding


def seed_everything(seed: int) -> None:
    """Seed torch's and numpy's global generators (the loops seed their own and the envs')."""
    torch.manual_seed(seed)
    np.random.seed(seed)


def adam(params, lr: float = 1e-3) -> torch.optim.Adam:
    """Adam over `params` (tensors or parameter groups) in torch's fused form (one kernel per dtype and step, where
    the default foreach form launches one per operation of the update rule); the same update rule."""
    return torch.optim.Adam(params, lr=lr, fused=True)


Rule = tuple[Callable[[object], bool], str]
"""A config field's test and the allowed range it states, for :func:`validate`."""

POSITIVE: Rule = (lambda v: v > 0, "> 0")
NON_NEGATIVE: Rule = (lambda v: v >= 0, "≥ 0")
UNIT: Rule = (lambda v: 0 <= v <= 1, "in [0, 1]")
OPEN_UNIT: Rule = (lambda v: 0 < v <= 1, "in (0, 1]")
COUNT: Rule = (lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1, "an integer ≥ 1")
STEPS: Rule = (lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0, "an integer ≥ 0")
LAYERS: Rule = (lambda v: len(v) > 0 and all(isinstance(h, int) and h >= 1 for h in v), "a non-empty tuple of integers ≥ 1")


def validate(config, **rules: Rule) -> None:
    """Raise ValueError naming the field and its allowed range for the first field of `config`
    that breaks its rule (e.g. ``validate(self, lr=POSITIVE)`` in a dataclass's ``__post_init__``)."""
    for name, (allowed, description) in rules.items():
        value = getattr(config, name)
        try:
            ok = bool(allowed(value))
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"{type(config).__name__}.{name} must be {description}, got {value!r}")


def evaluate_policy(act: Callable[[np.ndarray], np.ndarray], env: gym.Env, episodes: int, seed: int) -> dict:
    """`act` over `episodes` episodes reset with seeds seed, seed + 1, …: the mean undiscounted
    ``return``, the mean ``length`` and the share of episodes ``completed`` (ended by the time limit,
    not by termination: on the double pendulum's default protocol, balanced for the whole horizon)."""
    returns, lengths, completed = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, length, terminated, truncated = 0.0, 0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            length += 1
        returns.append(total)
        lengths.append(length)
        completed.append(not terminated)
    return {"return": float(np.mean(returns)), "length": float(np.mean(lengths)), "completed": float(np.mean(completed))}


def evaluate_in_lockstep(act: Callable[[np.ndarray, np.ndarray], np.ndarray], envs: list[gym.Env], seed: int) -> dict:
    """One episode in each of `envs` (reset with seeds seed, seed + 1, …), run in lockstep so
    that the policy is called once per step on the batch of episodes still running:
    ``act(obs, episodes)`` maps observations (k, d) and those episodes' indices (k,) to actions
    (k, a). The statistics of :func:`evaluate_policy` over the episodes, and ``"returns"`` and ``"lengths"``, each
    episode's return and number of steps in seed order."""
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    returns, lengths = np.zeros(len(envs)), np.zeros(len(envs))
    terminated = np.zeros(len(envs), dtype=bool)
    running = list(range(len(envs)))
    while running:
        actions = act(np.stack([obs[i] for i in running]), np.array(running))
        still = []
        for i, action in zip(running, actions):
            obs[i], reward, terminated[i], truncated, _ = envs[i].step(action)
            returns[i] += float(reward)
            lengths[i] += 1
            if not (terminated[i] or truncated):
                still.append(i)
        running = still
    return {"return": float(np.mean(returns)), "length": float(np.mean(lengths)),
            "completed": float(np.mean(~terminated)), "returns": returns, "lengths": lengths.astype(int)}


def initial_exploration(agent, env: gym.Env, seed: int) -> dict | None:
    """Ask `agent`'s actor for its initial exploration scale before training
    (``actor.calibrate_exploration(policy, env, seed)``, `policy` the agent's deterministic one or the actor's
    ``initial_policy()`` where it offers one: ``None`` for a plain MLP actor, and for an
    agent or actor without that hook); if it
    gives one, hand σ to ``agent.set_exploration`` and keep the result as
    ``agent.exploration_calibration``. Returns the result."""
    actor = getattr(agent, "actor", None)
    calibrate = getattr(actor, "calibrate_exploration", None)
    # an actor that acts as at its construction may offer the same deterministic actions for less
    stand_in = actor.initial_policy() if hasattr(actor, "initial_policy") else None
    result = calibrate(stand_in or (lambda obs: agent.act(obs, deterministic=True)), env, seed) if calibrate else None
    if result is not None:
        agent.set_exploration(result["sigma"])
        agent.exploration_calibration = result
        target = getattr(agent, "actor_targ", None)
        if target is not None:  # the calibration's measurements are buffers, which the polyak average does not carry
            target.load_state_dict(agent.actor.state_dict())
    return result


PROBES = 64
"""Probe states per run for the evaluation rows' diagnostics."""


class RunLog:
    """Rows of the tidy training log of one run.

    Columns: ``step``, ``kind`` ("train" per finished episode, "eval" per deterministic
    evaluation), ``return``, ``length`` (of the episode; for evaluations the mean over episodes),
    ``completed`` (evaluations only: share of episodes that reached the time limit without
    terminating, see :func:`evaluate_policy`), ``wall_time`` (seconds since the log was created)
    and, if `psi` is given, the physical values of ψ as ``psi_<name>``. Evaluation rows also carry
    the agent's ``diagnostics`` (where it has that method) on :data:`PROBES` probe states, fixed per run (the evaluation
    environment's initial states for the run's :data:`~pkpaper.seeding.PROBES` seeds): ``residual_rms``,
    ``residual_mean``, ``prior_rms`` (PK actors), ``std_mean`` (stochastic actors), ``alpha`` (SAC).

    Evaluations run `agent`'s deterministic policy on `eval_env`, always from the run's
    :data:`~pkpaper.seeding.EVALUATION` seeds (:func:`~pkpaper.seeding.episode_seeds`): two algorithms with the
    same seed see the same initial states, two seeds never the same.
    """

    def __init__(self, agent, eval_env: gym.Env, eval_episodes: int, seed: int, psi: Callable[[], dict] | None = None):
        self.agent = agent
        self.eval_env, self.eval_episodes = eval_env, eval_episodes
        self.eval_seed = seeding.episode_seeds(seeding.EVALUATION, seed, eval_episodes).start
        self.psi = psi
        probes = [eval_env.reset(seed=probe)[0] for probe in seeding.episode_seeds(seeding.PROBES, seed, PROBES)]
        self.probes = torch.as_tensor(np.stack(probes), dtype=torch.float32)
        self.rows: list[dict] = []
        self.start = time.perf_counter()

    def episode(self, step: int, ret: float, length: int) -> None:
        self._add(step, "train", ret, length, None)

    def evaluate(self, step: int) -> float:
        """Evaluate, log, and return the mean evaluation return."""
        result = evaluate_policy(self._deterministic, self.eval_env, self.eval_episodes, self.eval_seed)
        self._add(step, "eval", result["return"], result["length"], result["completed"])
        if hasattr(self.agent, "diagnostics"):
            self.rows[-1].update(self.agent.diagnostics(self.probes))
        return result["return"]

    def _deterministic(self, obs: np.ndarray) -> np.ndarray:
        return self.agent.act(obs, deterministic=True)

    def _add(self, step: int, kind: str, ret: float, length: float, completed: float | None) -> None:
        row = {"step": step, "kind": kind, "return": ret, "length": length, "completed": completed,
               "wall_time": time.perf_counter() - self.start}
        if self.psi is not None:
            row.update({f"psi_{k}": v for k, v in self.psi().items()})
        self.rows.append(row)

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows)
