"""Forward+backward time of three differentiable LQR implementations, in one run.

* ``pkpaper``: batched structured doubling + O(n³) adjoint backward (``pkpaper.dlqr`` defaults).
* ``scipy+kronecker``: the paper's recipe, ``scipy.linalg.solve_discrete_are`` looped over the
  batch and the Kronecker-form Jacobians of Proposition 1 in the backward pass.
* ``unrolled``: autograd through 200 unrolled Riccati iterations P ← Q + AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA.

Each measurement is the median over repeats of the time for K = lqr_gain(A, B, Q, R) and of the
time for backward of a fixed linear loss on K. Usage::

    python benchmarks/dlqr_bench.py [--repeats N]

prints a table and writes benchmarks/results/dlqr.csv.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pkpaper.dlqr import lqr_gain

CASES = [(6, 1, 1), (6, 1, 256), (5, 2, 256), (12, 1, 1), (24, 1, 1)]
RESULTS = Path(__file__).resolve().parent / "results" / "dlqr.csv"
UNROLLED_ITERATIONS = 200


def unrolled_gain(A, B, Q, R):
    P = Q
    for _ in range(UNROLLED_ITERATIONS):
        AtPB = A.mT @ P @ B
        P = Q + A.mT @ P @ A - AtPB @ torch.linalg.solve(R + B.mT @ P @ B, AtPB.mT)
    return torch.linalg.solve(R + B.mT @ P @ B, B.mT @ P @ A)


METHODS = {
    "pkpaper": lambda A, B, Q, R: lqr_gain(A, B, Q, R)[0],
    "scipy+kronecker": lambda A, B, Q, R: lqr_gain(A, B, Q, R, solver="scipy", backward="kronecker")[0],
    "unrolled": unrolled_gain,
}


def systems(n: int, m: int, batch: int, seed: int = 0):
    """Random open-loop-unstable, controllable systems (spectral radius 1.2), identity costs."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((batch, n, n))
    A *= 1.2 / np.abs(np.linalg.eigvals(A)).max(-1)[:, None, None]
    B = rng.standard_normal((batch, n, m))
    as_tensor = lambda M: torch.from_numpy(M)  # noqa: E731
    return as_tensor(A), as_tensor(B), torch.eye(n, dtype=torch.float64), torch.eye(m, dtype=torch.float64)


def measure(method, A, B, Q, R, repeats: int) -> tuple[float, float]:
    forward, backward = [], []
    weight = torch.linspace(-1.0, 1.0, B.shape[-1] * A.shape[-1], dtype=torch.float64).reshape(B.shape[-1], A.shape[-1])
    for k in range(repeats + 1):
        # a slightly different A each repeat, as in training, where ψ changes with every actor step
        A_, B_ = (A * (1 + 1e-12 * k)).requires_grad_(), B.clone().requires_grad_()
        start = time.perf_counter()
        K = method(A_, B_, Q, R)
        middle = time.perf_counter()
        (K * weight).sum().backward()
        end = time.perf_counter()
        forward.append(middle - start)
        backward.append(end - middle)
    # the first call warms caches and is dropped
    return float(np.median(forward[1:])), float(np.median(backward[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed repeats per case (median reported)")
    args = parser.parse_args()
    torch.manual_seed(0)
    rows = []
    for n, m, batch in CASES:
        A, B, Q, R = systems(n, m, batch)
        for name, method in METHODS.items():
            forward, backward = measure(method, A, B, Q, R, args.repeats)
            rows.append(dict(method=name, n=n, m=m, batch=batch, forward_ms=1e3 * forward,
                             backward_ms=1e3 * backward, total_ms=1e3 * (forward + backward)))
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4f")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {platform.processor() or platform.machine()}")
    print(table.to_string(index=False, float_format=lambda x: f"{x:9.3f}"))
    indexed = table.set_index(["method", "n", "m", "batch"])
    total = indexed["total_ms"]
    back = indexed["backward_ms"]
    print(f"\n(6,1,256) total: paper's recipe / pkpaper = {total['scipy+kronecker', 6, 1, 256] / total['pkpaper', 6, 1, 256]:.1f}x (target >= 5x)")
    print(f"(24,1,1) backward: paper's recipe / pkpaper = {back['scipy+kronecker', 24, 1, 1] / back['pkpaper', 24, 1, 1]:.1f}x (target >= 30x)")
    print(f"wrote {RESULTS.relative_to(Path.cwd()) if RESULTS.is_relative_to(Path.cwd()) else RESULTS}")


if __name__ == "__main__":
    main()
