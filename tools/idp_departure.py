"""How far from the prior's actions a policy that balances the double pendulum's hard starts acts.

For seeds 0–4 of the stored Fig. 3b runs (``data/runs/pkpaper__InvertedDoublePendulumQuadratic-v0/``: PK-SAC and
PK-TD3 with the recipe and as printed), rolls out each run's final actor, deterministic, and the prior (the LQR on
ψ₀, squashed as the PK actors apply it: :class:`pkpaper.lqr.LQRPolicy` with ``"tanh"``), from the same
:data:`STARTS` evaluation starts of the run's seed (:func:`pkpaper.seeding.episode_seeds`; the first three are those
of its logged evaluations). Per episode it records whether each stayed up for the whole episode, whether the actor's
cart touched the rail, and the actor's departure from the prior: (a − a_prior(s)) / σ on the states s the actor
visits, σ the exploration scale that the run's seed calibrated with the recipe (``exploration_calibration`` of its
PK-TD3 run's JSON), as a root mean square over the episode and over its first :data:`EARLY` steps; and the direction
of that departure against the rail-aware LQR's (:data:`pkpaper.tasks.IDP_RAIL_AWARE` at the true ψ, the one
classical controller that balances Table I's starts, ``lqr_baselines.csv``) on the same states, as the cosine of the
two departures over the first :data:`EARLY` steps (1: the actor departs from the prior as the rail-aware LQR would).
The rail-aware LQR's own episodes from the same starts are recorded too, and whether the actor with δu removed, at the
ψ it learned (:meth:`~pkpaper.recipe.RecipeHooks.drop_residual`), stays up from each start: which of its two parts
carries a change in how often it balances.

Usage: ``python tools/idp_departure.py``; writes ``tools/results/idp_departure.csv`` and prints, per agent, how often
it balances the starts from which the prior falls and from which it stays up (whole, and with δu removed), its
median departure and the median cosine on each, and how often the rail-aware LQR and the prior balance the starts.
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
from pkpaper.tasks import IDP_RAIL_AWARE, TASKS

AGENTS = ("pk-sac", "pk-td3", "pk-sac-paper", "pk-td3-paper")
"""Run names of the Fig. 3b runs whose final actors are rolled out."""
STARTS = 20
"""Evaluation starts per seed."""
EARLY = 50
"""The first steps of an episode, over which the early departure is measured (the exact LQR's falls from these
starts come within 26 steps, ``lqr_baselines.csv``)."""
RESULTS = Path(__file__).parent / "results" / "idp_departure.csv"


def rollout(policy, env, start: int, prior: LQRPolicy | None = None, reference: LQRPolicy | None = None) -> dict:
    """One deterministic episode of `policy` from reset seed `start`; with `prior` and `reference`, the departures
    of its action and of the reference's from the prior's action on the states it visits (action units)."""
    obs, _ = env.reset(seed=start)
    departures, references, rail, fell, length, done = [], [], False, False, 0, False
    while not done:
        action = policy(obs)
        if prior is not None:
            departures.append(float(np.asarray(action, dtype=np.float64)[0] - prior(obs)[0]))
            references.append(float(reference(obs)[0] - prior(obs)[0]))
        obs, _, terminated, truncated, info = env.step(action)
        rail |= bool(info.get("rail_hit", False))
        fell |= bool(info.get("fallen", False))
        length, done = length + 1, terminated or truncated
    return {"balanced": not fell and length == env.spec.max_episode_steps, "rail": rail,
            "departures": np.asarray(departures), "references": np.asarray(references)}


def main() -> None:
    task = TASKS[DOUBLE_PENDULUM]
    jobs = {(job.name, job.seed): job for job in idp_curves.jobs(quick=False)}
    rows = []
    for seed in idp_curves.SEEDS:
        env = jobs[("pk-td3", seed)].make_env()
        prior = LQRPolicy(task.controller(), env.action_space.low, env.action_space.high, "tanh")
        rail_aware = LQRPolicy(IDP_RAIL_AWARE.controller(task.true_psi), env.action_space.low, env.action_space.high)
        record = json.loads(jobs[("pk-td3", seed)].stem(runs_folder(DATA)).with_suffix(".json").read_text())
        sigma = record["exploration_calibration"]["sigma"]
        starts = seeding.episode_seeds(seeding.EVALUATION, seed, STARTS)
        prior_balanced = [rollout(prior, env, start)["balanced"] for start in starts]
        rail_aware_balanced = [rollout(rail_aware, env, start)["balanced"] for start in starts]
        for name in AGENTS:
            agent, alone = (load_agent(jobs[(name, seed)], runs_folder(DATA)) for _ in range(2))
            alone.actor.drop_residual()
            for episode, start in enumerate(starts):
                result = rollout(lambda obs: agent.act(obs, deterministic=True), env, start, prior, rail_aware)
                psi_alone = rollout(lambda obs: alone.act(obs, deterministic=True), env, start)["balanced"]
                d, r = np.abs(result["departures"]) / sigma, result["references"][:EARLY]
                early = result["departures"][:EARLY]
                rows.append({"seed": seed, "agent": name, "episode": episode, "start": start, "sigma": sigma,
                             "prior_balanced": prior_balanced[episode],
                             "rail_aware_balanced": rail_aware_balanced[episode], "balanced": result["balanced"],
                             "learned_psi_balanced": psi_alone,
                             "rail": result["rail"], "departure_rms": float(np.sqrt(np.mean(d**2))),
                             "departure_rms_early": float(np.sqrt(np.mean(d[:EARLY] ** 2))),
                             "departure_max": float(d.max()),
                             "cosine_to_rail_aware": float(early @ r / (np.linalg.norm(early) * np.linalg.norm(r)))})
        env.close()
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4f")
    for name, runs in table.groupby("agent", sort=False):
        for prior_up, part in runs.groupby("prior_balanced"):
            print(f"{name}, starts the prior {'balances' if prior_up else 'falls from'} ({len(part)}): balanced "
                  f"{part['balanced'].mean():.0%} (with δu removed {part['learned_psi_balanced'].mean():.0%}), "
                  f"rail {part['rail'].mean():.0%}, median departure "
                  f"{part['departure_rms_early'].median():.2f} σ over the first {EARLY} steps, "
                  f"{part['departure_rms'].median():.2f} σ over the episode, median cosine to the rail-aware LQR's "
                  f"departure {part['cosine_to_rail_aware'].median():+.2f}")
    print(f"the rail-aware LQR balances {table.groupby(['seed', 'episode'])['rail_aware_balanced'].first().mean():.0%} "
          f"of the starts, the prior {table.groupby(['seed', 'episode'])['prior_balanced'].first().mean():.0%}")


if __name__ == "__main__":
    main()
