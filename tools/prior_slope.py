"""How much of the time a stored PK run's prior acts inside its linear range: the measurement behind
``Recipe.linear_region``.

For seeds 0–2 of the stored SAC, TD3, PK-SAC and PK-TD3 runs on CartPole, the double pendulum,
Pendulum-v1 and the Mecanum track (``data/runs/``; PK with the recipe, and on Pendulum-v1 also its variants;
the Mecanum task is held out from the recipe's selection, and measured here only), rolls out 5
episodes of the run's final actor, deterministic, and for the PK runs with the recipe also of the
initial prior with the run's calibrated exploration noise (pre-tanh; the states its first replay data
hold). Over the visited states it records the mean slope 1 − tanh² of the whole pre-tanh mean (the factor
through which every gradient of Q reaches a deterministic actor's output) and, for PK actors, the mean
slope 1 − tanh²(û/a_max) of the squashed prior (``Recipe.linear_region``'s weight), the share of states
where that is below ½ (|û| > 0.88 a_max), and the median |û|/a_max.

Usage: ``python tools/prior_slope.py``; writes ``tools/results/prior_slope.csv``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM, MECANUM
from pkpaper.experiments import cartpole_curves, idp_curves, mecanum_tracking, pendulum_validation
from pkpaper.paths import DATA, runs_folder
from pkpaper.runner import build_agent, load_agent

EPISODES, MAX_STEPS = 5, 300
RESULTS = Path(__file__).parent / "results" / "prior_slope.csv"


def visited(actor, env, noise: float, seed: int) -> tuple[np.ndarray | None, np.ndarray]:
    """On each state the actor visits (pre-tanh noise of std `noise`): the prior's pre-tanh mean û/a_max before
    any bound (``None`` for an actor without a prior) and the whole pre-tanh mean as the actor forms it, each
    (states, action dimensions)."""
    rng = np.random.default_rng(seed)
    priors, means = [], []
    for episode in range(EPISODES):
        obs, _ = env.reset(seed=10_000 + episode)
        for _ in range(MAX_STEPS):
            with torch.no_grad():
                o = torch.as_tensor(obs, dtype=torch.float32)[None]
                mean = actor.residual(o).double()
                if actor.prior is not None:
                    prior = actor.prior(o).double() / actor.act_limit
                    priors.append(prior.numpy()[0])
                    mean = mean + actor._bound_prior(prior)  # as the actor applies it
            means.append(mean.numpy()[0])
            action = actor.act_limit * np.tanh(means[-1] + noise * rng.standard_normal(mean.shape[1]))
            obs, _, terminated, truncated, _ = env.step(action.astype(env.action_space.dtype))
            if terminated or truncated:
                break
    return (np.array(priors) if priors else None), np.array(means)


def row(job, policy: str, prior: np.ndarray | None, mean: np.ndarray) -> dict:
    """The slopes 1 − tanh² of the prior's and of the whole mean on the visited states."""
    action_slope = 1 - np.tanh(mean) ** 2
    out = {"env": job.env_id, "run": job.name, "seed": job.seed, "policy": policy, "states": len(mean),
           "mean_action_slope": action_slope.mean()}
    if prior is not None:
        slope = 1 - np.tanh(prior) ** 2
        out.update({"mean_slope": slope.mean(), "share_below_half": float((slope < 0.5).mean()),
                    "median_prior_over_amax": float(np.median(np.abs(prior)))})
    return out


def main() -> None:
    torch.set_num_threads(1)
    jobs = cartpole_curves.jobs(False) + idp_curves.jobs(False) + pendulum_validation.jobs(False) + mecanum_tracking.jobs(False)
    rows = []
    for env_id in (CARTPOLE, DOUBLE_PENDULUM, pendulum_validation.ENV, MECANUM):
        chosen = [j for j in jobs if j.env_id == env_id and j.seed < 3 and j.algo in ("sac", "td3", "pk-sac", "pk-td3")
                  and (j.variant == "" or env_id == pendulum_validation.ENV)]
        for job in chosen:
            env = job.make_env()
            final = load_agent(job, runs_folder(DATA))
            rows.append(row(job, "final actor", *visited(final.actor, env, 0.0, job.seed)))
            if job.is_pk and not job.variant:
                record = json.loads(job.stem(runs_folder(DATA)).with_suffix(".json").read_text())
                initial, _ = build_agent(job, env)
                noise = record["exploration_calibration"]["fraction"]
                rows.append(row(job, "initial prior + calibrated noise", *visited(initial.actor, env, noise, job.seed)))
            env.close()
    RESULTS.parent.mkdir(exist_ok=True)
    table = pd.DataFrame(rows)
    table.to_csv(RESULTS, index=False, float_format="%.4g")
    print(table.groupby(["env", "run", "policy"])[["mean_action_slope", "mean_slope", "share_below_half"]]
          .agg(["min", "max"]).round(3).to_string())


if __name__ == "__main__":
    main()
