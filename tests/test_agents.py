"""Off-policy agents: determinism, bootstrapping on truncation, PK and MLP actors through one loop."""

import dataclasses

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch

from pkpaper.agents import SAC, TD3, SACConfig, TD3Config, seed_everything, train_off_policy
from pkpaper.envs import CARTPOLE
from pkpaper.pk import PKDeterministicActor, PKSquashedGaussianActor
from pkpaper.recipe import Recipe
from pkpaper.tasks import TASKS

SHORT = dict(start_steps=100, update_after=100, update_every=50, batch_size=32)
ACTOR_STEPS_AT_ONCE = Recipe(critic_warmup=0)
"""The recipe for these short runs: the actor steps from the first update, whatever the defaults' critic warm-up."""


def make_agent(name: str, seed: int):
    seed_everything(seed)
    controller = TASKS[CARTPOLE].controller()
    if name == "sac":
        return SAC(4, 1, 1.0, SACConfig(**SHORT)), None
    if name == "pk-sac":
        actor = PKSquashedGaussianActor(controller, 4, 1, 1.0, ACTOR_STEPS_AT_ONCE)
        return SAC(4, 1, 1.0, SACConfig(**{**SHORT, "start_steps": 0}), actor=actor), controller.model.psi
    if name == "td3":
        return TD3(4, 1, 1.0, TD3Config(**SHORT), seed=seed), None
    actor = PKDeterministicActor(controller, 4, 1, 1.0, ACTOR_STEPS_AT_ONCE)
    return TD3(4, 1, 1.0, TD3Config(**{**SHORT, "start_steps": 0}), actor=actor, seed=seed), controller.model.psi


def run(name: str, seed: int, steps: int = 300) -> pd.DataFrame:
    agent, psi = make_agent(name, seed)
    log = train_off_policy(agent, gym.make(CARTPOLE), gym.make(CARTPOLE), steps, seed=seed, eval_every=150,
                           eval_episodes=1, psi=psi, progress=False)
    return log.drop(columns="wall_time")


@pytest.mark.parametrize("name", ["sac", "pk-sac", "td3", "pk-td3"])
def test_same_seed_same_log(name):
    first, second = run(name, seed=3), run(name, seed=3)
    pd.testing.assert_frame_equal(first, second, check_exact=True)
    assert (first["kind"] == "eval").sum() == 3


def test_pk_agents_log_psi_and_train_it():
    log = run("pk-sac", seed=0)
    psi = log.filter(like="psi_")
    assert list(psi.columns) == ["psi_masscart", "psi_masspole", "psi_length"]
    assert not np.allclose(psi.iloc[0], psi.iloc[-1])


def test_every_agent_steps_adam_in_its_fused_form():
    """One fused kernel per dtype and step, the PK actor's float64 ψ beside its float32 networks included."""
    from pkpaper.agents import VPG, VPGConfig
    from pkpaper.pk import PKGaussianActor

    controller = TASKS[CARTPOLE].controller
    agents = [SAC(4, 1, 1.0, SACConfig(autotune_alpha=True), actor=PKSquashedGaussianActor(controller(), 4, 1, 1.0)),
              TD3(4, 1, 1.0, TD3Config(), actor=PKDeterministicActor(controller(), 4, 1, 1.0)),
              VPG(4, 1, -1, 1, VPGConfig(), actor=PKGaussianActor(controller(), 4, 1))]
    optimisers = [value for agent in agents for value in vars(agent).values() if isinstance(value, torch.optim.Optimizer)]
    assert len(optimisers) == 7
    assert all(optimiser.defaults["fused"] for optimiser in optimisers)


