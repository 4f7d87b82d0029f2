"""Can a trust region around the fitted prior let ψ improve on the double pendulum's prior without losing it?

The long runs (:mod:`~pkpaper.experiments.recipe_long_runs`) measured the tension this study asks about, on the
development seeds over the artifact's 20 000 steps. With the ψ fit throughout (``slowpsi-warmup-fit``, like the selected
recipe), every fit step pulls ψ back toward the ψ that best predicts the transitions, and the prior is kept but not
improved. With the fit stopped after the critic warm-up (``fit-in-warmup``), ψ's RL step acts alone: it first lifts
the balance rate above the prior's, by lowering the LQR's gain, then drives it down to 0. Round 1 of the selection had a
trust region on the prior's change (``-psiregion``: ``action_radius``, ``region_of="prior"``), which kept the double
pendulum's prior but held CartPole's wrong ψ₀, since it was anchored at ψ₀ and had no fit.

The candidate here, ``fit-region``, is ``slowpsi-warmup-fit`` with that trust region anchored at the fitted prior
(``region_anchor="fit"``): the fit identifies ψ̂ on its own and moves ψ by its steps, so that a wrong ψ₀ is still
corrected, while ψ's RL offset from ψ̂ is bounded through its effect on the action, to one calibrated σ in rms over
each batch (``action_radius`` 1, the band the replay data span around the prior; no radius was tuned). The question,
stated before these runs: on the development seeds, does it keep the double pendulum's prior over the artifact's
20 000 steps and improve on it by 5 000, and does CartPole still reach 475 in every seed?

Runs: PK-SAC and PK-TD3, seeds :data:`~pkpaper.experiments.recipe_selection.SEEDS`, the double pendulum for
:data:`STEPS` steps (evaluated every 500, 5 episodes, as the long runs, beside which the results page shows them) and
CartPole as in the selection (5 000 steps, evaluated every 250); no ``.pt``, as for the other studies.

The reading (:func:`reading`), per agent, with the long runs' rule 1 (:func:`~pkpaper.experiments.recipe_long_runs.kept`)
and the claims table's improvement test (:func:`improves`):

* CartPole short of 475 in a seed: the region holds back the fit's correction of a wrong ψ₀;
* the double pendulum's prior lost: a radius of one σ does not stop ψ's drift;
* kept, and improved by 5 000 steps: the region keeps the prior and lets ψ improve on it;
* kept, not improved: the region keeps the prior but, like the fit throughout, does not improve on it by 5 000 steps.

The radius ladder, a question asked after those runs read "a radius of one σ does not stop ψ's drift", and stated
before its runs: the same candidate with the radius at a quarter of σ (:data:`RADII`; a step of the package's own unit,
not a tuning to one value; the half between them is left for when the quarter's answer asks for it), on the same seeds,
budgets and reading (its drift sentence names each candidate's radius). Does a smaller radius stop ψ's drift, and does
it still let ψ improve on the prior by 5 000 steps?

It chooses nothing and changes no default; a candidate that keeps and improves would next face the weak-prior task
(the selection's rule 5) before any adoption.

Summary: ``recipe_fit_region.csv``, every evaluation of every run: candidate, env, algo, seed, step, return, balance
rate ``completed``, and the rms of the prior's action ``prior_rms`` and of δu ``residual_rms``;
``recipe_fit_region_psi.csv``, per double-pendulum run (candidate, algo, seed), from its final actor (the ``.pt``, kept
for this): each
component's ψ and fitted ψ̂ (``psi_<name>``, ``fitted_<name>``), the region's multiplier ``multiplier``, and, a question
asked after the runs (is ψ's RL offset what the balance rate lost?), the share of :data:`FINAL_EPISODES` evaluation
episodes (the run's evaluation starts, its first five those of its evaluations) that the final actor balances as it
is (``balanced``), with ψ set to ψ̂ (``balanced_at_fitted``, δu kept), and as the prior of step 0 (``balanced_initial``:
δu removed, ψ at ψ₀).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd
import torch

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import recipe_long_runs, recipe_refinement, recipe_selection
from pkpaper.experiments.common import candidate_evaluations, final_actor_evaluation
from pkpaper.paths import runs_folder
from pkpaper.runner import Job, load_agent
from pkpaper.stats import iqm_interval
from pkpaper.tasks import TASKS

RADII = {"fit-region": 1.0, "fit-region-quarter": 0.25}
"""Each candidate's trust-region radius, in calibrated σ (``action_radius``): the first round's, then the ladder."""

CANDIDATES = {name: {**recipe_refinement.CANDIDATES["slowpsi-warmup-fit"], "action_radius": radius, "region_of": "prior",
                     "region_anchor": "fit"} for name, radius in RADII.items()}
"""Each candidate's whole recipe: ``slowpsi-warmup-fit`` with the trust region on the prior's change from the fitted
prior, of its radius."""

STEPS = {DOUBLE_PENDULUM: recipe_long_runs.STEPS, CARTPOLE: recipe_selection.STEPS[CARTPOLE]}
"""The double pendulum's artifact budget (as the long runs); CartPole's selection budget."""

PREFIX = "anchored-"
"""Job variants are ``anchored-<candidate>``."""


def jobs(quick: bool) -> list[Job]:
    if quick:
        return []
    return [replace(job, steps=STEPS[job.env_id], config=recipe, variant=PREFIX + name) for name, recipe in CANDIDATES.items()
            for job in recipe_selection.jobs(quick=False) if job.variant == recipe_selection.PREFIX + "stored"]


def summarise(out: Path, quick: bool) -> None:
    if quick:
        return
    candidate_evaluations(jobs(quick), out, PREFIX).to_csv(Path(out) / "recipe_fit_region.csv", index=False, float_format="%.6g")
    final_actors(out).to_csv(Path(out) / "recipe_fit_region_psi.csv", index=False, float_format="%.6g")


FINAL_EPISODES = 20
"""Evaluation episodes of each final actor in ``recipe_fit_region_psi.csv``."""


def balanced_share(agent, job: Job) -> float:
    """The share of :data:`FINAL_EPISODES` episodes from `job`'s evaluation starts that `agent`'s deterministic policy
    balances for the whole horizon (:func:`~pkpaper.experiments.common.final_actor_evaluation`)."""
    return final_actor_evaluation(agent, job, FINAL_EPISODES)["completed"]


def final_actors(out: Path) -> pd.DataFrame:
    """Per double-pendulum run under `out`, from its saved final actor: candidate, algo, seed, each component of ψ and of the
    fitted ψ̂ (``psi_<name>``, ``fitted_<name>``), the trust region's multiplier, and the share of balanced episodes
    as it is, with ψ set to ψ̂, and as the prior of step 0 (:func:`balanced_share`)."""
    names = TASKS[DOUBLE_PENDULUM].controller().model.unknown_names
    rows = []
    for job in jobs(quick=False):
        if job.env_id != DOUBLE_PENDULUM:
            continue
        weights = job.stem(runs_folder(out)).with_suffix(".pt")
        if not weights.exists():
            raise FileNotFoundError(f"no saved actor {weights}: the summary reads ψ̂ from it (rerun the job)")
        agent = load_agent(job, runs_folder(out))
        actor = agent.actor
        psi, fitted = (tensor.exp().tolist() for tensor in (actor.prior.model.log_psi.detach(), actor.recipe_log_psi_fit))
        balanced = balanced_share(agent, job)
        with torch.no_grad():
            actor.prior.model.log_psi.copy_(actor.recipe_log_psi_fit)
        rows.append({"candidate": job.variant.removeprefix(PREFIX), "algo": job.algo, "seed": job.seed, **{f"psi_{name}": value for name, value in zip(names, psi)},
                     **{f"fitted_{name}": value for name, value in zip(names, fitted)},
                     "multiplier": float(actor.recipe_multiplier), "balanced": balanced,
                     "balanced_at_fitted": balanced_share(agent, job)})
        actor.drop_residual(reset_psi=True)
        rows[-1]["balanced_initial"] = balanced_share(agent, job)
    return pd.DataFrame(rows)


def improves(runs: pd.DataFrame, by: int = recipe_selection.IMPROVEMENT_STEP) -> bool:
    """The claims table's improvement test on one agent's double-pendulum evaluations (one run per seed): the IQM over
    seeds of the return and of the balance rate at step `by` both above the upper end of the prior's (step 0) 95 %
    interval."""
    prior, at = runs[runs["step"] == 0], runs[runs["step"] == by]
    return bool(iqm_interval(at["return"])[0] > iqm_interval(prior["return"])[2]
                and iqm_interval(at["completed"])[0] > iqm_interval(prior["completed"])[2])


def _sigmas(radius: float) -> str:
    return "one σ" if radius == 1 else f"{radius:g} σ"


def reading(table: pd.DataFrame) -> dict[tuple[str, str], str]:
    """Per candidate and agent stored in the rows of ``recipe_fit_region.csv``, the module docstring's reading."""
    verdicts = {}
    for (candidate, algo), runs in table.groupby(["candidate", "algo"], sort=False):
        cartpole, pendulum = runs[runs["env"] == CARTPOLE], runs[runs["env"] == DOUBLE_PENDULUM]
        reached = cartpole.groupby("seed")["return"].max() >= recipe_selection.THRESHOLD
        verdicts[(candidate, algo)] = (
            "the region holds back the fit's correction of a wrong ψ₀" if not (reached.all() and len(reached))
            else f"a radius of {_sigmas(RADII[candidate])} does not stop ψ's drift"
            if not recipe_long_runs.kept(pendulum, candidate, algo)
            else "the region keeps the prior and lets ψ improve on it" if improves(pendulum)
            else "the region keeps the prior but, like the fit throughout, does not improve on it by "
                 f"step {recipe_selection.IMPROVEMENT_STEP}")
    return verdicts
