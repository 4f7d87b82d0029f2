"""The double pendulum's PK actors at 5 000 steps over many starts: do they improve on their prior by then?

A question asked after the curves' runs (:mod:`~pkpaper.experiments.idp_curves`) and stated before these. The claims
table's improvement test reads the curves' evaluation at :data:`STEPS` (the claim's budget), a few episodes per seed
(their jobs' ``eval_episodes``), so each seed's balance rate moves in coarse steps. Asked after the second question
of ``tools/selection_rounds.py``, which puts the same test to the development seeds over 50 episodes per seed
(``tools/results/selection_rounds.csv``): what does it give on the artifact's seeds, which that tool did not see?

Each PK job of the curves (PK-SAC and PK-TD3, with the recipe and as printed) is trained again to :data:`STEPS` steps,
variant ``<its variant>-early`` (its evaluations checked against the curve run's first ones, ``same_as_curve``), and
its actor then plays :data:`~pkpaper.experiments.idp_final_actors.EPISODES` episodes from the run's own evaluation
starts, also as its parts (:func:`~pkpaper.experiments.idp_final_actors.actor_rows`): δu removed at its learned ψ, and
the prior of step 0 (δu removed, ψ back at ψ₀).

The reading (:func:`reading`), per PK agent, on the IQMs over seeds and their 95 % intervals, the actor at
:data:`STEPS` against the same runs' prior of step 0:

* its IQM balance rate and return both above the upper ends of the prior's intervals (the claims table's test): it
  improves on its prior by :data:`STEPS` steps;
* else, its balance rate no more than :data:`~pkpaper.experiments.recipe_selection.BALANCE_SLACK` below the prior's
  IQM: it keeps its prior;
* else: it loses its prior.

Summary: ``idp_early_actors.csv``, the columns of ``idp_final_actors.csv`` and ``same_as_curve``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper.experiments import idp_curves, idp_final_actors, recipe_fit_region, recipe_selection
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log
from pkpaper.stats import iqm_interval

STEPS = recipe_selection.IMPROVEMENT_STEP
"""Each run's budget: the claims table's improvement test's step."""

SUFFIX = "early"
"""The variant suffix of these runs (``pk-sac-early``, ``pk-sac-paper-early``)."""


def curve_jobs() -> list[Job]:
    """The curves' PK jobs these runs repeat to :data:`STEPS`."""
    return [job for job in idp_curves.jobs(quick=False) if job.is_pk]


def early(job: Job) -> Job:
    """`job` to :data:`STEPS` steps, under its own variant (:func:`run_name`)."""
    return dataclasses.replace(job, steps=STEPS, variant="-".join(filter(None, (job.variant, SUFFIX))))


def run_name(algo: str, variant: str = "") -> str:
    """The run name of the curves' `algo` job of `variant` retrained here (:attr:`~pkpaper.runner.Job.name`)."""
    return "-".join(filter(None, (algo, variant, SUFFIX)))


def jobs(quick: bool) -> list[Job]:
    return [] if quick else [early(job) for job in curve_jobs()]


def same_as_curve(job: Job, out: Path) -> bool:
    """Whether `job`'s run, retrained to :data:`STEPS`, logs the evaluations of its curve run up to there, bit for
    bit."""
    ours = load_log(early(job), runs_folder(out))
    theirs = load_log(job, runs_folder(out))
    ours, theirs = (log[log["kind"] == "eval"].set_index("step")["return"] for log in (ours, theirs))
    return bool(np.array_equal(ours.values, theirs.loc[ours.index].values))


def summarise(out: Path, quick: bool) -> None:
    if quick:
        return
    rows = [row | {"same_as_curve": same_as_curve(job, out)}
            for job in curve_jobs() for row in idp_final_actors.actor_rows(early(job), out)]
    pd.DataFrame(rows).to_csv(Path(out) / "idp_early_actors.csv", index=False, float_format="%.6g")


def test_rows(table: pd.DataFrame, policy: str) -> pd.DataFrame:
    """`policy`'s rows of ``idp_early_actors.csv`` as evaluations of one run per seed: its prior of step 0 at step 0
    and its actor at :data:`STEPS` (the frame :func:`~pkpaper.experiments.recipe_fit_region.improves` reads)."""
    rows = table[(table["policy"] == policy) & table["part"].isin(["initial", "final"])]
    return rows.assign(step=np.where(rows["part"] == "initial", 0, STEPS))


def reading(table: pd.DataFrame) -> dict[str, str]:
    """Per PK policy of the rows of ``idp_early_actors.csv``, the module docstring's reading."""
    verdicts = {}
    for policy in table["policy"].unique():
        runs = test_rows(table, policy)
        prior = iqm_interval(runs.loc[runs["step"] == 0, "completed"])[0]
        at = iqm_interval(runs.loc[runs["step"] == STEPS, "completed"])[0]
        verdicts[policy] = ("improves on its prior" if recipe_fit_region.improves(runs, STEPS)
                            else "keeps its prior" if at >= prior - recipe_selection.BALANCE_SLACK
                            else "loses its prior")
    return verdicts
