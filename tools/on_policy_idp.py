"""Does an on-policy PK agent keep the double pendulum's prior and improve on it?

On the double pendulum the recipe's PK-SAC and PK-TD3 keep the prior but do not improve on it (docs/results.md), and
``tools/critic_direction.py`` finds their critics' per-state verdict on the move that pays (toward the rail-aware LQR)
no better than a coin's, while the environment, asked of the whole policy's change over many states at once
(``--line``), says the move pays at every step of the way. Its reading names a candidate it did not measure: a signal
that scores the policy's change over whole rollouts. The package's on-policy agents have one: PPO and VPG score each
action by its GAE-λ advantage, formed from the returns of the epoch's own rollouts (λ = 0.97, so mostly the observed
returns), and PPO takes its step only while the new policy stays close to the one that collected them.

The question, stated before these runs: with the recipe (the package's defaults), do PK-PPO and PK-PG keep the double
pendulum's prior (IQM balance rate over seeds never more than
:data:`~pkpaper.experiments.recipe_selection.BALANCE_SLACK` below the prior's, the selection's rule 1) and, by the end
of :data:`STEPS`, improve on it (IQM balance rate and return above the upper ends of the prior's 95 % intervals, the
claims table's test, :func:`~pkpaper.experiments.recipe_fit_region.improves`)? The same agents as printed
(:data:`~pkpaper.recipe.PAPER_AS_PRINTED`) run beside them, to tell the recipe's restoring forces from the algorithm.

Reading, per agent with the recipe:

* kept and improved: a signal formed from whole rollouts finds the improvement with the recipe's forces in place, so
  what stops PK-SAC and PK-TD3 lies in their critics' per-state signal, and the candidate earns a test inside them;
* kept, not improved: the on-policy signal does not find it either within the budget; if the agent as printed
  improves, the restoring forces hold it, else neither signal finds it at this budget;
* not kept: the on-policy step, too, takes the prior down with the recipe.

A second question, asked after those runs had kept the prior with the recipe and lost it as printed, neither improving:
which of the recipe's parts keeps the on-policy agents at the prior? :data:`PARTS_REMOVED` trains each agent with the
recipe less one part (its removal as :data:`~pkpaper.experiments.pk_ablation.VARIANTS` defines it): the δu penalty
(``no-residual-penalty``), and the exploration's calibration (``no-calibration``: the algorithm's own initial σ, many
times the calibrated one here, and δu measured in action units, the unit without a calibration). Reading, per agent
and part: kept and improved, that part holds the agent at the prior; kept, not improved, it is not what holds it; not
kept, it is what keeps the prior.

A third question, asked after the second's runs, in which PK-PPO less the calibration lost the prior and then, late in
its runs, rose above it: does the base algorithm, the same agent with its MLP actor and no prior (:data:`BASES`, PPO and
VPG), reach as much on the same budget? Reading: if PK-PPO less the calibration ends with an IQM balance rate above
the upper end of PPO's final 95 % interval, the prior (with the recipe's other parts) is what lets it get there within
the budget; if not, PPO gets there without a prior, and the prior only delays it by the steps it takes to lose it.

A fourth question, asked after the second's runs, beside the third: removing the calibration changes two things, the
exploration (the algorithm's own initial σ) and δu's unit in the penalty (action units instead of the calibrated σ).
Which of them lets PK-PPO rise above the prior? ``wide-exploration`` trains PK-PPO with the recipe exploring at
:data:`WIDE_EXPLORATION` times the calibrated σ (``exploration_scale``, its fraction of the box capped at 1), δu's unit
left at the calibrated σ. Reading: if it ends above the prior by the improvement test, the wider exploration finds the
improvement with the recipe's forces at their calibrated scale; if it keeps the prior and does not improve, the forces
at that scale hold it there, and the weaker penalty of the action unit is part of what let PK-PPO less the
calibration rise; if it loses the prior and does not improve, neither alone does it.

A fifth question, asked after the fourth's runs: in PK-PPO less the calibration's final actors, which part carries
the improvement, δu or the ψ it learned? Each of those runs' final actors plays
:data:`~pkpaper.experiments.idp_final_actors.EPISODES` episodes from its run's evaluation starts whole, with δu removed
at its learned ψ, and as the prior of step 0 (:func:`~pkpaper.experiments.idp_final_actors.actor_rows`;
``tools/results/on_policy_idp_parts.csv``). Reading, by the test of :func:`~pkpaper.experiments.idp_final_actors.reading`
applied to each part against the prior of step 0: if the whole actor improves on its prior and the actor with δu
removed does not, δu carries the improvement; if that part improves on the prior too, the learned ψ carries it, or a
share of it.

A sixth question, asked after the fifth's evaluation. Less the calibration, PK-PPO's deterministic evaluations fall
within its first epochs, while δu's rms grows to a fraction of the calibrated σ, the band of actions around the prior
that the calibration found it tolerates; PPO bounds each epoch's step by the KL divergence between the policies before
and after it (``target_kl``), and with a Gaussian of a fixed σ that bound allows a move of the mean in proportion to σ.
``no-calibration-small-kl`` trains PK-PPO less the calibration with ``target_kl`` scaled by the square of the
calibration's grid value 0.05 over PPO's own initial σ (:data:`SMALL_KL`), so that the KL allows the mean the move it
would allow a policy exploring at the calibrated σ (PPO's early stop comes after at least one step per epoch, so the
bound is looser than that). Reading: if it keeps the prior and improves on it by the end, the step's size in units of
the prior's tolerance is what lost the prior, and bounding it keeps the prior while the wide exploration and the
action-unit penalty find the improvement; if it keeps the prior without improving, the bound keeps it but the
improvement needs more than the budget at that rate; if it loses the prior, the step's size is not what loses it.

A seventh question, asked after the sixth's runs; it trains nothing and selects nothing: do PK-PPO less the
calibration's final actors, which rose far above the prior on the training starts, pass Table I's target, the paper's
cost table from both poles tilted outside the training starts (above the exact LQR on every row, falling in at most
half the episodes, :func:`~pkpaper.claims.table_one_test`)? Each final actor plays one episode from each of the cost
table's starts (:func:`~pkpaper.experiments.idp_cost_table.episodes`; ``tools/results/on_policy_idp_cost_table.csv``),
beside the exact LQR's stored episodes (``data/idp_cost_table.csv``) and, for reference, PK-PPO with the recipe's.
Reading: if it passes, the policy learned after losing the prior reaches the Table I claim that no PK agent of the
artifacts reaches; if not, its gain on the training starts does not carry to Table I's.

Setting: the development seeds :data:`~pkpaper.experiments.recipe_selection.SEEDS` (100–104, which the paper's
artifacts do not use), the task's widened starts and charged protocol, Spinning Up's on-policy defaults (4 000-step
epochs), a deterministic evaluation of :data:`EVAL_EPISODES` episodes after each epoch. On-policy agents step their
policy once per epoch, so the claims table's 5 000-step test has one update behind it here; the summary the script
prints gives the first evaluation at which each agent passes the improvement test, and how many do.

Usage: ``python tools/on_policy_idp.py [--out DIR] [--workers N]`` (about 90 minutes on 2 cores); the runs go to
DIR/runs (default ``scratch/on_policy_idp``; a rerun skips the finished ones), every evaluation to
``tools/results/on_policy_idp.csv``, the fifth question's rows to ``tools/results/on_policy_idp_parts.csv`` and the
seventh's to ``tools/results/on_policy_idp_cost_table.csv``.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import pandas as pd
import torch

from pkpaper.agents.ppo import PPOConfig
from pkpaper.claims import balance_course, cost_statistics, interval, markdown, share, table_one_test
from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_cost_table, idp_final_actors, pk_ablation, recipe_selection
from pkpaper.experiments.common import with_paper_variants
from pkpaper.experiments.recipe_fit_region import improves
from pkpaper.paths import DATA, ROOT, runs_folder
from pkpaper.runner import Job, load_log, sweep
from pkpaper.stats import iqm_interval

ALGORITHMS = ("pk-ppo", "pk-pg")
STEPS = 200_000
"""Environment steps per run: 50 of the on-policy agents' 4 000-step epochs."""
EVAL_EVERY = 4_000
"""Steps between evaluations: one per epoch."""
EVAL_EPISODES = 5
"""Episodes per evaluation, as in the recipe's selection."""
PARTS_REMOVED = ("residual-penalty", "calibration")
"""The recipe's parts the second question removes, one at a time (names of :data:`~pkpaper.experiments.pk_ablation.PARTS`)."""
BASES = ("ppo", "pg")
"""The base algorithms of the third question: the agents of :data:`ALGORITHMS` with the MLP actor."""
WIDE_EXPLORATION = 12.0
"""The fourth question's multiple of the calibrated σ: it takes the calibration's grid value 0.05 of the box, the σ
most of PK-PPO's first runs calibrated here, to about PPO's own initial σ, exp(−0.5) of the box."""
SMALL_KL = PPOConfig.target_kl * (0.05 / math.exp(-0.5)) ** 2
"""The sixth question's ``target_kl``: PPO's default scaled by (calibrated σ / PPO's initial σ)², the calibration's
grid value 0.05 of the box over exp(−0.5)."""
PARTS_OF = "pk-ppo-no-calibration"
"""The runs whose final actors the fifth question takes apart."""
RESULTS = Path(__file__).resolve().parent / "results" / "on_policy_idp.csv"
PARTS_RESULTS = RESULTS.with_name("on_policy_idp_parts.csv")
COST_TABLE_OF = ("pk-ppo-no-calibration", "pk-ppo")
"""The runs whose final actors the seventh question plays from the cost table's starts."""
COST_TABLE_RESULTS = RESULTS.with_name("on_policy_idp_cost_table.csv")
COLUMNS = ["algo", "seed", "step", "return", "length", "completed", "prior_rms", "residual_rms"]


