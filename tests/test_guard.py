"""The deployment guard: what it deploys, what it counts, and that the agent trains the same with it."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from pkpaper import seeding
from pkpaper.agents import (PPO, TD3, PPOConfig, TD3Config, evaluate_policy, seed_everything, train_off_policy,
                            train_on_policy)
from pkpaper.agents.guard import DeploymentGuard, improvement_p_value
from pkpaper.envs import CARTPOLE
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.runner import Job, load_agent, load_log, run

LEANING = np.array([[0.0, 0.5, 10.0, 1.0]])
"""A CartPole gain that pushes the cart under the pole's lean: it stays up far longer than the opposite gain."""


class _FixedPolicy:
    """An agent whose deterministic policy is a linear gain on the observation, clipped to the box."""

    def __init__(self, gain: np.ndarray):
        self.actor = torch.nn.Linear(4, 1, bias=False)
        self.set(gain)

    def set(self, gain: np.ndarray) -> None:
        with torch.no_grad():
            self.actor.weight.copy_(torch.as_tensor(gain, dtype=torch.float32))

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        with torch.no_grad():
            return self.actor(torch.as_tensor(obs, dtype=torch.float32)).clamp(-1, 1).numpy()


def test_the_p_value_is_the_signed_rank_tests_exact_one():
    # every one of six paired differences positive: the one ordering of signs out of 2^6 that is as extreme
    assert improvement_p_value(np.arange(1, 7) + 0.5, np.zeros(6)) == pytest.approx(1 / 64)
    # the smallest difference negative: rank sum 20 of 21, reached by 2 of the 64 sign patterns
    assert improvement_p_value(np.array([-1.0, 2, 3, 4, 5, 6]), np.zeros(6)) == pytest.approx(2 / 64)
    assert improvement_p_value(np.ones(6), np.ones(6)) == 1.0
    assert improvement_p_value(np.zeros(6), np.arange(1, 7)) > 0.9


def test_the_guard_deploys_a_better_policy_and_keeps_it_against_a_worse_one():
    agent = _FixedPolicy(-LEANING)
    guard = DeploymentGuard(agent, gym.make(CARTPOLE), seed=0, episodes=6, level=0.05)
    obs = np.array([0.0, 0.0, 0.1, 0.0], dtype=np.float32)
    assert guard.act(obs, deterministic=True) == pytest.approx(agent.act(obs))
    agent.set(LEANING)
    assert guard.test(step=1000) and guard.deployed_step == 1000
    assert guard.act(obs, deterministic=True) == pytest.approx(agent.act(obs))
    agent.set(-LEANING)
    assert not guard.test(step=2000) and guard.deployed_step == 1000
    assert guard.act(obs, deterministic=True) == pytest.approx(-agent.act(obs))  # still the leaning gain


def test_the_guard_counts_every_step_its_tests_play_from_its_own_seeds():
    agent = _FixedPolicy(-LEANING)
    guard = DeploymentGuard(agent, gym.make(CARTPOLE), seed=3, episodes=6, level=0.05)
    agent.set(LEANING)
    guard.test(step=500)
    first = seeding.episode_seeds(seeding.GUARD, 3, 6).start
    played = sum(evaluate_policy(lambda obs, g=g: _FixedPolicy(g).act(obs), gym.make(CARTPOLE), 6, first)["length"]
                 for g in (LEANING, -LEANING))
    assert guard.steps == round(6 * played)
    assert guard.diagnostics(torch.zeros(1, 4))["guard_steps"] == guard.steps


def _short_run(algo: str, seed: int, **guard):
    """A short CartPole run of TD3 (600 steps, updates from step 100) or PPO (three 200-step epochs)."""
    seed_everything(seed)
    env = gym.make(CARTPOLE)
    if algo == "td3":
        agent = TD3(4, 1, 1.0, TD3Config(start_steps=100, update_after=100, update_every=50, batch_size=32, **guard),
                    seed=seed)
        log = train_off_policy(agent, env, gym.make(CARTPOLE), 600, seed=seed, eval_every=200, eval_episodes=2,
                               progress=False)
    else:
        agent = PPO(4, 1, env.action_space.low, env.action_space.high, PPOConfig(steps_per_epoch=200, **guard))
        log = train_on_policy(agent, env, gym.make(CARTPOLE), 600, seed=seed, eval_every=200, eval_episodes=2,
                              progress=False)
    return agent, log


@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_the_agent_trains_the_same_with_the_guard_as_without_it(algo):
    plain, _ = _short_run(algo, 5)
    guarded, log = _short_run(algo, 5, guard_every=200)
    for name, value in plain.actor.state_dict().items():
        assert torch.equal(value, guarded.actor.state_dict()[name])
    evaluations = log[log["kind"] == "eval"]
    assert set(evaluations["deployed_step"]) <= {0, 200, 400, 600}
    assert evaluations["guard_steps"].is_monotonic_increasing and evaluations["guard_steps"].iloc[-1] > 0
    assert guarded.deployed_actor is not guarded.actor


def test_a_guarded_run_saves_the_actor_its_evaluations_played(tmp_path):
    job = Job(CARTPOLE, "pk-td3", seed=1, steps=1500, eval_every=500, eval_episodes=2, variant="guarded",
              config={**PAPER_AS_PRINTED, "guard_every": 250})
    run(job, tmp_path, progress=False)
    last = load_log(job, tmp_path).query("kind == 'eval'").iloc[-1]
    saved = load_agent(job, tmp_path)
    replay = evaluate_policy(lambda obs: saved.act(obs, deterministic=True), job.make_env(), 2,
                             seeding.episode_seeds(seeding.EVALUATION, 1, 2).start)
    assert replay["return"] == pytest.approx(last["return"])


@pytest.mark.parametrize("config", [TD3Config, PPOConfig])
@pytest.mark.parametrize("field, value", [("guard_every", -1), ("guard_episodes", 0), ("guard_level", 0.0)])
def test_a_guard_setting_out_of_range_is_refused_by_name(config, field, value):
    with pytest.raises(ValueError, match=field):
        config(**{field: value})
