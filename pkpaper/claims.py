"""The claims layer: every number the docs quote, computed from ``data/`` and rendered into
``docs/results.md``.

Each ``*_table`` function takes the frames an experiment stored (its run logs and summaries) and
returns the table a notebook prints and the results page shows, with the paper's value beside
ours where the paper has one; :func:`claims_table` checks the paper's claims against them. The
statistics come from :mod:`pkpaper.stats`. :func:`render_results` reads ``data/`` and writes the
page (``python -m pkpaper docs``, run by ``make figures``); ``tests/test_claims.py`` regenerates it
and compares it with the committed file, so a rerun that changes a number changes the page.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM, MECANUM
from pkpaper.experiments import (adoption_trial, cartpole_curves, idp_cost_table, idp_curves, idp_early_actors,
                                 idp_final_actors, lqr_baselines, mecanum_parts, mecanum_tracking, model_knowledge, pendulum_validation,
                                 pk_ablation, recipe_fit_region, recipe_long_runs, recipe_refinement, recipe_replication,
                                 recipe_selection, sb3_baselines, stored_runs)
from pkpaper.experiments.common import PAPER_VARIANT
from pkpaper.lqr import closed_loop_radius
from pkpaper.paths import DATA, DOCS, runs_folder
from pkpaper.recipe import CALIBRATION_EPISODES
from pkpaper.results import load_runs, load_table
from pkpaper.runner import Job
from pkpaper.stats import (first_step_reaching, improvement, improvement_interval, iqm, iqm_curves, iqm_interval, steps_to_threshold,
                           total_variation)
from pkpaper.tasks import TASKS

# ---------------------------------------------------------------------------------------------
# formatting


def interval(point: float, low: float, high: float, digits: int = 0) -> str:
    """``point [low, high]`` with `digits` decimals."""
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def thousands(value: int) -> str:
    """A count with a space between thousands, as the docs write numbers (``20 000``)."""
    return f"{int(value):,}".replace(",", " ")


def share(value: float) -> str:
    """A share as a whole percentage."""
    return f"{100 * value:.0f} %"


def markdown(table: pd.DataFrame, index: bool = True) -> str:
    """`table` as a GitHub markdown table (index as the first column when `index`)."""
    frame = table.reset_index(names=[name or "" for name in table.index.names]) if index else table
    cells = [[_cell(v) for v in row] for row in frame.itertuples(index=False)]
    header = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in cells]
    return "\n".join(lines)


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (float, np.floating)):
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


def _as_printed(name: str) -> str:
    return f"{name}-{PAPER_VARIANT}"


# ---------------------------------------------------------------------------------------------
# CartPole (paper Fig. 3, left)

CARTPOLE_PAPER = {"pk-sac": "improves on SAC", "pk-td3": "improves on TD3", "pk-pg": "succeeds where PG fails",
                  "sac": "baseline", "td3": "baseline", "pg": "fails with continuous actions"}
"""The paper's reading of Fig. 3 (left) per agent."""


