"""Does a deployment guard let a PK agent keep the double pendulum's prior and improve on it?

On the double pendulum every setting so far either keeps the prior and does not improve on it, or improves on it after
losing it first (``docs/recipe.md``): PK-TD3 as printed falls to nothing within its first updates and balances more
often than its prior by the end of its 20 000 steps, and PK-PPO less the calibration does the same over many more
(``tools/on_policy_idp.py``). Both halves are there, in different policies of one run. A deployment guard
(:class:`~pkpaper.agents.guard.DeploymentGuard`, ``guard_every``) separates them: the agent trains as it would without
it, and the policy it deploys, the one its evaluations play and its run saves, changes from the prior only to a
snapshot of the trained actor that the agent's own test episodes find better (paired starts of the training
distribution, a one-sided signed-rank test at level 0.05, safe policy improvement after Thomas et al. 2015).

The question, stated before these runs: with a guard testing every :data:`GUARD_EVERY` steps, do PK-SAC and PK-TD3
keep the double pendulum's prior (the selection's rule 1: the IQM balance rate over seeds never more than
:data:`~pkpaper.experiments.recipe_selection.BALANCE_SLACK` below the prior's) and improve on it (the claims table's
test, :func:`~pkpaper.experiments.recipe_fit_region.improves`: IQM balance rate and return above the upper ends of the
prior's 95 % intervals) by 5 000 steps, and by the end of the artifact's 20 000? Three learners, each under the guard
(:data:`LEARNERS`): the recipe (the package's defaults), the recipe less its calibration (the algorithm's own
exploration and δu in units of a_max: the ablation's ``recipe-no-calibration``, whose agents lose the prior on the
double pendulum and solve CartPole), and the paper's stock settings (:data:`~pkpaper.recipe.PAPER_AS_PRINTED`). And on
CartPole, the other development task, on the selection's budget: does each reach 475 in every seed, and at which
median step? The guard's tests are interaction beyond the training steps; the summary gives their steps (median over
seeds) beside the training's.

Reading, per learner and agent on the double pendulum:

* kept and improved by 5 000 steps: the guard meets the claims table's double-pendulum targets with that learner;
* kept, improved by 20 000 only: the guard keeps the prior and delivers the learner's improvement, later than the
  claim's 5 000 steps;
* kept, not improved: the learner finds, within the budget, no policy the guard's test finds better than the prior;
* not kept: the test let a worse policy through at its level and number of episodes.

A second question, stated before the runs too; it trains nothing and selects nothing: do the guarded agents' final
deployed actors pass Table I's target (above the exact LQR on every row, falling in at most half the episodes,
:func:`~pkpaper.claims.table_one_test`)? Each plays one episode from each of the cost table's starts
(:func:`~pkpaper.experiments.idp_cost_table.agent_episodes`, ``tools/results/deployment_guard_cost_table.csv``), beside
the exact LQR's stored episodes.

A third question, asked after the first's runs had shown the guard keeping the prior in every run and deploying a
snapshot in few, late in their 20 000 steps: the package's on-policy loop runs the same guard, after an epoch's
update. Does PK-PPO less the calibration, which loses the prior within its first epochs and rises far above it over
200 000 steps (``tools/on_policy_idp.py``), keep the prior under the guard and improve on it by the end, testing after
every epoch (:data:`ON_POLICY`, ``guard-no-calibration``; the runs and protocol of ``on_policy_idp``'s, with the guard)?
Reading: kept and improved by the end: the guard delivers the on-policy learner's improvement with the prior kept
throughout, at that learner's budget; kept, not improved: its test does not find the learner's final policies better
than the prior from the training starts; not kept: the test let a worse policy through.

A fourth question, asked after the third's runs (and after an ad-hoc replay of seeds 100, 103 and 104 that this
stores), in which the guard deployed PK-PPO's learner in some seeds only,
where the unguarded runs' final evaluations balanced more often than the prior in more: what did the guard's last test
see? The unguarded runs' final learners (``on_policy_idp``'s runs, whose training the guard's runs repeat: where a
guarded run deployed its learner, its evaluation equals the unguarded run's at that step, checked by
:func:`same_as_unguarded`) and the prior each play the guard's last test's starts (``tools/results/deployment_guard_last_test.csv``),
their paired returns and lengths beside the test's p-value. Reading, per seed whose learner was not deployed: the
pairs in which one of the two falls and the other does not, against the pairs that both balance, show whether the
test lacked discordant pairs (few falls of the prior among its starts) or the learner lost them.

This tool selects nothing. A learner under the guard that meets the targets here becomes a candidate of the selection
(its rule stated before its runs, the Mecanum task held out), not the recipe.

Setting: the development seeds :data:`~pkpaper.experiments.recipe_selection.SEEDS` (100–104); the double pendulum's
widened starts and charged protocol for the artifact's 20 000 steps, CartPole from the task's wrong ψ for the
selection's 5 000; evaluations of the selection's 5 episodes every 500 steps (CartPole: 250).

Usage: ``python tools/deployment_guard.py [--out DIR] [--workers N]`` (about 80 minutes on 2 cores); the runs go to
DIR/runs (default ``scratch/deployment_guard``; a rerun skips the finished ones), every evaluation to
``tools/results/deployment_guard.csv``, the second question's episodes to
``tools/results/deployment_guard_cost_table.csv`` and the fourth's to ``tools/results/deployment_guard_last_test.csv``
(``--on-policy-out``: the folder of ``on_policy_idp``'s runs, default ``scratch/on_policy_idp``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import pandas as pd
import torch

import on_policy_idp
from on_policy_idp import cost_table_reading, summary
from pkpaper import seeding
from pkpaper.agents.common import evaluate_in_lockstep
from pkpaper.agents.guard import improvement_p_value
from pkpaper.claims import cartpole_outcomes, markdown
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import idp_cost_table, pk_ablation, recipe_selection
from pkpaper.experiments.recipe_fit_region import improves
from pkpaper.paths import ROOT, runs_folder
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.runner import Job, load_agent, load_log, start_training, sweep

GUARD_EVERY = 1_000
"""Steps between the guard's tests: Spinning Up's ``update_after``, so the first test follows the first update phase."""
LEARNERS = {"paper": PAPER_AS_PRINTED, "no-calibration": pk_ablation.VARIANTS["recipe-no-calibration"], "recipe": {}}
"""The trained agent's settings under the guard, by name (the run's variant is ``guard-<name>``)."""
LAST = "recipe"
"""The learner whose double-pendulum runs go last: the recipe keeps the prior without the guard, so its guarded runs
answer least of the question."""
STEPS = {DOUBLE_PENDULUM: 20_000, CARTPOLE: recipe_selection.STEPS[CARTPOLE]}
EVAL_EVERY = {DOUBLE_PENDULUM: 500, CARTPOLE: recipe_selection.EVAL_EVERY[CARTPOLE]}
ON_POLICY = "pk-ppo-no-calibration"
"""The third question's learner: ``on_policy_idp``'s runs of that name, with the guard after every epoch."""
ON_POLICY_VARIANT = "guard-no-calibration"
"""The variant of the third question's guarded runs."""
RESULTS = Path(__file__).resolve().parent / "results" / "deployment_guard.csv"
COST_TABLE_RESULTS = RESULTS.with_name("deployment_guard_cost_table.csv")
LAST_TEST_RESULTS = RESULTS.with_name("deployment_guard_last_test.csv")
COLUMNS = ["env", "algo", "seed", "kind", "step", "return", "length", "completed", "prior_rms", "residual_rms",
           "deployed_step", "guard_steps"]