def jobs() -> list[Job]:
    """Each on-policy PK agent with the recipe, then as printed, then with the recipe less each of
    :data:`PARTS_REMOVED`, then the base algorithms of :data:`BASES`, on every development seed; then PK-PPO
    exploring at :data:`WIDE_EXPLORATION` times the calibrated σ, and PK-PPO less the calibration at :data:`SMALL_KL`."""
    recipe, bases = ([Job(DOUBLE_PENDULUM, algo, seed, STEPS, eval_every=EVAL_EVERY, eval_episodes=EVAL_EPISODES)
                      for algo in algorithms for seed in recipe_selection.SEEDS] for algorithms in (ALGORITHMS, BASES))
    return with_paper_variants(recipe) + [replace(job, config=pk_ablation.VARIANTS[f"recipe-no-{part}"],
                                                  variant=f"no-{part}")
                                          for part in PARTS_REMOVED for job in recipe] + bases + [
        replace(job, config={"exploration_scale": WIDE_EXPLORATION}, variant="wide-exploration")
        for job in recipe if job.algo == "pk-ppo"] + [
        replace(job, config={**pk_ablation.VARIANTS["recipe-no-calibration"], "target_kl": SMALL_KL},
                variant="no-calibration-small-kl")
        for job in recipe if job.algo == "pk-ppo"]


