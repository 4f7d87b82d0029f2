"""Which of the recipe's weak-prior parts moves the held-out Mecanum result: PK-SAC on the Mecanum track with
the recipe less ``Recipe.prior_within_exploration`` and less it and ``Recipe.linear_region`` together.

A study beyond the paper (``make studies``). The recipe's setting was chosen on CartPole, the double pendulum and
Pendulum-v1 (:mod:`~pkpaper.experiments.recipe_selection`); its last two parts were added for Pendulum-v1's weak
prior. :mod:`~pkpaper.experiments.mecanum_tracking` runs the Mecanum task once with that setting. This study
measures whether those two parts explain what it gives there. It chooses nothing: the recipe stays as chosen, and
the task stays held out. The variants are :mod:`~pkpaper.experiments.pendulum_validation`'s (its
:data:`~pkpaper.experiments.pendulum_validation.NO_PRIOR_BOUND` and
:data:`~pkpaper.experiments.pendulum_validation.NO_LINEAR_REGION`, the latter the recipe as rules 1–3 of the
selection chose it). The budget, seeds, training configuration and zero-shot evaluation on ``"real"`` are the
tracking experiment's.

Summary: ``mecanum_parts.csv``, the episodes of :func:`~pkpaper.experiments.mecanum_tracking.tracking` for
these runs (policy: the job name; the nominal LQR's too, as in ``mecanum_tracking.csv``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from pkpaper.experiments import mecanum_tracking, pendulum_validation
from pkpaper.runner import Job

VARIANTS = {name: pendulum_validation.VARIANTS[name]
            for name in (pendulum_validation.NO_PRIOR_BOUND, pendulum_validation.NO_LINEAR_REGION)}
"""Variant → the recipe overrides that remove the part(s)."""


def jobs(quick: bool) -> list[Job]:
    recipe = [job for job in mecanum_tracking.jobs(quick) if job.algo == "pk-sac" and not job.variant]
    return [replace(job, config={**job.config, **config}, variant=variant) for variant, config in VARIANTS.items()
            for job in recipe]


def summarise(out: Path, quick: bool) -> None:
    episodes, _ = mecanum_tracking.tracking(jobs(quick), out)
    episodes.to_csv(Path(out) / "mecanum_parts.csv", index=False, float_format="%.6g")
