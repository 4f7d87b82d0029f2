"""The partial-knowledge model f_app(x, u; ψ) of the paper (§IV-A, eq. 8–9).

A :class:`PartialModel` keeps its *known* structure and parameters fixed (registered as buffers)
and exposes its *unknown* physical parameters ψ as one trainable vector ``log_psi`` (one
``nn.Parameter``, so an optimiser steps it as one tensor). Positive physical quantities (masses,
lengths, gains) are trained through their logarithm, so ψ stays positive whatever step an
optimiser takes. The model knows nothing of LQR or RL: it provides the dynamics,
their in-graph linearisation (eq. 12) and the Euler discretisation (eq. 13).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import SimpleNamespace

import numpy as np
import torch
from torch import nn

TORCH = SimpleNamespace(stack=torch.stack, concatenate=torch.cat, solve=torch.linalg.solve, cos=torch.cos,
                        sin=torch.sin, zeros_like=torch.zeros_like, ones_like=torch.ones_like,
                        eye=lambda n: torch.eye(n, dtype=torch.float64))
"""The array functions of :meth:`PartialModel.jacobians_at` on torch tensors (positional axis arguments)."""


def _stack(arrays, axis: int = 0) -> np.ndarray:
    """``np.stack`` of equal-shaped arrays as one ``np.asarray`` and a transposed view, the same values:
    np.stack's checks per array cost more than a closed form's arithmetic on arrays of a few elements.
    Arrays of unequal shapes raise ``ValueError``, as with np.stack."""
    stacked = np.asarray(arrays)
    order = list(range(1, stacked.ndim))
    order.insert(axis % stacked.ndim, 0)
    return stacked.transpose(order)


NUMPY = SimpleNamespace(stack=_stack, concatenate=np.concatenate, solve=np.linalg.solve, cos=np.cos, sin=np.sin,
                        zeros_like=np.zeros_like, ones_like=np.ones_like, eye=np.eye)
"""The same functions on NumPy arrays."""

COMPLEX_STEP = 1e-30
"""The imaginary step h of :meth:`PartialModel.psi_jacobians`."""


class PartialModel(nn.Module):
    """Base class of partial models f_app(x, u; ψ).

    Subclasses call ``super().__init__(known=..., unknown=...)`` with two mappings from parameter
    name to physical value, define :attr:`state_dim`, :attr:`input_dim` and implement
    :meth:`dynamics`. Inside :meth:`dynamics`, :meth:`parameter` returns any parameter, known or
    unknown, as a physical value.

    Args:
        known: parameters fixed a priori; stored as float64 buffers and never trained.
        unknown: initial values of the unknown, positive parameters ψ; trained through their log,
            the vector ``log_psi`` in the order of :attr:`unknown_names`.
        discrete: whether :meth:`dynamics` returns the next state x⁺ (a discrete-time model,
            paper eq. 14) rather than the time derivative ẋ.
    """

    state_dim: int
    input_dim: int

    def __init__(self, known: Mapping[str, float], unknown: Mapping[str, float], discrete: bool = False):
        super().__init__()
        overlap = set(known) & set(unknown)
        if overlap:
            raise ValueError(f"parameters {sorted(overlap)} are declared both known and unknown")
        for name, value in unknown.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"unknown parameter {name!r} must be a positive finite number, got {value!r}")
        self.discrete = discrete
        self.known_names = tuple(known)
        self.unknown_names = tuple(unknown)
        for name, value in known.items():
            self.register_buffer(name, torch.tensor(float(value), dtype=torch.float64))
        self._index = {name: i for i, name in enumerate(self.unknown_names)}
        self.log_psi = nn.Parameter(torch.tensor([math.log(value) for value in unknown.values()], dtype=torch.float64))

    def parameter(self, name: str) -> torch.Tensor:
        """The physical value of a known or unknown parameter (a 0-d tensor, in the graph)."""
        if name in self._index:
            return self.log_psi[self._index[name]].exp()
        if name in self.known_names:
            return getattr(self, name)
        raise KeyError(f"{type(self).__name__} has no parameter {name!r}")

    def psi(self) -> dict[str, float]:
        """Current physical values of the unknown parameters ψ, for logging."""
        return dict(zip(self.unknown_names, self.log_psi.detach().exp().tolist()))

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # state dicts saved before ψ was one vector hold one ``log_psi.<name>`` entry per unknown
        # parameter: stack them in unknown_names order
        named = {key.removeprefix(prefix + "log_psi."): key for key in list(state_dict)
                 if key.startswith(prefix + "log_psi.")}
        if named and prefix + "log_psi" not in state_dict:
            if set(named) != set(self.unknown_names):
                raise RuntimeError(f"the state dict's unknown parameters {sorted(named)} are not the "
                                   f"{type(self).__name__}'s {list(self.unknown_names)}")
            state_dict[prefix + "log_psi"] = torch.stack([state_dict.pop(named[name]).reshape(())
                                                          for name in self.unknown_names])
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def dynamics(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """ẋ = f_app(x, u; ψ) (continuous) or x⁺ (discrete), batched over leading dimensions."""
        raise NotImplementedError

    def forward(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """:meth:`dynamics`, so that ``torch.func.functional_call`` can evaluate the model at another ψ."""
        return self.dynamics(x, u)

    def linearize(self, x_d: torch.Tensor, u_d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A = ∂f/∂x at (x_d, u_d) and B = ∂f/∂u (paper eq. 12), differentiable functions of ψ.

        Leading dimensions of x_d and u_d (a reference trajectory) give a batch of (A, B).
        Returns float64 tensors of shapes (..., n, n) and (..., n, m). Uses the model's
        :meth:`closed_form_jacobians` where it provides them, else :meth:`autodiff_jacobians`.
        """
        x_d = torch.as_tensor(x_d, dtype=torch.float64)
        u_d = torch.as_tensor(u_d, dtype=torch.float64)
        closed = self.closed_form_jacobians(x_d, u_d)
        return closed if closed is not None else self.autodiff_jacobians(x_d, u_d)

    def jacobians_at(self, value, x_d, u_d, ops) -> tuple | None:
        """(A, B) of paper eq. 12 in closed form at (x_d, u_d), or ``None`` where the model has none (the
        default). Optional, for speed; an override must agree with :meth:`autodiff_jacobians`, the oracle it
        is tested against, wherever it returns a value.

        It is written once for two array libraries: `value(name)` is a parameter (known or unknown) as an
        array that broadcasts against the leading dimensions of `x_d` and `u_d`, and `ops` (:data:`TORCH`
        or :data:`NUMPY`) holds the array functions to use. With torch (:meth:`closed_form_jacobians`)
        the values are ψ in the graph; with NumPy (:meth:`psi_jacobians`) they are complex, so the
        override must be complex-analytic in ψ (arithmetic, powers, ``ops`` functions; no ``abs``,
        comparisons or clamps of values that depend on ψ). Returns arrays of shapes (..., n, n) and
        (..., n, m), the leading dimensions those of the broadcast values and set points.
        """
        return None

    jacobians_kernel = None
    """Optional, for speed: :meth:`jacobians_at` at the set points where it returns a value, once more as a
    plain function ``(psi, x_d, u_d, constants) → (A, B)`` in the part of NumPy that numba compiles (loops, indexing,
    scalar arithmetic, ``np.zeros``, ``np.array``, ``np.linalg.solve``), so that
    :class:`~pkpaper.pk.PKController` runs it compiled, with the DARE, in two calls. `psi` holds rows of
    ψ values (D, p) in :attr:`unknown_names` order, real or complex (the complex step), x_d (G, n) and u_d (G, m)
    are G set points at which :meth:`jacobians_at` returns a value, `constants` is
    :meth:`jacobians_kernel_constants`; A is (D, G, n, n) and B (D, G, n, m), of `psi`'s dtype. A model
    that sets it is tested against :meth:`autodiff_jacobians`."""

    def jacobians_kernel_constants(self) -> np.ndarray:
        """The float64 array of known quantities that :attr:`jacobians_kernel` reads."""
        raise NotImplementedError(f"{type(self).__name__} has no jacobians_kernel")

    def closed_form_jacobians(self, x_d: torch.Tensor, u_d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """(A, B) by :meth:`jacobians_at` as torch tensors, differentiable in ψ; ``None`` without a closed form.

        Optional, for speed: the autodiff path differentiates twice (∂f/∂x, then ψ's gradient
        through it), which costs milliseconds per actor update, while a closed form is a handful
        of scalar operations."""
        return self.jacobians_at(self.parameter, x_d, u_d, TORCH)

    @torch.no_grad()
    def psi_jacobians(self, x_d: torch.Tensor, u_d: torch.Tensor) -> tuple[np.ndarray, ...] | None:
        """(A, B, ∂A/∂log ψ, ∂B/∂log ψ) by :meth:`jacobians_at` in NumPy, or ``None`` without a closed form:
        A and B of shapes (..., n, n) and (..., n, m), their derivatives with a leading dimension p over
        the unknown parameters in :attr:`unknown_names` order, all float64.

        The derivatives come by the complex step (Squire & Trapp 1998): f(log ψ + i h e_k) has imaginary
        part h ∂f/∂log ψ_k + O(h³) and real part f(log ψ) + O(h²), with no difference of nearby values
        to lose digits, so h = 10⁻³⁰ gives both exact to rounding. One vectorised evaluation with the p
        directions along a leading dimension gives them all: a few dozen NumPy calls, where the same
        closed form costs a graph of as many torch operations forward and backward."""
        x, u = (torch.as_tensor(v, dtype=torch.float64).numpy() for v in (x_d, u_d))
        p = len(self.unknown_names)
        steps = self.log_psi.detach().numpy()[None, :] + 1j * COMPLEX_STEP * np.eye(p)
        directions = steps.reshape(p, p, *([1] * (x.ndim - 1)))

        def value(name: str):
            if name in self._index:
                return np.exp(directions[:, self._index[name]])
            return float(self.parameter(name))
        closed = self.jacobians_at(value, x, u, NUMPY)
        if closed is None:
            return None
        A, B = (M if M.shape[:-2] == (p, *x.shape[:-1]) else np.broadcast_to(M, (p, *x.shape[:-1], *M.shape[-2:]))
                for M in closed)
        return A[0].real.copy(), B[0].real.copy(), A.imag / COMPLEX_STEP, B.imag / COMPLEX_STEP

    def autodiff_jacobians(self, x_d: torch.Tensor, u_d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(A, B) by reverse-mode autodiff of :meth:`dynamics` (``torch.func.jacrev``, vmapped over
        leading dimensions); works for any model."""
        jacobian = torch.func.jacrev(self.dynamics, argnums=(0, 1))
        for _ in range(x_d.dim() - 1):
            jacobian = torch.func.vmap(jacobian)
        return jacobian(x_d, u_d)

    @staticmethod
    def discretize(A: torch.Tensor, B: torch.Tensor, tau: float) -> tuple[torch.Tensor, torch.Tensor]:
        """Explicit Euler discretisation A_dis = I + τA, B_dis = τB (paper eq. 13)."""
        return torch.eye(A.shape[-1], dtype=A.dtype) + tau * A, tau * B

    def extra_repr(self) -> str:
        psi = ", ".join(f"{k}={v:.4g}" for k, v in self.psi().items())
        return f"discrete={self.discrete}, psi=({psi})"
