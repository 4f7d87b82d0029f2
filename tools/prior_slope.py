"""How much of the time a stored PK run's prior acts inside its linear range: the measurement behind
``Recipe.linear_region``.

For seeds 0–2 of the stored PK-SAC and PK-TD3 runs with the recipe on CartPole, the double pendulum and
Pendulum-v1 (``data/runs/``), rolls out 5 episodes of (a) the initial prior with the run's calibrated
exploration noise (the states its first replay data hold) and (b) the run's final actor, deterministic,
and records over the visited states the mean slope 1 − tanh²(û/a_max) of the squashed prior, the share of
states where it is below ½ (|û| > 0.88 a_max), and the median |û|/a_max.

Usage: ``python tools/prior_slope.py`` (about a minute); writes ``tools/results/prior_slope.csv``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import cartpole_curves, idp_curves, pendulum_validation
from pkpaper.paths import DATA, runs_folder
from pkpaper.runner import build_agent, load_agent

EPISODES, MAX_STEPS = 5, 300
RESULTS = Path(__file__).parent / "results" / "prior_slope.csv"


def visited_priors(actor, env, noise: float, seed: int) -> np.ndarray:
    """|û|/a_max, the prior's pre-tanh mean, on each state the actor visits (pre-tanh noise of std `noise`),
    shape (states, action dimensions)."""
    rng = np.random.default_rng(seed)
    priors = []
    for episode in range(EPISODES):
        obs, _ = env.reset(seed=10_000 + episode)
        for _ in range(MAX_STEPS):
            with torch.no_grad():
                o = torch.as_tensor(obs, dtype=torch.float32)[None]
                prior = actor.prior(o).double() / actor.act_limit
                mean = prior + actor.residual(o).double()
            priors.append(prior.abs().numpy()[0])
            action = actor.act_limit * np.tanh(mean.numpy()[0] + noise * rng.standard_normal(mean.shape[1]))
            obs, _, terminated, truncated, _ = env.step(action.astype(env.action_space.dtype))
            if terminated or truncated:
                break
    return np.array(priors)


def main() -> None:
    torch.set_num_threads(1)
    jobs = cartpole_curves.jobs(False) + idp_curves.jobs(False) + pendulum_validation.jobs(False)
    rows = []
    for env_id in (CARTPOLE, DOUBLE_PENDULUM, pendulum_validation.ENV):
        for job in [j for j in jobs if j.env_id == env_id and j.algo in ("pk-sac", "pk-td3") and not j.variant and j.seed < 3]:
            record = json.loads(job.stem(runs_folder(DATA)).with_suffix(".json").read_text())
            noise = record["exploration_calibration"]["fraction"]
            env = job.make_env()
            initial, _ = build_agent(job, env)
            final = load_agent(job, runs_folder(DATA))
            for policy, agent, sigma in (("initial prior + calibrated noise", initial, noise), ("final actor", final, 0.0)):
                priors = visited_priors(agent.actor, env, sigma, job.seed)
                slopes = 1 - np.tanh(priors) ** 2
                rows.append({"env": env_id, "algo": job.algo, "seed": job.seed, "policy": policy, "states": len(priors),
                             "mean_slope": slopes.mean(), "share_below_half": float((slopes < 0.5).mean()),
                             "median_prior_over_amax": float(np.median(priors))})
            env.close()
    RESULTS.parent.mkdir(exist_ok=True)
    table = pd.DataFrame(rows)
    table.to_csv(RESULTS, index=False, float_format="%.4g")
    print(table.groupby(["env", "policy"])[["mean_slope", "share_below_half"]].agg(["min", "max"]).to_string())


if __name__ == "__main__":
    main()
