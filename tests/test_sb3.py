"""PK policies inside Stable-Baselines3's own SAC, TD3 and PPO (pkpaper.sb3)."""

import tempfile

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from stable_baselines3 import PPO, SAC, TD3

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import reproduce
from pkpaper.recipe import PAPER_AS_PRINTED, Recipe
from pkpaper.runner import Job, build_agent, run
from pkpaper.sb3 import PKPPO, PKSAC, PKTD3, PKActorCriticPolicy, PKSACPolicy, PKTD3Policy, SB3SACConfig, SB3TD3Config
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


# ---------------------------------------------------------------------------------------------
# SB3's algorithms with the recipe (PKSAC, PKTD3, PKPPO)

RECIPE_ALGORITHMS = {"sac": (PKSAC, SAC, PKSACPolicy), "td3": (PKTD3, TD3, PKTD3Policy),
                     "ppo": (PKPPO, PPO, PKActorCriticPolicy)}


def make_recipe(name: str, env_id: str = CARTPOLE, **kwargs):
    task = TASKS[env_id]
    algorithm = RECIPE_ALGORITHMS[name][0]
    return algorithm(gym.make(env_id, **task.env_kwargs), controller=task.controller(), seed=0,
                     **{**ALGORITHMS[name][2], **kwargs}), task


