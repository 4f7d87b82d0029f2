"""The PK training recipe: which parameters its penalties reach, that switched off it leaves the stock
algorithm, exploration calibration against rollouts, the freezing switches, validation, and the ablation's
quick mode."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch

from pkpaper.agents import PPO, SAC, TD3, VPG, PPOConfig, SACConfig, TD3Config, VPGConfig, evaluate_policy, train_off_policy
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import reproduce
from pkpaper.experiments import pk_ablation
from pkpaper.lqr import LQRPolicy
from pkpaper.networks import DeterministicActor, GaussianActor, SquashedGaussianActor
from pkpaper.pk import PKDeterministicActor, PKGaussianActor, PKSquashedGaussianActor
from pkpaper.models.cartpole import TRUE_PARAMETERS as CARTPOLE_TRUE
from pkpaper import seeding
from pkpaper.agents.common import initial_exploration
from pkpaper.recipe import (CALIBRATION_EPISODES, EXPLORATION_GRID, FIT_DAMPING, FIT_TRANSITIONS, PAPER_AS_PRINTED, Recipe,
                            calibrate_exploration)
from pkpaper.tasks import TASKS

OBS = torch.as_tensor(np.random.default_rng(0).normal(0, 0.1, (32, 4)), dtype=torch.float32)


def pk_sac(**recipe):
    torch.manual_seed(0)
    actor = PKSquashedGaussianActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(**recipe))
    with torch.no_grad():  # a residual that is not zero, as after some updates
        actor.mu_layer.weight.normal_(0, 0.1)
    return SAC(4, 1, 1.0, SACConfig(), actor=actor)


def gradients(actor, loss):
    actor.zero_grad()
    loss.backward()
    named = dict(actor.named_parameters())
    return {name: p.grad is not None and bool(p.grad.abs().sum() > 0) for name, p in named.items()}


def test_residual_penalty_reaches_the_residual_only():
    agent = pk_sac(residual_penalty=1.0, psi_penalty=0.0)
    reached = gradients(agent.actor, agent.actor.regularizer(OBS, torch.tensor(5.0)))
    assert reached["mu_layer.weight"] and reached["trunk.0.weight"]
    assert not any(reached[name] for name in reached if name.startswith(("prior.", "log_std_layer.")))


def test_psi_penalty_pulls_log_psi_back_to_its_start_and_reaches_nothing_else():
    agent = pk_sac(residual_penalty=0.0, psi_penalty=0.5)
    log_psi = agent.actor.prior.model.log_psi
    assert float(agent.actor.regularizer(OBS, torch.tensor(2.0)).detach()) == 0.0  # at ψ₀
    length = agent.actor.prior.model.unknown_names.index("length")
    with torch.no_grad():
        log_psi[length] += 0.3
    penalty = agent.actor.regularizer(OBS, torch.tensor(2.0))
    assert float(penalty.detach()) == pytest.approx(2.0 * 0.5 * 0.3**2, rel=1e-6)
    agent.actor.zero_grad()
    penalty.backward()
    assert log_psi.grad[length] > 0 and log_psi.grad.count_nonzero() == 1
    assert all(p.grad is None or not p.grad.any() for name, p in agent.actor.named_parameters()
               if name != "prior.model.log_psi")


def test_switched_off_the_recipe_leaves_the_stock_algorithm():
    printed = Recipe(**PAPER_AS_PRINTED)
    for agent in (pk_sac(**PAPER_AS_PRINTED),
                  TD3(4, 1, 1.0, TD3Config(), actor=PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, printed)),
                  VPG(4, 1, -1, 1, VPGConfig(), actor=PKGaussianActor(TASKS[CARTPOLE].controller(), 4, 1, printed))):
        assert agent.actor.regularizer(OBS, torch.tensor(1.0)) is None
        optimised = [p for group in agent.pi_optimizer.param_groups for p in group["params"]]
        assert len(optimised) == len(list(agent.actor.parameters()))
        assert all(a is b for a, b in zip(optimised, agent.actor.parameters()))
    # and no calibration: TD3 keeps its stock noise, SAC its initialised σ head
    td3 = TD3(4, 1, 1.0, TD3Config(start_steps=0, update_after=10**6),
              actor=PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, printed))
    log = train_off_policy(td3, gym.make(CARTPOLE), gym.make(CARTPOLE), 10, seed=0, eval_every=10, eval_episodes=1,
                           progress=False)
    assert td3.act_noise == 0.1 and set(log["act_noise"].dropna()) == {0.1}
    assert not hasattr(td3, "exploration_calibration")


def test_plain_actors_add_nothing_to_their_agents():
    for actor in (DeterministicActor(4, 1, 1.0), SquashedGaussianActor(4, 1, 1.0), GaussianActor(4, 1)):
        assert actor.regularizer(OBS, torch.tensor(1.0)) is None
        (group,) = actor.parameter_groups(1e-3)
        assert all(a is b for a, b in zip(group["params"], actor.parameters())) and group["lr"] == 1e-3
        assert actor.calibrate_exploration(lambda obs: np.zeros(1), gym.make(CARTPOLE), 0) is None


def test_the_baseline_agents_know_nothing_of_the_recipe():
    import ast
    import inspect

    import pkpaper.agents.off_policy as off_policy
    import pkpaper.agents.on_policy as on_policy
    import pkpaper.agents.sac as sac
    import pkpaper.agents.td3 as td3
    for module in (sac, td3, off_policy, on_policy):
        imported = {node.module for node in ast.walk(ast.parse(inspect.getsource(module)))
                    if isinstance(node, ast.ImportFrom)}
        assert not imported & {"pkpaper.recipe", "pkpaper.pk"}, module.__name__
    config_fields = {f for config in (SACConfig, TD3Config, VPGConfig, PPOConfig) for f in config.__dataclass_fields__}
    assert not config_fields & set(Recipe.__dataclass_fields__)


@pytest.mark.parametrize("field, value, allowed", [
    ("residual_penalty", -1.0, "≥ 0"), ("psi_penalty", -1e-3, "≥ 0"), ("exploration_keep", 0.0, r"in \(0, 1\]"),
    ("exploration_keep", 1.5, r"in \(0, 1\]"), ("psi_lr_scale", 0.0, "> 0"),
    ("critic_warmup", -1, "an integer ≥ 0"), ("exploration_reference", 0.0, r"in \(0, 1\]"), ("critic_warmup", 1.5, "an integer ≥ 0"),
    ("exploration_scale", 0.0, "> 0"), ("psi_fit_steps", -1, "an integer ≥ 0")])
def test_recipe_values_out_of_range_are_refused(field, value, allowed):
    with pytest.raises(ValueError, match=f"Recipe.{field} must be {allowed}, got"):
        Recipe(**{field: value})


def test_calibration_picks_the_largest_scale_that_keeps_the_return():
    env = gym.make(CARTPOLE)
    act = LQRPolicy(TASKS[CARTPOLE].controller(TASKS[CARTPOLE].true_psi), -1, 1)  # an LQR that balances
    result = calibrate_exploration(act, env, keep=0.9, seed=7)
    assert result["prior_return"] == evaluate_policy(act, env, 5, 7)["return"] == 500
    floor, gap = result["random_return"], result["prior_return"] - result["random_return"]
    assert floor < 60
    tried = list(result["returns"])
    assert tried == list(EXPLORATION_GRID[:len(tried)]) and tried[-1] == result["fraction"]
    assert result["returns"][result["fraction"]] - floor >= 0.9 * gap
    assert all(result["returns"][f] - floor < 0.9 * gap for f in tried[:-1])
    # gymnasium's CartPole pays 1 per step: the steps of every episode the calibration played are its returns' sum
    played = [result["prior_return"], result["random_return"], *result["returns"].values()]
    assert result["steps"] == round(CALIBRATION_EPISODES * sum(played))
    # a policy no better than random tolerates the largest noise
    assert calibrate_exploration(lambda obs: np.ones(1, np.float32), env, 0.9, seed=7)["fraction"] == EXPLORATION_GRID[0]
    with pytest.raises(ValueError, match="exploration_keep"):
        calibrate_exploration(act, env, keep=1.5, seed=7)


def test_set_exploration_in_each_agent():
    sac = pk_sac()
    sac.set_exploration(0.05)
    _, logp = sac.actor(OBS)
    std = sac.actor.log_std_layer(sac.actor.trunk(OBS)).exp()
    np.testing.assert_allclose(std.detach().numpy(), 0.05, rtol=1e-6)
    with torch.no_grad():  # learning may shrink σ, never widen it
        sac.actor.log_std_layer.bias += 1.0
    assert float(sac.actor.diagnostics(OBS)["std_mean"]) == pytest.approx(0.05)
    sac.actor.log_std_layer.bias.data -= 2.0
    assert float(sac.actor.diagnostics(OBS)["std_mean"]) == pytest.approx(0.05 / np.e**1, rel=1e-5)
    td3 = TD3(4, 1, 2.0, TD3Config())
    td3.set_exploration(0.1)
    assert td3.act_noise == pytest.approx(0.05)
    ppo = PPO(4, 1, -1, 1, PPOConfig(), actor=PKGaussianActor(TASKS[CARTPOLE].controller(), 4, 1))
    ppo.set_exploration(0.02)
    assert float(ppo.actor.log_std.detach().exp()) == pytest.approx(0.02)


def test_freezing_keeps_one_part_fixed_through_training():
    def train(**recipe):
        torch.manual_seed(0)
        # the actor steps from the first update, ψ at the actor's rate: whatever the defaults' warm-up and ψ's rate
        actor = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0,
                                     Recipe(critic_warmup=0, psi_lr_scale=1.0, **recipe))
        agent = TD3(4, 1, 1.0, TD3Config(start_steps=0, update_after=50, update_every=50, batch_size=32), actor=actor)
        psi = dict(actor.prior.model.psi())
        train_off_policy(agent, gym.make(CARTPOLE), gym.make(CARTPOLE), 300, seed=0, eval_every=300,
                         eval_episodes=1, progress=False)
        return psi, actor
    psi, actor = train(freeze_psi=True)
    assert actor.prior.model.psi() == psi and float(actor.residual(OBS).detach().abs().max()) > 0
    psi, actor = train(freeze_residual=True)
    assert actor.prior.model.psi() != psi and float(actor.residual(OBS).detach().abs().max()) == 0
    (group,) = actor.parameter_groups(1e-3)
    assert group["params"] == [actor.prior.model.log_psi] and group["lr"] == 1e-3
    actor.recipe = Recipe(psi_lr_scale=0.1)
    rest, psi_group = actor.parameter_groups(1e-3)
    assert psi_group["params"] == [actor.prior.model.log_psi]
    assert psi_group["lr"] == pytest.approx(1e-4) and rest["lr"] == 1e-3 and len(rest["params"]) == len(actor.residual_parameters())


def test_ablation_quick_mode_end_to_end(tmp_path):
    reproduce(["pk_ablation"], quick=True, out=tmp_path, workers=2, progress=False)
    table = pd.read_csv(tmp_path / "pk_ablation.csv")
    assert set(table["variant"]) == set(pk_ablation.QUICK_VARIANTS) and len(table) == 2
    by_variant = table.set_index("variant")
    assert by_variant.loc["paper", "prior_return"] == by_variant.loc["recipe", "prior_return"]  # same prior
    assert np.isnan(by_variant.loc["paper", "exploration"]) and by_variant.loc["recipe", "exploration"] in EXPLORATION_GRID
    logs = {v: pd.read_csv(tmp_path / "runs" / "pkpaper__CartPoleContinuous-v0" / f"pk-td3-ablation-{v}" / "seed0.csv")
            for v in pk_ablation.QUICK_VARIANTS}
    assert set(logs["paper"]["algo"]) == {"pk-td3-ablation-paper"}
    assert logs["paper"]["act_noise"].dropna().eq(0.1).all()


def test_ablation_aggregate_by_hand():
    """Five double-pendulum runs of one variant: IQMs over seeds (the mean of the middle three of five) of the
    final and the lowest balance rate, the worst return over the prior's, and the seeds that reached 475 (none)."""
    rows = [{"env": DOUBLE_PENDULUM, "variant": "recipe", "algo": "pk-sac", "seed": seed, "prior_return": -100.0,
             "prior_balance": 0.6, "steps_to_threshold": np.nan, "min_return": -100.0 * ratio, "min_balance": lowest,
             "final_return": -50.0, "final_balance": final, "mean_return": -80.0, "exploration": 0.05}
            for seed, (ratio, lowest, final) in enumerate(((1.0, 0.0, 0.2), (2.0, 0.2, 0.4), (3.0, 0.4, 0.6),
                                                           (4.0, 0.6, 0.8), (5.0, 0.8, 1.0)))]
    row = pk_ablation.aggregate(pd.DataFrame(rows)).loc[(DOUBLE_PENDULUM, "PK-SAC", "recipe")]
    assert row["final balance"] == pytest.approx(0.6) and row["lowest balance"] == pytest.approx(0.4)
    assert row["min / prior"] == pytest.approx(3.0) and row["final return"] == pytest.approx(-50.0)
    assert row["lowest balance low"] <= 0.4 <= row["lowest balance high"] and row["final return low"] == pytest.approx(-50.0)
    assert row["reached 475"] == "0/5" and row["prior balance"] == pytest.approx(0.6) and row["exploration"] == 0.05


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_the_residual_penalty_reuses_the_actor_losss_own_residual(algo, monkeypatch):
    """One pass of the residual network per actor update: the δu penalty takes the residual that
    the actor loss's forward pass computed on the same batch, and its gradient is that of a fresh pass."""
    torch.manual_seed(0)
    controller = TASKS[CARTPOLE].controller()
    if algo == "sac":
        actor = PKSquashedGaussianActor(controller, 4, 1, 1.0)
        head = actor.mu_layer
        forward = lambda: actor(OBS, deterministic=True)[0]  # noqa: E731
    elif algo == "td3":
        actor = PKDeterministicActor(controller, 4, 1, 1.0)
        head = actor.net[-2]
        forward = lambda: actor(OBS)  # noqa: E731
    else:
        actor = PKGaussianActor(controller, 4, 1)
        head = actor.net[-2]
        forward = lambda: actor.distribution(OBS).mean  # noqa: E731
    with torch.no_grad():  # a residual that is not zero, as after some updates
        head.weight.normal_(0, 0.1)

    def gradient(reuse: bool):
        actor.zero_grad()
        out = forward()
        if not reuse:
            actor._seen_residual = None
        (out.sum() + actor.regularizer(OBS, torch.tensor(3.0))).backward()
        return [p.grad.clone() for p in actor.parameters() if p.grad is not None]

    fresh = gradient(reuse=False)
    calls = []
    monkeypatch.setattr(actor, "residual", lambda obs: calls.append(obs) or type(actor).residual(actor, obs))
    reused = gradient(reuse=True)
    assert calls == []
    for a, b in zip(reused, fresh):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
    # another batch, or no forward pass with autograd before: a fresh pass
    with torch.no_grad():
        forward()
    actor.regularizer(OBS, torch.tensor(1.0))
    assert len(calls) == 1


