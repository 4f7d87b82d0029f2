"""Why the double pendulum's tip-mass prior costs more than no control although it balances: per
episode of the model-knowledge study's prior evaluation (``pkpaper.experiments.model_knowledge``,
20 episodes from seed 10 000), the return split into the reward's distance, velocity and fall-charge terms, the
balance, and how often the action changes sign from one step to the next. Usage::

    python benchmarks/tip_mass_prior.py

prints the table for the tip-mass model's LQR on the true ψ, squashed by tanh as the PK actors
apply it, and the same for the task's own model (exact ψ); writes
benchmarks/results/tip_mass_prior.csv. Deterministic (seeded episodes).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments.model_knowledge import EVAL_SEED, LQR_EPISODES, structural_condition
from pkpaper.lqr import LQRPolicy
from pkpaper.tasks import TASKS

RESULTS = Path(__file__).resolve().parent / "results" / "tip_mass_prior.csv"


def episode(policy: LQRPolicy, env: gym.Env, seed: int) -> dict:
    obs, _ = env.reset(seed=seed)
    distance = velocity = fall = 0.0
    actions, terminated, truncated = [], False, False
    while not (terminated or truncated):
        action = policy(obs)
        actions.append(float(action[0]))
        obs, _, terminated, truncated, info = env.step(action)
        distance += info["distance_penalty"]
        velocity += info["velocity_penalty"]
        fall += info["fall_charge"]
    signs = np.sign(actions)
    return {"seed": seed, "steps": len(actions), "balanced": not terminated, "distance_term": distance,
            "velocity_term": velocity, "fall_charge": fall,
            "sign_changes_per_step": float(np.mean(signs[1:] != signs[:-1])) if len(actions) > 1 else 0.0,
            "mean_abs_action": float(np.mean(np.abs(actions)))}


def main() -> None:
    task = TASKS[DOUBLE_PENDULUM]
    tip_mass = structural_condition(DOUBLE_PENDULUM, "tip-mass")
    models = {"tip-mass": task.with_knowledge(tip_mass.model, tip_mass.initial_psi),
              "own (exact ψ)": task.with_knowledge("", dict(task.true_psi))}
    rows = []
    for name, model_task in models.items():
        policy = LQRPolicy(model_task.controller(), -1, 1, "tanh")
        env = gym.make(DOUBLE_PENDULUM, **model_task.env_kwargs)
        rows += [{"model": name, **episode(policy, env, EVAL_SEED + i)} for i in range(LQR_EPISODES)]
        env.close()
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.6g")
    summary = table.groupby("model", sort=False).agg(
        balanced=("balanced", "mean"), distance_term=("distance_term", "mean"), velocity_term=("velocity_term", "mean"),
        fall_charge=("fall_charge", "mean"), sign_changes_per_step=("sign_changes_per_step", "mean"),
        mean_abs_action=("mean_abs_action", "mean"))
    print(summary.to_string(float_format=lambda x: f"{x:.4g}"))


if __name__ == "__main__":
    main()
