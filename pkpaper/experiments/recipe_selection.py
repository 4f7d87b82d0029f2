"""Selection of the PK recipe's setting on the development tasks, CartPole and the double pendulum.

Every candidate of :data:`CANDIDATES` trains PK-SAC and PK-TD3 on the continuous CartPole from the
task's wrong ψ (5 000 steps, evaluated every 250) and on the double pendulum with its widened
starts (8 000 steps, evaluated every 500), 5 evaluation episodes each, on the development seeds
:data:`SEEDS` (100–104), which the paper's artifacts (seeds 0–4) do not use. One setting serves
every task and agent. The Mecanum task is held out: it is run once, with the chosen setting, by
the artifacts' rerun.

Most candidates share two parts that answer the double pendulum's collapse, each set by a quantity
the package measures rather than a constant fitted to a task: δu penalised in units of the
calibrated exploration σ (``residual_in_exploration_units``: the replay data spans about ±σ around
the prior) and ψ at a tenth of the actor's learning rate (``psi_lr_scale``: Adam moves log ψ by
about its learning rate per update whatever the gradient's size). They differ in how the restoring
force lets go where the prior is weak, and in whether the critic learns alone first:

* ``trust``: both penalties scaled by the calibration's trust in the prior (``trust_scaled``);
* ``qfilter``: the δu penalty only where the critic prefers the prior's action (``q_filter``);
* ``region``: no separate forces; instead one trust region on the whole policy mean around the
  initial prior's, of radius σ divided by the trust (``action_radius``, ``trust_scaled``), with ψ's
  slow learning rate. Added after the first runs of the others, whose logs showed δu held near zero
  while ψ drifted until the prior fell (a twin with ψ at the actor's rate was dropped, before any of
  its runs, when these fell);
* ``-psiregion``: the trust region on the prior's change only (``region_of="prior"``), beside the δu
  penalty. Added when the ``trust`` runs' logs showed ψ first improving the prior and then drifting
  on until it fell, and the ``region`` runs' logs a near-constant δu within the radius felling it;
* ``widest-psiregion``: as ``trust-psiregion``, but δu measured in units of σ relative to the widest
  σ of the calibration's grid (``exploration_reference`` 0.3), so that a prior tolerating the widest
  exploration gets the stored recipe's δu penalty and a more fragile one a stronger one. Added when
  the candidates in σ units failed CartPole's condition where ``stored`` met it;
* ``psiregion-fastpsi``: as ``trust-psiregion`` with ψ at the actor's learning rate. Added when
  CartPole's logs showed its solutions carried by ψ's move, which the slow rate held back;
* ``fit``: the shared parts and ψ fitted to the observed transitions as well (``psi_fit``: damped
  Gauss–Newton steps on the partial model's one-step prediction errors, ψ₀ the prior where the data
  leave ψ undetermined), beside the RL gradient; ``fit-fastpsi``: the same with the RL gradient at
  the actor's learning rate. Added when every candidate above had either held ψ where CartPole's
  prior could not move, or let it drift until the double pendulum's fell. Before their runs, PK-SAC
  was tried with an Adam-stepped fit, which let ψ wander along the directions the data do not
  determine (``docs/recipe.md``), and this fit on seeds 100 (CartPole, PK-TD3) and 102 (double pendulum);
* ``fit-fastpsi-linear``: ``fit-fastpsi`` with each state's δu penalty weighted by the squashed prior's
  slope (``linear_region``). Added after the choice, when the held-out ``Pendulum-v1`` had shown the
  chosen recipe caging its agents where the prior saturates; run to see whether it keeps rule 1 here;
  ``fit-fastpsi-linear-bounded``: the same with the squashed prior's action kept σ inside the box
  (``prior_within_exploration``). Added when Pendulum-v1 had shown PK-TD3 still caged under
  ``linear_region``, by the vanishing slope of a saturated prior;
* ``-warmup``: 1 000 critic-only updates before the actor's first step (``critic_warmup``);
* ``stored``: the recipe the stored runs were trained with, for reference.

The rule that picks the setting (:func:`choose`; conditions 1–3 fixed before the runs):

1. *Admissible*: on CartPole, PK-SAC and PK-TD3 each reach 475 in every seed; on the double
   pendulum, for PK-SAC and PK-TD3 the IQM balance rate over seeds at every evaluation after step 0
   is at least the prior's (the IQM at step 0) − 0.1.
2. *Score*: the mean over PK-SAC and PK-TD3 of the double pendulum's IQM balance rate over the
   evaluations from step 5 000 on, minus the prior's. The admissible candidate with the highest
   score is chosen; ties go to the earlier candidate in :data:`CANDIDATES`.
3. If no candidate is admissible, the one with the fewest failed conditions of 1, then the score.
4. (Added after the first runs, to spend the budget on candidates still in the running.) A candidate
   whose double-pendulum PK-SAC runs already fail condition 1 is not run further (:data:`PRUNED`); the
   conditions it was not run on count as failed.
5. (Added after rules 1–3 had chosen ``fit-fastpsi`` and ``Pendulum-v1`` had shown it caging both agents
   where the prior saturates; from then on Pendulum-v1 is a development task, no longer held out.)
   Candidates tied under rules 1–3 (the same failed conditions and score) are ranked by their weak-prior
   gap (:func:`weak_prior_gaps`): the mean over PK-SAC and PK-TD3 of their IQM final return on
   Pendulum-v1 minus their base algorithm's, from the runs of ``pendulum_validation.csv`` trained with the
   candidate's recipe; the smaller gap (the higher value) first, candidates without such runs last. The
   weak-prior parts act where the squashed prior saturates, which ``tools/prior_slope.py`` measures on the
   states each task's prior visits.

Summary: ``recipe_selection.csv``, one row per run and evaluation (candidate, env, algo, seed,
step, return, balance rate ``completed``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log
from pkpaper.stats import iqm

STORED = {"residual_penalty": 1.0, "psi_penalty": 1e-3, "calibrate_exploration": True, "exploration_keep": 0.5,
          "exploration_scale": 1.0, "residual_in_exploration_units": False, "exploration_reference": 1.0,
          "trust_scaled": False,
          "critic_warmup": 0, "q_filter": False, "action_radius": None, "region_of": "policy",
          "region_anchor": "initial", "psi_fit": False,
          "psi_lr_scale": 1.0, "linear_region": False,
          "prior_within_exploration": False, "psi_fit_steps": None}
"""The recipe the stored runs were trained with before this study, every field a candidate changes
spelt out, so that the candidates do not depend on the defaults of :class:`~pkpaper.recipe.Recipe`."""

SHARED = {"residual_in_exploration_units": True, "psi_lr_scale": 0.1}
"""The parts every candidate but ``stored`` has."""

_CHANGES = {
    "trust": {**SHARED, "trust_scaled": True},
    "trust-warmup": {**SHARED, "trust_scaled": True, "critic_warmup": 1000},
    "qfilter": {**SHARED, "q_filter": True},
    "qfilter-warmup": {**SHARED, "q_filter": True, "critic_warmup": 1000},
    "region": {"residual_penalty": 0.0, "psi_penalty": 0.0, "action_radius": 1.0, "trust_scaled": True,
               "psi_lr_scale": 0.1},
    "trust-psiregion": {**SHARED, "trust_scaled": True, "action_radius": 1.0, "region_of": "prior"},
    "trust-warmup-psiregion": {**SHARED, "trust_scaled": True, "critic_warmup": 1000, "action_radius": 1.0,
                               "region_of": "prior"},
    "widest-psiregion": {**SHARED, "exploration_reference": 0.3, "trust_scaled": True, "action_radius": 1.0,
                         "region_of": "prior"},
    "psiregion-fastpsi": {"residual_in_exploration_units": True, "trust_scaled": True, "action_radius": 1.0,
                          "region_of": "prior"},
    "fit": {**SHARED, "psi_fit": True},
    "fit-fastpsi": {"residual_in_exploration_units": True, "psi_fit": True},
    "fit-fastpsi-linear": {"residual_in_exploration_units": True, "psi_fit": True, "linear_region": True},
    "fit-fastpsi-linear-bounded": {"residual_in_exploration_units": True, "psi_fit": True, "linear_region": True,
                                   "prior_within_exploration": True},
    "stored": {},
}

CANDIDATES = {name: {**STORED, **change} for name, change in _CHANGES.items()}
"""Candidate name → its whole recipe (:data:`STORED` with the candidate's changes)."""

PRUNED = ("qfilter", "qfilter-warmup", "region")
"""Candidates run on the double pendulum with PK-SAC only, whose runs there had failed condition 1
(rule 4)."""

PREFIX = "select-"
"""Job variants are ``select-<candidate>``."""

ALGORITHMS = ("pk-sac", "pk-td3")
SEEDS = (100, 101, 102, 103, 104)
STEPS = {CARTPOLE: 5_000, DOUBLE_PENDULUM: 8_000}
EVAL_EVERY = {CARTPOLE: 250, DOUBLE_PENDULUM: 500}
EVAL_EPISODES = 5
THRESHOLD = 475
"""CartPole's solved return (of 500)."""
BALANCE_SLACK = 0.1
"""How far below the prior's balance rate the IQM may fall at an evaluation (rule 1)."""
IMPROVEMENT_STEP = 5_000
"""The step by which issue 24's target asks the double pendulum's PK agents to have improved on their prior (the
claims table's improvement test)."""
SCORED_FROM = 5_000
"""The double pendulum's evaluations from this step on make the score (rule 2)."""
QUICK_STEPS = 1000


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(DOUBLE_PENDULUM, "pk-td3", SEEDS[0], QUICK_STEPS, config=CANDIDATES["qfilter-warmup"],
                    eval_every=500, eval_episodes=1, variant=PREFIX + "qfilter-warmup")]
    return [Job(env, algo, seed, STEPS[env], config=config, eval_every=EVAL_EVERY[env], eval_episodes=EVAL_EPISODES,
                variant=PREFIX + name)
            for name, config in CANDIDATES.items() for env in (DOUBLE_PENDULUM, CARTPOLE) for algo in ALGORITHMS
            for seed in SEEDS if name not in PRUNED or (env, algo) == (DOUBLE_PENDULUM, "pk-sac")]


