"""How far from the prior's actions a policy that balances the double pendulum's hard starts acts.

For seeds 0–4 of the stored Fig. 3b runs (``data/runs/pkpaper__InvertedDoublePendulumQuadratic-v0/``: PK-SAC and
PK-TD3 with the recipe and as printed), rolls out each run's final actor, deterministic, and the prior (the LQR on
ψ₀, squashed as the PK actors apply it: :class:`pkpaper.lqr.LQRPolicy` with ``"tanh"``), from the same
:data:`STARTS` evaluation starts of the run's seed (:func:`pkpaper.seeding.episode_seeds`; the first three are those
of its logged evaluations). Per episode it records whether each stayed up for the whole episode, whether the actor's
cart touched the rail, and the actor's departure from the prior: (a − a_prior(s)) / σ on the states s the actor
visits, σ the exploration scale that the run's seed calibrated with the recipe (``exploration_calibration`` of its
PK-TD3 run's JSON), as a root mean square over the episode and over its first :data:`EARLY` steps.

Usage: ``python tools/idp_departure.py``; writes ``tools/results/idp_departure.csv`` and prints, per agent, how often
it balances the starts from which the prior falls and from which it stays up, and its median departure on each.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper import seeding
from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_curves
from pkpaper.lqr import LQRPolicy
from pkpaper.paths import DATA, runs_folder
from pkpaper.runner import load_agent
from pkpaper.tasks import TASKS

AGENTS = ("pk-sac", "pk-td3", "pk-sac-paper", "pk-td3-paper")
"""Run names of the Fig. 3b runs whose final actors are rolled out."""
STARTS = 20
"""Evaluation starts per seed."""
EARLY = 50
"""The first steps of an episode, over which the early departure is measured (the exact LQR's falls from these
starts come within 26 steps, ``lqr_baselines.csv``)."""
RESULTS = Path(__file__).parent / "results" / "idp_departure.csv"


def rollout(policy, env, start: int, prior: LQRPolicy | None = None) -> dict:
    """One deterministic episode of `policy` from reset seed `start`; with `prior`, its departure from the prior's
    action on the visited states (in action units, divided by σ later)."""
    obs, _ = env.reset(seed=start)
    departures, rail, fell, length, done = [], False, False, 0, False
    while not done:
        action = policy(obs)
        if prior is not None:
            departures.append(float(np.abs(np.asarray(action, dtype=np.float64) - prior(obs)).max()))
        obs, _, terminated, truncated, info = env.step(action)
        rail |= bool(info.get("rail_hit", False))
        fell |= bool(info.get("fallen", False))
        length, done = length + 1, terminated or truncated
    return {"balanced": not fell and length == env.spec.max_episode_steps, "rail": rail,
            "departures": np.asarray(departures)}


def main() -> None:
    task = TASKS[DOUBLE_PENDULUM]
    jobs = {(job.name, job.seed): job for job in idp_curves.jobs(quick=False)}
    rows = []
    for seed in idp_curves.SEEDS:
        env = jobs[("pk-td3", seed)].make_env()
        prior = LQRPolicy(task.controller(), env.action_space.low, env.action_space.high, "tanh")
        record = json.loads(jobs[("pk-td3", seed)].stem(runs_folder(DATA)).with_suffix(".json").read_text())
        sigma = record["exploration_calibration"]["sigma"]
        starts = seeding.episode_seeds(seeding.EVALUATION, seed, STARTS)
        prior_balanced = [rollout(prior, env, start)["balanced"] for start in starts]
        for name in AGENTS:
            agent = load_agent(jobs[(name, seed)], runs_folder(DATA))
            for episode, start in enumerate(starts):
                result = rollout(lambda obs: agent.act(obs, deterministic=True), env, start, prior)
                d = result["departures"] / sigma
                rows.append({"seed": seed, "agent": name, "episode": episode, "start": start, "sigma": sigma,
                             "prior_balanced": prior_balanced[episode], "balanced": result["balanced"],
                             "rail": result["rail"], "departure_rms": float(np.sqrt(np.mean(d**2))),
                             "departure_rms_early": float(np.sqrt(np.mean(d[:EARLY] ** 2))),
                             "departure_max": float(d.max())})
        env.close()
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4f")
    for name, runs in table.groupby("agent", sort=False):
        for prior_up, part in runs.groupby("prior_balanced"):
            print(f"{name}, starts the prior {'balances' if prior_up else 'falls from'} ({len(part)}): balanced "
                  f"{part['balanced'].mean():.0%}, rail {part['rail'].mean():.0%}, median departure "
                  f"{part['departure_rms_early'].median():.2f} σ over the first {EARLY} steps, "
                  f"{part['departure_rms'].median():.2f} σ over the episode")


if __name__ == "__main__":
    main()
