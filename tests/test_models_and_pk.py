"""Partial models against finite differences, gymnasium and MuJoCo; the PK actor against python-control."""

import control
import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

from pkpaper.models import CartPoleModel, DoublePendulumModel, PendulumModel, UnicycleModel
from pkpaper.models.cartpole import ReactionlessCartPoleModel
from pkpaper.models.double_pendulum import LumpedMassDoublePendulumModel
from pkpaper.models import pendulum
from pkpaper.models.cartpole import TRUE_PARAMETERS as CARTPOLE_TRUE
from pkpaper.models.double_pendulum import GEAR, TRUE_PARAMETERS as IDP_TRUE, observation_to_state
from pkpaper.pk import PKController, PKDeterministicActor, PKGaussianActor, PKSquashedGaussianActor
from pkpaper.tasks import TASKS

F64 = torch.float64


def central_differences(f, x, u, eps=1e-6):
    n, m = x.shape[-1], u.shape[-1]
    A = torch.stack([(f(x + eps * e, u) - f(x - eps * e, u)) / (2 * eps) for e in torch.eye(n, dtype=F64)], -1)
    B = torch.stack([(f(x, u + eps * e) - f(x, u - eps * e)) / (2 * eps) for e in torch.eye(m, dtype=F64)], -1)
    return A, B


@pytest.mark.parametrize("model", [CartPoleModel(0.7, 0.3, 0.8), DoublePendulumModel(8.0, 3.0, 5.0, 0.5, 0.7)],
                         ids=["cartpole", "double_pendulum"])
def test_linearize_matches_finite_differences(model):
    rng = np.random.default_rng(0)
    with torch.no_grad():
        for _ in range(5):
            x = torch.from_numpy(rng.uniform(-1, 1, model.state_dim))
            u = torch.from_numpy(rng.uniform(-5, 5, model.input_dim))
            A, B = model.linearize(x, u)
            A_fd, B_fd = central_differences(model.dynamics, x, u)
            torch.testing.assert_close(A, A_fd, rtol=1e-6, atol=1e-7)
            torch.testing.assert_close(B, B_fd, rtol=1e-6, atol=1e-7)


UPRIGHT_CASES = [
    (CartPoleModel(0.7, 0.3, 0.8), [0.4, -0.3, 0.0, 0.0], [0.0]),
    (DoublePendulumModel(8.0, 3.0, 5.0, 0.5, 0.7), [0.3, 0, 0, 0, 0, 0], [0.0]),
    (UnicycleModel(0.8, 1.3), [[0.1, -0.2, 0.7, 0.35, -0.4], [2.0, 0.5, -1.2, 0.2, 0.3]], [[0.3, -0.5], [0.0, 0.2]]),
]