def summarise(out: Path, quick: bool) -> None:
    evaluations(jobs(quick), out, PREFIX).to_csv(Path(out) / "recipe_selection.csv", index=False, float_format="%.6g")


def evaluations(runs: list[Job], out: Path, prefix: str) -> pd.DataFrame:
    """Every evaluation of the finished `runs` under `out`, one row each: candidate (the job's variant less
    `prefix`), env, algo, seed, step, return, balance rate ``completed``."""
    frames = []
    for job in runs:
        evals = load_log(job, runs_folder(out)).query("kind == 'eval'")
        frames.append(evals[["step", "return", "completed"]].assign(
            candidate=job.variant.removeprefix(prefix), env=job.env_id, algo=job.algo, seed=job.seed))
    return pd.concat(frames)[["candidate", "env", "algo", "seed", "step", "return", "completed"]]


def assess(table: pd.DataFrame, candidates: Mapping = CANDIDATES) -> pd.DataFrame:
    """Per candidate (rows of ``recipe_selection.csv``): the conditions of rule 1, how many fail,
    and the score of rule 2, in the order of `candidates` (those absent from `table` left out)."""
    rows = []
    for name in [c for c in candidates if c in set(table["candidate"])]:
        runs = table[table["candidate"] == name]
        row = {"candidate": name}
        gains = []
        for algo in ALGORITHMS:
            cartpole = runs[(runs["env"] == CARTPOLE) & (runs["algo"] == algo)]
            reached = cartpole.groupby("seed")["return"].max() >= THRESHOLD
            row[f"{algo} CartPole 475"] = f"{int(reached.sum())}/{len(reached)}" if len(reached) else "not run"
            row[f"{algo} CartPole ok"] = bool(reached.all()) and len(reached) == len(SEEDS)
            pendulum = runs[(runs["env"] == DOUBLE_PENDULUM) & (runs["algo"] == algo)]
            if pendulum.empty:
                row.update({f"{algo} prior balance": np.nan, f"{algo} lowest balance": np.nan, f"{algo} kept": False,
                            f"{algo} gain": np.nan})
                continue
            curve = pendulum.groupby("step")["completed"].apply(iqm)
            prior = float(curve.loc[0])
            row[f"{algo} prior balance"] = prior
            row[f"{algo} lowest balance"] = float(curve.loc[curve.index > 0].min())
            row[f"{algo} kept"] = bool(row[f"{algo} lowest balance"] >= prior - BALANCE_SLACK)
            gains.append(float(curve.loc[curve.index >= SCORED_FROM].mean()) - prior)
            row[f"{algo} gain"] = gains[-1]
        row["failed"] = sum(not row[f"{algo} {part}"] for algo in ALGORITHMS for part in ("CartPole ok", "kept"))
        row["score"] = float(np.mean(gains)) if gains else np.nan
        rows.append(row)
    return pd.DataFrame(rows).set_index("candidate")


