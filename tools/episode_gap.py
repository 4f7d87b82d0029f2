"""Where the PK agents' gap to SAC and TD3 on Pendulum-v1 lies, episode by episode.

For seeds 0–4 of the stored Pendulum-v1 runs (``data/runs/Pendulum-v1/``: SAC, TD3, and PK-SAC and PK-TD3 with
the recipe, as printed, with ψ frozen at the true value, as printed without the prior, and with the recipe less
``prior_within_exploration`` or less its δu penalty), rolls out each run's final actor, deterministic, from
the run's own evaluation starts (:func:`pkpaper.seeding.episode_seeds`, the starts of its logged evaluations, so
that each episode's mean over the ten is the run's last evaluation return) and records per episode the start
(θ₀, θ̇₀), the return, the first step with |θ| < :data:`UPRIGHT` and how often the pendulum passes the bottom
(θ wraps through ±π). The runs of one seed share their starts, so each PK episode has its base algorithm's
episode from the same start beside it (``base_return``).

Usage: ``python tools/episode_gap.py``; writes ``tools/results/episode_gap.csv`` and prints, per PK agent, the
mean difference to its base per episode and the share of it from the episodes that differ by more than
:data:`SWING` (about a third of a swing-up's cost).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd

from pkpaper import seeding
from pkpaper.experiments import pendulum_validation
from pkpaper.paths import DATA, runs_folder
from pkpaper.runner import Job, load_agent
from pkpaper.tasks import TASKS

AGENTS = (("sac", ""), ("td3", ""),
          *((pk, variant) for variant in ("", "paper", pendulum_validation.FROZEN_TRUE_PSI, pendulum_validation.NO_PRIOR,
                                          pendulum_validation.NO_PRIOR_BOUND, pendulum_validation.NO_RESIDUAL_PENALTY)
            for pk in ("pk-sac", "pk-td3")))
UPRIGHT = 0.2
"""|θ| (rad) below which the pendulum counts as up."""
SWING = 50.0
"""An episode's return difference beyond which it counts as a different swing-up, not a finer balance."""
RESULTS = Path(__file__).parent / "results" / "episode_gap.csv"


def episodes(job: Job) -> list[dict]:
    """The final actor of `job` from its evaluation starts: one row per episode."""
    agent = load_agent(job, runs_folder(DATA))
    env = gym.make(job.env_id)
    rows = []
    for episode, start in enumerate(seeding.episode_seeds(seeding.EVALUATION, job.seed, job.eval_episodes)):
        obs, _ = env.reset(seed=start)
        theta0, theta_dot0 = float(np.arctan2(obs[1], obs[0])), float(obs[2])
        theta, total, up, passes, step, done = theta0, 0.0, None, 0, 0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs, deterministic=True))
            total += float(reward)
            new = float(np.arctan2(obs[1], obs[0]))
            passes += int(abs(new - theta) > np.pi)  # a jump of about 2π: θ wrapped through ±π, the bottom
            theta, step, done = new, step + 1, terminated or truncated
            if up is None and abs(theta) < UPRIGHT:
                up = step
        rows.append({"seed": job.seed, "agent": job.label, "algo": job.algo, "variant": job.variant,
                     "episode": episode, "theta0": theta0, "theta_dot0": theta_dot0,
                     "return": total, "up_step": up, "bottom_passes": passes})
    env.close()
    return rows


def main() -> None:
    rows = []
    for seed in pendulum_validation.SEEDS:
        for algo, variant in AGENTS:
            job = Job(pendulum_validation.ENV, algo, seed, pendulum_validation.STEPS, eval_every=pendulum_validation.EVAL_EVERY,
                      eval_episodes=pendulum_validation.EVAL_EPISODES, variant=variant,
                      initial_psi=(dict(TASKS[pendulum_validation.ENV].true_psi)
                                   if variant == pendulum_validation.FROZEN_TRUE_PSI else None))
            rows += episodes(job)
    table = pd.DataFrame(rows)
    base = table[table["variant"] == ""].set_index(["algo", "seed", "episode"])["return"]
    table["base_return"] = [base.get((algo.removeprefix("pk-"), seed, episode), np.nan)
                            for algo, seed, episode in zip(table["algo"], table["seed"], table["episode"])]
    RESULTS.parent.mkdir(exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4f")
    pk = table[table["algo"].str.startswith("pk-")].assign(difference=lambda t: t["return"] - t["base_return"])
    for agent, runs in pk.groupby("agent", sort=False):
        large = runs["difference"].abs() > SWING
        base_passes = table.loc[(table["algo"] == runs["algo"].iloc[0].removeprefix("pk-")) & (table["variant"] == ""),
                                "bottom_passes"].mean()
        carried = (f"carrying {runs.loc[large, 'difference'].sum() / runs['difference'].sum():.0%} of it" if large.any()
                   else "carrying none of it")
        print(f"{agent}: {runs['difference'].mean():+.1f} per episode; {int(large.sum())} of {len(runs)} episodes differ "
              f"by more than {SWING:.0f}, {carried}; bottom passes {runs['bottom_passes'].mean():.2f}, the base's "
              f"{base_passes:.2f}")


if __name__ == "__main__":
    main()
