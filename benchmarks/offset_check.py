"""How much constant residual the double pendulum's prior tolerates: the PK agents' prior (the LQR
on the task's initial ψ, squashed by tanh as the PK actors apply it) plus a constant pre-tanh
offset δ, as the residual δu becomes in the first actor updates (README "Results", double
pendulum). Per δ: balance rate, mean steps against the cart's rail, mean return over 20 widened
starts (seeds 10 000 onwards, the charged protocol). Usage::

    python benchmarks/offset_check.py

writes benchmarks/results/offset_check.csv. Deterministic (seeded episodes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.tasks import TASKS

RESULTS = Path(__file__).resolve().parent / "results" / "offset_check.csv"
OFFSETS = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)
EPISODES, SEED = 20, 10_000


def main() -> None:
    task = TASKS[DOUBLE_PENDULUM]
    prior = LQRPolicy(task.controller(), -1, 1, "tanh")
    rows = []
    for sign in (1, -1):
        for offset in OFFSETS:
            if sign < 0 and offset == 0:
                continue

            def act(obs, delta=sign * offset):
                with torch.no_grad():
                    u = prior.controller.apply(torch.as_tensor(obs, dtype=torch.float64), torch.as_tensor(prior.K))
                return np.tanh(u.numpy() + delta).astype(np.float32)

            episodes = evaluate(act, DOUBLE_PENDULUM, EPISODES, seed=SEED, env_kwargs=task.env_kwargs)
            rows.append({"offset": sign * offset, "balanced": float((~episodes["fell"]).mean()),
                         "rail_hits": float(episodes["rail_hits"].mean()), "return": float(episodes["return"].mean())})
    table = pd.DataFrame(rows).sort_values("offset")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.6g")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.4g}"))


if __name__ == "__main__":
    main()
