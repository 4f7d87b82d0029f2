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
``idp_cost_table_parts.csv`` — the same columns and a ``part`` column for each PK agent's final actor taken
apart (:data:`PARTS`): δu removed, and δu removed with ψ back at ψ₀ (the prior as at step 0), so that Table I's
result of each agent is split into what its learned ψ and its δu contribute.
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


PARTS = {"learned-psi": False, "initial": True}
"""The parts of ``idp_cost_table_parts.csv``: the final actor with δu removed, and whether ψ is also reset to ψ₀
(:meth:`~pkpaper.recipe.RecipeHooks.drop_residual`)."""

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


def agent_episodes(jobs: list[Job], out: Path) -> tuple[list[dict], list[dict]]:
    """The cost table's episodes of each of `jobs`' final actors (stored in `out`), and of each actor taken apart: the
    rows of each part of :data:`PARTS`, with a ``part`` column."""
    def rows(job, agent):
        return episodes(lambda obs: agent.act(obs, deterministic=True), job.name, job.seed,
                        TASKS[DOUBLE_PENDULUM].env_kwargs)
    final, parts = [], []
    for job in jobs:
        final += rows(job, load_agent(job, runs_folder(out)))
        for part, reset_psi in PARTS.items():
            agent = load_agent(job, runs_folder(out))
            agent.actor.drop_residual(reset_psi)
            parts += [{**row, "part": part} for row in rows(job, agent)]
    return final, parts


def summarise(out: Path, quick: bool) -> None:
    task = TASKS[DOUBLE_PENDULUM]
    rows = [row for name, policy in ((LQR, LQRPolicy(task.controller(task.true_psi), -1, 1)),
                                     (RAIL_AWARE_LQR, LQRPolicy(IDP_RAIL_AWARE.controller(task.true_psi), -1, 1)))
            for row in episodes(policy, name, None, task.env_kwargs)]
    final, parts = agent_episodes(jobs(quick), out)
    pd.DataFrame(rows + final).to_csv(Path(out) / "idp_cost_table.csv", index=False, float_format="%.6g")
    pd.DataFrame(parts).to_csv(Path(out) / "idp_cost_table_parts.csv", index=False, float_format="%.6g")
