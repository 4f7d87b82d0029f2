"""pkpaper.dlqr against SciPy, python-control and finite differences."""

import control
import numpy as np
import pytest
import scipy.linalg
import torch

from pkpaper.dlqr import DareError, dare, lqr_gain, solve_stein

F64 = torch.float64


def random_system(n, m, seed, radius=1.3):
    """A random (generically controllable) system whose A has spectral radius `radius`."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= radius / np.abs(np.linalg.eigvals(A)).max()
    B = rng.standard_normal((n, m))
    L = rng.standard_normal((n, n))
    Q = L @ L.T / n + 0.1 * np.eye(n)
    S = rng.standard_normal((m, m))
    R = S @ S.T + 0.5 * np.eye(m)
    return [torch.from_numpy(M) for M in (A, B, Q, R)]


SIZES = [(n, m) for n in (2, 4, 6, 12) for m in (1, 2)]


@pytest.mark.parametrize("n,m", SIZES)
def test_matches_scipy_and_control(n, m):
    A, B, Q, R = random_system(n, m, seed=10 * n + m)
    K, P = lqr_gain(A, B, Q, R)
    P_ref = scipy.linalg.solve_discrete_are(A.numpy(), B.numpy(), Q.numpy(), R.numpy())
    K_ref, S_ref, _ = control.dlqr(A.numpy(), B.numpy(), Q.numpy(), R.numpy())
    scale = np.abs(P_ref).max()
    np.testing.assert_allclose(P.numpy(), P_ref, atol=1e-9 * scale, rtol=0)
    np.testing.assert_allclose(P.numpy(), S_ref, atol=1e-9 * scale, rtol=0)
    np.testing.assert_allclose(K.numpy(), K_ref, atol=1e-8 * np.abs(K_ref).max(), rtol=0)
    assert np.abs(np.linalg.eigvals(A.numpy() - B.numpy() @ K.numpy())).max() < 1


def test_batch_equals_elements_and_broadcasts():
    systems = [random_system(4, 2, seed) for seed in range(5)]
    A, B, Q, R = (torch.stack(parts) for parts in zip(*systems))
    K, P = lqr_gain(A.reshape(5, 1, 4, 4), B.reshape(5, 1, 4, 2), Q[0], R[0])
    assert K.shape == (5, 1, 2, 4) and P.shape == (5, 1, 4, 4)
    for i in range(5):
        K_i, P_i = lqr_gain(A[i], B[i], Q[0], R[0])
        torch.testing.assert_close(P[i, 0], P_i, rtol=1e-10, atol=1e-10)
        torch.testing.assert_close(K[i, 0], K_i, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("backward", ["adjoint", "kronecker"])
@pytest.mark.parametrize("n,m", [(3, 1), (4, 2)])
def test_gradcheck(backward, n, m):
    inputs = [M.clone().requires_grad_() for M in random_system(n, m, seed=n + m)]
    assert torch.autograd.gradcheck(lambda *x: dare(*x, backward=backward), inputs)
    assert torch.autograd.gradcheck(lambda *x: lqr_gain(*x, backward=backward)[0], inputs)


def test_adjoint_equals_kronecker_on_a_batch():
    systems = [random_system(5, 2, seed) for seed in range(4)]
    grads = {}
    for backward in ("adjoint", "kronecker"):
        inputs = [torch.stack(parts).requires_grad_() for parts in zip(*systems)]
        K, P = lqr_gain(*inputs, backward=backward)
        (K.sin().sum() + (P * P).sum()).backward()
        grads[backward] = [x.grad for x in inputs]
    for a, k in zip(grads["adjoint"], grads["kronecker"]):
        torch.testing.assert_close(a, k, rtol=1e-7, atol=1e-9)


def test_gradient_matches_finite_differences_of_scipy():
    """Directional derivatives of a loss on K, the reference side computed with SciPy alone."""
    A, B, Q, R = random_system(6, 1, seed=3)
    rng = np.random.default_rng(0)
    W = rng.standard_normal((1, 6))

    def loss_scipy(A_, B_, Q_, R_):
        P = scipy.linalg.solve_discrete_are(A_, B_, Q_, R_)
        K = np.linalg.solve(R_ + B_.T @ P @ B_, B_.T @ P @ A_)
        return float((W * K).sum())

    inputs = [M.clone().requires_grad_() for M in (A, B, Q, R)]
    K, _ = lqr_gain(*inputs)
    (torch.from_numpy(W) * K).sum().backward()
    base = [M.numpy() for M in (A, B, Q, R)]
    eps = 1e-6
    for index, x in enumerate(inputs):
        D = rng.standard_normal(base[index].shape)
        if index >= 2:
            D = D + D.T
        plus = [M.copy() for M in base]
        minus = [M.copy() for M in base]
        plus[index] += eps * D
        minus[index] -= eps * D
        fd = (loss_scipy(*plus) - loss_scipy(*minus)) / (2 * eps)
        analytic = float((x.grad.numpy() * D).sum())
        assert analytic == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_solve_stein_matches_scipy():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((5, 5))
    A *= 0.97 / np.abs(np.linalg.eigvals(A)).max()
    G = rng.standard_normal((5, 5))
    G = G @ G.T
    S = solve_stein(torch.from_numpy(A), torch.from_numpy(G))
    np.testing.assert_allclose(S.numpy(), scipy.linalg.solve_discrete_lyapunov(A, G), rtol=1e-9, atol=1e-9)


def test_not_stabilisable_raises():
    A = torch.diag(torch.tensor([1.5, 0.5], dtype=F64))
    B = torch.tensor([[0.0], [1.0]], dtype=F64)
    with pytest.raises(DareError, match="not stabilisable"):
        dare(A, B, torch.eye(2, dtype=F64), torch.eye(1, dtype=F64))


def test_uncontrollable_mode_on_unit_circle_raises():
    theta = 0.3
    rotation = [[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]]
    A = torch.from_numpy(scipy.linalg.block_diag(rotation, 0.5))
    B = torch.tensor([[0.0], [0.0], [1.0]], dtype=F64)
    with pytest.raises(DareError):
        dare(A, B, torch.eye(3, dtype=F64), torch.eye(1, dtype=F64))


def test_batch_error_names_the_element():
    good = torch.eye(2, dtype=F64) * 0.5
    bad = torch.diag(torch.tensor([2.0, 0.5], dtype=F64))
    A = torch.stack([good, good, bad]).reshape(3, 2, 2)
    B = torch.tensor([[0.0], [1.0]], dtype=F64)
    with pytest.raises(DareError, match=r"batch element \(2,\)"):
        dare(A, B, torch.eye(2, dtype=F64), torch.eye(1, dtype=F64))


def test_not_detectable_gives_the_stabilising_solution():
    """An unstable mode with zero state cost: doubling alone converges to P = 0 on that mode."""
    A = torch.diag(torch.tensor([2.0, 0.5], dtype=F64))
    B = torch.ones(2, 1, dtype=F64)
    Q = torch.diag(torch.tensor([0.0, 1.0], dtype=F64))
    R = torch.eye(1, dtype=F64)
    K, P = lqr_gain(A, B, Q, R)
    P_ref = scipy.linalg.solve_discrete_are(A.numpy(), B.numpy(), Q.numpy(), R.numpy())
    np.testing.assert_allclose(P.numpy(), P_ref, rtol=1e-9)
    assert np.abs(np.linalg.eigvals((A - B @ K).numpy())).max() < 1


@pytest.mark.parametrize("position", range(4))
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_input_raises(position, value):
    inputs = random_system(3, 1, seed=0)
    inputs[position][0, 0] = value
    with pytest.raises(DareError, match=["A", "B", "Q", "R"][position] + " has NaN or Inf"):
        dare(*inputs)


def test_bad_cost_matrices_raise():
    A, B, Q, R = random_system(3, 1, seed=0)
    with pytest.raises(DareError, match="R is not symmetric positive definite"):
        dare(A, B, Q, -R)
    with pytest.raises(DareError, match="Q is not positive semidefinite"):
        dare(A, B, -Q, R)


def test_float32_in_float32_out():
    systems64 = random_system(6, 1, seed=5)
    K32, P32 = lqr_gain(*(M.float() for M in systems64))
    K64, P64 = lqr_gain(*(M.float().double() for M in systems64))
    assert K32.dtype == torch.float32 and P32.dtype == torch.float32
    torch.testing.assert_close(P32, P64.float(), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(K32, K64.float(), rtol=1e-5, atol=1e-5)


def test_shape_errors_are_clear():
    A, B, Q, R = random_system(3, 1, seed=0)
    with pytest.raises(ValueError, match="Q has trailing shape"):
        dare(A, B, Q[:2, :2], R)


# ----------------------------------------------------------------------------------------------
# the compiled kernel against the NumPy core, its oracle

from pkpaper import dlqr  # noqa: E402

KERNELS = pytest.mark.parametrize("kernel", dlqr.KERNELS)


def test_the_default_kernel_is_reported_and_compiled_where_numba_is_installed():
    pytest.importorskip("numba")
    assert dlqr.kernel() == "numba"


@pytest.mark.parametrize("n,m", [(2, 1), (4, 1), (6, 1), (6, 2), (12, 2)])
def test_the_kernels_agree_to_rounding(n, m):
    """K, P and every gradient of a loss on both, for a batch: the compiled kernel within 1e-9 of the
    NumPy core (relative to the largest entry)."""
    systems = [random_system(n, m, seed) for seed in range(3)]
    weights = torch.randn(3, m, n, dtype=F64, generator=torch.Generator().manual_seed(n)), \
        torch.randn(3, n, n, dtype=F64, generator=torch.Generator().manual_seed(m))
    results = {}
    for kernel in dlqr.KERNELS:
        inputs = [torch.stack(parts).requires_grad_() for parts in zip(*systems)]
        K, P = lqr_gain(*inputs, kernel=kernel)
        ((weights[0] * K).sum() + (weights[1] * P).sum()).backward()
        results[kernel] = [K.detach(), P.detach(), *(x.grad for x in inputs)]
    for compiled, oracle in zip(*results.values()):
        assert float((compiled - oracle).abs().max() / oracle.abs().max()) < 1e-9


@KERNELS
def test_each_kernel_matches_python_control(kernel):
    A, B, Q, R = random_system(6, 1, seed=7)
    K, P = lqr_gain(A, B, Q, R, kernel=kernel)
    K_ref, P_ref, _ = control.dlqr(A.numpy(), B.numpy(), Q.numpy(), R.numpy())
    np.testing.assert_allclose(K.numpy(), K_ref, rtol=1e-9)
    np.testing.assert_allclose(P.numpy(), P_ref, rtol=1e-9)


@KERNELS
def test_each_kernel_passes_gradcheck(kernel):
    inputs = [M.clone().requires_grad_() for M in random_system(3, 2, seed=3)]
    assert torch.autograd.gradcheck(lambda *x: lqr_gain(*x, kernel=kernel), inputs)


@KERNELS
def test_each_kernel_raises_the_oracles_errors(kernel):
    cases = []
    A = torch.diag(torch.tensor([1.5, 0.5], dtype=F64))
    cases.append((A, torch.tensor([[0.0], [1.0]], dtype=F64), torch.eye(2, dtype=F64), torch.eye(1, dtype=F64)))
    good, bad = torch.eye(2, dtype=F64) * 0.5, torch.diag(torch.tensor([2.0, 0.5], dtype=F64))
    cases.append((torch.stack([good, good, bad]), torch.tensor([[0.0], [1.0]], dtype=F64), torch.eye(2, dtype=F64),
                  torch.eye(1, dtype=F64)))
    A, B, Q, R = random_system(3, 1, seed=0)
    cases += [(A, B, Q, -R), (A, B, -Q, R), (A.clone().fill_(float("nan")), B, Q, R)]
    for case in cases:
        with pytest.raises(DareError) as oracle:
            lqr_gain(*case, kernel="numpy")
        with pytest.raises(DareError) as compiled:
            lqr_gain(*case, kernel=kernel)
        assert str(compiled.value) == str(oracle.value)


def test_an_uncertified_element_goes_to_the_oracle_and_its_scipy_fallback():
    """Not detectable: doubling alone converges to a non-stabilising P, which the certification
    rejects; the NumPy core's SciPy fallback then gives the stabilising solution under either kernel."""
    A = torch.diag(torch.tensor([2.0, 0.5], dtype=F64))
    B, Q, R = torch.ones(2, 1, dtype=F64), torch.diag(torch.tensor([0.0, 1.0], dtype=F64)), torch.eye(1, dtype=F64)
    P_ref = scipy.linalg.solve_discrete_are(A.numpy(), B.numpy(), Q.numpy(), R.numpy())
    for kernel in dlqr.KERNELS:
        np.testing.assert_allclose(lqr_gain(A, B, Q, R, kernel=kernel)[1].numpy(), P_ref, rtol=1e-9)


