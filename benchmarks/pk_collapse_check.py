"""Why the stored double-pendulum PK policies fail: residual or ψ? For each stored PK-SAC and PK-TD3
run of ``idp_curves``, the final actor's diagnostics on 64 probe states (the run log's convention),
its learned ψ, and the deterministic return and balance rate over 10 widened starts of (a) the final
policy and (b) its prior alone, the LQR on the learned ψ with δu removed (a_max·tanh(û/a_max), the
heads' squashing with δu = 0). Usage::

    python benchmarks/pk_collapse_check.py

prints the table and writes benchmarks/results/pk_collapse_check.csv.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pkpaper.agents import evaluate_policy
from pkpaper.agents.common import PROBES
from pkpaper.experiments import idp_curves, runs_folder, DATA
from pkpaper.runner import load_agent

RESULTS = Path(__file__).resolve().parent / "results" / "pk_collapse_check.csv"
EPISODES, SEED = 10, 10_000


def main() -> None:
    rows = []
    for job in (j for j in idp_curves.jobs(quick=False) if j.is_pk):
        agent = load_agent(job, runs_folder(DATA))
        env = job.make_env()
        probes = torch.as_tensor(np.stack([env.reset(seed=job.seed + 20_000 + i)[0] for i in range(PROBES)]),
                                 dtype=torch.float32)
        policy = evaluate_policy(lambda o: agent.act(o, deterministic=True), env, EPISODES, SEED)
        prior = agent.actor.prior
        limit = float(env.action_space.high[0])
        with torch.no_grad():
            prior_only = evaluate_policy(
                lambda o: limit * np.tanh(prior(torch.as_tensor(o, dtype=torch.float32)).numpy() / limit), env, EPISODES, SEED)
        rows.append({"algo": job.name, "seed": job.seed, **agent.diagnostics(probes), **prior.model.psi(),
                     "policy_return": policy["return"], "policy_balanced": policy["completed"],
                     "prior_only_return": prior_only["return"], "prior_only_balanced": prior_only["completed"]})
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.4g")
    with pd.option_context("display.width", 250):
        print(table.to_string(index=False, float_format=lambda x: f"{x:.3g}"))


if __name__ == "__main__":
    main()