def test_the_calibration_sets_the_residual_unit_and_the_trust_in_the_prior():
    """δu's unit is the calibrated σ in the units the actor forms its mean in; the trust is
    2w − 1 (≥ 0) for w the share of episodes the prior wins against uniform random actions."""
    env = gym.make(CARTPOLE)
    balancing = LQRPolicy(TASKS[CARTPOLE].controller(TASKS[CARTPOLE].true_psi), -1, 1)
    pushing = lambda obs: np.ones((len(obs), 1), np.float32)  # noqa: E731  falls sooner than random actions do
    for policy, trust in ((balancing, 1.0), (pushing, 0.0)):
        actor = PKSquashedGaussianActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0,
                                        Recipe(residual_in_exploration_units=True, trust_scaled=True))
        result = actor.calibrate_exploration(policy, env, seed=3)
        assert float(actor.recipe_trust) == trust == max(0.0, 2 * result["prior_wins"] - 1)
        assert float(actor.recipe_unit) == result["fraction"]
    gaussian = PKGaussianActor(TASKS[CARTPOLE].controller(), 4, 1, Recipe(residual_in_exploration_units=True))
    result = gaussian.calibrate_exploration(balancing, gym.make(CARTPOLE), seed=3)
    assert float(gaussian.recipe_unit) == result["sigma"]


