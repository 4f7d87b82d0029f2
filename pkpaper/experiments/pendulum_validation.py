"""Validation on gymnasium's ``Pendulum-v1``, a task none of the package's settings were chosen on:
our SAC and TD3 (Spinning Up's defaults) beside the returns rl-baselines3-zoo reports for
Stable-Baselines3's, and PK-SAC and PK-TD3 (with the recipe and as printed) on a *weak* prior. The
task is a swing-up from uniformly random angles; the PK module's LQR, designed at the upright from
the wrong ψ of :data:`pkpaper.tasks.TASKS` (the README's quick start), balances near the top and
cannot swing up, so the residual must learn what the prior cannot do: the recipe's restoring forces
should not stop it, and the PK agents should end level with SAC and TD3. The PK agents also run
with the recipe less its δu penalty (variant :data:`NO_RESIDUAL_PENALTY`), which measures how much of
a gap to SAC and TD3 that penalty makes, and with the recipe whose δu penalty is weighted by the prior's
slope (variant :data:`LINEAR_REGION`, ``Recipe.linear_region``), a candidate rule for letting that
force go where the prior saturates, also with the prior's action bounded σ inside the box (variant
:data:`BOUNDED_PRIOR`, ``Recipe.prior_within_exploration``), so that TD3's gradient reaches δu where the
prior saturates. Both were designed after this task had shown the recipe's gap, so this task does not
test them as a held-out one.

Trains each agent for 20 000 steps, 3 seeds, evaluated deterministically every 1 000 steps over 10
episodes.

Summary: ``pendulum_validation.csv``, one row per run: the algorithm, the variant (empty for the
recipe or a baseline, ``paper`` as printed, :data:`NO_RESIDUAL_PENALTY`, :data:`LINEAR_REGION`, :data:`BOUNDED_PRIOR`), seed, the evaluation return at step 0 and at each of :data:`REPORTED_STEPS`, and the run's wall time.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from pkpaper.experiments.common import with_paper_variants
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log

ENV = "Pendulum-v1"
ALGORITHMS = ("sac", "td3", "pk-sac", "pk-td3")
SEEDS = (0, 1, 2)
STEPS, EVAL_EVERY, EVAL_EPISODES = 20_000, 1000, 10
REPORTED_STEPS = (10_000, 15_000, 20_000)
QUICK_STEPS = 1000
NO_RESIDUAL_PENALTY = "no-residual-penalty"
"""The variant of the PK jobs with the recipe less its δu penalty."""
LINEAR_REGION = "linear-region"
"""The variant of the PK jobs with the recipe and ``linear_region``."""
BOUNDED_PRIOR = "linear-region-bounded"
"""The variant of the PK jobs with the recipe, ``linear_region`` and ``prior_within_exploration``."""
VARIANTS = {NO_RESIDUAL_PENALTY: {"residual_penalty": 0.0}, LINEAR_REGION: {"linear_region": True},
            BOUNDED_PRIOR: {"linear_region": True, "prior_within_exploration": True}}
"""The PK jobs' variants beside the recipe and as printed: their recipe overrides."""

PEER = {"sac": -157.0, "td3": -152.0}
"""Stable-Baselines3's mean return on Pendulum-v1 as rl-baselines3-zoo's benchmark table reports it
(its 20 000-step budget for both agents)."""


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(ENV, "td3", 0, QUICK_STEPS, eval_every=QUICK_STEPS, eval_episodes=1)]
    recipe = [Job(ENV, algo, seed, STEPS, eval_every=EVAL_EVERY, eval_episodes=EVAL_EPISODES)
              for algo in ALGORITHMS for seed in SEEDS]
    return with_paper_variants(recipe) + [replace(job, config=config, variant=variant)
                                          for variant, config in VARIANTS.items() for job in recipe if job.is_pk]


def summarise(out: Path, quick: bool) -> None:
    rows = []
    for job in jobs(quick):
        log = load_log(job, runs_folder(out))
        evals = log[log["kind"] == "eval"].set_index("step")["return"]
        reported = [0] + ([step for step in REPORTED_STEPS if step in evals.index] or [int(evals.index.max())])
        rows.append({"algo": job.algo, "variant": job.variant, "seed": job.seed, **{f"eval_{step}": evals[step] for step in reported},
                     "wall_time_s": log["wall_time"].iloc[-1]})
    pd.DataFrame(rows).to_csv(Path(out) / "pendulum_validation.csv", index=False, float_format="%.6g")
