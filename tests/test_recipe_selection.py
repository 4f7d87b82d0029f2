"""The recipe selection rule (pkpaper.experiments.recipe_selection) and its second round's
(pkpaper.experiments.recipe_refinement) on hand-made evaluation tables."""

import dataclasses

import pandas as pd
import pytest
from scipy.stats import trim_mean

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import recipe_refinement as refinement
from pkpaper.experiments import recipe_selection as selection
from pkpaper.paths import DATA, DOCS
from pkpaper.recipe import Recipe


def runs(candidate, cartpole_best, pendulum_curve):
    """Rows of recipe_selection.csv: every seed of both agents with CartPole's best return
    `cartpole_best[seed]` and the double pendulum's balance rates `pendulum_curve` (step → rate)."""
    rows = []
    for algo in selection.ALGORITHMS:
        for k, seed in enumerate(selection.SEEDS):
            rows += [{"candidate": candidate, "env": CARTPOLE, "algo": algo, "seed": seed, "step": step,
                      "return": value, "completed": 1.0} for step, value in ((0, 30.0), (250, cartpole_best[k]))]
            rows += [{"candidate": candidate, "env": DOUBLE_PENDULUM, "algo": algo, "seed": seed, "step": step,
                      "return": -1000.0, "completed": rate} for step, rate in pendulum_curve.items()]
    return rows


SOLVED, ONE_SHORT = [500.0] * 5, [500.0] * 4 + [400.0]


def test_the_rule_picks_the_admissible_candidate_with_the_largest_gain():
    table = pd.DataFrame(
        runs("trust", SOLVED, {0: 0.6, 500: 0.6, 5000: 0.8, 8000: 0.8})        # admissible, gain 0.2
        + runs("qfilter", SOLVED, {0: 0.6, 500: 0.4, 5000: 1.0, 8000: 1.0})    # falls 0.2 below the prior
        + runs("qfilter-warmup", ONE_SHORT, {0: 0.6, 500: 0.6, 5000: 1.0, 8000: 1.0})  # one seed misses 475
        + runs("stored", SOLVED, {0: 0.6, 500: 0.55, 5000: 0.6, 8000: 0.7}))   # admissible, gain 0.05
    assessed = selection.assess(table)
    assert list(assessed.index) == ["trust", "qfilter", "qfilter-warmup", "stored"]
    assert assessed.loc["trust", "score"] == pytest.approx(0.2)
    assert assessed.loc["stored", "score"] == pytest.approx(0.05)
    assert assessed.loc["qfilter", "failed"] == 2 and not assessed.loc["qfilter", "pk-sac kept"]
    assert assessed.loc["qfilter-warmup", "pk-td3 CartPole 475"] == "4/5"
    assert assessed.loc["qfilter-warmup", "failed"] == 2
    assert selection.choose(table) == "trust"


def test_without_an_admissible_candidate_the_fewest_failures_win_then_the_score():
    table = pd.DataFrame(runs("trust", ONE_SHORT, {0: 0.6, 500: 0.6, 5000: 0.7})
                         + runs("qfilter", ONE_SHORT, {0: 0.6, 500: 0.6, 5000: 0.9})
                         + runs("stored", ONE_SHORT, {0: 0.6, 500: 0.0, 5000: 1.0}))
    assert selection.choose(table) == "qfilter"


def test_a_pruned_candidate_counts_what_it_did_not_run_as_failed():
    table = pd.DataFrame(runs("trust", SOLVED, {0: 0.6, 500: 0.6, 5000: 0.3}))  # falls: 2 failed
    pruned = pd.DataFrame(runs("region", SOLVED, {0: 0.6, 500: 0.0, 5000: 0.0}))
    pruned = pruned[(pruned["env"] == DOUBLE_PENDULUM) & (pruned["algo"] == "pk-sac")]
    assessed = selection.assess(pd.concat([table, pruned]))
    assert assessed.loc["region", "failed"] == 4 and assessed.loc["region", "pk-td3 CartPole 475"] == "not run"
    assert selection.choose(pd.concat([table, pruned])) == "trust"


