"""How much model knowledge is enough: PK agents from wrong ψ and wrong structure, and where ψ goes.

A study beyond the paper (``make studies``). PK-SAC and PK-TD3 with the recipe's defaults
(:mod:`pkpaper.recipe`, not retuned per condition), 5 seeds, with the evaluations of the
training-curve experiments and the budgets of :data:`STEPS` (:mod:`~pkpaper.experiments.cartpole_curves`'
20 000 steps; on the double pendulum 5 000 steps on the charged protocol, of
:mod:`~pkpaper.experiments.idp_curves`' 20 000), under the :data:`CONDITIONS` of each task:

* parameter error ``eps-<100ε>``: the task's own model from ψ₀ = ψ_true · (1 + ε·s) with the fixed
  sign pattern s of :data:`SIGNS` (alternating over the parameters in the model's order), ε ∈
  :data:`EPSILONS`;
* structural error: the double pendulum's poles as point masses at their centres (``centre-mass``,
  the rods' own inertia missing) or at their tips (``tip-mass``), from the true ψ (see
  :class:`~pkpaper.models.LumpedMassDoublePendulumModel`);
* CartPole's reactionless model (:class:`~pkpaper.models.ReactionlessCartPoleModel`) as a prior
  only (:data:`PRIOR_ONLY`);
* the curve experiments' own PK runs: CartPole from the paper's deliberately wrong ψ (``wrong``),
  the double pendulum from the task's ψ₀ (``task``) — shared, not rerun, and read up to the study's
  budget (a run's first N steps do not depend on its total budget: ``tests/test_runner.py``).

Also PPO and PK-PPO on CartPole (100 000 steps, evaluated every 4 000-step epoch, as PG), which
the paper does not show.

Summaries:

* ``model_knowledge_priors.csv`` — per task and condition (and the :data:`PRIOR_ONLY` models,
  ``trained`` False), the LQR designed on ψ₀ over :data:`LQR_EPISODES` evaluation episodes, mean
  return and balance rate, twice: clipped to the action box (``lqr_*``, the classical LQR) and
  squashed by tanh (``squashed_*``: the prior exactly as a PK actor applies it with δu = 0; the two
  part where the gains are large, e.g. the tip-mass model); plus the two anchors of the normalised
  area: zero force and the exact LQR (clipped).
* ``model_knowledge.csv`` — one row per run (the PK conditions, and SAC/TD3 of the curve
  experiments under condition ``none``): the normalised area under the learning curve (mean over
  the evaluations of (R − R_zero)/(R_exact − R_zero), so 0 is no control and 1 the exact LQR on
  average over training; ``auc_pk_budget`` the same over the evaluations within the PK runs' budget,
  which on the double pendulum compares SAC/TD3's first 5 000 of their 80 000 steps with the PK
  agents' 5 000), the final return and balance rate, and the LQR designed on the learned ψ
  alone (δu removed), clipped and squashed: return and balance rate over :data:`LEARNED_LQR_EPISODES`
  episodes; ``prior_eval_return`` is the run's own evaluation at step 0.
* ``model_knowledge_psi.csv`` — ψ/ψ_true at every evaluation of every PK run (long form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd

from pkpaper.dlqr import DareError
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import cartpole_curves, idp_curves
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_log
from pkpaper.stats import balance_rate, iqm_interval
from pkpaper.tasks import TASKS

PREFIX = "knowledge-"
"""Job variants are ``knowledge-<condition>`` (e.g. ``pk-sac-knowledge-eps-30/``)."""

EPSILONS = (0.0, 0.1, 0.3, 0.6)
SIGNS = {CARTPOLE: {"masscart": 1, "masspole": -1, "length": 1},
         DOUBLE_PENDULUM: {"mass_cart": 1, "mass_pole1": -1, "mass_pole2": 1, "length_pole1": -1, "length_pole2": 1}}
"""The sign pattern s of the parameter error, per task: ψ₀ = ψ_true · (1 + ε·s)."""

STRUCTURAL = {DOUBLE_PENDULUM: ("centre-mass", "tip-mass")}
"""Structurally wrong models per task (names in the task's ``alternative_models``), from the true ψ."""

PRIOR_ONLY = {CARTPOLE: ("reactionless",)}
"""Structurally wrong models whose prior is evaluated but not trained: the LQR on CartPole's
reactionless model balances as the exact one does (its row in ``model_knowledge_priors.csv``, which
``tests/test_model_knowledge.py`` checks), so its runs would repeat the ε = 0 condition's. (A
CartPole model without the θ̇² term would not even change the prior: that term's derivatives vanish
at the upright, see :class:`~pkpaper.models.CartPoleModel`.)"""

SHARED = {CARTPOLE: "wrong", DOUBLE_PENDULUM: "task"}
"""The condition name of each task's curve-experiment PK runs (its :attr:`~pkpaper.tasks.Task.initial_psi`)."""

STEPS = {CARTPOLE: cartpole_curves.STEPS["pk-sac"], DOUBLE_PENDULUM: 5_000}
"""The study's budget per task. On the double pendulum it is the step by which issue 24's target asks the PK
agents to have improved on their prior, a quarter of the curve experiment's budget, for the study's cost: the
study asks how the prior's quality shapes the start of learning."""
ALGORITHMS = ("pk-sac", "pk-td3")
BASELINES = ("sac", "td3")
SEEDS = (0, 1, 2, 3, 4)
CURVES = {CARTPOLE: cartpole_curves, DOUBLE_PENDULUM: idp_curves}
PPO_ALGORITHMS, PPO_STEPS, PPO_EVAL_EVERY = ("ppo", "pk-ppo"), 100_000, 4000
LQR_EPISODES = 20
LEARNED_LQR_EPISODES = 10
EVAL_SEED = 10_000
BALANCE_TASKS = (DOUBLE_PENDULUM,)
"""Tasks whose tables report balance rates (the share of episodes that last the whole horizon); on
CartPole the return is the balanced time already."""


@dataclass(frozen=True)
class Condition:
    """What a PK agent knows: the task's model or a named alternative (`model`), and ψ₀."""

    env_id: str
    name: str
    model: str
    initial_psi: dict
    epsilon: float = math.nan

    @property
    def variant(self) -> str:
        """The jobs' variant; empty for the curve experiments' own runs."""
        return "" if self.name == SHARED[self.env_id] else PREFIX + self.name


def conditions(env_id: str) -> list[Condition]:
    """The conditions of one task, in the order the tables show them (best knowledge first)."""
    task = TASKS[env_id]
    scaled = [Condition(env_id, f"eps-{round(100 * eps)}", "", {k: v * (1 + eps * SIGNS[env_id][k])
                                                                 for k, v in task.true_psi.items()}, eps)
              for eps in EPSILONS]
    structural = [structural_condition(env_id, name) for name in STRUCTURAL.get(env_id, ())]
    return scaled + structural + [Condition(env_id, SHARED[env_id], "", dict(task.initial_psi))]


def structural_condition(env_id: str, model: str) -> Condition:
    """The named alternative model from the true values of its own ψ."""
    task = TASKS[env_id]
    names = task.alternative_models[model]().unknown_names
    return Condition(env_id, model, model, {name: task.true_psi[name] for name in names})


CONDITIONS = {env_id: conditions(env_id) for env_id in (CARTPOLE, DOUBLE_PENDULUM)}
"""Task → its conditions."""


def _curve_job(env_id: str, algo: str, seed: int, quick: bool) -> Job:
    return next(job for job in CURVES[env_id].jobs(quick) if job.algo == algo and job.seed == seed and not job.variant)


def budget(env_id: str, quick: bool) -> int:
    """The steps of the study's PK runs on `env_id`: :data:`STEPS`, or the curve experiment's budget where that is
    shorter (quick mode)."""
    return min(STEPS[env_id], _curve_job(env_id, ALGORITHMS[-1], SEEDS[0], quick).steps)


def _job(condition: Condition, algo: str, seed: int, quick: bool) -> Job:
    """The curve experiment's run of `algo` and `seed` (its evaluations) with the condition's model and ψ₀ and the
    study's :func:`budget`; for the shared condition, the curve experiment's run itself."""
    curve = _curve_job(condition.env_id, algo, seed, quick)
    if not condition.variant:
        return curve
    return replace(curve, steps=budget(condition.env_id, quick), variant=condition.variant, model=condition.model,
                   initial_psi=condition.initial_psi)


def _quick_conditions() -> list[Condition]:
    by_name = {(c.env_id, c.name): c for cs in CONDITIONS.values() for c in cs}
    return [by_name[CARTPOLE, "eps-30"], by_name[DOUBLE_PENDULUM, "tip-mass"]]


def pk_jobs(quick: bool) -> list[Job]:
    """The PK runs of the study, one per condition, algorithm and seed."""
    if quick:
        return [_job(condition, "pk-td3", 0, quick=True) for condition in _quick_conditions()]
    return [_job(condition, algo, seed, quick=False) for conditions_ in CONDITIONS.values()
            for condition in conditions_ for algo in ALGORITHMS for seed in SEEDS]


def baseline_jobs(quick: bool) -> list[Job]:
    """SAC and TD3 from the curve experiments (the "no model" reference)."""
    return [job for module in CURVES.values() for job in module.jobs(quick)
            if job.algo in BASELINES and not job.variant]


def ppo_jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(CARTPOLE, "pk-ppo", 0, PPO_EVAL_EVERY, eval_every=PPO_EVAL_EVERY, eval_episodes=1)]
    return [Job(CARTPOLE, algo, seed, PPO_STEPS, eval_every=PPO_EVAL_EVERY, eval_episodes=5)
            for algo in PPO_ALGORITHMS for seed in SEEDS]