@pytest.mark.parametrize("agent_class", [SAC, TD3])
def test_the_gain_follows_psi_through_the_agents_optimiser_steps(agent_class):
    """After updates that step ψ (fused Adam, then the ψ fit), the kept K is python-control's LQR gain at the new ψ."""
    import control

    controller = TASKS[CARTPOLE].controller()
    actor = (PKSquashedGaussianActor if agent_class is SAC else PKDeterministicActor)(controller, 4, 1, 1.0,
                                                                                       ACTOR_STEPS_AT_ONCE)
    agent = agent_class(4, 1, 1.0, actor=actor)
    rng = np.random.default_rng(0)
    obs = torch.as_tensor(rng.normal(0, 0.05, (100, 4)), dtype=torch.float32)
    batch = {"obs": obs, "act": torch.as_tensor(rng.uniform(-1, 1, (100, 1)), dtype=torch.float32),
             "rew": torch.ones(100), "next_obs": obs + 0.01, "done": torch.zeros(100)}
    psi0 = controller.model.log_psi.detach().clone()
    for _ in range(2):
        agent.update(batch)
    assert not torch.equal(controller.model.log_psi.detach(), psi0)
    with torch.no_grad():
        K = controller.gain()
    A, B = (M.detach().numpy() for M in controller.linear_model())
    expected, _, _ = control.dlqr(A, B, controller.Q.numpy(), controller.R.numpy())
    np.testing.assert_allclose(K.numpy(), expected, rtol=1e-8)


def test_a_pk_sac_update_solves_the_dare_once(monkeypatch):
    """K depends on ψ alone and ψ changes only at the actor step: the critic's target actions and
    the actor loss share one certified solve (the PK module's cost, ``benchmarks/step_profile.py``)."""
    import torch

    import pkpaper.dlqr as dlqr

    agent, _ = make_agent("pk-sac", seed=0)
    batch = {"obs": torch.randn(32, 4) * 0.05, "act": torch.rand(32, 1) * 2 - 1, "rew": torch.ones(32),
             "next_obs": torch.randn(32, 4) * 0.05, "done": torch.zeros(32)}
    solves = []
    if dlqr.kernel() == "numba":  # the compiled kernel's solves (the compiled gain path's, or a batch's), or the NumPy core's
        import pkpaper._dlqr_numba as owner
        names = ["solve", "solve_complex_step"]
    else:
        owner, names = dlqr, ["_solve_and_certify"]
    for name in names:
        monkeypatch.setattr(owner, name, lambda *args, solve=getattr(owner, name): solves.append(1) or solve(*args))
    for k in range(3):
        psi = agent.actor.prior.model.psi()
        agent.update(batch)
        assert len(solves) == k + 1
        assert psi != agent.actor.prior.model.psi()


class RecordingAgent:
    """Acts randomly and records the `done` flags of the batches it is given."""

    def __init__(self, action_space):
        self.config = SACConfig(start_steps=0, update_after=20, update_every=10, batch_size=64, buffer_size=1000)
        self.space = action_space
        self.done_flags = []

    def act(self, obs, deterministic=False):
        return self.space.sample()

    def update(self, batch):
        self.done_flags.append(batch["done"].numpy())


@pytest.mark.parametrize("env_id,max_steps,expect_terminal", [("Pendulum-v1", 10, False), (CARTPOLE, 500, True)])
def test_truncation_is_bootstrapped_termination_is_not(env_id, max_steps, expect_terminal):
    env = gym.make(env_id, max_episode_steps=max_steps)
    agent = RecordingAgent(env.action_space)
    env.action_space.seed(0)
    train_off_policy(agent, env, gym.make(env_id, max_episode_steps=max_steps), 200, seed=0, eval_every=1000,
                     eval_episodes=1, progress=False)
    flags = np.concatenate(agent.done_flags)
    assert flags.any() == expect_terminal


def test_cut_at_horizon_truncates_training_episodes_at_the_discounts_horizon_and_bootstraps_through_the_cut():
    """Pendulum-v1 never terminates and its own limit is 200 steps: with γ = 0.9 every training episode lasts
    1/(1 − 0.9) = 10 steps, no replayed transition is terminal, and the evaluation episodes keep their 200."""
    env = gym.make("Pendulum-v1")
    agent = RecordingAgent(env.action_space)
    agent.config = SACConfig(**{**dataclasses.asdict(agent.config), "gamma": 0.9, "cut_at_horizon": True})
    log = train_off_policy(agent, env, gym.make("Pendulum-v1"), 200, seed=0, eval_every=100, eval_episodes=1,
                           progress=False)
    assert (log.loc[log["kind"] == "train", "length"] == 10).all() and (log["kind"] == "train").sum() == 20
    assert (log.loc[log["kind"] == "eval", "length"] == 200).all()
    assert not np.concatenate(agent.done_flags).any()
    assert agent.config.episode_cut == 10 and SACConfig().episode_cut is None  # the limit the results page reads