def pendulum_rows(candidate, pk_returns, base_returns):
    """Rows of pendulum_validation.csv: the base algorithms' runs and both PK agents' runs with `candidate`'s
    recipe, the final evaluation returns given per seed."""
    rows = [{"algo": base, "variant": "", "candidate": "", "seed": seed, "eval_0": -1500.0, "eval_20000": value}
            for base in ("sac", "td3") for seed, value in enumerate(base_returns)]
    return rows + [{"algo": algo, "variant": candidate, "candidate": candidate, "seed": seed, "eval_0": -1500.0,
                    "eval_20000": value} for algo in selection.ALGORITHMS for seed, value in enumerate(pk_returns)]


def test_rule_5_breaks_a_tie_by_the_weak_prior_gap_on_pendulum():
    """Two candidates tied under rules 1–3: the one whose PK agents end nearer their base algorithms on
    Pendulum-v1 wins (gaps checked against scipy's interquartile mean), whatever the candidates' order."""
    curve = {0: 0.6, 500: 0.6, 5000: 0.8}
    table = pd.DataFrame(runs("fit-fastpsi", SOLVED, curve) + runs("fit-fastpsi-linear-bounded", SOLVED, curve))
    assert selection.choose(table) == "fit-fastpsi"  # rules 1–3 alone: the earlier one
    base, caged, level = [-120.0, -110.0, -130.0, -125.0], [-900.0, -850.0, -140.0, -880.0], [-130.0] * 4
    pendulum = pd.DataFrame(pendulum_rows("fit-fastpsi", caged, base)[8:]
                            + pendulum_rows("fit-fastpsi-linear-bounded", level, base))
    gaps = selection.weak_prior_gaps(pendulum)
    assert gaps["fit-fastpsi"] == pytest.approx(trim_mean(caged, 0.25) - trim_mean(base, 0.25))
    assert gaps["fit-fastpsi-linear-bounded"] == pytest.approx(-130.0 - trim_mean(base, 0.25))
    assert selection.choose(table, pendulum) == "fit-fastpsi-linear-bounded"
    untied = pd.DataFrame(runs("fit-fastpsi", SOLVED, {0: 0.6, 500: 0.6, 5000: 0.9})
                          + runs("fit-fastpsi-linear-bounded", SOLVED, curve))
    assert selection.choose(untied, pendulum) == "fit-fastpsi"  # rule 5 only breaks ties


def test_a_run_is_matched_to_the_candidate_of_its_recorded_recipe():
    """Fields a record lacks (trained before they existed) count as switched off."""
    recorded = dataclasses.asdict(Recipe())
    assert selection.candidate_of(recorded) == "fit-fastpsi-linear-bounded"
    before = {k: v for k, v in recorded.items() if k not in ("linear_region", "prior_within_exploration")}
    assert selection.candidate_of(before) == "fit-fastpsi"
    assert selection.candidate_of({**recorded, "residual_penalty": 0.0}) == ""
    assert selection.candidate_of(None) == ""


def test_the_refinement_replaces_the_selected_recipe_only_with_an_admissible_candidate_that_scores_higher():
    keeps = {0: 0.6, 500: 0.6, 5000: 0.8, 8000: 0.8}                                   # gain 0.2
    improves = {0: 0.6, 500: 0.6, 5000: 1.0, 8000: 1.0}                                # gain 0.4
    falls = {0: 0.6, 1500: 0.4, 5000: 1.0, 8000: 1.0}                                  # 0.2 below the prior
    assert refinement.choose(pd.DataFrame(runs("selected", SOLVED, keeps) + runs("warmup-weaker", SOLVED, improves)
                                          + runs("warmup-weaker-slowpsi", SOLVED, keeps))) == "warmup-weaker"
    assert refinement.choose(pd.DataFrame(runs("selected", SOLVED, keeps) + runs("warmup-weaker", SOLVED, falls)
                                          + runs("warmup-weaker-slowpsi", ONE_SHORT, improves))) == "selected"
    assert refinement.choose(pd.DataFrame(runs("selected", SOLVED, improves)
                                          + runs("warmup-weaker", SOLVED, improves))) == "selected"  # a tie
    assert refinement.choose(pd.DataFrame(runs("selected", ONE_SHORT, keeps)
                                          + runs("warmup-weaker", SOLVED, falls))) == "selected"  # none admissible


