"""Differentiable discrete-time LQR: a batched DARE solver with an analytic backward pass.

This module is the control layer of the paper (§III "Preliminary: Differentiable MPC" and
§IV-C "Training"). It knows nothing of reinforcement learning: it maps matrices to matrices.

* :func:`dare` solves the discrete algebraic Riccati equation (paper eq. 3)

      P = Q + AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA

  for its stabilising solution, batched over any leading dimensions.
* :func:`lqr_gain` returns K = (R + BᵀPB)⁻¹BᵀPA (paper eq. 4 and eq. 17) together with P.
* :class:`DareError` is raised, naming the batch element and the reason, whenever no
  stabilising solution can be certified.

Forward pass
------------
A structured doubling algorithm (SDA; Chu, Fan, Lin & Wang 2004) runs on the whole batch in
float64. Every element is then validated: finite entries, a small relative DARE residual and a
closed-loop spectral radius ρ(A − BK) < 1. Validation matters because doubling (like value
iteration) converges *silently* to a non-stabilising P when an unstable mode carries no state
cost (a non-detectable pair), and a mode that is uncontrollable and on the unit circle gives a
tiny residual but an enormous P. Elements that fail are re-solved with
:func:`scipy.linalg.solve_discrete_are` and validated again; if that fails too, :class:`DareError`
is raised. A P whose closed loop is unstable is never returned.

Backward pass
-------------
Differentiating the DARE at the optimal gain (the terms in dK vanish because K is optimal) gives
the Stein equation dP = A_clᵀ dP A_cl + E with A_cl = A − BK and
E = dQ + Kᵀ dR K + (dA − dB K)ᵀ P A_cl + A_clᵀ P (dA − dB K). For an upstream gradient
G = ∂L/∂P (symmetrised), the adjoint S solves S = A_cl S A_clᵀ + G, and

    ∂L/∂Q = S,   ∂L/∂R = K S Kᵀ,   ∂L/∂A = 2 P A_cl S,   ∂L/∂B = −2 P A_cl S Kᵀ.

This costs O(n³) per element (Smith doubling for the Stein equation). ``backward="kronecker"``
instead forms the Jacobians of the paper's Proposition 1 (East et al. 2020): ∂vecP/∂vecA =
Z₁⁻¹Z₂ and ∂vecP/∂vecB = Z₁⁻¹Z₃, plus ∂vecP/∂vecQ = Z₁⁻¹ and ∂vecP/∂vecR = Z₁⁻¹(Aᵀ⊗Aᵀ)(PB⊗PB)(M₂⊗M₂).
Both agree because the bracket in Z₁ factorises: with X = PBM₂Bᵀ,
Z₁ = I − (Aᵀ(I − X)) ⊗ (Aᵀ(I − X)) = I − A_clᵀ ⊗ A_clᵀ, and Z₁ vec(dP) = vec(E) is the vectorised
Stein equation above. The Kronecker form is kept as a test oracle: it costs O(n⁶) time and O(n⁴)
memory, and forming M₂ = (R + BᵀPB)⁻¹ explicitly loses accuracy when R + BᵀPB is ill-conditioned.
The paper prints Z₃ with its last term cut off; the full expression (East et al. 2020) is
Z₃ = (Aᵀ⊗Aᵀ)[(PB⊗PB)(M₂⊗M₂)(I + V_mm)(I_m ⊗ BᵀP) − (I + V_nn)(PBM₂ ⊗ P)].
"""

from __future__ import annotations

import os

import numpy as np
import scipy.linalg
import torch

__all__ = ["DareError", "KERNELS", "dare", "kernel", "lqr_arrays", "lqr_arrays_adjoint", "lqr_gain", "solve_stein"]

KERNELS = ("numba", "numpy")
"""The implementations of :func:`lqr_gain`'s default path (doubling solve, adjoint backward):
``"numba"``, a compiled kernel for the solve, the gain and their adjoint (:mod:`pkpaper._dlqr_numba`),
and ``"numpy"``, this module's NumPy core, the oracle it is tested against."""


def _available_kernel() -> str:
    chosen = os.environ.get("PKPAPER_DLQR_KERNEL", "")
    if chosen and chosen not in KERNELS:
        raise ValueError(f"PKPAPER_DLQR_KERNEL must be one of {', '.join(KERNELS)}, got {chosen!r}")
    if chosen == "numpy":
        return "numpy"
    try:
        import pkpaper._dlqr_numba  # noqa: F401
    except ImportError:
        if chosen == "numba":
            raise
        return "numpy"
    return "numba"


