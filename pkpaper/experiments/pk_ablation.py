"""Ablation of the PK training recipe (:mod:`pkpaper.recipe`) on the continuous CartPole.

PK-SAC, PK-TD3 and PK-PG from the wrong initial ψ of :data:`pkpaper.tasks.TASKS`, 5 seeds, under
the :data:`VARIANTS`: the paper as printed (the algorithms' stock settings), ψ only (δu held at
zero), δu only (ψ frozen), the recipe, and the recipe minus each of its three parts. Budgets:
5 000 steps for the off-policy agents (evaluated every 250), 40 000 (ten epochs) for PK-PG
(evaluated every epoch); 5 evaluation episodes.

Summary: ``pk_ablation.csv``, one row per run: variant, algorithm, seed, the prior's return (the
evaluation at step 0, before any update), the first step whose evaluation reaches 475 (NaN if
none), the minimum evaluation after step 0, the final and the mean evaluation return (the
normalised area under the curve is that mean over 500), and the calibrated exploration scale (a
fraction of a_max; NaN where the variant does not calibrate).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper.envs import CARTPOLE
from pkpaper.paths import runs_folder
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.runner import Job, load_log
from pkpaper.stats import iqm_interval

VARIANTS = {
    "paper": PAPER_AS_PRINTED,
    "psi-only": {**PAPER_AS_PRINTED, "freeze_residual": True},
    "residual-only": {**PAPER_AS_PRINTED, "freeze_psi": True},
    "recipe": {},
    "recipe-no-residual-penalty": {"residual_penalty": 0.0},
    "recipe-no-psi-penalty": {"psi_penalty": 0.0},
    "recipe-no-calibration": {"calibrate_exploration": False},
}
"""Variant name → config overrides of the PK agents' defaults (which are the recipe)."""

LABELS = {"paper": "paper as printed", "psi-only": "ψ only", "residual-only": "δu only", "recipe": "recipe",
          "recipe-no-residual-penalty": "recipe − δu penalty", "recipe-no-psi-penalty": "recipe − ψ penalty",
          "recipe-no-calibration": "recipe − calibration"}
"""Display names of the variants."""

PREFIX = "ablation-"
"""Job variants are ``ablation-<variant>``, so that these runs live apart from the curves' (e.g.
``pk-sac-ablation-paper/`` beside ``cartpole_curves``' 20 000-step ``pk-sac-paper/``)."""

ALGORITHMS = ("pk-sac", "pk-td3", "pk-pg")
SEEDS = (0, 1, 2, 3, 4)
STEPS = {"pk-sac": 5_000, "pk-td3": 5_000, "pk-pg": 40_000}
EVAL_EVERY = {"pk-sac": 250, "pk-td3": 250, "pk-pg": 4_000}
THRESHOLD = 475
QUICK_VARIANTS, QUICK_ALGORITHMS, QUICK_STEPS = ("paper", "recipe"), ("pk-td3",), 1000


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(CARTPOLE, algo, 0, QUICK_STEPS, config=VARIANTS[variant], eval_every=500, eval_episodes=2,
                    variant=PREFIX + variant) for variant in QUICK_VARIANTS for algo in QUICK_ALGORITHMS]
    return [Job(CARTPOLE, algo, seed, STEPS[algo], config=config, eval_every=EVAL_EVERY[algo], eval_episodes=5,
                variant=PREFIX + variant) for variant, config in VARIANTS.items() for algo in ALGORITHMS for seed in SEEDS]


def per_run(job: Job, out: Path) -> dict:
    """One run's row of ``pk_ablation.csv``."""
    evals = load_log(job, runs_folder(out)).query("kind == 'eval'").sort_values("step")
    prior = float(evals["return"].iloc[0])
    reached = evals.loc[evals["return"] >= THRESHOLD, "step"]
    record = json.loads(job.stem(runs_folder(out)).with_suffix(".json").read_text())
    calibration = record.get("exploration_calibration")
    return {"variant": job.variant.removeprefix(PREFIX), "algo": job.algo, "seed": job.seed, "prior_return": prior,
            "steps_to_threshold": float(reached.iloc[0]) if len(reached) else np.nan,
            "min_return": float(evals["return"].iloc[1:].min()), "final_return": float(evals["return"].iloc[-1]),
            "mean_return": float(evals["return"].mean()),
            "exploration": calibration["fraction"] if calibration else np.nan}


def summarise(out: Path, quick: bool) -> None:
    table = pd.DataFrame([per_run(job, out) for job in jobs(quick)])
    table.to_csv(Path(out) / "pk_ablation.csv", index=False, float_format="%.6g")


def aggregate(table: pd.DataFrame) -> pd.DataFrame:
    """Per algorithm and variant, over seeds (``pk_ablation.csv`` rows): how many reached 475, the
    median steps to 475 among those, the IQM [95 % bootstrap interval] of the final return and of
    the minimum evaluation after step 0 relative to the prior's return, the IQM of the mean
    return, and the median calibrated exploration scale."""
    rows = []
    for (algo, variant), runs in table.groupby(["algo", "variant"], sort=False):
        final, ratio, mean = (iqm_interval(runs["final_return"]), iqm_interval(runs["min_return"] / runs["prior_return"]),
                              iqm_interval(runs["mean_return"]))
        rows.append({"algo": algo.upper(), "variant": LABELS[variant],
                     "reached 475": f"{int(runs['steps_to_threshold'].notna().sum())}/{len(runs)}",
                     "median steps to 475": runs["steps_to_threshold"].median(),
                     "final return": final[0], "final low": final[1], "final high": final[2],
                     "min / prior": ratio[0], "min / prior low": ratio[1], "min / prior high": ratio[2],
                     "mean return": mean[0], "exploration": runs["exploration"].median()})
    return pd.DataFrame(rows).set_index(["algo", "variant"])
