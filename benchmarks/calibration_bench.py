"""What the recipe's exploration calibration costs, as a share of a 5 000-step run.

For PK-SAC and PK-TD3 on each task, with the recipe's defaults: the wall time of the calibration
(:func:`pkpaper.agents.common.initial_exploration`, which the training loop runs once before
training) and the time per training step of the same agent (acting and updating, measured by
``agent_bench.py``'s loop over ``--steps`` steps after a warm-up). The share is calibration / (calibration +
5 000 steps). Where the time goes: the environment steps the calibration took (its result's ``steps``), and, from a
second calibration of the same agent whose policy is timed per call (the policy ``initial_exploration`` hands it), the
policy's calls and seconds; the rest of that calibration's time per environment step is the environment's and the
calibration's own loop (the noise, the clipping). Usage::

    python benchmarks/calibration_bench.py [--steps 1000]

writes benchmarks/results/calibration.csv.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd
import torch

from pkpaper.agents import seed_everything
from pkpaper.agents.common import initial_exploration
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM, MECANUM
from pkpaper.runner import Job, build_agent, numerics

sys.path.insert(0, str(Path(__file__).resolve().parent))
from agent_bench import ours  # noqa: E402  (the training loop's steps per second, calibration cancelled out)

RESULTS = Path(__file__).resolve().parent / "results" / "calibration.csv"
RUN_STEPS = 5000


def _agent(env_id: str, algo: str):
    job = Job(env_id, algo, 0, 10)
    seed_everything(0)
    agent, _ = build_agent(job, job.make_env())
    return agent, job


def calibration_s(env_id: str, algo: str) -> tuple[float, float]:
    """Wall time of one calibration and the σ it chose (fraction of a_max)."""
    agent, job = _agent(env_id, algo)
    eval_env = job.make_env()
    start = time.perf_counter()
    result = initial_exploration(agent, eval_env, job.seed)
    return time.perf_counter() - start, result["fraction"]


def calibration_split(env_id: str, algo: str) -> dict:
    """One calibration of a new agent with its policy timed per call: its wall time, environment steps, and the policy's
    calls and seconds."""
    agent, job = _agent(env_id, algo)
    policy = agent.actor.initial_policy() or (lambda obs: agent.act(obs, deterministic=True))
    calls = []

    def timed(obs):
        start = time.perf_counter()
        action = policy(obs)
        calls.append(time.perf_counter() - start)
        return action
    start = time.perf_counter()
    result = agent.actor.calibrate_exploration(timed, job.make_env(), job.seed)
    return {"split_calibration_s": time.perf_counter() - start, "env_steps": result["steps"],
            "policy_calls": len(calls), "policy_s": sum(calls)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for env_id in (CARTPOLE, DOUBLE_PENDULUM, MECANUM):
        for algo in ("pk-sac", "pk-td3"):
            seconds, fraction = calibration_s(env_id, algo)
            per_step = 1e3 / ours(env_id, algo, args.steps)
            rows.append({"env": env_id, "algo": algo, "calibration_s": seconds, "sigma_fraction": fraction,
                         "step_ms": per_step, "share_of_5000_step_run": seconds / (seconds + RUN_STEPS * per_step / 1e3),
                         **calibration_split(env_id, algo)})
            print(rows[-1])
    table = pd.DataFrame(rows).assign(**numerics(), torch_threads=torch.get_num_threads())
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4f")
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