def test_exploration_scale_widens_the_agents_noise_and_keeps_the_calibrated_unit():
    """With ``exploration_scale`` the agent explores at that multiple of the fraction which the calibration, run on its
    own (:func:`calibrate_exploration` of the agent's deterministic policy, from the same seeds), measures, capped at the
    box; δu's unit stays the measured fraction."""
    env = gym.make(CARTPOLE)
    for scale in (1.0, 2.0, 1000.0):
        actor = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(exploration_scale=scale))
        agent = TD3(4, 1, 1.0, TD3Config(), actor=actor)
        first = seeding.episode_seeds(seeding.CALIBRATION, 3, CALIBRATION_EPISODES).start
        measured = calibrate_exploration(lambda obs: agent.act(obs, deterministic=True), env, 0.5, first)["fraction"]
        result = initial_exploration(agent, env, seed=3)
        assert float(actor.recipe_unit) == measured < 1
        assert agent.act_noise == pytest.approx(min(1.0, scale * measured)) == result["fraction"]
        assert result.get("calibrated_fraction", measured) == measured


def test_the_penalty_in_exploration_units_and_scaled_by_trust():
    base = pk_sac(psi_penalty=0.5, linear_region=False)
    scaled = pk_sac(psi_penalty=0.5, residual_in_exploration_units=True, trust_scaled=True, linear_region=False)
    for agent in (base, scaled):
        with torch.no_grad():
            agent.actor.prior.model.log_psi += 0.2
    scaled.actor.recipe_unit.fill_(0.05)
    scaled.actor.recipe_trust.fill_(0.6)
    residual = base.actor.residual(OBS).detach()
    by_hand = 3.0 * 0.6 * ((residual / 0.05).pow(2).mean() + 0.5 * 3 * 0.2**2)
    assert float(scaled.actor.regularizer(OBS, torch.tensor(3.0)).detach()) == pytest.approx(float(by_hand), rel=1e-5)
    scaled.actor.recipe = Recipe(psi_penalty=0.5, residual_in_exploration_units=True, trust_scaled=True,
                                 exploration_reference=0.25, linear_region=False)
    by_hand = 3.0 * 0.6 * ((residual / 0.2).pow(2).mean() + 0.5 * 3 * 0.2**2)  # unit 0.05 / 0.25
    assert float(scaled.actor.regularizer(OBS, torch.tensor(3.0)).detach()) == pytest.approx(float(by_hand), rel=1e-5)
    assert float(base.actor.regularizer(OBS, torch.tensor(3.0)).detach()) == pytest.approx(
        float(3.0 * (residual.pow(2).mean() + 0.5 * 3 * 0.2**2)), rel=1e-5)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_during_the_critic_warmup_only_the_critics_learn(algo):
    torch.manual_seed(0)
    recipe = Recipe(critic_warmup=4)
    if algo == "sac":
        agent = SAC(4, 1, 1.0, SACConfig(), actor=PKSquashedGaussianActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, recipe))
    else:
        agent = TD3(4, 1, 1.0, TD3Config(policy_delay=1),
                    actor=PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, recipe))
    rng = np.random.default_rng(0)
    batch = {"obs": OBS, "act": torch.as_tensor(rng.uniform(-1, 1, (32, 1)), dtype=torch.float32),
             "rew": torch.ones(32), "next_obs": OBS, "done": torch.zeros(32)}

    def snapshot(module):
        return [p.detach().clone() for p in module.parameters()]

    actor, critic = snapshot(agent.actor), snapshot(agent.q1)
    for _ in range(4):
        agent.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(actor, agent.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic, agent.q1.parameters()))
    agent.update(batch)
    assert not all(torch.equal(a, b) for a, b in zip(actor, agent.actor.parameters()))


