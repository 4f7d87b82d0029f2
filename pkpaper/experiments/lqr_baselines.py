"""The classical LQR baselines on every task, and the double pendulum's fall protocols measured on them.

Trains nothing. CartPole: the LQR designed on the true and on the deliberately wrong initial ψ of
:data:`pkpaper.tasks.TASKS`, :data:`EPISODES` seeded evaluation episodes each. Double pendulum: the
exact-ψ LQR, the initial-ψ LQR (the untrained PK prior, clipped), the rail-aware LQR of
:data:`pkpaper.tasks.IDP_RAIL_AWARE` and zero force,

* :data:`EPISODES` episodes from the task's widened initial states (evaluation seeds from
  :data:`SEED`, as the training curves' reference line) on each protocol of the environment
  (:data:`~pkpaper.envs.double_pendulum.PROTOCOLS`: how a fall is scored decides what an agent
  learns, and these rows show what each protocol pays for balancing and for falling);
* one episode from each start of the cost table (:mod:`~pkpaper.experiments.idp_cost_table`).

Summary: ``lqr_baselines.csv``, one row per (task, policy, starts, protocol): episodes, mean
return and length, and on the double pendulum the balance rate, the share of episodes that touched
the rail, and the range of returns and lengths of the episodes that fell.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.envs.double_pendulum import PROTOCOLS
from pkpaper.experiments import idp_cost_table
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.runner import Job
from pkpaper.tasks import IDP_RAIL_AWARE, TASKS

EPISODES, QUICK_EPISODES, SEED = 20, 2, 10_000

POLICIES = {"lqr-true": "LQR on the true ψ", "lqr-initial": "LQR on the initial ψ", "lqr-exact": "exact-ψ LQR",
            "lqr-rail-aware": "rail-aware LQR", "zero-force": "zero force"}
"""The ``policy`` names of the summary and their display names."""


def jobs(quick: bool) -> list[Job]:
    return []


def _row(task: str, policy: str, starts: str, protocol: str | None, episodes: pd.DataFrame) -> dict:
    row = {"task": task, "policy": policy, "starts": starts, "protocol": protocol, "episodes": len(episodes),
           "return_mean": episodes["return"].mean(), "length_mean": episodes["length"].mean()}
    if "fell" in episodes:
        failed = episodes[episodes["fell"]]
        row.update(balanced=1 - episodes["fell"].mean(), rail_share=(episodes["rail_hits"] > 0).mean(),
                   failed_return_min=failed["return"].min(), failed_return_max=failed["return"].max(),
                   failed_length_min=failed["length"].min(), failed_length_max=failed["length"].max())
    return row


def summarise(out: Path, quick: bool) -> None:
    count = QUICK_EPISODES if quick else EPISODES
    cartpole, idp = TASKS[CARTPOLE], TASKS[DOUBLE_PENDULUM]
    rows = [_row(CARTPOLE, name, "default", None, evaluate(LQRPolicy(cartpole.controller(psi), -1, 1), CARTPOLE, count))
            for name, psi in (("lqr-true", cartpole.true_psi), ("lqr-initial", cartpole.initial_psi))]
    policies = {"lqr-exact": LQRPolicy(idp.controller(idp.true_psi), -1, 1),
                "lqr-initial": LQRPolicy(idp.controller(), -1, 1),
                "lqr-rail-aware": LQRPolicy(IDP_RAIL_AWARE.controller(idp.true_psi), -1, 1),
                "zero-force": lambda obs: np.zeros(1, dtype=np.float32)}
    for name, policy in policies.items():
        for protocol in PROTOCOLS:
            episodes = evaluate(policy, DOUBLE_PENDULUM, count, seed=SEED, env_kwargs={**idp.env_kwargs, "protocol": protocol})
            rows.append(_row(DOUBLE_PENDULUM, name, "widened", protocol, episodes))
        episodes = pd.DataFrame(idp_cost_table.episodes(policy, name, None, idp.env_kwargs))
        rows.append(_row(DOUBLE_PENDULUM, name, "cost-table", "charged", episodes))
    pd.DataFrame(rows).to_csv(Path(out) / "lqr_baselines.csv", index=False, float_format="%.6g")