def test_an_unknown_kernel_is_refused():
    with pytest.raises(ValueError, match="kernel must be one of numba, numpy"):
        lqr_gain(*random_system(2, 1, seed=0), kernel="cuda")


@pytest.mark.skipif(dlqr.kernel() != "numba", reason="the compiled kernel needs numba")
@pytest.mark.parametrize("discrete", [False, True], ids=["euler", "discrete"])
def test_the_compiled_complex_step_solve_and_its_adjoint_equal_the_numpy_core_with_autograd(discrete):
    """_dlqr_numba.solve_complex_step on three systems A(ψ) = A₀ + ψ₀A₁ + ψ₁²A₂, B(ψ) = B₀ + ψ₁B₁ (evaluated at ψ and
    at its complex steps; Euler-discretised, or taken as discrete) against the NumPy core's lqr_gain of the same
    systems in torch, and backward_complex_step's ∂(w·K)/∂ψ against autograd through it."""
    from pkpaper import _dlqr_numba
    rng, tau, step = np.random.default_rng(3), 0.05, 1e-30
    G, n, m = 3, 4, 1
    A0, A1, A2 = (rng.normal(0, 1, (G, n, n)) for _ in range(3))
    B0, B1 = rng.normal(0, 1, (G, n, m)), rng.normal(0, 0.3, (G, n, m))
    Q, R = np.broadcast_to(np.eye(n), (G, n, n)).copy(), np.broadcast_to(np.eye(m), (G, m, m)).copy()
    psi = np.array([0.7, 1.3])

    def system(p):
        return A0 + p[0] * A1 + p[1] ** 2 * A2, B0 + p[1] * B1
    points = psi + 1j * step * np.vstack([np.zeros(2), np.eye(2)])
    A_steps, B_steps = (np.stack(M) for M in zip(*(system(p) for p in points)))
    A, B, dA, dB, P, K, certified = _dlqr_numba.solve_complex_step(A_steps, B_steps, step, discrete, tau, Q, R)
    assert certified

    psi_t = torch.tensor(psi, requires_grad=True)
    A0_t, A1_t, A2_t, B0_t, B1_t = (torch.as_tensor(M) for M in (A0, A1, A2, B0, B1))
    A_t, B_t = A0_t + psi_t[0] * A1_t + psi_t[1] ** 2 * A2_t, B0_t + psi_t[1] * B1_t
    scale = 1.0 if discrete else tau
    if not discrete:
        A_t, B_t = torch.eye(n, dtype=F64) + tau * A_t, tau * B_t
    K_t, _ = lqr_gain(A_t, B_t, torch.as_tensor(Q), torch.as_tensor(R), kernel="numpy")
    np.testing.assert_allclose(A, A_t.detach().numpy(), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(K, K_t.detach().numpy(), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(dA[0], scale * A1, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(dB[1], scale * B1, rtol=1e-14, atol=1e-15)
    weight = rng.normal(0, 1, K.shape)
    (oracle,) = torch.autograd.grad((torch.as_tensor(weight) * K_t).sum(), psi_t)
    ours = _dlqr_numba.backward_complex_step(A, B, R, P, K, weight, dA, dB)
    np.testing.assert_allclose(ours, oracle.numpy(), rtol=1e-8, atol=1e-10)