def test_an_actor_saved_before_the_calibration_was_kept_loads():
    actor = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0)
    old = {k: v for k, v in actor.state_dict().items() if not k.startswith("recipe_")}
    actor.recipe_unit.fill_(0.1)
    actor.load_state_dict(old)
    assert float(actor.recipe_unit) == 0.1 and float(actor.recipe_trust) == 1.0


def test_the_q_filter_keeps_the_residual_penalty_where_the_critic_prefers_the_prior():
    """Nair et al. (2018)'s Q-filter: the δu penalty counts on a state only if Q(s, a_prior) > Q(s, a)."""
    agent = pk_sac(psi_penalty=0.0, q_filter=True, linear_region=False)
    actor = agent.actor
    with torch.no_grad():
        prior = actor.prior(OBS) / actor.act_limit
        residual = actor.residual(OBS)
        prior_action, actor_action = torch.tanh(prior), torch.tanh(prior + residual)
    near = lambda target: (lambda act: -(act - target).pow(2).sum(-1))  # noqa: E731  a critic peaked at target
    everywhere = float(3.0 * residual.pow(2).mean())
    assert float(actor.regularizer(OBS, torch.tensor(3.0), near(prior_action)).detach()) == pytest.approx(everywhere, rel=1e-5)
    assert float(actor.regularizer(OBS, torch.tensor(3.0), near(actor_action)).detach()) == 0.0
    half = torch.where(torch.arange(len(OBS))[:, None] % 2 == 0, prior_action, actor_action)
    by_hand = float(3.0 * (residual.pow(2)[::2].sum() / residual.numel()))
    assert float(actor.regularizer(OBS, torch.tensor(3.0), near(half)).detach()) == pytest.approx(by_hand, rel=1e-5)
    assert float(actor.regularizer(OBS, torch.tensor(3.0)).detach()) == pytest.approx(everywhere, rel=1e-5)  # no critic


def test_the_action_trust_region_measures_the_whole_mean_against_the_initial_prior():
    from pkpaper.lqr import LQRPolicy
    from pkpaper.recipe import MULTIPLIER_RATE
    agent = pk_sac(residual_penalty=0.0, psi_penalty=0.0, action_radius=1.0)
    actor = agent.actor
    initial = LQRPolicy(TASKS[CARTPOLE].controller(), -1, 1)  # the untrained prior, an independent copy
    with torch.no_grad():
        actor.prior.model.log_psi += 0.1
    actor.recipe_unit.fill_(0.05)
    with torch.no_grad():
        mean = actor.prior(OBS) / actor.act_limit + actor.residual(OBS)
        start = torch.as_tensor(initial.controller(OBS)) / actor.act_limit
    deviation = float(((mean - start) / 0.05).pow(2).mean())
    assert deviation > 1  # outside the radius: the multiplier grows
    penalty = float(actor.regularizer(OBS, torch.tensor(2.0)).detach())
    multiplier = np.exp(MULTIPLIER_RATE * (deviation - 1))
    assert float(actor.recipe_multiplier) == pytest.approx(multiplier, rel=1e-9)
    assert penalty == pytest.approx(2.0 * multiplier * deviation, rel=1e-5)
    actor.recipe_unit.fill_(1e3)  # far inside: it shrinks
    actor.regularizer(OBS, torch.tensor(2.0))
    assert float(actor.recipe_multiplier) < multiplier
    actor.recipe = Recipe(residual_penalty=0.0, psi_penalty=0.0, action_radius=1.0, trust_scaled=True)
    actor.recipe_trust.fill_(0.0)  # a prior no better than chance is not bounded
    assert float(actor.regularizer(OBS, torch.tensor(2.0)).detach()) == 0.0


