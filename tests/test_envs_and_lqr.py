"""The registered environments against gymnasium/MuJoCo, and the LQR baselines against pkpaper.dlqr."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from pkpaper.dlqr import lqr_gain
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.tasks import TASKS

pytestmark = pytest.mark.filterwarnings("ignore:.*Box observation space.*:UserWarning")


@pytest.mark.parametrize("env_id", [CARTPOLE, DOUBLE_PENDULUM])
def test_passes_gymnasium_env_checker(env_id):
    # rendering needs pygame / a GL context, which the package does not depend on
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", [CARTPOLE, DOUBLE_PENDULUM])
def test_seeded_reset_is_reproducible(env_id):
    def rollout():
        env = gym.make(env_id, **TASKS[env_id].env_kwargs)
        obs, _ = env.reset(seed=11)
        trace = [obs]
        for a in np.linspace(-0.5, 0.5, 15):
            trace.append(env.step(np.array([a], dtype=np.float32))[0])
        return np.array(trace)

    np.testing.assert_array_equal(rollout(), rollout())


def test_cartpole_continuous_equals_gymnasium_bit_for_bit():
    ours, theirs = gym.make(CARTPOLE), gym.make("CartPole-v1")
    rng = np.random.default_rng(0)
    for episode in range(5):
        obs_a, _ = ours.reset(seed=episode)
        obs_b, _ = theirs.reset(seed=episode)
        assert obs_a.tobytes() == obs_b.tobytes()
        done = False
        while not done:
            discrete = int(rng.integers(2))
            step_a = ours.step(np.array([1.0 if discrete else -1.0], dtype=np.float32))
            step_b = theirs.step(discrete)
            assert step_a[0].tobytes() == step_b[0].tobytes()
            assert step_a[1:4] == step_b[1:4]
            done = step_a[2] or step_a[3]


def test_cartpole_force_is_proportional_and_clipped():
    env = gym.make(CARTPOLE).unwrapped
    env.reset(seed=0)
    start = env._cartpole.state.copy()
    velocities = []
    for a in (0.5, 2.0, 1.0):
        env._cartpole.state = start.copy()
        env.step(np.array([a], dtype=np.float32))
        velocities.append(env._cartpole.state[1] - start[1])
    assert velocities[1] == velocities[2]
    assert velocities[0] == pytest.approx(0.5 * velocities[2], rel=0.05)


def test_double_pendulum_reward_is_the_papers_quadratic_cost():
    env = gym.make(DOUBLE_PENDULUM).unwrapped
    env.reset(seed=2)
    for a in (0.3, -0.2, 0.1):
        _, reward, terminated, truncated, info = env.step(np.array([a]))
        x, _, y = env.data.site_xpos[0]
        v1, v2 = env.data.qvel[1:3]
        assert reward == pytest.approx(-(x**2 + 2 * (y - 1.2) ** 2 + 10 * v1**2 + 20 * v2**2))
        assert not terminated and not truncated


def test_double_pendulum_fixed_horizon_and_optional_termination():
    env = gym.make(DOUBLE_PENDULUM)
    env.reset(seed=0)
    steps, fell = 0, False
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(1))
        steps += 1
        fell |= info["fallen"]
        if terminated or truncated:
            break
    assert fell and not terminated and truncated and steps == 1000
    env = gym.make(DOUBLE_PENDULUM, terminate_when_fallen=True)
    env.reset(seed=0)
    for steps in range(1, 1001):
        _, _, terminated, _, info = env.step(np.zeros(1))
        if terminated:
            break
    assert terminated and info["fallen"] and steps < 1000


def test_double_pendulum_initial_velocity_and_rail():
    env = gym.make(DOUBLE_PENDULUM).unwrapped
    obs, _ = env.reset(seed=0, options={"initial_velocity": [-0.13, -0.13, 0.17]})
    np.testing.assert_array_equal(env.data.qpos, np.zeros(3))
    np.testing.assert_allclose(obs[5:8], [-0.13, -0.13, 0.17])
    hits = [env.step(np.ones(1))[4]["rail_hit"] for _ in range(40)]
    assert not hits[0] and any(hits)


def test_lqr_gain_from_python_control_matches_pkpaper_dlqr():
    for task in TASKS.values():
        controller = task.controller(task.true_psi)
        with torch.no_grad():
            K_ours, _ = lqr_gain(*controller.linear_model(), controller.Q, controller.R)
        K_control = LQRPolicy(controller, -1, 1).K
        np.testing.assert_allclose(K_ours.numpy(), K_control, rtol=1e-8, atol=1e-12 * np.abs(K_control).max())


def test_cartpole_lqr_true_parameters_balance_and_chosen_wrong_ones_fail():
    task = TASKS[CARTPOLE]
    true = evaluate(LQRPolicy(task.controller(task.true_psi), -1, 1), CARTPOLE, episodes=5)
    wrong = evaluate(LQRPolicy(task.controller(), -1, 1), CARTPOLE, episodes=5)
    assert (true["return"] == 500).all()
    assert wrong["return"].mean() < 200
    assert list(wrong.columns) == ["episode", "seed", "return", "length"]


def test_evaluate_reports_rail_hits_for_the_double_pendulum():
    task = TASKS[DOUBLE_PENDULUM]
    table = evaluate(LQRPolicy(task.controller(task.true_psi), -1, 1), DOUBLE_PENDULUM, episodes=2,
                     reset_options={"initial_velocity": [-0.13, -0.13, 0.17]})
    assert {"rail_hits", "fell"} <= set(table.columns)
    assert (table["length"] == 1000).all() and not table["fell"].any()


def test_non_finite_actions_are_rejected():
    for env_id in (CARTPOLE, DOUBLE_PENDULUM):
        env = gym.make(env_id).unwrapped
        env.reset(seed=0)
        with pytest.raises(ValueError, match="non-finite action"):
            env.step(np.array([np.nan]))
