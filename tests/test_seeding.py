"""A run's evaluation, probe and calibration starts: disjoint across runs and purposes, shared by runs with one seed."""

import gymnasium as gym
import numpy as np
import pytest

from pkpaper.agents.common import RunLog
from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.seeding import CALIBRATION, EVALUATION, GUARD, MAX_RUN_SEED, PROBES, STRIDE, episode_seeds


def test_blocks_of_different_runs_and_purposes_never_overlap():
    blocks = [set(episode_seeds(purpose, seed, STRIDE)) for purpose in (EVALUATION, PROBES, CALIBRATION, GUARD)
              for seed in (0, 1, 2, 104, MAX_RUN_SEED)]
    assert sum(map(len, blocks)) == len(set().union(*blocks))


def test_bad_requests_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="unknown purpose"):
        episode_seeds("training", 0, 3)
    with pytest.raises(ValueError, match="outside"):
        episode_seeds(EVALUATION, MAX_RUN_SEED + 1, 3)
    with pytest.raises(ValueError, match="at most"):
        episode_seeds(EVALUATION, 0, STRIDE + 1)


class _RecordingEnv(gym.Wrapper):
    """Keeps the initial observation of every reset."""

    def __init__(self, env):
        super().__init__(env)
        self.starts = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.starts.append(obs.copy())
        return obs, info


class _Zero:
    def act(self, obs, deterministic=False):
        return np.zeros(1, dtype=np.float32)


def _evaluation_starts(seed: int) -> np.ndarray:
    env = _RecordingEnv(gym.make(DOUBLE_PENDULUM, max_episode_steps=5))
    log = RunLog(_Zero(), env, eval_episodes=3, seed=seed)
    env.starts.clear()  # the probe states
    log.evaluate(0)
    log.evaluate(1)
    return np.stack(env.starts)


def test_run_logs_evaluate_each_seed_from_its_own_starts_every_time():
    """The old scheme (seed + 10 000 + episode) gave seeds 0 and 1 two of their three starts in common."""
    zero, again, one = _evaluation_starts(0), _evaluation_starts(0), _evaluation_starts(1)
    assert np.array_equal(zero, again)  # the same seed (another algorithm): the same starts
    assert np.array_equal(zero[:3], zero[3:])  # every evaluation from the same starts
    assert not any(np.allclose(a, b) for a in zero[:3] for b in one[:3])
