"""PK policies inside Stable-Baselines3's own SAC, TD3 and PPO (pkpaper.sb3)."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC, TD3

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.sb3 import PKActorCriticPolicy, PKSACPolicy, PKTD3Policy
from pkpaper.tasks import TASKS

ALGORITHMS = {
    "sac": (SAC, PKSACPolicy, {"learning_starts": 0, "batch_size": 32}),
    "td3": (TD3, PKTD3Policy, {"learning_starts": 0, "batch_size": 32}),
    "ppo": (PPO, PKActorCriticPolicy, {"n_steps": 64, "batch_size": 32, "n_epochs": 2}),
}


def make(name: str, env_id: str = CARTPOLE):
    algorithm, policy, kwargs = ALGORITHMS[name]
    task = TASKS[env_id]
    env = gym.make(env_id, **task.env_kwargs)
    return algorithm(policy, env, policy_kwargs={"controller": task.controller()}, seed=0, **kwargs), task


def pk_controller(model):
    return model.policy.controller if isinstance(model, PPO) else model.policy.actor.controller


def observations(env_id: str, count: int = 16) -> np.ndarray:
    env = gym.make(env_id, **TASKS[env_id].env_kwargs)
    return np.stack([env.reset(seed=seed)[0] for seed in range(count)])


@pytest.mark.parametrize("env_id", [CARTPOLE, DOUBLE_PENDULUM])
@pytest.mark.parametrize("name", ALGORITHMS)
def test_untrained_policy_is_the_prior(name, env_id):
    model, task = make(name, env_id)
    obs = observations(env_id)
    actions, _ = model.predict(obs, deterministic=True)
    with torch.no_grad():
        prior = task.controller()(torch.as_tensor(obs)).numpy()
    # SAC and TD3 squash in SB3's [−1, 1] units (both boxes here are [−1, 1]); PPO's mean is
    # unsquashed and clipped to the box by SB3
    expected = np.clip(prior, -1, 1) if name == "ppo" else np.tanh(prior)
    np.testing.assert_allclose(actions, expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_learn_moves_psi_and_save_load_round_trips_it(name, tmp_path):
    model, task = make(name)
    model.learn(200)
    psi = pk_controller(model).model.psi()
    assert psi != task.initial_psi
    model.save(tmp_path / "model")
    loaded = type(model).load(tmp_path / "model")
    assert pk_controller(loaded).model.psi() == psi
    for (key, value), (other, again) in zip(model.policy.state_dict().items(), loaded.policy.state_dict().items()):
        assert key == other and torch.equal(value, again), key


def test_td3_target_actor_has_its_own_lagging_psi():
    model, _ = make("td3")
    model.learn(200)
    actor, target = model.policy.actor.controller.model, model.policy.actor_target.controller.model
    assert all(a is not b for a, b in zip(actor.parameters(), target.parameters()))
    assert actor.psi() != target.psi()


def test_bad_controller_is_rejected():
    env = gym.make(CARTPOLE)
    with pytest.raises(TypeError, match="PKController"):
        SAC(PKSACPolicy, env, policy_kwargs={"controller": torch.nn.Linear(4, 1)})
    mecanum_controller = TASKS["pkpaper/MecanumTrack-v0"].controller()
    with pytest.raises(ValueError, match="2 action"):
        PPO(PKActorCriticPolicy, env, policy_kwargs={"controller": mecanum_controller})