def jobs(quick: bool) -> list[Job]:
    return pk_jobs(quick) + baseline_jobs(quick) + ppo_jobs(quick)


def _balance_rate(episodes: pd.DataFrame, env_id: str) -> float:
    """The share of `episodes` that lasted the whole horizon (as the logs' ``completed``); NaN
    outside :data:`BALANCE_TASKS`."""
    if env_id not in BALANCE_TASKS:
        return np.nan
    return balance_rate(episodes["length"], gym.spec(env_id).max_episode_steps)


def _lqr(env_id: str, model: str, psi: dict, episodes: int) -> dict:
    """Mean return and balance rate of the LQR designed on `psi` with the named model, clipped to the
    action box (``lqr_*``, the classical controller) and squashed by tanh (``squashed_*``, the prior
    as a PK actor applies it with δu = 0; see :class:`~pkpaper.lqr.LQRPolicy`); a design that fails
    (e.g. a ψ whose linearisation is not stabilisable) is reported in ``lqr_error``."""
    task = TASKS[env_id].with_knowledge(model, psi)
    try:
        policies = {"lqr": LQRPolicy(task.controller(), -1, 1),
                    "squashed": LQRPolicy(task.controller(), -1, 1, "tanh")}
    except (ValueError, np.linalg.LinAlgError, DareError) as error:
        return {**{f"{prefix}_{metric}": np.nan for prefix in ("lqr", "squashed") for metric in ("return", "balanced")},
                "lqr_error": f"{type(error).__name__}: {error}"}
    result = {}
    for prefix, policy in policies.items():
        episodes_table = evaluate(policy, env_id, episodes, seed=EVAL_SEED, env_kwargs=task.env_kwargs)
        result.update({f"{prefix}_return": float(episodes_table["return"].mean()),
                       f"{prefix}_balanced": _balance_rate(episodes_table, env_id)})
    return {**result, "lqr_error": None}


