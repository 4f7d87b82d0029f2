"""Where the PK actor's time goes: one K(ψ) forward and backward split into its parts, per task.

For each task of ``pkpaper.tasks`` (its initial ψ): the controller's gain path
(:attr:`~pkpaper.pk.PKController.gain_path`); the linearisation by the model's closed form
and by autodiff (``torch.func.jacrev``), forward alone and forward + backward to ψ, and by the complex
step in NumPy (value and ψ-derivatives, :meth:`~pkpaper.models.PartialModel.psi_jacobians`); the DARE forward
with its certification (no graph) at a new ψ; the controller's no-grad K at a new ψ, which records
K's graph for the actor loss (what SAC's target actions pay, :meth:`~pkpaper.pk.PKController.gain`);
the whole K(ψ) forward + backward as an actor update pays it: after that no-grad call at the same
ψ (the graph handed over, SAC's case), at a new ψ (TD3's case), and on the autodiff path at a new
ψ (the code before closed-form Jacobians), and with the closed form in the graph at a new ψ (the
autograd path); the cached no-grad gain that acting uses; the pair a
PK-SAC update pays and the pair PK-TD3 pays every second update, alone and between plain SAC
updates (:func:`in_training_ms`); and, outside
the PK module, the recipe's restoring penalty forward + backward on a batch of BATCH states (its
second evaluation of the 256×256 residual network, :meth:`~pkpaper.recipe.RecipeHooks.regularizer`).
Medians over REPEATS calls, one torch thread. The
kernel NumPy's BLAS runs (threadpoolctl) and OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE are recorded,
since the DARE's NumPy core depends on them. Usage::

    python benchmarks/pk_profile.py [--repeats 300]

writes benchmarks/results/pk_profile.csv.
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from pkpaper.agents import SAC
from pkpaper.dlqr import lqr_gain
from pkpaper.pk import PKSquashedGaussianActor
from pkpaper.runner import numerics
from pkpaper.tasks import TASKS

RESULTS = Path(__file__).resolve().parent / "results" / "pk_profile.csv"
BATCH = 100


def median_ms(call, repeats: int, before=lambda: None) -> float:
    """Median wall time of `call` in ms; `before` runs untimed ahead of each call."""
    for _ in range(5):
        before()
        call()
    times = []
    for _ in range(repeats):
        before()
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def nudge_psi(*modules) -> None:
    """Move every parameter of `modules` a little, as an actor step does: K is computed afresh."""
    with torch.no_grad():
        for module in modules:
            for p in module.parameters():
                p.add_(1e-7)


def dimensions(env_id: str) -> tuple[int, int]:
    env = gym.make(env_id)
    return env.observation_space.shape[0], env.action_space.shape[0]


def restoring_penalty_ms(env_id: str, controller, repeats: int) -> float:
    """The recipe's penalty on a PK-SAC actor's residual, forward + backward, for a batch of states."""
    obs_dim, act_dim = dimensions(env_id)
    actor = PKSquashedGaussianActor(controller, obs_dim, act_dim, act_limit=1.0)
    # the cost does not depend on the states' values
    obs = torch.randn(BATCH, obs_dim, generator=torch.Generator().manual_seed(0))
    scale = torch.tensor(1.0)

    def call():
        actor.regularizer(obs, scale).backward()
        actor.zero_grad()
    return median_ms(call, repeats)


def in_training_ms(env_id: str, controller, repeats: int) -> dict[str, float]:
    """K(ψ) at a new ψ as the agents pay it, measured alone and with a plain SAC update (untimed,
    batch of BATCH) run before each call, as in training, where the 256×256 networks' updates run
    between two K(ψ) (and presumably evict the small solves' code and data from the CPU caches): the pair one
    PK-SAC update pays (a no-grad call for the target actions, then the actor loss's forward +
    backward at the same ψ); and the two calls PK-TD3 pays every second update (its target actor's
    no-grad K, without a graph: the target's ψ takes no gradient; its actor's forward + backward)."""
    obs_dim, act_dim = dimensions(env_id)
    torch.manual_seed(0)
    sac = SAC(obs_dim, act_dim, act_limit=1.0)
    batch = {"obs": torch.randn(BATCH, obs_dim), "act": torch.rand(BATCH, act_dim) * 2 - 1, "rew": torch.randn(BATCH),
             "next_obs": torch.randn(BATCH, obs_dim), "done": torch.zeros(BATCH)}
    model = controller.model
    target = copy.deepcopy(controller).requires_grad_(False)

    def new_psi():
        nudge_psi(model, target)

    def forward_backward():
        controller.gain().sum().backward()
        model.zero_grad()

    def sac_pair():
        with torch.no_grad():
            controller.gain()
        forward_backward()

    def td3_pair():
        with torch.no_grad():
            target.gain()
        forward_backward()

    row = {}
    for name, call in (("sac_update", sac_pair), ("two_td3_updates", td3_pair)):
        row[f"gain_per_{name}"] = median_ms(call, repeats, new_psi)
        row[f"gain_per_{name}_between_sac_updates"] = median_ms(call, repeats, lambda: (new_psi(), sac.update(batch)))
    return row


def parts(controller, repeats: int) -> dict[str, float]:
    model = controller.model
    x_d, u_d = controller.x_d, controller.u_d

    def new_psi():
        nudge_psi(model)

    def backward(outputs):
        sum(o.sum() for o in outputs).backward()
        model.zero_grad()

    def discretised(A, B):
        return (A, B) if model.discrete else model.discretize(A, B, controller.tau)

    def gain_backward(linearize):
        K, _ = lqr_gain(*discretised(*linearize(x_d, u_d)), controller.Q, controller.R)
        backward([K])

    def solve_no_grad():
        with torch.no_grad():
            A, B = controller.linear_model()
            lqr_gain(A, B, controller.Q, controller.R)

    def controller_no_grad():
        with torch.no_grad():
            controller.gain()

    def new_psi_then_no_grad():
        new_psi()
        controller_no_grad()

    def controller_gain_backward():
        backward([controller.gain()])

    closed = model.closed_form_jacobians(x_d, u_d) is not None
    row = {"closed_form": closed, "gain_path": controller.gain_path}
    if closed:
        row["linearize_closed_form_forward"] = median_ms(lambda: model.closed_form_jacobians(x_d, u_d), repeats)
        row["linearize_closed_form_forward_backward"] = median_ms(
            lambda: backward(model.closed_form_jacobians(x_d, u_d)), repeats)
        row["linearize_complex_step"] = median_ms(lambda: model.psi_jacobians(x_d, u_d), repeats)
    row["linearize_autodiff_forward"] = median_ms(lambda: model.autodiff_jacobians(x_d, u_d), repeats)
    row["linearize_autodiff_forward_backward"] = median_ms(lambda: backward(model.autodiff_jacobians(x_d, u_d)), repeats)
    row["gain_no_grad_solve"] = median_ms(solve_no_grad, repeats, new_psi)
    row["gain_no_grad_recording_graph"] = median_ms(controller_no_grad, repeats, new_psi)
    row["gain_forward_backward_after_no_grad"] = median_ms(controller_gain_backward, repeats, new_psi_then_no_grad)
    row["gain_forward_backward_new_psi"] = median_ms(controller_gain_backward, repeats, new_psi)
    row["gain_forward_backward_autodiff_new_psi"] = median_ms(lambda: gain_backward(model.autodiff_jacobians), repeats,
                                                              new_psi)
    if closed:  # the closed form in the graph, as the autograd path runs it
        row["gain_forward_backward_closed_form_graph_new_psi"] = median_ms(
            lambda: gain_backward(model.closed_form_jacobians), repeats, new_psi)
    with torch.no_grad():
        controller.gain()
        row["gain_cached_no_grad"] = median_ms(controller.gain, repeats)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = [{"task": env_id, **parts(task.controller(), args.repeats),
             **in_training_ms(env_id, task.controller(), args.repeats),
             "recipe_restoring_penalty_forward_backward": restoring_penalty_ms(env_id, task.controller(), args.repeats)}
            for env_id, task in TASKS.items()]
    table = pd.DataFrame(rows).assign(**numerics(), torch_threads=torch.get_num_threads())
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4f")
    with pd.option_context("display.width", 200):
        print(table.set_index("task").T.to_string())


if __name__ == "__main__":
    main()