def test_the_trust_region_of_the_prior_ignores_the_residual():
    agent = pk_sac(residual_penalty=0.0, psi_penalty=0.0, action_radius=1.0, region_of="prior")
    assert float(agent.actor.residual(OBS).detach().abs().max()) > 0
    assert float(agent.actor.regularizer(OBS, torch.tensor(2.0)).detach()) == 0.0  # ψ = ψ₀
    with torch.no_grad():
        agent.actor.prior.model.log_psi += 0.1
    assert float(agent.actor.regularizer(OBS, torch.tensor(2.0)).detach()) > 0
    with pytest.raises(ValueError, match="region_of"):
        Recipe(region_of="residual")


def test_the_fit_anchored_region_bounds_the_rl_offset_of_psi_from_the_fitted_psi_only():
    """With ``region_anchor="fit"`` a fit step is the plain fit's (taken at ψ̂, here ψ₀) and moves ψ by it, keeping ψ's
    RL offset; the region's anchor becomes python-control's LQR at ψ̂, so that the penalty is zero at ψ = ψ̂ however far
    the fit moved it from ψ₀, and grows with the offset."""
    batch = gymnasium_cartpole_transitions(FIT_TRANSITIONS)
    region = dict(residual_penalty=0.0, psi_penalty=0.0, action_radius=1.0, region_of="prior", psi_fit=True)
    anchored = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(**region, region_anchor="fit"))
    plain = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(psi_fit=True))
    log_psi = anchored.prior.model.log_psi
    offset = torch.zeros_like(log_psi)
    offset[anchored.prior.model.unknown_names.index("length")] = 0.1
    with torch.no_grad():
        log_psi += offset  # as if the RL gradient had moved ψ
    anchored.fit_model(batch)
    plain.fit_model(batch)
    fitted = plain.prior.model.log_psi.detach()
    assert not torch.allclose(fitted, anchored.recipe_log_psi0, atol=0.05)  # the fit moved ψ̂ far from ψ₀
    torch.testing.assert_close(anchored.recipe_log_psi_fit, fitted, rtol=0, atol=1e-12)
    torch.testing.assert_close(log_psi.detach(), fitted + offset, rtol=0, atol=1e-12)
    names = anchored.prior.model.unknown_names
    reference = LQRPolicy(TASKS[CARTPOLE].controller(dict(zip(names, fitted.exp().tolist()))), -1, 1)
    np.testing.assert_allclose(anchored.recipe_gain0.numpy(), reference.K, rtol=1e-6)
    assert float(anchored.regularizer(OBS, torch.tensor(2.0)).detach()) > 0  # the offset
    with torch.no_grad():
        log_psi -= offset
    assert float(anchored.regularizer(OBS, torch.tensor(2.0)).detach()) == pytest.approx(0.0, abs=1e-10)
    initial = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(**region))
    initial.fit_model(batch)  # anchored at the initial prior, the fit's own move is bounded
    assert float(initial.regularizer(OBS, torch.tensor(2.0)).detach()) > 0


@pytest.mark.parametrize("recipe, message", [
    (dict(region_anchor="ψ"), "region_anchor must be 'initial' or 'fit'"),
    (dict(region_anchor="fit", psi_fit=False, action_radius=1.0, region_of="prior"), "needs psi_fit=True"),
    (dict(region_anchor="fit", psi_fit=True, action_radius=None, region_of="prior"), "needs psi_fit=True"),
    (dict(region_anchor="fit", psi_fit=True, action_radius=1.0, region_of="policy"), "region_of='prior'"),
])
def test_a_fit_anchor_without_the_fit_or_the_region_of_the_prior_is_refused(recipe, message):
    with pytest.raises(ValueError, match=message):
        Recipe(**recipe)


def gymnasium_cartpole_transitions(n: int = 200, seed: int = 0) -> dict[str, torch.Tensor]:
    """Transitions of gymnasium's own CartPole-v1 (±10 N, i.e. actions ±1 in the task's units) under
    random pushes, restarted at each termination."""
    env = gym.make("CartPole-v1").unwrapped
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows = []
    while len(rows) < n:
        action = int(rng.integers(2))
        next_obs, _, terminated, _, _ = env.step(action)
        rows.append((obs, [2.0 * action - 1], next_obs))
        obs = env.reset()[0] if terminated else next_obs
    return {key: torch.as_tensor(np.array(column), dtype=torch.float32)
            for key, column in zip(("obs", "act", "next_obs"), zip(*rows))}


def test_the_prediction_error_vanishes_at_the_true_psi_of_gymnasiums_cartpole():
    batch = gymnasium_cartpole_transitions()
    exact = TASKS[CARTPOLE].controller(TASKS[CARTPOLE].true_psi)
    wrong = TASKS[CARTPOLE].controller()
    assert float(exact.prediction_error(batch["obs"], batch["act"], batch["next_obs"]).detach()) < 1e-8  # float32 rounding
    assert float(wrong.prediction_error(batch["obs"], batch["act"], batch["next_obs"]).detach()) > 1.0


def test_the_prediction_error_of_a_discrete_model_against_its_update_by_hand():
    from pkpaper.models import UnicycleModel
    from pkpaper.pk import PKController
    rng = np.random.default_rng(0)
    x = rng.normal(0, 0.5, (50, 5))
    u = rng.uniform(-1, 1, (50, 2))
    v, w = x[:, 3] + 0.05 * u[:, 0], x[:, 4] + 0.25 * u[:, 1]  # a_v = 1.2, a_ω = 0.7, T = 0.1
    x_next = np.stack([x[:, 0] + 0.1 * 1.2 * v * np.cos(x[:, 2]), x[:, 1] + 0.1 * 1.2 * v * np.sin(x[:, 2]),
                       x[:, 2] + 0.1 * 0.7 * w, v, w], axis=1)

    def error(speed_gain, turn_gain):
        controller = PKController(UnicycleModel(speed_gain, turn_gain), np.eye(5), np.eye(2), np.zeros(5), np.zeros(2),
                                  tau=None)
        return float(controller.prediction_error(*(torch.as_tensor(a) for a in (x, u, x_next))).detach())
    assert error(1.2, 0.7) < 1e-20
    assert error(1.0, 0.7) > 1e-3 and error(1.2, 1.0) > 1e-3


