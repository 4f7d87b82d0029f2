"""Why the recipe's defaults passed the double pendulum's improvement test in the selection's first round and miss it
in its second, and whether they improve on the prior by 5 000 steps by more than the curves resolve.

The selection's first round (``recipe_selection``) saw its choice, ``fit-fastpsi-linear-bounded`` (the recipe's
defaults), keep the double pendulum's prior and rise above it by 5 000 steps on the development seeds 100–104, in
both agents (results.md, "Selection of the recipe's setting": the claims table's tests,
:func:`~pkpaper.claims.kept_and_improved`). Its second round (``recipe_refinement``) reran the same recipe as
``selected`` on the same seeds, budget and evaluation, on today's code, and it no longer rises above the prior. Between
the rounds two things changed: the evaluation starts (before ``5963a93`` a run seeded s evaluated from the reset seeds
s + 10 000 + e, so the five development seeds' 5 episodes shared 9 starts; :mod:`pkpaper.seeding` gives each run a
block of its own) and everything else (the training code, the calibration's and probes' starts).

The first question, stated before these runs: the second round's ``selected`` jobs of PK-SAC and PK-TD3 (double
pendulum, seeds 100–104) are retrained at HEAD to :data:`STEPS` steps (their evaluations checked against the stored
runs' first ones: ``same_as_stored``), and their prior (the actor after its exploration calibration, before any
update, as the step-0 evaluation plays it: ``prior_as_step_zero``) and their actor at :data:`STEPS` each play the old scheme's evaluation
starts. Reading, per agent, by the claims table's improvement test on those starts
(:func:`~pkpaper.experiments.recipe_fit_region.improves`: the IQM over seeds of the balance rate and of the return at
:data:`STEPS` above the upper ends of the prior's 95 % intervals):

* it passes: the evaluation starts make the difference between the rounds (today's policies pass on the old starts);
* it does not: the training does (on the old starts too, today's policies do not pass, where the first round's did).

``prior_as_round_one`` says whether today's prior scores on the old starts what the first round's step-0 evaluation
logged (``recipe_selection.csv``), i.e. whether the prior itself is the same.

The second question, stated before these runs too: does the recipe's actor at :data:`STEPS` balance more starts than
its prior when asked on many more of them than the curves' 5 per seed? The same priors and actors each play
:data:`MANY_EPISODES` episodes from the seed's own evaluation block (:func:`pkpaper.seeding.episode_seeds`; the first 5
are the curve's starts). Reading, per agent, by the same test with :data:`MANY_EPISODES` episodes per seed: it
passes: the recipe improves on its prior by :data:`STEPS` steps by more than the curves' evaluations resolve; it does
not: it does not improve on it detectably there either.

This tool trains nothing that is kept and selects nothing. Usage::

    python tools/selection_rounds.py [--workers 2]

writes ``tools/results/selection_rounds.csv`` (per agent, seed, scheme and actor: the episodes, the share balanced,
the mean return; with the two checks) and prints the readings.
"""

from __future__ import annotations

import argparse
import copy
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from pkpaper import seeding
from pkpaper.agents.common import evaluate_policy, initial_exploration
from pkpaper.agents.off_policy import train_off_policy
from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import recipe_fit_region, recipe_refinement, recipe_selection
from pkpaper.paths import DATA, runs_folder
from pkpaper.results import load_table
from pkpaper.runner import load_log, start_training

RESULTS = Path(__file__).resolve().parent / "results" / "selection_rounds.csv"
STEPS = recipe_selection.IMPROVEMENT_STEP
"""The budget of the improvement test, and the actor's retraining."""
MANY_EPISODES = 50
"""Episodes per seed of the second question."""
OLD_OFFSET = 10_000
"""The first round's evaluation seeds: run seed + this + episode (the scheme before ``5963a93``)."""
FIRST_ROUND_CHOICE = "fit-fastpsi-linear-bounded"
"""The first round's name of the recipe the second round reran as ``selected``."""


def jobs() -> list:
    """The second round's ``selected`` jobs of PK-SAC and PK-TD3 on the double pendulum."""
    return [job for job in recipe_refinement.jobs(quick=False)
            if job.env_id == DOUBLE_PENDULUM and job.variant == f"{recipe_refinement.PREFIX}selected"]


def schemes(job) -> dict[str, tuple[int, int]]:
    """Per scheme, the first reset seed and the number of episodes (:func:`evaluate_policy` resets seed, seed + 1, …)."""
    return {"old": (job.seed + OLD_OFFSET, job.eval_episodes),
            "new": (seeding.episode_seeds(seeding.EVALUATION, job.seed, 1).start, job.eval_episodes),
            "new, many": (seeding.episode_seeds(seeding.EVALUATION, job.seed, 1).start, MANY_EPISODES)}