def evaluations(todo: list[Job], out: Path) -> pd.DataFrame:
    """Every evaluation row of the runs of `todo` stored under `out`, with ψ's columns."""
    frames = [load_log(job, runs_folder(out)).query("kind == 'eval'") for job in todo]
    logs = pd.concat(frames, ignore_index=True)
    return logs[COLUMNS + [c for c in logs.columns if c.startswith("psi_")]]


def balance_interval(shares: pd.Series) -> str:
    """The IQM over seeds of balanced shares with its 95 % interval, as percentages."""
    return "{} [{}, {}]".format(*map(share, iqm_interval(shares)))


def summary(logs: pd.DataFrame) -> pd.DataFrame:
    """Per PK agent (run name): :func:`~pkpaper.claims.balance_course` and the evaluations at which the claims table's
    improvement test passes (the first and how many of them), over the seeds' IQM; per agent, PK or base, the final
    IQM balance rate and return with their 95 % intervals."""
    rows = {}
    for name, runs in logs.groupby("algo", sort=False):
        final = runs[runs["step"] == runs["step"].max()]
        ends = {"final balance [95 %]": balance_interval(final["completed"]),
                "final return [95 %]": interval(*iqm_interval(final["return"]))}
        if runs["prior_rms"].isna().all():
            rows[name] = ends
            continue
        passing = [step for step in sorted(runs["step"].unique()) if step > 0 and improves(runs, step)]
        rows[name] = {**balance_course(runs), "improves at the end": "yes" if improves(runs, runs["step"].max()) else "no",
                      "first step it improves": passing[0] if passing else "never",
                      "evaluations improving": f"{len(passing)}/{runs['step'].nunique() - 1}", **ends}
    return pd.DataFrame(rows).T