_KERNEL = _available_kernel()


def kernel() -> str:
    """The kernel :func:`lqr_gain` runs by default: ``"numba"`` where numba is installed, else
    ``"numpy"``; the environment variable ``PKPAPER_DLQR_KERNEL`` forces one. Each training run
    records it in its JSON."""
    return _KERNEL

_SDA_MAX_ITERATIONS = 60
_SDA_TOLERANCE = 1e-13
_RESIDUAL_TOLERANCE = 1e-8
_STABILITY_MARGIN = 1e-9
_STEIN_MAX_ITERATIONS = 64


class DareError(ValueError):
    """No stabilising DARE solution could be certified for (at least) one batch element."""


def _batch_index(flat_index: int, batch_shape: torch.Size) -> tuple[int, ...]:
    return tuple(int(i) for i in np.unravel_index(flat_index, tuple(batch_shape))) if batch_shape else ()


def _describe(flat_index: int, batch_shape: torch.Size) -> str:
    return f"batch element {_batch_index(flat_index, batch_shape)}" if batch_shape else "the system"


def _symmetric(M):
    """Symmetric part of a batch of matrices (NumPy arrays or torch tensors)."""
    return 0.5 * (M + np.swapaxes(M, -1, -2)) if isinstance(M, np.ndarray) else 0.5 * (M + M.mT)


def _t(M: np.ndarray) -> np.ndarray:
    return np.swapaxes(M, -1, -2)


def _frobenius(M: np.ndarray) -> np.ndarray:
    return np.sqrt((M * M).sum(axis=(-2, -1)))


# The numerical core works on NumPy arrays: at the sizes of control problems (n ≲ 24) the
# per-call overhead of small torch kernels dominates, and NumPy's is several times lower.