def candidate_of(recipe: Mapping | None) -> str:
    """The candidate whose recipe `recipe` (a run's recorded :class:`~pkpaper.recipe.Recipe` fields) is, on
    every field a candidate sets; ``""`` for none (or no recipe). A field the record lacks was not yet part
    of the recipe when the run was trained, so it counts as :data:`STORED`'s value, which switches it off."""
    if not recipe:
        return ""
    recipe = {**STORED, **recipe}
    return next((name for name, config in CANDIDATES.items()
                 if all(recipe[field] == value for field, value in config.items())), "")


def weak_prior_gaps(pendulum: pd.DataFrame) -> pd.Series:
    """Rule 5's gap per candidate, from the rows of ``pendulum_validation.csv`` (columns ``algo``, ``variant``,
    ``candidate`` and ``eval_<step>``): the mean over :data:`ALGORITHMS` of the IQM over seeds of the final
    evaluation return of the runs with the candidate's recipe, minus the IQM of their base algorithm's runs
    (variant ``""``). Candidates with runs of only one PK agent are left out."""
    final = [column for column in pendulum.columns if column.startswith("eval_")][-1]
    base = pendulum[pendulum["variant"].fillna("") == ""].groupby("algo")[final].apply(iqm)
    pk = pendulum[pendulum["candidate"].fillna("") != ""]
    gaps = pk.groupby(["candidate", "algo"])[final].apply(iqm).unstack()
    gaps = gaps.reindex(columns=list(ALGORITHMS)) - [base[algo.removeprefix("pk-")] for algo in ALGORITHMS]
    return gaps.dropna().mean(axis=1)


def choose(table: pd.DataFrame, pendulum: pd.DataFrame | None = None) -> str:
    """The candidate the rule picks (module docstring) from the rows of ``recipe_selection.csv`` and, for
    rule 5, of ``pendulum_validation.csv``."""
    assessed = assess(table)
    order = {name: i for i, name in enumerate(CANDIDATES)}
    score = assessed["score"].fillna(-np.inf).round(9)  # ties up to rounding
    gaps = weak_prior_gaps(pendulum) if pendulum is not None else pd.Series(dtype=float)
    ranked = sorted(assessed.index, key=lambda name: (assessed.loc[name, "failed"], -score[name],
                                                      -gaps.get(name, -np.inf), order[name]))
    return ranked[0]