def measure(job) -> list[dict]:
    """`job`'s prior and its actor at :data:`STEPS`, each on every scheme's starts."""
    torch.set_num_threads(1)
    env, eval_env, agent, _ = start_training(job)
    initial_exploration(agent, eval_env, job.seed)
    prior = copy.deepcopy(agent)
    env.close()
    eval_env.close()
    env, eval_env, agent, psi = start_training(job)
    log = train_off_policy(agent, env, eval_env, STEPS, seed=job.seed, eval_every=job.eval_every,
                           eval_episodes=job.eval_episodes, psi=psi, progress=False)
    ours = log[log["kind"] == "eval"].set_index("step")["return"]
    stored = load_log(job, runs_folder(DATA))
    theirs = stored[stored["kind"] == "eval"].set_index("step")["return"]
    same_as_stored = bool(np.array_equal(ours.values, theirs.loc[ours.index].values))
    rows = []
    for actor, policy in (("prior", prior), (f"at {STEPS}", agent)):
        for scheme, (first, episodes) in schemes(job).items():
            result = evaluate_policy(lambda obs: policy.act(obs, deterministic=True), eval_env, episodes, first)
            rows.append({"algo": job.algo, "seed": job.seed, "scheme": scheme, "actor": actor, "episodes": episodes,
                         "completed": result["completed"], "return": result["return"],
                         "same_as_stored": same_as_stored})
    (prior_new,) = [row["return"] for row in rows if row["actor"] == "prior" and row["scheme"] == "new"]
    for row in rows:
        row["prior_as_step_zero"] = bool(prior_new == ours.loc[0])
    env.close()
    eval_env.close()
    return rows


def prior_as_round_one(table: pd.DataFrame, first_round: pd.DataFrame) -> pd.Series:
    """Per (agent, seed): whether today's prior on the old starts scores the first round's step-0 evaluation of
    :data:`FIRST_ROUND_CHOICE` (share balanced exactly, mean return within a relative 1e-6)."""
    logged = first_round[(first_round["candidate"] == FIRST_ROUND_CHOICE) & (first_round["env"] == DOUBLE_PENDULUM)
                         & (first_round["step"] == 0)].set_index(["algo", "seed"])
    ours = table[(table["scheme"] == "old") & (table["actor"] == "prior")].set_index(["algo", "seed"])
    return pd.Series({key: bool(row["completed"] == logged.loc[key, "completed"]
                                and np.isclose(row["return"], logged.loc[key, "return"], rtol=1e-6, atol=0))
                      for key, row in ours.iterrows()}, name="prior_as_round_one")


def improves(table: pd.DataFrame, algo: str, scheme: str) -> bool:
    """The claims table's improvement test on `scheme`'s starts for `algo`: the actor at :data:`STEPS` against the
    prior (as step 0)."""
    rows = table[(table["algo"] == algo) & (table["scheme"] == scheme)]
    return recipe_fit_region.improves(rows.assign(step=np.where(rows["actor"] == "prior", 0, STEPS)), STEPS)


def readings(table: pd.DataFrame) -> dict[str, str]:
    """Per agent, the docstring's readings of both questions."""
    verdicts = {}
    for algo in sorted(set(table["algo"])):
        first = ("passes on the old starts: the evaluation starts make the difference between the rounds"
                 if improves(table, algo, "old") else
                 "does not pass on the old starts: the training makes the difference between the rounds")
        second = (f"passes with {MANY_EPISODES} episodes per seed: it improves on its prior by {STEPS} steps by more "
                  "than the curves resolve" if improves(table, algo, "new, many") else
                  f"does not pass with {MANY_EPISODES} episodes per seed: no detectable improvement by {STEPS} steps")
        verdicts[algo] = f"{first}; {second}"
    return verdicts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = [row for rows in tqdm(pool.map(measure, jobs()), total=len(jobs()), desc="runs") for row in rows]
    table = pd.DataFrame(rows)
    checks = prior_as_round_one(table, load_table("recipe_selection.csv", DATA))
    table = table.join(checks, on=["algo", "seed"])
    RESULTS.parent.mkdir(exist_ok=True)
    table.to_csv(RESULTS, index=False)
    print(table.to_string(index=False))
    for algo, verdict in readings(table).items():
        print(f"{algo}: {verdict}")


if __name__ == "__main__":
    main()