def test_the_refinement_changes_the_selected_recipe_in_the_fields_it_names_only():
    assert refinement.CANDIDATES["selected"] == selection.CANDIDATES["fit-fastpsi-linear-bounded"]
    for name, config in refinement.CANDIDATES.items():
        changed = {field for field, value in config.items() if value != refinement.SELECTED.get(field)}
        weaker = {"residual_penalty", "critic_warmup"}
        assert changed == {"selected": set(), "warmup-weaker": weaker, "warmup-weaker-slowpsi": weaker | {"psi_lr_scale"},
                           "horizon": {"cut_at_horizon"}, "horizon-warmup-weaker": weaker | {"cut_at_horizon"},
                           "explore-2x": {"exploration_scale"}, "explore-4x": {"exploration_scale"},
                           "explore-2x-unit": {"exploration_scale", "residual_penalty"},
                           "explore-4x-unit": {"exploration_scale", "residual_penalty"},
                           "slowpsi-warmup": {"psi_fit", "psi_lr_scale", "critic_warmup"},
                           "slowpsi-warmup-fit": {"psi_lr_scale", "critic_warmup"},
                           "fit-in-warmup": {"psi_lr_scale", "critic_warmup", "psi_fit_steps"}}[name]
    jobs = refinement.jobs(quick=False)
    assert len(jobs) == len(refinement.CANDIDATES) * len(selection.SEEDS) * len(selection.ALGORITHMS) * len(selection.STEPS)
    assert {(job.env_id, job.steps, job.eval_every, job.eval_episodes) for job in jobs} == {
        (env, steps, selection.EVAL_EVERY[env], selection.EVAL_EPISODES) for env, steps in selection.STEPS.items()}


def chosen_recipe() -> dict:
    """The recipe the stored runs choose: the refinement's adopted candidate once all its runs are summarised (its
    rule's choice, or the candidate the defaults stay while results.md says why they differ), else the selection's."""
    table, pendulum = (pd.read_csv(DATA / name) for name in ("recipe_selection.csv", "pendulum_validation.csv"))
    refined = DATA / "recipe_refinement.csv"
    if refined.exists():
        rows = pd.read_csv(refined)
        if len(rows.groupby(["candidate", "env", "algo", "seed"])) == len(refinement.jobs(quick=False)):
            chosen = refinement.choose(rows)
            if chosen != refinement.ADOPTED:
                assert (f"The refinement's rule chose `{chosen}`, which is not the recipe's defaults (they stay "
                        f"`{refinement.ADOPTED}`'s): trained on the paper's artifacts, it lost the double pendulum's "
                        "prior") in (DOCS / "results.md").read_text()
            return refinement.CANDIDATES[refinement.ADOPTED]
    return selection.CANDIDATES[selection.choose(table, pendulum)]


def test_the_recipes_defaults_are_the_candidate_the_rules_choose_on_the_stored_runs():
    chosen, defaults = chosen_recipe(), dataclasses.asdict(Recipe())
    assert {field: defaults[field] for field in chosen} == chosen


def test_the_replication_reads_the_choices_score_and_keep_on_the_double_pendulum_alone():
    """Double-pendulum rows only (the replication runs no CartPole): the choice replicates where it keeps the prior for
    both agents and scores above ``selected``; not where it falls 0.2 below the prior, nor where the scores tie."""
    from pkpaper import claims
    from pkpaper.experiments import recipe_replication as replication

    def rows(candidate, curve):
        table = pd.DataFrame(runs(candidate, SOLVED, curve))
        return table[table["env"] == DOUBLE_PENDULUM]
    keeps, improves, falls = {0: 0.6, 500: 0.6, 5000: 0.6}, {0: 0.6, 500: 0.6, 5000: 0.8}, {0: 0.6, 500: 0.4, 5000: 1.0}
    assert replication.replicates(pd.concat([rows("selected", keeps), rows("fit-in-warmup", improves)]))
    assert not replication.replicates(pd.concat([rows("selected", keeps), rows("fit-in-warmup", falls)]))
    assert not replication.replicates(pd.concat([rows("selected", improves), rows("fit-in-warmup", improves)]))
    text = claims.refinement_replication_markdown(pd.concat([rows("selected", keeps), rows("fit-in-warmup", improves)]))
    assert "| fit-in-warmup | 60 % → 60 % (+0.20) | 60 % → 60 % (+0.20) | yes | +0.20 |" in text
    assert text.endswith("“fit-in-warmup” keeps the prior for both agents and scores above “selected”: the "
                         "refinement's choice replicates.")
    jobs = replication.jobs(quick=False)
    assert {job.seed for job in jobs} == set(replication.SEEDS) and not set(replication.SEEDS) & set(selection.SEEDS)
    assert {job.env_id for job in jobs} == {DOUBLE_PENDULUM}
    assert all(job.config == refinement.CANDIDATES[job.variant.removeprefix(replication.PREFIX)] for job in jobs)


