"""Ablation of the PK training recipe (:mod:`pkpaper.recipe`) on the development tasks.

On the continuous CartPole from the wrong initial ψ of :data:`pkpaper.tasks.TASKS` (PK-SAC, PK-TD3
and PK-PG) and on the double pendulum with its widened starts (PK-SAC, PK-TD3), 5 seeds, under the
variants of :func:`variants`: the paper as printed (the algorithms' stock settings), ψ only (δu held
at zero), δu only (ψ frozen), the recipe, and the recipe minus each of its parts (:data:`PARTS`,
those the recipe's defaults switch on), and on the double pendulum the recipe with a weaker δu penalty
(:data:`PENALTY_WEAKENINGS`) and from wider training starts (:data:`WIDE_STARTS`). Budgets: CartPole 5 000 steps for the off-policy agents
(evaluated every 250), 40 000 (ten epochs) for PK-PG (evaluated every epoch); the double pendulum
8 000 steps (evaluated every 500); 5 evaluation episodes.

Summary: ``pk_ablation.csv``, one row per run: env, variant, algorithm, seed, the prior's return and
balance rate (the evaluation at step 0, before any update), the first step whose evaluation reaches
475 (CartPole; NaN if none or on the double pendulum), the minimum evaluation return and balance
rate after step 0, the final and the mean evaluation return, the final balance rate, and the
calibrated exploration scale (a fraction of a_max; NaN where the variant does not calibrate).
``pk_ablation_cost_table.csv``: the final policies of the :data:`COST_TABLE_VARIANTS` runs (the wider starts and the δu
penalty's strengths) from the cost table's starts, the columns of ``idp_cost_table.csv``;
``pk_ablation_cost_table_parts.csv``: the same policies taken apart, the columns of ``idp_cost_table_parts.csv``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import idp_cost_table
from pkpaper.paths import runs_folder
from pkpaper.recipe import PAPER_AS_PRINTED, Recipe
from pkpaper.runner import Job, load_log
from pkpaper.stats import iqm_interval
from pkpaper.tasks import TASKS

PARTS = {
    "residual-penalty": ("δu penalty", {"residual_penalty": 0.0}),
    "exploration-units": ("δu in σ units", {"residual_in_exploration_units": False}),
    "q-filter": ("Q-filter", {"q_filter": False}),
    "psi-penalty": ("ψ penalty", {"psi_penalty": 0.0}),
    "psi-region": ("trust region", {"action_radius": None}),
    "slow-psi": ("ψ's slow learning rate", {"psi_lr_scale": 1.0}),
    "psi-fit": ("ψ fit", {"psi_fit": False}),
    "linear-region": ("δu penalty × prior's slope", {"linear_region": False}),
    "prior-bound": ("prior σ inside the box", {"prior_within_exploration": False}),
    "trust": ("trust scaling", {"trust_scaled": False}),
    "warmup": ("critic warm-up", {"critic_warmup": 0}),
    "calibration": ("calibration", {"calibrate_exploration": False}),
}
"""Part name → (display name, the override that removes it from the recipe)."""

SQUASHED_ONLY = ("linear-region", "prior-bound")
"""Parts that act on a squashed actor only: PK-PG does not run their variants, which would repeat its recipe's."""


PENALTY_WEAKENINGS = (3, 10, 30, 100)
"""Divisors k of the δu penalty's β (``residual_penalty``) in the double pendulum's strength variants
``recipe-weaker-<k>`` (β/k), the rest of the recipe unchanged. Added after the artifacts' rerun, to ask of the double
pendulum's improvement target what the part ablation cannot: with the recipe its agents keep the prior and do not
rise above it; with the penalty removed, or measured in action units (``recipe-no-exploration-units``: a penalty
1/f² times weaker, f the calibrated exploration fraction), they collapse. Is there a strength between that
keeps and improves? Stated before their runs, the reading (:func:`pkpaper.claims.penalty_strength_reading`): a
strength *keeps* if the IQM balance rate over seeds at every evaluation after step 0 is at least the prior's − 0.1,
and *improves* if by step 5 000 the IQM return and balance rate lie above the prior's 95 % interval (the claims
table's tests). If some β does both for PK-SAC and PK-TD3, the recipe's β is what stands between it and the
paper's claim; if none does, keeping and improving do not meet along the penalty's strength within the double
pendulum's budget of :data:`STEPS`."""