def jobs() -> list[Job]:
    """Every learner of :data:`LEARNERS` under the guard, PK-SAC and PK-TD3, every development seed, in the order the
    question needs them: the double pendulum's runs but :data:`LAST`'s, CartPole's, then :data:`LAST`'s double-pendulum
    runs; then the third question's :data:`ON_POLICY` runs under the guard."""
    every = [Job(env, algo, seed, STEPS[env], config={**config, "guard_every": GUARD_EVERY},
                 eval_every=EVAL_EVERY[env], eval_episodes=recipe_selection.EVAL_EPISODES, variant=f"guard-{name}")
             for env in (DOUBLE_PENDULUM, CARTPOLE) for name, config in LEARNERS.items()
             for algo in recipe_selection.ALGORITHMS for seed in recipe_selection.SEEDS]
    last = [job for job in every if job.env_id == DOUBLE_PENDULUM and job.variant == f"guard-{LAST}"]
    on_policy = [replace(job, config={**job.config, "guard_every": job.hyperparameters().steps_per_epoch},
                         variant=ON_POLICY_VARIANT) for job in on_policy_idp.jobs() if job.name == ON_POLICY]
    return [job for job in every if job not in last] + last + on_policy


def pendulum_summary(logs: pd.DataFrame) -> pd.DataFrame:
    """The double pendulum's rows of `logs`: per run name, :func:`on_policy_idp.summary`'s columns, whether the claims
    table's improvement test passes at step 5 000, and the median over seeds of the guard's test steps by the end."""
    pendulum = logs[logs["env"] == DOUBLE_PENDULUM]
    table = summary(pendulum)
    for name, runs in pendulum.groupby("algo", sort=False):
        evaluated = recipe_selection.IMPROVEMENT_STEP in set(runs["step"])
        table.loc[name, "improves by 5 000"] = ("not evaluated" if not evaluated else
                                                "yes" if improves(runs, recipe_selection.IMPROVEMENT_STEP) else "no")
        table.loc[name, "guard's steps, median"] = runs.groupby("seed")["guard_steps"].max().median()
    return table