def test_the_paired_gains_count_each_agent_and_seed_of_the_two_candidates():
    from pkpaper import claims

    def run(candidate, algo, seed, balance):
        return [{"candidate": candidate, "env": DOUBLE_PENDULUM, "algo": algo, "seed": seed, "step": step,
                 "return": 0.0, "completed": value} for step, value in balance.items()]
    keeps, improves = {0: 0.6, 5000: 0.6, 8000: 0.6}, {0: 0.6, 5000: 0.8, 8000: 1.0}
    rows = pd.DataFrame(run("selected", "pk-sac", 0, keeps) + run("fit-in-warmup", "pk-sac", 0, improves)
                        + run("selected", "pk-td3", 0, improves) + run("fit-in-warmup", "pk-td3", 0, keeps)
                        + run("selected", "pk-sac", 1, keeps) + run("fit-in-warmup", "pk-sac", 1, keeps)
                        + run("selected", "pk-sac", 2, keeps)  # no pair
                        + [{**row, "env": CARTPOLE} for row in run("fit-in-warmup", "pk-td3", 1, improves)])
    assert claims.paired_gains_text(rows, "selected", "fit-in-warmup").endswith(
        "“fit-in-warmup” is above “selected” in 1, below in 1 and level in 1 of 3 pairs.")


def test_the_adoption_trial_repeats_the_artifacts_pk_jobs_with_the_choices_whole_recipe():
    from pkpaper.experiments import adoption_trial

    artifacts, trial = adoption_trial.artifact_jobs(quick=False), adoption_trial.jobs(quick=False)
    assert len(trial) == len(artifacts) == 30 and {job.variant for job in trial} == {"trial-fit-in-warmup"}
    for artifact, job in zip(artifacts, trial):
        assert (job.env_id, job.algo, job.seed, job.steps, job.eval_every, job.eval_episodes) == (
            artifact.env_id, artifact.algo, artifact.seed, artifact.steps, artifact.eval_every, artifact.eval_episodes)
        recipe = dataclasses.asdict(job.recipe())
        assert {field: recipe[field] for field in refinement.CANDIDATES["fit-in-warmup"]} == refinement.CANDIDATES["fit-in-warmup"]


def test_the_adoption_trial_tables_read_a_kept_and_a_lost_prior_by_hand():
    from pkpaper import claims

    def evals(algo, seed, balance, rms, env=DOUBLE_PENDULUM):
        return [{"env": env, "algo": algo, "seed": seed, "step": step, "kind": "eval", "return": -100.0 * (1 - b),
                 "completed": b, "prior_rms": r, "residual_rms": 0.001} for step, b, r in zip((0, 500, 1000), balance, rms)]
    kept, lost = (0.6, 0.6, 0.6), (0.6, 1.0, 0.0)
    stored = pd.DataFrame([row for algo in ("pk-sac", "pk-td3") for seed in range(3)
                           for row in evals(algo, seed, kept, (0.3, 0.3, 0.3))])
    trial = pd.DataFrame([row for algo in ("pk-sac", "pk-td3") for seed in range(3)
                          for row in evals(algo, seed, kept if algo == "pk-sac" else lost, (0.3, 0.2, 0.1))]).drop(columns="kind")
    cartpole = pd.DataFrame([{**row, "env": CARTPOLE, "return": 100.0 + 400.0 * (row["step"] > 0)} for row in evals("pk-sac", 0, kept, kept)])
    tables = claims.adoption_trial_tables(pd.concat([trial, cartpole.drop(columns="kind")]), cartpole, stored)
    table = tables["pendulum"]
    assert table.loc["PK-TD3, fit-in-warmup (the trial)"].to_dict() == {
        "prior": "60 %", "lowest (step)": "0 % (1 000)", "highest (step)": "100 % (500)", "final": "0 %", "kept": "no",
        "prior's action rms, first → last": "0.300 → 0.100", "δu's rms, largest": "0.001"}
    assert table.loc["PK-SAC, fit-in-warmup (the trial)", "kept"] == "yes"
    assert table.loc["PK-SAC, the recipe (selected)", "prior's action rms, first → last"] == "0.300 → 0.300"
    assert tables["cartpole"].loc["PK-SAC, fit-in-warmup (the trial)", "reached 475"] == "1/1 (median 500 steps)"
    assert claims.trial_verdict({"trial_pendulum": table}).endswith(
        "below the prior's (PK-TD3 to 0 % at step 1 000; the trial below).")


