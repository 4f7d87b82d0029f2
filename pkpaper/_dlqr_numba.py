"""The compiled kernel of :mod:`pkpaper.dlqr`: the certified DARE solve, the LQR gain and their
adjoint for a flat float64 batch, one element at a time in numba's nopython mode.

The mathematics is that of :mod:`pkpaper.dlqr`'s NumPy core, which stays the oracle: structured
doubling, then the same certification (finite entries, relative DARE residual, closed-loop spectral
radius) with the same tolerances. Where the NumPy core runs a few dozen NumPy calls per solve on
4×4 or 6×6 matrices, whose per-call overhead is the whole cost, this kernel runs one compiled call.
It reports, per element, whether the solution was certified; :mod:`pkpaper.dlqr` hands every batch
with an uncertified element to the NumPy core, so errors and the SciPy fallback are the oracle's.

Compiled on first use and cached on disk (``cache=True``), so later processes load it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

SDA_MAX_ITERATIONS = 60
SDA_TOLERANCE = 1e-13
RESIDUAL_TOLERANCE = 1e-8
STABILITY_MARGIN = 1e-9
STEIN_MAX_ITERATIONS = 64


@njit(cache=True)
def _mm(A, B):
    """A @ B by loops: at these sizes a BLAS call's overhead exceeds the arithmetic."""
    n, k = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for p in range(k):
            a = A[i, p]
            if a != 0.0:
                for j in range(m):
                    C[i, j] += a * B[p, j]
    return C


@njit(cache=True)
def _symmetric(M):
    return 0.5 * (M + M.T)


@njit(cache=True)
def _frobenius(M):
    return np.sqrt((M * M).sum())


