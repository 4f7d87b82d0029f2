"""What every experiment module shares: the :class:`Experiment` record and the as-printed twins of
PK jobs."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from pkpaper import seeding
from pkpaper.agents.common import evaluate_in_lockstep
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log


@dataclass(frozen=True)
class Experiment:
    """A named set of runs and the summary computed from them.

    Attributes:
        jobs: ``jobs(quick) -> list[Job]``.
        summarise: ``summarise(out, quick)`` writes the experiment's tables into `out` once its
            runs are finished.
    """

    jobs: Callable[[bool], list[Job]]
    summarise: Callable[[Path, bool], None]


PAPER_VARIANT = "paper"
"""The variant name of the PK runs as printed."""


def with_paper_variants(jobs: list[Job]) -> list[Job]:
    """`jobs` followed by each PK job's twin as printed (variant :data:`PAPER_VARIANT`,
    :data:`~pkpaper.recipe.PAPER_AS_PRINTED`)."""
    return jobs + [replace(job, config={**job.config, **PAPER_AS_PRINTED}, variant=PAPER_VARIANT)
                   for job in jobs if job.is_pk]


def final_actor_evaluation(agent, job: Job, episodes: int) -> dict:
    """`agent`'s deterministic policy over `episodes` episodes from `job`'s own evaluation starts
    (:data:`~pkpaper.seeding.EVALUATION`, so that the first ones are those of its run's evaluations), in lockstep on
    copies of `job`'s environment: the mean ``return`` and ``length`` and the share ``completed`` that balanced the
    whole horizon (:func:`~pkpaper.agents.common.evaluate_in_lockstep`)."""
    envs = [job.make_env() for _ in range(episodes)]
    try:
        first = seeding.episode_seeds(seeding.EVALUATION, job.seed, episodes).start
        result = evaluate_in_lockstep(lambda obs, running: agent.act(obs, deterministic=True), envs, first)
    finally:
        for env in envs:
            env.close()
    return {key: result[key] for key in ("return", "length", "completed")}


EVALUATION_COLUMNS = ["candidate", "env", "algo", "seed", "step", "return", "completed", "prior_rms", "residual_rms"]
"""The columns of a recipe study's evaluation summary (:func:`candidate_evaluations`)."""


def candidate_evaluations(jobs: list[Job], out: Path, prefix: str) -> pd.DataFrame:
    """Every evaluation row of `jobs`' runs stored under `out`, with the candidate (the job's variant less `prefix`),
    env, algo and seed, in the columns :data:`EVALUATION_COLUMNS`."""
    frames = [load_log(job, runs_folder(out)).query("kind == 'eval'")[EVALUATION_COLUMNS[4:]].assign(
        candidate=job.variant.removeprefix(prefix), env=job.env_id, algo=job.algo, seed=job.seed) for job in jobs]
    return pd.concat(frames)[EVALUATION_COLUMNS]
