"""Table I of the paper: accumulated reward of PK-SAC, PK-TD3 and LQR on the double pendulum from
three hard initial states, with the paper's three initial velocities (cart, pole 1, pole 2).

Initial positions. The paper gives only the velocities and says that LQR "struggles to maintain
control under certain challenging initial conditions, failing to keep the system within the
environmental constraints". From the upright, centred configuration those velocities are easy for
any LQR, so both poles start tilted by :data:`TILT` (pole 1 at +TILT, pole 2 aligned with it, cart
centred; :func:`~pkpaper.envs.double_pendulum.tilted_start`). The rule: TILT is the smallest
multiple of 0.05 rad at which the exact-parameter LQR falls from all three velocities, so the table
asks for the mildest start that defeats the LQR, as the paper describes.
``tests/test_envs_and_lqr.py`` checks the rule against MuJoCo.

Policies: the final actors of the ``idp_curves`` PK runs (5 seeds each), acting deterministically;
the LQR with MuJoCo's exact parameters (the paper's "LQR"); beyond the paper, the rail-aware LQR of
:data:`pkpaper.tasks.IDP_RAIL_AWARE` (cart-position weight 11 instead of 1). One 1 000-step episode
per policy and start on the default "charged" protocol (a fall ends the episode and costs 11.52
per remaining step); the start is deterministic, so one episode is the whole distribution.

Summary: ``idp_cost_table.csv`` — policy (:data:`LQR`, :data:`RAIL_AWARE_LQR` or the agent's job
name), seed, initial velocity, return, length, steps against the rail, whether it fell.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.envs.double_pendulum import tilted_start
from pkpaper.experiments import idp_curves
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_agent
from pkpaper.tasks import IDP_RAIL_AWARE, TASKS

INITIAL_VELOCITIES = ((-0.13, -0.13, 0.17), (-0.11, -0.13, 0.17), (-0.13, -0.13, 0.18))
TILT = 0.2
"""Tilt of both poles at the start (rad); the rule that chose it is in the module docstring."""
PAPER = pd.DataFrame(
    {"PK-SAC": [-1012.54, -793.89, -864.21], "PK-TD3": [-731.33, -720.17, -709.86], "LQR": [-10444.72, -11635.68, -10973.45]},
    index=[str(list(v)) for v in INITIAL_VELOCITIES])
"""The paper's Table I (accumulated reward; higher is better)."""
LQR, RAIL_AWARE_LQR = "lqr", "lqr-rail-aware"
"""The ``policy`` names of the two LQRs in ``idp_cost_table.csv`` (the agents': their job names)."""


def jobs(quick: bool) -> list[Job]:
    return [job for job in idp_curves.jobs(quick) if job.is_pk]


LABELS = {LQR: "LQR", RAIL_AWARE_LQR: "LQR (rail-aware)", **{job.name: job.label for job in jobs(quick=False)}}
"""Display name of each ``policy`` of ``idp_cost_table.csv``."""


def episodes(policy, name: str, seed: int | None, env_kwargs: dict, tilt: float = TILT) -> list[dict]:
    """One episode of `policy` from each cost-table start: a row per start."""
    rows = []
    for velocity in INITIAL_VELOCITIES:
        episode = evaluate(policy, DOUBLE_PENDULUM, 1, env_kwargs=env_kwargs, reset_options=tilted_start(tilt, velocity))
        rows.append({"policy": name, "seed": seed, "initial_velocity": str(list(velocity)),
                     **episode[["return", "length", "rail_hits", "fell"]].iloc[0].to_dict()})
    return rows


def summarise(out: Path, quick: bool) -> None:
    task = TASKS[DOUBLE_PENDULUM]
    policies = [(LQR, None, LQRPolicy(task.controller(task.true_psi), -1, 1)),
                (RAIL_AWARE_LQR, None, LQRPolicy(IDP_RAIL_AWARE.controller(task.true_psi), -1, 1))]
    for job in jobs(quick):
        agent = load_agent(job, runs_folder(out))
        policies.append((job.name, job.seed, lambda obs, agent=agent: agent.act(obs, deterministic=True)))
    rows = [row for name, seed, policy in policies for row in episodes(policy, name, seed, task.env_kwargs)]
    pd.DataFrame(rows).to_csv(Path(out) / "idp_cost_table.csv", index=False, float_format="%.6g")
