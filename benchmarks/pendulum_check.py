"""Correctness of SAC and TD3 against their peers: deterministic evaluation return on gymnasium's
Pendulum-v1 after 20 000 steps, 3 seeds (rl-baselines3-zoo: SAC −157, TD3 −152 at 20k steps).

Runs ``python -m pkpaper sweep`` into scratch/pendulum (resumable) and writes
benchmarks/results/pendulum.csv: the evaluation return at 10k, 15k and 20k steps per run.
"""

from pathlib import Path

import pandas as pd

from pkpaper.runner import Job, load_log, sweep

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "scratch" / "pendulum"


def main() -> None:
    jobs = [Job("Pendulum-v1", algo, seed, steps=20_000, eval_every=1000, eval_episodes=10)
            for algo in ("sac", "td3") for seed in (0, 1, 2)]
    sweep(jobs, OUT)
    rows = []
    for job in jobs:
        log = load_log(job, OUT)
        evals = log[log["kind"] == "eval"].set_index("step")["return"]
        rows.append({"algo": job.algo, "seed": job.seed, **{f"eval_{k // 1000}k": evals[k] for k in (10_000, 15_000, 20_000)},
                     "wall_time_s": log["wall_time"].iloc[-1]})
    table = pd.DataFrame(rows)
    table.to_csv(ROOT / "benchmarks" / "results" / "pendulum.csv", index=False, float_format="%.2f")
    print(table.to_string(index=False, float_format="%.1f"))


if __name__ == "__main__":
    main()
