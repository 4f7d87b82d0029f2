"""The registered environments against gymnasium/MuJoCo, and the LQR baselines against pkpaper.dlqr."""

import control
import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from pkpaper.dlqr import lqr_gain
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM, MECANUM
from pkpaper.lqr import LQRPolicy, closed_loop_radius, evaluate
from pkpaper.pk import PKDeterministicActor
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


def _zero_action_fall(**env_kwargs):
    """Step a slightly tilted double pendulum with zero force until the episode ends."""
    env = gym.make(DOUBLE_PENDULUM, **env_kwargs)
    env.reset(seed=0, options={"initial_position": [0.0, 0.05, 0.0]})
    steps, rewards, infos = 0, [], []
    while True:
        _, reward, terminated, truncated, info = env.step(np.zeros(1))
        steps += 1
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            return steps, rewards, infos, terminated


def test_double_pendulum_charges_a_fall_for_the_rest_of_the_horizon():
    steps, rewards, infos, terminated = _zero_action_fall()
    assert terminated and infos[-1]["fallen"] and steps < 1000
    remaining = 1000 - steps
    assert rewards[-1] <= -5 * remaining
    # the charge is the resting fallen state's cost, 2 (−1.2 − 1.2)², per remaining step
    assert infos[-1]["fall_charge"] == pytest.approx(-2 * 2.4**2 * remaining)
    plain = infos[-1]["distance_penalty"] + infos[-1]["velocity_penalty"]
    assert rewards[-1] == pytest.approx(plain + infos[-1]["fall_charge"])


def test_double_pendulum_named_protocols():
    charged_steps, charged, _, _ = _zero_action_fall()
    steps, rewards, infos, terminated = _zero_action_fall(protocol="gymnasium")
    assert terminated and steps == charged_steps and infos[-1]["fall_charge"] == 0
    assert rewards[:-1] == charged[:-1] and rewards[-1] > charged[-1]
    steps, _, infos, terminated = _zero_action_fall(protocol="fixed_horizon")
    assert not terminated and steps == 1000 and any(info["fallen"] for info in infos)
    with pytest.raises(ValueError, match="unknown protocol 'endless'"):
        gym.make(DOUBLE_PENDULUM, protocol="endless")


def test_double_pendulum_exact_lqr_failures_stay_bounded_on_the_default_protocol():
    task = TASKS[DOUBLE_PENDULUM]
    table = evaluate(LQRPolicy(task.controller(task.true_psi), -1, 1), DOUBLE_PENDULUM, 20, seed=10_000,
                     env_kwargs=task.env_kwargs)
    assert table["fell"].any()  # the widened starts do defeat it sometimes
    assert (table["return"] > -1e6).all()
    assert (table.loc[table["fell"], "length"] < 1000).all()


def test_double_pendulum_initial_position_option_and_its_bad_input():
    env = gym.make(DOUBLE_PENDULUM).unwrapped
    env.reset(seed=0, options={"initial_position": [0.1, 0.2, -0.1], "initial_velocity": [0.3, -0.2, 0.1]})
    np.testing.assert_array_equal(env.data.qpos, [0.1, 0.2, -0.1])
    np.testing.assert_array_equal(env.data.qvel, [0.3, -0.2, 0.1])
    env.reset(seed=0, options={"initial_position": [0.0, 0.2, 0.0]})
    np.testing.assert_array_equal(env.data.qvel, np.zeros(3))
    for name in ("initial_position", "initial_velocity"):
        with pytest.raises(ValueError, match=f"{name}.*3 values"):
            env.reset(options={name: [0.0, 0.1]})
        with pytest.raises(ValueError, match=f"{name}.*non-finite"):
            env.reset(options={name: [0.0, np.nan, 0.0]})


def test_cost_table_starts_follow_their_rule():
    """The mildest tilt (0.05 rad steps) at which the exact LQR falls from all three paper velocities,
    and one from which the rail-aware LQR still balances."""
    from pkpaper.experiments.idp_cost_table import LQR, RAIL_AWARE_LQR, TILT, episodes
    from pkpaper.tasks import IDP_RAIL_AWARE

    task = TASKS[DOUBLE_PENDULUM]
    exact = LQRPolicy(task.controller(task.true_psi), -1, 1)
    at_tilt = episodes(exact, LQR, None, task.env_kwargs)
    assert all(row["fell"] and row["rail_hits"] > 0 for row in at_tilt)
    assert not any(row["fell"] for row in episodes(exact, LQR, None, task.env_kwargs, tilt=TILT - 0.05))
    rail_aware = LQRPolicy(IDP_RAIL_AWARE.controller(task.true_psi), -1, 1)
    assert not any(row["fell"] for row in episodes(rail_aware, RAIL_AWARE_LQR, None, task.env_kwargs))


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


@pytest.mark.parametrize("env_id", [CARTPOLE, DOUBLE_PENDULUM])
def test_tanh_saturated_lqr_acts_as_a_fresh_pk_actor(env_id):
    """δu starts at zero, so an untrained PK actor is the LQR squashed by tanh, not clipped."""
    torch.manual_seed(0)
    task = TASKS[env_id]
    env = gym.make(env_id)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    actor = PKDeterministicActor(task.controller(), obs_dim, act_dim, act_limit=1.0)
    squashed, clipped = LQRPolicy(task.controller(), -1, 1, "tanh"), LQRPolicy(task.controller(), -1, 1)
    obs = np.random.default_rng(0).normal(scale=0.5, size=(200, obs_dim)).astype(np.float32)
    with torch.no_grad():
        actions = actor(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(squashed(obs), actions, atol=1e-5)
    assert np.abs(clipped(obs) - actions).max() > 0.1  # the states include saturated ones
    with pytest.raises(ValueError, match="saturation"):
        LQRPolicy(task.controller(), -1, 1, "sigmoid")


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


def test_closed_loop_radius_matches_python_control_on_autodiff_jacobians():
    """The radius of A − BK with A, B of the true model by autodiff (not the closed form the gain path uses) and K
    from control.dlqr on the design model's, against pkpaper.lqr.closed_loop_radius; on Pendulum-v1 the prior at
    ψ₀ does not stabilise the true upright, at the true ψ it does."""
    task = TASKS["Pendulum-v1"]

    def discrete(psi):
        controller = task.controller(psi)
        with torch.no_grad():
            A, B = controller.model.autodiff_jacobians(controller.x_d, controller.u_d)
        return np.eye(A.shape[-1]) + task.tau * A.numpy(), task.tau * B.numpy()
    A, B = discrete(task.true_psi)
    for psi in (task.initial_psi, task.true_psi, {"mass": 0.7, "length": 0.9}):
        K, _, _ = control.dlqr(*discrete(psi), task.Q, task.R)
        expected = np.abs(np.linalg.eigvals(A - B @ K)).max()
        assert closed_loop_radius(task.controller(psi), task.controller(task.true_psi)) == pytest.approx(expected, rel=1e-9)
    assert closed_loop_radius(task.controller(), task.controller(task.true_psi)) > 1
    assert closed_loop_radius(task.controller(task.true_psi), task.controller(task.true_psi)) < 1
    with pytest.raises(ValueError, match="not a reference trajectory"):
        mecanum = TASKS[MECANUM]
        closed_loop_radius(mecanum.controller(), mecanum.controller())
