"""A second round of the recipe's selection, on the current code: can a change to the selected recipe let the double
pendulum's PK agents improve on their prior, not only keep it?

The selection (:mod:`~pkpaper.experiments.recipe_selection`) chose ``fit-fastpsi-linear-bounded``, whose
double-pendulum runs keep the prior without rising above it (results.md, "The paper's claims"). Along the ablation's
penalty strengths (:data:`~pkpaper.experiments.pk_ablation.PENALTY_WEAKENINGS`), the one agent that rises above its
prior's interval does so at a tenth of the δu penalty, and falls below the prior − 0.1 on the way, right after its
first updates (results.md, "Ablation of the recipe", and those runs' logs).
The question, stated before these runs: with the δu penalty at a tenth and 1 000 critic-only updates before the actor's
first step (``critic_warmup``, so that the actor follows a critic fitted to the prior's data, not one of 500 updates),
do both agents keep the prior and improve on it?

Candidates (:data:`CANDIDATES`), each trained as the selection's on the same development tasks, seeds, budgets and
evaluation (:data:`~pkpaper.experiments.recipe_selection.SEEDS` 100–104, CartPole 5 000 steps, the double pendulum
8 000), on this code:

* ``selected``: the selection's choice unchanged, rerun here as the reference: the selection's own runs predate the
  evaluation starts of :mod:`pkpaper.seeding`, so their step-0 evaluations are of other starts;
* ``warmup-weaker``: the δu penalty at a tenth (``residual_penalty`` 0.1) with 1 000 critic-only updates;
* ``warmup-weaker-slowpsi``: the same with the RL gradient's step on ψ at a tenth of the actor's learning rate
  (``psi_lr_scale`` 0.1), the ψ fit unchanged, since ψ's drift under Adam, which moves log ψ by about its learning
  rate per update whatever the gradient's size, is what felled the prior in the selection's ``trust`` runs.

A second set of candidates, added after the first three's runs had kept ``selected``. The exact-parameter LQR's falls
from the double pendulum's training starts come early in an episode, against the rail (``lqr_baselines.csv``), so what
decides a fall is an episode's first steps; yet an agent that balances starts a new episode only once per episode
limit, and the PK agents of Fig. 3b finish few training episodes (results.md, "What each agent had to learn from").
The question, stated before their runs: with training
episodes cut at the discount's horizon (``cut_at_horizon``: 100 steps at γ = 0.99; the critics bootstrap through the
cut), so that the replay data hold many more starts, do both agents improve on the prior and keep it?

* ``horizon``: ``selected`` with its training episodes cut at the horizon;
* ``horizon-warmup-weaker``: ``warmup-weaker`` with its training episodes cut at the horizon.

A third set, added after the second set's runs had kept ``selected``. Rolled out from the double pendulum's training
starts, the one PK agent of Fig. 3b that balances most of the starts its prior falls from (PK-TD3 as printed) departs
from the prior's actions there by about one calibrated σ, the edge of the band the replay data span, and the recipe's
agents by less (``tools/idp_departure.py``); with the recipe the agents see few falls in training (results.md, "What
each agent had to learn from"). Both point at the data, not at the restoring forces, whose unit is that same σ.
The question, stated before their runs: with the agents exploring at a multiple of the calibrated σ
(``exploration_scale``), δu's unit and the prior's bound left at the calibrated σ, so that the replay data span the
departure that pays and hold more falls while the forces keep their scale, do both agents improve on the prior and
keep it?

* ``explore-2x``: ``selected`` exploring at twice the calibrated σ;
* ``explore-4x``: ``selected`` exploring at four times the calibrated σ.

A fourth set, added after the third set's PK-SAC runs on the double pendulum, whose evaluations stayed at their
prior's while their training data held many more falls than ``selected``'s (their logs' training episodes): with
the forces' unit left at the calibrated σ, those runs cannot tell whether the forces hold the policy whatever the
data, or whether wider data do not help. The question, stated before their runs: with δu measured in units of the
σ the agent explores with (``residual_penalty`` divided by ``exploration_scale`` squared, the δu penalty's strength
relative to the replay data's width the same as ``selected``'s), do both agents improve on the prior and keep it?

* ``explore-2x-unit``: ``explore-2x`` with δu in units of twice the calibrated σ;
* ``explore-4x-unit``: ``explore-4x`` with δu in units of four times the calibrated σ.

A fifth set, added after the fourth set's runs had kept ``selected``. The issue that asked for this study (#24)
reports a three-seed pre-study, on the package's code of that day, in which one variant, the δu penalty in σ units with
2 000 critic-only updates and ψ's RL step at a tenth of the actor's learning rate, and no fit of ψ, never fell below
its prior (6 of 6 runs) and rose above it in 4 of 6 within 8 000 steps. That variant was never a candidate here: the
selection's slow-ψ candidates added the trust scaling, a Q-filter, a trust region or the ψ fit to it, and
``warmup-weaker-slowpsi`` kept the fit and weakened the δu penalty. The fit's damped Gauss–Newton step moves ψ every
40 updates toward the ψ that best predicts the transitions, near the true one, whose LQR falls from the starts the prior
falls from (``lqr_baselines.csv``); it may undo the RL gradient's steps on ψ, which the pre-study credits with its
improvement. The question, stated before their runs: with ψ's RL step at a tenth and 2 000 critic-only updates,
without the ψ fit and with it, do both agents improve on the prior and keep it?

* ``slowpsi-warmup``: ``selected`` without the ψ fit, ψ's RL step at a tenth (``psi_lr_scale`` 0.1) and 2 000
  critic-only updates: the pre-study's variant, with the recipe's two weak-prior parts;
* ``slowpsi-warmup-fit``: the same with the ψ fit kept.

A sixth set, added after the fifth set's runs had kept ``selected``. In them the fit and ψ's RL gradient moved ψ in
opposite directions: under ``selected`` and with the fit both poles' lengths ended above ψ₀, without it below, and
the cart's mass too (results.md, the table of how far training moved ψ); without the fit some of PK-SAC's seeds rose
above their prior by 8 000 steps and one fell below it, and CartPole, whose ψ₀ is wrong, reached 475 in no seed.
So the fit is what corrects a wrong ψ₀, and what may undo the RL gradient's steps on ψ. The question, stated before
its runs: with the fit only during the 2 000 critic-only updates, where it identifies ψ while the actor waits, and ψ
left to its slowed RL step after them, does CartPole still reach 475, and do both agents improve on the prior and keep
it?

* ``fit-in-warmup``: ``slowpsi-warmup-fit`` with the fit stopped once the warm-up's batches are fitted
  (``psi_fit_steps``: 2 000 updates × 100 transitions a batch ÷ the fit's 4 000 transitions a step = 50 steps).

The rule (:func:`choose`), stated before the first runs and unchanged for the second to sixth sets: rule 1 (admissibility) and
rule 2 (the score) of the selection, computed by :func:`~pkpaper.experiments.recipe_selection.assess` on these runs
alone; the admissible candidate with the highest score replaces the selected recipe, ties and a field with none
admissible keeping ``selected``.

Adoption, added after the sixth set's runs, in which the rule chose ``fit-in-warmup``: the rule's choice becomes the
recipe's defaults once every agent of the package can train it and the stored runs of the paper's artifacts and the
studies have been retrained on it. The choice replicated on fresh seeds (:mod:`recipe_replication`), and commit
``26d7bdc`` made it the defaults and began that rerun with the paper's artifacts. On their budgets, longer than the
rounds' 8 000 steps on the double pendulum, it lost the prior there (:mod:`adoption_trial`), so the rerun stopped
and the defaults stayed ``selected``'s. :data:`ADOPTED` names the candidate the defaults are; results.md says why the
rule's choice is not it, from the trial's runs.

Summary: ``recipe_refinement.csv``, with the columns of ``recipe_selection.csv``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from pkpaper.agents.off_policy import OffPolicyConfig
from pkpaper.experiments import recipe_selection
from pkpaper.recipe import FIT_TRANSITIONS
from pkpaper.runner import Job

SELECTED = recipe_selection.CANDIDATES["fit-fastpsi-linear-bounded"]
"""The selection's choice, every field it sets spelt out."""

