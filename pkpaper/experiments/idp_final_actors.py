"""The double pendulum's final actors over many starts: does a PK agent's final policy balance more often than its prior?

A question asked after the runs of :mod:`~pkpaper.experiments.idp_curves`, and stated before this evaluation. The
curves' evaluations hold a few episodes per seed (their jobs' ``eval_episodes``), so a seed's balance rate moves in
coarse steps, and the claims table's improvement test compares IQMs over the seeds of such steps. Here every final actor
of those runs (their ``.pt``: PK-SAC and PK-TD3 with the recipe and as printed, SAC and TD3, each after its budget of
:data:`~pkpaper.experiments.idp_curves.STEPS`) plays :data:`EPISODES` episodes from its run's own evaluation starts
(:func:`~pkpaper.experiments.common.final_actor_evaluation`; the first ones are those of the curve's evaluations), and
each PK actor also as its parts (:data:`~pkpaper.experiments.idp_cost_table.PARTS`):
δu removed at its learned ψ, and the prior of step 0 (δu removed, ψ back at ψ₀).

The reading (:func:`reading`), per PK agent, on the IQM over seeds of the share of balanced episodes and its 95 %
interval, against the same runs' prior of step 0:

* the final actor's IQM above the upper end of the prior's interval: it improves on its prior;
* not above, and no more than :data:`~pkpaper.experiments.recipe_selection.BALANCE_SLACK` below the prior's IQM: it
  keeps its prior;
* else: it loses its prior.

Trains nothing; it needs the curves' runs and their ``.pt`` (``make reproduce``). Summary: ``idp_final_actors.csv``, one
row per run and part (``final``, and for PK runs ``learned-psi`` and ``initial``): policy (the run's job name), seed,
part, episodes, mean return, mean length and the share of balanced episodes ``completed``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.experiments import idp_cost_table, idp_curves, recipe_selection
from pkpaper.experiments.common import final_actor_evaluation
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_agent
from pkpaper.stats import iqm_interval

EPISODES = 50
"""Episodes of each final actor and part."""

PARTS = {"final": None, **idp_cost_table.PARTS}
"""Each row's part: the final actor as trained (``None``), or taken apart (whether ψ is reset to ψ₀ as well as δu
removed, :meth:`~pkpaper.recipe.RecipeHooks.drop_residual`)."""


def jobs(quick: bool) -> list[Job]:
    return []


def actor_rows(job: Job, out: Path, episodes: int = EPISODES) -> list[dict]:
    """The rows of `job`'s final actor (stored under `out`): as trained and, for a PK job, as each part."""
    rows = []
    for part, reset_psi in PARTS.items():
        if part != "final" and not job.is_pk:
            continue
        agent = load_agent(job, runs_folder(out))
        if reset_psi is not None:
            agent.actor.drop_residual(reset_psi)
        rows.append({"policy": job.name, "seed": job.seed, "part": part, "episodes": episodes,
                     **final_actor_evaluation(agent, job, episodes)})
    return rows


def summarise(out: Path, quick: bool) -> None:
    if quick:
        return
    rows = [row for job in idp_curves.jobs(quick=False) for row in actor_rows(job, out)]
    pd.DataFrame(rows).to_csv(Path(out) / "idp_final_actors.csv", index=False, float_format="%.6g")


def reading(table: pd.DataFrame) -> dict[str, str]:
    """Per PK policy of the rows of ``idp_final_actors.csv``, the module docstring's reading."""
    verdicts = {}
    for policy, runs in table[table["part"] == "initial"].groupby("policy", sort=False):
        final = iqm_interval(table.loc[(table["policy"] == policy) & (table["part"] == "final"), "completed"])[0]
        prior, _, high = iqm_interval(runs["completed"])
        verdicts[policy] = ("improves on its prior" if final > high
                            else "keeps its prior" if final >= prior - recipe_selection.BALANCE_SLACK
                            else "loses its prior")
    return verdicts
