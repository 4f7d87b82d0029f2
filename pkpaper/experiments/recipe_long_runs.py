"""Does the ψ fit's stop make ``fit-in-warmup`` lose the double pendulum's prior over a long run?

Trained on the paper's artifacts, the second round's choice ``fit-in-warmup`` rose above the double pendulum's prior
and then lost it before the end of the artifact's budget, while ψ shrank the LQR's gain and δu stayed near zero
(:mod:`~pkpaper.experiments.adoption_trial`, whose section on results.md gives the numbers). Its recipe differs from the selected one in three parts: a critic
warm-up of 2 000 updates, ψ's RL step at a tenth of the actor's learning rate, and the ψ fit stopped after the
warm-up's batches (``psi_fit_steps``). The second round's candidate ``slowpsi-warmup-fit`` has the first two and fits
ψ throughout. The question, stated before these runs: on the development task's seeds (100–104, which the artifacts'
0–4 do not share), over the artifact's 20 000 steps, does ``fit-in-warmup`` lose the prior and ``slowpsi-warmup-fit``
keep it? The reading (:func:`reading`), per agent, with the selection's rule 1 (the IQM balance rate never more than
``recipe_selection.BALANCE_SLACK`` below the prior's):

* ``fit-in-warmup`` loses the prior and ``slowpsi-warmup-fit`` keeps it: the fit's stop lets ψ drift;
* both lose it: the warm-up or ψ's slowed step takes part (no run here tells which);
* ``fit-in-warmup`` keeps it: the trial's loss does not replicate on these seeds.

It chooses nothing and changes no default. Runs: both candidates' recipes as the second round spells them out
(:data:`~pkpaper.experiments.recipe_refinement.CANDIDATES`), PK-SAC and PK-TD3, the double pendulum, 20 000 steps
(:data:`STEPS`), evaluated as in the rounds (every 500 steps, 5 episodes; no ``.pt``, as for the other studies).

Summary: ``recipe_long_runs.csv``, every evaluation of every run: candidate, env, algo, seed, step, return, balance
rate ``completed``, and the rms of the prior's action ``prior_rms`` and of δu ``residual_rms``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_curves, recipe_refinement, recipe_selection
from pkpaper.experiments.common import candidate_evaluations
from pkpaper.runner import Job
from pkpaper.stats import iqm

CANDIDATES = ("fit-in-warmup", "slowpsi-warmup-fit")
"""The second round's candidates that these runs repeat: the choice, and the same with the fit throughout."""

STEPS = idp_curves.STEPS["pk-sac"]
"""The double-pendulum artifact's budget of its PK agents."""

PREFIX = "long-"
"""Job variants are ``long-<candidate>``."""


def jobs(quick: bool) -> list[Job]:
    if quick:
        return []
    return [replace(job, steps=STEPS, config=recipe_refinement.CANDIDATES[name], variant=PREFIX + name)
            for name in CANDIDATES for job in recipe_selection.jobs(quick=False)
            if job.variant == recipe_selection.PREFIX + "stored" and job.env_id == DOUBLE_PENDULUM]


def summarise(out: Path, quick: bool) -> None:
    if quick:
        return
    candidate_evaluations(jobs(quick), out, PREFIX).to_csv(Path(out) / "recipe_long_runs.csv", index=False, float_format="%.6g")


def kept(table: pd.DataFrame, candidate: str, algo: str) -> bool:
    """Rule 1 of the selection for one candidate and agent (rows of ``recipe_long_runs.csv``): the IQM balance rate over
    seeds never more than ``BALANCE_SLACK`` below its value at step 0."""
    runs = table[(table["candidate"] == candidate) & (table["algo"] == algo)]
    curve = runs.groupby("step")["completed"].apply(iqm)
    return bool(curve.iloc[1:].min() >= curve.iloc[0] - recipe_selection.BALANCE_SLACK)


def reading(table: pd.DataFrame) -> dict[str, str]:
    """Per agent, the module docstring's reading of the rows of ``recipe_long_runs.csv``."""
    verdicts = {}
    for algo in recipe_selection.ALGORITHMS:
        choice, fitted = (kept(table, name, algo) for name in CANDIDATES)
        verdicts[algo] = ("the trial's loss does not replicate on these seeds" if choice
                          else "the fit's stop lets ψ drift" if fitted
                          else "the warm-up or ψ's slowed step takes part")
    return verdicts
