"""How many environment steps does the recipe's exploration calibration take before training?

A question asked after the artifacts' runs. The recipe's calibration (:func:`~pkpaper.recipe.calibrate_exploration`)
plays episodes of the prior, noiseless, with uniform-random actions and with each candidate σ, on copies of the
environment before the first training step. None of its transitions enters the agent's data, and no training step
counts it, so the curves' x-axes leave it out; on a robot those episodes would still have to be run.

This study trains nothing. For every run of the paper's artifacts (:data:`ARTIFACTS`) that calibrated (the PK agents
with the recipe), it rebuilds the run's agent and evaluation environment as its training began
(:func:`~pkpaper.runner.start_training`, which :func:`~pkpaper.runner.run` trains from) and calibrates it again, as
the training loop does. The calibration depends on the prior at ψ₀ and on the run's seed only: the environments'
starts and the noise are seeded apart from the global generators. A stored run whose recorded calibration the
recomputed one does not reproduce (its σ exactly, its references' and candidates' returns to :data:`RTOL`) is refused
with a message: its steps would not be its own.

Summary: ``calibration_cost.csv``, one row per run: env, algo (the job's name), seed, the chosen σ as a fraction of the
box's half-width ``fraction``, and ``steps``, the environment steps of all the calibration's episodes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper.agents.common import initial_exploration
from pkpaper.experiments import cartpole_curves, idp_curves, mecanum_tracking
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, start_training

ARTIFACTS = (cartpole_curves, idp_curves, mecanum_tracking)
"""The experiments whose runs are recalibrated (Table I's policies are the double pendulum curves' final actors)."""

RTOL = 1e-9
"""Relative tolerance on the recorded returns (the stored runs may come from another processor, whose last bits differ)."""


def jobs(quick: bool) -> list[Job]:
    return []


def calibration_of(job: Job) -> dict | None:
    """The exploration calibration `job`'s training starts with, recomputed: its agent and evaluation environment as its
    training starts (:func:`~pkpaper.runner.start_training`), calibrated from the run's seed
    (:func:`~pkpaper.agents.common.initial_exploration`); ``None`` for an agent that does not calibrate."""
    env, eval_env, agent, _ = start_training(job)
    try:
        return initial_exploration(agent, eval_env, job.seed)
    finally:
        env.close()
        eval_env.close()


def check_reproduced(recorded: dict, result: dict, run: str) -> None:
    """Raise ValueError unless `result` reproduces the `recorded` calibration of `run`: the same σ, the same candidates
    tried, and their returns and the references' to :data:`RTOL`."""
    returns = {str(k): v for k, v in result["returns"].items()}
    same = (recorded["fraction"] == result["fraction"] and list(recorded["returns"]) == list(returns)
            and np.allclose([recorded["prior_return"], recorded["random_return"], *recorded["returns"].values()],
                            [result["prior_return"], result["random_return"], *returns.values()], rtol=RTOL, atol=0))
    if not same:
        raise ValueError(f"{run}: the recomputed calibration (σ fraction {result['fraction']}, prior's return "
                         f"{result['prior_return']}) does not reproduce the stored run's (σ fraction "
                         f"{recorded['fraction']}, prior's return {recorded['prior_return']}): the run was made by other "
                         "code, so its calibration's steps are not measured here (rerun it)")


def calibration_rows(out: Path) -> list[dict]:
    """One row per artifact run under `out` whose record holds a calibration, checked by :func:`check_reproduced`."""
    rows = []
    unique = {job.stem(Path()): job for module in ARTIFACTS for job in module.jobs(quick=False) if job.is_pk}
    for job in sorted(unique.values(), key=lambda job: (job.env_id, job.name, job.seed)):
        record = job.stem(runs_folder(out)).with_suffix(".json")
        if not record.exists():
            raise FileNotFoundError(f"no stored run {record}: the study recalibrates the artifacts' runs (make reproduce)")
        recorded = json.loads(record.read_text()).get("exploration_calibration")
        if recorded is None:
            continue
        result = calibration_of(job)
        check_reproduced(recorded, result, str(record))
        rows.append({"env": job.env_id, "algo": job.name, "seed": job.seed, "fraction": result["fraction"],
                     "steps": result["steps"]})
    return rows


def summarise(out: Path, quick: bool) -> None:
    if quick:
        return
    pd.DataFrame(calibration_rows(out)).to_csv(Path(out) / "calibration_cost.csv", index=False, float_format="%.6g")