def test_the_prediction_error_needs_a_changing_state():
    obs = torch.zeros(4, 4)
    with pytest.raises(ValueError, match="needs transitions in which the state changes"):
        TASKS[CARTPOLE].controller().prediction_error(obs, torch.zeros(4, 1), obs)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_psi_fit_steps_every_fit_transitions_and_moves_psi_toward_gymnasiums_cartpole(algo):
    torch.manual_seed(0)
    recipe = Recipe(psi_fit=True, critic_warmup=10_000)  # only the fit moves ψ
    controller = TASKS[CARTPOLE].controller()
    if algo == "sac":
        agent = SAC(4, 1, 1.0, SACConfig(), actor=PKSquashedGaussianActor(controller, 4, 1, 1.0, recipe))
    else:
        agent = TD3(4, 1, 1.0, TD3Config(), actor=PKDeterministicActor(controller, 4, 1, 1.0, recipe))
    batch = gymnasium_cartpole_transitions(400)
    batch.update(rew=torch.ones(400), done=torch.zeros(400))

    def error():
        return float(controller.prediction_error(batch["obs"], batch["act"], batch["next_obs"]).detach())
    before = error()
    fits = [agent.update(batch).get("loss_fit") for _ in range(10 * FIT_TRANSITIONS // 400)]
    stepped = [i + 1 for i, fit in enumerate(fits) if fit is not None]
    assert stepped == list(range(FIT_TRANSITIONS // 400, len(fits) + 1, FIT_TRANSITIONS // 400))
    assert fits[stepped[0] - 1] == pytest.approx(before, rel=0.01)  # spread over 10 copies of the batch
    assert error() < before / 100
    assert abs(controller.model.psi()["length"] - CARTPOLE_TRUE["length"]) < 0.1  # from 0.2 m


def test_the_psi_fit_converges_to_scipys_maximum_a_posteriori_least_squares():
    from scipy.optimize import least_squares
    batch = gymnasium_cartpole_transitions(FIT_TRANSITIONS)
    actor = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(psi_fit=True))
    controller, log_psi0 = actor.prior, actor.prior.model.log_psi.detach().clone()
    for _ in range(60):
        actor.fit_model(batch)
    fitted = controller.model.log_psi.detach().clone()

    def residuals(log_psi):
        return controller.prediction_residuals(batch["obs"], batch["act"], batch["next_obs"], log_psi).reshape(-1)
    J = torch.func.jacfwd(residuals)(fitted)
    damping = float(FIT_DAMPING * torch.trace(J.mT @ J) / len(fitted))  # μ at the fixed point

    def augmented(log_psi):
        log_psi = torch.as_tensor(log_psi)
        return torch.cat([residuals(log_psi), damping**0.5 * (log_psi - log_psi0)]).numpy()
    reference = least_squares(augmented, log_psi0.numpy(), xtol=1e-12, ftol=1e-12).x
    np.testing.assert_allclose(fitted.numpy(), reference, atol=1e-4)


@pytest.mark.parametrize("task", [CARTPOLE, "pkpaper/InvertedDoublePendulumQuadratic-v0"])
def test_the_fits_jacobian_equals_forward_mode_autodiff_and_is_zero_where_nothing_depends_on_psi(task):
    """The fit's residuals and Jacobian by the double-backward trick against torch.func's forward mode on
    1 000 random transitions near the set point, and J = 0 for an output without ψ."""
    from pkpaper.recipe import _residuals_and_jacobian
    controller = TASKS[task].controller()
    n_obs = {CARTPOLE: 4}.get(task, 9)
    generator = torch.Generator().manual_seed(0)
    obs, next_obs = (0.1 * torch.randn(1000, n_obs, generator=generator) for _ in range(2))
    if task != CARTPOLE:  # the double pendulum's observation carries cos φ beside sin φ
        for observation in (obs, next_obs):
            observation[:, 3:5] = (1 - observation[:, 1:3] ** 2).sqrt()
    act = torch.rand(1000, 1, generator=generator) * 2 - 1

    def residuals(log_psi):
        return controller.prediction_residuals(obs, act, next_obs, log_psi).reshape(-1)
    log_psi = controller.model.log_psi.detach().clone()
    r, J = _residuals_and_jacobian(residuals, log_psi)
    torch.testing.assert_close(r, residuals(log_psi), rtol=0, atol=0)
    torch.testing.assert_close(J, torch.func.jacfwd(residuals)(log_psi), rtol=1e-12, atol=1e-12)
    r, J = _residuals_and_jacobian(lambda x: torch.ones(5, dtype=x.dtype), log_psi)
    assert J.shape == (5, len(log_psi)) and not J.any()


def test_without_psi_fit_or_with_psi_frozen_nothing_is_fitted():
    batch = gymnasium_cartpole_transitions(FIT_TRANSITIONS)
    for recipe in (Recipe(psi_fit=False), Recipe(psi_fit=True, freeze_psi=True)):
        actor = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, recipe)
        assert actor.fit_model(batch) is None
        assert actor.prior.model.psi() == pytest.approx(TASKS[CARTPOLE].initial_psi)
    assert DeterministicActor(4, 1, 1.0).fit_model(batch) is None


def test_the_psi_fit_stops_after_its_steps_and_leaves_psi_where_they_put_it():
    """With ``psi_fit_steps`` = 2 the fit steps on the first two batches of FIT_TRANSITIONS and then never again: ψ is
    where a fit that never stops is after two steps."""
    batch = gymnasium_cartpole_transitions(FIT_TRANSITIONS)
    stopping, unbounded = (PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(psi_fit=True, psi_fit_steps=steps))
                           for steps in (2, None))
    assert [stopping.fit_model(batch) is not None for _ in range(4)] == [True, True, False, False]
    for _ in range(2):
        unbounded.fit_model(batch)
    assert stopping.prior.model.psi() == unbounded.prior.model.psi() != pytest.approx(TASKS[CARTPOLE].initial_psi)
    assert unbounded.fit_model(batch) is not None and unbounded.prior.model.psi() != stopping.prior.model.psi()


def test_transitions_that_say_nothing_about_psi_leave_it_alone():
    """Pendulum-v1 turning at constant θ̇: only θ changes, and its Euler prediction τθ̇ does not depend on ψ."""
    from pkpaper.envs import PENDULUM
    theta = torch.linspace(-1, 1, FIT_TRANSITIONS, dtype=torch.float64)
    def observe(angle):
        return torch.stack([angle.cos(), angle.sin(), torch.full_like(angle, 0.5)], 1).float()
    batch = {"obs": observe(theta), "act": torch.zeros(FIT_TRANSITIONS, 1), "next_obs": observe(theta + 0.05 * 0.5)}
    actor = PKDeterministicActor(TASKS[PENDULUM].controller(), 3, 1, 2.0, Recipe(psi_fit=True))
    assert actor.fit_model(batch) is not None
    assert actor.prior.model.psi() == pytest.approx(TASKS[PENDULUM].initial_psi)


def test_the_linear_region_weight_is_the_squashed_priors_slope_per_state():
    """With ``linear_region`` each state's δu² counts times d tanh(p)/dp at the prior's pre-tanh mean p (autograd's
    derivative here); a prior driven deep into saturation leaves δu free; on PG's unsquashed actor it has no effect."""
    agent = pk_sac(psi_penalty=0.0, linear_region=True)
    actor = agent.actor
    obs = OBS * torch.linspace(0.1, 30.0, len(OBS))[:, None]  # from the linear range into saturation
    with torch.no_grad():
        residual = actor.residual(obs)
    prior = (actor.prior(obs) / actor.act_limit).detach().requires_grad_()
    slope, = torch.autograd.grad(torch.tanh(prior).sum(), prior)
    assert float(slope.min()) < 1e-3 < 0.9 < float(slope.max())
    by_hand = float(2.0 * (slope * residual.pow(2)).mean())
    assert float(actor.regularizer(obs, torch.tensor(2.0)).detach()) == pytest.approx(by_hand, rel=1e-5)
    actor(obs, deterministic=True)  # the actor loss's own pass hands over its prior: the same value
    assert float(actor.regularizer(obs, torch.tensor(2.0)).detach()) == pytest.approx(by_hand, rel=1e-5)
    penalties = []
    for linear_region in (True, False):
        torch.manual_seed(0)
        gaussian = PKGaussianActor(TASKS[CARTPOLE].controller(), 4, 1, Recipe(psi_penalty=0.0, linear_region=linear_region))
        with torch.no_grad():
            gaussian.net[-2].weight.normal_(0, 0.1)
        penalties.append(float(gaussian.regularizer(obs, torch.tensor(2.0)).detach()))
    assert penalties[0] == penalties[1] > 0


def test_prior_within_exploration_keeps_the_squashed_prior_sigma_inside_the_box_once_calibrated():
    """The bound ±atanh(1 − f) puts a saturating prior's action at (1 − f)·a_max (numpy's tanh of the bound),
    leaves an unsaturated one alone, and waits for a calibration, in our TD3 actor and in SB3's (whose box here is
    ±1 too); on PG's unsquashed actor it has no effect."""
    torch.manual_seed(0)
    actor = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe(prior_within_exploration=True))
    obs = OBS * torch.linspace(0.01, 30.0, len(OBS))[:, None]  # from the linear range into saturation
    with torch.no_grad():
        raw = actor.prior(obs).double() / actor.act_limit
        assert torch.allclose(actor(obs).double(), torch.tanh(raw).to(torch.float32).double(), atol=1e-6)  # uncalibrated
        actor.recipe_unit.fill_(0.1)
        bounded = actor(obs).double()
    limit = np.tanh(np.arctanh(0.9))
    assert float(raw.abs().max()) > 3 and float(raw.abs().min()) < 0.5
    expected = np.where(np.abs(raw.numpy()) > np.arctanh(0.9), np.sign(raw.numpy()) * limit, np.tanh(raw.numpy()))
    np.testing.assert_allclose(bounded.numpy(), expected, atol=1e-6)
    from pkpaper.sb3 import PKTD3
    sb3_actor = PKTD3(gym.make(CARTPOLE), controller=TASKS[CARTPOLE].controller(),
                      recipe=Recipe(prior_within_exploration=True)).actor
    with torch.no_grad():
        sb3_actor.recipe_unit.fill_(0.1)
        np.testing.assert_allclose(sb3_actor(obs).double().numpy(), expected, atol=1e-6)
    gaussian = PKGaussianActor(TASKS[CARTPOLE].controller(), 4, 1, Recipe(prior_within_exploration=True))
    with torch.no_grad():
        gaussian.recipe_unit.fill_(0.1)
        np.testing.assert_allclose(gaussian.mean(obs).double().numpy(), gaussian.prior(obs).double().numpy())


