"""Validation on gymnasium's ``Pendulum-v1``, a task none of the package's settings were chosen on:
our SAC and TD3 (Spinning Up's defaults) beside the returns rl-baselines3-zoo reports for
Stable-Baselines3's, and PK-SAC and PK-TD3 (with the recipe and as printed) on a *weak* prior. The
task is a swing-up from uniformly random angles; the PK module's LQR, designed at the upright from
the wrong ψ of :data:`pkpaper.tasks.TASKS` (the README's quick start), cannot swing up (how well it holds
the upright, at ψ₀ and at the ψ the runs end with, is on the results page: :func:`pkpaper.claims.prior_stability`),
so the residual must learn what the prior cannot do: the recipe's restoring forces
should not stop it, and the PK agents should end level with SAC and TD3. The PK agents also run
with the recipe less its δu penalty (variant :data:`NO_RESIDUAL_PENALTY`), which measures how much of
a gap to SAC and TD3 that penalty makes, less the bound that keeps the squashed prior σ inside the box
(variant :data:`NO_PRIOR_BOUND`, ``Recipe.prior_within_exploration`` off), and less both the bound and
the δu penalty's weighting by the prior's slope (variant :data:`NO_LINEAR_REGION`, ``Recipe.linear_region``
off too: the recipe as rules 1–3 of :mod:`~pkpaper.experiments.recipe_selection` chose it). Both parts
were designed after this task had shown that recipe's gap, and rule 5 of the selection reads these runs,
so this task is a development task, not a held-out one. The PK agents also run with the recipe and ψ
frozen (variant :data:`FROZEN_PSI`), which asks whether ψ's training makes the recipe's remaining gap, and
with ψ frozen at the true value (variant :data:`FROZEN_TRUE_PSI`); and as printed without the prior's action
(variant :data:`NO_PRIOR`).

Trains each agent for 20 000 steps, 5 seeds, evaluated deterministically every 1 000 steps over 10
episodes. Seeds 3 and 4 were added after the first three had run, and before their own runs: over three
seeds the IQM trims no seed (it is the mean) and the interval is a bootstrap of three values. The
level test and its reading are unchanged.

Summary: ``pendulum_validation.csv``, one row per run: the algorithm, the variant (empty for the
recipe or a baseline, ``paper`` as printed, :data:`NO_RESIDUAL_PENALTY`, :data:`NO_PRIOR_BOUND`,
:data:`NO_LINEAR_REGION`, :data:`FROZEN_PSI`, :data:`FROZEN_TRUE_PSI`, :data:`NO_PRIOR`), the selection candidate whose recipe the run was trained with
(:func:`~pkpaper.experiments.recipe_selection.candidate_of` of the run's recorded recipe; empty for none), seed,
the evaluation return at step 0 and at each of :data:`REPORTED_STEPS`, for PK runs ψ at the last evaluation
(``psi_<name>``), and the run's wall time.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pandas as pd

from pkpaper.experiments import recipe_selection
from pkpaper.experiments.common import with_paper_variants
from pkpaper.paths import runs_folder
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.runner import Job, load_log
from pkpaper.tasks import TASKS

ENV = "Pendulum-v1"
ALGORITHMS = ("sac", "td3", "pk-sac", "pk-td3")
SEEDS = (0, 1, 2, 3, 4)
STEPS, EVAL_EVERY, EVAL_EPISODES = 20_000, 1000, 10
REPORTED_STEPS = (10_000, 15_000, 20_000)
QUICK_STEPS = 1000
NO_RESIDUAL_PENALTY = "no-residual-penalty"
"""The variant of the PK jobs with the recipe less its δu penalty."""
NO_PRIOR_BOUND = "no-prior-bound"
"""The variant of the PK jobs with the recipe less ``prior_within_exploration``."""
NO_LINEAR_REGION = "no-linear-region"
"""The variant of the PK jobs with the recipe less ``linear_region`` and ``prior_within_exploration``."""
FROZEN_PSI = "frozen-psi"
"""The variant of the PK jobs with the recipe and ψ kept at its initial value (``Recipe.freeze_psi``: no step of
Adam, no fit). Added after the five-seed runs and before its own runs, with its question and reading: does ψ's
training make the recipe's gap to its base, seed by seed (:func:`pkpaper.claims.level_with_base`)? If the runs
with ψ frozen end below their base on at most 2 of the 5 seeds, it does; on 4 or 5, it does not, and the gap lies
in the prior's action or the PK actor itself; 3 of 5 tells neither."""
FROZEN_TRUE_PSI = "frozen-true-psi"
"""The variant of the PK jobs with the recipe and ψ frozen at the task's true value (``Job.initial_psi``). Added
after :data:`FROZEN_PSI`'s runs, and before its own, when the prior at ψ₀ was found not to stabilise the true
upright (:func:`pkpaper.claims.prior_stability`), so that freezing ψ at ψ₀ also froze a prior that lets the
pendulum fall where the δu penalty is whole. Its question and reading, per agent, by the paired difference to the
base (:func:`pkpaper.claims.level_with_base`): below the base on at most 2 of the 5 seeds, a frozen prior that
stabilises the upright ends level, and the recipe's gap with ψ trained lies in ψ's training or its start at ψ₀; on 4
or 5, with a mean difference nearer that of ψ trained than that of ψ frozen at ψ₀, ψ₀'s prior made the larger gap of
:data:`FROZEN_PSI`, and the recipe's gap lies in the (stabilising) prior's action or the PK actor itself; on 4 or 5,
nearer that of ψ frozen at ψ₀, freezing ψ makes that gap whatever its value; 3 of 5 tells neither."""
NO_PRIOR = "paper-no-prior"
"""The variant of the PK jobs as printed and without the prior's action (``Recipe.without_prior``): the residual
network alone, its mean's last layer initialised at zero, with the stock settings. Added after
:data:`FROZEN_TRUE_PSI`'s runs, and before its own, when ``tools/episode_gap.py`` had shown the PK agents' gaps,
as printed too, made of a few starts with one more swing than their base's. Its question and reading, per agent,
by the paired difference to the base (:func:`pkpaper.claims.level_with_base`): below the base on at most 2 of the
5 seeds, the prior's action makes the as-printed agent's gap; on 4 or 5, the PK actor without it does (its
zero-initialised last layer); 3 of 5 tells neither."""
VARIANTS = {NO_RESIDUAL_PENALTY: {"residual_penalty": 0.0}, NO_PRIOR_BOUND: {"prior_within_exploration": False},
            NO_LINEAR_REGION: {"linear_region": False, "prior_within_exploration": False},
            FROZEN_PSI: {"freeze_psi": True}, NO_PRIOR: {**PAPER_AS_PRINTED, "without_prior": True}}
