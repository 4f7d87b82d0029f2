"""Table I of the paper: accumulated reward of PK-SAC, PK-TD3 and LQR on the double pendulum from
three hard initial velocities (cart, pole 1, pole 2; positions upright and centred).

The policies are the final actors of the ``idp_curves`` PK runs (5 seeds each), acting
deterministically; the LQR uses MuJoCo's exact parameters. One 1 000-step episode per policy and
initial velocity (the start is deterministic, so one episode is the whole distribution).

Summary: ``idp_cost_table.csv`` — policy, seed, initial velocity, return, steps against the
rail, whether it fell.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_curves, runs_folder
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.runner import Job, load_agent
from pkpaper.tasks import TASKS

INITIAL_VELOCITIES = ((-0.13, -0.13, 0.17), (-0.11, -0.13, 0.17), (-0.13, -0.13, 0.18))
PAPER = pd.DataFrame(
    {"PK-SAC": [-1012.54, -793.89, -864.21], "PK-TD3": [-731.33, -720.17, -709.86], "LQR": [-10444.72, -11635.68, -10973.45]},
    index=[str(list(v)) for v in INITIAL_VELOCITIES])
"""The paper's Table I (accumulated reward; higher is better)."""


def jobs(quick: bool) -> list[Job]:
    return [job for job in idp_curves.jobs(quick) if job.is_pk]


def summarise(out: Path, quick: bool) -> None:
    task = TASKS[DOUBLE_PENDULUM]
    policies = [("LQR", None, LQRPolicy(task.controller(task.true_psi), -1, 1))]
    for job in jobs(quick):
        agent = load_agent(job, runs_folder(out))
        policies.append((job.algo.upper(), job.seed, lambda obs, agent=agent: agent.act(obs, deterministic=True)))
    rows = []
    for name, seed, policy in policies:
        for velocity in INITIAL_VELOCITIES:
            episode = evaluate(policy, DOUBLE_PENDULUM, 1, env_kwargs=task.env_kwargs,
                               reset_options={"initial_velocity": velocity})
            rows.append({"policy": name, "seed": seed, "initial_velocity": str(list(velocity)),
                         **episode[["return", "length", "rail_hits", "fell"]].iloc[0].to_dict()})
    pd.DataFrame(rows).to_csv(Path(out) / "idp_cost_table.csv", index=False, float_format="%.6g")