def cartpole_outcomes(logs: pd.DataFrame, threshold: float = cartpole_curves.THRESHOLD,
                      calibration: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per run name of the CartPole logs: seeds that reached `threshold`, the median step at which
    they did, the final evaluation return (IQM [95 %]), and for PK runs the lowest point of the IQM
    curve after step 0 over its value at step 0 (the prior's). With `calibration` (rows of ``calibration_cost.csv``),
    also ``median_counted``: the median over the seeds that reached it of that step plus the environment steps of the
    run's exploration calibration (none for a run without a row)."""
    per_run = steps_to_threshold(logs, threshold)
    if calibration is not None:
        before = calibration[calibration["env"] == CARTPOLE].set_index(["algo", "seed"])["steps"]
        per_run["counted"] = per_run["steps"] + [before.get((name, seed), 0) for name, seed in zip(per_run["algo"], per_run["seed"])]
    curves = iqm_curves(logs)
    rows = {}
    for name, runs in per_run.groupby("algo"):
        reached = runs["steps"].dropna()
        final = iqm_interval(runs["final_return"])
        curve = curves[curves["algo"] == name].set_index("step")["iqm"]
        counted = {"median_counted": runs["counted"].dropna().median() if len(reached) else np.nan} if calibration is not None else {}
        rows[name] = {"label": logs.loc[logs["algo"] == name, "label"].iloc[0], "reached": len(reached),
                      "seeds": len(runs), "median_steps": reached.median() if len(reached) else np.nan, **counted,
                      "final": final[0], "final_low": final[1], "final_high": final[2],
                      "min_over_prior": curve.iloc[1:].min() / curve.iloc[0] if name.startswith("pk-") else np.nan}
    return pd.DataFrame(rows).T.rename_axis("algo")


def calibration_cost_table(calibration: pd.DataFrame) -> pd.DataFrame:
    """Per task and agent of ``calibration_cost.csv``: the σ the calibrations chose (as fractions of a_max, each with
    its count of seeds) and the environment steps they took, median and range over seeds."""
    rows = {}
    for (env, algo), runs in calibration.groupby(["env", "algo"], sort=False):
        chosen = runs["fraction"].value_counts().sort_index(ascending=False)
        rows[({**TASK_NAMES, MECANUM: "Mecanum"}.get(env, env), algo.upper())] = {
            "σ / a_max (seeds)": ", ".join(f"{fraction:g} ({count})" for fraction, count in chosen.items()),
            "environment steps, median": f"{runs['steps'].median():.0f}",
            "range": f"{runs['steps'].min():.0f}–{runs['steps'].max():.0f}", "seeds": len(runs)}
    return pd.DataFrame(rows).T.rename_axis(["task", "agent"])


def calibration_cost_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraph on the calibration's environment steps, if ``calibration_cost.csv`` is stored."""
    if "calibration_cost" not in tables:
        return ["The environment steps of the recipe's exploration calibration are not stored yet "
                "(`python -m pkpaper reproduce calibration_cost`)."]
    outcomes, calibration = tables["cartpole"], tables["calibration_cost"]
    pendulum = calibration.loc[calibration["env"] == DOUBLE_PENDULUM, "steps"].median()
    counted = "; ".join(f"{outcomes.loc[pk, 'label']} {outcomes.loc[pk, 'median_counted']:.0f} "
                        f"(training steps alone {outcomes.loc[pk, 'median_steps']:.0f})" for pk in ("pk-sac", "pk-td3"))
    return [
        "Before its first training step, each PK agent with the recipe calibrates its exploration on episodes of its "
        f"prior (noiseless, uniform-random and noisy, {CALIBRATION_EPISODES} each; [recipe.md](recipe.md)). No "
        "transition of them enters "
        "the agent's data, and no curve's step counts them. `pkpaper/experiments/calibration_cost.py` recomputes the "
        "calibration of every artifact run that made one, checked against the run's record, and counts its "
        "environment steps:",
        markdown(calibration_cost_table(tables["calibration_cost"])),
        f"Counted with them, the median environment steps to {cartpole_curves.THRESHOLD:g} on CartPole are: {counted}. "
        "The claims table checks the CartPole speed claim both ways. On the double pendulum the median calibration "
        f"takes {pendulum:.0f} environment steps, {pendulum / IMPROVEMENT_STEP:.1f} times the "
        f"{thousands(IMPROVEMENT_STEP)} training steps by which the claims table asks the PK agents to improve on "
        "their prior.",
    ]


def cartpole_table(outcomes: pd.DataFrame) -> pd.DataFrame:
    """The paper's claim per agent beside ours as printed and ours with the recipe."""
    def text(name):
        row = outcomes.loc[name]
        median = f", median {row['median_steps']:.0f} steps" if row["reached"] else ""
        result = f"{row['reached']}/{row['seeds']} reached{median}; final {interval(row['final'], row['final_low'], row['final_high'])}"
        return result + (f"; min/prior {row['min_over_prior']:.2f}" if name.startswith("pk-") else "")
    rows = {}
    for algo in ("pk-sac", "sac", "pk-td3", "td3", "pk-pg", "pg"):
        pk = algo.startswith("pk-")
        rows[outcomes.loc[algo, "label"]] = {"paper (Fig. 3)": CARTPOLE_PAPER[algo],
                                             "ours as printed": text(_as_printed(algo) if pk else algo),
                                             "ours with the recipe": text(algo) if pk else "(no prior: the same runs)"}
    return pd.DataFrame(rows).T


# ---------------------------------------------------------------------------------------------
# double pendulum (paper Fig. 3, right)

EXPERIENCE_STEPS = (1_000, 5_000, 20_000)
"""The steps by which :func:`training_experience` counts a run's finished training episodes."""

IDP_PAPER = {"pk-sac": "high return from the outset, improves within a few hundred steps",
             "pk-td3": "high return from the outset, improves within a few hundred steps",
             "sac": "fails to learn within 80 000 steps", "td3": "fails to learn within 80 000 steps"}


def idp_evaluations(logs: pd.DataFrame, lqr: pd.DataFrame) -> pd.DataFrame:
    """Per run name at step 0, at its first evaluation from step 1 000 on and at its end: the
    evaluation return and the balance rate (each seed's share of evaluation episodes that balanced the
    whole horizon), IQM [95 %] over seeds, and the mean episode length; the exact LQR last (one policy, so
    over its episodes: the IQM of their returns and the share that balanced, without an interval)."""
    evals = logs[logs["kind"] == "eval"]
    rows = []
    for name in ("pk-sac", "pk-td3", _as_printed("pk-sac"), _as_printed("pk-td3"), "sac", "td3"):
        run = evals[evals["algo"] == name]
        for step in sorted({0, int(run.loc[run["step"] >= 1000, "step"].min()), int(run["step"].max())}):
            at = run[run["step"] == step]
            returns, balance = iqm_interval(at["return"]), iqm_interval(at["completed"])
            rows.append({"algo": run["label"].iloc[0], "step": step,
                         **dict(zip(("return IQM", "95% low", "95% high"), returns)),
                         **dict(zip(("balance IQM", "balance low", "balance high"), balance)),
                         "mean length": at["length"].mean(), "seeds": len(at)})
    point, low, high = iqm_interval(lqr["return"])
    rows.append({"algo": "LQR (exact)", "step": None, "return IQM": point, "95% low": low, "95% high": high,
                 "balance IQM": 1 - lqr["fell"].mean(), "mean length": lqr["length"].mean(), "seeds": None})
    return pd.DataFrame(rows).set_index(["algo", "step"])


IMPROVEMENT_STEP = recipe_selection.IMPROVEMENT_STEP
KEEP_MARGIN = 0.1
"""How far (as a share) the IQM balance rate may fall below the prior's and the prior still count as kept."""


def idp_improvement(logs: pd.DataFrame, by: int = IMPROVEMENT_STEP,
                    names=("pk-sac", "pk-td3", _as_printed("pk-sac"), _as_printed("pk-td3"))) -> pd.DataFrame:
    """Per PK run name of `names` on the double pendulum (default: with the recipe and as printed), IQMs [95 %] over
    seeds of the return and of the balance rate (the per-seed share of balanced evaluation episodes, ``completed``):
    at step 0 (the prior), at step `by`, and the lowest IQM balance rate over the evaluations after step 0."""
    evals = logs[logs["kind"] == "eval"]
    rows = {}
    for name in names:
        run = evals[evals["algo"] == name]
        row = {"label": run["label"].iloc[0]}
        for step, prefix in ((0, "prior"), (by, "at")):
            at = run[run["step"] == step]
            for measure, column in (("return", "return"), ("balance", "completed")):
                row |= dict(zip((f"{prefix} {measure}", f"{prefix} {measure} low", f"{prefix} {measure} high"),
                                iqm_interval(at[column])))
        row["lowest balance"] = min(iqm_interval(group["completed"])[0] for step, group in run.groupby("step") if step > 0)
        rows[name] = row
    return pd.DataFrame(rows).T


def idp_headroom(priors: pd.DataFrame, lqr: pd.DataFrame) -> str:
    """One sentence: how often the double pendulum's prior (``model_knowledge_priors.csv``, the task's condition,
    squashed as the PK actors apply it) and the exact-parameter LQR (``idp_lqr.csv``) balance from the same
    evaluation starts of the training distribution, and how many of the exact LQR's falls hit the rail."""
    prior = priors[(priors["env"] == DOUBLE_PENDULUM) & (priors["condition"] == "task")].iloc[0]
    falls = lqr[lqr["fell"].astype(bool)]
    return (f"From the {len(lqr)} starts of the training distribution on which the classical controllers are "
            f"evaluated, the prior (the LQR on ψ₀, squashed as the PK actors apply it) balances "
            f"{share(prior['squashed_balanced'])} and the exact-parameter LQR {share(1 - len(falls) / len(lqr))}; "
            f"{int((falls['rail_hits'] > 0).sum())} of the exact LQR's {len(falls)} falls hit the rail. So identifying ψ "
            "exactly would raise the prior's balance rate by that difference only; improving further takes a policy "
            "other than the exact LQR, learned by δu or by a ψ away from the true one.")


FINAL_PARTS = {"final": "as trained", "learned-psi": "δu removed", "initial": "the prior of step 0"}
"""``idp_final_actors.csv``'s parts as the results page names them."""

IDP_LABELS = (idp_cost_table.LABELS | {job.name: job.label for job in idp_curves.jobs(quick=False)}
              | {idp_early_actors.early(job).name: job.label for job in idp_early_actors.curve_jobs()})
"""Display name of each policy of the double pendulum's curves and cost table (and of their PK jobs retrained to
5 000 steps, :mod:`~pkpaper.experiments.idp_early_actors`, by their curve job's name)."""


def final_actors_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per policy of ``idp_final_actors.csv`` (its label), the IQM [95 %] over seeds of the share of balanced episodes
    and of the mean return, for each part it has."""
    rows = {}
    for (policy, part), runs in table.groupby(["policy", "part"], sort=False):
        balance, score = iqm_interval(runs["completed"]), iqm_interval(runs["return"])
        rows.setdefault(IDP_LABELS[policy], {})[f"{FINAL_PARTS[part]}: balanced, return"] = (
            f"{share(balance[0])} [{share(balance[1])}, {share(balance[2])}], {interval(*score)}")
    return pd.DataFrame(rows).T.fillna("")


def _curve_episodes() -> int:
    """The evaluation episodes per seed of the double pendulum's PK curves (:mod:`~pkpaper.experiments.idp_curves`)."""
    return next(job.eval_episodes for job in idp_curves.jobs(quick=False) if job.is_pk)


def final_actors_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``idp_final_actors``; one sentence where its summary is not stored."""
    head = ("The final actors over many starts (`pkpaper/experiments/idp_final_actors.py`, a question asked after the "
            "curves' runs and stated before this evaluation): the curves evaluate "
            f"{_curve_episodes()} episodes per seed, so each seed's balance rate moves in steps of 1/{_curve_episodes()}. "
            "Each run's final actor plays "
            f"{idp_final_actors.EPISODES} episodes from its own evaluation starts, the PK actors also with δu removed "
            "and as the prior of step 0 (δu removed, ψ at ψ₀); IQM [95 %] over seeds")
    if "final_actors" not in tables:
        return [head + ". Its summary `idp_final_actors.csv` is not stored yet (`make studies` writes it)."]
    table = tables["final_actors"]
    verdicts = idp_final_actors.reading(table)
    return [head + ":", markdown(final_actors_table(table)),
            "Reading, per PK agent against its prior of step 0: "
            + "; ".join(f"{IDP_LABELS[policy]}: {verdict}" for policy, verdict in verdicts.items()) + "."]


def early_actors_test(table: pd.DataFrame, policy: str) -> tuple[bool, str]:
    """The claims table's improvement test on `policy`'s rows of ``idp_early_actors.csv``: whether its actors at
    5 000 steps lie above its prior's intervals in IQM return and balance rate, and the numbers, as text."""
    runs = idp_early_actors.test_rows(table, policy)
    prior, at = runs[runs["step"] == 0], runs[runs["step"] == idp_early_actors.STEPS]
    return (recipe_fit_region.improves(runs, idp_early_actors.STEPS),
            f"return {iqm_interval(at['return'])[0]:.0f} vs prior {interval(*iqm_interval(prior['return']))}, "
            f"balance {share(iqm_interval(at['completed'])[0])} vs prior {share_interval(*iqm_interval(prior['completed']))}")


MANY_START_STAGES = {"prior of step 0": ("early", "initial"), f"at {thousands(idp_early_actors.STEPS)}": ("early", "final"),
                     f"at {thousands(idp_curves.STEPS['pk-sac'])}": ("final", "final")}
"""The stages of :func:`many_start_balance`: which table (``idp_early_actors.csv`` or ``idp_final_actors.csv``) and
part each reads."""


def many_start_balance(early: pd.DataFrame, final: pd.DataFrame) -> pd.DataFrame:
    """Each double-pendulum PK run's share of balanced episodes over the same many starts (its own evaluation starts) at
    each of :data:`MANY_START_STAGES`: columns label (the curve job's display name), seed, stage, completed, and
    ``iqm`` (over the label's seeds at that stage)."""
    early = early.assign(policy=early["policy"].str.removesuffix(f"-{idp_early_actors.SUFFIX}"))
    tables = {"early": early, "final": final}
    rows = []
    for stage, (source, part) in MANY_START_STAGES.items():
        table = tables[source]
        for policy in early["policy"].unique():
            runs = table[(table["policy"] == policy) & (table["part"] == part)]
            rows += [{"label": IDP_LABELS[policy], "seed": seed, "stage": stage, "completed": value,
                      "iqm": iqm_interval(runs["completed"])[0]} for seed, value in zip(runs["seed"], runs["completed"])]
    return pd.DataFrame(rows)


def early_actors_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``idp_early_actors``; one sentence where its summary is not stored."""
    steps = thousands(idp_early_actors.STEPS)
    head = (f"The PK actors at {steps} steps over many starts (`pkpaper/experiments/idp_early_actors.py`, a question "
            "asked after the curves' runs and stated before these): each PK job of the curves trained again to "
            f"{steps} steps, its actor then playing {idp_final_actors.EPISODES} episodes from its own evaluation starts, "
            "also with δu removed and as the prior of step 0; IQM [95 %] over seeds")
    if "early_actors" not in tables:
        return [head + ". Its summary `idp_early_actors.csv` is not stored yet (`make studies` writes it)."]
    table = tables["early_actors"]
    runs = table.drop_duplicates(["policy", "seed"])
    verdicts = idp_early_actors.reading(table)
    return [head + ":", markdown(final_actors_table(table)),
            f"Retrained, {int(runs['same_as_curve'].sum())} of {len(runs)} runs log their curve run's evaluations up to "
            f"{steps} steps bit for bit. Reading, per PK agent against its prior of step 0 (the claims table's improvement "
            "test on these episodes): " + "; ".join(f"{IDP_LABELS[policy]}: {verdict}" for policy, verdict in verdicts.items())
            + "."]


EXACT_START = model_knowledge.PREFIX + "eps-0"
"""The model-knowledge condition whose PK agents start from the exact ψ: the ablation of the double pendulum's
improvement target (is ψ's error what keeps the agents from improving?)."""


def idp_exact_start(logs: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> str:
    """One sentence: whether the double pendulum's PK agents with the recipe improve on their prior by step `by`
    when they start from the exact ψ (the logs of the model-knowledge condition :data:`EXACT_START`), by the test
    of the claims table's improvement row (return and balance rate above the prior's 95 % interval)."""
    algorithms = ("pk-sac", "pk-td3")
    table = idp_improvement(logs, by, names=[f"{pk}-{EXACT_START}" for pk in algorithms])
    parts = []
    for pk in algorithms:
        row = table.loc[f"{pk}-{EXACT_START}"]
        improved = row["at return"] > row["prior return high"] and row["at balance"] > row["prior balance high"]
        parts.append(f"{pk.upper()} balances {share(row['prior balance'])} at step 0 and "
                     f"{share(row['at balance'])} at {thousands(by)} (return "
                     f"{interval(row['prior return'], row['prior return low'], row['prior return high'])} → "
                     f"{row['at return']:.0f}; {'above' if improved else 'not above'} the prior's interval)")
    return ("The same test on the PK agents of the model-knowledge study started from the exact ψ (its condition "
            f"`{EXACT_START.removeprefix(model_knowledge.PREFIX)}`), which asks whether ψ's error is what keeps them from "
            f"improving: {'; '.join(parts)}.")


STRENGTH_LADDER = pk_ablation.STRENGTH_LADDER


def keep_improve_table(logs: pd.DataFrame, per_run: pd.DataFrame, by: int = IMPROVEMENT_STEP,
                       variants: tuple[str, ...] = STRENGTH_LADDER) -> pd.DataFrame:
    """The double pendulum's PK agents in the ablation's `variants` (default :data:`STRENGTH_LADDER`; rows: variant label
    and agent), from the ablation's logs and ``pk_ablation.csv``'s rows (`per_run`, for the calibrated fraction f): the
    δu penalty's weight relative to the recipe's (``weight``), :func:`idp_improvement`'s columns at step `by`, and the claims table's two tests, ``keeps``
    (the lowest IQM balance rate after step 0 at least the prior's − :data:`KEEP_MARGIN`) and ``improves`` (the IQM
    return and balance rate at `by` above the prior's 95 % intervals). Variants without runs are left out."""
    pendulum = per_run[per_run["env"] == DOUBLE_PENDULUM]
    fraction = pendulum.loc[pendulum["variant"] == "recipe-no-exploration-units", "exploration"].median()
    weights = {"recipe": "1", **{pk_ablation.strength_variant(k): f"1/{k}" for k in pk_ablation.PENALTY_WEAKENINGS},
               "recipe-no-exploration-units": f"f² = 1/{1 / fraction**2:.0f}" if pd.notna(fraction) else "f²",
               "recipe-no-residual-penalty": "0", pk_ablation.WIDE_STARTS: "1"}
    weights.update({pk_ablation.replication_variant(v): weights[v] for v in pk_ablation.REPLICATED})
    present = set(logs.loc[logs["env"] == DOUBLE_PENDULUM, "algo"]) if len(logs) else set()
    rows = []
    for variant in variants:
        for pk in pk_ablation.ALGORITHMS[DOUBLE_PENDULUM]:
            name = f"{pk}-{pk_ablation.PREFIX}{variant}"
            if name not in present:
                continue
            row = idp_improvement(logs[logs["env"] == DOUBLE_PENDULUM], by, names=[name]).iloc[0]
            rows.append({"variant": pk_ablation.LABELS[variant], "algo": pk.upper(), "weight": weights[variant],
                         **row.drop("label").astype(float).to_dict(),
                         "keeps": bool(row["lowest balance"] >= row["prior balance"] - KEEP_MARGIN),
                         "improves": bool(row["at return"] > row["prior return high"]
                                          and row["at balance"] > row["prior balance high"])})
    if not rows:
        raise ValueError(f"no run of the ablation's variants {list(variants)} on the double pendulum: run `python -m "
                         "pkpaper reproduce pk_ablation`")
    return pd.DataFrame(rows).set_index(["variant", "algo"])


def keep_improve_summary(table: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> pd.DataFrame:
    """:func:`keep_improve_table` as the results page shows it: per variant, the penalty's weight and, per agent,
    the prior's → the lowest IQM balance rate, and the IQM balance rate and return at `by` against the prior's."""
    wide = {}
    for (variant, algo), row in table.iterrows():
        cells = wide.setdefault(variant, {"δu penalty × the recipe's": row["weight"]})
        cells[f"{algo}: prior → lowest balance"] = (f"{share(row['prior balance'])} → {share(row['lowest balance'])} "
                                                    f"({'keeps' if row['keeps'] else 'falls'})")
        cells[f"{algo} at {thousands(by)}: balance, return"] = (
            f"{share(row['at balance'])}, {row['at return']:.0f} "
            f"({'above' if row['improves'] else 'not above'} the prior's {share(row['prior balance high'])}, "
            f"{row['prior return high']:.0f})")
    return pd.DataFrame(wide).T


def penalty_strength_reading(table: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> str:
    """One sentence from :func:`keep_improve_table` of :data:`STRENGTH_LADDER`, by the reading that
    :data:`~pkpaper.experiments.pk_ablation.PENALTY_WEAKENINGS` states before the runs: which strengths keep the prior
    for both agents, which rise above it for either, and whether one does both for both."""
    variants = list(dict.fromkeys(table.index.get_level_values("variant")))
    by_variant = {v: table.xs(v, level="variant") for v in variants}
    keep = [v for v in variants if by_variant[v]["keeps"].all()]
    both = [v for v in keep if by_variant[v]["improves"].all()]
    rise = [f"{v} ({', '.join(by_variant[v].index[by_variant[v]['improves']])})" for v in variants
            if by_variant[v]["improves"].any()]
    listed = lambda names: "; ".join(names) if names else "none"  # noqa: E731
    head = (f"Along the δu penalty's strength, the prior is kept by both agents under: {listed(keep)}; an agent rises "
            f"above the prior's interval by {thousands(by)} steps under: {listed(rise)}. ")
    if both:
        return head + (f"Both hold for both agents under {listed(both)}: the recipe's β is what stands between the "
                       "recipe and the paper's claim of improvement.")
    return head + ("No strength does both for both agents: keeping the prior and improving on it do not meet along "
                   "the penalty's strength within these runs.")


def prior_phase(logs: pd.DataFrame, jobs: list[Job]) -> str:
    """One sentence on the reading of Fig. 3b that the paper leaves open: the off-policy agents make no gradient
    update before ``update_after`` steps (Spinning Up's 1 000), so a PK curve over the steps before it is the
    untrained prior's. Checks, in the logs of `jobs`' PK runs, that every evaluation before that step equals the
    run's step-0 evaluation, and says over which steps."""
    evals = logs[logs["kind"] == "eval"]
    starts = {job.hyperparameters().update_after for job in jobs if job.is_pk}
    if len(starts) != 1:
        raise ValueError(f"the PK runs start updating at different steps {sorted(starts)}")
    start = starts.pop()
    names = sorted({job.name for job in jobs if job.is_pk})
    runs = evals[evals["algo"].isin(names)]
    before = runs[runs["step"] < start]
    first = runs[runs["step"] == 0].set_index(["algo", "seed"])["return"]
    constant = bool((before.set_index(["algo", "seed"])["return"] == first.reindex(
        pd.MultiIndex.from_frame(before[["algo", "seed"]]))).all())
    before_steps = sorted(before["step"].unique())
    return (f"A reading of Fig. 3b: the paper shows the PK agents over steps 0–1 000 only, and with Spinning Up's "
            f"`update_after` = {thousands(start)} no gradient update happens before step {thousands(start)}, so those curves "
            f"may be the untrained prior's. In ours, every evaluation of every PK run at steps "
            f"{', '.join(thousands(step) for step in before_steps)} "
            + ("equals its step-0 evaluation, the prior's." if constant else "does not all equal its step-0 evaluation."))


def experience_counts(logs: pd.DataFrame, horizon: int, steps=EXPERIENCE_STEPS) -> pd.DataFrame:
    """Per run label and step of `steps`: the median over seeds of the training episodes a run had finished by
    that step and of those among them that fell (ended before `horizon` steps), the data from which an agent can
    learn to catch a fall; columns label, step, episodes, falls, NaN where the runs end before the step."""
    train = logs[logs["kind"] == "train"]
    rows = []
    for label, runs in train.groupby("label", sort=False):
        for step in steps:
            if logs.loc[logs["label"] == label, "step"].max() < step:
                rows.append({"label": label, "step": step, "episodes": np.nan, "falls": np.nan})
                continue
            seen = runs[runs["step"] <= step].groupby("seed")
            episodes = seen.size().reindex(runs["seed"].unique(), fill_value=0)
            falls = seen["length"].apply(lambda lengths: int((lengths < horizon).sum())).reindex(episodes.index,
                                                                                              fill_value=0)
            rows.append({"label": label, "step": step, "episodes": float(episodes.median()),
                         "falls": float(falls.median())})
    return pd.DataFrame(rows)


def training_experience(logs: pd.DataFrame, horizon: int, steps=EXPERIENCE_STEPS) -> pd.DataFrame:
    """:func:`experience_counts` as ``"episodes (falls)"`` text per run label (rows) and ``by <step>`` (columns),
    empty where the runs end before the step."""
    counts = experience_counts(logs, horizon, steps)
    cells = counts.assign(column="by " + counts["step"].map(thousands),
                          cell=[f"{e:.0f} ({f:.0f})" if pd.notna(e) else "" for e, f in zip(counts["episodes"], counts["falls"])])
    table = cells.pivot(index="label", columns="column", values="cell")
    return table.reindex(index=list(dict.fromkeys(counts["label"])), columns=list(dict.fromkeys(cells["column"]))) \
        .rename_axis(None).rename_axis(None, axis=1)


def residual_share(logs: pd.DataFrame, steps=EXPERIENCE_STEPS) -> pd.DataFrame:
    """How far training moved each PK actor from its prior: per run label and step of `steps` at which its runs
    evaluate, the IQM over seeds of δu's root-mean-square over the prior's (the evaluation's ``residual_rms`` /
    ``prior_rms``, the actor's own diagnostics on the states it visits) with its 95 % interval; columns label,
    step, iqm, low, high. Runs without the diagnostics (baselines) are left out."""
    evals = logs[(logs["kind"] == "eval") & logs["prior_rms"].notna() & logs["step"].isin(steps)]
    rows = [{"label": label, "step": step,
             **dict(zip(("iqm", "low", "high"), iqm_interval((at["residual_rms"] / at["prior_rms"]).to_numpy())))}
            for (label, step), at in evals.groupby(["label", "step"], sort=False)]
    return pd.DataFrame(rows)


def residual_share_markdown(shares: pd.DataFrame) -> str:
    """:func:`residual_share` as a table of ``IQM [low, high]`` per label and step, and a sentence with the
    largest IQM share with the recipe and as printed."""
    text = shares.assign(cell=lambda f: [f"{r.iqm:.3f} [{r.low:.3f}, {r.high:.3f}]" for r in f.itertuples()],
                         step=lambda f: "at " + f["step"].map(thousands))
    table = text.pivot(index="label", columns="step", values="cell").reindex(
        index=list(dict.fromkeys(shares["label"])), columns=list(dict.fromkeys(text["step"]))).fillna("")
    printed = shares["label"].str.endswith("(as printed)")
    reading = (f"With the recipe the IQM share stays at or below {shares.loc[~printed, 'iqm'].max():.3f}; "
               f"as printed it reaches {shares.loc[printed, 'iqm'].max():.2f}.")
    return markdown(table.rename_axis(None).rename_axis(None, axis=1)) + "\n\n" + reading


def balance_curves(logs: pd.DataFrame) -> pd.DataFrame:
    """Per run label and evaluation step: the balance rate (each seed's share of evaluation episodes that
    balanced the whole horizon, the logs' ``completed``) as :func:`~pkpaper.stats.iqm_curves` gives it, IQM
    [95 %] over seeds."""
    return iqm_curves(logs, "completed", by="label")


def idp_table(evaluations: pd.DataFrame) -> pd.DataFrame:
    """The paper's claim beside ours: the PK agents at 1 000 steps, SAC and TD3 at 80 000."""
    labels = {name: name.upper() for name in ("pk-sac", "pk-td3", "sac", "td3")}

    def at(label, step):
        row = evaluations.loc[(label, step)]
        return f"{interval(row['return IQM'], row['95% low'], row['95% high'])}, balanced {share(row['balance IQM'])}"
    rows = {}
    for name, label in labels.items():
        pk = name.startswith("pk-")
        rows[label] = {"paper": IDP_PAPER[name],
                       "ours as printed": at(f"{label} (as printed)", 1000) if pk else at(label, idp_curves.STEPS[name]),
                       "ours with the recipe": at(label, 1000) if pk else "(no prior: the same runs)"}
    return pd.DataFrame(rows).T


# ---------------------------------------------------------------------------------------------
# Table I

def cost_statistics(episodes: pd.DataFrame, labels: dict[str, str] = idp_cost_table.LABELS) -> pd.DataFrame:
    """Per start and policy of ``idp_cost_table.csv`` (or a table of its columns; `labels`: policy → display name):
    mean and std (over seeds) of the return, the number of policies, how many fell, how many touched the rail, the
    mean length."""
    episodes = episodes.assign(rail=episodes["rail_hits"] > 0, label=episodes["policy"].map(labels))
    return episodes.groupby(["initial_velocity", "label"], sort=False).agg(
        mean=("return", "mean"), std=("return", lambda r: r.std(ddof=0)), policies=("return", "count"),
        fell=("fell", "sum"), rail=("rail", "sum"), length=("length", "mean"))


def cost_table(statistics: pd.DataFrame) -> pd.DataFrame:
    """Table I: the paper beside ours (mean ± std over the seeds' policies; falls and rail contacts)."""
    paper = idp_cost_table.PAPER
    table = pd.DataFrame(index=paper.index)

    def ours(label):
        return cost_cells(statistics, label, paper.index)
    for policy in ("LQR", "PK-SAC", "PK-TD3"):
        table[f"{policy} (paper)"] = paper[policy].map(lambda x: f"{x:.0f}")
        if policy == "LQR":
            table["LQR (ours)"] = ours("LQR")
            table["LQR rail-aware (ours)"] = ours("LQR (rail-aware)")
        else:
            table[f"{policy} (ours as printed)"] = ours(f"{policy} (as printed)")
            table[f"{policy} (ours with the recipe)"] = ours(policy)
    table.index.name = "initial velocity"
    return table


def cost_cells(statistics: pd.DataFrame, label: str, starts) -> list[str]:
    """`label`'s cells of a cost table from :func:`cost_statistics`, one per start of `starts`: mean ± std over the
    seeds' policies, falls and rail contacts."""
    at = statistics.xs(label, level="label").loc[starts]
    spread = [f" ± {s:.0f}" if n > 1 else "" for s, n in zip(at["std"], at["policies"])]
    return [f"{m:.0f}{s} (fell {f}/{n}, rail {r}/{n})"
            for m, s, f, r, n in zip(at["mean"], spread, at["fell"], at["rail"], at["policies"])]


def table_one_test(statistics: pd.DataFrame, label: str, lqr: str = "LQR") -> tuple[bool, int, int, float]:
    """The Table I target for `label` in :func:`cost_statistics`: (passes, rows above the exact LQR, rows, fall
    share); it passes when it is above `lqr` on every start and falls in at most half the episodes."""
    at, reference = statistics.xs(label, level="label"), statistics.xs(lqr, level="label")["mean"]
    above = at["mean"] > reference.loc[at.index]
    fall_share = float(at["fell"].sum() / at["policies"].sum())
    return bool(above.all()) and fall_share <= 0.5, int(above.sum()), len(above), fall_share


WIDE_LABEL = "{} (wider training starts)"
"""Display name of an agent of :data:`~pkpaper.experiments.pk_ablation.WIDE_STARTS`, formatted with its label."""


def wide_starts_costs(table_one: pd.DataFrame, wide: pd.DataFrame) -> pd.DataFrame:
    """:func:`cost_statistics` of the cost table's exact LQR and agents with the recipe (``idp_cost_table.csv``,
    `table_one`) and of the agents trained from the wider starts (``pk_ablation_cost_table.csv``, `wide`)."""
    names = {job.name: WIDE_LABEL.format(job.algo.upper()) for job in pk_ablation.jobs(quick=False)
             if job.variant == pk_ablation.PREFIX + pk_ablation.WIDE_STARTS}
    return pd.concat([cost_statistics(table_one[table_one["policy"].map(idp_cost_table.LABELS).isin(
        ["LQR", "PK-SAC", "PK-TD3"])]), cost_statistics(wide[wide["policy"].isin(names)], names)])


def strength_costs(table_one: pd.DataFrame, costs: pd.DataFrame, parts: pd.DataFrame,
                   variants: tuple[str, ...] = STRENGTH_LADDER) -> pd.DataFrame:
    """The Table I target's tests (:func:`table_one_test`, against the exact LQR of ``idp_cost_table.csv``, `table_one`)
    on the final actors of the ablation's `variants` (default: the δu penalty's strengths, :data:`STRENGTH_LADDER`;
    from ``pk_ablation_cost_table.csv``, `costs`), rows: variant label and agent: the rows above the LQR (``above``, of ``rows``), the share of episodes
    that fell (``fell``), whether it ``passes``, and the share that fell with δu removed (``psi alone fell``, the
    part ``learned-psi`` of ``pk_ablation_cost_table_parts.csv``, `parts`). Variants without stored policies are
    left out."""
    names = {job.name: (job.variant.removeprefix(pk_ablation.PREFIX), job.algo.upper())
             for job in pk_ablation.jobs(quick=False) if job.env_id == DOUBLE_PENDULUM
             and job.variant.removeprefix(pk_ablation.PREFIX) in variants and job.name in set(costs["policy"])}
    if not names:
        raise ValueError(f"pk_ablation_cost_table.csv holds no policy of the variants {list(variants)}: run `python -m "
                         "pkpaper reproduce pk_ablation`")
    lqr = table_one[table_one["policy"] == idp_cost_table.LQR]
    statistics = pd.concat([cost_statistics(lqr), cost_statistics(costs[costs["policy"].isin(names)],
                                                                   {name: name for name in names})])
    alone = parts[parts["part"] == "learned-psi"].groupby("policy")["fell"].mean()
    rows = []
    for variant in variants:
        for name, (of, algo) in names.items():
            if of == variant:
                passes, above, count, fell = table_one_test(statistics, name)
                rows.append({"variant": pk_ablation.LABELS[variant], "algo": algo, "above": above, "rows": count,
                             "fell": fell, "passes": passes, "psi alone fell": float(alone[name])})
    return pd.DataFrame(rows).set_index(["variant", "algo"])


def strength_costs_summary(table: pd.DataFrame) -> pd.DataFrame:
    """:func:`strength_costs` as the results page shows it: per variant and agent, the rows above the exact LQR, the
    share of episodes that fell, whether the target passes, and the falls of the learned ψ alone."""
    wide = {}
    for (variant, algo), row in table.iterrows():
        wide.setdefault(variant, {})[f"{algo} from Table I's starts"] = (
            f"above on {row['above']}/{row['rows']} rows, fell {share(row['fell'])} "
            f"({'passes' if row['passes'] else 'fails'}); learned ψ alone fell {share(row['psi alone fell'])}")
    return pd.DataFrame(wide).T


def penalty_cost_reading(costs: pd.DataFrame, kept: pd.DataFrame) -> str:
    """One sentence by the reading that :data:`~pkpaper.experiments.pk_ablation.COST_TABLE_VARIANTS` states: per agent,
    the strengths under which its final actors pass the Table I target's tests (`costs`, :func:`strength_costs`), and
    of them those that also keep its prior on the training starts (`kept`, :func:`keep_improve_table`)."""
    agents = list(dict.fromkeys(costs.index.get_level_values("algo")))
    listed = lambda names: ", ".join(f"“{name}”" for name in names) if names else "none"  # noqa: E731
    texts, holds = [], {}
    for algo in agents:
        passing = [variant for variant, row in costs.xs(algo, level="algo").iterrows() if row["passes"]]
        holds[algo] = [variant for variant in passing if (variant, algo) in kept.index and kept.loc[(variant, algo), "keeps"]]
        texts.append(f"{algo} passes under: {listed(passing)} (with its prior kept: {listed(holds[algo])})")
    head = "From Table I's starts, along the δu penalty's strength, " + "; ".join(texts) + ". "
    if not any(holds.values()):
        return head + "No strength passes Table I with the prior kept for either agent."
    verdicts = []
    for algo in agents:
        if not holds[algo]:
            verdicts.append(f"for {algo} no strength does")
            continue
        ladder = list(costs.xs(algo, level="algo").index)
        neighbours = [ladder[i + step] for variant in holds[algo] for step in (-1, 1)
                      if 0 <= (i := ladder.index(variant)) + step < len(ladder)
                      and ladder[i + step] not in holds[algo]]
        failing = [v for v in dict.fromkeys(neighbours) if not costs.loc[(v, algo), "passes"]]
        verdicts.append(f"for {algo} {listed(holds[algo])} does" + (
            f", but not the strengths beside it ({listed(failing)}): a point of the ladder, not a trend along β"
            if failing else ""))
    return head + "Passing Table I with the prior kept: " + "; ".join(verdicts) + "."


REPLICATIONS = pk_ablation.REPLICATIONS


def replication_reading(costs: pd.DataFrame, kept: pd.DataFrame, original_costs: pd.DataFrame,
                        original_kept: pd.DataFrame, point: str = pk_ablation.strength_variant(10)) -> str:
    """One sentence by the reading that :data:`~pkpaper.experiments.pk_ablation.REPLICATED` states before its runs: on
    the fresh seeds (`costs`, :func:`strength_costs` of :data:`REPLICATIONS`; `kept`, :func:`keep_improve_table` of
    them), which strengths pass Table I and keep the prior, beside the same on seeds 0–4 (`original_costs`,
    `original_kept`), and whether the pass at `point` (÷ 10) replicates, and as a lone point."""
    agent = "PK-SAC"
    label = lambda variant: pk_ablation.LABELS[variant]  # noqa: E731
    replicated = {variant: label(pk_ablation.replication_variant(variant)) for variant in pk_ablation.REPLICATED}

    def tests(table, keep, variant_label):
        return bool(table.loc[(variant_label, agent), "passes"]), bool(keep.loc[(variant_label, agent), "keeps"])

    def cells(table, keep, labels):
        return "; ".join(f"“{labels[v]}” {'passes' if p else 'fails'} Table I and {'keeps' if k else 'loses'} the prior"
                         for v in pk_ablation.REPLICATED for p, k in [tests(table, keep, labels[v])])
    originals = {variant: label(variant) for variant in pk_ablation.REPLICATED}
    first, last = pk_ablation.SEEDS[0], pk_ablation.SEEDS[-1]
    text = (f"{agent} on the fresh seeds: {cells(costs, kept, replicated)}. On seeds {first}–{last}: "
            f"{cells(original_costs, original_kept, originals)}. ")
    passes, keeps = tests(costs, kept, replicated[point])
    neighbours = [v for v in pk_ablation.REPLICATED if v not in ("recipe", point)]
    beside = [v for v in neighbours if tests(costs, kept, replicated[v])[0]]
    if not (passes and keeps):
        return text + f"The pass at “{label(point)}” on seeds {first}–{last} does not replicate on the fresh seeds."
    if beside:
        return text + (f"The pass at “{label(point)}” replicates, and is not a lone point: "
                       f"{', '.join(f'“{replicated[v]}”' for v in beside)} passes Table I too.")
    return text + f"The pass at “{label(point)}”, and the fails beside it, replicate on the fresh seeds."


def replication_section(t: dict) -> list[str]:
    """The results page's paragraphs on the replication of the strengths on fresh seeds
    (:data:`~pkpaper.experiments.pk_ablation.REPLICATED`), or a line saying that its runs are still to come."""
    seeds = pk_ablation.REPLICATION_SEEDS
    strengths = ", ".join(f"“{pk_ablation.LABELS[v]}”" for v in pk_ablation.REPLICATED)
    head = (f"PK-SAC under {strengths} rerun on fresh seeds {seeds[0]}–{seeds[-1]} "
            "(`pk_ablation.REPLICATED`, whose docstring states the question and the reading before the runs): the tests "
            "above on the training starts and from Table I's starts.")
    if "replication_costs" not in t:
        return [head + " Its runs are still to come (`python -m pkpaper reproduce pk_ablation`)."]
    return [head, markdown(keep_improve_summary(t["replication_kept"]).drop(columns="δu penalty × the recipe's")),
            markdown(strength_costs_summary(t["replication_costs"])),
            replication_reading(t["replication_costs"], t["replication_kept"], t["strength_costs"], t["penalty_strength"])]


def wide_starts_table(costs: pd.DataFrame) -> pd.DataFrame:
    """The cost table's starts (rows): the exact LQR and each agent with the recipe beside it trained from the wider
    starts, from :func:`wide_starts_costs`."""
    starts = list(dict.fromkeys(costs.index.get_level_values("initial_velocity")))
    columns = ["LQR"] + [label for pk in ("PK-SAC", "PK-TD3") for label in (pk, WIDE_LABEL.format(pk))]
    table = pd.DataFrame({label: cost_cells(costs, label, starts) for label in columns}, index=starts)
    table.index.name = "initial velocity"
    return table


def wide_starts_reading(costs: pd.DataFrame, kept: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> str:
    """One sentence by the reading that :data:`~pkpaper.experiments.pk_ablation.WIDE_STARTS` states before its runs: per
    agent, the keep and improve tests on its own starts (`kept`, :func:`keep_improve_table` of that variant) and
    the Table I target's tests from the cost table's starts (`costs`, :func:`wide_starts_costs`)."""
    parts, passes = [], True
    for pk in ("PK-SAC", "PK-TD3"):
        row = kept.xs(pk, level="algo").iloc[0]
        ok, above, rows, fell = table_one_test(costs, WIDE_LABEL.format(pk))
        passes &= ok
        parts.append(f"{pk} {'keeps' if row['keeps'] else 'loses'} its prior on those starts (lowest "
                     f"{share(row['lowest balance'])}, prior {share(row['prior balance'])}), "
                     f"{'rises' if row['improves'] else 'does not rise'} above it by {thousands(by)} steps, and from the "
                     f"cost table's starts is above the exact LQR on {above}/{rows} rows, falling in {share(fell)}")
    verdict = ("Both pass the cost table's tests: the narrow training starts were what kept the recipe from Table I's "
               "claim." if passes else "Not both pass the cost table's tests: the narrow training starts are not enough "
               "to explain the recipe's gap on Table I.")
    return "Trained from the wider starts, " + "; ".join(parts) + ". " + verdict


def cost_reading(statistics: pd.DataFrame) -> str:
    """One sentence from :func:`cost_statistics`: over all starts, how many episodes each policy of Table I
    fell in and how many of those touched the rail (the ±1 m limit no partial model contains)."""
    totals = statistics.groupby(level="label", sort=False)[["policies", "fell", "rail"]].sum()
    shown = [label for label in ("PK-SAC", "PK-TD3", "LQR", "LQR (rail-aware)", "PK-SAC (as printed)",
                                 "PK-TD3 (as printed)") if label in totals.index]
    parts = [f"{label} fell in {int(totals.loc[label, 'fell'])} of {int(totals.loc[label, 'policies'])} episodes "
             f"(the cart against the rail in {int(totals.loc[label, 'rail'])})" for label in shown]
    starts = statistics.index.get_level_values("initial_velocity").nunique()
    return f"Over the {starts} starts: " + "; ".join(parts) + "."


PART_LABELS = {"initial": "prior (ψ₀, δu removed)", "learned-psi": "learned ψ, δu removed",
               "final": "final actor (learned ψ and δu)"}
"""Column names of :func:`cost_parts`, from the prior to the trained actor."""


def cost_parts(episodes: pd.DataFrame, parts: pd.DataFrame) -> pd.DataFrame:
    """Each PK agent of Table I taken apart (``idp_cost_table_parts.csv``, `parts`, beside its final actors in
    ``idp_cost_table.csv``, `episodes`): per agent (rows, with the recipe and as printed) and part (columns,
    :data:`PART_LABELS`), over its seeds' policies and the starts, the episodes, how many fell, how many touched the
    rail and the mean return."""
    final = episodes[episodes["policy"].isin(parts["policy"].unique())].assign(part="final")
    both = pd.concat([parts, final], ignore_index=True)
    both = both.assign(rail=both["rail_hits"] > 0, label=both["policy"].map(idp_cost_table.LABELS))
    totals = both.groupby(["label", "part"], sort=False).agg(episodes=("return", "count"), fell=("fell", "sum"),
                                                            rail=("rail", "sum"), mean=("return", "mean"))
    return totals.astype({"episodes": int, "fell": int, "rail": int})


def cost_parts_table(totals: pd.DataFrame) -> pd.DataFrame:
    """:func:`cost_parts` as a table: per agent and part, the falls (of the episodes), the rail contacts and the mean
    return."""
    cells = pd.Series({key: f"fell {row.fell}/{row.episodes} (rail {row.rail}), {row.mean:.0f}"
                       for key, row in zip(totals.index, totals.itertuples())}).unstack()
    table = cells.loc[list(dict.fromkeys(totals.index.get_level_values("label"))), list(PART_LABELS)]
    table.index.name = ""
    return table.rename(columns=PART_LABELS)


def _change(removed: int) -> str:
    return f"removes {removed}" if removed > 0 else f"adds {-removed}" if removed < 0 else "changes none"


def cost_parts_reading(totals: pd.DataFrame) -> str:
    """Sentences from :func:`cost_parts`: per agent, its falls from Table I's starts as its prior, with its learned ψ
    alone and as trained, and so how many of the prior's falls its learned ψ and then its δu remove (or add); then
    whether the agents with the recipe act as their prior does on these starts (neither part removes a fall)."""
    labels = list(dict.fromkeys(totals.index.get_level_values("label")))
    texts, recipe_kept = [], True
    for label in labels:
        initial, learned, final = (int(totals.loc[(label, part), "fell"]) for part in ("initial", "learned-psi", "final"))
        n = int(totals.loc[(label, "final"), "episodes"])
        texts.append(f"{label} falls in {initial}/{n} as its prior, {learned}/{n} with its learned ψ alone and {final}/{n} "
                     f"as trained: its ψ {_change(initial - learned)}, its δu then {_change(learned - final)}")
        if "as printed" not in label:
            recipe_kept &= learned >= initial and final >= initial
    verdict = ("Neither part of an agent with the recipe removes one of its prior's falls: on these starts they act as "
               "their prior does." if recipe_kept else "Some part of an agent with the recipe removes some of its "
               "prior's falls.")
    return "; ".join(texts) + ". " + verdict


# ---------------------------------------------------------------------------------------------
# Mecanum (paper §V-B, Table III, Fig. 6)

def mecanum_costs(episodes: pd.DataFrame, labels: dict[str, str] = mecanum_tracking.LABELS) -> pd.DataFrame:
    """Per start and policy label (`labels`: policy → display name): mean and std (over seeds) of the tracking
    cost on "real"."""
    labelled = episodes.assign(label=episodes["policy"].map(labels))
    stats = labelled.groupby(["start", "label"])["cost"].agg(["mean", lambda c: c.std(ddof=0)])
    stats.columns = ["mean", "std"]
    return stats


def mecanum_table(costs: pd.DataFrame) -> pd.DataFrame:
    """Table III: the paper's tracking errors and improvement beside ours, and the nominal LQR."""
    paper = mecanum_tracking.PAPER
    rows = {}
    for start in ("upper", "lower"):
        cost = lambda label: f"{costs.loc[(start, label), 'mean']:.2f} ± {costs.loc[(start, label), 'std']:.2f}"  # noqa: E731
        gain = lambda label: f"{improvement(costs.loc[(start, label), 'mean'], costs.loc[(start, 'SAC'), 'mean']):.1f} %"  # noqa: E731
        rows[start] = {"PK-SAC (paper)": f"{paper.loc[start, 'PK-SAC']:.2f}", "PK-SAC (ours as printed)": cost("PK-SAC (as printed)"),
                       "PK-SAC (ours with the recipe)": cost("PK-SAC"), "SAC (paper)": f"{paper.loc[start, 'SAC']:.2f}",
                       "SAC (ours)": cost("SAC"),
                       "improvement (paper)": f"{improvement(paper.loc[start, 'PK-SAC'], paper.loc[start, 'SAC']):.1f} %",
                       "improvement (ours as printed)": gain("PK-SAC (as printed)"),
                       "improvement (ours with the recipe)": gain("PK-SAC"),
                       "LQR nominal (ours)": f"{costs.loc[(start, 'LQR'), 'mean']:.2f}"}
    table = pd.DataFrame(rows).T
    table.index.name = "start"
    return table


def mecanum_improvement_intervals(episodes: pd.DataFrame, labels: dict[str, str] = mecanum_tracking.LABELS) -> pd.DataFrame:
    """Per start and PK-SAC variant (with the recipe, as printed): Table III's improvement over SAC with its 95 %
    bootstrap interval over seeds (:func:`~pkpaper.stats.improvement_interval`), and the paper's, so that a reader
    sees whether the seeds decide the claim either way."""
    labelled = episodes.assign(label=episodes["policy"].map(labels))
    paper = mecanum_tracking.PAPER
    rows = []
    for start in ("upper", "lower"):
        at = labelled[labelled["start"] == start]
        sac = at.loc[at["label"] == "SAC", "cost"].to_numpy()
        for label in ("PK-SAC", "PK-SAC (as printed)"):
            point, low, high = improvement_interval(at.loc[at["label"] == label, "cost"].to_numpy(), sac)
            rows.append({"start": start, "agent": label, "improvement over SAC": f"{point:.1f} %",
                         "95 % interval": f"[{low:.1f} %, {high:.1f} %]",
                         "paper": f"{improvement(paper.loc[start, 'PK-SAC'], paper.loc[start, 'SAC']):.1f} %"})
    return pd.DataFrame(rows)


def mecanum_parts_table(tracking: pd.DataFrame, parts: pd.DataFrame, jobs: list[Job] | None = None) -> pd.DataFrame:
    """The held-out Mecanum task's tracking cost on "real" (mean ± std over seeds) per start: the nominal LQR, PK-SAC
    with the recipe (``mecanum_tracking.csv``) and with the recipe less its weak-prior parts (``mecanum_parts.csv``);
    beside them the share of seeds whose cost is at most the LQR's from each start, and whether the mean is at most
    the LQR's from both (the held-out claim "no worse than the nominal LQR from either start"). `jobs` are the jobs of
    `parts`' runs (default :mod:`~pkpaper.experiments.mecanum_parts`')."""
    jobs = mecanum_parts.jobs(quick=False) if jobs is None else jobs
    labels = {**mecanum_tracking.LABELS, **{job.name: job.label for job in jobs}}
    episodes = pd.concat([tracking, parts[parts["policy"] != mecanum_tracking.LQR]])
    episodes = episodes.assign(label=episodes["policy"].map(labels))
    costs = mecanum_costs(episodes, labels)
    rows = ["LQR", "PK-SAC"] + list(dict.fromkeys(job.label for job in jobs))
    starts = ("upper", "lower")
    table = pd.DataFrame({start: {label: f"{costs.loc[(start, label), 'mean']:.2f} ± {costs.loc[(start, label), 'std']:.2f}"
                                  for label in rows} for start in starts})
    lqr = {start: costs.loc[(start, "LQR"), "mean"] for start in starts}
    for start in starts:
        runs = episodes[(episodes["start"] == start) & (episodes["label"] != "LQR")]
        at_most = (runs["cost"] <= lqr[start]).groupby(runs["label"])
        table[f"seeds ≤ LQR, {start}"] = {label: f"{int(at_most.sum()[label])}/{int(at_most.size()[label])}"
                                          for label in rows[1:]}
    table["no worse than the LQR from both starts"] = {
        label: "yes" if all(costs.loc[(start, label), "mean"] <= lqr[start] for start in starts) else "no"
        for label in rows[1:]}
    return table.fillna("")


def action_variation(steps: pd.DataFrame, start: str = "lower") -> pd.DataFrame:
    """Total variation Σ|a_{t+1} − a_t| of δv and δω from `start`, per agent label: mean and std
    over seeds (paper Fig. 6: PK-SAC's actions fluctuate less)."""
    runs = steps[(steps["start"] == start) & (steps["policy"] != mecanum_tracking.LQR)]
    runs = runs.assign(label=runs["policy"].map(mecanum_tracking.LABELS))
    variation = (runs.groupby(["label", "seed"])[["dv", "domega"]].agg(total_variation)
                 .groupby("label").agg(["mean", lambda v: v.std(ddof=0)]))
    variation.columns = [f"{signal} TV {stat}" for signal in ("δv", "δω") for stat in ("mean", "std")]
    return variation


# ---------------------------------------------------------------------------------------------
# the studies beyond the paper

def _rule_cells(row: pd.Series) -> dict:
    """One candidate's cells of the selection's rule from a row of
    :func:`~pkpaper.experiments.recipe_selection.assess`: per agent CartPole's seeds reaching 475 and the double
    pendulum's prior → lowest IQM balance rate (gain)."""
    cells = {}
    for algo in recipe_selection.ALGORITHMS:
        label = algo.upper()
        cells[f"{label} CartPole ≥ 475"] = row[f"{algo} CartPole 475"]
        cells[f"{label} double pendulum: prior → lowest (gain)"] = (
            f"{share(row[f'{algo} prior balance'])} → {share(row[f'{algo} lowest balance'])} "
            f"({row[f'{algo} gain']:+.2f})" if pd.notna(row[f"{algo} prior balance"]) else "not run")
    return cells


def improvement_cells(table: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> dict[str, dict[str, str]]:
    """Per candidate of a selection round's rows (``recipe_selection.csv``, ``recipe_refinement.csv``), per agent the
    claims table's test of improving on the prior at step `by` (:func:`improvement_cell`); "not run" where the agent
    has no double-pendulum runs."""
    pendulum = table[table["env"] == DOUBLE_PENDULUM]
    cells = {}
    for candidate in table["candidate"].unique():
        for algo in recipe_selection.ALGORITHMS:
            runs = pendulum[(pendulum["candidate"] == candidate) & (pendulum["algo"] == algo)]
            cells.setdefault(candidate, {})[f"{algo.upper()} at {thousands(by)}: balance, return"] = (
                improvement_cell(runs, by) if len(runs) else "not run")
    return cells


def kept_and_improved(table: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> list[str]:
    """The candidates of a selection round's rows under which every agent of the selection keeps the double pendulum's
    prior (the selection's rule 1, :func:`~pkpaper.experiments.recipe_long_runs.kept`) and passes the claims table's
    improvement test at step `by` (:func:`~pkpaper.experiments.recipe_fit_region.improves`)."""
    pendulum = table[table["env"] == DOUBLE_PENDULUM]
    return [candidate for candidate in pendulum["candidate"].unique()
            if all(len(runs := pendulum[(pendulum["candidate"] == candidate) & (pendulum["algo"] == algo)])
                   and recipe_long_runs.kept(pendulum, candidate, algo) and recipe_fit_region.improves(runs, by)
                   for algo in recipe_selection.ALGORITHMS)]


def selection_table(table: pd.DataFrame, pendulum: pd.DataFrame) -> pd.DataFrame:
    """The recipe selection's rule per candidate (``recipe_selection.csv``): CartPole's seeds reaching
    475, the double pendulum's prior, lowest and scored IQM balance rates, per agent the claims table's improvement
    test (:func:`improvement_cells`), failed conditions, score, rule 5's weak-prior gap on Pendulum-v1
    (``pendulum_validation.csv``; empty where not run), and which candidate the rule chose."""
    assessed = recipe_selection.assess(table)
    chosen = recipe_selection.choose(table, pendulum)
    gaps = recipe_selection.weak_prior_gaps(pendulum)
    tests = improvement_cells(table)
    rows = {}
    for name, row in assessed.iterrows():
        cells = _rule_cells(row) | tests[name]
        cells["failed conditions"] = int(row["failed"])
        cells["score"] = f"{row['score']:+.2f}" if pd.notna(row["score"]) else ""
        cells["Pendulum-v1: PK − base (rule 5)"] = f"{gaps[name]:+.0f}" if name in gaps.index else ""
        cells["chosen"] = "**yes**" if name == chosen else ""
        rows[name] = cells
    return pd.DataFrame(rows).T


def share_interval(point: float, low: float, high: float) -> str:
    """A balance rate with its interval: ``point [low, high]`` as percentages."""
    return f"{share(point)} [{share(low)}, {share(high)}]"


def candidate_intervals(table: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> pd.DataFrame:
    """Per candidate and agent of a selection round (the rows of ``recipe_selection.csv`` or
    ``recipe_refinement.csv``, candidates in their order there): IQM [95 %] over seeds of CartPole's final return and
    of the double pendulum's balance rate and return at step 0 (the prior), at step `by` and at its last evaluation;
    "not run" where a candidate has no runs of a task."""
    rows = []
    for (candidate, algo), runs in table.groupby(["candidate", "algo"], sort=False):
        row = {"candidate": candidate, "agent": algo.upper()}
        cartpole, pendulum = runs[runs["env"] == CARTPOLE], runs[runs["env"] == DOUBLE_PENDULUM]
        row["CartPole final return"] = (interval(*iqm_interval(cartpole[cartpole["step"] == cartpole["step"].max()]
                                                               ["return"])) if len(cartpole) else "not run")
        for step in dict.fromkeys([0, by, int(pendulum["step"].max()) if len(pendulum) else by]):
            at = pendulum[pendulum["step"] == step]
            name = "double pendulum, prior" if step == 0 else f"double pendulum at {thousands(step)}"
            row[f"{name}: balance"] = share_interval(*iqm_interval(at["completed"])) if len(at) else "not run"
            row[f"{name}: return"] = interval(*iqm_interval(at["return"])) if len(at) else "not run"
        rows.append(row)
    return pd.DataFrame(rows).fillna("not run")


def refinement_table(table: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> pd.DataFrame:
    """The selection's second round per candidate (``recipe_refinement.csv``): the cells of the selection's rule, and
    per agent the claims table's test of improving on the prior (the double pendulum's IQM balance rate and return at
    step `by` above the upper ends of the prior's 95 % intervals, :func:`idp_improvement`); failed conditions, score,
    and which candidate the refinement's rule chose."""
    assessed = recipe_selection.assess(table, recipe_refinement.CANDIDATES)
    chosen = recipe_refinement.choose(table)
    tests = improvement_cells(table, by)
    rows = {}
    for name, row in assessed.iterrows():
        cells = _rule_cells(row) | tests[name]
        cells["failed conditions"] = int(row["failed"])
        cells["score"] = f"{row['score']:+.2f}" if pd.notna(row["score"]) else ""
        cells["chosen"] = "**yes**" if name == chosen else ""
        rows[name] = cells
    return pd.DataFrame(rows).T


def psi_drift(logs: pd.DataFrame) -> pd.DataFrame:
    """How far training moved ψ: per run label and component of ψ (the logs' ``psi_<name>`` columns), the IQM over
    seeds of the component's value at each run's last evaluation over its value at the first, with its 95 % interval;
    columns label, parameter, iqm, low, high. Runs that log no ψ (baselines) are left out."""
    evals = logs[logs["kind"] == "eval"]
    names = [column for column in evals.columns if column.startswith("psi_") and evals[column].notna().any()]
    rows = []
    for label, runs in evals.dropna(subset=names).groupby("label", sort=False):
        ends = runs.sort_values("step").groupby("seed")
        first, last = ends.first(), ends.last()
        rows += [{"label": label, "parameter": name.removeprefix("psi_"),
                  **dict(zip(("iqm", "low", "high"), iqm_interval((last[name] / first[name]).to_numpy())))}
                 for name in names]
    return pd.DataFrame(rows)


def by_refinement_candidate(logs: pd.DataFrame) -> pd.DataFrame:
    """The refinement's run logs with ``candidate`` (the run's variant less :data:`recipe_refinement.PREFIX`) and
    ``label`` "<candidate> <agent>" (e.g. "selected PK-SAC")."""
    candidate = logs["algo"].str.partition("-" + recipe_refinement.PREFIX)[2]
    return logs.assign(label=candidate + " " + logs["label"].str.partition(" ")[0], candidate=candidate)


def refinement_psi_markdown(drift: pd.DataFrame, true_over_initial: dict[str, float]) -> str:
    """:func:`psi_drift` of the refinement's runs (labels of :func:`by_refinement_candidate`) as a table of
    ``IQM [low, high]`` per candidate and agent, under a first row of the true ψ over ψ₀ (`true_over_initial`, per
    component), and a sentence: per candidate without the ψ fit, the components that end on the other side of ψ₀ than
    under ``selected`` for every agent."""
    cells = drift.assign(cell=[f"{r.iqm:.2f} [{r.low:.2f}, {r.high:.2f}]" for r in drift.itertuples()])
    table = cells.pivot(index="label", columns="parameter", values="cell").reindex(
        index=list(dict.fromkeys(drift["label"])), columns=list(dict.fromkeys(drift["parameter"])))
    table.index = pd.MultiIndex.from_tuples([tuple(label.rsplit(" ", 1)) for label in table.index],
                                            names=["candidate", "agent"])
    truth = pd.DataFrame([{parameter: f"{true_over_initial[parameter]:.2f}" for parameter in table.columns}],
                         index=pd.MultiIndex.from_tuples([("true ψ / ψ₀", "")], names=table.index.names))
    side = np.sign(drift.set_index(["label", "parameter"])["iqm"] - 1)
    agents = list(dict.fromkeys(label.rsplit(" ", 1)[1] for label in drift["label"]))
    present = {label.rsplit(" ", 1)[0] for label in drift["label"]}
    readings = []
    for name, recipe in recipe_refinement.CANDIDATES.items():
        if recipe.get("psi_fit", True) or name not in present:
            continue
        opposite = [parameter for parameter in table.columns
                    if all(side[(f"{name} {agent}", parameter)] == -side[(f"selected {agent}", parameter)] != 0
                           for agent in agents)]
        readings.append(f"under “{name}”, {', '.join(opposite) if opposite else 'none'}")
    reading = ("Without the ψ fit, the components of ψ that end on the other side of ψ₀ than under “selected”, for "
               "every agent: " + ("; ".join(readings) if readings else "no candidate runs without the fit") + ".")
    return markdown(pd.concat([truth, table]).reset_index(), index=False) + "\n\n" + reading


def refinement_experience(logs: pd.DataFrame, limits: dict[str, int], by: int = IMPROVEMENT_STEP) -> pd.DataFrame:
    """What the refinement's double-pendulum runs (`logs`, :func:`~pkpaper.results.load_runs` of their jobs) trained on
    and how far training moved them, per candidate (the run's variant less :data:`recipe_refinement.PREFIX`) and agent:
    the median over seeds of the training episodes finished by step `by` and of the falls among them, the episodes
    shorter than the candidate's training episode limit `limits[candidate]` (:func:`experience_counts`), and δu's
    rms over the prior's at the runs' last evaluation, IQM with its 95 % interval over seeds (:func:`residual_share`);
    columns candidate, agent, episodes, falls, share, share low, share high, and ``at``, that evaluation's step."""
    logs = by_refinement_candidate(logs)
    counts = pd.concat([experience_counts(runs, limits[name], steps=(by,))
                        for name, runs in logs.groupby("candidate", sort=False)]).set_index("label")
    last = int(logs.loc[logs["kind"] == "eval", "step"].max())
    shares = residual_share(logs, steps=(last,)).set_index("label")
    labels = list(dict.fromkeys(logs["label"]))
    return pd.DataFrame({"candidate": [label.rpartition(" ")[0] for label in labels],
                         "agent": [label.rpartition(" ")[2] for label in labels],
                         "episodes": counts.loc[labels, "episodes"].to_numpy(),
                         "falls": counts.loc[labels, "falls"].to_numpy(),
                         "share": shares.loc[labels, "iqm"].to_numpy(), "share low": shares.loc[labels, "low"].to_numpy(),
                         "share high": shares.loc[labels, "high"].to_numpy(), "at": last})


def refinement_experience_markdown(experience: pd.DataFrame, table: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> str:
    """:func:`refinement_experience` as a table, and a sentence from it and :func:`refinement_table`'s `table`: the
    candidates under which an agent rises above its prior's interval by step `by`, and per agent the candidate whose
    runs saw the most falls by then, with its test."""
    last = int(experience["at"].iloc[0])
    cells = experience.assign(**{
        f"training episodes by {thousands(by)} (falls)": [f"{e:.0f} ({f:.0f})" for e, f in
                                                         zip(experience["episodes"], experience["falls"])],
        f"δu rms / prior's at {thousands(last)}": [f"{r['share']:.4f} [{r['share low']:.4f}, {r['share high']:.4f}]"
                                                  for _, r in experience.iterrows()]})
    cells = cells.drop(columns=["episodes", "falls", "share", "share low", "share high", "at"])
    test = f"at {thousands(by)}: balance, return"
    above = [f"{name} ({algo.upper()})" for name, row in table.iterrows() for algo in recipe_selection.ALGORITHMS
             if "(above" in str(row[f"{algo.upper()} {test}"])]
    most = []
    for agent, runs in experience.groupby("agent", sort=False):
        row = runs.loc[runs["falls"].idxmax()]
        cell = table.loc[row["candidate"], f"{agent} {test}"]
        most.append(f"{agent} under “{row['candidate']}” ({row['falls']:.0f} {'fall' if row['falls'] == 1 else 'falls'}; "
                    f"{'above' if '(above' in cell else 'not above'} its prior at {thousands(by)}, δu's rms "
                    f"{row['share']:.4f} of the prior's at the end)")
    return (markdown(cells, index=False) + "\n\n" + f"An agent rises above its prior's interval by {thousands(by)} steps "
            f"under: {', '.join(above) if above else 'none'}. The most falls in an agent's training data by then: "
            + "; ".join(most) + ".")


def selection_verdict(table: pd.DataFrame) -> str:
    """One sentence from :func:`selection_table`: which candidates meet every condition, and the choice."""
    admissible = [name for name, row in table.iterrows() if row["failed conditions"] == 0]
    chosen = table.index[table["chosen"] != ""][0]
    return (f"Candidates meeting every condition: {', '.join(admissible) if admissible else 'none'}; the rule chose "
            f"`{chosen}`" + ("." if admissible else f", with {table.loc[chosen, 'failed conditions']} failed conditions."))


INTERVALS_HEAD = ("Each candidate's runs in return and balance rate, IQM [95 % bootstrap interval] over the seeds "
                  "(`pkpaper.claims.candidate_intervals`):")
"""The sentence above each selection round's table of :func:`candidate_intervals`."""


def selection_improvement_sentence(candidates, by: int = IMPROVEMENT_STEP) -> str:
    """One sentence from :func:`kept_and_improved` on the selection's first round, whose runs predate the evaluation
    starts of :mod:`pkpaper.seeding`."""
    names = ", ".join(f"`{name}`" for name in candidates) or "none"
    return (f"In these runs, which predate today's evaluation starts (`pkpaper.seeding`), both agents keep the double "
            f"pendulum's prior and rise above its 95 % interval by {thousands(by)} steps (the claims table's tests) "
            f"under: {names}.")


def refinement_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``recipe_refinement`` from :func:`load_all`'s `tables`; one sentence saying
    the summary is not stored where it is not."""
    head = ("The selection's second round on the current code (`pkpaper/experiments/recipe_refinement.py`, which states "
            "its question, candidates and rule before its runs): the selected recipe rerun as the reference beside "
            "changes to it, on the same development tasks, seeds, budgets and evaluation; a candidate replaces the "
            "selected recipe only if it meets rule 1 and scores higher. Beside the rule's cells, each agent's test of the "
            f"claims table at {thousands(IMPROVEMENT_STEP)} steps (IQM balance rate and return above the upper ends of "
            "the prior's 95 % intervals):")
    if "refinement" not in tables:
        return [head.removesuffix(":") + ". Its summary `recipe_refinement.csv` is not stored yet (`make studies` "
                "trains its runs and writes it)."]
    table = tables["refinement"]
    chosen = table.index[table["chosen"] != ""][0]
    selected = tables["selection"].index[tables["selection"]["chosen"] != ""][0]
    adopted = recipe_refinement.ADOPTED
    verdict = (": the selected recipe stays the defaults." if chosen == adopted == "selected"
               else ", which is now the recipe's defaults." if chosen == adopted
               else f", which is not the recipe's defaults (they stay `{adopted}`'s): " + trial_verdict(tables))
    return [head, markdown(table), f"The refinement's rule chose `{chosen}`" + verdict
        + f" Rerun on this code and its evaluation starts, the selected recipe (`{selected}`) scores "
        f"{table.loc['selected', 'score']}, where the selection's own runs gave it {tables['selection'].loc[selected, 'score']}.",
        INTERVALS_HEAD, markdown(tables["refinement_intervals"], index=False),
        "What each candidate's double-pendulum runs trained on, and how far training moved the actor from its prior "
        "(the evaluations' own diagnostics on the states the actor visits):",
        refinement_experience_markdown(tables["refinement_experience"], table),
        "How far training moved ψ: each component's value at the double-pendulum runs' last evaluation over its value "
        "at step 0, IQM [95 %] over seeds, beside the true ψ (the environment's) over the ψ₀ the runs start from:",
        refinement_psi_markdown(tables["refinement_psi"], tables["refinement_true_psi"]),
        *refinement_replication_section(tables), *adoption_trial_section(tables), *long_runs_section(tables),
        *fit_region_section(tables)]


TRIAL_LABELS = {"recipe": f"the recipe ({recipe_refinement.ADOPTED})", "trial": f"{adoption_trial.CANDIDATE} (the trial)"}
"""The trial table's names for the stored recipe's runs of the artifacts' jobs and the trial's runs of the same jobs."""


def adoption_trial_tables(trial: pd.DataFrame, cartpole_logs: pd.DataFrame, idp_logs: pd.DataFrame,
                          ) -> dict[str, pd.DataFrame]:
    """The trial of the second round's choice on the paper's artifacts (rows of ``adoption_trial.csv``) beside the
    stored recipe's runs of the same jobs (the artifacts' logs, run names without a variant): ``cartpole``, per agent and
    recipe, the seeds that reach 475 with their median step and the lowest IQM evaluation over the prior's
    (:func:`cartpole_outcomes`); ``pendulum``, per agent and recipe on the double pendulum, the IQM balance rate at step
    0 (the prior's), its lowest after step 0 and its highest (each with its step), the final one, whether it stays within
    :data:`~pkpaper.experiments.recipe_selection.BALANCE_SLACK` of the prior's at every evaluation, and the IQM over seeds
    of the prior's action rms at the first and the last evaluation (ψ's effect on the gain; δu is not in it) and the
    largest IQM of δu's rms over the evaluations."""
    names = [job.algo for job in adoption_trial.jobs(quick=False) if job.env_id in (CARTPOLE, DOUBLE_PENDULUM)]
    trial = trial.assign(kind="eval")
    tables = {}
    for env, logs, key in ((CARTPOLE, cartpole_logs, "cartpole"), (DOUBLE_PENDULUM, idp_logs, "pendulum")):
        agents = list(dict.fromkeys(algo for algo, job in zip(names, adoption_trial.jobs(quick=False)) if job.env_id == env))
        both = pd.concat([logs[logs["algo"].isin(agents) & (logs["kind"] == "eval")].assign(recipe="recipe"),
                          trial[trial["env"] == env].assign(recipe="trial")])
        both = both.assign(label=both["algo"].str.upper() + ", " + both["recipe"].map(TRIAL_LABELS),
                           algo=both["algo"] + "|" + both["recipe"])
        if env == CARTPOLE:
            outcomes = cartpole_outcomes(both)
            tables[key] = pd.DataFrame({"reached 475": outcomes.apply(
                lambda row: f"{row['reached']}/{row['seeds']}" + (f" (median {row['median_steps']:.0f} steps)"
                                                                  if row["reached"] else ""), axis=1),
                "lowest IQM evaluation / prior's": outcomes["min_over_prior"].map(lambda v: f"{v:.2f}")}
            ).set_index(outcomes["label"].rename(None))
            continue
        tables[key] = pd.DataFrame({runs["label"].iloc[0]: balance_course(runs)
                                    for _, runs in both.groupby("algo", sort=False)}).T
    return tables


def balance_course(runs: pd.DataFrame) -> dict[str, str]:
    """The course of one agent's double-pendulum runs (evaluation rows with ``step``, ``completed``, ``prior_rms`` and
    ``residual_rms``, one run per seed): the IQM over seeds of the balance rate at step 0 (the prior's), its lowest and
    highest after step 0 with their steps, the final one, whether it stays within
    :data:`~pkpaper.experiments.recipe_selection.BALANCE_SLACK` of the prior's at every evaluation (the selection's rule
    1), the IQM of the prior's action rms at the first and the last evaluation, and the largest IQM of δu's rms."""
    curve, rms, residual = (runs.groupby("step")[column].apply(iqm) for column in ("completed", "prior_rms", "residual_rms"))
    later = curve.iloc[1:]
    return {"prior": share(curve.iloc[0]), "lowest (step)": f"{share(later.min())} ({thousands(later.idxmin())})",
            "highest (step)": f"{share(later.max())} ({thousands(later.idxmax())})", "final": share(curve.iloc[-1]),
            "kept": "yes" if later.min() >= curve.iloc[0] - recipe_selection.BALANCE_SLACK else "no",
            "prior's action rms, first → last": f"{rms.iloc[0]:.3f} → {rms.iloc[-1]:.3f}",
            "δu's rms, largest": f"{residual.max():.3f}"}


def long_runs_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``recipe_long_runs``; one sentence where its summary is not stored."""
    head = ("Whether the ψ fit's stop makes the trial's loss (`pkpaper/experiments/recipe_long_runs.py`, its question and "
            "reading stated before its runs): `fit-in-warmup` and `slowpsi-warmup-fit`, the same with the fit throughout, "
            f"on the development seeds {recipe_selection.SEEDS[0]}–{recipe_selection.SEEDS[-1]} of the double pendulum for "
            f"the artifact's {thousands(recipe_long_runs.STEPS)} steps")
    if "long_runs" not in tables:
        return [head + ". Its summary `recipe_long_runs.csv` is not stored yet (`make studies` trains its runs and writes it)."]
    rows = tables["long_runs"]
    table = pd.DataFrame({f"{algo.upper()}, {name}": balance_course(runs)
                          for (name, algo), runs in rows.groupby(["candidate", "algo"], sort=False)}).T
    verdicts = recipe_long_runs.reading(rows)
    return [head + ":", markdown(table), "Reading: " + "; ".join(f"{algo.upper()}: {verdict}"
                                                               for algo, verdict in verdicts.items()) + "."]


def improvement_cell(runs: pd.DataFrame, by: int = IMPROVEMENT_STEP) -> str:
    """One agent's double-pendulum evaluations (one run per seed) at step `by` against the prior's (step 0), by the
    claims table's improvement test: the IQM balance rate and return at `by`, whether both lie above the upper ends of
    the prior's 95 % intervals, and those ends."""
    prior, at = runs[runs["step"] == 0], runs[runs["step"] == by]
    balance, score = iqm_interval(at["completed"])[0], iqm_interval(at["return"])[0]
    prior_balance, prior_score = iqm_interval(prior["completed"])[2], iqm_interval(prior["return"])[2]
    above = recipe_fit_region.improves(runs, by)
    return (f"{share(balance)}, {score:.0f} ({'above' if above else 'not above'} the prior's {share(prior_balance)}, "
            f"{prior_score:.0f})")


def fit_region_offsets(psi: pd.DataFrame) -> str:
    """One sentence from ``recipe_fit_region_psi.csv`` (the double-pendulum runs' final actors): per candidate, the range
    of the trust region's final multiplier, and the largest RL offset |log ψ − log ψ̂| of a component from the fitted ψ̂,
    with its run, beside the median over runs and components."""
    names = [column.removeprefix("psi_") for column in psi.columns if column.startswith("psi_")]
    parts = []
    for candidate, runs in psi.groupby("candidate", sort=False):
        offsets = pd.DataFrame({name: np.log(runs[f"psi_{name}"] / runs[f"fitted_{name}"]) for name in names})
        row, name = np.unravel_index(np.abs(offsets.to_numpy()).argmax(), offsets.shape)
        parts.append(f"{candidate}: the multiplier ended between {runs['multiplier'].min():.1e} and "
                     f"{runs['multiplier'].max():.1e}, the offset reached {offsets.iloc[row, name]:.2f} ({names[name]}, "
                     f"{runs['algo'].iloc[row].upper()} seed {runs['seed'].iloc[row]}; median |offset| "
                     f"{float(np.median(np.abs(offsets.to_numpy()))):.2f})")
    return ("From the runs' final actors, the region's multiplier (it starts at 1 and shrinks only while a batch lies "
            "inside the radius, so a small one means the prior's change stayed within the radius on the replay batches "
            "on average) and ψ's RL offset log ψ − log ψ̂ from the fitted ψ̂, over runs and components: "
            + "; ".join(parts) + ".")


def fit_region_parts(psi: pd.DataFrame) -> str:
    """One sentence from ``recipe_fit_region_psi.csv``: per agent, the IQM over seeds of the share of the final actors'
    evaluation episodes balanced as trained, with ψ set to the fitted ψ̂, and by the prior of step 0, and, where the
    trained actor is more than :data:`~pkpaper.experiments.recipe_selection.BALANCE_SLACK` below the step-0 prior,
    whether removing ψ's RL offset restores the balance (at ψ̂ within the slack)."""
    parts = []
    for (candidate, algo), runs in psi.groupby(["candidate", "algo"], sort=False):
        trained, fitted, initial = (iqm(runs[column]) for column in ("balanced", "balanced_at_fitted", "balanced_initial"))
        slack = recipe_selection.BALANCE_SLACK
        verdict = ("as trained, within the slack of the prior on these episodes" if trained >= initial - slack
                   else "the offset is what lost the balance" if fitted >= initial - slack
                   else "the offset does not account for the loss")
        parts.append(f"{algo.upper()}, {candidate}: {share(trained)} as trained, {share(fitted)} with ψ set to ψ̂, {share(initial)} "
                     f"by the prior of step 0 ({verdict})")
    return (f"The final actors over {recipe_fit_region.FINAL_EPISODES} episodes from each run's evaluation starts, a "
            "question asked after the runs (IQM over seeds of the share balanced): " + "; ".join(parts) + ".")


def fit_region_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``recipe_fit_region``, its double-pendulum runs beside the long runs'; one
    sentence where its summary is not stored."""
    head = ("A trust region around the fitted prior (`pkpaper/experiments/recipe_fit_region.py`, its question and reading "
            "stated before its runs): `slowpsi-warmup-fit` with ψ's RL offset from the fitted ψ̂ bounded through the "
            "prior's action to a radius in calibrated σ, in rms (`region_anchor=\"fit\"`; "
            + ", ".join(f"{name} {radius:g} σ" for name, radius in recipe_fit_region.RADII.items())
            + "), while the fit moves ψ with ψ̂, on the "
            f"development seeds {recipe_selection.SEEDS[0]}–{recipe_selection.SEEDS[-1]}: the double pendulum for "
            f"{thousands(recipe_fit_region.STEPS[DOUBLE_PENDULUM])} steps, beside the long runs' two candidates, and "
            f"CartPole for {thousands(recipe_fit_region.STEPS[CARTPOLE])}")
    if "fit_region" not in tables:
        return [head + ". Its summary `recipe_fit_region.csv` is not stored yet (`make studies` trains its runs and "
                "writes it)."]
    rows = tables["fit_region"]
    pendulum = pd.concat([tables["long_runs"], rows[rows["env"] == DOUBLE_PENDULUM]]) if "long_runs" in tables \
        else rows[rows["env"] == DOUBLE_PENDULUM]
    course = pd.DataFrame({f"{algo.upper()}, {name}": {**balance_course(runs),
                                                        f"at {thousands(IMPROVEMENT_STEP)}: balance, return":
                                                        improvement_cell(runs)}
                           for (name, algo), runs in pendulum.groupby(["candidate", "algo"], sort=False)}).T
    cartpole = rows[rows["env"] == CARTPOLE].assign(kind="eval", label=lambda t: t["algo"].str.upper() + ", " + t["candidate"],
                                                     algo=lambda t: t["label"])
    outcomes = cartpole_outcomes(cartpole, recipe_selection.THRESHOLD)
    solved = "; ".join(f"{row['label']} {row['reached']}/{row['seeds']}"
                       + (f" (median {row['median_steps']:.0f} steps)" if row["reached"] else "")
                       for _, row in outcomes.iterrows())
    verdicts = recipe_fit_region.reading(rows)
    return [head + ". The double pendulum (IQM over seeds of each evaluation's balance rate; the prior's action rms as "
            "in the trial above):", markdown(course),
            f"CartPole, seeds reaching {recipe_selection.THRESHOLD}: {solved}.",
            *([fit_region_offsets(tables["fit_region_psi"]), fit_region_parts(tables["fit_region_psi"])]
              if "fit_region_psi" in tables else []),
            "Reading: " + "; ".join(f"{algo.upper()}, {candidate}: {verdict}"
                                    for (candidate, algo), verdict in verdicts.items()) + "."]


def trial_verdict(tables: dict[str, pd.DataFrame]) -> str:
    """Why the refinement's choice is not the defaults, from the trial's double-pendulum table (:func:`adoption_trial_tables`):
    the agents whose balance rate fell more than the slack below the prior's; a sentence saying the trial is not stored
    where it is not."""
    if "trial_pendulum" not in tables:
        return "its trial on the paper's artifacts is not stored yet (`make studies`)."
    table = tables["trial_pendulum"]
    fell = [f"{label.split(',')[0]} to {row['lowest (step)'].replace(' (', ' at step ').rstrip(')')}"
            for label, row in table.iterrows() if TRIAL_LABELS["trial"] in label and row["kept"] == "no"]
    if not fell:
        return "its trial on the paper's artifacts (below) kept the double pendulum's prior."
    return ("trained on the paper's artifacts, it lost the double pendulum's prior within their "
            f"{thousands(idp_curves.STEPS['pk-sac'])} steps, its IQM balance rate falling more than "
            f"{recipe_selection.BALANCE_SLACK:.1f} below the prior's ({', '.join(fell)}; the trial below).")


def trial_reading(table: pd.DataFrame) -> str:
    """What changed the trial's double-pendulum policies, from :func:`adoption_trial_tables`' ``pendulum`` table: the
    prior's action rms first → last and δu's largest rms, per trial agent."""
    trial = table[table.index.str.contains(TRIAL_LABELS["trial"], regex=False)]
    rms, residual = trial["prior's action rms, first → last"], trial["δu's rms, largest"]
    parts = [f"{label.split(',')[0]} {rms[label]} with δu's at most {residual[label]}" for label in trial.index]
    return ("Under the trial the prior's action rms on the evaluations' states changes " + ", ".join(parts)
            + ": what moved the policy is ψ, whose RL step acts alone once the fit stops (after the batches of the "
            "critic warm-up). Which of the candidate's three changes to the selected recipe (the warm-up, ψ's slowed "
            "RL step, the fit's stop) lets ψ drift is the question of the long runs below.")


def adoption_trial_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``adoption_trial``; one sentence where its summary is not stored."""
    head = ("The second round's choice trained on the paper's artifacts (`pkpaper/experiments/adoption_trial.py`): the "
            "first group of the rerun that adopting it began, the artifacts' PK jobs with their own budgets, seeds and "
            "evaluations (the double pendulum's 20 000 steps, where the rounds ran 8 000), beside the stored recipe's runs "
            "of the same jobs")
    if "trial_pendulum" not in tables:
        return [head + ". Its summary `adoption_trial.csv` is not stored yet (`make studies` writes it)."]
    return [head + ". CartPole:", markdown(tables["trial_cartpole"]),
            "The double pendulum (IQM over seeds of each evaluation's balance rate; the prior's action rms is the size "
            "of the LQR's action on the states the evaluations visit, which ψ sets):", markdown(tables["trial_pendulum"]),
            trial_reading(tables["trial_pendulum"]),
            "The held-out Mecanum task, tracking cost on \"real\", mean ± std over seeds:", markdown(tables["trial_mecanum"])]


def refinement_replication_markdown(table: pd.DataFrame) -> str:
    """The replication of the refinement's choice (rows of ``recipe_replication.csv``): per candidate the double
    pendulum's cells of the selection's rule and its score, and a sentence with the module's reading
    (:func:`~pkpaper.experiments.recipe_replication.replicates`)."""
    assessed = recipe_replication.assess(table)
    cells = pd.DataFrame({name: {**{key: value for key, value in _rule_cells(row).items() if "CartPole" not in key},
                                 "kept (both agents)": "yes" if all(row[f"{algo} kept"] for algo in recipe_selection.ALGORITHMS)
                                 else "no", "score": f"{row['score']:+.2f}"}
                          for name, row in assessed.iterrows()}).T
    choice, reference = recipe_replication.CANDIDATES[1], recipe_replication.CANDIDATES[0]
    replicated = recipe_replication.replicates(table)
    reading = (f"On seeds {recipe_replication.SEEDS[0]}–{recipe_replication.SEEDS[-1]}, “{choice}” "
               + ("keeps the prior for both agents and scores above" if replicated
                  else "does not both keep the prior for both agents and score above")
               + f" “{reference}”: the refinement's choice " + ("replicates." if replicated else "does not replicate."))
    return markdown(cells) + "\n\n" + reading


def paired_gains_text(rows: pd.DataFrame, reference: str, choice: str) -> str:
    """Run by run, how `choice`'s double-pendulum runs compare with `reference`'s of the same agent and seed (rows of
    ``recipe_refinement.csv`` and ``recipe_replication.csv``): each run's gain, its mean balance rate from
    :data:`~pkpaper.experiments.recipe_selection.SCORED_FROM` on minus its prior's (step 0), and in how many pairs
    `choice`'s is above, below and level with `reference`'s (to 1e-9)."""
    pendulum = rows[(rows["env"] == DOUBLE_PENDULUM) & rows["candidate"].isin([reference, choice])]
    gains = pendulum.groupby(["candidate", "algo", "seed"]).apply(
        lambda run: run.loc[run["step"] >= recipe_selection.SCORED_FROM, "completed"].mean()
        - run.loc[run["step"] == 0, "completed"].iloc[0], include_groups=False).unstack("candidate").dropna()
    difference = (gains[choice] - gains[reference]).round(9)
    return (f"Run by run (each agent and seed on the double pendulum in both rounds, the gain of its mean balance rate "
            f"from step {thousands(recipe_selection.SCORED_FROM)} on over its prior's), “{choice}” is above “{reference}” "
            f"in {int((difference > 0).sum())}, below in {int((difference < 0).sum())} and level in "
            f"{int((difference == 0).sum())} of {len(difference)} pairs.")


def refinement_replication_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``recipe_replication``; one sentence where its summary is not stored."""
    head = ("Whether the refinement's choice replicates on fresh seeds (`pkpaper/experiments/recipe_replication.py`, its "
            "question and reading stated before its runs): the double pendulum, seeds "
            f"{recipe_replication.SEEDS[0]}–{recipe_replication.SEEDS[-1]}, the same budget and evaluation:")
    if "refinement_replication" not in tables:
        return [head.removesuffix(":") + ". Its summary `recipe_replication.csv` is not stored yet (`make studies` "
                "trains its runs and writes it)."]
    paragraphs = [head, refinement_replication_markdown(tables["refinement_replication"])]
    if "refinement_rows" in tables:
        paragraphs.append(paired_gains_text(pd.concat([tables["refinement_rows"], tables["refinement_replication"]]),
                                            *recipe_replication.CANDIDATES))
    return paragraphs


def ablation_table(per_run: pd.DataFrame, logs: pd.DataFrame) -> pd.DataFrame:
    """:func:`pkpaper.experiments.pk_ablation.aggregate` plus the lowest point of each IQM curve
    (of the return) after step 0 over its value at step 0."""
    table = pk_ablation.aggregate(per_run)
    floor = {}
    for (env, name), run_logs in logs.groupby(["env", "algo"]):
        curve = iqm_curves(run_logs)
        algo, variant = next((a, v) for a in pk_ablation.ALGORITHMS[env] for v in pk_ablation.VARIANTS
                             if name == f"{a}-{pk_ablation.PREFIX}{v}")
        floor[(env, algo.upper(), pk_ablation.LABELS[variant])] = (curve.loc[curve["step"] > 0, "iqm"].min()
                                                                   / curve.loc[curve["step"] == 0, "iqm"].iloc[0])
    table["IQM curve min / prior"] = pd.Series(floor)
    return table


def ablation_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per variant, for each agent on each task: on CartPole the seeds reaching 475 (median steps) and
    the worst evaluation after step 0 over the prior's; on the double pendulum the prior's → the final
    balance rate, and the worst evaluation over the prior's (IQMs over seeds)."""
    def cell(row):
        if row.name[0] == CARTPOLE:
            median = f" (median {row['median steps to 475']:.0f})" if row["reached 475"][0] != "0" else ""
            return f"{row['reached 475']}{median}; {row['min / prior']:.2f}"
        return f"{row['prior balance']:.0%} → {row['final balance']:.0%}; {row['min / prior']:.2f}"
    cells = table.apply(cell, axis=1)
    columns = [(env, algo.upper()) for env, algorithms in pk_ablation.ALGORITHMS.items() for algo in algorithms]
    wide = cells.unstack(["env", "algo"])[columns]
    wide.columns = [f"{TASK_NAMES[env]} {algo}" for env, algo in columns]
    return wide.loc[[label for v in pk_ablation.VARIANTS if (label := pk_ablation.LABELS[v]) in wide.index]]


TASK_NAMES = {CARTPOLE: "CartPole", DOUBLE_PENDULUM: "double pendulum"}


def knowledge_table(aggregate: pd.DataFrame) -> pd.DataFrame:
    """The model-knowledge study per task, condition and agent (IQM [95 %] over seeds): the prior
    (squashed as the PK actors apply it; clipped in brackets where it differs by more than 5 %),
    the normalised areas, the final return and balance rate, the LQR on the learned ψ alone."""
    def cell(row, metric, digits):
        if pd.isna(row.get(metric)):
            return ""
        return interval(row[metric], row[f"{metric}_low"], row[f"{metric}_high"], digits)

    def prior_cell(row, metric, digits):
        squashed, clipped = row.get(f"prior_squashed_{metric}"), row.get(f"prior_lqr_{metric}")
        if squashed is None or pd.isna(squashed):
            return ""
        differs = abs(clipped - squashed) > 0.05 * max(abs(squashed), 1e-9)
        return f"{squashed:.{digits}f}" + (f" ({clipped:.{digits}f})" if differs else "")
    rows = [{"task": TASK_NAMES[r["env"]], "condition": r["condition"], "agent": r["algo"],
             "prior return": prior_cell(r, "return", 0), "prior balanced": prior_cell(r, "balanced", 2),
             "area": cell(r, "auc", 2), "area, PK budget": cell(r, "auc_pk_budget", 2),
             "final return": cell(r, "final_return", 0), "final balanced": cell(r, "final_balanced", 2),
             "LQR on learned ψ": cell(r, "learned_squashed_return", 0),
             "its balance": cell(r, "learned_squashed_balanced", 2)} for _, r in aggregate.iterrows()]
    return pd.DataFrame(rows)


def knowledge_counts(runs: pd.DataFrame, eps_logs: pd.DataFrame) -> pd.DataFrame:
    """Per-run counts beyond the IQM: CartPole ε runs that ever evaluate below 500, and
    double-pendulum PK runs whose learned-ψ LQR alone (squashed) balances no start."""
    cartpole_eps = runs[(runs["env"] == CARTPOLE) & runs["condition"].str.startswith("eps-")]
    evals = eps_logs[eps_logs["kind"] == "eval"]
    below = int((evals.groupby(["algo", "seed"])["return"].min() < 500).sum())
    idp_pk = runs[(runs["env"] == DOUBLE_PENDULUM) & (runs["condition"] != "none")]
    fallen = int((idp_pk["learned_squashed_balanced"] == 0).sum())
    return pd.DataFrame({"runs": [below, fallen], "of": [len(cartpole_eps), len(idp_pk)]},
                        index=["CartPole ε runs with an evaluation below 500",
                               "double-pendulum PK runs whose learned-ψ LQR balances no start"])


def psi_ratios(psi: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Per task: ψ/ψ_true per condition and parameter at step 0 and at each run's last evaluation
    (trimmed mean, 25 % cut at each end, over both agents' seeds)."""
    last = psi[psi["step"] == psi.groupby(["env", "condition", "algo", "seed"])["step"].transform("max")]
    tables = {}
    for env_id, name in TASK_NAMES.items():
        start = psi[(psi["env"] == env_id) & (psi["step"] == 0)].groupby(["condition", "parameter"])["ratio"].mean()
        end = last[last["env"] == env_id].groupby(["condition", "parameter"])["ratio"].agg(iqm)
        tables[name] = pd.concat({"start": start.unstack(), "end": end.unstack()}, axis=1).round(2)
    return tables


def psi_curves(psi: pd.DataFrame) -> pd.DataFrame:
    """ψ/ψ_true per task, parameter, condition, agent and evaluation step: the IQM over seeds
    (``model_knowledge_psi.csv`` rows)."""
    return (psi.groupby(["env", "parameter", "condition", "algo", "step"])["ratio"]
            .agg(iqm).rename("iqm").reset_index())


def policy_gradient_table(logs: pd.DataFrame, threshold: float = cartpole_curves.THRESHOLD) -> pd.DataFrame:
    """PPO, PK-PPO, PG and PK-PG on CartPole: seeds reaching `threshold`, median steps, final
    return (IQM [95 %]), the prior (step 0), its range over seeds, the lowest evaluation after step 0."""
    per_run = steps_to_threshold(logs, threshold)
    rows = {}
    for name, group in per_run.groupby("algo"):
        reached, (point, low, high) = group["steps"].dropna(), iqm_interval(group["final_return"])
        evals = logs[(logs["algo"] == name) & (logs["kind"] == "eval")]
        rows[evals["label"].iloc[0]] = {
            "reached 475": f"{len(reached)}/{len(group)}",
            "median steps to 475": f"{reached.median():.0f}" if len(reached) else "",
            "final return (IQM)": interval(point, low, high),
            "prior (step 0, IQM)": f"{iqm_interval(group['first_return'])[0]:.0f}",
            "step 0, range over seeds": f"{group['first_return'].min():.0f}–{group['first_return'].max():.0f}",
            "lowest evaluation after step 0": f"{evals.loc[evals['step'] > 0, 'return'].min():.0f}"}
    return pd.DataFrame(rows).T.loc[["PK-PPO", "PPO", "PK-PG", "PG"]]


def lqr_baselines_table(table: pd.DataFrame) -> pd.DataFrame:
    """``lqr_baselines.csv`` with display names: per task, policy, starts and protocol, the mean
    return, the balance rate, and the returns of the episodes that fell."""
    shown = table.assign(task=table["task"].map(TASK_NAMES), policy=table["policy"].map(lqr_baselines.POLICIES))
    failed = [f"{lo:.4g} … {hi:.4g}" if pd.notna(lo) else "" for lo, hi in
              zip(shown.get("failed_return_min", np.nan), shown.get("failed_return_max", np.nan))]
    return pd.DataFrame({"task": shown["task"], "policy": shown["policy"], "starts": shown["starts"],
                         "protocol": shown["protocol"].fillna(""), "episodes": shown["episodes"],
                         "mean return": shown["return_mean"].map(lambda x: f"{x:.4g}"),
                         "balanced": [share(b) if pd.notna(b) else "" for b in shown.get("balanced", np.nan)],
                         "returns of the falls": failed})


def pendulum_table(table: pd.DataFrame) -> pd.DataFrame:
    """Every agent on Pendulum-v1 (IQM [95 %] over seeds of the evaluation return at each reported
    step) beside the peer's return, whether a PK agent ends level with its base algorithm (its
    final IQM at or above the lower end of the base's interval) and its final return minus the base's,
    seed by seed (:func:`paired_text`)."""
    steps = [c for c in table.columns if c.startswith("eval_")]
    rows = {}
    table = table.assign(variant=table["variant"].fillna(""))
    for (algo, variant), runs in table.groupby(["algo", "variant"], sort=False):
        job = Job(pendulum_validation.ENV, algo, 0, 1, variant=variant)
        row = {f"ours at {thousands(c.removeprefix('eval_'))} steps":
               interval(*iqm_interval(runs[c])) for c in steps}
        row["SB3 (rl-baselines3-zoo)"] = f"{pendulum_validation.PEER[job.algo]:.0f}" if not job.is_pk else ""
        if job.is_pk:
            level = level_with_base(table, algo, variant)
            row["level with its base?"] = "yes" if level["level"] else "no"
            row["final return − its base's, by seed"] = paired_text(level)
        rows[job.label] = row
    return pd.DataFrame(rows).T.fillna("")


def level_with_base(table: pd.DataFrame, algo: str, variant: str = "") -> dict:
    """Whether the PK runs (`algo`, `variant`) of ``pendulum_validation.csv`` end level with their base
    algorithm's runs: their IQM final return at or above the lower end of the base's 95 % interval.
    Returns ``{"level", "pk": IQM, "base": IQM, "base low": the interval's lower end, "paired": the mean over
    the seeds both have of the PK run's final return minus the base run's, "below": how many of those
    seeds the PK run ends below, "seeds": how many}``."""
    final = [c for c in table.columns if c.startswith("eval_")][-1]
    variants = table["variant"].fillna("")
    base_algo = algo.removeprefix("pk-")
    runs = table.loc[(table["algo"] == algo) & (variants == variant), final]
    base = table.loc[(table["algo"] == base_algo) & (variants == ""), final]
    if runs.empty or base.empty:
        raise ValueError(f"pendulum_validation.csv has no runs of {algo!r} variant {variant!r} or of {base_algo!r}")
    base_iqm, base_low, _ = iqm_interval(base)
    seeds = table["seed"]
    by_seed = pd.Series(runs.to_numpy(), seeds[runs.index]) - pd.Series(base.to_numpy(), seeds[base.index])
    by_seed = by_seed.dropna()
    return {"level": bool(iqm(runs) >= base_low), "pk": iqm(runs), "base": base_iqm, "base low": base_low,
            "paired": float(by_seed.mean()), "below": int((by_seed < 0).sum()), "seeds": len(by_seed)}


def paired_text(level: dict) -> str:
    """:func:`level_with_base`'s difference by seed in words: the runs of one seed share their evaluation starts
    (:mod:`pkpaper.seeding`), so PK − base per seed is a paired comparison."""
    return f"{level['paired']:+.0f} on average, below on {level['below']}/{level['seeds']} seeds"


def frozen_psi_reading(table: pd.DataFrame) -> str:
    """The reading that :data:`~pkpaper.experiments.pendulum_validation.FROZEN_PSI` states before its runs, applied
    to ``pendulum_validation.csv``: per PK agent, the share of seeds on which the recipe with ψ frozen ends below its
    base (:func:`level_with_base`'s paired difference): at most 2 in 5 says ψ's training makes the recipe's gap, 4 in
    5 or more says it does not, between says neither; beside it, the same with ψ trained."""
    texts, verdicts = [], []
    for pk in ("pk-sac", "pk-td3"):
        frozen, trained = level_with_base(table, pk, pendulum_validation.FROZEN_PSI), level_with_base(table, pk)
        share = frozen["below"] / frozen["seeds"]
        verdicts.append("makes" if share <= 2 / 5 else "does not make" if share >= 4 / 5 else "neither")
        further = " (further below than with ψ trained)" if frozen["paired"] < trained["paired"] else ""
        texts.append(f"{pk.upper()} with ψ frozen ends below {pk.removeprefix('pk-').upper()} on {frozen['below']}/"
                     f"{frozen['seeds']} seeds, {frozen['paired']:+.0f} on average{further}; with ψ trained on "
                     f"{trained['below']}/{trained['seeds']}, {trained['paired']:+.0f}")
    if verdicts == ["makes", "makes"]:
        verdict = "So ψ's training makes the recipe's gap, for both agents."
    elif verdicts == ["does not make", "does not make"]:
        verdict = ("So ψ's training does not make the recipe's gap, for either agent: the gap lies in the prior's action "
                   "or the PK actor itself.")
    else:
        verdict = f"The rule reads PK-SAC's runs as \"{verdicts[0]}\" and PK-TD3's as \"{verdicts[1]}\": no reading for both."
    return "Reading (`FROZEN_PSI`, stated before its runs): " + ". ".join(texts) + ". " + verdict


def prior_stability(table: pd.DataFrame) -> pd.DataFrame:
    """How the Pendulum-v1 PK agents' prior holds the true upright, per ψ: the spectral radius of the closed loop
    of the true linearisation under the prior's gain (:func:`~pkpaper.lqr.closed_loop_radius`; below 1 the prior
    stabilises the upright to first order), at ψ₀ (where every PK run starts), at the true ψ, and at the ψ each PK
    agent and variant of ``pendulum_validation.csv`` ends with (the range over its seeds; columns ``psi_<name>``), but
    :data:`~pkpaper.experiments.pendulum_validation.NO_PRIOR`, which leaves the prior's action out."""
    task = TASKS[pendulum_validation.ENV]
    plant = task.controller(task.true_psi)
    names = list(task.initial_psi)

    def row(psis: list[dict]) -> dict:
        radii = [closed_loop_radius(task.controller(psi), plant) for psi in psis]
        values = {name: [psi[name] for psi in psis] for name in names}
        return {"ψ": ", ".join(f"{name} {span(values[name], '.3f')}" for name in names),
                "closed-loop spectral radius": span(radii, ".3f"),
                "stabilises the upright": f"{sum(r < 1 for r in radii)}/{len(radii)}"}
    rows = {"ψ₀ (every PK run's start)": row([task.initial_psi]), "true ψ": row([task.true_psi])}
    pk = table[table["algo"].str.startswith("pk-")].assign(variant=table["variant"].astype(object).fillna(""))
    pk = pk[pk["variant"] != pendulum_validation.NO_PRIOR]  # its prior's action is left out
    for (algo, variant), runs in pk.groupby(["algo", "variant"], sort=False):
        label = Job(pendulum_validation.ENV, algo, 0, 1, variant=variant).label
        rows[f"{label}, at the end"] = row([{name: run[f"psi_{name}"] for name in names} for _, run in runs.iterrows()])
    return pd.DataFrame(rows).T


def span(values, spec: str) -> str:
    """The range of `values` as "lo–hi" (one value where they agree to the format `spec`)."""
    lo, hi = format(min(values), spec), format(max(values), spec)
    return lo if lo == hi else f"{lo}–{hi}"


def reading_for_both(verdicts: list[str], readings: dict[str, str]) -> str:
    """The sentence of a stated rule's reading: `readings` of the verdict PK-SAC's and PK-TD3's runs share, or, where
    their `verdicts` differ or have no reading, that the rule reads neither for both."""
    if verdicts[0] == verdicts[1] and verdicts[0] in readings:
        return f"So, for both agents: {readings[verdicts[0]]}."
    return f"The rule reads PK-SAC's runs as \"{verdicts[0]}\" and PK-TD3's as \"{verdicts[1]}\": no reading for both."


def frozen_true_psi_reading(table: pd.DataFrame) -> str:
    """The reading that :data:`~pkpaper.experiments.pendulum_validation.FROZEN_TRUE_PSI` states before its runs,
    applied to ``pendulum_validation.csv``: per PK agent, with ψ frozen at the true value, below the base on at most 2
    of the seeds in 5 says the recipe's gap lies in ψ's training or its start; on 4 in 5 or more, a mean difference
    nearer that of ψ trained than that of ψ frozen at ψ₀ says ψ₀'s prior made the larger gap, and nearer that of ψ
    frozen at ψ₀ says freezing ψ makes it; between, neither (:func:`level_with_base`'s paired differences)."""
    texts, verdicts = [], []
    for pk in ("pk-sac", "pk-td3"):
        true, frozen, trained = (level_with_base(table, pk, variant) for variant in
                                 (pendulum_validation.FROZEN_TRUE_PSI, pendulum_validation.FROZEN_PSI, ""))
        share = true["below"] / true["seeds"]
        nearer_trained = abs(true["paired"] - trained["paired"]) < abs(true["paired"] - frozen["paired"])
        verdicts.append("training" if share <= 2 / 5 else "neither" if share < 4 / 5
                        else "start" if nearer_trained else "freezing")
        texts.append(f"{pk.upper()} with ψ frozen at the true value ends below {pk.removeprefix('pk-').upper()} on "
                     f"{true['below']}/{true['seeds']} seeds, {true['paired']:+.0f} on average (ψ trained: "
                     f"{trained['paired']:+.0f}; ψ frozen at ψ₀: {frozen['paired']:+.0f})")
    readings = {"training": "a frozen prior that stabilises the upright ends level, so the recipe's gap with ψ trained "
                            "lies in ψ's training or its start at ψ₀",
                "start": "ψ₀'s prior, which does not stabilise the upright, made the larger gap of ψ frozen at ψ₀, and "
                         "the recipe's gap lies in the stabilising prior's action or the PK actor itself",
                "freezing": "freezing ψ makes that larger gap whatever its value"}
    verdict = reading_for_both(verdicts, readings)
    return "Reading (`FROZEN_TRUE_PSI`, stated before its runs): " + ". ".join(texts) + ". " + verdict


def no_prior_reading(table: pd.DataFrame) -> str:
    """The reading that :data:`~pkpaper.experiments.pendulum_validation.NO_PRIOR` states before its runs, applied to
    ``pendulum_validation.csv``: per PK agent as printed without the prior's action, below the base on at most 2 of
    the seeds in 5 says the prior's action makes the as-printed agent's gap, on 4 in 5 or more the PK actor without it
    does, between neither (:func:`level_with_base`'s paired differences); beside it, the same agent as printed, and
    the mean difference without the prior as a share of the one with it, which the rule does not read."""
    texts, verdicts, sizes = [], [], []
    for pk in ("pk-sac", "pk-td3"):
        bare, printed = (level_with_base(table, pk, variant) for variant in (pendulum_validation.NO_PRIOR, PAPER_VARIANT))
        share = bare["below"] / bare["seeds"]
        sizes.append(f"{bare['paired'] / printed['paired']:.0%} of it for {pk.upper()}" if printed["paired"] < 0 else
                     f"{bare['paired']:+.0f} for {pk.upper()}, whose as-printed runs end above their base")
        verdicts.append("prior" if share <= 2 / 5 else "actor" if share >= 4 / 5 else "neither")
        texts.append(f"{pk.upper()} as printed without the prior ends below {pk.removeprefix('pk-').upper()} on "
                     f"{bare['below']}/{bare['seeds']} seeds, {bare['paired']:+.0f} on average (with it: below on "
                     f"{printed['below']}/{printed['seeds']}, {printed['paired']:+.0f})")
    readings = {"prior": "the prior's action makes the as-printed agents' gap",
                "actor": "the PK actor without the prior's action makes the as-printed agents' gap"}
    verdict = reading_for_both(verdicts, readings)
    size = ("The rule counts the seeds below the base, not by how much: the mean difference without the prior is "
            + " and ".join(sizes) + ".")
    return "Reading (`NO_PRIOR`, stated before its runs): " + ". ".join(texts) + ". " + verdict + " " + size


SB3_AGENTS = {"sb3-sac": "SB3 SAC", "pk-sb3-sac-paper": "SB3 SAC + PKSACPolicy (as printed)",
              "pk-sb3-sac": "PKSAC (SB3 with the recipe)", "sac": "our SAC", "pk-sac": "our PK-SAC (recipe)"}
"""Display names of ``sb3_comparison.csv``'s agents, in the table's order."""


def sb3_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per agent (rows of ``sb3_comparison.csv``) and task, the IQM [95 % stratified bootstrap] over seeds of
    the last evaluation's return and balance rate within the comparison's budget, and that evaluation's step
    (its values over seeds, joined by "/")."""
    rows = {}
    for agent, label in SB3_AGENTS.items():
        row = {}
        for env, name in TASK_NAMES.items():
            runs = table[(table["agent"] == agent) & (table["env"] == env)]
            if runs.empty:
                continue
            row[f"{name}: step"] = "/".join(str(step) for step in sorted(set(runs["step"].astype(int))))
            row[f"{name}: return"] = interval(*iqm_interval(runs["return"]))
            row[f"{name}: balance"] = interval(*(100 * np.asarray(iqm_interval(runs["balance"]))))
        rows[label] = row
    return pd.DataFrame(rows).T.fillna("")


def sb3_agreement(table: pd.DataFrame, ours: str = "pk-sac", theirs: str = "pk-sb3-sac") -> pd.DataFrame:
    """Whether the SB3 path with the recipe (`theirs`) matches our agent with the recipe (`ours`): per task and
    measure (final return, balance rate in %), the two IQM intervals of :func:`sb3_table` and whether they overlap."""
    rows = []
    for env, name in TASK_NAMES.items():
        for measure in ("return", "balance"):
            unit = 100 if measure == "balance" else 1  # balance rates in %, as in sb3_table
            ranges = {agent: unit * np.asarray(iqm_interval(table.loc[(table["agent"] == agent) & (table["env"] == env), measure]))
                      for agent in (ours, theirs)}
            (_, low_a, high_a), (_, low_b, high_b) = ranges[ours], ranges[theirs]
            rows.append({"task": name, "measure": measure, SB3_AGENTS[ours]: interval(*ranges[ours]),
                         SB3_AGENTS[theirs]: interval(*ranges[theirs]),
                         "intervals overlap": bool(low_a <= high_b and low_b <= high_a)})
    return pd.DataFrame(rows)


SB3_BASELINE_AGENTS = {"sac": "our SAC", "sb3-sac": "SB3 SAC", "td3": "our TD3", "sb3-td3": "SB3 TD3"}
"""Display names of ``sb3_baselines.csv``'s agents at their defaults (ours: Spinning Up's), in the table's order."""
SB3_BASELINE_STEPS = (20_000, 40_000, 80_000)
"""The steps at which :func:`sb3_baselines_table` reads the balance rate."""


def _first_full_balance(runs: pd.DataFrame) -> pd.Series:
    """Per seed of `runs` (evaluations of one agent): the first step at which every evaluation episode
    balanced (NaN where none did)."""
    return runs.groupby("seed").apply(lambda run: first_step_reaching(run["step"], run["completed"], 1.0),
                                      include_groups=False)


def _balance_cell(values) -> str:
    return interval(*(100 * np.asarray(iqm_interval(values))))


def sb3_baselines_table(table: pd.DataFrame, steps=SB3_BASELINE_STEPS) -> pd.DataFrame:
    """Per agent of ``sb3_baselines.csv`` at its defaults (setting ``""``, :data:`SB3_BASELINE_AGENTS`): the balance
    rate (%) at each of `steps` and the return at the last, IQM [95 %] over seeds, and how many seeds balanced every
    evaluation episode at some evaluation by the last of `steps` (the median over them of the first such step)."""
    table = table.assign(setting=table["setting"].fillna(""))  # an empty setting reads back from CSV as NaN
    rows = {}
    for agent, label in SB3_BASELINE_AGENTS.items():
        runs = table[(table["agent"] == agent) & (table["setting"] == "") & (table["step"] <= steps[-1])]
        if runs.empty:
            raise ValueError(f"sb3_baselines.csv has no runs of {agent!r} at its defaults")
        at = {step: runs[runs["step"] == step] for step in steps}
        short = [step for step, rows_at in at.items() if rows_at["seed"].nunique() != runs["seed"].nunique()]
        if short:
            raise ValueError(f"sb3_baselines.csv: not every run of {agent!r} was evaluated at step(s) {short}")
        row = {f"balance at {thousands(step)}": _balance_cell(at[step]["completed"]) for step in steps}
        row[f"return at {thousands(steps[-1])}"] = interval(*iqm_interval(at[steps[-1]]["return"]))
        first = _first_full_balance(runs)
        reached = first.dropna()
        row["seeds balancing every episode"] = (f"{len(reached)}/{len(first)}"
                                                + (f" (from {thousands(reached.median())})" if len(reached) else ""))
        rows[label] = row
    return pd.DataFrame(rows).T


def sb3_settings_table(table: pd.DataFrame, budget: int = sb3_baselines.ABLATION_STEPS,
                       seeds=sb3_baselines.ABLATION_SEEDS) -> pd.DataFrame:
    """The ablation of ``sb3_baselines.csv``: SB3's SAC at its defaults, with each setting of
    :data:`~pkpaper.experiments.sb3_baselines.SETTINGS` at Spinning Up's value, and our SAC, on the ablation's `seeds`
    and evaluations up to `budget`. Per row, IQM [95 %] over seeds of the balance rate (%) at `budget` and of its mean
    over the evaluations (each seed's area under its balance curve), the seeds that balanced every episode at some
    evaluation, and (for the settings) ``above the defaults``: whether that mean's IQM lies above the upper end of the
    defaults' interval."""
    table = table.assign(setting=table["setting"].fillna(""))  # an empty setting reads back from CSV as NaN
    selected = table[table["seed"].isin(seeds) & (table["step"] <= budget)]
    groups = {"SB3 SAC (its defaults)": ("sb3-sac", "")}
    groups |= {f"SB3 SAC, {name}": ("sb3-sac", name) for name in sb3_baselines.SETTINGS}
    groups["our SAC"] = ("sac", "")
    rows, defaults_high = {}, None
    for label, (agent, setting) in groups.items():
        runs = selected[(selected["agent"] == agent) & (selected["setting"] == setting)]
        if runs["seed"].nunique() != len(seeds) or (runs["step"] == budget).sum() != len(seeds):
            raise ValueError(f"sb3_baselines.csv: {label} lacks a run of seeds {list(seeds)} evaluated at {budget}")
        mean_balance = runs.groupby("seed")["completed"].mean()
        point, _, high = iqm_interval(mean_balance)
        first = _first_full_balance(runs)
        rows[label] = {f"balance at {thousands(budget)}": _balance_cell(runs.loc[runs["step"] == budget, "completed"]),
                       "mean balance over evaluations": _balance_cell(mean_balance),
                       "seeds balancing every episode": f"{first.notna().sum()}/{len(first)}",
                       "above the defaults": None if setting == "" or agent != "sb3-sac" else bool(point > defaults_high)}
        if agent == "sb3-sac" and setting == "":
            defaults_high = high
    return pd.DataFrame(rows).T


def sb3_baselines_reading(baselines: pd.DataFrame, settings: pd.DataFrame) -> str:
    """The paper's claim that SAC and TD3 fail on the double pendulum beyond 80 000 steps (§V-B), read from
    :func:`sb3_baselines_table` and :func:`sb3_settings_table`: which implementations it holds for (no seed
    balancing every evaluation episode at any evaluation) and which settings move SB3's SAC above its defaults."""
    counts = baselines["seeds balancing every episode"].str.split(" ").str[0]
    failing = [label for label, count in counts.items() if count.startswith("0/")]
    holds = ("it holds for " + " and ".join(failing)) if failing else "it holds for none of them"
    lifted = [label.removeprefix("SB3 SAC, ") for label, above in settings["above the defaults"].items() if above is True]
    lift = (("SB3's SAC with " + ", ".join(f"`{name}`" for name in lifted)
             + " at Spinning Up's value lies above its defaults' interval in the mean balance rate") if lifted
            else "no single setting at Spinning Up's value lifts SB3's SAC above its defaults' interval in the mean "
                 "balance rate")
    return (f"The paper's claim that SAC and TD3 consistently fail beyond 80 000 steps, read as no seed balancing every "
            f"evaluation episode at any evaluation: {holds} ("
            + "; ".join(f"{label} {count}" for label, count in counts.items()) + f" seeds). In the ablation, {lift}.")


# ---------------------------------------------------------------------------------------------
# the paper's claims, checked

def claims_table(cartpole: pd.DataFrame, idp: pd.DataFrame, costs: pd.DataFrame, mecanum: pd.DataFrame,
                 variation: pd.DataFrame, improvement_by: pd.DataFrame, pendulum: pd.DataFrame,
                 early: pd.DataFrame | None = None) -> pd.DataFrame:
    """The paper's claims with ours as printed and with the recipe, and whether each holds.

    Arguments: :func:`cartpole_outcomes`, :func:`idp_evaluations`, :func:`cost_statistics`,
    :func:`mecanum_costs`, :func:`action_variation`, :func:`idp_improvement`, ``pendulum_validation.csv``, and
    ``idp_early_actors.csv`` (its row is left out where that is ``None``)."""
    rows = []

    def add(claim, paper, check: Callable[[str], tuple[bool, str]]):
        printed, recipe = check(PAPER_VARIANT), check("")
        rows.append({"claim": claim, "paper": paper, "as printed": printed[1], "holds as printed": printed[0],
                     "with the recipe": recipe[1], "holds with the recipe": recipe[0]})

    def named(algo, variant):
        return f"{algo}-{variant}" if variant else algo

    def cartpole_speed(variant, column="median_steps"):
        texts, holds = [], True
        for pk, base in (("pk-sac", "sac"), ("pk-td3", "td3")):
            row, ref = cartpole.loc[named(pk, variant)], cartpole.loc[base]
            all_reached = row["reached"] == row["seeds"]
            fast = all_reached and (not ref["reached"] or row[column] <= 0.5 * ref["median_steps"])
            holds &= bool(fast)
            median = f"median {row[column]:.0f}" if row["reached"] else "never"
            texts.append(f"{row['label']} {row['reached']}/{row['seeds']} ({median} vs {ref['median_steps']:.0f})")
        return holds, "; ".join(texts)
    add("CartPole: PK-SAC and PK-TD3 reach 475 in every seed, in at most half the median steps of SAC / TD3",
        "faster than SAC / TD3 (Fig. 3a)", cartpole_speed)
    if "median_counted" in cartpole:
        add("CartPole: the same, the environment steps of the recipe's exploration calibration counted",
            "(our check; the paper has no calibration)", lambda variant: cartpole_speed(variant, "median_counted"))

    def cartpole_floor(variant):
        ratios = {cartpole.loc[named(pk, variant), "label"]: cartpole.loc[named(pk, variant), "min_over_prior"]
                  for pk in ("pk-sac", "pk-td3", "pk-pg")}
        return all(r >= 0.5 for r in ratios.values()), ", ".join(f"{k} {v:.2f}" for k, v in ratios.items())
    add("CartPole: no PK agent's IQM evaluation falls below half its prior's", "(our check; not in the paper)", cartpole_floor)

    def pg(variant):
        row, ref = cartpole.loc[named("pk-pg", variant)], cartpole.loc["pg"]
        holds = row["final"] > ref["final"] and row["reached"] > 0 and ref["reached"] == 0
        return bool(holds), f"final {row['final']:.0f} vs {ref['final']:.0f}; reached {row['reached']}/{row['seeds']} vs {ref['reached']}/{ref['seeds']}"
    add("CartPole: PK-PG ends above PG and reaches 475 where PG does not", "PK-PG succeeds where PG fails", pg)

    def idp_outset(variant):
        texts, holds = [], True
        for pk, base in (("PK-SAC", "SAC"), ("PK-TD3", "TD3")):
            label = f"{pk} (as printed)" if variant else pk
            at_1000 = idp.loc[(label, 1000), "return IQM"]
            at_end = idp.loc[(base, idp_curves.STEPS[base.lower()]), "return IQM"]
            holds &= bool(at_1000 > at_end)
            texts.append(f"{pk} {at_1000:.0f} vs {base} {at_end:.0f}")
        return holds, "; ".join(texts)
    # whether they keep the prior's balance rate is the next claim's, at every evaluation and as IQMs over seeds
    add("Double pendulum: PK agents' IQM return at 1 000 steps above SAC's / TD3's at 80 000",
        "high return from the outset; SAC and TD3 fail beyond 80 000 steps (Fig. 3b)", idp_outset)

    def idp_kept(variant):
        texts, holds = [], True
        for pk in ("pk-sac", "pk-td3"):
            row = improvement_by.loc[named(pk, variant)]
            holds &= bool(row["lowest balance"] >= row["prior balance"] - KEEP_MARGIN)
            texts.append(f"{pk.upper()} lowest {share(row['lowest balance'])} (prior {share(row['prior balance'])})")
        return holds, "; ".join(texts)
    add(f"Double pendulum: PK agents' IQM balance rate never more than {KEEP_MARGIN:.1f} below their prior's",
        "high return from the outset (Fig. 3b)", idp_kept)

    def idp_improves(variant):
        texts, holds = [], True
        for pk in ("pk-sac", "pk-td3"):
            row = improvement_by.loc[named(pk, variant)]
            holds &= bool(row["at return"] > row["prior return high"] and row["at balance"] > row["prior balance high"])
            prior = interval(row["prior return"], row["prior return low"], row["prior return high"])
            texts.append(f"{pk.upper()} return {row['at return']:.0f} vs prior {prior}, "
                         f"balance {share(row['at balance'])} vs prior {share(row['prior balance'])} "
                         f"[{share(row['prior balance low'])}, {share(row['prior balance high'])}]")
        return holds, "; ".join(texts)
    add(f"Double pendulum: by {thousands(IMPROVEMENT_STEP)} steps PK agents' IQM return and balance rate lie above the "
        "prior's 95 % interval", "continues to enhance performance within a few hundred steps (§V-B)",
        idp_improves)

    def idp_improves_many(variant):
        texts, holds = [], True
        for pk in ("pk-sac", "pk-td3"):
            ok, text = early_actors_test(early, idp_early_actors.run_name(pk, variant))
            holds &= ok
            texts.append(f"{pk.upper()} {text}")
        return holds, "; ".join(texts)
    if early is not None:
        add(f"Double pendulum: the same test over {idp_final_actors.EPISODES} episodes per seed, each PK run retrained to "
            f"{thousands(idp_early_actors.STEPS)} steps", "(our check with more episodes than the curves' evaluations)",
            idp_improves_many)

    def table_one(variant):
        texts, holds = [], True
        for pk in ("PK-SAC", "PK-TD3"):
            ok, above, rows, fall_share = table_one_test(costs, f"{pk} (as printed)" if variant else pk)
            holds &= ok
            texts.append(f"{pk} above on {above}/{rows} rows, fell in {share(fall_share)}")
        return holds, "; ".join(texts)
    add("Double pendulum, Table I: PK-SAC and PK-TD3 above the exact LQR on every row, and not by falling sooner "
        "(at most half the episodes fall)", "PK −710 … −1 013 against LQR −10 445 … −11 636", table_one)

    def tracking(variant):
        label = "PK-SAC (as printed)" if variant else "PK-SAC"
        gains = {start: improvement(mecanum.loc[(start, label), "mean"], mecanum.loc[(start, "SAC"), "mean"])
                 for start in ("upper", "lower")}
        paper = {start: improvement(mecanum_tracking.PAPER.loc[start, "PK-SAC"], mecanum_tracking.PAPER.loc[start, "SAC"])
                 for start in gains}
        holds = all(gains[s] >= round(paper[s], 1) for s in gains)
        return holds, f"upper {gains['upper']:.1f} %, lower {gains['lower']:.1f} %"
    add('Mecanum ("real", zero-shot): PK-SAC\'s tracking cost at least as far below SAC\'s as in the paper',
        "27.3 % (upper), 39.9 % (lower) below SAC (Table III)", tracking)

    def prior_kept(variant):
        label = "PK-SAC (as printed)" if variant else "PK-SAC"
        texts, holds = [], True
        for start in ("upper", "lower"):
            ours, lqr = mecanum.loc[(start, label), "mean"], mecanum.loc[(start, "LQR"), "mean"]
            holds &= bool(ours <= lqr)
            texts.append(f"{start} {ours:.2f} vs {lqr:.2f}")
        return holds, "; ".join(texts)
    add("Mecanum: PK-SAC no worse than its prior, the nominal LQR, from either start", "(our check; not in the paper)", prior_kept)

    def smooth(variant):
        label = "PK-SAC (as printed)" if variant else "PK-SAC"
        ours, sac = variation.loc[label], variation.loc["SAC"]
        holds = bool(ours["δv TV mean"] < sac["δv TV mean"] and ours["δω TV mean"] < sac["δω TV mean"])
        return holds, (f"δv {ours['δv TV mean']:.2f} vs {sac['δv TV mean']:.2f}, "
                       f"δω {ours['δω TV mean']:.2f} vs {sac['δω TV mean']:.2f}")
    add("Mecanum: PK-SAC's actions vary less than SAC's (total variation from the lower start)",
        "less fluctuation than SAC (Fig. 6)", smooth)

    def weak_prior(variant):
        texts, holds = [], True
        for pk in ("pk-sac", "pk-td3"):
            level = level_with_base(pendulum, pk, variant)
            holds &= level["level"]
            texts.append(f"{pk.upper()} {level['pk']:.0f} vs {pk.removeprefix('pk-').upper()} {level['base']:.0f} "
                         f"(its interval from {level['base low']:.0f}; by seed {paired_text(level)})")
        return holds, "; ".join(texts)
    add("Pendulum-v1, a weak prior (an LQR at the upright cannot swing up): PK-SAC and PK-TD3 end level with SAC / "
        "TD3 (final IQM return at or above the lower end of the base's 95 % interval)",
        "(our check; not in the paper)", weak_prior)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------
# the page

def load_all(data: Path = DATA) -> dict[str, pd.DataFrame]:
    """Every table the results page needs, computed from the stored runs and summaries in `data`."""
    cartpole_logs = load_runs(cartpole_curves.jobs(quick=False), data)
    idp_logs = load_runs(idp_curves.jobs(quick=False), data)
    table_one = load_table("idp_cost_table.csv", data)
    calibration = load_table("calibration_cost.csv", data) if (Path(data) / "calibration_cost.csv").exists() else None
    tables = {"cartpole": cartpole_outcomes(cartpole_logs, calibration=calibration),
              "idp": idp_evaluations(idp_logs, load_table("idp_lqr.csv", data)),
              "idp_improvement": idp_improvement(idp_logs),
              "idp_prior_phase": prior_phase(idp_logs, idp_curves.jobs(quick=False)),
              "idp_headroom": idp_headroom(load_table("model_knowledge_priors.csv", data), load_table("idp_lqr.csv", data)),
              "idp_exact_start": idp_exact_start(load_runs(
                  [job for job in model_knowledge.pk_jobs(quick=False)
                   if job.env_id == DOUBLE_PENDULUM and job.variant == EXACT_START], data)),
              "idp_experience": training_experience(idp_logs, gym.spec(DOUBLE_PENDULUM).max_episode_steps),
              "idp_residual_share": residual_share(idp_logs),
              "costs": cost_statistics(table_one),
              "cost_parts": cost_parts(table_one, load_table("idp_cost_table_parts.csv", data)),
              "mecanum": mecanum_costs(load_table("mecanum_tracking.csv", data)),
              "mecanum_intervals": mecanum_improvement_intervals(load_table("mecanum_tracking.csv", data)),
              "variation": action_variation(load_table("mecanum_trajectories.csv", data)),
              "mecanum_parts": mecanum_parts_table(load_table("mecanum_tracking.csv", data),
                                                   load_table("mecanum_parts.csv", data)),
              "cartpole_lqr": load_table("cartpole_lqr.csv", data)}
    if calibration is not None:  # a study whose summary may be still to come: its section says so
        tables["calibration_cost"] = calibration
    ablation_logs = load_runs([job for job in pk_ablation.jobs(quick=False)  # the replications' runs may be still to come
                               if job.variant.removeprefix(pk_ablation.PREFIX) not in REPLICATIONS
                               or job.done(runs_folder(data))], data)
    ablation_runs = load_table("pk_ablation.csv", data)
    tables["ablation"] = ablation_table(ablation_runs, ablation_logs)
    tables["penalty_strength"] = keep_improve_table(ablation_logs, ablation_runs)
    tables["wide_starts_tests"] = keep_improve_table(ablation_logs, ablation_runs, variants=(pk_ablation.WIDE_STARTS,))
    tables["wide_starts_kept"] = keep_improve_summary(tables["wide_starts_tests"])
    ablation_costs, ablation_parts = (load_table(f"pk_ablation_cost_table{suffix}.csv", data) for suffix in ("", "_parts"))
    tables["wide_starts_costs"] = wide_starts_costs(table_one, ablation_costs)
    tables["strength_costs"] = strength_costs(table_one, ablation_costs, ablation_parts)
    replicated = {job.name for job in pk_ablation.jobs(quick=False)
                  if job.variant.removeprefix(pk_ablation.PREFIX) in REPLICATIONS}
    if replicated <= set(ablation_costs["policy"]):  # runs that may be still to come
        tables["replication_costs"] = strength_costs(table_one, ablation_costs, ablation_parts, REPLICATIONS)
        tables["replication_kept"] = keep_improve_table(ablation_logs, ablation_runs, variants=REPLICATIONS)
    runs, priors = load_table("model_knowledge.csv", data), load_table("model_knowledge_priors.csv", data)
    tables["knowledge"] = model_knowledge.aggregate(runs, priors)
    eps_jobs = [job for job in model_knowledge.pk_jobs(quick=False)
                if job.env_id == CARTPOLE and job.variant.startswith(model_knowledge.PREFIX + "eps-")]
    tables["knowledge_counts"] = knowledge_counts(runs, load_runs(eps_jobs, data))
    pg_jobs = [job for job in cartpole_curves.jobs(quick=False) if job.algo in ("pg", "pk-pg") and not job.variant]
    tables["policy_gradient"] = policy_gradient_table(load_runs(model_knowledge.ppo_jobs(quick=False) + pg_jobs, data))
    tables["lqr_baselines"] = lqr_baselines_table(load_table("lqr_baselines.csv", data))
    tables["pendulum_runs"] = load_table("pendulum_validation.csv", data)
    tables["pendulum"] = pendulum_table(tables["pendulum_runs"])
    selection_rows = load_table("recipe_selection.csv", data)
    tables["selection"] = selection_table(selection_rows, load_table("pendulum_validation.csv", data))
    tables["selection_intervals"] = candidate_intervals(selection_rows)
    tables["selection_kept_and_improved"] = pd.Series(kept_and_improved(selection_rows), dtype=str)
    if (Path(data) / "recipe_refinement.csv").exists():  # a study whose runs may be still to come: its section says so
        tables["refinement_rows"] = load_table("recipe_refinement.csv", data)
        tables["refinement"] = refinement_table(tables["refinement_rows"])
        tables["refinement_intervals"] = candidate_intervals(tables["refinement_rows"])
        refined = [job for job in recipe_refinement.jobs(quick=False) if job.env_id == DOUBLE_PENDULUM]
        limits = {job.variant.removeprefix(recipe_refinement.PREFIX):
                  job.hyperparameters().episode_cut or gym.spec(DOUBLE_PENDULUM).max_episode_steps for job in refined}
        refined_logs = load_runs(refined, data)
        tables["refinement_experience"] = refinement_experience(refined_logs, limits)
        tables["refinement_psi"] = psi_drift(by_refinement_candidate(refined_logs))
        task = TASKS[DOUBLE_PENDULUM]
        tables["refinement_true_psi"] = {name: task.true_psi[name] / task.initial_psi[name] for name in task.initial_psi}
    if (Path(data) / "recipe_replication.csv").exists():  # a study whose runs may be still to come: its section says so
        tables["refinement_replication"] = load_table("recipe_replication.csv", data)
    if (Path(data) / "recipe_long_runs.csv").exists():  # a study whose runs may be still to come: its section says so
        tables["long_runs"] = load_table("recipe_long_runs.csv", data)
    if (Path(data) / "idp_final_actors.csv").exists():  # a study whose summary may be still to come: its section says so
        tables["final_actors"] = load_table("idp_final_actors.csv", data)
    if (Path(data) / "idp_early_actors.csv").exists():  # a study whose runs may be still to come: its section says so
        tables["early_actors"] = load_table("idp_early_actors.csv", data)
    if (Path(data) / "recipe_fit_region.csv").exists():  # a study whose runs may be still to come: its section says so
        tables["fit_region"] = load_table("recipe_fit_region.csv", data)
        tables["fit_region_psi"] = load_table("recipe_fit_region_psi.csv", data)
    if (Path(data) / "adoption_trial.csv").exists():  # a study whose runs may be still to come: its section says so
        trial = adoption_trial_tables(load_table("adoption_trial.csv", data), cartpole_logs, idp_logs)
        tables["trial_cartpole"], tables["trial_pendulum"] = trial["cartpole"], trial["pendulum"]
        tables["trial_mecanum"] = mecanum_parts_table(
            load_table("mecanum_tracking.csv", data), load_table("adoption_trial_mecanum.csv", data),
            [job for job in adoption_trial.jobs(quick=False) if job.env_id == MECANUM])
    sb3 = load_table("sb3_comparison.csv", data)
    tables["sb3"], tables["sb3_agreement"] = sb3_table(sb3), sb3_agreement(sb3)
    if (Path(data) / "sb3_baselines.csv").exists():  # a study whose runs may be still to come: its section says so
        baselines = load_table("sb3_baselines.csv", data)
        tables["sb3_baselines"], tables["sb3_settings"] = sb3_baselines_table(baselines), sb3_settings_table(baselines)
    return tables


def sb3_baselines_section(tables: dict[str, pd.DataFrame]) -> list[str]:
    """The results page's paragraphs on ``sb3_baselines`` from :func:`load_all`'s `tables`; one sentence saying
    the summary is not stored where it is not."""
    head = ("The double pendulum's baselines beside a peer (`pkpaper/experiments/sb3_baselines.py`): our SAC and TD3 "
            "(Spinning Up's defaults, the curve runs of Fig. 3b) and Stable-Baselines3's, each with its own defaults "
            "(SB3's TD3: no action noise, `pkpaper.sb3.SB3TD3Config`; the ablation below is of SAC only), on "
            f"the same environment, starts and evaluation ({sb3_baselines.EVAL_EPISODES} episodes every "
            f"{thousands(sb3_baselines.EVAL_EVERY)} steps), {len(sb3_baselines.SEEDS)} seeds, "
            f"{thousands(sb3_baselines.STEPS)} steps; balance rate in %, IQM [95 %] over seeds:")
    if "sb3_baselines" not in tables:
        return [head.removesuffix(":") + ". Its summary `sb3_baselines.csv` is not stored yet (`make studies` trains "
                "its runs and writes it)."]
    return [head, markdown(tables["sb3_baselines"]),
            f"Which setting separates SB3's SAC from ours: SB3's SAC with one setting at a time at Spinning Up's value "
            f"(`SETTINGS` of the module), seeds {', '.join(map(str, sb3_baselines.ABLATION_SEEDS))}, "
            f"{thousands(sb3_baselines.ABLATION_STEPS)} steps, beside its defaults and our SAC on the same seeds and "
            "steps:",
            markdown(tables["sb3_settings"]),
            sb3_baselines_reading(tables["sb3_baselines"], tables["sb3_settings"])]


def incomplete_runs_note(stored: pd.DataFrame) -> str:
    """A sentence naming each experiment of `stored` (:func:`~pkpaper.experiments.stored_runs`) whose stored runs
    are not all of its current definition: runs stored under another protocol, trained by older code or with another
    recipe than today's, or not stored;
    empty when every experiment has all of its runs from today's code."""
    parts = []
    for row in stored.itertuples():
        gaps = [f"{row.other_protocol} stored under another protocol"] if row.other_protocol else []
        gaps += [f"{row.older_code} trained by code older than the rerun's"] if row.older_code else []
        gaps += [f"{row.other_recipe} trained with another recipe than today's"] if row.other_recipe else []
        missing = row.runs - row.stored - row.other_protocol
        gaps += [f"{missing} not stored"] if missing else []
        if gaps:
            parts.append(f"`{row.experiment}` ({' and '.join(gaps)}, of {row.runs} runs)")
    if not parts:
        return ""
    return ("Not every experiment's stored runs are of its current definition: " + "; ".join(parts)
            + ". Their sections read the summaries written from the runs stored then (`data/README.md`).")


def render_results(data: Path = DATA) -> str:
    """The markdown of ``docs/results.md`` from the results stored in `data`."""
    t = load_all(data)
    lqr = t["cartpole_lqr"]["return"]
    sections = [
        "# Results",
        "Generated by `python -m pkpaper docs` (part of `make figures`) from the stored results in `data/`, whose "
        "provenance is in `data/README.md`; do not edit by hand. Every number here is computed by `pkpaper.claims` "
        "(tested in `tests/test_claims.py`). Aggregates over seeds are interquartile means (IQM) with 95 % percentile "
        "bootstrap intervals (`pkpaper.stats`). Every PK agent runs twice: **as printed** (its algorithm's stock "
        "settings, as in the paper) and **with the recipe** ([recipe.md](recipe.md)). The notebooks in `notebooks/` "
        "draw the figures from the same data.",
        *filter(None, [incomplete_runs_note(stored_runs(data))]),
        "## The paper's claims",
        markdown(claims_table(t["cartpole"], t["idp"], t["costs"], t["mecanum"], t["variation"], t["idp_improvement"],
                              t["pendulum_runs"], t.get("early_actors")),
                 index=False),
        *calibration_cost_section(t),
        "## CartPole from the wrong ψ (Fig. 3a)",
        "`notebooks/01_cartpole_curves.ipynb`, `figures/cartpole_curves.png`; settings in "
        "`pkpaper/experiments/cartpole_curves.py`. Seeds reaching 475, the median step at which they did, the final "
        "evaluation return, and for PK agents the lowest point of the IQM curve after step 0 over the prior's (step 0). "
        f"The LQR designed on the wrong ψ scores {lqr.mean():.1f} ± {lqr.std(ddof=0):.1f} over {len(lqr)} episodes "
        "(paper: about 100).",
        markdown(cartpole_table(t["cartpole"])),
        "## Double pendulum (Fig. 3b)",
        "`notebooks/02_idp_curves.ipynb`, `figures/idp_curves.png`; settings in `pkpaper/experiments/idp_curves.py`. "
        "Widened initial states, the charged protocol ([environments.md](environments.md)); balance rate: each seed's "
        "share of evaluation episodes that stayed up for all 1 000 steps, IQM over seeds.",
        markdown(idp_table(t["idp"])),
        t["idp_prior_phase"],
        "Evaluation at step 0 (the prior, for PK agents), at 1 000 steps and at the end of each run:",
        markdown(t["idp"].reset_index().assign(step=lambda f: f["step"].map(lambda s: "" if pd.isna(s) else f"{s:.0f}")),
                 index=False),
        "What each agent had to learn from: training episodes finished by each step, and (in brackets) those that "
        "fell, medians over seeds. An episode that does not fall lasts 1 000 steps, so an agent that balances finishes "
        "few episodes, and sees few falls to learn from, within a budget:",
        markdown(t["idp_experience"]),
        "How far training moved each PK actor from its prior: the root-mean-square of δu over that of the prior's "
        "action on the states of each evaluation (the actor's own diagnostics), IQM [95 %] over seeds (the ablation "
        "below removes the recipe's restoring force on δu):",
        residual_share_markdown(t["idp_residual_share"]),
        t["idp_headroom"],
        t["idp_exact_start"],
        *final_actors_section(t),
        *early_actors_section(t),
        "## Table I: cost against the LQR",
        "`notebooks/03_idp_cost_table.ipynb`; the starts and their rule in `pkpaper/experiments/idp_cost_table.py` "
        f"(both poles tilted by {idp_cost_table.TILT} rad, the paper's initial velocities). Accumulated reward, higher "
        "is better; ours: mean ± std over the seeds' final policies. The agents trained from starts with each joint's "
        f"position drawn from U(±{TASKS[DOUBLE_PENDULUM].env_kwargs['position_noise']}) (`pkpaper/tasks.py`): these "
        "starts lie outside that range.",
        markdown(cost_table(t["costs"]).T),
        cost_reading(t["costs"]),
        "Each PK agent's final actors taken apart (`idp_cost_table_parts.csv`): δu removed, so that the actor acts "
        "as its prior does at the ψ it learned, and δu removed with ψ back at ψ₀, so that it acts as at step 0 "
        f"(the PK actors' `drop_residual`). Over the {len(idp_curves.SEEDS)} seeds' policies and the "
        f"{len(idp_cost_table.INITIAL_VELOCITIES)} starts, the episodes that fell, those whose cart touched the rail, "
        "and the mean return:",
        markdown(cost_parts_table(t["cost_parts"])),
        cost_parts_reading(t["cost_parts"]),
        "## Mecanum tracking, sim to \"real\" (Table III, Fig. 6)",
        "`notebooks/04_mecanum_tracking.ipynb`; there is no robot: \"real\" is a harder configuration of our simulator "
        "that no policy saw in training ([environments.md](environments.md)). Tracking cost, lower is better (mean ± "
        "std over seeds).",
        markdown(mecanum_table(t["mecanum"]).T),
        "The improvement over SAC with its 95 % bootstrap interval over seeds (PK-SAC's and SAC's seeds resampled apart; "
        "the claims table tests the point estimate, as the paper's Table III compares means):",
        markdown(t["mecanum_intervals"], index=False),
        "Action smoothness from the lower start (total variation per episode, mean and std over seeds):",
        markdown(t["variation"].map(lambda x: f"{x:.2f}")),
        "The recipe's two weak-prior parts on this held-out task (`pkpaper/experiments/mecanum_parts.py`; a measurement "
        "of their effect, not a tuning: the recipe stays as the selection chose it). Tracking cost on \"real\", mean ± "
        "std over seeds:",
        markdown(t["mecanum_parts"]),
        "## Selection of the recipe's setting",
        "`pkpaper/experiments/recipe_selection.py` states the candidates (with why each later one was added) and "
        "the rule (conditions 1–3 fixed before the runs, the pruning of rule 4 added during them, the tie-break of rule 5 "
        "added after Pendulum-v1 had shown the choice of rules 1–3 caging its agents); development tasks CartPole and the "
        "double pendulum, seeds 100–104, and for rule 5 Pendulum-v1. Balance rates are IQMs over seeds; the gain is the "
        "double pendulum's mean IQM balance rate from step 5 000 on minus the prior's; rule 5's gap is the mean over "
        "PK-SAC and PK-TD3 of the IQM final return on Pendulum-v1 minus their base algorithm's. The chosen candidate is "
        "the recipe's defaults.",
        markdown(t["selection"]),
        selection_verdict(t["selection"]) + " " + selection_improvement_sentence(t["selection_kept_and_improved"]),
        INTERVALS_HEAD,
        markdown(t["selection_intervals"], index=False),
        *refinement_section(t),
        "## Ablation of the recipe",
        "`notebooks/05_pk_ablation.ipynb`, `figures/pk_ablation.png` (curves) and `figures/pk_ablation_summary.png` "
        "(every variant); settings in `pkpaper/experiments/pk_ablation.py`. Per variant, IQMs over "
        "seeds: on CartPole the seeds reaching 475 (median step); on the double pendulum the prior's balance rate → "
        "the final one; on both the worst evaluation return after step 0 over the prior's (for the double pendulum's "
        "negative returns, above 1 is worse).",
        markdown(ablation_summary(t["ablation"])),
        "The double pendulum's agents with the δu penalty between the recipe's and none, the rest of the recipe "
        "unchanged (`pk_ablation.PENALTY_WEAKENINGS`, whose docstring states the question and the reading before "
        "the runs). Keeps: the lowest IQM balance rate after step 0 at least the prior's − "
        f"{KEEP_MARGIN:.1f}; above: the IQM balance rate and return at {thousands(IMPROVEMENT_STEP)} steps above the "
        "upper ends of the prior's 95 % intervals (the claims table's tests):",
        markdown(keep_improve_summary(t["penalty_strength"])),
        penalty_strength_reading(t["penalty_strength"]),
        "The same strengths' final actors (after the ablation's "
        f"{thousands(pk_ablation.STEPS[DOUBLE_PENDULUM, 'pk-sac'])} steps, where Table I's agents trained "
        f"{thousands(idp_curves.STEPS['pk-sac'])}) from Table I's starts (`pk_ablation_cost_table.csv`; a question "
        "asked after the runs, `pk_ablation.COST_TABLE_VARIANTS`), against the exact LQR: the Table I target's tests, "
        "and the share of episodes the actor falls in with δu removed, at the ψ it learned "
        "(`pk_ablation_cost_table_parts.csv`):",
        markdown(strength_costs_summary(t["strength_costs"])),
        penalty_cost_reading(t["strength_costs"], t["penalty_strength"]),
        *replication_section(t),
        "The recipe trained from wider starts on the double pendulum (`pk_ablation.WIDE_STARTS`: each joint's position "
        f"U(±{idp_cost_table.TILT:g}), so that the cost table's tilted starts lie inside the training distribution; its "
        f"docstring states the question and the reading before the runs), {len(pk_ablation.SEEDS)} seeds, "
        f"{thousands(pk_ablation.STEPS[DOUBLE_PENDULUM, 'pk-sac'])} steps: on its own starts the tests above, and from "
        "the cost table's starts (`pk_ablation_cost_table.csv`) beside the exact LQR and the recipe's agents of Table I "
        f"(trained {thousands(idp_curves.STEPS['pk-sac'])} steps from the task's starts), mean ± std over seeds:",
        markdown(t["wide_starts_kept"].drop(columns="δu penalty × the recipe's")),
        markdown(wide_starts_table(t["wide_starts_costs"])),
        wide_starts_reading(t["wide_starts_costs"], t["wide_starts_tests"]),
        "## How much model knowledge is enough",
        "`notebooks/06_model_knowledge.ipynb`; the conditions in [model_knowledge.md](model_knowledge.md). Area: the "
        "mean over evaluations of (R − R_zero force)/(R_exact LQR − R_zero force); \"PK budget\": within the PK runs' "
        "budget.",
        markdown(knowledge_table(t["knowledge"]), index=False),
        markdown(t["knowledge_counts"]),
        "PPO and PK-PPO beside PG and PK-PG on CartPole from the wrong ψ:",
        markdown(t["policy_gradient"]),
        "## Validations",
        "The classical LQR baselines and the double pendulum's fall protocols (`pkpaper/experiments/lqr_baselines.py`):",
        markdown(t["lqr_baselines"], index=False),
        "`Pendulum-v1` (`pkpaper/experiments/pendulum_validation.py`; deterministic evaluation return, higher is better): "
        "our SAC and TD3 against Stable-Baselines3's, and the PK agents on a weak prior (an LQR at the upright cannot "
        "swing the pendulum up), which should end level with their base algorithm. \"recipe − δu penalty\" is the recipe "
        "without its restoring force on δu, which measures that force's share of a gap; \"− prior σ inside the box\" "
        "drops `prior_within_exploration`, and \"− δu penalty × prior's slope\" `linear_region` as well (the recipe as "
        "rules 1–3 of the selection chose it). Both parts were designed after this task had shown that recipe's gap, and "
        "rule 5 of the selection reads these runs, so this task is no longer held out ([recipe.md](recipe.md)). "
        "\"recipe, ψ frozen\" keeps ψ at its initial value: whether ψ's training makes the recipe's gap by seed "
        "(its question and reading in the module's `FROZEN_PSI`); \"ψ frozen at the true value\" asks the same with a "
        "prior that holds the upright (`FROZEN_TRUE_PSI`); \"as printed, without the prior\" leaves the prior's action "
        "out, so that the PK actor is its residual network alone (`NO_PRIOR`):",
        markdown(t["pendulum"]),
        frozen_psi_reading(t["pendulum_runs"]),
        "The prior's gain at ψ₀, where every PK run starts and where `FROZEN_PSI` keeps it, at the true ψ, and at the ψ "
        "each PK agent ends with: the spectral radius of the closed loop of the true model's linearisation at the "
        "upright under that gain (`pkpaper.lqr.closed_loop_radius`; below 1 the prior holds the upright to first "
        "order, at or above 1 it lets the pendulum fall from there, however well it holds its own model's):",
        markdown(prior_stability(t["pendulum_runs"])),
        frozen_true_psi_reading(t["pendulum_runs"]),
        no_prior_reading(t["pendulum_runs"]),
        "Stable-Baselines3 with the recipe (`pkpaper/experiments/sb3_comparison.py`): SB3's SAC, SB3's SAC training "
        "`PKSACPolicy` as printed, and `pkpaper.sb3.PKSAC` with the recipe, beside our SAC and PK-SAC (their curve runs "
        "and, on the double pendulum, SB3's SAC's `sb3_baselines` runs, read to the same budget). CartPole from the "
        "wrong ψ, 10 000 steps; the double pendulum, 5 000 steps; the last evaluation within the budget (its step: the "
        f"double pendulum's baselines evaluate every {thousands(idp_curves.EVAL_EVERY['sac'])} steps), its return and "
        "balance rate (%), IQM [95 %] over 5 seeds:",
        markdown(t["sb3"]),
        "Does `PKSAC` match our PK-SAC with the recipe?",
        markdown(t["sb3_agreement"], index=False),
        *sb3_baselines_section(t),
    ]
    return "\n\n".join(sections) + "\n"


STORED_RUNS_SECTION = ("<!-- stored runs: generated by `python -m pkpaper docs` from the runs' JSON records -->",
                       "<!-- end of stored runs -->")
"""The markers between which :func:`write_stored_runs` keeps its table in ``data/README.md``."""


def stored_runs_markdown(data: Path = DATA) -> str:
    """The table of :func:`~pkpaper.experiments.stored_runs` for `data`, as markdown."""
    table = stored_runs(data).rename(columns={
        "other_protocol": "stored under another protocol", "older_code": "of code older than the rerun's",
        "other_recipe": "of another recipe than today's",
        "commits": "trained at (commit ×runs)", "dirty": "from a dirty tree", "core_h": "one-core hours",
        "longest_min": "longest run (min)"})
    return markdown(table, index=False)


def write_stored_runs(data: Path = DATA) -> Path:
    """Replace the table between :data:`STORED_RUNS_SECTION`'s markers in `data`/README.md by
    :func:`stored_runs_markdown`; a README without both markers is an error that says so."""
    path = Path(data) / "README.md"
    text = path.read_text()
    begin, end = STORED_RUNS_SECTION
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise ValueError(f"{path} needs the lines {begin!r} and {end!r}, once each and in this order, "
                         "around the generated table of stored runs")
    head, rest = text.split(begin)
    path.write_text(f"{head}{begin}\n{stored_runs_markdown(data)}\n{end}{rest.split(end, 1)[1]}")
    return path


def write_results(data: Path = DATA, path: Path = DOCS / "results.md") -> Path:
    """Render :func:`render_results` into `path` (``docs/results.md``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_results(data))
    return path
