"""§V-B of the paper: sim-to-"real" path tracking with a slipping Mecanum robot (Fig. 5–6, Table III).

SAC and PK-SAC train on the ``"sim"`` configuration of ``pkpaper/MecanumTrack-v0`` for 20 000 steps
(100 episodes), 5 seeds; PK-SAC starts from the nominal unicycle (a_v = a_ω = 1) with its
gain-scheduled LQR prior, with the recipe (:mod:`pkpaper.recipe`) and
as printed (variant ``paper``). The final deterministic policies are then evaluated with no fine-tuning
on the ``"real"`` configuration — a harder plant none of them has seen (there is no physical robot
here) — from the upper (0, +1) and lower (0, −1) starts, with the nominal LQR beside them. Every
policy faces the same plant draw (the evaluation environment is reset with seed
:data:`EVAL_SEED`).

Summaries:

* ``mecanum_tracking.csv`` — policy (:data:`LQR` or the agent's job name), seed, start, tracking cost (Σ c over the episode, without the
  termination penalty), episode length, whether it terminated;
* ``mecanum_trajectories.csv`` — per step of those episodes: true pose, commanded (v, ω), the
  action increments (δv, δω) in physical units, and the step cost.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd

from pkpaper.envs import MECANUM
from pkpaper.envs.mecanum import DV_MAX, DW_MAX, STARTS
from pkpaper.experiments.common import with_paper_variants
from pkpaper.lqr import LQRPolicy
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_agent
from pkpaper.tasks import TASKS

ALGORITHMS = ("sac", "pk-sac")
SEEDS = (0, 1, 2, 3, 4)
STEPS = 20_000
QUICK_ALGORITHMS, QUICK_STEPS = ("pk-sac",), 1000
EVAL_CONFIG, EVAL_SEED = "real", 1000
PAPER = pd.DataFrame({"PK-SAC": [126.27, 72.55], "SAC": [173.68, 120.72]}, index=["upper", "lower"])
"""The paper's tracking errors on the real robot (accumulated cost; lower is better)."""


LQR = "lqr"
"""The ``policy`` name of the nominal LQR in the summaries (the agents': their job names)."""


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(MECANUM, algo, 0, QUICK_STEPS, eval_every=500, eval_episodes=1) for algo in QUICK_ALGORITHMS]
    return with_paper_variants([Job(MECANUM, algo, seed, STEPS, eval_every=2000, eval_episodes=5)
                                for algo in ALGORITHMS for seed in SEEDS])


LABELS = {LQR: "LQR", **{job.name: job.label for job in jobs(quick=False)}}
"""Display name of each ``policy`` of the summaries."""


def rollout(policy, start: str, config: str = EVAL_CONFIG, seed: int = EVAL_SEED) -> pd.DataFrame:
    """One episode of `policy` from `start`; one row per step (true pose, commands, increments, cost)."""
    env = gym.make(MECANUM, config=config)
    obs, info = env.reset(seed=seed, options={"start": start})
    rows, done = [], False
    while not done:
        action = np.clip(np.asarray(policy(obs), dtype=np.float64), -1, 1)
        obs, _, terminated, truncated, info = env.step(action)
        x, y, theta = info["pose"]
        rows.append({"step": len(rows) + 1, "x": x, "y": y, "theta": theta, "v": obs[3], "omega": obs[4],
                     "dv": DV_MAX * action[0], "domega": DW_MAX * action[1], "cost": info["cost"],
                     "terminated": terminated})
        done = terminated or truncated
    env.close()
    return pd.DataFrame(rows)


def tracking(jobs_: list[Job], out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The nominal LQR's and each finished job's final deterministic policy's episode on the ``"real"``
    configuration from each start: one row per episode (policy, seed, start, cost, length, terminated) and one
    per step of them (pose, commands, increments, cost)."""
    policies = [(LQR, None, LQRPolicy(TASKS[MECANUM].controller(), -1, 1))]
    for job in jobs_:
        agent = load_agent(job, runs_folder(out))
        policies.append((job.name, job.seed, lambda obs, agent=agent: agent.act(obs, deterministic=True)))
    episodes, steps = [], []
    for name, seed, policy in policies:
        for start in STARTS:
            trajectory = rollout(policy, start).assign(policy=name, seed=seed, start=start)
            steps.append(trajectory)
            episodes.append({"policy": name, "seed": seed, "start": start, "cost": trajectory["cost"].sum(),
                             "length": len(trajectory), "terminated": bool(trajectory["terminated"].iloc[-1])})
    columns = ["policy", "seed", "start", "step", "x", "y", "theta", "v", "omega", "dv", "domega", "cost"]
    return pd.DataFrame(episodes), pd.concat(steps)[columns]


def summarise(out: Path, quick: bool) -> None:
    episodes, steps = tracking(jobs(quick), out)
    episodes.to_csv(Path(out) / "mecanum_tracking.csv", index=False, float_format="%.6g")
    steps.to_csv(Path(out) / "mecanum_trajectories.csv", index=False, float_format="%.6g")
