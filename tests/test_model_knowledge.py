"""The model-knowledge study: its structurally wrong models against an independent Euler–Lagrange
derivation (autodiff of the Lagrangian), their closed-form Jacobians against autodiff, how jobs
and tasks take a model and ψ₀, and the study's quick mode end to end."""

import numpy as np
import pandas as pd
import pytest
import torch

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import model_knowledge, reproduce
from pkpaper.models import CartPoleModel, LumpedMassDoublePendulumModel, ReactionlessCartPoleModel
from pkpaper.models.double_pendulum import TRUE_PARAMETERS as IDP_TRUE
from pkpaper.runner import Job, build_agent
from pkpaper.tasks import TASKS

F64 = torch.float64
G = 9.81


def point_mass_double_pendulum_accelerations(q, q_dot, u, m0, m1, m2, L1, L2, c):
    """q̈ of a cart (m0) with two massless rods carrying point masses at c·L: M q̈ = Q + ∂L/∂q − (∂²L/∂q̇∂q) q̇."""

    def mass_positions(q):
        x, th1, th2 = q
        first = torch.stack([x + c * L1 * torch.sin(th1), c * L1 * torch.cos(th1)])
        second = torch.stack([x + L1 * torch.sin(th1) + c * L2 * torch.sin(th2), L1 * torch.cos(th1) + c * L2 * torch.cos(th2)])
        return torch.stack([first, second])

    def lagrangian(q, q_dot):
        velocities = torch.autograd.functional.jacobian(mass_positions, q, create_graph=True) @ q_dot
        kinetic = 0.5 * m0 * q_dot[0] ** 2 + 0.5 * (m1 * velocities[0].pow(2).sum() + m2 * velocities[1].pow(2).sum())
        heights = mass_positions(q)[:, 1]
        return kinetic - G * (m1 * heights[0] + m2 * heights[1])

    M = torch.autograd.functional.hessian(lambda v: lagrangian(q, v), q_dot)
    dL_dq = torch.autograd.functional.jacobian(lambda p: lagrangian(p, q_dot), q)
    mixed = torch.autograd.functional.jacobian(
        lambda p: torch.autograd.functional.jacobian(lambda v: lagrangian(p, v), q_dot, create_graph=True), q)
    force = torch.stack([u, torch.zeros((), dtype=F64), torch.zeros((), dtype=F64)])
    return torch.linalg.solve(M, force + dL_dq - mixed @ q_dot)


@pytest.mark.parametrize("mass_position", [0.5, 1.0])
def test_lumped_mass_double_pendulum_equals_euler_lagrange(mass_position):
    psi = {"mass_cart": 8.0, "mass_pole1": 3.0, "mass_pole2": 5.0, "length_pole1": 0.5, "length_pole2": 0.7}
    model = LumpedMassDoublePendulumModel(mass_position, gravity=G, **psi)
    generator = torch.Generator().manual_seed(0)
    for _ in range(4):
        x = torch.rand(6, generator=generator, dtype=F64) * 2 - 1
        u = torch.rand(1, generator=generator, dtype=F64) * 10 - 5
        with torch.no_grad():
            ours = model.dynamics(x, u)[3:]
        oracle = point_mass_double_pendulum_accelerations(x[:3], x[3:], u[0], *psi.values(), mass_position)
        torch.testing.assert_close(ours, oracle, rtol=1e-9, atol=1e-9)


