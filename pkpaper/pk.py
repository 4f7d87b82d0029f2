"""The partial-knowledge (PK) control module inside an RL policy (paper §IV-B, Fig. 2).

:class:`PKController` turns a :class:`~pkpaper.models.PartialModel` into the baseline action
û(ψ) = −K(ψ)(x − x_d) + u_d (eq. 16): linearise f_app(ψ) at the set point in the graph (eq. 12),
Euler-discretise (eq. 13; skipped for a discrete model, eq. 14), solve the DARE and form K (eq. 17)
with :mod:`pkpaper.dlqr`. Gradients reach the unknown parameters ψ through K; the known ones are
buffers and receive none.

The actor heads add the residual network δu(x), whose last layer starts at zero, so u = û + δu
(eq. 18) and the untrained policy is the LQR controller of the initial model:

* :class:`PKDeterministicActor` for TD3, :class:`PKSquashedGaussianActor` for SAC,
  :class:`PKGaussianActor` for policy gradient and PPO (see :mod:`pkpaper.networks`).

Each carries a :class:`~pkpaper.recipe.Recipe`, the training recipe that keeps the prior, which
its agent applies through the actor's hooks (:class:`~pkpaper.networks.ActorHooks`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from pkpaper.dlqr import kernel, lqr_arrays, lqr_arrays_adjoint, lqr_gain
from pkpaper.models.base import COMPLEX_STEP, PartialModel
from pkpaper.networks import DeterministicActor, GaussianActor, SquashedGaussianActor
from pkpaper.recipe import Recipe, RecipeHooks


def identity(obs: torch.Tensor) -> torch.Tensor:
    """The default observation → state map: the observation is the state."""
    return obs


GAIN_PATHS = {"compiled": "the model's closed form and the DARE compiled by numba, two calls",
              "complex-step": "the model's closed form in NumPy by the complex step, the DARE compiled",
              "autograd": "the linearisation in torch's graph, then the DARE layer"}
"""Each :attr:`PKController.gain_path` in plain words, for the command line."""


class PKController(nn.Module):
    """û(ψ) = −K(ψ)(x − x_d) + u_d in the environment's action units (paper eq. 16–17).

    Args:
        model: the partial model f_app(x, u; ψ); its unknown parameters are trained through K.
        Q: state weight (n, n) of the LQR cost (paper eq. 2).
        R: input weight (m, m), in the model's input units.
        x_d: set point state (n,).
        u_d: set point input (m,), in the model's input units.
        tau: Euler step of the discretisation; ignored (may be None) for a discrete model.
        obs_to_state: maps a batch of observations to model states; identity by default.
        action_scale: model input units per unit of environment action (e.g. 10 N for CartPole),
            so that the returned action is û / action_scale.

    K depends on ψ alone, never on the batch, and is kept until a parameter of the model changes
    (see :meth:`gain`).
    """

    def __init__(self, model: PartialModel, Q, R, x_d, u_d, tau: float | None,
                 obs_to_state: Callable[[torch.Tensor], torch.Tensor] = identity, action_scale: float = 1.0):
        super().__init__()
        if not model.discrete and tau is None:
            raise ValueError("a continuous-time model needs the discretisation step tau")
        self.model = model
        as64 = lambda v: torch.as_tensor(v, dtype=torch.float64)  # noqa: E731
        self.register_buffer("Q", as64(Q))
        self.register_buffer("R", as64(R))
        self.register_buffer("x_d", as64(x_d))
        self.register_buffer("u_d", as64(u_d))
        n, m = model.state_dim, model.input_dim
        for name, shape in (("Q", (n, n)), ("R", (m, m))):
            if tuple(getattr(self, name).shape) != shape:
                raise ValueError(f"{name} must have shape {shape} for {type(model).__name__}, got {tuple(getattr(self, name).shape)}")
        for name, size in (("x_d", n), ("u_d", m)):
            if getattr(self, name).shape[-1:] != (size,):
                raise ValueError(f"{name} must end in dimension {size} for {type(model).__name__}, "
                                 f"got shape {tuple(getattr(self, name).shape)}")
        self.tau = tau
        self.obs_to_state = obs_to_state
        self.action_scale = float(action_scale)
        self._cache: tuple[tuple, torch.Tensor] | None = None
        self._graph: tuple[tuple, torch.Tensor] | None = None
        self._costs: tuple[tuple, tuple[np.ndarray, np.ndarray]] | None = None
        self._kernel_inputs: tuple | None = None
        self._gain_path: str | None = None
        self._affine: tuple | None = None
        self._tau = float(tau or 0.0)  # the compiled solve's argument (unused for a discrete model)

    def linear_model(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(A_dis(ψ), B_dis(ψ)) at the set point (paper eq. 12–14); batched over leading dimensions of x_d."""
        A, B = self.model.linearize(self.x_d, self.u_d)
        return (A, B) if self.model.discrete else self.model.discretize(A, B, self.tau)

    def gain(self) -> torch.Tensor:
        """K(ψ), shape (..., m, n), float64, differentiable in ψ.

        K is computed once per ψ (the key: every parameter's values; a tensor's version counter would miss the
        steps of fused Adam, which does not advance it). Without autograd (acting, evaluation, the critic's target
        actions) the kept K is returned. An off-policy update asks for K twice at one ψ, first without
        autograd (SAC's target actions), then with it (the actor loss): so a K computed without
        autograd still records its graph to ψ, and the next call with autograd at the same ψ takes
        that graph instead of linearising and solving again. A graph serves one backward pass, so it
        is handed out once; a later call with autograd computes K afresh. The values are the same
        either way: the same operations run in the same order.
        """
        key = tuple(p.detach().numpy().tobytes() for p in self.model.parameters())
        if torch.is_grad_enabled():
            graph, self._graph = self._graph, None
            if graph is not None and graph[0] == key:
                return graph[1]
            K = self._solve()
            self._cache = (key, K.detach())
            return K
        if self._cache is None or self._cache[0] != key:
            with torch.enable_grad():
                K = self._solve()
            self._cache = (key, K.detach())
            self._graph = (key, K) if K.requires_grad else None
        return self._cache[1]

    @property
    def gain_path(self) -> str:
        """How :meth:`gain` computes K(ψ) and its gradient, fixed at the first call:

        * ``"compiled"``: where the model has a closed form at the set point and a compiled twin of it
          (:attr:`~pkpaper.models.PartialModel.jacobians_kernel`), ψ is its only parameter and numba is
          installed, one graph node whose forward is two compiled calls (the closed form at ψ and at the
          complex steps, then the Euler step and the certified DARE solve) and whose backward is one (the
          DARE's adjoint contracted with ∂(A, B)/∂ log ψ); where ψ does not require a gradient (a target
          network's copy), the same two calls at ψ alone, and no node;
        * ``"complex-step"``: the same node with the closed form in NumPy
          (:meth:`~pkpaper.models.PartialModel.psi_jacobians`), where the model has no compiled twin;
        * ``"autograd"``: else, the linearisation in the graph (:meth:`linear_model`) and
          :func:`~pkpaper.dlqr.lqr_gain`.

        All three give K and its gradient to rounding (tested); a ψ whose DARE the compiled solve does
        not certify goes to the NumPy core, with its fallback and its errors."""
        if self._gain_path is None:
            closed = (kernel() == "numba" and list(self.model.parameters()) == [self.model.log_psi]
                      and self.model.psi_jacobians(self.x_d, self.u_d) is not None)
            compiled = closed and self.model.jacobians_kernel is not None
            self._gain_path = "compiled" if compiled else "complex-step" if closed else "autograd"
        return self._gain_path

    def flat_costs(self, batch: tuple) -> tuple[np.ndarray, np.ndarray]:
        """The symmetric parts of Q and R (only they enter the DARE) as the kernel's flat read-only arrays
        (N, n, n) and (N, m, m) for a batch of set points; kept until the batch shape or Q or R changes."""
        key = (batch, *((M.data_ptr(), M._version) for M in (self.Q, self.R)))
        if self._costs is None or self._costs[0] != key:
            costs = tuple(_flat(0.5 * (M + M.T), batch) for M in (self.Q.numpy(), self.R.numpy()))
            for cost in costs:
                cost.flags.writeable = False
            self._costs = (key, costs)
        return self._costs[1]

    def compiled_lqr(self, derivatives: bool = True) -> tuple[np.ndarray, ...] | None:
        """(A, B, R, P, K, ∂A/∂log ψ, ∂B/∂log ψ) at the current ψ on the ``"compiled"`` gain path, flat over the set
        points (A (G, n, n), K (G, m, n), ∂A/∂log ψ (p, G, n, n), …), the systems Euler-discretised unless the model
        is discrete, R the cost the DARE saw; ``None`` where the compiled solve does not certify every DARE. Without
        `derivatives` the model's kernel runs at ψ alone and the derivatives have no rows (p = 0)."""
        key = tuple((b.data_ptr(), b._version) for b in self.buffers())  # the set points, Q, R, the known parameters
        if self._kernel_inputs is None or self._kernel_inputs[0] != key:
            from pkpaper import _dlqr_numba

            p, batch = len(self.model.unknown_names), tuple(self.x_d.shape[:-1])
            steps = np.concatenate([np.zeros((1, p)), COMPLEX_STEP * np.eye(p)]) * 1j  # ψ, then each complex step
            x_d = np.ascontiguousarray(self.x_d.numpy().reshape(-1, self.model.state_dim))
            u_d = np.ascontiguousarray(np.broadcast_to(self.u_d.numpy(), (*batch, self.model.input_dim))
                                       .reshape(-1, self.model.input_dim))
            self._kernel_inputs = (key, _compiled(self.model.jacobians_kernel), _dlqr_numba, steps,
                                   x_d, u_d, self.model.jacobians_kernel_constants(), *self.flat_costs(batch))
        _, jacobians, compiled, steps, x_d, u_d, constants, q, r = self._kernel_inputs
        psi = np.exp(self.model.log_psi.detach().numpy() + (steps if derivatives else steps[:1]))
        A, B = jacobians(psi, x_d, u_d, constants)
        A, B, dA, dB, P, K, certified = compiled.solve_complex_step(A, B, COMPLEX_STEP, self.model.discrete, self._tau,
                                                                    q, r)
        return (A, B, r, P, K, dA, dB) if certified else None

    def _solve(self) -> torch.Tensor:
        if self.gain_path == "compiled" and not self.model.log_psi.requires_grad:
            # a copy whose ψ trains no gradient (TD3's target actor): no complex steps, no graph node
            solved = self.compiled_lqr(derivatives=False)
            if solved is not None:
                return self._gain_tensor(solved[4])
        if self.gain_path in ("compiled", "complex-step"):
            return _GainFromPsi.apply(self.model.log_psi, self)
        A, B = self.linear_model()
        K, _ = lqr_gain(A, B, self.Q, self.R)
        return K

    def _gain_tensor(self, K: np.ndarray) -> torch.Tensor:
        """The kernel's flat K (G, m, n) as the tensor of shape (..., m, n) over the set points' batch."""
        return torch.from_numpy(K.reshape(*self.x_d.shape[:-1], *K.shape[-2:]))

    def prediction_residuals(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor,
                             log_psi: torch.Tensor | None = None) -> torch.Tensor:
        """The model's one-step prediction errors on observed transitions, (Δ̂ − Δ)/spread(Δ), with
        Δ = x′ − x the observed change of state, Δ̂ = τ f_app(x, u; ψ) (the Euler step of paper
        eq. 13) or f_app(x, u; ψ) − x for a discrete model, u = action · action_scale in the model's
        units, and spread(Δ) each dimension's standard deviation over the batch (dimensions that do
        not change are left out). ψ is the model's own, or exp(`log_psi`) if given (a vector in
        :attr:`~pkpaper.models.PartialModel.unknown_names` order, e.g. for ``torch.func`` Jacobians).
        Δ is a plain difference: a state coordinate that wraps (an angle mapped to (−π, π]) gives a
        2π error at the wrap, harmless only where that coordinate's prediction does not depend on ψ
        (as for Pendulum-v1's θ, whose predicted change is τθ̇).
        Shapes: (B, d), (B, m), (B, d) → float64 (B, d′), d′ ≤ n."""
        state = self.obs_to_state(obs).to(torch.float64)
        change = self.obs_to_state(next_obs).to(torch.float64) - state
        u = action.to(torch.float64) * self.action_scale
        predicted = (self.model(state, u) if log_psi is None
                     else torch.func.functional_call(self.model, {"log_psi": log_psi}, (state, u)))
        predicted = predicted - state if self.model.discrete else self.tau * predicted
        spread = change.std(0)
        moving = spread > 0
        if not bool(moving.any()):
            raise ValueError("the prediction error needs transitions in which the state changes")
        return (predicted - change)[:, moving] / spread[moving]

    def prediction_error(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """The mean square of :meth:`prediction_residuals`: a float64 scalar, differentiable in ψ."""
        return self.prediction_residuals(obs, action, next_obs).pow(2).mean()

    def __getstate__(self) -> dict:
        # a recorded graph cannot be copied or pickled (deepcopy for target networks, Ray, SB3);
        # the copy recomputes K when first asked
        return {**super().__getstate__(), "_cache": None, "_graph": None, "_costs": None, "_kernel_inputs": None,
                "_affine": None}

    def apply(self, obs: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
        """The control law with a given gain K (e.g. a classical LQR's), in environment action units, as the one
        affine map of the state −x Kᵀ/s + (x_d Kᵀ + u_d)/s (s the action scale) in the observation's dtype
        (:meth:`affine_law`)."""
        weight, bias = self.affine_law(K, obs.dtype)
        # the law is formed in the observation's dtype, whatever dtype the map returns
        state = self.obs_to_state(obs).to(obs.dtype)
        return torch.addmm(bias, state, weight) if state.dim() == 2 else state @ weight + bias

    def affine_law(self, K: torch.Tensor, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """(−Kᵀ/s, (x_d Kᵀ + u_d)/s) in `dtype`, shapes (n, m) and (m,), differentiable in K; kept for a K without
        autograd (the kept gain of acting and of the critic's targets), so that applying it is one matrix product."""
        if not K.requires_grad and self._affine is not None and self._affine[0] is K and self._affine[1] == dtype:
            return self._affine[2]
        law = ((K.mT / -self.action_scale).to(dtype), ((self.x_d @ K.mT + self.u_d) / self.action_scale).to(dtype))
        if not K.requires_grad:
            self._affine = (K, dtype, law)
        return law

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.apply(obs, self.gain())


class _GainFromPsi(torch.autograd.Function):
    """K(log ψ) of a :class:`PKController` as one node of the graph (its ``"compiled"`` and ``"complex-step"``
    gain paths): forward, the model's closed-form (A, B) and their derivatives in log ψ, Euler-discretised
    (paper eq. 13) unless the model is discrete, and the certified DARE solve, either compiled
    (:meth:`PKController.compiled_lqr`) or in NumPy (:meth:`~pkpaper.models.PartialModel.psi_jacobians`
    and :func:`~pkpaper.dlqr.lqr_arrays`, batched over a reference's set points); backward, the DARE's
    adjoint contracted with those derivatives (compiled, or :func:`~pkpaper.dlqr.lqr_arrays_adjoint`).
    Returns float64 K of shape (..., m, n)."""

    @staticmethod
    def forward(ctx, log_psi, controller):
        solved = controller.compiled_lqr() if controller.gain_path == "compiled" else None
        ctx.compiled = solved is not None
        if ctx.compiled:
            ctx.arrays = solved
            return controller._gain_tensor(solved[4])
        A, B, dA, dB = controller.model.psi_jacobians(controller.x_d, controller.u_d)
        if not controller.model.discrete:
            tau = controller.tau
            A, B, dA, dB = np.eye(A.shape[-1]) + tau * A, tau * B, tau * dA, tau * dB
        batch = A.shape[:-2]
        a, b = _flat(A, batch), _flat(B, batch)
        q, r = controller.flat_costs(batch)
        P, K = lqr_arrays(a, b, q, r, batch)
        ctx.arrays = (a, b, r, P, K, dA, dB)
        return controller._gain_tensor(K)

    @staticmethod
    def backward(ctx, grad_K):
        a, b, r, P, K, dA, dB = ctx.arrays
        if ctx.compiled:
            from pkpaper import _dlqr_numba

            grad = _dlqr_numba.backward_complex_step(a, b, r, P, K, np.ascontiguousarray(grad_K.numpy().reshape(K.shape)),
                                                     dA, dB)
            return torch.from_numpy(grad), None
        grad_A, grad_B, _, _ = lqr_arrays_adjoint(a, b, r, P, K, np.ascontiguousarray(grad_K.numpy().reshape(K.shape)),
                                                  np.zeros_like(P))
        batch = dA.shape[1:-2]
        grad_A, grad_B = grad_A.reshape(*batch, *grad_A.shape[-2:]), grad_B.reshape(*batch, *grad_B.shape[-2:])
        grad = _contract(dA, grad_A) + _contract(dB, grad_B)
        return torch.from_numpy(grad), None


_COMPILED: dict = {}


def _compiled(function: Callable) -> Callable:
    """`function` compiled by numba in nopython mode, once per process (and cached on disk, beside its source)."""
    if function not in _COMPILED:
        from numba import njit

        _COMPILED[function] = njit(cache=True)(function)
    return _COMPILED[function]


def _flat(M: np.ndarray, batch: tuple) -> np.ndarray:
    """M broadcast to the batch shape and flattened to the kernel's C-contiguous (N, rows, columns)."""
    if M.shape[:-2] != batch:
        M = np.broadcast_to(M, (*batch, *M.shape[-2:]))
    return np.ascontiguousarray(M.reshape(-1, *M.shape[-2:]))


def _contract(derivative: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """Σ over grad's axes of derivative[k, ...] · grad[...], per leading k: ``np.tensordot(derivative, grad,
    grad.ndim)`` as the one ``np.dot`` that it reduces to, without its bookkeeping of axes (the same BLAS call,
    the same values)."""
    return np.dot(derivative.reshape(len(derivative), -1), grad.reshape(-1, 1)).reshape(len(derivative))


class PKTrackingController(PKController):
    """û = −K(ψ; s)(x − x_d(s)) + u_d(s) along a reference (paper §IV-B, the "reference trajectory"
    case of eq. 12): the model is linearised at reference points x_d(s_j) of a grid s_1 … s_G of the
    path parameter, all G DAREs are solved in one batched call, and each state uses the gain of
    the grid point nearest to its own path parameter s = schedule(x), with the exact reference at s.

    Args:
        reference: s ↦ (x_d(s), u_d(s)), batched over s (shapes (..., n) and (..., m)).
        grid: the path parameters s_j at which gains are computed, shape (G,).
        schedule: state ↦ s, batched.
        period: if given, s is periodic with this period (the nearest grid point wraps around).
        error: (state, x_d) ↦ the state error fed to the gain (default x − x_d; e.g. wrap angles).
        The other arguments are those of :class:`PKController`.
    """

    def __init__(self, model: PartialModel, Q, R, reference: Callable, grid, tau: float | None,
                 schedule: Callable[[torch.Tensor], torch.Tensor], period: float | None = None,
                 error: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
                 obs_to_state: Callable[[torch.Tensor], torch.Tensor] = identity, action_scale: float = 1.0):
        grid = torch.as_tensor(grid, dtype=torch.float64)
        if grid.dim() != 1 or len(grid) < 1:
            raise ValueError(f"grid must be a non-empty 1-d sequence of path parameters, got shape {tuple(grid.shape)}")
        x_d, u_d = reference(grid)
        super().__init__(model, Q, R, x_d, u_d, tau, obs_to_state=obs_to_state, action_scale=action_scale)
        self.register_buffer("grid", grid)
        self.reference, self.schedule, self.period = reference, schedule, period
        self.error = error if error is not None else torch.sub

    def nearest(self, s: torch.Tensor) -> torch.Tensor:
        """Index of the grid point nearest to each path parameter in `s`."""
        distance = s[..., None] - self.grid
        if self.period is not None:
            distance = torch.remainder(distance + self.period / 2, self.period) - self.period / 2
        return distance.abs().argmin(-1)

    def apply(self, obs: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
        """The control law with a given gain table K of shape (G, m, n)."""
        state = self.obs_to_state(obs).to(torch.float64)
        s = self.schedule(state)
        x_d, u_d = self.reference(s)
        u = -(K[self.nearest(s)] @ self.error(state, x_d)[..., None])[..., 0] + u_d
        return (u / self.action_scale).to(obs.dtype)


class PKDeterministicActor(RecipeHooks, DeterministicActor):
    """TD3 actor a = a_max · tanh((û + δu)/a_max); δu starts at zero (see :class:`DeterministicActor`).
    `recipe` (default: :class:`~pkpaper.recipe.Recipe`'s defaults) sets how it is trained."""

    def __init__(self, controller: PKController, obs_dim: int, act_dim: int, act_limit: float,
                 recipe: Recipe | None = None, **kwargs):
        super().__init__(obs_dim, act_dim, act_limit, prior=controller, **kwargs)
        self._init_recipe(recipe)


class PKSquashedGaussianActor(RecipeHooks, SquashedGaussianActor):
    """SAC actor with pre-tanh mean û/a_max + δμ(x); log σ from the network; `recipe` as in
    :class:`PKDeterministicActor`."""

    def __init__(self, controller: PKController, obs_dim: int, act_dim: int, act_limit: float,
                 recipe: Recipe | None = None, **kwargs):
        super().__init__(obs_dim, act_dim, act_limit, prior=controller, **kwargs)
        self._init_recipe(recipe)


class PKGaussianActor(RecipeHooks, GaussianActor):
    """VPG/PPO actor with mean û + δμ(x) and a state-independent log σ; `recipe` as in
    :class:`PKDeterministicActor`."""

    _MEAN_IN_ACTION_UNITS = True

    def __init__(self, controller: PKController, obs_dim: int, act_dim: int, recipe: Recipe | None = None, **kwargs):
        super().__init__(obs_dim, act_dim, prior=controller, **kwargs)
        self._init_recipe(recipe)
