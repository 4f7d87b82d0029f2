"""Fig. 3 (left) of the paper: training curves on the continuous CartPole from the wrong initial ψ.

SAC, TD3, PG and their PK variants, 5 seeds, on ``pkpaper/CartPoleContinuous-v0``; the PK actors
start from the deliberately wrong ψ of :data:`pkpaper.tasks.TASKS`, on which the classical LQR
fails early (the paper's "values that render the system unstable under a classic LQR"). Budgets: 20 000 steps for the off-policy agents (SAC/TD3 keep Spinning Up's 10 000
random warm-up steps, PK agents none), 100 000 for the policy-gradient pair, whose epochs are
4 000 steps. Deterministic evaluation: 5 episodes every 500 steps (every epoch for PG). Each PK agent
runs with the recipe (:mod:`pkpaper.recipe`) and as printed (variant ``paper``).

Summary: ``cartpole_lqr.csv``, the LQR on the wrong ψ over 20 evaluation episodes (the figure's
horizontal reference line).
"""

from __future__ import annotations

from pathlib import Path

from pkpaper.envs import CARTPOLE
from pkpaper.experiments.common import with_paper_variants
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.runner import Job
from pkpaper.tasks import TASKS

ALGORITHMS = ("sac", "td3", "pg", "pk-sac", "pk-td3", "pk-pg")
SEEDS = (0, 1, 2, 3, 4)
STEPS = {"sac": 20_000, "td3": 20_000, "pk-sac": 20_000, "pk-td3": 20_000, "pg": 100_000, "pk-pg": 100_000}
QUICK_ALGORITHMS, QUICK_STEPS = ("pk-td3", "td3"), 1500
THRESHOLD = 475
"""Return counted as solved in the steps-to-threshold table (CartPole-v1's own threshold)."""
LQR_EPISODES = 20


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(CARTPOLE, algo, 0, QUICK_STEPS, eval_every=500, eval_episodes=2) for algo in QUICK_ALGORITHMS]
    return with_paper_variants([Job(CARTPOLE, algo, seed, STEPS[algo], eval_every=4000 if algo.endswith("pg") else 500,
                                    eval_episodes=5) for algo in ALGORITHMS for seed in SEEDS])


def summarise(out: Path, quick: bool) -> None:
    task = TASKS[CARTPOLE]
    lqr = evaluate(LQRPolicy(task.controller(), -1, 1), CARTPOLE, 2 if quick else LQR_EPISODES, seed=10_000)
    lqr.assign(policy="lqr-initial").to_csv(Path(out) / "cartpole_lqr.csv", index=False)