def _sda(A: np.ndarray, G: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Structured doubling for X = Q + AᵀX(I + GX)⁻¹A with G = BR⁻¹Bᵀ, H₀ = Q (batched).

    Returns the limit of H_k and a boolean mask of the elements whose relative change fell
    below tolerance. Converges quadratically for stabilisable and detectable systems.
    """
    n = A.shape[-1]
    eye = np.eye(n)
    converged = np.zeros(A.shape[:-2], dtype=bool)
    with np.errstate(all="ignore"):
        for _ in range(_SDA_MAX_ITERATIONS):
            W = eye + G @ H
            try:
                WinvAG = np.linalg.solve(W, np.concatenate([A, G], axis=-1))
            except np.linalg.LinAlgError:
                break
            WinvA, WinvG = WinvAG[..., :n], WinvAG[..., n:]
            H_next = _symmetric(H + _t(A) @ H @ WinvA)
            G = _symmetric(G + A @ WinvG @ _t(A))
            A = A @ WinvA
            change = _frobenius(H_next - H) / np.maximum(_frobenius(H_next), 1e-300)
            H = H_next
            converged = change < _SDA_TOLERANCE
            if converged.all():
                break
    return H, converged & np.isfinite(H).all(axis=(-2, -1))


def _gain(A, B, R, P):
    """K = (R + BᵀPB)⁻¹BᵀPA for NumPy arrays or torch tensors."""
    if isinstance(A, np.ndarray):
        return np.linalg.solve(R + _t(B) @ P @ B, _t(B) @ P @ A)
    return torch.linalg.solve(R + B.mT @ P @ B, B.mT @ P @ A)


def _certify(A, B, Q, R, P) -> tuple[np.ndarray, list[str]]:
    """Check each element of a batched candidate P; return the pass mask and failure reasons."""
    finite = np.isfinite(P).all(axis=(-2, -1))
    P_safe = np.where(finite[..., None, None], P, 0.0)
    AtPB = _t(A) @ P_safe @ B
    K = np.linalg.solve(R + _t(B) @ P_safe @ B, _t(AtPB))
    residual = Q + _t(A) @ P_safe @ A - AtPB @ K - P_safe
    scale = _frobenius(Q) + _frobenius(_t(A) @ P_safe @ A) + _frobenius(P_safe)
    relative_residual = _frobenius(residual) / np.maximum(scale, 1e-300)
    radius = np.abs(np.linalg.eigvals(A - B @ K)).max(axis=-1)
    ok = finite & (relative_residual < _RESIDUAL_TOLERANCE) & (radius < 1.0 - _STABILITY_MARGIN)
    reasons = []
    for f, res, rho in zip(finite.tolist(), relative_residual.tolist(), radius.tolist()):
        if not f:
            reasons.append("the solution has non-finite entries")
        elif res >= _RESIDUAL_TOLERANCE:
            reasons.append(f"relative DARE residual {res:.2e} exceeds {_RESIDUAL_TOLERANCE:.0e}")
        elif rho >= 1.0 - _STABILITY_MARGIN:
            reasons.append(
                f"closed-loop spectral radius {rho:.6f} is not below 1 "
                "(the system is not stabilisable, or has an uncontrollable mode on the unit circle)"
            )
        else:
            reasons.append("")
    return ok, reasons


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _validate_inputs(A, B, Q, R, batch_shape) -> None:
    for name, M in (("A", A), ("B", B), ("Q", Q), ("R", R)):
        bad = ~np.isfinite(M).all(axis=(-2, -1))
        if bad.any():
            raise DareError(f"{_describe(_first(bad), batch_shape)}: {name} has NaN or Inf entries")
    r_min = np.linalg.eigvalsh(R)[..., 0]
    r_bad = r_min <= 1e-14 * np.maximum(_frobenius(R), 1e-300)
    if r_bad.any():
        raise DareError(f"{_describe(_first(r_bad), batch_shape)}: R is not symmetric positive definite")
    q_min = np.linalg.eigvalsh(Q)[..., 0]
    q_bad = q_min < -1e-10 * np.maximum(_frobenius(Q), 1.0)
    if q_bad.any():
        raise DareError(f"{_describe(_first(q_bad), batch_shape)}: Q is not positive semidefinite")


def _solve_and_certify(A, B, Q, R, solver, batch_shape) -> np.ndarray:
    """Solve and certify a flattened batch (N, ...) in float64; re-solve failures with SciPy."""
    _validate_inputs(A, B, Q, R, batch_shape)
    if solver == "doubling":
        G = _symmetric(B @ np.linalg.solve(R, _t(B)))
        P, converged = _sda(A, G, Q)
        ok, reasons = _certify(A, B, Q, R, P)
        failed = np.flatnonzero(~(ok & converged)).tolist()
    else:
        P = np.full_like(Q, np.nan)
        reasons = [""] * len(Q)
        failed = list(range(len(Q)))
    if not failed:
        return P
    for i in failed:
        try:
            solution = scipy.linalg.solve_discrete_are(A[i], B[i], Q[i], R[i])
        except (np.linalg.LinAlgError, ValueError) as error:
            doubling = reasons[i] or f"doubling did not converge in {_SDA_MAX_ITERATIONS} iterations"
            context = f"{doubling}; " if solver == "doubling" else ""
            raise DareError(_explain(A[i], B[i], i, batch_shape, f"{context}SciPy: {error}")) from error
        P[i] = _symmetric(solution)
    ok_retry, retry_reasons = _certify(A[failed], B[failed], Q[failed], R[failed], P[failed])
    for j, i in enumerate(failed):
        if not ok_retry[j]:
            raise DareError(_explain(A[i], B[i], i, batch_shape, retry_reasons[j]))
    return P


def _explain(A, B, flat_index, batch_shape, reason: str) -> str:
    """The error message for a failed element, naming uncontrollable unstable modes if any."""
    where = _describe(flat_index, batch_shape)
    uncontrollable = _unstable_uncontrollable_modes(A, B)
    if uncontrollable:
        modes = ", ".join(f"{complex(z):.4g}" for z in uncontrollable)
        return f"{where}: (A, B) is not stabilisable; the modes {modes} (|λ| ≥ 1) are uncontrollable"
    return f"{where}: no stabilising solution ({reason})"


def _unstable_uncontrollable_modes(A: np.ndarray, B: np.ndarray) -> list[complex]:
    """Eigenvalues λ of A with |λ| ≥ 1 that fail the PBH test rank [A − λI, B] = n."""
    n = A.shape[-1]
    scale = np.linalg.norm(np.concatenate([A, B], axis=-1)) + 1.0
    return [
        z for z in np.linalg.eigvals(A)
        if abs(z) >= 1.0 - _STABILITY_MARGIN
        and np.linalg.svd(np.concatenate([A - z * np.eye(n), B], axis=-1), compute_uv=False)[-1] < 1e-9 * scale
    ]


def _stein(A: np.ndarray, G: np.ndarray) -> np.ndarray:
    S = G
    power = A
    for _ in range(_STEIN_MAX_ITERATIONS):
        increment = power @ S @ _t(power)
        S = S + increment
        power = power @ power
        if (_frobenius(increment) <= 1e-16 * _frobenius(S)).all():
            break
    return S


def solve_stein(A: torch.Tensor, G: torch.Tensor) -> torch.Tensor:
    """Solve S = A S Aᵀ + G for Schur-stable A by Smith doubling (batched, O(n³) per step).

    S = Σₖ Aᵏ G (Aᵀ)ᵏ; each doubling step squares A, so ρ(A) = 0.99 needs about 12 steps.
    Not differentiable; returns float64.
    """
    as_numpy = lambda M: M.detach().to(torch.float64).numpy()  # noqa: E731
    return torch.from_numpy(_stein(as_numpy(A), as_numpy(G)))


def _vec(M: torch.Tensor) -> torch.Tensor:
    """Column-major vectorisation, the convention of Proposition 1."""
    return M.mT.reshape(*M.shape[:-2], -1)


def _unvec(v: torch.Tensor, rows: int, cols: int) -> torch.Tensor:
    return v.reshape(*v.shape[:-1], cols, rows).mT


def _commutation(rows: int, cols: int, dtype) -> torch.Tensor:
    """V with V vec(X) = vec(Xᵀ) for X of shape (rows, cols)."""
    V = torch.zeros(rows * cols, rows * cols, dtype=dtype)
    for i in range(rows):
        for j in range(cols):
            V[i * cols + j, j * rows + i] = 1.0
    return V


def _kron(X: torch.Tensor, Y: torch.Tensor) -> torch.Tensor:
    """Batched Kronecker product."""
    *batch, a, b = X.shape
    c, d = Y.shape[-2:]
    return (X[..., :, None, :, None] * Y[..., None, :, None, :]).reshape(*batch, a * c, b * d)


def _kronecker_jacobians(A, B, R, P):
    """Proposition 1 of the paper (East et al. 2020): dvecP/dvec{A, B, Q, R}."""
    n, m = B.shape[-2:]
    dtype = A.dtype
    I_n, I_m = torch.eye(n, dtype=dtype), torch.eye(m, dtype=dtype)
    I_n2, I_m2 = torch.eye(n * n, dtype=dtype), torch.eye(m * m, dtype=dtype)
    V_nn, V_mm = _commutation(n, n, dtype), _commutation(m, m, dtype)
    M2 = torch.linalg.inv(R + B.mT @ P @ B)
    M1 = P - P @ B @ M2 @ B.mT @ P
    PB = P @ B
    PBM2Bt = PB @ M2 @ B.mT
    AtkAt = _kron(A.mT, A.mT)
    PBkPB_M2kM2 = _kron(PB, PB) @ _kron(M2, M2)
    Z1 = I_n2 - AtkAt @ (
        I_n2 - _kron(PBM2Bt, I_n.expand_as(A)) + PBkPB_M2kM2 @ _kron(B.mT, B.mT) - _kron(I_n.expand_as(A), PBM2Bt)
    )
    Z2 = (V_nn + I_n2) @ _kron(I_n.expand_as(A), A.mT @ M1)
    Z3 = AtkAt @ (
        PBkPB_M2kM2 @ (I_m2 + V_mm) @ _kron(I_m.expand(*A.shape[:-2], m, m), B.mT @ P)
        - (I_n2 + V_nn) @ _kron(PB @ M2, P)
    )
    ZR = AtkAt @ PBkPB_M2kM2
    Z1_inv = torch.linalg.inv(Z1)
    return Z1_inv @ Z2, Z1_inv @ Z3, Z1_inv, Z1_inv @ ZR


class _DareFunction(torch.autograd.Function):
    """P = dare(A, B, Q, R) on a flat float64 batch, with the analytic backward of the module docstring."""

    @staticmethod
    def forward(ctx, A, B, Q, R, solver, backward, batch_shape):
        P = torch.from_numpy(_solve_and_certify(A.numpy(), B.numpy(), Q.numpy(), R.numpy(), solver, batch_shape))
        ctx.save_for_backward(A, B, R, P)
        ctx.backward_kind = backward
        return P

    @staticmethod
    def backward(ctx, grad_P):
        A, B, R, P = ctx.saved_tensors
        n, m = B.shape[-2:]
        if ctx.backward_kind == "kronecker":
            J_A, J_B, J_Q, J_R = _kronecker_jacobians(A, B, R, P)
            g = _vec(grad_P)[..., None, :]
            grads = [
                _unvec((g @ J).squeeze(-2), rows, cols)
                for J, (rows, cols) in ((J_A, (n, n)), (J_B, (n, m)), (J_Q, (n, n)), (J_R, (m, m)))
            ]
            return (*grads, None, None, None)
        A, B, R, P = (M.numpy() for M in (A, B, R, P))
        K = _gain(A, B, R, P)
        A_cl = A - B @ K
        S = _stein(A_cl, _symmetric(grad_P.detach().numpy()))
        PAclS = P @ A_cl @ S
        grads = (2.0 * PAclS, -2.0 * PAclS @ _t(K), S, K @ S @ _t(K))
        return (*(torch.from_numpy(g) for g in grads), None, None, None)


def lqr_arrays(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
               batch_shape: tuple = ()) -> tuple[np.ndarray, np.ndarray]:
    """(P, K) of :func:`lqr_gain` on a flat float64 batch of C-contiguous NumPy arrays (N, ...), by the
    kernel of :func:`kernel`: the compiled certified solve where numba is installed, with the NumPy core
    (its SciPy fallback and its :class:`DareError` messages, elements named within `batch_shape`) for a
    batch it does not certify. For callers that hold their matrices as arrays (:mod:`pkpaper.pk`'s gain)."""
    ok = np.zeros(len(A), dtype=bool)
    if _KERNEL == "numba":
        from pkpaper import _dlqr_numba

        try:
            P, K, ok = _dlqr_numba.solve(A, B, Q, R)
        except np.linalg.LinAlgError:  # a singular doubling step: the NumPy core says why
            pass
    if not ok.all():
        P = _solve_and_certify(A, B, Q, R, "doubling", batch_shape)
        K = _gain(A, B, R, P)
    return P, K


def lqr_arrays_adjoint(A, B, R, P, K, grad_K, grad_P) -> tuple[np.ndarray, ...]:
    """∂L/∂(A, B, Q, R) from ∂L/∂K and ∂L/∂P for the solution (P, K) of :func:`lqr_arrays` (flat float64
    batches): the adjoint of the module docstring, by the compiled kernel (``kernel() == "numba"``)."""
    from pkpaper import _dlqr_numba

    grad_A, grad_B, grad_Q, grad_R = _dlqr_numba.backward(A, B, R, P, K, grad_K, grad_P)
    return grad_A, grad_B, _symmetric(grad_Q), _symmetric(grad_R)


class _LqrFunction(torch.autograd.Function):
    """(K, P) = lqr_gain(A, B, Q, R) on a flat float64 batch by the compiled kernel (:func:`lqr_arrays`,
    :func:`lqr_arrays_adjoint`); only the symmetric parts of Q and R enter."""

    @staticmethod
    def forward(ctx, A, B, Q, R, batch_shape):
        a, b = A.numpy(), B.numpy()
        q, r = np.ascontiguousarray(_symmetric(Q.numpy())), np.ascontiguousarray(_symmetric(R.numpy()))
        P, K = lqr_arrays(a, b, q, r, batch_shape)
        P, K = torch.from_numpy(P), torch.from_numpy(K)
        ctx.save_for_backward(A, B, R, P, K)
        return K, P

    @staticmethod
    def backward(ctx, grad_K, grad_P):
        A, B, R, P, K = ctx.saved_tensors
        grad_K = torch.zeros_like(K) if grad_K is None else grad_K
        grad_P = torch.zeros_like(P) if grad_P is None else grad_P
        grads = lqr_arrays_adjoint(A.numpy(), B.numpy(), np.ascontiguousarray(_symmetric(R.numpy())), P.numpy(),
                                   K.numpy(), np.ascontiguousarray(grad_K.detach().numpy()),
                                   np.ascontiguousarray(grad_P.detach().numpy()))
        return (*(torch.from_numpy(np.ascontiguousarray(g)) for g in grads), None)


def _broadcast(A, B, Q, R):
    for name, M in (("A", A), ("B", B), ("Q", Q), ("R", R)):
        if not isinstance(M, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(M).__name__}")
        if M.dim() < 2:
            raise ValueError(f"{name} must have at least 2 dimensions, got shape {tuple(M.shape)}")
    n, m = B.shape[-2:]
    expected = {"A": (n, n), "Q": (n, n), "R": (m, m)}
    for name, M in (("A", A), ("Q", Q), ("R", R)):
        if tuple(M.shape[-2:]) != expected[name]:
            raise ValueError(
                f"{name} has trailing shape {tuple(M.shape[-2:])}, expected {expected[name]} for B of shape (..., {n}, {m})"
            )
    batch_shape = torch.broadcast_shapes(A.shape[:-2], B.shape[:-2], Q.shape[:-2], R.shape[:-2])
    dtype = torch.promote_types(torch.promote_types(A.dtype, B.dtype), torch.promote_types(Q.dtype, R.dtype))
    if not dtype.is_floating_point:
        raise TypeError(f"A, B, Q, R must be floating point, got {dtype}")

    def flat(M, rows, cols):
        return M.to(torch.float64).expand(*batch_shape, rows, cols).reshape(-1, rows, cols).contiguous()

    return flat(A, n, n), flat(B, n, m), flat(Q, n, n), flat(R, m, m), batch_shape, dtype


def _solve_flat(A, B, Q, R, solver, backward, batch_shape) -> torch.Tensor:
    if solver not in ("doubling", "scipy"):
        raise ValueError(f"solver must be 'doubling' or 'scipy', got {solver!r}")
    if backward not in ("adjoint", "kronecker"):
        raise ValueError(f"backward must be 'adjoint' or 'kronecker', got {backward!r}")
    return _DareFunction.apply(A, B, _symmetric(Q), _symmetric(R), solver, backward, batch_shape)


def dare(
    A: torch.Tensor,
    B: torch.Tensor,
    Q: torch.Tensor,
    R: torch.Tensor,
    solver: str = "doubling",
    backward: str = "adjoint",
) -> torch.Tensor:
    """Stabilising solution P of the DARE (paper eq. 3), differentiable in A, B, Q and R.

    Args:
        A: state matrix, shape (..., n, n).
        B: input matrix, shape (..., n, m).
        Q: state cost, symmetric positive semidefinite, shape (..., n, n).
        R: input cost, symmetric positive definite, shape (..., m, m).
        solver: ``"doubling"`` (default: batched structured doubling, SciPy only as fallback) or
            ``"scipy"`` (:func:`scipy.linalg.solve_discrete_are` element by element, the paper's
            recipe; kept for comparison).
        backward: ``"adjoint"`` (default, O(n³)) or ``"kronecker"`` (the paper's Proposition 1,
            O(n⁶); a test oracle).

    Leading dimensions broadcast. float32 and float64 inputs are accepted; the solve runs in
    float64 and P is returned in the promoted input dtype with the broadcast batch shape.
    Only the symmetric parts of Q and R enter.

    Raises:
        DareError: an input holds NaN or Inf, R is not positive definite, Q is not positive
            semidefinite, or no stabilising solution exists for some batch element.
    """
    A64, B64, Q64, R64, batch_shape, dtype = _broadcast(A, B, Q, R)
    P = _solve_flat(A64, B64, Q64, R64, solver, backward, batch_shape)
    n = A64.shape[-1]
    return P.reshape(*batch_shape, n, n).to(dtype)


def lqr_gain(
    A: torch.Tensor,
    B: torch.Tensor,
    Q: torch.Tensor,
    R: torch.Tensor,
    solver: str = "doubling",
    backward: str = "adjoint",
    kernel: str | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Discrete LQR gain K = (R + BᵀPB)⁻¹BᵀPA (paper eq. 4 and eq. 17) and the DARE solution P.

    The optimal input is u = −K(x − x_d) + u_d. Shapes, dtypes and errors as in :func:`dare`;
    K has shape (..., m, n). Gradients flow to A, B, Q and R both directly and through P.

    `kernel` (default :func:`kernel`) picks the implementation of the default solver and
    backward: ``"numba"`` runs the solve, K and their adjoint as compiled calls, ``"numpy"`` forms
    K from P with ordinary torch operations on top of :func:`dare`'s NumPy core. Both certify
    alike and raise the same errors; their results agree to rounding (tested).
    """
    kernel = _KERNEL if kernel is None else kernel
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
    A64, B64, Q64, R64, batch_shape, dtype = _broadcast(A, B, Q, R)
    n, m = B64.shape[-2:]
    if kernel == "numba" and (solver, backward) == ("doubling", "adjoint"):
        K, P = _LqrFunction.apply(A64, B64, Q64, R64, batch_shape)
        return K.reshape(*batch_shape, m, n).to(dtype), P.reshape(*batch_shape, n, n).to(dtype)
    P = _solve_flat(A64, B64, Q64, R64, solver, backward, batch_shape)
    K = _gain(A64, B64, _symmetric(R64), P)
    return K.reshape(*batch_shape, m, n).to(dtype), P.reshape(*batch_shape, n, n).to(dtype)