@pytest.mark.parametrize("model, x, u", UPRIGHT_CASES, ids=["cartpole", "double_pendulum", "unicycle_batch"])
def test_closed_form_jacobians_equal_autodiff_in_value_and_psi_gradient(model, x, u):
    x, u = torch.tensor(x, dtype=F64), torch.tensor(u, dtype=F64)
    closed, autodiff = model.closed_form_jacobians(x, u), model.autodiff_jacobians(x, u)
    weights = [torch.randn_like(M) for M in autodiff]
    grads = []
    for A, B in (closed, autodiff):
        loss = (weights[0] * A).sum() + (weights[1] * B).sum()
        grads.append(torch.autograd.grad(loss, model.log_psi))
    for ours, oracle in zip(closed, autodiff):
        torch.testing.assert_close(ours, oracle, rtol=1e-12, atol=1e-12)
    for ours, oracle in zip(*grads):
        torch.testing.assert_close(ours, oracle, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("model, x, u", UPRIGHT_CASES + [
    (ReactionlessCartPoleModel(0.7, 0.8), [0.4, -0.3, 0.0, 0.0], [0.0]),
    (LumpedMassDoublePendulumModel(1.0, mass_cart=8.0, mass_pole1=3.0), [0.3, 0, 0, 0, 0, 0], [0.0])],
    ids=["cartpole", "double_pendulum", "unicycle_batch", "reactionless_cartpole", "lumped_double_pendulum"])
def test_complex_step_psi_jacobians_equal_autograds_jacobian_of_the_closed_form(model, x, u):
    """(A, B) and ∂(A, B)/∂ log ψ by the complex step in NumPy against torch's autograd Jacobian of the torch
    closed form (itself tested against autodiff of the dynamics above)."""
    x, u = torch.tensor(x, dtype=F64), torch.tensor(u, dtype=F64)
    A, B, dA, dB = model.psi_jacobians(x, u)

    def closed_form(log_psi):
        with torch.nn.utils.stateless._reparametrize_module(model, {"log_psi": log_psi}):
            return model.closed_form_jacobians(x, u)
    oracle = closed_form(model.log_psi.detach())
    jacobians = torch.autograd.functional.jacobian(closed_form, model.log_psi.detach())
    for ours, value in zip((A, B), oracle):
        np.testing.assert_allclose(ours, value.numpy(), rtol=1e-13, atol=1e-13)
    for ours, jacobian in zip((dA, dB), jacobians):
        np.testing.assert_allclose(ours, np.moveaxis(jacobian.numpy(), -1, 0), rtol=1e-12, atol=1e-12)


KERNEL_CASES = [(CartPoleModel(0.7, 0.3, 0.8), [[0.4, -0.3, 0.0, 0.0]], [[0.0]]),
                (DoublePendulumModel(8.0, 3.0, 5.0, 0.5, 0.7), [[0.3, 0, 0, 0, 0, 0]], [[0.0]]),
                (LumpedMassDoublePendulumModel(1.0, mass_cart=8.0, mass_pole1=3.0), [[0.0] * 6, [0.2] + [0.0] * 5],
                 [[0.0], [0.0]]),
                (LumpedMassDoublePendulumModel(0.5, length_pole2=0.4), [[0.0] * 6], [[0.0]])]


@pytest.mark.parametrize("model, x, u", KERNEL_CASES,
                         ids=["cartpole", "double_pendulum", "tip_mass_two_set_points", "centre_mass"])
@pytest.mark.parametrize("compiled", [False, True], ids=["python", "numba"])
def test_the_jacobians_kernel_equals_autodiff_at_several_psi(model, x, u, compiled):
    """The model's kernel (as plain Python and compiled by numba) at three rows of ψ and each set point against
    autodiff of the dynamics there, each row ψ written into the model; rows with an imaginary step give the same
    real part to rounding."""
    from pkpaper.pk import _compiled

    kernel = _compiled(model.jacobians_kernel) if compiled else model.jacobians_kernel
    x, u = torch.tensor(x, dtype=F64), torch.tensor(u, dtype=F64)
    rows = np.exp(model.log_psi.detach().numpy() + np.random.default_rng(0).normal(0, 0.3, (3, len(model.log_psi))))
    args = (x.numpy(), u.numpy(), model.jacobians_kernel_constants())
    A, B = kernel(rows, *args)
    assert A.shape == (3, len(x), model.state_dim, model.state_dim) and B.shape == (3, len(x), model.state_dim,
                                                                                     model.input_dim)
    A_complex, B_complex = kernel(rows + 1e-30j, *args)
    np.testing.assert_allclose(A_complex.real, A, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(B_complex.real, B, rtol=1e-14, atol=1e-14)
    for row, A_row, B_row in zip(rows, A, B):
        with torch.nn.utils.stateless._reparametrize_module(model, {"log_psi": torch.from_numpy(np.log(row))}):
            for x_g, u_g, A_g, B_g in zip(x, u, A_row, B_row):
                A_oracle, B_oracle = model.autodiff_jacobians(x_g, u_g)
                np.testing.assert_allclose(A_g, A_oracle.detach().numpy(), rtol=1e-12, atol=1e-12)
                np.testing.assert_allclose(B_g, B_oracle.detach().numpy(), rtol=1e-12, atol=1e-12)


def test_models_without_a_closed_form_have_no_complex_step_jacobians():
    assert PendulumModel().psi_jacobians(torch.zeros(2, dtype=F64), torch.zeros(1, dtype=F64)) is None
    assert CartPoleModel().psi_jacobians(torch.tensor([0.0, 0.0, 0.1, 0.0], dtype=F64), torch.zeros(1, dtype=F64)) is None


@pytest.mark.parametrize("task", list(TASKS))
def test_the_complex_step_gain_equals_the_autograd_gain_in_value_and_psi_gradient(task):
    """Each task's controller: K and ∂(w·K)/∂ log ψ on its gain path against the autograd path (linearisation in
    the graph and lqr_gain); the path is compiled where the model also has a compiled twin of its closed form, else
    complex-step wherever the model has a closed form at the set point."""
    controller = TASKS[task].controller()
    expected = {"Pendulum-v1": "autograd", "pkpaper/MecanumTrack-v0": "complex-step"}.get(task, "compiled")
    assert controller.gain_path == expected
    weight = torch.randn(*controller.gain().shape, dtype=F64, generator=torch.Generator().manual_seed(0))
    results = []
    paths = {"compiled": ["compiled", "complex-step"], "complex-step": ["complex-step"]}.get(expected, [])
    for path in paths + ["autograd"]:
        controller._gain_path = path
        K = controller._solve()
        results.append((K.detach(), *torch.autograd.grad((weight * K).sum(), controller.model.log_psi)))
    for result in results[:-1]:
        for ours, oracle in zip(result, results[-1]):
            torch.testing.assert_close(ours, oracle, rtol=1e-10, atol=1e-12)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # the NaN ψ's closed form in NumPy
def test_a_psi_the_compiled_solve_does_not_certify_raises_the_numpy_cores_error():
    """A NaN ψ (a diverged update) is not certified by the compiled solve: the controller then gives the NumPy
    core's DareError, word for word as on the complex-step path."""
    from pkpaper.dlqr import DareError

    controllers = [TASKS["pkpaper/CartPoleContinuous-v0"].controller() for _ in range(2)]
    with torch.no_grad():
        for controller in controllers:
            controller.model.log_psi.fill_(float("nan"))
    messages = []
    for controller, path in zip(controllers, ("compiled", "complex-step")):
        controller._gain_path = path
        with pytest.raises(DareError) as error:
            controller.gain()
        messages.append(str(error.value))
    assert messages[0] == messages[1] and "NaN" in messages[0]


def test_a_model_with_a_parameter_besides_psi_keeps_the_autograd_path():
    """The complex-step node differentiates log ψ only: a model that trains another parameter needs the graph."""
    model = CartPoleModel()
    model.register_parameter("extra", torch.nn.Parameter(torch.zeros((), dtype=F64)))
    assert cartpole_controller(model).gain_path == "autograd"


@pytest.mark.parametrize("model, x, u", [
    (CartPoleModel(), [0.0, 0.0, 0.1, 0.0], [0.0]),
    (CartPoleModel(), [0.0, 0.0, 0.0, 0.0], [1.0]),
    (DoublePendulumModel(), [0, 0, 0, 0, 0.2, 0], [0.0]),
    (DoublePendulumModel(), [0.0] * 6, [0.5]),
])
def test_closed_form_jacobians_only_at_the_upright_rest(model, x, u):
    x, u = torch.tensor(x, dtype=F64), torch.tensor(u, dtype=F64)
    assert model.closed_form_jacobians(x, u) is None
    for ours, oracle in zip(model.linearize(x, u), model.autodiff_jacobians(x, u)):
        torch.testing.assert_close(ours, oracle)


def test_linearize_batched_reference_and_float32():
    model = CartPoleModel()
    x_ref = torch.randn(7, 4, dtype=F64) * 0.1
    A, B = model.linearize(x_ref, torch.zeros(7, 1, dtype=F64))
    assert A.shape == (7, 4, 4) and B.shape == (7, 4, 1)
    torch.testing.assert_close(A[3], model.linearize(x_ref[3], torch.zeros(1, dtype=F64))[0])
    xdot32 = model.dynamics(x_ref.float(), torch.ones(7, 1))
    assert xdot32.dtype == torch.float32


@pytest.mark.parametrize("action", [0, 1])
def test_cartpole_euler_step_equals_gymnasium(action):
    env = gym.make("CartPole-v1").unwrapped
    env.reset(seed=3)
    model = CartPoleModel()
    for _ in range(8):  # stays inside the 12° termination bound, where gymnasium warns
        state = np.array(env.state, dtype=np.float64)
        env.step(action)
        force = torch.tensor([10.0 if action == 1 else -10.0], dtype=F64)
        with torch.no_grad():
            predicted = torch.from_numpy(state) + 0.02 * model.dynamics(torch.from_numpy(state), force)
        np.testing.assert_allclose(predicted.numpy(), np.array(env.state), rtol=1e-12, atol=1e-12)


def test_pendulum_acceleration_and_observation_equal_gymnasiums():
    """Pendulum-v1 steps θ̇⁺ = θ̇ + θ̈·dt (then clips θ̇ to ±8): the model's θ̈ at the true ψ is that θ̈."""
    env = gym.make("Pendulum-v1").unwrapped
    obs, _ = env.reset(seed=4)
    model = PendulumModel(**pendulum.TRUE_PARAMETERS)
    for torque in (1.5, -2.0, 0.3, 0.0, -0.7):
        theta, theta_dot = env.state
        np.testing.assert_allclose(pendulum.observation_to_state(torch.as_tensor(obs, dtype=F64)).numpy(),
                                   [np.arctan2(np.sin(theta), np.cos(theta)), theta_dot], atol=1e-6)
        obs, *_ = env.step(np.array([torque], np.float32))
        with torch.no_grad():
            rates = model.dynamics(torch.tensor([theta, theta_dot], dtype=F64), torch.tensor([torque], dtype=F64))
        assert float(rates[0]) == theta_dot
        np.testing.assert_allclose(float(rates[1]), (env.state[1] - theta_dot) / env.dt, rtol=1e-5)


def mujoco_idp():
    env = gym.make("InvertedDoublePendulum-v5").unwrapped
    env.reset(seed=0)
    return env.model, env.data


def model_state_from_mujoco(qpos, qvel):
    return np.array([qpos[0], qpos[1], qpos[1] + qpos[2], qvel[0], qvel[1], qvel[1] + qvel[2]])


def rk4(model, x, u, dt, substeps):
    h = dt / substeps
    for _ in range(substeps):
        k1 = model.dynamics(x, u)
        k2 = model.dynamics(x + h / 2 * k1, u)
        k3 = model.dynamics(x + h / 2 * k2, u)
        k4 = model.dynamics(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_double_pendulum_step_against_mujoco():
    """One 0.05 s step from random near-upright states; differences are f_bias (damping, inertia)."""
    mj_model, data = mujoco_idp()
    model = DoublePendulumModel()
    rng = np.random.default_rng(1)
    errors = []
    for _ in range(10):
        qpos, qvel = rng.uniform(-0.1, 0.1, 3), rng.normal(0, 0.3, 3)
        action = rng.uniform(-0.2, 0.2)
        data.qpos[:], data.qvel[:], data.ctrl[:] = qpos, qvel, action
        mujoco.mj_forward(mj_model, data)
        for _ in range(5):
            mujoco.mj_step(mj_model, data)
        truth = model_state_from_mujoco(data.qpos, data.qvel)
        x0 = torch.from_numpy(model_state_from_mujoco(qpos, qvel))
        with torch.no_grad():
            predicted = rk4(model, x0, torch.tensor([GEAR * action], dtype=F64), 0.05, 5).numpy()
        change = truth - x0.numpy()
        errors.append(np.linalg.norm(predicted - truth) / np.linalg.norm(change))
    print(f"double pendulum one-step error relative to the state change: median {np.median(errors):.3f}, max {np.max(errors):.3f}")
    assert np.max(errors) < 0.2


def test_double_pendulum_unstable_eigenvalues_against_mujoco():
    mj_model, data = mujoco_idp()
    eps = 1e-6

    def qacc(qpos, qvel, ctrl=0.0):
        data.qpos[:], data.qvel[:], data.ctrl[:] = qpos, qvel, ctrl
        mujoco.mj_forward(mj_model, data)
        return data.qacc.copy()

    zero = np.zeros(3)
    A_mj = np.zeros((6, 6))
    A_mj[:3, 3:] = np.eye(3)
    for j in range(6):
        e = np.zeros(6)
        e[j] = eps
        plus = qacc(zero + e[:3], zero + e[3:])
        minus = qacc(zero - e[:3], zero - e[3:])
        A_mj[3:, j] = (plus - minus) / (2 * eps)
    with torch.no_grad():
        A, _ = DoublePendulumModel().linearize(torch.zeros(6, dtype=F64), torch.zeros(1, dtype=F64))
    ours = np.sort(np.linalg.eigvals(A.numpy()).real)[-2:]
    theirs = np.sort(np.linalg.eigvals(A_mj).real)[-2:]
    print(f"unstable eigenvalues: model {ours}, MuJoCo {theirs}")
    np.testing.assert_allclose(ours, theirs, rtol=0.15)


def test_observation_to_state_uses_absolute_angles():
    env = gym.make("InvertedDoublePendulum-v5").unwrapped
    obs, _ = env.reset(seed=4)
    state = observation_to_state(torch.from_numpy(obs)).numpy()
    expected = model_state_from_mujoco(env.data.qpos, env.data.qvel)
    np.testing.assert_allclose(state, expected, atol=1e-12)


def cartpole_controller(model):
    return PKController(model, Q=np.diag([1.0, 1.0, 10.0, 1.0]), R=np.eye(1) * 0.1, x_d=np.zeros(4), u_d=np.zeros(1),
                        tau=0.02, action_scale=10.0)


@pytest.mark.parametrize("head", ["deterministic", "squashed", "gaussian"])
def test_actor_mean_equals_python_control_lqr(head):
    model = CartPoleModel(**CARTPOLE_TRUE)
    controller = cartpole_controller(model)
    with torch.no_grad():
        A, B = model.linearize(torch.zeros(4, dtype=F64), torch.zeros(1, dtype=F64))
    K_ref, _, _ = control.dlqr(np.eye(4) + 0.02 * A.numpy(), 0.02 * B.numpy(), controller.Q.numpy(), controller.R.numpy())
    obs = torch.randn(16, 4, dtype=torch.float64) * 0.01
    expected = -(obs.numpy() @ K_ref.T) / 10.0
    if head == "deterministic":
        actor = PKDeterministicActor(controller, 4, 1, act_limit=1.0).double()
        action = torch.atanh(actor(obs))
    elif head == "squashed":
        actor = PKSquashedGaussianActor(controller, 4, 1, act_limit=1.0).double()
        action = torch.atanh(actor(obs, deterministic=True, with_logprob=False)[0])
    else:
        actor = PKGaussianActor(controller, 4, 1).double()
        action = actor.mean(obs)
    np.testing.assert_allclose(action.detach().numpy(), expected, rtol=1e-8, atol=1e-10)


def test_the_control_law_is_minus_k_times_the_state_error_plus_u_d_with_or_without_autograd():
    """û = (−K(x − x_d) + u_d)/action_scale with python-control's K, in the observation's dtype, for a batch and for
    one observation; the law kept for a K without autograd equals the one formed in the graph, and follows ψ."""
    model = CartPoleModel(0.5, 0.3, 0.9)
    x_d, u_d = np.array([0.3, 0.0, 0.0, 0.0]), np.array([0.5])
    controller = PKController(model, Q=np.diag([1.0, 1.0, 10.0, 1.0]), R=np.eye(1) * 0.1, x_d=x_d, u_d=u_d,
                              tau=0.02, action_scale=10.0)
    obs = torch.randn(8, 4, dtype=F64) * 0.1
    for _ in range(2):
        A, B = (M.detach().numpy() for M in controller.linear_model())
        K_ref, _, _ = control.dlqr(A, B, controller.Q.numpy(), controller.R.numpy())
        expected = (-(obs.numpy() - x_d) @ K_ref.T + u_d) / 10.0
        for dtype, rtol in ((F64, 1e-9), (torch.float32, 1e-5)):
            with torch.no_grad():
                kept = [controller(obs.to(dtype)) for _ in range(2)] + [controller(obs[0].to(dtype))]
            fresh = controller(obs.to(dtype))
            assert fresh.requires_grad and all(action.dtype == dtype for action in (*kept, fresh))
            for action in (*kept[:2], fresh):
                np.testing.assert_allclose(action.detach().numpy(), expected, rtol=rtol, atol=1e-6)
            np.testing.assert_allclose(kept[2].numpy(), expected[0], rtol=rtol, atol=1e-6)
        with torch.no_grad():
            model.log_psi.add_(0.05)


def test_an_observation_map_of_another_dtype_still_gives_the_observations_dtype():
    plain = cartpole_controller(CartPoleModel(**CARTPOLE_TRUE))
    widening = PKController(plain.model, plain.Q, plain.R, plain.x_d, plain.u_d, tau=0.02, action_scale=10.0,
                            obs_to_state=lambda obs: obs.to(F64))
    obs = torch.randn(5, 4) * 0.1
    with torch.no_grad():
        action = widening(obs)
        assert action.dtype == torch.float32
        np.testing.assert_allclose(action.numpy(), plain(obs).numpy(), rtol=1e-6)


@pytest.mark.parametrize("head", ["deterministic", "squashed", "gaussian"])
def test_diagnostics_measure_the_residual_against_the_actions_taken(head):
    """δu recovered from the actions themselves (atanh of the squashed mean minus the LQR term)."""
    torch.manual_seed(0)
    model = CartPoleModel(**CARTPOLE_TRUE)
    controller = cartpole_controller(model)
    obs = torch.randn(32, 4, dtype=torch.float64) * 0.05
    with torch.no_grad():
        prior = controller(obs)
    if head == "deterministic":
        actor = PKDeterministicActor(controller, 4, 1, act_limit=2.0).double()
        mean = lambda: 2.0 * torch.atanh(actor(obs) / 2.0)  # noqa: E731
    elif head == "squashed":
        actor = PKSquashedGaussianActor(controller, 4, 1, act_limit=2.0).double()
        mean = lambda: 2.0 * torch.atanh(actor(obs, deterministic=True, with_logprob=False)[0] / 2.0)  # noqa: E731
    else:
        actor = PKGaussianActor(controller, 4, 1).double()
        mean = lambda: actor.mean(obs)  # noqa: E731
    assert actor.diagnostics(obs)["residual_rms"] == 0
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(0.01 * torch.randn_like(p))
        residual = mean() - controller(obs)
        prior = controller(obs)
    scale = 1.0 if head == "gaussian" else 2.0  # squashed heads report pre-tanh units, multiples of a_max
    found = actor.diagnostics(obs)
    assert found["residual_rms"] == pytest.approx(float(residual.pow(2).mean().sqrt()) / scale, rel=1e-6)
    assert found["residual_mean"] == pytest.approx(float(residual.mean()) / scale, rel=1e-6, abs=1e-12)
    assert found["prior_rms"] == pytest.approx(float(prior.pow(2).mean().sqrt()) / scale, rel=1e-6)
    assert ("std_mean" in found) == (head != "deterministic")


def test_gradients_reach_psi_but_not_known_parameters():
    model = CartPoleModel(0.5, 0.3, 0.9)
    actor = PKSquashedGaussianActor(cartpole_controller(model), 4, 1, act_limit=1.0)
    obs = torch.randn(32, 4) * 0.1
    act, logp = actor(obs)
    (act.square().sum() + logp.sum()).backward()
    assert model.log_psi.grad is not None and bool((model.log_psi.grad.abs() > 0).all())
    assert all(not b.requires_grad for b in model.buffers())
    trainable = {name for name, p in actor.named_parameters() if p.requires_grad}
    assert "prior.model.log_psi" in trainable and model.unknown_names == ("masscart", "masspole", "length")
    assert not any("gravity" in name for name in trainable)


@pytest.mark.parametrize("make_model,true", [
    (lambda: CartPoleModel(0.5, 0.3, 0.9), CARTPOLE_TRUE),
    (lambda: DoublePendulumModel(9.0, 3.5, 4.8, 0.55, 0.65), IDP_TRUE),
], ids=["cartpole", "double_pendulum"])
def test_one_step_toward_the_true_gain_moves_psi_toward_the_truth(make_model, true):
    model = make_model()
    n = model.state_dim
    controller = PKController(model, Q=np.eye(n), R=np.eye(1) * 1e-3, x_d=np.zeros(n), u_d=np.zeros(1), tau=0.02)
    with torch.no_grad():
        K_true = PKController(type(model)(**true), Q=np.eye(n), R=np.eye(1) * 1e-3, x_d=np.zeros(n),
                              u_d=np.zeros(1), tau=0.02).gain()

    def distance():
        return sum((np.log(model.psi()[k]) - np.log(v)) ** 2 for k, v in true.items()) ** 0.5

    before = distance()
    loss = ((controller.gain() - K_true) / K_true.abs().clamp_min(1e-3)).square().sum()
    loss.backward()
    # a gradient step of fixed length 0.01 in log ψ: to first order it reduces the distance to
    # the truth whenever the loss is locally quadratic, g·(ψ − ψ*) ≈ |J(ψ − ψ*)|² ≥ 0
    step = 0.01 / model.log_psi.grad.norm()
    torch.optim.SGD(model.parameters(), lr=float(step)).step()
    assert distance() < before


def _psi_gradient(controller, weight):
    (controller.gain() * weight).sum().backward()
    grad = controller.model.log_psi.grad.clone()
    controller.model.zero_grad()
    return grad


def test_gain_after_a_no_grad_call_carries_the_gradient_of_a_fresh_one():
    """SAC asks for K without autograd (target actions), then with it (actor loss) at the same ψ:
    the second call's gradient equals a separate controller's, and a third call with autograd at
    that ψ (its graph handed out already) still gives a gradient rather than a second-backward error."""
    weight = torch.linspace(-1.0, 1.0, 4, dtype=torch.float64).reshape(1, 4)
    fresh = _psi_gradient(cartpole_controller(CartPoleModel(0.5, 0.3, 0.9)), weight)
    controller = cartpole_controller(CartPoleModel(0.5, 0.3, 0.9))
    with torch.no_grad():
        K = controller.gain()
    assert not K.requires_grad
    assert torch.equal(_psi_gradient(controller, weight), fresh)
    assert torch.equal(_psi_gradient(controller, weight), fresh)


def test_a_controller_with_a_recorded_graph_can_be_copied_and_pickled():
    """TD3's target actor is a deepcopy, Ray and SB3 pickle policies: the kept graph must not travel."""
    import copy
    import pickle

    controller = cartpole_controller(CartPoleModel(0.5, 0.3, 0.9))
    with torch.no_grad():
        K = controller.gain()
    for clone in (copy.deepcopy(controller), pickle.loads(pickle.dumps(controller))):
        with torch.no_grad():
            assert torch.equal(clone.gain(), K)
        assert clone.gain().requires_grad


def test_gain_is_cached_outside_autograd_and_refreshed_after_a_step():
    model = CartPoleModel(0.5, 0.3, 0.9)
    controller = cartpole_controller(model)
    with torch.no_grad():
        K1 = controller.gain()
        assert controller.gain() is K1
    with torch.no_grad():
        model.log_psi[model.unknown_names.index("length")].add_(0.1)
        K2 = controller.gain()
    assert not torch.equal(K1, K2)


@pytest.mark.parametrize("task", ["pkpaper/CartPoleContinuous-v0", "pkpaper/InvertedDoublePendulumQuadratic-v0"])
def test_a_copy_whose_psi_trains_no_gradient_solves_the_same_k_without_a_graph(task):
    """A target network's controller (ψ without requires_grad) solves K without the complex steps: python-control's
    gain at its ψ, the same as the trained controller's, and no graph node."""
    import copy

    controller = TASKS[task].controller()
    target = copy.deepcopy(controller).requires_grad_(False)
    K, K_target = controller.gain(), target.gain()
    assert controller.gain_path == target.gain_path == "compiled"
    assert K.grad_fn is not None and K_target.grad_fn is None
    A, B = (M.detach().numpy() for M in target.linear_model())
    expected, _, _ = control.dlqr(A, B, target.Q.numpy(), target.R.numpy())
    np.testing.assert_allclose(K_target.numpy(), expected, rtol=1e-8)
    np.testing.assert_allclose(K_target.numpy(), K.detach().numpy(), rtol=1e-12)


def test_the_gain_follows_a_change_of_its_costs():
    """The kernel's flat copies of Q and R are kept between calls: after an in-place change of Q (or R), K is
    python-control's LQR gain for the new costs, not the old."""
    controller = cartpole_controller(CartPoleModel(0.5, 0.3, 0.9))
    for cost in (controller.Q, controller.R):
        with torch.no_grad():
            controller.gain()
            cost.mul_(3.0)
            controller.model.log_psi.add_(1e-3)  # a new ψ, so that K is solved afresh
            K = controller.gain()
        A, B = (M.detach().numpy() for M in controller.linear_model())
        expected, _, _ = control.dlqr(A, B, controller.Q.numpy(), controller.R.numpy())
        np.testing.assert_allclose(K.numpy(), expected, rtol=1e-8)


def test_the_closed_forms_numpy_stack_equals_np_stack():
    """:data:`~pkpaper.models.base.NUMPY`'s stack (one np.asarray and a transposed view) gives np.stack's arrays
    along every axis, and refuses arrays of unequal shapes as np.stack does."""
    from pkpaper.models.base import NUMPY
    rng = np.random.default_rng(0)
    for shape in ((), (3,), (3, 4)):
        arrays = [rng.normal(size=shape) + 1j * rng.normal(size=shape) for _ in range(5)]
        for axis in range(-len(shape) - 1, len(shape) + 1):
            np.testing.assert_array_equal(NUMPY.stack(arrays, axis), np.stack(arrays, axis))
    with pytest.raises(ValueError):
        NUMPY.stack([np.zeros(3), np.zeros(2)], -1)


def test_psi_is_one_vector_and_state_dicts_of_named_parameters_still_load():
    """ψ is one parameter (one tensor for the optimiser); a state dict saved when each unknown
    parameter was its own entry (``log_psi.<name>``, the stored runs' .pt files) loads into it."""
    model = CartPoleModel(masscart=0.3, masspole=0.2, length=0.7)
    assert [name for name, _ in model.named_parameters()] == ["log_psi"]
    old = {f"log_psi.{name}": torch.tensor(float(np.log(value)), dtype=F64)
           for name, value in {"length": 0.9, "masspole": 0.05, "masscart": 1.5}.items()}
    old["gravity"] = model.gravity.clone()
    model.load_state_dict(old)
    assert model.psi() == pytest.approx({"masscart": 1.5, "masspole": 0.05, "length": 0.9})
    with pytest.raises(RuntimeError, match="unknown parameters"):
        model.load_state_dict({"log_psi.mass": torch.tensor(0.0, dtype=F64), "gravity": model.gravity})


def test_a_stored_run_loads_with_the_psi_it_logged():
    from pkpaper.experiments import cartpole_curves
    from pkpaper.paths import DATA, runs_folder
    from pkpaper.runner import load_agent, load_log

    job = next(j for j in cartpole_curves.jobs(quick=False) if j.algo == "pk-td3" and j.seed == 0 and not j.variant)
    psi = load_agent(job, runs_folder(DATA)).actor.prior.model.psi()
    last = load_log(job, runs_folder(DATA)).iloc[-1]
    assert psi == pytest.approx({name: last[f"psi_{name}"] for name in psi}, rel=1e-8)