WIDE_STARTS = "recipe-wide-starts"
"""The variant that trains the recipe from wider starts on the double pendulum: each joint's position drawn from
U(±``idp_cost_table.TILT``) instead of the task's narrower range, so that the cost table's tilted starts lie inside
the training distribution (:data:`WIDE_START_KWARGS`). Added after the strength variants, to test a hypothesis of issue #24
that nothing here had tested: the paper "broaden[s] the range of initial states ... to include configurations that are
difficult for LQR", ours trains from the task's narrower starts, and Table I's starts lie outside them. Stated before its runs, the reading
(:func:`pkpaper.claims.wide_starts_reading`): on its own starts, the keep and improve tests of the strength variants;
on the cost table's starts (``pk_ablation_cost_table.csv``), the Table I target's tests, above the exact LQR on every
row with at most half the episodes falling. If both agents pass the cost table's tests, the narrow training starts
are what kept the recipe from Table I's claim; if not, they are not enough."""

WIDE_START_KWARGS = {**TASKS[DOUBLE_PENDULUM].env_kwargs, "position_noise": idp_cost_table.TILT}
"""``gymnasium.make`` keywords of :data:`WIDE_STARTS`' runs: the task's, with the wider position range."""



def strength_variant(divisor: int) -> str:
    """The variant name of the δu penalty's β divided by `divisor`."""
    return f"recipe-weaker-{divisor}"


STRENGTH_LADDER = ("recipe", *(strength_variant(k) for k in PENALTY_WEAKENINGS), "recipe-no-exploration-units",
                   "recipe-no-residual-penalty")
"""The variants that differ from the recipe in the δu penalty's strength alone, strongest first: the recipe, its β
divided by each of :data:`PENALTY_WEAKENINGS`, δu in action units (β·f², f the calibrated exploration fraction) and
no penalty."""

REPLICATED = ("recipe", *(strength_variant(k) for k in (3, 10, 30)))
"""Strengths rerun for PK-SAC on the double pendulum on fresh seeds (:data:`REPLICATION_SEEDS`), each as the variant
``replicate-<strength>`` (:func:`replication_variant`). Added after the cost-table reading of the strengths
(:data:`COST_TABLE_VARIANTS`, results.md) on seeds 0–4, to ask of its one point of the ladder, ÷ 10 with ÷ 3 and
÷ 30 beside it: is what it found a property of the strength, or of those seeds? Stated before these runs, the reading (:func:`pkpaper.claims.replication_reading`): the same tests on
the fresh seeds (Table I's, from the cost table's starts; the keep test, on the training starts). If ÷ 10 passes both
again and ÷ 3 and ÷ 30 do not pass Table I, the point replicates; if ÷ 10 fails either test, the pass on seeds 0–4
does not replicate; if ÷ 10 passes and a neighbour passes Table I too, it replicates and is not a lone point. The
recipe (÷ 1) runs beside them as the fresh seeds' reference. Either way the recipe stays as its selection chose it."""

REPLICATION_SEEDS = (5, 6, 7, 8, 9)
"""The fresh seeds of :data:`REPLICATED`: no run of the ablation or of the curve experiments used them."""


def replication_variant(variant: str) -> str:
    """The variant name of `variant` (one of :data:`REPLICATED`) rerun on :data:`REPLICATION_SEEDS`."""
    return f"replicate-{variant}"


REPLICATIONS = tuple(replication_variant(v) for v in REPLICATED)
"""The variant names of the replications of :data:`REPLICATED`."""

COST_TABLE_VARIANTS = (*STRENGTH_LADDER, WIDE_STARTS, *REPLICATIONS)
"""The double pendulum's variants whose final actors the summary evaluates from the cost table's starts
(``pk_ablation_cost_table.csv``), whole and taken apart (``pk_ablation_cost_table_parts.csv``, the parts of
:data:`~pkpaper.experiments.idp_cost_table.PARTS`). :data:`WIDE_STARTS`, whose question is Table I's, came first; the
strength variants were added after all the ablation's runs had been trained, to ask of Table I's target what their reading
asks of the improvement target: does some strength of the δu penalty take the agents above the exact LQR on every
row without falling in more than half the episodes, and does their learned ψ or their δu do it? Its reading
(:func:`pkpaper.claims.penalty_cost_reading`) applies the Table I target's tests to each strength and agent; being
stated after the runs, it selects nothing: the recipe stays as its selection chose it."""

