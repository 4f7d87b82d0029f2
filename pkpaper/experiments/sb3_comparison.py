"""Stable-Baselines3 with the PK recipe beside our agents: does :class:`pkpaper.sb3.PKSAC` match our PK-SAC?

A validation beyond the paper (``make studies``). On the continuous CartPole from the task's wrong ψ
(10 000 steps, evaluated every 500 steps over 5 episodes) and on the double pendulum with its widened
starts (5 000 steps, every 250 over 3), 5 seeds: SB3's SAC with its defaults (``sb3-sac``), SB3's SAC
with :class:`~pkpaper.sb3.PKSACPolicy` as printed (``pk-sb3-sac-paper``) and :class:`~pkpaper.sb3.PKSAC`
with the recipe (``pk-sb3-sac``). Our SAC and our PK-SAC with the recipe are the curve experiments'
runs (:mod:`~pkpaper.experiments.cartpole_curves`, :mod:`~pkpaper.experiments.idp_curves`, the same
evaluation settings and seeds), and on the double pendulum SB3's SAC is
:mod:`~pkpaper.experiments.sb3_baselines`'s (idp_curves' protocol for SAC, like ours), each read up to the
same budget, not retrained.

Summary: ``sb3_comparison.csv``, one row per run: env, agent (its run name), seed, the prior's
evaluation (step 0) return and balance rate, and the last evaluation within the budget: its step,
return and balance rate.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import cartpole_curves, idp_curves, sb3_baselines
from pkpaper.experiments.common import with_paper_variants
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log

SEEDS = (0, 1, 2, 3, 4)
STEPS = {CARTPOLE: 10_000, DOUBLE_PENDULUM: 5_000}
EVAL_EVERY = {CARTPOLE: 500, DOUBLE_PENDULUM: 250}
EVAL_EPISODES = {CARTPOLE: 5, DOUBLE_PENDULUM: 3}
OURS = {CARTPOLE: cartpole_curves, DOUBLE_PENDULUM: idp_curves}
"""The experiment whose runs of our SAC and PK-SAC this comparison reads."""
QUICK_STEPS = 600


def sb3_jobs(quick: bool) -> list[Job]:
    """The runs this comparison trains: SB3's SAC (on CartPole), PKSAC with the recipe and as printed."""
    if quick:
        return [Job(CARTPOLE, algo, 0, QUICK_STEPS, eval_every=300, eval_episodes=1) for algo in ("sb3-sac", "pk-sb3-sac")]
    return with_paper_variants([Job(env, algo, seed, STEPS[env], eval_every=EVAL_EVERY[env],
                                    eval_episodes=EVAL_EPISODES[env])
                                for env in STEPS for algo in ("sb3-sac", "pk-sb3-sac") for seed in SEEDS
                                if not (env == DOUBLE_PENDULUM and algo == "sb3-sac")])


def our_jobs(quick: bool) -> list[Job]:
    """The runs the comparison reads that other experiments train: our SAC's and PK-SAC's (the curve
    experiments'), and SB3's SAC's on the double pendulum (sb3_baselines')."""
    if quick:
        return []
    return ([job for env, module in OURS.items() for job in module.jobs(False)
             if job.algo in ("sac", "pk-sac") and not job.variant]
            + [job for job in sb3_baselines.jobs(False) if job.algo == "sb3-sac" and not job.variant])


def jobs(quick: bool) -> list[Job]:
    return sb3_jobs(quick) + our_jobs(quick)


def per_run(job: Job, out: Path, budget: int) -> dict:
    """One run's row of ``sb3_comparison.csv``: its prior and its last evaluation within `budget` steps."""
    evals = load_log(job, runs_folder(out)).query("kind == 'eval' and step <= @budget").sort_values("step")
    first, last = evals.iloc[0], evals.iloc[-1]
    return {"env": job.env_id, "agent": job.name, "seed": job.seed, "prior_return": first["return"],
            "prior_balance": first["completed"], "step": int(last["step"]), "return": last["return"],
            "balance": last["completed"]}


def summarise(out: Path, quick: bool) -> None:
    budget = {CARTPOLE: QUICK_STEPS} if quick else STEPS
    rows = [per_run(job, out, budget[job.env_id]) for job in jobs(quick)]
    pd.DataFrame(rows).to_csv(Path(out) / "sb3_comparison.csv", index=False, float_format="%.6g")
