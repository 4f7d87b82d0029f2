"""Training throughput: environment steps per second, updates included (one gradient update per
step, in phases of 50), for SAC, PK-SAC, TD3 and PK-TD3 on the continuous CartPole and the double
pendulum (the PK agents with the recipe, their default, and as printed: ``pk-sac-paper``,
``pk-td3-paper``, so that the PK module's cost and the recipe's separate); and, in the same
invocation, stable-baselines3's SAC with the same networks, batch, learning rate, α and update
ratio on the same environments. Ratios within one run are the result:
PK-SAC's and PK-TD3's time per step against SAC's and TD3's (target ≤ 1.2), and our SAC's steps/s
against SB3's (target ≥ 1.0). The BLAS kernel and OpenBLAS variables are recorded.

Each measurement runs the training loop for WARMUP steps and for WARMUP + STEPS steps from the same
seed and divides STEPS by the difference of the two wall times, so set-up, the step-0 evaluation and
the buffer's warm-up cancel out. One torch thread. Usage::

    python benchmarks/agent_bench.py [--steps 2000]

writes benchmarks/results/agents.csv.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd
import torch

from pkpaper.agents import seed_everything
from pkpaper.agents.off_policy import train_off_policy
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.runner import Job, numerics, build_agent

RESULTS = Path(__file__).resolve().parent / "results" / "agents.csv"
WARMUP = 500
# no random warm-up and updates from the start, so every measured step acts with the policy and updates
LOOP = {"start_steps": 0, "update_after": 100, "update_every": 50}


def ours(env_id: str, algo: str, steps: int) -> float:
    """Steps per second of `algo`; ``<pk-algo>-paper`` is the PK agent as printed (without the recipe)."""
    as_printed = algo.endswith("-paper")
    config = {**LOOP, **PAPER_AS_PRINTED} if as_printed else LOOP

    def timed(total: int) -> float:
        job = Job(env_id, algo.removesuffix("-paper"), 0, total, config=config)
        seed_everything(0)
        env, eval_env = job.make_env(), job.make_env()
        agent, _ = build_agent(job, env)
        start = time.perf_counter()
        train_off_policy(agent, env, eval_env, total, seed=0, eval_every=10**9, eval_episodes=1, progress=False)
        return time.perf_counter() - start
    return steps / (timed(WARMUP + steps) - timed(WARMUP))


def stable_baselines(env_id: str, steps: int) -> float:
    from stable_baselines3 import SAC as SB3SAC

    def timed(total: int) -> float:
        job = Job(env_id, "sac", 0, total)
        model = SB3SAC("MlpPolicy", job.make_env(), learning_rate=1e-3, buffer_size=1_000_000, batch_size=100,
                       tau=0.005, gamma=0.99, train_freq=LOOP["update_every"], gradient_steps=LOOP["update_every"],
                       learning_starts=LOOP["update_after"], ent_coef=0.2, policy_kwargs={"net_arch": [256, 256]},
                       device="cpu", seed=0)
        start = time.perf_counter()
        model.learn(total)
        return time.perf_counter() - start
    return steps / (timed(WARMUP + steps) - timed(WARMUP))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for env_id in (CARTPOLE, DOUBLE_PENDULUM):
        for algo in ("sac", "pk-sac", "pk-sac-paper", "td3", "pk-td3", "pk-td3-paper"):
            rows.append({"env": env_id, "agent": algo, "steps_per_second": ours(env_id, algo, args.steps)})
        rows.append({"env": env_id, "agent": "sb3-sac", "steps_per_second": stable_baselines(env_id, args.steps)})
    table = pd.DataFrame(rows)
    speed = table.set_index(["env", "agent"])["steps_per_second"]
    base = {"pk-sac": "sac", "pk-sac-paper": "sac", "pk-td3": "td3", "pk-td3-paper": "td3"}
    table["time_per_step_vs_base"] = [speed[(env, base[agent])] / s if agent in base else None
                                      for env, agent, s in zip(table["env"], table["agent"], table["steps_per_second"])]
    table["our_sac_vs_sb3_sac"] = [speed[(env, "sac")] / speed[(env, "sb3-sac")] if agent == "sac" else None
                                   for env, agent in zip(table["env"], table["agent"])]
    table = table.assign(**numerics(), torch_threads=torch.get_num_threads())
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.3f")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.2f}"))


if __name__ == "__main__":
    main()
