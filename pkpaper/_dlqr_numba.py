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
def _symmetric(M):
    return 0.5 * (M + M.T)


@njit(cache=True)
def _frobenius(M):
    return np.sqrt((M * M).sum())


@njit(cache=True)
def _valid_costs(Q, R) -> bool:
    """The NumPy core's input checks on Q and R: finite, R positive definite, Q positive semidefinite."""
    if not (np.isfinite(Q).all() and np.isfinite(R).all()):
        return False
    if np.linalg.eigvalsh(R)[0] <= 1e-14 * max(_frobenius(R), 1e-300):
        return False
    return np.linalg.eigvalsh(Q)[0] >= -1e-10 * max(_frobenius(Q), 1.0)


@njit(cache=True)
def _solve_one(A, B, Q, R):
    """(P, K, certified) for one element."""
    n, m = B.shape
    P = np.zeros((n, n))
    K = np.zeros((m, n))
    if not (np.isfinite(A).all() and np.isfinite(B).all() and _valid_costs(Q, R)):
        return P, K, False
    eye = np.eye(n)
    G = _symmetric(B @ np.linalg.solve(R, np.ascontiguousarray(B.T)))
    H = Q.copy()
    Ak = A.copy()
    converged = False
    AG = np.empty((n, 2 * n))
    for _ in range(SDA_MAX_ITERATIONS):
        W = eye + G @ H
        AG[:, :n] = Ak
        AG[:, n:] = G
        WinvAG = np.linalg.solve(W, AG)
        WinvA = np.ascontiguousarray(WinvAG[:, :n])
        WinvG = np.ascontiguousarray(WinvAG[:, n:])
        H_next = _symmetric(H + Ak.T @ H @ WinvA)
        G = _symmetric(G + Ak @ WinvG @ Ak.T)
        Ak = Ak @ WinvA
        change = _frobenius(H_next - H) / max(_frobenius(H_next), 1e-300)
        H = H_next
        if change < SDA_TOLERANCE:
            converged = True
            break
    if not (converged and np.isfinite(H).all()):
        return P, K, False
    P = H
    AtPB = A.T @ P @ B
    K = np.linalg.solve(R + B.T @ P @ B, np.ascontiguousarray(AtPB.T))
    residual = Q + A.T @ P @ A - AtPB @ K - P
    scale = _frobenius(Q) + _frobenius(A.T @ P @ A) + _frobenius(P)
    if not _frobenius(residual) / max(scale, 1e-300) < RESIDUAL_TOLERANCE:
        return P, K, False
    radius = np.abs(np.linalg.eigvals((A - B @ K).astype(np.complex128))).max()
    return P, K, radius < 1.0 - STABILITY_MARGIN


@njit(cache=True)
def solve(A, B, Q, R):
    """Certified DARE solutions P (N, n, n), gains K = (R + BᵀPB)⁻¹BᵀPA (N, m, n) and a per-element
    certification mask (N,) for a flat batch; uncertified elements' P and K are meaningless."""
    N, n, m = B.shape
    P = np.empty((N, n, n))
    K = np.empty((N, m, n))
    ok = np.empty(N, dtype=np.bool_)
    for i in range(N):
        P[i], K[i], ok[i] = _solve_one(A[i], B[i], Q[i], R[i])
    return P, K, ok


@njit(cache=True)
def _stein(A, G):
    """S = A S Aᵀ + G by Smith doubling (as :func:`pkpaper.dlqr.solve_stein`)."""
    S = G.copy()
    power = A.copy()
    for _ in range(STEIN_MAX_ITERATIONS):
        increment = power @ S @ power.T
        S = S + increment
        power = power @ power
        if _frobenius(increment) <= 1e-16 * _frobenius(S):
            break
    return S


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
        a, b, r, p, k = A[i], B[i], R[i], P[i], K[i]
        Y = np.linalg.solve(r + b.T @ p @ b, grad_K[i])
        Z = Y @ k.T
        pb = p @ b
        g_p = grad_P[i] + b @ Y @ a.T - b @ Z @ b.T
        a_cl = a - b @ k
        S = _stein(a_cl, _symmetric(g_p))
        pacls = p @ a_cl @ S
        gA[i] = pb @ Y + 2.0 * pacls
        gB[i] = p @ a @ Y.T - pb @ (Z + Z.T) - 2.0 * pacls @ k.T
        gQ[i] = S
        gR[i] = -Z + k @ S @ k.T
    return gA, gB, gQ, gR