def test_the_long_runs_read_which_part_makes_the_trials_loss_by_hand():
    from pkpaper.experiments import recipe_long_runs as long_runs

    jobs = long_runs.jobs(quick=False)
    assert {(job.env_id, job.steps, job.eval_every, job.eval_episodes) for job in jobs} == {
        (DOUBLE_PENDULUM, 20_000, selection.EVAL_EVERY[DOUBLE_PENDULUM], selection.EVAL_EPISODES)}
    assert len(jobs) == 2 * len(selection.ALGORITHMS) * len(selection.SEEDS)
    kept, lost = {0: 0.6, 500: 0.6, 20000: 0.6}, {0: 0.6, 500: 0.8, 20000: 0.4}

    def rows(candidate, algo, balance):
        return [{"candidate": candidate, "env": DOUBLE_PENDULUM, "algo": algo, "seed": seed, "step": step,
                 "return": 0.0, "completed": value} for seed in selection.SEEDS for step, value in balance.items()]
    table = pd.DataFrame(rows("fit-in-warmup", "pk-sac", lost) + rows("slowpsi-warmup-fit", "pk-sac", kept)
                         + rows("fit-in-warmup", "pk-td3", lost) + rows("slowpsi-warmup-fit", "pk-td3", lost))
    assert long_runs.reading(table) == {"pk-sac": "the fit's stop lets ψ drift",
                                        "pk-td3": "the warm-up or ψ's slowed step takes part"}
    table = pd.DataFrame(rows("fit-in-warmup", "pk-sac", kept) + rows("slowpsi-warmup-fit", "pk-sac", lost)
                         + rows("fit-in-warmup", "pk-td3", kept) + rows("slowpsi-warmup-fit", "pk-td3", kept))
    assert set(long_runs.reading(table).values()) == {"the trial's loss does not replicate on these seeds"}


def test_the_fit_anchored_region_is_read_from_cartpole_and_the_double_pendulum_by_hand():
    from pkpaper.experiments import recipe_fit_region as fit_region

    jobs = fit_region.jobs(quick=False)
    assert {(job.env_id, job.steps, job.eval_every) for job in jobs} == {
        (DOUBLE_PENDULUM, 20_000, selection.EVAL_EVERY[DOUBLE_PENDULUM]),
        (CARTPOLE, selection.STEPS[CARTPOLE], selection.EVAL_EVERY[CARTPOLE])}
    assert len(jobs) == len(fit_region.RADII) * 2 * len(selection.ALGORITHMS) * len(selection.SEEDS)
    assert all(job.recipe().region_anchor == "fit" and job.recipe().psi_fit for job in jobs)
    assert {job.recipe().action_radius for job in jobs} == {1.0, 0.25}
    flat, better = {0: (0.6, -6000.0), 5000: (0.6, -6000.0), 20000: (0.6, -6000.0)}, \
        {0: (0.6, -6000.0), 5000: (0.8, -3000.0), 20000: (0.8, -3000.0)}
    lost = {0: (0.6, -6000.0), 5000: (0.8, -3000.0), 20000: (0.4, -9000.0)}

    def rows(algo, balance, solved=True, candidate="fit-region"):
        pendulum = [{"candidate": candidate, "env": DOUBLE_PENDULUM, "algo": algo, "seed": seed, "step": step,
                     "return": value[1], "completed": value[0]} for seed in selection.SEEDS for step, value in balance.items()]
        cartpole = [{"candidate": candidate, "env": CARTPOLE, "algo": algo, "seed": seed, "step": 5000,
                     "return": 500.0 if solved or seed != selection.SEEDS[-1] else 300.0, "completed": 1.0}
                    for seed in selection.SEEDS]
        return pendulum + cartpole
    assert fit_region.reading(pd.DataFrame(rows("pk-sac", better) + rows("pk-td3", flat))) == {
        ("fit-region", "pk-sac"): "the region keeps the prior and lets ψ improve on it",
        ("fit-region", "pk-td3"): "the region keeps the prior but, like the fit throughout, does not improve on it by "
                                  "step 5000"}
    assert fit_region.reading(pd.DataFrame(rows("pk-sac", lost) + rows("pk-td3", better, solved=False)
                                           + rows("pk-sac", lost, candidate="fit-region-quarter"))) == {
        ("fit-region", "pk-sac"): "a radius of one σ does not stop ψ's drift",
        ("fit-region", "pk-td3"): "the region holds back the fit's correction of a wrong ψ₀",
        ("fit-region-quarter", "pk-sac"): "a radius of 0.25 σ does not stop ψ's drift"}