DOUBLE_PENDULUM_ONLY = (*(strength_variant(k) for k in PENALTY_WEAKENINGS), WIDE_STARTS, *REPLICATIONS)
"""Variants that run on the double pendulum only: its improvement target and its cost table are their questions."""


def variants(recipe: Recipe | None = None) -> dict[str, dict]:
    """Variant name → config overrides of the PK agents' defaults (which are the recipe): as printed,
    ψ only, δu only, the recipe, and ``recipe-no-<part>`` for every part of :data:`PARTS` that
    `recipe` (default: :class:`~pkpaper.recipe.Recipe`'s defaults) switches on."""
    recipe = recipe or Recipe()
    on = {name: removal for name, (_, removal) in PARTS.items()
          if any(getattr(recipe, field) != value for field, value in removal.items())}
    strengths = {strength_variant(k): {"residual_penalty": recipe.residual_penalty / k} for k in PENALTY_WEAKENINGS}
    return {"paper": PAPER_AS_PRINTED, "psi-only": {**PAPER_AS_PRINTED, "freeze_residual": True},
            "residual-only": {**PAPER_AS_PRINTED, "freeze_psi": True}, "recipe": {},
            **{f"recipe-no-{name}": removal for name, removal in on.items()},
            **strengths, WIDE_STARTS: {},
            **{replication_variant(v): {"recipe": {}, **strengths}[v] for v in REPLICATED}}


VARIANTS = variants()
"""The variants of the recipe's defaults."""

LABELS = {"paper": "paper as printed", "psi-only": "ψ only", "residual-only": "δu only", "recipe": "recipe",
          **{f"recipe-no-{name}": f"recipe − {label}" for name, (label, _) in PARTS.items()},
          **{strength_variant(k): f"recipe, δu penalty ÷ {k}" for k in PENALTY_WEAKENINGS},
          WIDE_STARTS: "recipe, wider training starts"}
LABELS.update({replication_variant(v): f"{LABELS[v]}, seeds {REPLICATION_SEEDS[0]}–{REPLICATION_SEEDS[-1]}"
               for v in REPLICATED})
"""Display names of the variants."""

PREFIX = "ablation-"
"""Job variants are ``ablation-<variant>``, so that these runs live apart from the curves' (e.g.
``pk-sac-ablation-paper/`` beside ``cartpole_curves``' 20 000-step ``pk-sac-paper/``)."""

ALGORITHMS = {CARTPOLE: ("pk-sac", "pk-td3", "pk-pg"), DOUBLE_PENDULUM: ("pk-sac", "pk-td3")}
SEEDS = (0, 1, 2, 3, 4)
STEPS = {(CARTPOLE, "pk-sac"): 5_000, (CARTPOLE, "pk-td3"): 5_000, (CARTPOLE, "pk-pg"): 40_000,
         (DOUBLE_PENDULUM, "pk-sac"): 8_000, (DOUBLE_PENDULUM, "pk-td3"): 8_000}
EVAL_EVERY = {(CARTPOLE, "pk-sac"): 250, (CARTPOLE, "pk-td3"): 250, (CARTPOLE, "pk-pg"): 4_000,
              (DOUBLE_PENDULUM, "pk-sac"): 500, (DOUBLE_PENDULUM, "pk-td3"): 500}
THRESHOLD = 475
"""CartPole's solved return (of 500)."""
QUICK_VARIANTS, QUICK_ALGORITHMS, QUICK_STEPS = ("paper", "recipe"), ("pk-td3",), 1000


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(CARTPOLE, algo, 0, QUICK_STEPS, config=VARIANTS[variant], eval_every=500, eval_episodes=2,
                    variant=PREFIX + variant) for variant in QUICK_VARIANTS for algo in QUICK_ALGORITHMS]
    return [Job(env, algo, seed, STEPS[env, algo], config=config, eval_every=EVAL_EVERY[env, algo], eval_episodes=5,
                env_kwargs=WIDE_START_KWARGS if variant == WIDE_STARTS else None, variant=PREFIX + variant)
            for env, algorithms in ALGORITHMS.items() for variant, config in VARIANTS.items() for algo in algorithms
            for seed in seeds(variant) if runs_on(env, algo, variant)]


def seeds(variant: str) -> tuple[int, ...]:
    """The seeds `variant` runs: :data:`REPLICATION_SEEDS` for a replication, else :data:`SEEDS`."""
    return REPLICATION_SEEDS if variant in REPLICATIONS else SEEDS