@njit(cache=True)
def _gesv(A, B):
    """X with A X = B by Gaussian elimination with partial pivoting; (X, False) if A is singular."""
    n = A.shape[0]
    M = A.copy()
    X = B.copy()
    m = X.shape[1]
    scale = np.abs(A).max()
    for c in range(n):
        pivot = c + np.argmax(np.abs(M[c:, c]))
        if not np.abs(M[pivot, c]) > 1e-300 * max(scale, 1e-300):
            return X, False
        if pivot != c:
            for j in range(n):
                M[c, j], M[pivot, j] = M[pivot, j], M[c, j]
            for j in range(m):
                X[c, j], X[pivot, j] = X[pivot, j], X[c, j]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            if f != 0.0:
                for j in range(c, n):
                    M[r, j] -= f * M[c, j]
                for j in range(m):
                    X[r, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(m):
            total = X[c, j]
            for k in range(c + 1, n):
                total -= M[c, k] * X[k, j]
            X[c, j] = total / M[c, c]
    return X, True


@njit(cache=True)
def _valid_costs(Q, R) -> bool:
    """The NumPy core's input checks on Q and R: finite, R positive definite, Q positive semidefinite."""
    if not (np.isfinite(Q).all() and np.isfinite(R).all()):
        return False
    if np.linalg.eigvalsh(R)[0] <= 1e-14 * max(_frobenius(R), 1e-300):
        return False
    return np.linalg.eigvalsh(Q)[0] >= -1e-10 * max(_frobenius(Q), 1.0)


@njit(cache=True)
def _stable(A) -> bool:
    """ρ(A) < 1 − STABILITY_MARGIN, the NumPy core's test. ρ(A) ≤ ‖A^k‖^(1/k) for every k, so a
    Frobenius norm of A^(2^j) below (1 − margin)^(2^j) proves it after a few squarings; where the
    bound does not settle it, the eigenvalues decide, as in the NumPy core."""
    M = A.copy()
    bound = 1.0 - STABILITY_MARGIN
    for _ in range(30):
        M = _mm(M, M)
        bound = bound * bound
        norm = _frobenius(M)
        if norm < bound:
            return True
        if not np.isfinite(norm) or norm > 1e150:
            break
    return np.abs(np.linalg.eigvals(A.astype(np.complex128))).max() < 1.0 - STABILITY_MARGIN


@njit(cache=True)
def _solve_one(A, B, Q, R, costs_checked):
    """(P, K, certified) for one element; `costs_checked`: Q and R already passed :func:`_valid_costs`."""
    n, m = B.shape
    P = np.zeros((n, n))
    K = np.zeros((m, n))
    if not (np.isfinite(A).all() and np.isfinite(B).all() and (costs_checked or _valid_costs(Q, R))):
        return P, K, False
    eye = np.eye(n)
    RinvBt, ok = _gesv(R, np.ascontiguousarray(B.T))
    if not ok:
        return P, K, False
    G = _symmetric(_mm(B, RinvBt))
    H = Q.copy()
    Ak = A.copy()
    converged = False
    AG = np.empty((n, 2 * n))
    for _ in range(SDA_MAX_ITERATIONS):
        W = eye + _mm(G, H)
        AG[:, :n] = Ak
        AG[:, n:] = G
        WinvAG, ok = _gesv(W, AG)
        if not ok:
            return P, K, False
        WinvA = np.ascontiguousarray(WinvAG[:, :n])
        WinvG = np.ascontiguousarray(WinvAG[:, n:])
        AkT = np.ascontiguousarray(Ak.T)
        H_next = _symmetric(H + _mm(_mm(AkT, H), WinvA))
        G = _symmetric(G + _mm(_mm(Ak, WinvG), AkT))
        Ak = _mm(Ak, WinvA)
        change = _frobenius(H_next - H) / max(_frobenius(H_next), 1e-300)
        H = H_next
        if change < SDA_TOLERANCE:
            converged = True
            break
    if not (converged and np.isfinite(H).all()):
        return P, K, False
    P = H
    At = np.ascontiguousarray(A.T)
    Bt = np.ascontiguousarray(B.T)
    PB = _mm(P, B)
    AtPB = _mm(At, PB)
    K, ok = _gesv(R + _mm(Bt, PB), np.ascontiguousarray(AtPB.T))
    if not ok:
        return P, K, False
    AtPA = _mm(_mm(At, P), A)
    residual = Q + AtPA - _mm(AtPB, K) - P
    scale = _frobenius(Q) + _frobenius(AtPA) + _frobenius(P)
    if not _frobenius(residual) / max(scale, 1e-300) < RESIDUAL_TOLERANCE:
        return P, K, False
    return P, K, _stable(A - _mm(B, K))


@njit(cache=True)
def solve(A, B, Q, R):
    """Certified DARE solutions P (N, n, n), gains K = (R + BᵀPB)⁻¹BᵀPA (N, m, n) and a per-element
    certification mask (N,) for a flat batch; uncertified elements' P and K are meaningless."""
    N, n, m = B.shape
    P = np.empty((N, n, n))
    K = np.empty((N, m, n))
    ok = np.empty(N, dtype=np.bool_)
    for i in range(N):
        # a batch usually shares its costs: check each distinct (Q, R) once
        same = i > 0 and ok[i - 1] and (Q[i] == Q[i - 1]).all() and (R[i] == R[i - 1]).all()
        P[i], K[i], ok[i] = _solve_one(A[i], B[i], Q[i], R[i], same)
    return P, K, ok


@njit(cache=True)
def _stein(A, G):
    """S = A S Aᵀ + G by Smith doubling (as :func:`pkpaper.dlqr.solve_stein`)."""
    S = G.copy()
    power = A.copy()
    for _ in range(STEIN_MAX_ITERATIONS):
        increment = _mm(_mm(power, S), np.ascontiguousarray(power.T))
        S = S + increment
        power = _mm(power, power)
        if _frobenius(increment) <= 1e-16 * _frobenius(S):
            break
    return S


@njit(cache=True)
def _backward_one(a, b, r, p, k, grad_k, grad_p):
    """∂L/∂(A, B, Q, R) of one element (the docstring of :func:`backward`)."""
    at, bt, kt = np.ascontiguousarray(a.T), np.ascontiguousarray(b.T), np.ascontiguousarray(k.T)
    pb = _mm(p, b)
    Y, _ = _gesv(r + _mm(bt, pb), np.ascontiguousarray(grad_k))
    Z = _mm(Y, kt)
    g_p = grad_p + _mm(_mm(b, Y), at) - _mm(_mm(b, Z), bt)
    a_cl = a - _mm(b, k)
    S = _stein(a_cl, _symmetric(g_p))
    pacls = _mm(_mm(p, a_cl), S)
    gA = _mm(pb, Y) + 2.0 * pacls
    gB = _mm(_mm(p, a), np.ascontiguousarray(Y.T)) - _mm(pb, Z + Z.T) - 2.0 * _mm(pacls, kt)
    return gA, gB, S, -Z + _mm(_mm(k, S), kt)


@njit(cache=True)
def backward(A, B, R, P, K, grad_K, grad_P):
    """∂L/∂(A, B, Q, R) from ∂L/∂K and ∂L/∂P for a flat batch.

    K = M⁻¹N with M = R + BᵀPB, N = BᵀPA: with Y = M⁻¹ ∂L/∂K and Z = YKᵀ, K's direct terms are
    ∂A = PBY, ∂B = PAYᵀ − PB(Z + Zᵀ), ∂R = −Z and ∂P = BYAᵀ − BZBᵀ; the total ∂L/∂P then goes through
    the DARE's adjoint (the Stein equation of :mod:`pkpaper.dlqr`'s docstring).
    """
    N, n, m = B.shape
    gA = np.empty((N, n, n))
    gB = np.empty((N, n, m))
    gQ = np.empty((N, n, n))
    gR = np.empty((N, m, m))
    for i in range(N):
        gA[i], gB[i], gQ[i], gR[i] = _backward_one(A[i], B[i], R[i], P[i], K[i], grad_K[i], grad_P[i])
    return gA, gB, gQ, gR


@njit(cache=True)
def solve_complex_step(A_steps, B_steps, step, discrete, tau, Q, R):
    """The certified solves of a batch of G DAREs whose (A, B) and their derivatives come from complex-step
    evaluations: ``A_steps[0]`` (G, n, n) is A at the point, ``A_steps[1 + k]`` A with an imaginary `step` added
    to the k-th parameter (likewise B, (1 + p, G, n, m)). Unless `discrete`, the systems are Euler-discretised
    with step `tau`, (I + τA, τB). Q (G, n, n), R (G, m, m). Returns the systems' real A (G, n, n) and B
    (G, n, m), their derivatives (p, G, n, n) and (p, G, n, m), P, K (G, m, n) and whether every solution was
    certified (as :func:`solve`)."""
    p = A_steps.shape[0] - 1
    G, n, m = B_steps.shape[1:]
    scale = 1.0 if discrete else tau
    A = np.ascontiguousarray(A_steps[0].real) * scale
    B = np.ascontiguousarray(B_steps[0].real) * scale
    if not discrete:
        for g in range(G):
            A[g] += np.eye(n)
    dA = np.empty((p, G, n, n))
    dB = np.empty((p, G, n, m))
    for k in range(p):
        dA[k] = A_steps[1 + k].imag * (scale / step)
        dB[k] = B_steps[1 + k].imag * (scale / step)
    P = np.empty((G, n, n))
    K = np.empty((G, m, n))
    certified = True
    for g in range(G):
        same = g > 0 and (Q[g] == Q[g - 1]).all() and (R[g] == R[g - 1]).all()
        P[g], K[g], ok = _solve_one(A[g], B[g], Q[g], R[g], same)
        certified = certified and ok
        if not certified:
            break
    return A, B, dA, dB, P, K, certified


@njit(cache=True)
def backward_complex_step(A, B, R, P, K, grad_K, dA, dB):
    """∂L/∂ψ from ∂L/∂K (G, m, n) for the solutions of :func:`solve_complex_step`: the adjoint of
    :func:`backward` contracted with the derivatives dA, dB, Σ_gij dA[k, g]_ij ∂L/∂A[g]_ij + the same for B, per k."""
    p, G = dA.shape[:2]
    grad = np.zeros(p)
    for g in range(G):
        gA, gB, _, _ = _backward_one(A[g], B[g], R[g], P[g], K[g], grad_K[g], np.zeros_like(P[g]))
        for k in range(p):
            grad[k] += (dA[k, g] * gA).sum() + (dB[k, g] * gB).sum()
    return grad
