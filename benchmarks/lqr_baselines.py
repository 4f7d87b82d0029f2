"""Returns of the classical LQR baselines (issue: environments and LQR baselines).

CartPole: LQR designed on the true and on the deliberately wrong initial ψ of ``pkpaper.tasks``,
20 seeded episodes each. Double pendulum: LQR with MuJoCo's exact parameters from gymnasium's
default reset, from the widened distribution of ``pkpaper.tasks``, and from the three initial
velocities of the paper's cost table (positions zero: upright and centred). Usage::

    python benchmarks/lqr_baselines.py

prints the table and writes benchmarks/results/lqr_baselines.csv.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.tasks import TASKS

RESULTS = Path(__file__).resolve().parent / "results" / "lqr_baselines.csv"
PAPER_VELOCITIES = {"[-0.13, -0.13, 0.17]": -10444.72, "[-0.11, -0.13, 0.17]": -11635.68, "[-0.13, -0.13, 0.18]": -10973.45}
EPISODES = 20


def summarise(name: str, table: pd.DataFrame, paper: float | None = None) -> dict:
    row = {"setting": name, "episodes": len(table), "return_mean": table["return"].mean(),
           "return_std": table["return"].std(ddof=0), "length_mean": table["length"].mean(), "paper": paper}
    if "fell" in table:
        row.update(fell_share=table["fell"].mean(), rail_share=(table["rail_hits"] > 0).mean())
    return row


def main() -> None:
    rows = []
    cartpole = TASKS[CARTPOLE]
    for label, psi in (("true ψ", cartpole.true_psi), ("wrong initial ψ", cartpole.initial_psi)):
        policy = LQRPolicy(cartpole.controller(psi), -1, 1)
        rows.append(summarise(f"CartPole, LQR on {label}", evaluate(policy, CARTPOLE, EPISODES)))
    idp = TASKS[DOUBLE_PENDULUM]
    policy = LQRPolicy(idp.controller(idp.true_psi), -1, 1)
    rows.append(summarise("IDP, exact LQR, default reset", evaluate(policy, DOUBLE_PENDULUM, EPISODES)))
    rows.append(summarise(f"IDP, exact LQR, widened reset {idp.env_kwargs}",
                          evaluate(policy, DOUBLE_PENDULUM, EPISODES, env_kwargs=idp.env_kwargs)))
    for velocity, paper in PAPER_VELOCITIES.items():
        table = evaluate(policy, DOUBLE_PENDULUM, 1, reset_options={"initial_velocity": eval(velocity)})
        rows.append(summarise(f"IDP, exact LQR, initial velocity {velocity}", table, paper))
    result = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    result.to_csv(RESULTS, index=False, float_format="%.4f")
    with pd.option_context("display.width", 200, "display.max_colwidth", 80):
        print(result.to_string(index=False, float_format=lambda x: f"{x:.2f}"))


if __name__ == "__main__":
    main()