def _anchors(env_id: str, episodes: int) -> dict:
    """Returns of zero force and of the exact-ψ LQR: 0 and 1 of the normalised area."""
    task = TASKS[env_id]
    zero = evaluate(lambda obs: np.zeros(1, dtype=np.float32), env_id, episodes, seed=EVAL_SEED, env_kwargs=task.env_kwargs)
    return {"zero_return": float(zero["return"].mean()),
            "exact_return": _lqr(env_id, "", dict(task.true_psi), episodes)["lqr_return"]}


def _final_psi(log: pd.DataFrame) -> dict:
    last = log.iloc[-1]
    return {column.removeprefix("psi_"): float(last[column]) for column in log.columns if column.startswith("psi_")}


def summarise(out: Path, quick: bool) -> None:
    out = Path(out)
    episodes = 2 if quick else LQR_EPISODES
    learned_episodes = 1 if quick else LEARNED_LQR_EPISODES
    by_variant = {(c.env_id, c.variant): c for cs in CONDITIONS.values() for c in cs}
    anchors = {env_id: _anchors(env_id, episodes) for env_id in CONDITIONS}
    untrained = [structural_condition(env_id, model) for env_id, models in PRIOR_ONLY.items() for model in models]
    priors = [{"env": c.env_id, "condition": c.name, "model": c.model or "own", "epsilon": c.epsilon,
               "trained": c not in untrained, **_lqr(c.env_id, c.model, c.initial_psi, episodes), **anchors[c.env_id]}
              for c in [c for cs in CONDITIONS.values() for c in cs] + untrained]
    pd.DataFrame(priors).to_csv(out / "model_knowledge_priors.csv", index=False, float_format="%.6g")

    rows, psi_rows = [], []
    for job in pk_jobs(quick) + baseline_jobs(quick):
        log = load_log(job, runs_folder(out))
        pk_budget = budget(job.env_id, quick)
        if job.is_pk:  # the shared condition's curve runs, read as the study's budget would have trained them
            log = log[log["step"] <= pk_budget]
        evals = log.query("kind == 'eval'").sort_values("step")
        zero, exact = anchors[job.env_id]["zero_return"], anchors[job.env_id]["exact_return"]
        normalised = (evals["return"] - zero) / (exact - zero)
        row = {"env": job.env_id, "algo": job.algo, "seed": job.seed, "auc": float(normalised.mean()),
               "auc_pk_budget": float(normalised[evals["step"] <= pk_budget].mean()),
               "final_return": float(evals["return"].iloc[-1]),
               "final_balanced": float(evals["completed"].iloc[-1]) if job.env_id in BALANCE_TASKS else np.nan}
        if job.is_pk:
            condition = by_variant[job.env_id, job.variant]
            learned = _lqr(job.env_id, condition.model, _final_psi(log), learned_episodes)
            row = {"condition": condition.name, "epsilon": condition.epsilon, **row,
                   "prior_eval_return": float(evals["return"].iloc[0]),
                   **{f"learned_{k}": v for k, v in learned.items()}}
            truth = TASKS[job.env_id].true_psi
            psi = evals.melt(id_vars="step", value_vars=[f"psi_{name}" for name in condition.initial_psi],
                             var_name="parameter", value_name="value")
            psi["parameter"] = psi["parameter"].str.removeprefix("psi_")
            psi_rows.append(psi.assign(env=job.env_id, condition=condition.name, algo=job.algo, seed=job.seed,
                                       ratio=psi["value"] / psi["parameter"].map(truth)))
        else:
            row = {"condition": "none", "epsilon": np.nan, **row}
        rows.append(row)
    pd.DataFrame(rows).to_csv(out / "model_knowledge.csv", index=False, float_format="%.6g")
    columns = ["env", "condition", "algo", "seed", "step", "parameter", "value", "ratio"]
    pd.concat(psi_rows, ignore_index=True)[columns].to_csv(out / "model_knowledge_psi.csv", index=False,
                                                            float_format="%.6g")