def test_td3s_target_actor_takes_the_calibrations_measurements():
    """The calibration writes its measurements (δu's unit, which bounds the prior) into the actor's buffers,
    which the polyak average does not carry: before the first update the target actor has them too, in our
    TD3 and in SB3's."""
    from pkpaper.agents.common import initial_exploration
    from pkpaper.sb3 import PKTD3

    def calibrated(actor):
        def calibrate(policy, env, seed):
            actor.recipe_unit.fill_(0.1)
            return {"sigma": 0.1, "fraction": 0.1, "returns": {}}
        return calibrate
    actor = PKDeterministicActor(TASKS[CARTPOLE].controller(), 4, 1, 1.0)
    agent = TD3(4, 1, 1.0, TD3Config(), actor=actor)
    actor.calibrate_exploration = calibrated(actor)
    initial_exploration(agent, gym.make(CARTPOLE), 0)
    assert float(agent.actor_targ.recipe_unit) == 0.1
    model = PKTD3(gym.make(CARTPOLE), controller=TASKS[CARTPOLE].controller())
    model.actor.calibrate_exploration = calibrated(model.actor)
    model._calibrate_exploration()
    assert float(model.actor_target.recipe_unit) == 0.1


@pytest.mark.parametrize("pk_class, plain_class", [(PKDeterministicActor, DeterministicActor),
                                                   (PKSquashedGaussianActor, SquashedGaussianActor),
                                                   (PKGaussianActor, GaussianActor)])
