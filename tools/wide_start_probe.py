"""Do PK agents trained from wider double-pendulum starts balance Table I's starts? A probe, not a study.

Table I's starts tilt both poles by ``idp_cost_table.TILT`` (0.2 rad), outside the training starts'
U(±0.1) of ``pkpaper.tasks``, and the recipe's PK policies fall from them with the cart against the rail,
as the exact LQR does (``docs/results.md``). This trains PK-SAC and PK-TD3 with the recipe, seed 0,
20 000 steps, from starts whose joint positions are drawn from U(±:data:`POSITION_NOISE`) (velocities as
the task's), then runs the final actor from each of Table I's starts, as ``idp_cost_table`` does. It
records the training episodes, their falls, and each start's return, length, rail contacts and fall.

Usage: ``python tools/wide_start_probe.py [--out DIR]`` (about 10 minutes on 2 cores); writes
``tools/results/wide_start_probe.csv``; the runs go to DIR (default ``scratch/wide_start_probe``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import pandas as pd
import torch

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_cost_table
from pkpaper.paths import ROOT
from pkpaper.runner import Job, load_agent, load_log, sweep
from pkpaper.tasks import TASKS

POSITION_NOISE = 0.25
"""The training starts' position range (rad, and m for the cart): it covers Table I's tilt."""
RESULTS = Path(__file__).resolve().parent / "results" / "wide_start_probe.csv"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "scratch" / "wide_start_probe")
    args = parser.parse_args()
    torch.set_num_threads(1)
    wide = {**TASKS[DOUBLE_PENDULUM].env_kwargs, "position_noise": POSITION_NOISE}
    jobs = [Job(DOUBLE_PENDULUM, algo, 0, 20_000, eval_every=2_000, eval_episodes=3, env_kwargs=wide, variant="wide")
            for algo in ("pk-sac", "pk-td3")]
    sweep(jobs, args.out, workers=2)
    horizon = gym.spec(DOUBLE_PENDULUM).max_episode_steps
    rows = []
    for job in jobs:
        train = load_log(job, args.out).query("kind == 'train'")
        agent = load_agent(job, args.out)
        for row in idp_cost_table.episodes(lambda obs, agent=agent: agent.act(obs, deterministic=True), job.name,
                                           job.seed, TASKS[DOUBLE_PENDULUM].env_kwargs):
            rows.append({**row, "training_episodes": len(train), "training_falls": int((train["length"] < horizon).sum())})
    RESULTS.parent.mkdir(exist_ok=True)
    pd.DataFrame(rows).to_csv(RESULTS, index=False, float_format="%.6g")
    print(pd.DataFrame(rows).to_string(index=False))


if __name__ == "__main__":
    main()
