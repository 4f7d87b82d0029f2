"""The double pendulum's baselines beside a peer: do SAC and TD3 fail beyond 80 000 steps, as the paper says?

A validation beyond the paper (``make studies``; issue 24, item 5). The paper reports that SAC and TD3
(Spinning Up's) "consistently failed" on the double pendulum with training extended beyond 80 000
steps (§V-B, Fig. 3b); ours run with Spinning Up's defaults. This study runs
Stable-Baselines3's SAC and TD3 with their own defaults (``sb3-sac``, ``sb3-td3``) on the same
environment, starts, protocol and evaluation as :mod:`~pkpaper.experiments.idp_curves` (80 000 steps,
3 deterministic episodes every 2 000 steps), 5 seeds, beside our SAC and TD3 (that experiment's runs,
not retrained). Then it asks which of the settings in which SB3's SAC differs from Spinning Up's
separates them: SB3's SAC with one of them set to Spinning Up's value at a time (:data:`SETTINGS`), on
:data:`ABLATION_SEEDS` for :data:`ABLATION_STEPS`.

Summary: ``sb3_baselines.csv``, one row per run and evaluation: agent (its run name), setting (``""``
for an agent's defaults), seed, step, return and balance rate (``completed``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_curves
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log

SEEDS = (0, 1, 2, 3, 4)
ABLATION_SEEDS = (0, 1, 2)
"""Seeds of the setting ablation (three, for its budget)."""
STEPS = idp_curves.STEPS["sac"]
ABLATION_STEPS = 40_000
"""The setting ablation's budget: half of :data:`STEPS`, for its cost; the curves of the defaults' runs over
:data:`STEPS` show whether a separation within it is a separation at all."""
EVAL_EVERY = idp_curves.EVAL_EVERY["sac"]
EVAL_EPISODES = 3
SETTINGS = {
    "spinup-warmup": {"learning_starts": 10_000},
    "spinup-lr": {"learning_rate": 1e-3},
    "spinup-batch": {"batch_size": 100},
    "spinup-entropy": {"ent_coef": 0.2},
    "spinup-schedule": {"train_freq": 50, "gradient_steps": 50},
}
"""Setting name → SB3 SAC's arguments at Spinning Up's values (``spinup/algos/pytorch/sac/sac.py``):
10 000 steps of uniform random actions (Spinning Up's ``start_steps``; SB3's ``learning_starts`` also holds
back the updates until then, Spinning Up's ``update_after`` only until 1 000), learning rate 1e-3, batch
100, a fixed entropy coefficient α = 0.2, and 50 updates every 50 steps."""
QUICK_STEPS = 400


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(DOUBLE_PENDULUM, "sb3-td3", 0, QUICK_STEPS, eval_every=200, eval_episodes=1),
                Job(DOUBLE_PENDULUM, "sb3-sac", 0, QUICK_STEPS, config=SETTINGS["spinup-schedule"], eval_every=200,
                    eval_episodes=1, variant="spinup-schedule")]
    defaults = [Job(DOUBLE_PENDULUM, algo, seed, STEPS, eval_every=EVAL_EVERY, eval_episodes=EVAL_EPISODES)
                for algo in ("sb3-sac", "sb3-td3") for seed in SEEDS]
    ablation = [replace(defaults[0], seed=seed, steps=ABLATION_STEPS, config=config, variant=name)
                for name, config in SETTINGS.items() for seed in ABLATION_SEEDS]
    ours = [job for job in idp_curves.jobs(False) if job.algo in ("sac", "td3") and not job.variant]
    return defaults + ablation + ours


def summarise(out: Path, quick: bool) -> None:
    frames = []
    for job in jobs(quick):
        evals = load_log(job, runs_folder(out)).query("kind == 'eval'")
        frames.append(evals[["step", "return", "completed"]].assign(agent=job.algo, setting=job.variant, seed=job.seed))
    table = pd.concat(frames)[["agent", "setting", "seed", "step", "return", "completed"]]
    table.to_csv(Path(out) / "sb3_baselines.csv", index=False, float_format="%.6g")