def test_reactionless_cartpole_is_the_massless_pole_limit_of_gymnasiums_equations():
    model, limit = ReactionlessCartPoleModel(0.7, 0.8), CartPoleModel(0.7, 1e-12, 0.8)
    x, u = torch.tensor([0.3, -0.2, 0.25, 0.6], dtype=F64), torch.tensor([2.0], dtype=F64)
    with torch.no_grad():
        torch.testing.assert_close(model.dynamics(x, u), limit.dynamics(x, u), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("model", [ReactionlessCartPoleModel(0.7, 0.8),
                                   LumpedMassDoublePendulumModel(1.0, **IDP_TRUE)], ids=["reactionless", "tip_mass"])
def test_alternative_closed_form_jacobians_equal_autodiff(model):
    x = torch.zeros(model.state_dim, dtype=F64)
    x[0] = 0.3
    u = torch.zeros(1, dtype=F64)
    closed, autodiff = model.closed_form_jacobians(x, u), model.autodiff_jacobians(x, u)
    for ours, oracle in zip(closed, autodiff):
        torch.testing.assert_close(ours, oracle, rtol=1e-12, atol=1e-12)
    grads = [torch.autograd.grad(A.sum() + 2 * B.sum(), model.log_psi) for A, B in (closed, autodiff)]
    for ours, oracle in zip(*grads):
        torch.testing.assert_close(ours, oracle, rtol=1e-10, atol=1e-12)


def test_jobs_build_the_named_model_from_the_given_psi():
    psi = {"masscart": 1.3, "length": 0.4}
    job = Job(CARTPOLE, "pk-td3", 0, 100, variant="knowledge-test", model="reactionless", initial_psi=psi)
    agent, _ = build_agent(job, job.make_env())
    assert isinstance(agent.actor.prior.model, ReactionlessCartPoleModel)
    assert agent.actor.prior.model.psi() == pytest.approx(psi)
    tip = Job(DOUBLE_PENDULUM, "pk-sac", 0, 100, variant="knowledge-test", model="tip-mass", initial_psi=IDP_TRUE)
    assert tip.task.controller().model.mass_position == 1.0


@pytest.mark.parametrize("kwargs, message", [
    ({"algo": "td3", "variant": "v", "initial_psi": {"masscart": 1.0}}, "no partial model"),
    ({"algo": "pk-td3", "initial_psi": TASKS[CARTPOLE].true_psi}, "needs a variant"),
    ({"algo": "pk-td3", "variant": "v", "model": "point-mass"}, "no alternative model 'point-mass'"),
    ({"algo": "pk-td3", "variant": "v", "model": "reactionless"}, "needs its initial ψ"),
    ({"algo": "pk-td3", "variant": "v", "model": "reactionless", "initial_psi": TASKS[CARTPOLE].true_psi},
     "does not fit the model reactionless"),
])
def test_jobs_reject_knowledge_that_does_not_fit(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Job(CARTPOLE, seed=0, steps=100, **kwargs)


def test_study_quick_mode_end_to_end(tmp_path):
    reproduce(["model_knowledge"], quick=True, out=tmp_path, workers=2, progress=False)
    priors = pd.read_csv(tmp_path / "model_knowledge_priors.csv").set_index(["env", "condition"])
    cartpole, idp = priors.loc[CARTPOLE], priors.loc[DOUBLE_PENDULUM]
    assert list(cartpole.index) == ["eps-0", "eps-10", "eps-30", "eps-60", "wrong", "reactionless"]
    assert not cartpole.loc["reactionless", "trained"] and cartpole.loc["wrong", "trained"]
    assert list(idp.index) == ["eps-0", "eps-10", "eps-30", "eps-60", "centre-mass", "tip-mass", "task"]
    assert cartpole.loc["eps-0", "lqr_return"] == cartpole.loc["eps-0", "exact_return"] == 500  # ε = 0 is the truth
    assert cartpole.loc["wrong", "lqr_return"] < 200  # the paper's wrong ψ fails (cartpole_curves)
    assert idp.loc["tip-mass", "lqr_balanced"] == 0  # the tip-mass model's LQR falls on these starts
    assert idp.loc["tip-mass", "squashed_balanced"] == 1  # ... but balances squashed, as the PK actor applies it

    runs = pd.read_csv(tmp_path / "model_knowledge.csv")
    assert set(zip(runs["condition"], runs["algo"])) == {("eps-30", "pk-td3"), ("tip-mass", "pk-td3"), ("none", "td3")}
    assert runs[["auc", "auc_pk_budget"]].notna().all().all()
    assert runs.query("condition != 'none'")[["learned_lqr_return", "learned_squashed_return"]].notna().all().all()
    psi = pd.read_csv(tmp_path / "model_knowledge_psi.csv")
    start = psi.query("condition == 'eps-30' and step == 0").set_index("parameter")["ratio"]
    np.testing.assert_allclose(start[["masscart", "masspole", "length"]], [1.3, 0.7, 1.3])  # ψ₀ = ψ_true (1 + ε s)
    assert set(psi.query("condition == 'tip-mass'")["parameter"]) == set(IDP_TRUE)

    table = model_knowledge.aggregate(runs, priors.reset_index())
    row = table.set_index(["condition", "algo"]).loc[("eps-30", "PK-TD3")]
    assert row["prior_lqr_return"] == row["prior_squashed_return"] == 500 and row["seeds"] == 1 and row["auc_low"] == row["auc"] == row["auc_high"]


def test_the_studys_runs_have_its_budget_and_the_shared_condition_is_the_curve_run():
    from pkpaper.experiments import idp_curves
    jobs = model_knowledge.pk_jobs(quick=False)
    steps = {(job.env_id, job.variant == ""): job.steps for job in jobs}
    assert steps == {(CARTPOLE, False): 20_000, (CARTPOLE, True): 20_000, (DOUBLE_PENDULUM, False): 5_000,
                     (DOUBLE_PENDULUM, True): idp_curves.STEPS["pk-sac"]}
    curves = idp_curves.jobs(quick=False)
    assert all(job in curves for job in jobs if job.env_id == DOUBLE_PENDULUM and not job.variant)


def test_partial_psi_is_an_error_not_a_silent_default():
    with pytest.raises(ValueError, match=r"lacks the model .*'masspole'"):
        TASKS[CARTPOLE].with_knowledge("", {"masscart": 1.0, "length": 0.5})


def test_command_line_trains_a_named_model_from_its_psi(tmp_path):
    from pkpaper.__main__ import main

    main(["train", "--env", CARTPOLE, "--algo", "pk-td3", "--steps", "200", "--eval-every", "100", "--eval-episodes", "1",
          "--out", str(tmp_path), "--quiet", "--variant", "mine", "--model", "reactionless",
          "--psi", "masscart=1.3", "--psi", "length=0.4"])
    log = pd.read_csv(tmp_path / "pkpaper__CartPoleContinuous-v0" / "pk-td3-mine" / "seed0.csv")
    assert log[["psi_masscart", "psi_length"]].iloc[0].tolist() == pytest.approx([1.3, 0.4])
    with pytest.raises(SystemExit):
        main(["train", "--env", CARTPOLE, "--algo", "td3", "--steps", "10", "--out", str(tmp_path), "--variant", "v",
              "--psi", "masscart=1.0"])


def test_the_reactionless_prior_balances_like_the_exact_one():
    """Why PRIOR_ONLY does not train CartPole's reactionless model: its LQR, clipped and squashed,
    keeps the pole up for the whole episode as the exact model's does."""
    from pkpaper.lqr import LQRPolicy, evaluate

    task = TASKS[CARTPOLE]
    reactionless = model_knowledge.structural_condition(CARTPOLE, "reactionless").initial_psi
    for model, psi in (("", dict(task.true_psi)), ("reactionless", reactionless)):
        controller = task.with_knowledge(model, psi).controller()
        for saturation in ("clip", "tanh"):
            episodes = evaluate(LQRPolicy(controller, -1, 1, saturation), CARTPOLE, 3, seed=model_knowledge.EVAL_SEED)
            assert (episodes["length"] == 500).all(), (model, saturation)
