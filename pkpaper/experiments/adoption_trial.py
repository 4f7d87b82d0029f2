"""The selection's second round's choice, ``fit-in-warmup``, trained on the paper's artifacts before it became the
recipe's defaults: the first group of the rerun that adopting it began.

The refinement's rule (:mod:`~pkpaper.experiments.recipe_refinement`) chose ``fit-in-warmup`` on 8 000-step runs of the
development tasks, and the choice replicated on fresh seeds (:mod:`~pkpaper.experiments.recipe_replication`). Commit
``26d7bdc`` made it the defaults, and the rerun of every stored run began with the paper's artifacts: the PK agents with
the recipe of :mod:`~pkpaper.experiments.cartpole_curves`, :mod:`~pkpaper.experiments.idp_curves` (20 000 steps) and
:mod:`~pkpaper.experiments.mecanum_tracking` (the held-out task), on their own budgets, seeds and evaluations. Those
runs are this study's: the same jobs with ``fit-in-warmup``'s whole recipe, under the variant :data:`VARIANT`
(``data/README.md``: they were trained as that commit's defaults, their JSON names the artifacts' job). What they gave
stopped the adoption (results.md, "Trial of the second round's choice on the paper's artifacts"), and the defaults
stayed the selected recipe (``recipe_refinement.ADOPTED``).

Summary: ``adoption_trial.csv``, every evaluation of the CartPole and double-pendulum runs (env, algo, seed, step,
return, balance rate ``completed``, the rms of the prior's action ``prior_rms`` and of δu ``residual_rms``); ``adoption_trial_mecanum.csv``, the
Mecanum runs' episodes on "real" as :func:`~pkpaper.experiments.mecanum_tracking.tracking` writes them.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from pkpaper.envs import MECANUM
from pkpaper.experiments import cartpole_curves, idp_curves, mecanum_tracking, recipe_refinement
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log

CANDIDATE = "fit-in-warmup"
VARIANT = f"trial-{CANDIDATE}"
"""The trial's runs' variant."""


def artifact_jobs(quick: bool) -> list[Job]:
    """The paper's artifacts' PK jobs with the recipe's defaults (no variant), whose budgets the trial repeats."""
    return [job for module in (cartpole_curves, idp_curves, mecanum_tracking) for job in module.jobs(quick)
            if job.is_pk and not job.variant]


def jobs(quick: bool) -> list[Job]:
    return [replace(job, config={**job.config, **recipe_refinement.CANDIDATES[CANDIDATE]}, variant=VARIANT)
            for job in artifact_jobs(quick)]


def summarise(out: Path, quick: bool) -> None:
    trial = jobs(quick)
    frames = [load_log(job, runs_folder(out)).query("kind == 'eval'")[["step", "return", "completed", "prior_rms", "residual_rms"]]
              .assign(env=job.env_id, algo=job.algo, seed=job.seed) for job in trial if job.env_id != MECANUM]
    pd.concat(frames)[["env", "algo", "seed", "step", "return", "completed", "prior_rms", "residual_rms"]].to_csv(
        Path(out) / "adoption_trial.csv", index=False, float_format="%.6g")
    episodes, _ = mecanum_tracking.tracking([job for job in trial if job.env_id == MECANUM], out)
    episodes.to_csv(Path(out) / "adoption_trial_mecanum.csv", index=False, float_format="%.6g")