def runs_on(env: str, algo: str, variant: str) -> bool:
    """Whether `variant` runs for `algo` on `env`: PK-PG skips the squashed-only parts, the variants of
    :data:`DOUBLE_PENDULUM_ONLY` run on the double pendulum only, and the replications of :data:`REPLICATED` for
    PK-SAC only."""
    if algo == "pk-pg" and variant.removeprefix("recipe-no-") in SQUASHED_ONLY:
        return False
    if variant in REPLICATIONS and algo != "pk-sac":
        return False
    return env == DOUBLE_PENDULUM or variant not in DOUBLE_PENDULUM_ONLY


def per_run(job: Job, out: Path) -> dict:
    """One run's row of ``pk_ablation.csv``."""
    evals = load_log(job, runs_folder(out)).query("kind == 'eval'").sort_values("step")
    reached = evals.loc[evals["return"] >= THRESHOLD, "step"] if job.env_id == CARTPOLE else evals.iloc[:0]
    record = json.loads(job.stem(runs_folder(out)).with_suffix(".json").read_text())
    calibration = record.get("exploration_calibration")
    after = evals.iloc[1:]
    return {"env": job.env_id, "variant": job.variant.removeprefix(PREFIX), "algo": job.algo, "seed": job.seed,
            "prior_return": float(evals["return"].iloc[0]), "prior_balance": float(evals["completed"].iloc[0]),
            "steps_to_threshold": float(reached.iloc[0]) if len(reached) else np.nan,
            "min_return": float(after["return"].min()), "min_balance": float(after["completed"].min()),
            "final_return": float(evals["return"].iloc[-1]), "final_balance": float(evals["completed"].iloc[-1]),
            "mean_return": float(evals["return"].mean()),
            "exploration": calibration["fraction"] if calibration else np.nan}


def summarise(out: Path, quick: bool) -> None:
    all_jobs = jobs(quick)
    table = pd.DataFrame([per_run(job, out) for job in all_jobs])
    table.to_csv(Path(out) / "pk_ablation.csv", index=False, float_format="%.6g")
    costed = [job for job in all_jobs
              if job.env_id == DOUBLE_PENDULUM and job.variant.removeprefix(PREFIX) in COST_TABLE_VARIANTS]
    if costed:
        final, parts = idp_cost_table.agent_episodes(costed, out)
        pd.DataFrame(final).to_csv(Path(out) / "pk_ablation_cost_table.csv", index=False, float_format="%.6g")
        pd.DataFrame(parts).to_csv(Path(out) / "pk_ablation_cost_table_parts.csv", index=False, float_format="%.6g")


def aggregate(table: pd.DataFrame) -> pd.DataFrame:
    """Per task, algorithm and variant, over seeds (``pk_ablation.csv`` rows): how many reached 475
    and the median steps to 475 among those (CartPole), the IQM [95 % bootstrap interval] of the final
    return, of the final balance rate, of the lowest balance rate after step 0 and of the minimum evaluation
    after step 0 relative to the prior's return, the IQM of the prior's balance rate and of the mean return,
    and the median calibrated exploration scale."""
    rows = []
    for (env, algo, variant), runs in table.groupby(["env", "algo", "variant"], sort=False):
        final, balance, lowest = (iqm_interval(runs[column]) for column in ("final_return", "final_balance", "min_balance"))
        ratio = iqm_interval(runs["min_return"] / runs["prior_return"])
        rows.append({"env": env, "algo": algo.upper(), "variant": LABELS[variant],
                     "reached 475": f"{int(runs['steps_to_threshold'].notna().sum())}/{len(runs)}",
                     "median steps to 475": runs["steps_to_threshold"].median(),
                     "final return": final[0], "final return low": final[1], "final return high": final[2],
                     "final balance": balance[0], "final balance low": balance[1], "final balance high": balance[2],
                     "lowest balance": lowest[0], "lowest balance low": lowest[1], "lowest balance high": lowest[2],
                     "prior balance": iqm_interval(runs["prior_balance"])[0],
                     "min / prior": ratio[0], "min / prior low": ratio[1], "min / prior high": ratio[2],
                     "mean return": iqm_interval(runs["mean_return"])[0], "exploration": runs["exploration"].median()})
    return pd.DataFrame(rows).set_index(["env", "algo", "variant"])

