"""Forward+backward time of the PK actor against a plain MLP actor of the same hidden size.

Double-pendulum partial model, batch 100 observations, residual network 256×256, SAC's squashed
Gaussian head, loss = mean action + mean log-probability; one torch thread. The actor's K(ψ)
is recomputed with its graph on every call at a new ψ (the DARE solved afresh), as in an actor
update. Usage::

    python benchmarks/pk_actor_bench.py [--repeats N]

prints a table and writes benchmarks/results/pk_actor.csv.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pkpaper.models.double_pendulum import GEAR, DoublePendulumModel, observation_to_state
from pkpaper.networks import SquashedGaussianActor
from pkpaper.pk import PKController, PKSquashedGaussianActor
from pkpaper.runner import numerics

RESULTS = Path(__file__).resolve().parent / "results" / "pk_actor.csv"
OBS_DIM, ACT_DIM, BATCH = 9, 1, 100


def actors() -> dict[str, torch.nn.Module]:
    torch.manual_seed(0)
    controller = PKController(DoublePendulumModel(8.0, 3.0, 5.0, 0.5, 0.7), Q=np.eye(6), R=np.eye(1) * 1e-4,
                              x_d=np.zeros(6), u_d=np.zeros(1), tau=0.05, obs_to_state=observation_to_state,
                              action_scale=GEAR)
    return {
        "mlp": SquashedGaussianActor(OBS_DIM, ACT_DIM, act_limit=1.0),
        "pk": PKSquashedGaussianActor(controller, OBS_DIM, ACT_DIM, act_limit=1.0),
    }


def observations() -> torch.Tensor:
    phi = torch.randn(BATCH, 2) * 0.1
    return torch.cat([torch.randn(BATCH, 1) * 0.1, phi.sin(), phi.cos(), torch.randn(BATCH, 3) * 0.3,
                      torch.zeros(BATCH, 1)], dim=-1)


def measure(actor: torch.nn.Module, obs: torch.Tensor, repeats: int) -> float:
    times = []
    for _ in range(repeats + 3):
        with torch.no_grad():  # a new ψ each call, as after an actor step: K is solved afresh
            for p in actor.parameters():
                p.add_(1e-6)
        start = time.perf_counter()
        act, logp = actor(obs)
        (act.mean() + logp.mean()).backward()
        times.append(time.perf_counter() - start)
        actor.zero_grad()
    return float(np.median(times[3:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    obs = observations()
    torch.set_num_threads(1)
    rows = [dict(actor=name, batch=BATCH, hidden="256x256", forward_backward_ms=1e3 * measure(actor, obs, args.repeats))
            for name, actor in actors().items()]
    table = pd.DataFrame(rows).assign(**numerics(), torch_threads=torch.get_num_threads())
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4f")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(table.to_string(index=False, float_format=lambda x: f"{x:8.3f}"))
    ms = table.set_index("actor")["forward_backward_ms"]
    print(f"\nPK / MLP = {ms['pk'] / ms['mlp']:.2f} (target <= 1.5)")


if __name__ == "__main__":
    main()