"""The PK jobs' variants beside the recipe and as printed: their recipe overrides."""

PEER = {"sac": -157.0, "td3": -152.0}
"""Stable-Baselines3's mean return on Pendulum-v1 as rl-baselines3-zoo's benchmark table reports it
(its 20 000-step budget for both agents)."""


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(ENV, "td3", 0, QUICK_STEPS, eval_every=QUICK_STEPS, eval_episodes=1)]
    recipe = [Job(ENV, algo, seed, STEPS, eval_every=EVAL_EVERY, eval_episodes=EVAL_EPISODES)
              for algo in ALGORITHMS for seed in SEEDS]
    true_psi = dict(TASKS[ENV].true_psi)
    return (with_paper_variants(recipe)
            + [replace(job, config=config, variant=variant) for variant, config in VARIANTS.items()
               for job in recipe if job.is_pk]
            + [replace(job, config={"freeze_psi": True}, variant=FROZEN_TRUE_PSI, initial_psi=true_psi)
               for job in recipe if job.is_pk])


def summarise(out: Path, quick: bool) -> None:
    rows = []
    for job in jobs(quick):
        log = load_log(job, runs_folder(out))
        evals = log[log["kind"] == "eval"].set_index("step")["return"]
        reported = [0] + ([step for step in REPORTED_STEPS if step in evals.index] or [int(evals.index.max())])
        recipe = json.loads(job.stem(runs_folder(out)).with_suffix(".json").read_text()).get("recipe")
        final = log[log["kind"] == "eval"].iloc[-1]
        rows.append({"algo": job.algo, "variant": job.variant, "candidate": recipe_selection.candidate_of(recipe),
                     "seed": job.seed, **{f"eval_{step}": evals[step] for step in reported},
                     **{column: final[column] for column in log.columns if column.startswith("psi_")},
                     "wall_time_s": log["wall_time"].iloc[-1]})
    pd.DataFrame(rows).to_csv(Path(out) / "pendulum_validation.csv", index=False, float_format="%.6g")