@pytest.mark.parametrize("name", RECIPE_ALGORITHMS)
def test_recipe_algorithm_builds_its_pk_policy_and_acts_as_the_prior(name):
    model, task = make_recipe(name)
    algorithm, stock, policy = RECIPE_ALGORITHMS[name]
    assert isinstance(model, stock) and type(model.policy) is policy
    obs = observations(CARTPOLE)
    with torch.no_grad():
        prior = task.controller()(torch.as_tensor(obs)).numpy()
    expected = np.clip(prior, -1, 1) if name == "ppo" else np.tanh(prior)
    np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], expected, rtol=1e-5, atol=1e-6)
    # SB3's own spelling builds the same model
    explicit = algorithm(policy, gym.make(CARTPOLE), policy_kwargs={"controller": task.controller()}, seed=0,
                         **ALGORITHMS[name][2])
    np.testing.assert_array_equal(explicit.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("name", RECIPE_ALGORITHMS)
def test_learn_calibrates_exploration_then_moves_psi(name):
    model, task = make_recipe(name)
    model.learn(300)
    calibration = model.exploration_calibration
    assert calibration is not None and calibration["fraction"] in (0.3, 0.2, 0.1, 0.05, 0.02, 0.01)
    if name == "sac":
        assert float(model.actor.log_std_bound) == pytest.approx(np.log(calibration["fraction"]))
    elif name == "td3":
        np.testing.assert_allclose(model.action_noise._sigma, calibration["fraction"])
    else:
        # PPO's σ starts at the calibrated one and is learned from there
        np.testing.assert_allclose(model.policy.log_std.detach().exp().numpy(), calibration["sigma"], rtol=0.02)
    assert pk_controller(model).model.psi() != task.initial_psi


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_the_recipes_penalty_enters_the_actor_step(name):
    """With a critic that is constant in the action (and SAC's entropy bonus off), SB3's actor loss
    has no gradient: the stock algorithm leaves δu where it is, the recipe's algorithm pulls it toward zero."""
    recipe_algorithm, stock_algorithm, policy = RECIPE_ALGORITHMS[name]
    residuals = {}
    for algorithm in (recipe_algorithm, stock_algorithm):
        task = TASKS[CARTPOLE]
        # the actor steps at once, whatever the defaults' critic warm-up (SB3's own algorithm ignores the recipe)
        model = algorithm(policy, gym.make(CARTPOLE), seed=0, learning_starts=10_000, batch_size=32,
                          policy_kwargs={"controller": task.controller(), "recipe": Recipe(critic_warmup=0)},
                          **({"ent_coef": 0.0} if name == "sac" else {}))
        model.learn(200)                                      # fills the replay buffer, trains nothing
        for q_net in model.critic.q_networks:
            torch.nn.init.zeros_(q_net[-1].weight)
            torch.nn.init.constant_(q_net[-1].bias, 5.0)       # Q ≡ 5: s = 5, ∂Q/∂a = 0
        model.critic.optimizer.step = lambda *args, **kwargs: None
        actor = model.actor
        last = actor.mu if name == "sac" else actor.mu[-2]
        torch.nn.init.constant_(last.bias, 0.3)                # δu = 0.3 everywhere
        obs = torch.as_tensor(observations(CARTPOLE), dtype=torch.float32)
        model.train(gradient_steps=2, batch_size=32)
        with torch.no_grad():
            residuals[algorithm] = actor.residual(obs).abs().mean().item()
    assert residuals[stock_algorithm] == pytest.approx(0.3)
    assert residuals[recipe_algorithm] < 0.3 - 1e-4


def test_save_and_load_keep_the_recipes_state(tmp_path):
    model, _ = make_recipe("sac")
    model.learn(300)
    model.save(tmp_path / "model")
    loaded = PKSAC.load(tmp_path / "model", env=gym.make(CARTPOLE))
    assert loaded.exploration_calibration == model.exploration_calibration
    state, again = model.policy.state_dict(), loaded.policy.state_dict()
    assert {"actor.log_std_bound", "actor.recipe_unit", "actor.recipe_log_psi0"} <= set(again)
    for key, value in state.items():
        assert torch.equal(value, again[key]), key
    # the anchor ψ₀ is the initial ψ, not the trained one
    assert torch.equal(again["actor.recipe_log_psi0"], TASKS[CARTPOLE].controller().model.log_psi.detach())
    loaded._calibrate_exploration = lambda: pytest.fail("a loaded model calibrated again")
    loaded.learn(50)


def test_ppo_hands_each_rollouts_transitions_to_the_fit(monkeypatch):
    model, _ = make_recipe("ppo")
    batches = []
    monkeypatch.setattr(model.policy, "fit_model", lambda batch: batches.append(batch))
    model.learn(128)
    batch = {key: torch.cat([b[key] for b in batches]) for key in ("obs", "act", "next_obs")}
    assert len(batch["obs"]) == 128
    low, high = (torch.as_tensor(b) for b in (model.action_space.low, model.action_space.high))
    assert bool(((batch["act"] >= low) & (batch["act"] <= high)).all())    # the actions sent, clipped
    # within an episode, a step's next observation is the next step's observation
    continues = (batch["next_obs"][:-1] == batch["obs"][1:]).all(-1)
    assert continues.float().mean() > 0.8
    ended = ~continues
    cartpole = CartPoleEnv()                                        # gymnasium's own termination limits
    limits = torch.tensor([cartpole.x_threshold, np.inf, cartpole.theta_threshold_radians, np.inf])
    assert bool((batch["next_obs"][:-1][ended].abs() > limits).any(-1).all())   # an episode ended by failing


@pytest.mark.parametrize("algorithm", [PKSAC, PKTD3, PKPPO], ids=["sac", "td3", "ppo"])
def test_psis_learning_rate_stays_its_multiple_of_sb3s_schedule(algorithm):
    """SB3's schedule (here linear in the progress, 2e-4 when the optimiser is built) sets every parameter group's
    rate at each training step; ψ's group keeps ``psi_lr_scale`` times it, the other groups the scheduled rate."""
    task = TASKS[CARTPOLE]
    kwargs = {"n_steps": 64, "batch_size": 32} if algorithm is PKPPO else {"learning_starts": 50}
    model = algorithm(gym.make(CARTPOLE), controller=task.controller(), seed=0, learning_rate=lambda left: 1e-4 * (1 + left),
                      recipe=Recipe(psi_lr_scale=0.1, calibrate_exploration=False, critic_warmup=0), **kwargs)
    model.learn(200)
    psi = {id(p) for p in model.pk_module.prior.parameters()}
    rates = {{id(p) for p in group["params"]} <= psi: group["lr"] for group in model.pk_module.optimizer.param_groups}
    scheduled = model.lr_schedule(model._current_progress_remaining)  # at the last training step
    assert scheduled < 1.5e-4
    assert rates == {False: pytest.approx(scheduled), True: pytest.approx(0.1 * scheduled)}


def test_pk_sac_as_printed_is_sb3s_own_sac_with_the_pk_policy():
    task = TASKS[CARTPOLE]
    builds = [lambda: PKSAC(gym.make(CARTPOLE), controller=task.controller(), recipe=Recipe(**PAPER_AS_PRINTED),
                            seed=0, learning_starts=0, batch_size=32),
              lambda: SAC(PKSACPolicy, gym.make(CARTPOLE), policy_kwargs={"controller": task.controller()}, seed=0,
                          learning_starts=0, batch_size=32)]
    models = []
    for build in builds:  # one after the other: SB3 seeds the global generators when it builds a model
        models.append(build())
        models[-1].learn(200)
    assert models[0].exploration_calibration is None
    for (key, value), (other, again) in zip(*(m.policy.state_dict().items() for m in models)):
        assert key == other and torch.equal(value, again), key


def test_sb3_comparison_trains_and_summarises_in_quick_mode(tmp_path):
    reproduce(["sb3_comparison"], quick=True, out=tmp_path, workers=1, progress=False)
    table = pd.read_csv(tmp_path / "sb3_comparison.csv")
    assert list(table["agent"]) == ["sb3-sac", "pk-sb3-sac"] and (table["step"] == 600).all()
    log = pd.read_csv(tmp_path / "runs" / "pkpaper__CartPoleContinuous-v0" / "pk-sb3-sac" / "seed0.csv")
    evals = log[log["kind"] == "eval"]
    assert list(evals["step"]) == [0, 300, 600] and (log["kind"] == "train").any()
    assert evals["psi_length"].iloc[-1] != TASKS[CARTPOLE].initial_psi["length"]   # the actor's own ψ is logged


def test_an_sb3_run_with_the_same_seed_gives_the_same_log_and_leaves_no_temporary_folder(tmp_path, monkeypatch):
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))  # where SB3's default logger would make SB3-<date>
    job = Job(CARTPOLE, "pk-sb3-sac", 0, 200, eval_every=100, eval_episodes=1)
    logs = [pd.read_csv(run(job, tmp_path / name, progress=False)).drop(columns="wall_time") for name in ("a", "b")]
    pd.testing.assert_frame_equal(*logs)
    assert not list(temporary.glob("SB3-*"))


