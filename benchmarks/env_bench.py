"""Environment throughput (steps per second, single thread, random actions, resets included).

Usage: ``python benchmarks/env_bench.py [--steps N]``; writes benchmarks/results/envs.csv.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM, MECANUM

RESULTS = Path(__file__).resolve().parent / "results" / "envs.csv"
ENVIRONMENTS = [(CARTPOLE, {}), (DOUBLE_PENDULUM, {}), (MECANUM, {"config": "sim"}), (MECANUM, {"config": "real"})]


def steps_per_second(env_id: str, steps: int, **kwargs) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    table = pd.DataFrame([{"env": env_id, **kwargs, "steps_per_second": steps_per_second(env_id, args.steps, **kwargs)}
                          for env_id, kwargs in ENVIRONMENTS])
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.0f")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.0f}"))


if __name__ == "__main__":
    main()
