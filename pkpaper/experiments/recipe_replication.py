"""Does the refinement's choice replicate on seeds it was not chosen on?

The refinement's rule (:mod:`~pkpaper.experiments.recipe_refinement`) chose ``fit-in-warmup`` over ``selected`` on
seeds 100–104 by a small margin of its score, all of it from PK-SAC's runs on the double pendulum (results.md,
"Selection of the recipe's setting"). Making it the recipe's defaults means retraining every stored run of the
paper's artifacts and of the studies. The question, stated before these runs:
on fresh seeds of the double pendulum, 105–109 (fresh training and evaluation starts, :mod:`pkpaper.seeding`), does
``fit-in-warmup`` again score above ``selected`` by rule 2 of the selection, and keep the prior by its rule 1 for both
agents? The reading (:func:`replicates`) says yes or no. It changes neither the refinement's rule nor its choice, and it
gives no verdict on CartPole, where rule 1 passed both candidates in every seed.

Runs: both candidates' recipes as the refinement spells them out (:data:`recipe_refinement.CANDIDATES`), PK-SAC and
PK-TD3, the selection's budget and evaluation on the double pendulum (8 000 steps, 5 episodes every 500). Summary:
``recipe_replication.csv``, with the columns of ``recipe_selection.csv``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import recipe_refinement, recipe_selection
from pkpaper.runner import Job

SEEDS = (105, 106, 107, 108, 109)
"""Seeds no candidate of the selection or the refinement ran on."""

CANDIDATES = ("selected", "fit-in-warmup")
"""The refinement's reference and its choice."""

PREFIX = "replicate-"
"""Job variants are ``replicate-<candidate>``."""


def jobs(quick: bool) -> list[Job]:
    if quick:
        return []
    return [Job(DOUBLE_PENDULUM, algo, seed, recipe_selection.STEPS[DOUBLE_PENDULUM],
                config=recipe_refinement.CANDIDATES[name], eval_every=recipe_selection.EVAL_EVERY[DOUBLE_PENDULUM],
                eval_episodes=recipe_selection.EVAL_EPISODES, variant=PREFIX + name)
            for name in CANDIDATES for algo in recipe_selection.ALGORITHMS for seed in SEEDS]


def summarise(out: Path, quick: bool) -> None:
    if quick:
        return
    recipe_selection.evaluations(jobs(quick), out, PREFIX).to_csv(Path(out) / "recipe_replication.csv", index=False,
                                                                  float_format="%.6g")


def assess(table: pd.DataFrame) -> pd.DataFrame:
    """:func:`recipe_selection.assess` of the rows of ``recipe_replication.csv`` (the double pendulum's cells only)."""
    return recipe_selection.assess(table, {name: recipe_refinement.CANDIDATES[name] for name in CANDIDATES})


def replicates(table: pd.DataFrame) -> bool:
    """The module's reading: the choice keeps the prior for both agents and scores above ``selected``."""
    assessed = assess(table)
    choice, reference = assessed.loc[CANDIDATES[1]], assessed.loc[CANDIDATES[0]]
    kept = all(bool(choice[f"{algo} kept"]) for algo in recipe_selection.ALGORITHMS)
    return kept and round(float(choice["score"]), 9) > round(float(reference["score"]), 9)