def aggregate(runs: pd.DataFrame, priors: pd.DataFrame) -> pd.DataFrame:
    """Per task, condition and algorithm (``model_knowledge.csv`` rows, ``model_knowledge_priors.csv``):
    the prior's return and balance rate (``prior_lqr_*`` clipped, ``prior_squashed_*`` as the PK
    actor applies it), and over seeds the IQM [95 % bootstrap interval] of the normalised areas, the
    final return and balance rate, and the return and balance rate of the LQR on the learned ψ (δu
    removed, clipped and squashed)."""
    prior = priors.set_index(["env", "condition"])
    rows = []
    for (env_id, condition, algo), group in runs.groupby(["env", "condition", "algo"], sort=False):
        row = {"env": env_id, "condition": condition, "algo": algo.upper(), "seeds": len(group)}
        if condition in prior.loc[env_id].index:
            row.update({f"prior_{column}": prior.loc[(env_id, condition), column]
                        for column in ("lqr_return", "lqr_balanced", "squashed_return", "squashed_balanced")})
        for column in ("auc", "auc_pk_budget", "final_return", "final_balanced", "learned_lqr_return",
                       "learned_lqr_balanced", "learned_squashed_return", "learned_squashed_balanced"):
            values = group[column].dropna() if column in group else pd.Series(dtype=float)
            if len(values):
                row[column], row[f"{column}_low"], row[f"{column}_high"] = iqm_interval(values)
        if "learned_lqr_error" in group:
            row["learned_lqr_failed"] = int(group["learned_lqr_error"].notna().sum())
        rows.append(row)
    return pd.DataFrame(rows)