WARMUP = 2000
"""The fifth and sixth sets' critic-only updates (``critic_warmup``), the issue's pre-study's."""

CANDIDATES = {
    "selected": SELECTED,
    "warmup-weaker": {**SELECTED, "residual_penalty": 0.1, "critic_warmup": 1000},
    "warmup-weaker-slowpsi": {**SELECTED, "residual_penalty": 0.1, "critic_warmup": 1000, "psi_lr_scale": 0.1},
    "horizon": {**SELECTED, "cut_at_horizon": True},
    "horizon-warmup-weaker": {**SELECTED, "residual_penalty": 0.1, "critic_warmup": 1000, "cut_at_horizon": True},
    "explore-2x": {**SELECTED, "exploration_scale": 2.0},
    "explore-4x": {**SELECTED, "exploration_scale": 4.0},
    "explore-2x-unit": {**SELECTED, "exploration_scale": 2.0, "residual_penalty": SELECTED["residual_penalty"] / 2.0**2},
    "explore-4x-unit": {**SELECTED, "exploration_scale": 4.0, "residual_penalty": SELECTED["residual_penalty"] / 4.0**2},
    "slowpsi-warmup": {**SELECTED, "psi_fit": False, "psi_lr_scale": 0.1, "critic_warmup": WARMUP},
    "slowpsi-warmup-fit": {**SELECTED, "psi_lr_scale": 0.1, "critic_warmup": WARMUP},
    "fit-in-warmup": {**SELECTED, "psi_lr_scale": 0.1, "critic_warmup": WARMUP,
                      "psi_fit_steps": WARMUP * OffPolicyConfig().batch_size // FIT_TRANSITIONS},
}
"""Candidate name → its whole recipe and, for ``cut_at_horizon``, the off-policy agents' setting
(:class:`~pkpaper.agents.off_policy.OffPolicyConfig`); ``selected`` first, so that it wins ties."""

ADOPTED = "selected"
"""The candidate whose recipe :class:`~pkpaper.recipe.Recipe`'s defaults are (module docstring, "Adoption")."""

PREFIX = "refine-"
"""Job variants are ``refine-<candidate>``."""


def jobs(quick: bool) -> list[Job]:
    if quick:
        return []
    return [replace(job, config=config, variant=PREFIX + name) for name, config in CANDIDATES.items()
            for job in recipe_selection.jobs(quick=False) if job.variant == recipe_selection.PREFIX + "stored"]


def summarise(out: Path, quick: bool) -> None:
    if quick:
        return
    recipe_selection.evaluations(jobs(quick), out, PREFIX).to_csv(Path(out) / "recipe_refinement.csv", index=False,
                                                                  float_format="%.6g")


def choose(table: pd.DataFrame) -> str:
    """The candidate the rule picks (module docstring) from the rows of ``recipe_refinement.csv``."""
    assessed = recipe_selection.assess(table, CANDIDATES)
    admissible = assessed[assessed["failed"] == 0]
    if admissible.empty:
        return "selected"
    score = admissible["score"].round(9)  # ties up to rounding go to the earlier candidate
    return str(score.idxmax())