def parts(todo: list[Job], out: Path) -> pd.DataFrame:
    """The fifth question's rows: each final actor of the :data:`PARTS_OF` runs among `todo`, whole and taken apart."""
    return pd.DataFrame([row for job in todo if job.name == PARTS_OF for row in idp_final_actors.actor_rows(job, out)])


def parts_reading(rows: pd.DataFrame) -> dict[str, str]:
    """Per part of :func:`parts`' rows other than the prior of step 0, the IQM [95 %] over seeds of its share of
    balanced episodes and :func:`~pkpaper.experiments.idp_final_actors.reading`'s verdict on it against that prior."""
    initial = rows[rows["part"] == "initial"]
    verdicts = {}
    for part, runs in rows[rows["part"] != "initial"].groupby("part", sort=False):
        verdict = idp_final_actors.reading(pd.concat([runs.assign(part="final"), initial]))[PARTS_OF]
        verdicts[part] = f"{balance_interval(runs['completed'])}: {verdict}"
    verdicts["initial"] = balance_interval(initial["completed"])
    return verdicts


def cost_table_rows(todo: list[Job], out: Path) -> pd.DataFrame:
    """The seventh question's episodes: each final actor of the :data:`COST_TABLE_OF` runs among `todo` from each of
    the cost table's starts, the columns of ``idp_cost_table.csv``."""
    final, _ = idp_cost_table.agent_episodes([job for job in todo if job.name in COST_TABLE_OF], out)
    return pd.DataFrame(final)


def cost_table_reading(rows: pd.DataFrame) -> dict[str, str]:
    """Per run name of `rows`, Table I's target against the exact LQR's stored episodes (``data/idp_cost_table.csv``):
    the rows above it, and the share of episodes that fell."""
    stored = pd.read_csv(DATA / "idp_cost_table.csv")
    lqr = stored[stored["policy"] == idp_cost_table.LQR]
    statistics = cost_statistics(pd.concat([lqr, rows], ignore_index=True),
                                 {idp_cost_table.LQR: "LQR", **{name: name for name in rows["policy"].unique()}})
    verdicts = {}
    for name in rows["policy"].unique():
        passes, above, starts, fell = table_one_test(statistics, name)
        verdicts[name] = f"above the exact LQR on {above}/{starts} rows, fell in {fell:.0%}: " + (
            "passes" if passes else "does not pass")
    return verdicts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "scratch" / "on_policy_idp")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    todo = jobs()
    sweep(todo, runs_folder(args.out), workers=args.workers)
    logs = evaluations(todo, args.out)
    RESULTS.parent.mkdir(exist_ok=True)
    logs.to_csv(RESULTS, index=False, float_format="%.10g")
    print(markdown(summary(logs)))
    rows = parts(todo, args.out)
    rows.to_csv(PARTS_RESULTS, index=False, float_format="%.6g")
    print(parts_reading(rows))
    costs = cost_table_rows(todo, args.out)
    costs.to_csv(COST_TABLE_RESULTS, index=False, float_format="%.6g")
    print(cost_table_reading(costs))


if __name__ == "__main__":
    main()
