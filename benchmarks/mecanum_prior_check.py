"""Is the Mecanum PK-SAC (with the recipe) worse than its prior on "real" because of the prior's
form or because of the transfer? Tracking cost (as in ``mecanum_tracking.csv``) from both starts on
the training configuration ``"sim"`` and on ``"real"``, for the nominal LQR clipped (the table's
"nominal LQR"), the same LQR squashed by tanh (the prior exactly as the PK actor applies it, δu = 0)
and the five stored PK-SAC policies with the recipe (mean ± std over seeds). Usage::

    python benchmarks/mecanum_prior_check.py

writes benchmarks/results/mecanum_prior_check.csv. Deterministic (seeded plant and episodes).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.envs import MECANUM
from pkpaper.envs.mecanum import STARTS
from pkpaper.experiments import DATA, mecanum_tracking, runs_folder
from pkpaper.lqr import LQRPolicy
from pkpaper.runner import load_agent
from pkpaper.tasks import TASKS

RESULTS = Path(__file__).resolve().parent / "results" / "mecanum_prior_check.csv"


def main() -> None:
    task = TASKS[MECANUM]
    policies = [("LQR clipped", None, LQRPolicy(task.controller(), -1, 1)),
                ("LQR tanh (PK prior)", None, LQRPolicy(task.controller(), -1, 1, "tanh"))]
    for job in mecanum_tracking.jobs(quick=False):
        if job.algo == "pk-sac" and not job.variant:
            agent = load_agent(job, runs_folder(DATA))
            policies.append(("PK-SAC", job.seed, lambda obs, agent=agent: agent.act(obs, deterministic=True)))
    rows = [{"policy": name, "seed": seed, "config": config, "start": start,
             "cost": mecanum_tracking.rollout(policy, start, config=config)["cost"].sum()}
            for name, seed, policy in policies for config in ("sim", "real") for start in STARTS]
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.6g")
    summary = (table.groupby(["policy", "config", "start"], sort=False)["cost"].agg(["mean", "std"])
               .unstack(["config", "start"]))
    print(summary.to_string(float_format=lambda x: f"{x:.2f}"))


if __name__ == "__main__":
    main()