def test_without_prior_acts_as_the_plain_actor_with_the_same_weights(pk_class, plain_class):
    """Recipe.without_prior: the PK actor's mean is its network's alone, that of a plain actor (no prior) holding
    the same weights; with the prior the two differ. The δu penalty's prior slope is 1 (the prior's pre-tanh mean
    counts as 0), so the penalty is β·s·mean((δu/f)²) with f = 1 (no calibration here)."""
    torch.manual_seed(0)
    controller = TASKS[CARTPOLE].controller()
    sizes = {} if pk_class is PKGaussianActor else {"act_limit": 1.0}
    actors = {flag: pk_class(controller, 4, 1, recipe=Recipe(without_prior=flag), **sizes) for flag in (False, True)}
    plain = plain_class(4, 1, **sizes)
    with torch.no_grad():
        for p in plain.parameters():
            p.normal_(0, 0.3)
    for actor in actors.values():
        actor.load_state_dict(plain.state_dict(), strict=False)

    def mean(actor):
        if isinstance(actor, GaussianActor):
            return actor.mean(OBS)
        return actor(OBS, deterministic=True)[0] if isinstance(actor, SquashedGaussianActor) else actor(OBS)
    with torch.no_grad():
        assert torch.allclose(mean(actors[True]), mean(plain), atol=0, rtol=0)
        assert not torch.allclose(mean(actors[False]), mean(plain))
    actor = actors[True]
    penalty = actor.regularizer(OBS, torch.tensor(2.0)).detach()  # ψ is at ψ₀: its penalty is 0
    expected = 2.0 * actor.recipe.residual_penalty * actor.residual(OBS).detach().pow(2).mean()
    assert float(penalty) == pytest.approx(float(expected), rel=1e-5)


@pytest.mark.parametrize("actor_class", [PKSquashedGaussianActor, PKDeterministicActor])
def test_drop_residual_leaves_the_prior_at_the_learned_psi_and_with_reset_psi_the_untrained_actor(actor_class):
    """An actor whose δu and ψ both moved: without δu it acts as python-control's LQR on its learned ψ, squashed
    (:class:`~pkpaper.lqr.LQRPolicy`, no calibration so no bound), and with ψ reset as well exactly as the actor did
    before training."""
    torch.manual_seed(0)
    actor = actor_class(TASKS[CARTPOLE].controller(), 4, 1, 1.0, Recipe())

    def act(module):
        with torch.no_grad():
            out = module(OBS, deterministic=True) if actor_class is PKSquashedGaussianActor else module(OBS)
        return (out[0] if isinstance(out, tuple) else out).numpy()
    untrained = act(actor)
    with torch.no_grad():  # as after some updates: every parameter moved
        for parameter in actor.parameters():
            parameter.add_(0.1 * torch.randn_like(parameter))
        actor.prior.model.log_psi.add_(torch.tensor([0.5, -0.5, 0.5], dtype=torch.float64))
    trained = act(actor)
    learned = LQRPolicy(actor.prior, -1, 1, "tanh")(OBS.numpy().astype(np.float64))
    actor.drop_residual()
    without_residual = act(actor)
    assert np.abs(trained - without_residual).max() > 1e-3  # δu had moved the actions
    np.testing.assert_allclose(without_residual, learned, atol=1e-6)
    assert np.abs(without_residual - untrained).max() > 1e-3  # and so had ψ
    actor.drop_residual(reset_psi=True)
    np.testing.assert_array_equal(act(actor), untrained)


@pytest.mark.parametrize("task, algo", [(CARTPOLE, "pk-sac"), (CARTPOLE, "pk-td3"), (DOUBLE_PENDULUM, "pk-td3")])
def test_the_prior_stands_in_for_the_untrained_agents_policy_with_the_same_calibration(task, algo):
    """Before training a squashed PK actor's ``initial_policy`` gives the agent's own deterministic actions, so the
    calibration of the training loop (which takes it) equals the calibration of the agent's policy, exactly; a residual
    that is not zero, or an actor whose agent clips its mean, offers none."""
    from pkpaper.runner import Job, build_agent
    job = Job(task, algo, 0, 10)
    agent, _ = build_agent(job, job.make_env())
    stand_in = agent.actor.initial_policy()
    obs = np.stack([job.make_env().reset(seed=seed)[0] for seed in range(8)])
    np.testing.assert_array_equal(stand_in(obs), agent.act(obs, deterministic=True))
    first = seeding.episode_seeds(seeding.CALIBRATION, job.seed, CALIBRATION_EPISODES).start
    own = calibrate_exploration(lambda o: agent.act(o, deterministic=True), job.make_env(), Recipe().exploration_keep, first)
    assert initial_exploration(agent, job.make_env(), job.seed) == own
    with torch.no_grad():
        agent.actor.residual_head().bias.add_(1e-3)
    assert agent.actor.initial_policy() is None
    assert PKGaussianActor(TASKS[CARTPOLE].controller(), 4, 1).initial_policy() is None
    assert DeterministicActor(4, 1, 1.0).initial_policy() is None
