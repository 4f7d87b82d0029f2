"""Stable-Baselines3's SAC with its default MLP policy against SB3's SAC with the PK policy of
``pkpaper.sb3`` on the continuous CartPole from the wrong initial ψ, beside this package's own SAC
and PK-SAC runs stored in ``data/``.

Both SB3 agents use SB3's SAC defaults unchanged (learning_starts=100, batch 256, one update per
step, automatic entropy coefficient); 5 seeds, STEPS steps, deterministic evaluation of 5 episodes
every EVAL_EVERY steps from the seeds our own runs evaluate on (seed + 10 000 onwards). Each
finished (agent, seed) run is saved at once under ``scratch/sb3_cartpole/`` and skipped by a rerun.
Usage::

    python benchmarks/sb3_cartpole.py [--workers 2]

writes benchmarks/results/sb3_cartpole.csv: per agent and evaluation step, the IQM of the return
over seeds with its 95 % bootstrap interval (``pkpaper.results.iqm``).
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import gymnasium as gym
import pandas as pd
import torch

from pkpaper.plotting import ROOT

RESULTS = Path(__file__).resolve().parent / "results" / "sb3_cartpole.csv"
RUNS = ROOT / "scratch" / "sb3_cartpole"
SEEDS, STEPS, EVAL_EVERY, EVAL_EPISODES = (0, 1, 2, 3, 4), 10_000, 1000, 5
AGENTS = ("sb3-sac", "sb3-pk-sac")


def train(agent: str, seed: int) -> Path:
    """One SB3 run; its evaluation log is written to RUNS/<agent>_seed<S>.csv at the end."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    from pkpaper.agents import evaluate_policy
    from pkpaper.envs import CARTPOLE
    from pkpaper.sb3 import PKSACPolicy
    from pkpaper.tasks import TASKS

    path = RUNS / f"{agent}_seed{seed}.csv"
    if path.exists():
        return path
    torch.set_num_threads(1)
    env, eval_env = gym.make(CARTPOLE), gym.make(CARTPOLE)
    policy, kwargs = ("MlpPolicy", {}) if agent == "sb3-sac" else (PKSACPolicy, {"controller": TASKS[CARTPOLE].controller()})
    model = SAC(policy, env, policy_kwargs=kwargs, seed=seed, device="cpu")
    rows = []

    def evaluate(step: int) -> None:
        act = lambda obs: model.predict(obs, deterministic=True)[0]  # noqa: E731
        rows.append({"agent": agent, "seed": seed, "step": step, **evaluate_policy(act, eval_env, EVAL_EPISODES, seed + 10_000)})

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % EVAL_EVERY == 0:
                evaluate(self.num_timesteps)
            return True

    evaluate(0)
    model.learn(STEPS, callback=Evaluate())
    RUNS.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    pd.DataFrame(rows).to_csv(tmp, index=False)
    tmp.replace(path)
    return path


def ours() -> pd.DataFrame:
    """This package's stored SAC and PK-SAC CartPole evaluations at the same steps."""
    from pkpaper.experiments import cartpole_curves
    from pkpaper.results import load_runs

    jobs = [job for job in cartpole_curves.jobs(quick=False) if job.algo in ("sac", "pk-sac")]
    logs = load_runs(jobs)
    evals = logs[(logs["kind"] == "eval") & (logs["step"] % EVAL_EVERY == 0) & (logs["step"] <= STEPS)]
    return evals.rename(columns={"algo": "agent"}).assign(agent=lambda f: "pkpaper-" + f["agent"])[["agent", "seed", "step", "return"]]


def main() -> None:
    from pkpaper.results import iqm

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        paths = list(pool.map(train, *zip(*[(agent, seed) for agent in AGENTS for seed in SEEDS])))
    runs = pd.concat([pd.read_csv(p) for p in paths] + [ours()], ignore_index=True)
    rows = []
    for (agent, step), group in runs.groupby(["agent", "step"]):
        point, low, high = iqm(group["return"])
        rows.append({"agent": agent, "step": step, "seeds": len(group), "iqm": point, "ci_low": low, "ci_high": high})
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.2f")
    wide = table.assign(cell=table.apply(lambda r: f"{r.iqm:.0f} [{r.ci_low:.0f}, {r.ci_high:.0f}]", axis=1))
    print(wide.pivot(index="step", columns="agent", values="cell").to_string())


if __name__ == "__main__":
    main()