def test_pksacs_linear_region_weight_uses_the_prior_in_sb3s_rescaled_units():
    """On Pendulum-v1 (box ±2) the weight is the slope of tanh at û/2, the pre-tanh mean SB3's actor forms, not at û."""
    from pkpaper.envs import PENDULUM
    model = PKSAC(gym.make("Pendulum-v1"), controller=TASKS[PENDULUM].controller(), recipe=Recipe(psi_penalty=0.0,
                  linear_region=True), learning_starts=0, seed=0)
    actor = model.actor
    with torch.no_grad():
        actor.mu.weight.normal_(0, 0.1)  # a residual that is not zero, as after some updates
    angle = torch.linspace(-0.6, 0.6, 16)
    obs = torch.stack([angle.cos(), angle.sin(), torch.zeros(16)], 1)
    with torch.no_grad():
        prior_action = torch.as_tensor(TASKS[PENDULUM].controller()(obs)).double()  # an independent copy, env units
        residual = actor.residual(obs).double()
    slope = 1 - np.tanh(prior_action.numpy() / 2.0) ** 2
    assert slope.min() < 0.5 < slope.max()
    by_hand = float(3.0 * np.mean(slope * residual.numpy() ** 2))
    assert float(actor.regularizer(obs, torch.tensor(3.0)).detach()) == pytest.approx(by_hand, rel=1e-5)


def test_sb3_baselines_train_with_the_jobs_settings_and_summarise_in_quick_mode(tmp_path):
    """SB3's TD3 at its defaults and SB3's SAC with Spinning Up's update schedule: the settings reach SB3's models
    (read back from them), and the summary has each run's evaluations."""
    from pkpaper.experiments import sb3_baselines
    td3, sac = sb3_baselines.jobs(quick=True)
    env = gym.make(td3.env_id)
    for job, expected in ((td3, {"learning_rate": 1e-3, "batch_size": 256, "gradient_steps": 1}),
                          (sac, {"learning_rate": 3e-4, "batch_size": 256, "gradient_steps": 50})):
        model = build_agent(job, env)[0].model
        assert {key: getattr(model, key) for key in expected} == expected
        assert model.train_freq.frequency == job.config.get("train_freq", 1)
    assert isinstance(model, SAC) and model.ent_coef == "auto"
    fixed = build_agent(Job(td3.env_id, "sb3-sac", 0, 10, config=sb3_baselines.SETTINGS["spinup-entropy"]), env)[0].model
    assert float(fixed.ent_coef_tensor) == pytest.approx(0.2)
    reproduce(["sb3_baselines"], quick=True, out=tmp_path, workers=1, progress=False)
    table = pd.read_csv(tmp_path / "sb3_baselines.csv", keep_default_na=False)
    assert list(table[["agent", "setting"]].drop_duplicates().itertuples(index=False, name=None)) == [
        ("sb3-td3", ""), ("sb3-sac", "spinup-schedule")]
    assert list(table.loc[table["agent"] == "sb3-td3", "step"]) == [0, 200, 400]


def test_sb3_configs_refuse_settings_sb3_would_reject_later():
    with pytest.raises(ValueError, match="batch_size"):
        SB3TD3Config(batch_size=0)
    with pytest.raises(ValueError, match="ent_coef"):
        SB3SACConfig(ent_coef=-1.0)


def test_sb3_configs_default_to_sb3s_own_defaults():
    """Every field of SB3SACConfig and SB3TD3Config defaults to the value of SB3's own signature."""
    import dataclasses
    import inspect
    for config, algorithm in ((SB3SACConfig, SAC), (SB3TD3Config, TD3)):
        theirs = inspect.signature(algorithm.__init__).parameters
        for field in dataclasses.fields(config):
            assert field.default == theirs[field.name].default, (config.__name__, field.name)


@pytest.mark.parametrize("name", RECIPE_ALGORITHMS)
def test_without_prior_leaves_the_sb3_policy_its_network_alone(name):
    """Recipe.without_prior in SB3's modules: the untrained policy, whose mean's last layer is zero, acts 0 (the
    centre of CartPole's box) instead of the prior."""
    model, _ = make_recipe(name, recipe=Recipe(without_prior=True))
    actions = model.predict(observations(CARTPOLE), deterministic=True)[0]
    np.testing.assert_array_equal(actions, np.zeros_like(actions))
    with_prior, _ = make_recipe(name)
    assert np.abs(with_prior.predict(observations(CARTPOLE), deterministic=True)[0]).max() > 0.01