def test_the_final_actors_are_read_against_their_step_0_prior_by_hand():
    from pkpaper.experiments import idp_final_actors

    def rows(policy, final, initial):
        return [{"policy": policy, "seed": seed, "part": part, "completed": value}
                for seed in range(5) for part, value in (("final", final[seed]), ("initial", initial[seed]),
                                                          ("learned-psi", initial[seed]))]
    prior = [0.5, 0.5, 0.6, 0.6, 0.5]
    table = pd.DataFrame(rows("pk-sac", [0.9, 0.8, 0.9, 0.8, 0.9], prior) + rows("pk-td3", [0.5, 0.5, 0.5, 0.5, 0.5], prior)
                         + rows("pk-sac-paper", [0.0] * 5, prior))
    assert idp_final_actors.reading(table) == {"pk-sac": "improves on its prior", "pk-td3": "keeps its prior",
                                               "pk-sac-paper": "loses its prior"}
    assert idp_final_actors.jobs(quick=False) == []  # it trains nothing


def test_the_actors_at_5000_steps_are_read_by_the_claims_tests_against_their_step_0_prior_by_hand():
    """The prior balances 0.5–0.6 of its starts (return -5000 to -4000). `pk-sac`: above in balance and return;
    `pk-td3`: above in balance only (the return test fails), so it keeps its prior; `pk-sac-paper`: falls."""
    from pkpaper.experiments import idp_curves, idp_early_actors

    def rows(policy, final, initial):
        return [{"policy": policy, "seed": seed, "part": part, "completed": value, "return": -10000 * (1 - value)}
                for seed in range(5) for part, value in (("final", final[seed]), ("initial", initial[seed]),
                                                          ("learned-psi", initial[seed]))]
    prior = [0.5, 0.5, 0.6, 0.6, 0.5]
    td3 = rows("pk-td3", [0.9] * 5, prior)
    for row in td3:
        row["return"] = -5000.0 if row["part"] == "final" else row["return"]
    table = pd.DataFrame(rows("pk-sac", [0.9, 0.8, 0.9, 0.8, 0.9], prior) + td3 + rows("pk-sac-paper", [0.0] * 5, prior))
    assert idp_early_actors.reading(table) == {"pk-sac": "improves on its prior", "pk-td3": "keeps its prior",
                                               "pk-sac-paper": "loses its prior"}
    jobs = idp_early_actors.jobs(quick=False)
    curve = [job for job in idp_curves.jobs(quick=False) if job.is_pk]
    assert len(jobs) == len(curve) and idp_early_actors.jobs(quick=True) == []
    assert {job.name for job in jobs} == {"pk-sac-early", "pk-td3-early", "pk-sac-paper-early", "pk-td3-paper-early"}
    assert {job.name for job in jobs} == {idp_early_actors.run_name(job.algo, source.variant)
                                          for job, source in zip(jobs, curve)}
    assert all(job.steps == idp_early_actors.STEPS and (job.config, job.seed, job.eval_every, job.eval_episodes)
               == (source.config, source.seed, source.eval_every, source.eval_episodes) for job, source in zip(jobs, curve))
