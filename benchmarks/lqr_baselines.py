"""Returns of the classical LQR baselines, and the double pendulum's protocols measured on them.

CartPole: LQR designed on the true and on the deliberately wrong initial ψ of ``pkpaper.tasks``,
20 seeded episodes each. Double pendulum, for the exact-ψ LQR, the initial-ψ LQR (the untrained PK
prior) and the rail-aware LQR of ``pkpaper.tasks.IDP_RAIL_AWARE``:

* 20 episodes (also with zero force) from the task's widened initial states (evaluation seeds 10 000–10 019, as the
  training curves' reference line) on each protocol of the environment ("charged", the default;
  "gymnasium"; "fixed_horizon"): the hazards each protocol's docstring states come from here;
* one episode from each start of the cost table (``pkpaper.experiments.idp_cost_table``).

Columns: share of episodes that balanced the whole horizon, mean return, the range of returns and
lengths of the failed episodes, the share that touched the rail. Usage::

    python benchmarks/lqr_baselines.py

prints the table and writes benchmarks/results/lqr_baselines.csv (deterministic: seeded episodes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.envs.double_pendulum import PROTOCOLS
from pkpaper.experiments import idp_cost_table
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.tasks import IDP_RAIL_AWARE, TASKS

RESULTS = Path(__file__).resolve().parent / "results" / "lqr_baselines.csv"
EPISODES, SEED = 20, 10_000


def summarise(setting: str, table: pd.DataFrame, protocol: str | None = None) -> dict:
    row = {"setting": setting, "protocol": protocol, "episodes": len(table), "return_mean": table["return"].mean(),
           "length_mean": table["length"].mean()}
    if "fell" in table:
        failed = table[table["fell"]]
        row.update(balanced_share=1 - table["fell"].mean(), rail_share=(table["rail_hits"] > 0).mean(),
                   failed_return_min=failed["return"].min(), failed_return_max=failed["return"].max(),
                   failed_length_min=failed["length"].min(), failed_length_max=failed["length"].max())
    return row


def main() -> None:
    rows = []
    cartpole = TASKS[CARTPOLE]
    for label, psi in (("true ψ", cartpole.true_psi), ("wrong initial ψ", cartpole.initial_psi)):
        policy = LQRPolicy(cartpole.controller(psi), -1, 1)
        rows.append(summarise(f"CartPole, LQR on {label}", evaluate(policy, CARTPOLE, EPISODES)))
    idp = TASKS[DOUBLE_PENDULUM]
    controllers = {"exact-ψ LQR": idp.controller(idp.true_psi), "initial-ψ LQR": idp.controller(),
                   "rail-aware LQR": IDP_RAIL_AWARE.controller(idp.true_psi)}
    policies = {name: LQRPolicy(controller, -1, 1) for name, controller in controllers.items()}
    # no controller at all: what simply falling scores under each protocol
    policies["zero force"] = lambda obs: np.zeros(1, dtype=np.float32)
    for name, policy in policies.items():
        for protocol in PROTOCOLS:
            table = evaluate(policy, DOUBLE_PENDULUM, EPISODES, seed=SEED, env_kwargs={**idp.env_kwargs, "protocol": protocol})
            rows.append(summarise(f"IDP, {name}, widened starts", table, protocol))
        table = pd.DataFrame(idp_cost_table.episodes(policy, name, None, idp.env_kwargs))
        rows.append(summarise(f"IDP, {name}, cost-table starts (tilt {idp_cost_table.TILT} rad)", table, "charged"))
    result = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    result.to_csv(RESULTS, index=False, float_format="%.4f")
    with pd.option_context("display.width", 250, "display.max_colwidth", 60):
        print(result.to_string(index=False, float_format=lambda x: f"{x:.4g}"))


if __name__ == "__main__":
    main()
