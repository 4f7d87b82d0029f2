"""Mecanum simulator and its partial model against independent references: textbook Mecanum
kinematics, the closed-form unicycle arc, gymnasium's env checker, python-control's LQR."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from pkpaper.envs import MECANUM
from pkpaper.envs import mecanum
from pkpaper.lqr import LQRPolicy
from pkpaper.models import UnicycleModel
from pkpaper.tasks import TASKS


def test_kinematics_match_the_textbook_mecanum_formulas():
    # Taheri et al. (2015): ω_i r = v_x ∓ v_y ∓ k ω for FL, FR, RL, RR and the r/4 forward kinematics
    k = mecanum.HALF_BASE_PLUS_TRACK
    forward = 0.25 * np.array([[1, 1, 1, 1], [-1, 1, 1, -1], [-1 / k, 1 / k, -1 / k, 1 / k]])
    np.testing.assert_allclose(mecanum._FK, forward, atol=1e-12)
    v = np.array([0.3, -0.1, 0.7])
    np.testing.assert_allclose(mecanum._FK @ mecanum._IK @ v, v, atol=1e-12)


def exact_unicycle_step(pose, v, w, T):
    x, y, th = pose
    if abs(w) < 1e-12:
        return np.array([x + v * T * math.cos(th), y + v * T * math.sin(th), th])
    return np.array([x + v / w * (math.sin(th + w * T) - math.sin(th)),
                     y - v / w * (math.cos(th + w * T) - math.cos(th)), th + w * T])


def test_without_slip_and_lag_the_plant_is_the_unicycle_up_to_integration_error():
    env = gym.make(MECANUM, config="ideal").unwrapped
    env.reset(seed=0, options={"start": "lower"})
    model = UnicycleModel()
    pose, command = env.pose.copy(), np.zeros(2)
    worst_exact = worst_model = 0.0
    for k in range(60):
        action = np.array([0.9 if k < 10 else 0.0, 0.5 * math.sin(k / 4)])  # within the v, ω bounds
        previous = np.array([*pose, *command])
        env.step(action)
        command = np.clip(command + [mecanum.DV_MAX * action[0], mecanum.DW_MAX * action[1]],
                          [-mecanum.V_MAX, -mecanum.W_MAX], [mecanum.V_MAX, mecanum.W_MAX])
        pose = exact_unicycle_step(pose, *command, mecanum.CONTROL_PERIOD)
        worst_exact = max(worst_exact, np.abs(env.pose - pose).max())
        with torch.no_grad():
            euler = model.dynamics(torch.as_tensor(previous), torch.as_tensor(action)).numpy()
        worst_model = max(worst_model, np.abs(env.pose - euler[:3]).max())
        pose = env.pose.copy()
    assert worst_exact < 1e-9  # RK4 at 0.01 s on a constant-velocity arc
    # the partial model's Euler step differs by O(T² v ω)
    assert worst_model < 0.5 * mecanum.CONTROL_PERIOD**2 * mecanum.V_MAX * mecanum.W_MAX


@pytest.mark.parametrize("config", ["ideal", "sim", "real"])
def test_passes_gymnasium_env_checker(config):
    check_env(gym.make(MECANUM, config=config).unwrapped, skip_render_check=True)


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(action)
        trace.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return trace


def test_seeded_episodes_are_reproducible_and_seeds_differ():
    actions = np.random.default_rng(0).uniform(-1, 1, (100, 2))
    first = rollout(gym.make(MECANUM, config="real"), 7, actions)
    again = rollout(gym.make(MECANUM, config="real"), 7, actions)
    other = rollout(gym.make(MECANUM, config="real"), 8, actions)
    assert all(np.array_equal(a, b) for a, b in zip(first, again)) and len(first) == len(again)
    assert not np.array_equal(first[5], other[5])


def drive_off(termination_penalty):
    env = gym.make(MECANUM, config="sim", termination_penalty=termination_penalty)
    env.reset(seed=0, options={"start": "upper"})
    for step in range(1, mecanum.EPISODE_STEPS + 1):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 1.0]))  # spiral away from the path
        if terminated:
            return step, reward, info
    raise AssertionError("never left the path")


def test_termination_charges_the_remaining_steps():
    step, reward, info = drive_off(True)
    remaining = mecanum.EPISODE_STEPS - step
    assert abs(info["e_y"]) > mecanum.MAX_TRACKING_ERROR or not -3 <= info["pose"][1] <= 3
    assert info["penalty"] == pytest.approx(info["cost"] * remaining) and remaining > 0
    assert reward == pytest.approx(-info["cost"] * (remaining + 1))
    # every remaining step would cost at least MAX_TRACKING_ERROR² on a path it had left
    assert info["cost"] >= mecanum.MAX_TRACKING_ERROR**2
    _, reward_free, info_free = drive_off(False)
    assert info_free["penalty"] == 0 and reward_free == pytest.approx(-info_free["cost"])


def test_bad_actions_and_options_are_rejected():
    env = gym.make(MECANUM).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite action"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="unknown start"):
        env.reset(options={"start": "middle"})
    with pytest.raises(ValueError, match="unknown Mecanum configuration"):
        mecanum.MecanumTrackEnv(config="mars")


def test_nominal_lqr_tracks_from_both_starts_and_the_gain_schedule_wraps():
    task = TASKS[MECANUM]
    controller = task.controller()
    assert int(controller.nearest(torch.tensor([2 * math.pi - 0.01]))) == 0
    policy = LQRPolicy(controller, -1, 1)
    assert policy.K.shape == (64, 2, 5)
    for start in ("upper", "lower"):
        env = gym.make(MECANUM, config="sim")
        obs, _ = env.reset(seed=0, options={"start": start})
        cost, done = 0.0, False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            cost += info["cost"]
            done = terminated or truncated
        assert not terminated and cost < 60 and abs(info["e_y"]) < 0.1


def test_unicycle_linearisation_matches_finite_differences_and_carries_gradients_to_the_gains():
    model = UnicycleModel(speed_gain=0.9, turn_gain=0.8)
    x = torch.tensor([1.0, 0.5, 0.3, 0.35, 0.1], dtype=torch.float64)
    u = torch.tensor([0.2, -0.4], dtype=torch.float64)
    A, B = model.linearize(x, u)
    eps = 1e-6
    for j in range(5):
        dx = torch.zeros(5, dtype=torch.float64)
        dx[j] = eps
        fd = (model.dynamics(x + dx, u) - model.dynamics(x - dx, u)) / (2 * eps)
        torch.testing.assert_close(A[:, j], fd.detach(), atol=1e-8, rtol=1e-8)
    (A.sum() + B.sum()).backward()
    assert model.log_psi.grad is not None and bool((model.log_psi.grad.abs() > 0).all())