def cartpole_summary(logs: pd.DataFrame) -> pd.DataFrame:
    """CartPole's rows of `logs`: :func:`~pkpaper.claims.cartpole_outcomes` at the selection's threshold, and the
    median over seeds of the guard's test steps by the end."""
    cartpole = logs[logs["env"] == CARTPOLE]
    table = cartpole_outcomes(cartpole.assign(label=cartpole["algo"]), recipe_selection.THRESHOLD)
    table["guard's steps, median"] = cartpole.groupby(["algo", "seed"])["guard_steps"].max().groupby("algo").median()
    return table


def same_as_unguarded(logs: pd.DataFrame) -> tuple[int, int]:
    """Of the :data:`ON_POLICY` guarded runs' evaluations at which the deployed snapshot is the learner of that step
    (``deployed_step == step``, step 0 included), how many equal ``on_policy_idp``'s unguarded evaluations
    (``tools/results/on_policy_idp.csv``) in return and balance exactly, and how many there are."""
    guarded = logs[(logs["algo"] == f"pk-ppo-{ON_POLICY_VARIANT}") & (logs["deployed_step"] == logs["step"])]
    unguarded = pd.read_csv(on_policy_idp.RESULTS).query("algo == @ON_POLICY")
    pairs = guarded.merge(unguarded, on=["seed", "step"], suffixes=("", "_unguarded"))
    same = (pairs["return"] == pairs["return_unguarded"]) & (pairs["completed"] == pairs["completed_unguarded"])
    return int(same.sum()), len(guarded)


def last_test(on_policy_out: Path) -> pd.DataFrame:
    """The fourth question's rows: per development seed, the unguarded :data:`ON_POLICY` run's final learner (stored in
    `on_policy_out`) and the prior (the actor as built) from each start of the guard's last test after 200 000 steps,
    with the test's p-value on their paired returns."""
    rows = []
    for job in on_policy_idp.jobs():
        if job.name != ON_POLICY:
            continue
        learner = load_agent(job, runs_folder(on_policy_out))
        _, _, prior, _ = start_training(job)  # the guard's first deployed policy: the actor as built
        episodes = job.hyperparameters().guard_episodes
        envs = [job.make_env() for _ in range(episodes)]
        tests = job.steps // job.hyperparameters().steps_per_epoch
        first = seeding.episode_seeds(seeding.GUARD, job.seed, seeding.STRIDE)[(tests - 1) * episodes]
        played = {name: evaluate_in_lockstep(lambda obs, _, agent=agent: agent.act(obs, deterministic=True), envs, first)
                  for name, agent in (("learner", learner), ("prior", prior))}
        p_value = improvement_p_value(played["learner"]["returns"], played["prior"]["returns"])
        rows += [{"seed": job.seed, "start": first + i, "p_value": p_value,
                  **{f"{name}_{what}": played[name][f"{what}s"][i] for name in played for what in ("return", "length")}}
                 for i in range(episodes)]
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "scratch" / "deployment_guard")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--on-policy-out", type=Path, default=ROOT / "scratch" / "on_policy_idp",
                        help="on_policy_idp's --out, whose runs the fourth question replays")
    args = parser.parse_args()
    torch.set_num_threads(1)
    todo = jobs()
    sweep(todo, runs_folder(args.out), workers=args.workers)
    logs = pd.concat([load_log(job, runs_folder(args.out)).query("kind == 'eval'")[COLUMNS] for job in todo],
                     ignore_index=True)
    RESULTS.parent.mkdir(exist_ok=True)
    logs.to_csv(RESULTS, index=False, float_format="%.10g")
    print(markdown(pendulum_summary(logs)))
    print(markdown(cartpole_summary(logs)))
    final, _ = idp_cost_table.agent_episodes([job for job in todo if job.env_id == DOUBLE_PENDULUM], args.out)
    costs = pd.DataFrame(final)
    costs.to_csv(COST_TABLE_RESULTS, index=False, float_format="%.6g")
    print(cost_table_reading(costs))
    print("deployed evaluations equal to the unguarded run's, of those whose snapshot is the learner of that step: "
          "{} of {}".format(*same_as_unguarded(logs)))
    replay = last_test(args.on_policy_out)
    replay.to_csv(LAST_TEST_RESULTS, index=False, float_format="%.6g")
    print(markdown(replay))


if __name__ == "__main__":
    main()
