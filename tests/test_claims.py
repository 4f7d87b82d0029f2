"""The claims layer: the generated results and performance pages are what the stored data gives
(regenerated and compared with the committed files), and its tables compute what they say on
hand-made inputs."""

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import trim_mean

from pkpaper import claims, performance
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import cartpole_curves, stored_runs
from pkpaper.paths import DATA, DOCS, runs_folder
from pkpaper.runner import TRAINING_CODE_SINCE
from pkpaper.tasks import TASKS


def test_results_page_is_what_data_gives():
    assert (DOCS / "results.md").read_text() == claims.render_results(), \
        "docs/results.md is stale: run `python -m pkpaper docs` (make figures)"


def test_performance_page_is_what_the_benchmarks_give():
    assert (DOCS / "performance.md").read_text() == performance.render_performance(), \
        "docs/performance.md is stale: run `python -m pkpaper docs` (make figures)"


def test_inside_parts_leave_pk_s_extra_time_less_its_timed_parts_by_hand(tmp_path):
    """The recipe's parts timed inside training against PK's extra time per step: 11.5 − 10 = 1.5 ms, less the
    timed parts 0.3 + 0.1 + 0.2 + 0.4 + 0.1 = 1.1 (the DARE's parts lie inside K's and are not counted twice)."""
    env = "pkpaper/CartPoleContinuous-v0"
    pd.DataFrame({"env": [env], "base": ["sac"], "gain_forward": [0.3], "gain_backward": [0.1], "dare_solve": [0.05],
                  "dare_backward": [0.02], "prior_apply_inside": [0.2], "psi_fit": [0.4], "regularizer": [0.1]}
                 ).to_csv(tmp_path / "step_parts.csv", index=False)
    pd.DataFrame({"env": [env, env], "variant": ["sac", "pk-sac"], "step_ms": [10.0, 11.5]}
                 ).to_csv(tmp_path / "step_profile.csv", index=False)
    row = performance.inside_parts_table(tmp_path).loc[("CartPole", "SAC")]
    assert row["PK's extra time per step"] == pytest.approx(1.5)
    assert row["not in the timed parts"] == pytest.approx(0.4)
    assert row["of them: DARE solve"] == pytest.approx(0.05)


def test_segments_sum_to_pk_s_extra_time_by_hand(tmp_path):
    """PK − base per segment, 0.1 + 0.3 + 0.2 + 0.5 + 0.1 + 0.4 = 1.6 ms per step."""
    pd.DataFrame({"env": ["pkpaper/InvertedDoublePendulumQuadratic-v0"], "base": ["td3"], "segment_acting": [0.1],
                  "segment_critic_step": [0.3], "segment_actor_forward": [0.2], "segment_actor_backward": [0.5],
                  "segment_actor_adam": [0.1], "segment_rest_of_update": [0.4]}
                 ).to_csv(tmp_path / "step_parts.csv", index=False)
    row = performance.segments_table(tmp_path).loc[("double pendulum", "TD3")]
    assert row["actor's Adam step"] == pytest.approx(0.1)
    assert row["sum: PK's extra time per step"] == pytest.approx(1.6)


def test_the_step_allowance_is_a_tenth_of_the_base_step_and_the_variants_extras_by_hand(tmp_path):
    """Base 10 ms: 1 ms allowed; the variants 10.4, 11.2 and 11.9 ms are 0.4, 1.2 and 1.9 ms over it; K 0.3 + 0.1."""
    env = "pkpaper/CartPoleContinuous-v0"
    pd.DataFrame({"env": [env], "base": ["td3"], "gain_forward": [0.3], "gain_backward": [0.1]}
                 ).to_csv(tmp_path / "step_parts.csv", index=False)
    pd.DataFrame({"env": [env] * 4, "variant": ["td3", "pk-td3-fixed-gain", "pk-td3-paper", "pk-td3"],
                  "step_ms": [10.0, 10.4, 11.2, 11.9]}).to_csv(tmp_path / "step_profile.csv", index=False)
    table = performance.step_allowance_table(tmp_path)
    assert table.loc[("CartPole", "TD3")].to_dict() == pytest.approx({
        "base step": 10.0, "allowed extra (10 %)": 1.0, "prior's law, constant K": 0.4, "PK as printed": 1.2,
        "PK with the recipe": 1.9, "K(ψ) forward + backward in training": 0.4})
    assert performance.allowance_reading(table) == (
        "Within the allowance: the prior's law with a constant K on CartPole TD3; PK as printed on none; PK with the "
        "recipe on none. K(ψ)'s forward and backward alone, within its own target, take 40–40 % of the allowance. PK as "
        "printed less them leaves 0.80–0.80 ms per step, of which the prior's law with a constant K takes 0.40–0.40 ms; "
        "no timer splits the rest.")


def test_the_calibrations_longest_allowed_time_makes_its_share_the_targets(tmp_path):
    """c / (c + 5 000 · t) = 5 % at c = 5/95 · 5 000 · t: 1.3158 s for t = 5 ms; a 1.4 s calibration is over it, and its
    policy's 0.35 s of a 1.75 s timed calibration are 20 %."""
    longest = performance.calibration_allowance_s(5.0)
    assert longest == pytest.approx(5 / 95 * 25.0)
    assert longest / (longest + 5000 * 5e-3) == pytest.approx(0.05)
    pd.DataFrame({"env": ["pkpaper/InvertedDoublePendulumQuadratic-v0"], "algo": ["pk-td3"], "calibration_s": [1.4],
                  "step_ms": [5.0], "policy_s": [0.35], "split_calibration_s": [1.75]}).to_csv(tmp_path / "calibration.csv")
    assert performance.calibration_reading(tmp_path) == (
        "Longer than the target allows: double pendulum PK-TD3. In the timed calibrations the policy's calls took 20–20 % "
        "of the time, the environment's steps and the calibration's loop the rest.")


def logs(name, label, returns_by_seed, steps=(0, 500, 1000)):
    rows = [{"algo": name, "label": label, "seed": seed, "kind": "eval", "step": step, "return": value}
            for seed, returns in enumerate(returns_by_seed) for step, value in zip(steps, returns)]
    return pd.DataFrame(rows)


def test_cartpole_outcomes_by_hand():
    frame = pd.concat([logs("pk-sac", "PK-SAC", [[100, 480, 500], [100, 50, 490], [120, 300, 200]]),
                       logs("sac", "SAC", [[20, 30, 40], [20, 30, 40]])])
    outcomes = claims.cartpole_outcomes(frame)
    pk = outcomes.loc["pk-sac"]
    assert pk["reached"] == 2 and pk["seeds"] == 3 and pk["median_steps"] == 750.0  # 500 and 1000
    # with three seeds a 25 % trim cuts none: the IQM curve is the mean, 320/3 at step 0, its lowest
    # later point 830/3 at step 500
    assert pk["min_over_prior"] == pytest.approx(830 / 320)
    assert outcomes.loc["sac", "reached"] == 0 and np.isnan(outcomes.loc["sac", "min_over_prior"])
    # the calibration's steps added per seed: 500 + 2000 and 1000 + 3000 (seed 2, which never reached, has 9000)
    calibration = pd.DataFrame({"env": CARTPOLE, "algo": "pk-sac", "seed": [0, 1, 2], "steps": [2000, 3000, 9000]})
    counted = claims.cartpole_outcomes(frame, calibration=calibration)
    assert counted.loc["pk-sac", "median_counted"] == 3250.0 and np.isnan(counted.loc["sac", "median_counted"])


def test_mecanum_improvement_and_variation_by_hand():
    episodes = pd.DataFrame({"policy": ["lqr", "sac", "sac", "pk-sac", "pk-sac", "pk-sac-paper"] * 2,
                             "seed": [None, 0, 1, 0, 1, 0] * 2, "start": ["upper"] * 6 + ["lower"] * 6,
                             "cost": [50, 100, 100, 60, 80, 90, 40, 80, 120, 50, 50, 99]})
    costs = claims.mecanum_costs(episodes)
    table = claims.mecanum_table(costs)
    assert table.loc["upper", "improvement (ours with the recipe)"] == "30.0 %"  # 70 against 100
    assert table.loc["lower", "improvement (ours with the recipe)"] == "50.0 %"  # 50 against 100
    assert table.loc["upper", "improvement (paper)"] == "27.3 %" and table.loc["lower", "improvement (paper)"] == "39.9 %"
    second_seed = pd.DataFrame({"policy": "pk-sac-paper", "seed": 1, "start": ["upper", "lower"], "cost": [95, 98]})
    intervals = claims.mecanum_improvement_intervals(pd.concat([episodes, second_seed])).set_index(["start", "agent"])
    upper = intervals.loc[("upper", "PK-SAC")]
    assert upper["improvement over SAC"] == "30.0 %" and upper["paper"] == "27.3 %"
    # PK-SAC's resampled means lie in [60, 80] and SAC's are 100, so the interval lies within [20 %, 40 %]
    low, high = (float(x.strip(" %")) for x in upper["95 % interval"].strip("[]").split(","))
    assert 20.0 <= low < 30.0 < high <= 40.0
    steps = pd.DataFrame({"policy": ["sac"] * 3 + ["pk-sac"] * 3, "seed": 0, "start": "lower",
                          "dv": [0, 1, 0, 0, 0.5, 0.5], "domega": [0, 0, 0, 1, 1, 1]})
    variation = claims.action_variation(steps)
    assert variation.loc["SAC", "δv TV mean"] == 2.0 and variation.loc["PK-SAC", "δv TV mean"] == 0.5


def test_markdown_tables_escape_and_format():
    text = claims.markdown(pd.DataFrame({"a": [1.23456, np.nan], "b": ["x|y", True]}), index=False)
    assert text.splitlines() == ["| a | b |", "|---|---|", "| 1.235 | x\\|y |", "|  | yes |"]


def test_sb3_table_gives_each_agents_iqm_per_task():
    from scipy import stats

    from pkpaper.claims import SB3_AGENTS, sb3_table
    rng = np.random.default_rng(0)
    table = pd.DataFrame([{"env": env, "agent": agent, "seed": seed, "return": float(rng.normal(100, 20)),
                           "balance": float(rng.uniform()), "step": 4000 if agent == "sac" else 5000}
                          for env in (CARTPOLE, DOUBLE_PENDULUM) for agent in SB3_AGENTS for seed in range(8)])
    shown = sb3_table(table)
    assert shown.loc[SB3_AGENTS["sac"], "CartPole: step"] == "4000"
    assert list(shown.index) == list(SB3_AGENTS.values())
    runs = table[(table["agent"] == "pk-sb3-sac") & (table["env"] == CARTPOLE)]
    point = shown.loc[SB3_AGENTS["pk-sb3-sac"], "CartPole: return"].split(" ")[0]
    assert float(point) == round(stats.trim_mean(runs["return"], 0.25))


def test_sb3_agreement_overlaps_exactly_when_the_intervals_do():
    from pkpaper.claims import sb3_agreement
    from pkpaper.stats import iqm_interval
    rng = np.random.default_rng(1)
    rows = []
    for env in (CARTPOLE, DOUBLE_PENDULUM):
        for agent, centre in (("pk-sac", 100.0), ("pk-sb3-sac", 100.0 if env == CARTPOLE else 500.0)):
            rows += [{"env": env, "agent": agent, "seed": seed, "return": centre + rng.normal(0, 5),
                      "balance": 0.5} for seed in range(6)]
    table = pd.DataFrame(rows)
    agreement = sb3_agreement(table).set_index(["task", "measure"])["intervals overlap"]
    assert agreement[("CartPole", "return")] and not agreement[("double pendulum", "return")]
    assert agreement[("double pendulum", "balance")]  # equal constants: the intervals coincide
    ours = iqm_interval(table.query("agent == 'pk-sac' and env == @DOUBLE_PENDULUM")["return"])
    theirs = iqm_interval(table.query("agent == 'pk-sb3-sac' and env == @DOUBLE_PENDULUM")["return"])
    assert ours[2] < theirs[1]  # the intervals, computed apart, do not overlap either


def test_training_experience_counts_finished_episodes_and_falls_by_hand():
    """Seed 0 finishes episodes of 1 000, 300 and 1 000 steps at steps 1 000, 1 300 and 2 300; seed 1 of 200,
    1 000 and 50 at 200, 1 200 and 1 250: by 1 000 each has 1 episode (0 and 1 falls), by 2 000 2 and 3 (1 and 2
    falls); the runs end at 2 300, so the column for 5 000 is empty."""
    rows = [(0, 1000, 1000), (0, 1300, 300), (0, 2300, 1000), (1, 200, 200), (1, 1200, 1000), (1, 1250, 50)]
    frame = pd.DataFrame([{"seed": seed, "step": step, "kind": "train", "length": length, "label": "PK-SAC"}
                          for seed, step, length in rows]
                         + [{"seed": seed, "step": 2300, "kind": "eval", "length": 1000, "label": "PK-SAC"}
                            for seed in (0, 1)])
    table = claims.training_experience(frame, horizon=1000, steps=(1000, 2000, 5000))
    assert table.loc["PK-SAC"].tolist() == [f"{np.median([1, 1]):.0f} ({np.median([0, 1]):.0f})",
                                             f"{np.median([2, 3]):.0f} ({np.median([1, 2]):.0f})", ""]


def test_cost_reading_totals_falls_and_rail_contacts_over_the_starts_by_hand():
    """Two starts: PK-SAC's two seeds fall from both (one against the rail each time), the LQR from one."""
    from pkpaper.experiments import idp_cost_table
    rows = [{"policy": "pk-sac", "seed": seed, "initial_velocity": start, "return": -1.0, "length": 30,
             "rail_hits": int(seed == 0), "fell": True} for seed in (0, 1) for start in ("a", "b")]
    rows += [{"policy": idp_cost_table.LQR, "seed": None, "initial_velocity": start, "return": -1.0, "length": 40,
              "rail_hits": 0, "fell": start == "a"} for start in ("a", "b")]
    sentence = claims.cost_reading(claims.cost_statistics(pd.DataFrame(rows)))
    assert sentence == ("Over the 2 starts: PK-SAC fell in 4 of 4 episodes (the cart against the rail in 2); "
                        "LQR fell in 1 of 2 episodes (the cart against the rail in 0).")


def test_idp_improvement_reads_the_prior_the_target_step_and_the_lowest_evaluation_by_hand():
    """Four seeds; the prior (step 0) balances ⅔ of the episodes in every seed, so its IQM and interval are ⅔;
    at 5 000 every seed balances all, at 10 000 the seeds balance 0, ⅓, ⅓ and 1 (IQM ⅓, the lowest)."""
    from scipy import stats
    balance = {0: (2 / 3,) * 4, 5_000: (1.0,) * 4, 10_000: (0.0, 1 / 3, 1 / 3, 1.0)}
    returns = {0: (-5000.0, -5100.0, -4900.0, -5050.0), 5_000: (-20.0,) * 4, 10_000: (-9000.0,) * 4}
    rows = [{"algo": name, "label": name.upper(), "kind": "eval", "seed": seed, "step": step,
             "completed": balance[step][seed], "return": returns[step][seed]}
            for name in ("pk-sac", "pk-td3", "pk-sac-paper", "pk-td3-paper") for step in balance for seed in range(4)]
    table = claims.idp_improvement(pd.DataFrame(rows), by=5_000)
    row = table.loc["pk-sac"]
    assert row["prior balance"] == pytest.approx(2 / 3) and row["prior balance high"] == pytest.approx(2 / 3)
    assert row["at balance"] == pytest.approx(1.0) and row["at return"] == pytest.approx(-20.0)
    assert row["prior return"] == pytest.approx(stats.trim_mean(returns[0], 0.25))
    assert row["lowest balance"] == pytest.approx(stats.trim_mean(balance[10_000], 0.25))


def test_refinement_table_tests_each_candidate_against_its_own_prior_by_hand():
    """Rows of recipe_refinement.csv, five seeds alike (so every interval is a point): ``selected`` keeps the prior
    (⅗ of the episodes, return −6 000, at every step), ``warmup-weaker`` balances every episode from step 500 on
    (return −4 000); CartPole solved in every seed by both."""
    from pkpaper.experiments import recipe_selection
    rows = []
    for candidate, later in (("selected", 0.6), ("warmup-weaker", 1.0)):
        for algo in recipe_selection.ALGORITHMS:
            for seed in recipe_selection.SEEDS:
                rows += [{"candidate": candidate, "env": CARTPOLE, "algo": algo, "seed": seed, "step": 250,
                          "return": 500.0, "completed": np.nan}]
                rows += [{"candidate": candidate, "env": DOUBLE_PENDULUM, "algo": algo, "seed": seed, "step": step,
                          "return": -6000.0 if step == 0 else -6000.0 + 5000 * (later - 0.6),
                          "completed": 0.6 if step == 0 else later} for step in (0, 500, 5000)]
    table = claims.refinement_table(pd.DataFrame(rows))
    assert table.loc["selected", "PK-SAC at 5 000: balance, return"] == "60 %, -6000 (not above the prior's 60 %, -6000)"
    assert table.loc["warmup-weaker", "PK-TD3 at 5 000: balance, return"]== "100 %, -4000 (above the prior's 60 %, -6000)"
    assert table.loc["warmup-weaker", "score"] == "+0.40" and table.loc["warmup-weaker", "chosen"] == "**yes**"
    assert table.loc["selected", "chosen"] == "" and (table["failed conditions"] == 0).all()


def test_candidate_intervals_give_each_rounds_iqm_and_interval_by_hand():
    """Two candidates, five seeds: constant scores give a point interval; varying ones the IQM of the middle three
    (scipy's trim_mean) inside its interval; a candidate without CartPole runs says "not run"."""
    seeds, rows = range(5), []
    for seed in seeds:
        rows += [{"candidate": "steady", "env": CARTPOLE, "algo": "pk-sac", "seed": seed, "step": step,
                  "return": 100.0 * (step > 0) + 400.0, "completed": np.nan} for step in (0, 5000)]
        rows += [{"candidate": "steady", "env": DOUBLE_PENDULUM, "algo": "pk-sac", "seed": seed, "step": step,
                  "return": -3000.0, "completed": 0.6} for step in (0, 5000, 8000)]
        rows += [{"candidate": "varied", "env": DOUBLE_PENDULUM, "algo": "pk-sac", "seed": seed, "step": step,
                  "return": -1000.0 * (seed + 1), "completed": 0.2 * seed} for step in (0, 5000, 8000)]
    table = claims.candidate_intervals(pd.DataFrame(rows)).set_index("candidate")
    assert list(table.index) == ["steady", "varied"] and set(table["agent"]) == {"PK-SAC"}
    assert table.loc["steady", "CartPole final return"] == "500 [500, 500]"
    assert table.loc["steady", "double pendulum, prior: balance"] == "60 % [60 %, 60 %]"
    assert table.loc["steady", "double pendulum at 8 000: return"] == "-3000 [-3000, -3000]"
    assert table.loc["varied", "CartPole final return"] == "not run"
    point, low, high = (float(v) for v in table.loc["varied", "double pendulum at 5 000: return"]
                        .replace("[", "").replace(",", "").replace("]", "").split())
    assert point == trim_mean([-1000.0 * (seed + 1) for seed in seeds], 0.25) and low <= point <= high and low < high


def test_kept_and_improved_needs_every_agent_to_keep_the_prior_and_rise_above_it_by_hand():
    """Each seed's prior balances 0.6 (return -6000 at step 0, a point interval). `both`: every agent holds 0.6 at step
    500 and balances everything at 5 000; `one`: PK-TD3 stays at the prior; `dip`: both fall to 0 at step 500 first;
    `sac-only`: no PK-TD3 runs. Only `both` keeps and improves."""
    from pkpaper.experiments import recipe_selection
    courses = {"both": {"pk-sac": (0.6, 1.0), "pk-td3": (0.6, 1.0)}, "one": {"pk-sac": (0.6, 1.0), "pk-td3": (0.6, 0.6)},
               "dip": {"pk-sac": (0.0, 1.0), "pk-td3": (0.0, 1.0)}, "sac-only": {"pk-sac": (0.6, 1.0)}}
    rows = [{"candidate": candidate, "env": DOUBLE_PENDULUM, "algo": algo, "seed": seed, "step": step,
             "return": -6000.0 + 5000 * (balance - 0.6) / 0.4, "completed": balance}
            for candidate, agents in courses.items() for algo, (early, late) in agents.items()
            for seed in recipe_selection.SEEDS for step, balance in ((0, 0.6), (500, early), (5000, late))]
    assert claims.kept_and_improved(pd.DataFrame(rows)) == ["both"]
    assert claims.selection_improvement_sentence(["both"]).endswith("under: `both`.")
    assert claims.selection_improvement_sentence([]).endswith("under: none.")


def test_early_actors_section_reads_the_claims_test_on_many_episodes_by_hand():
    """Five seeds whose prior balances 0.5 (return -5000) and whose actor at 5 000 steps balances 0.9 (return -1000): a
    point interval each, the actor above it; every run logs its curve's evaluations but one."""
    from pkpaper.experiments import idp_early_actors
    policy = idp_early_actors.run_name("pk-sac")
    rows = [{"policy": policy, "seed": seed, "part": part, "episodes": 50, "completed": balance,
             "return": -10000.0 * (1 - balance), "length": 1000.0, "same_as_curve": seed > 0}
            for seed in range(5) for part, balance in (("final", 0.9), ("learned-psi", 0.9), ("initial", 0.5))]
    table = pd.DataFrame(rows)
    assert claims.early_actors_test(table, policy) == (
        True, "return -1000 vs prior -5000 [-5000, -5000], balance 90 % vs prior 50 % [50 %, 50 %]")
    section = "\n".join(claims.early_actors_section({"early_actors": table}))
    assert "4 of 5 runs log their curve run's evaluations" in section and "PK-SAC: improves on its prior" in section
    assert "not stored yet" in claims.early_actors_section({})[0]


def test_many_start_balance_puts_each_runs_three_stages_side_by_side_by_hand():
    """Five seeds of PK-SAC: its prior balances 0.5, its actor at 5 000 steps 0.7 + 0.05·seed, its final actor 0.6; the
    IQM of the middle three seeds at 5 000 is 0.8 (scipy's trim_mean)."""
    from pkpaper.experiments import idp_early_actors
    early = pd.DataFrame([{"policy": idp_early_actors.run_name("pk-sac"), "seed": seed, "part": part, "completed": value}
                          for seed in range(5) for part, value in (("initial", 0.5), ("final", 0.7 + 0.05 * seed))])
    final = pd.DataFrame([{"policy": "pk-sac", "seed": seed, "part": part, "completed": value}
                          for seed in range(5) for part, value in (("initial", 0.5), ("final", 0.6))])
    stages = claims.many_start_balance(early, final)
    assert list(dict.fromkeys(stages["stage"])) == ["prior of step 0", "at 5 000", "at 20 000"]
    assert set(stages["label"]) == {"PK-SAC"} and len(stages) == 15
    at = stages[stages["stage"] == "at 5 000"]
    assert list(at["completed"]) == [0.7 + 0.05 * seed for seed in range(5)]
    assert at["iqm"].iloc[0] == pytest.approx(trim_mean(at["completed"], 0.25))
    assert set(stages.loc[stages["stage"] == "at 20 000", "completed"]) == {0.6}


def test_idp_headroom_reads_the_prior_and_the_exact_lqr_from_the_same_starts_by_hand():
    """Four starts: the prior balances 0.75 of them; the exact LQR falls from one, against the rail."""
    priors = pd.DataFrame([{"env": DOUBLE_PENDULUM, "condition": "task", "squashed_balanced": 0.75},
                           {"env": DOUBLE_PENDULUM, "condition": "wrong", "squashed_balanced": 0.0},
                           {"env": CARTPOLE, "condition": "task", "squashed_balanced": np.nan}])
    lqr = pd.DataFrame({"fell": [False, True, False, False], "rail_hits": [0, 3, 0, 0]})
    sentence = claims.idp_headroom(priors, lqr)
    assert "From the 4 starts" in sentence and "balances 75 % and the exact-parameter LQR 75 %" in sentence
    assert "1 of the exact LQR's 1 falls hit the rail" in sentence


def test_prior_phase_checks_the_evaluations_before_the_first_update_by_hand():
    from pkpaper.runner import Job
    jobs = [Job(DOUBLE_PENDULUM, "pk-sac", seed, 2_000, eval_every=500) for seed in (0, 1)] + [
        Job(DOUBLE_PENDULUM, "sac", 0, 2_000, eval_every=500)]
    returns = {0: -10.0, 500: -10.0, 1_000: -5.0, 1_500: -4.0}
    rows = [{"algo": job.name, "seed": job.seed, "kind": "eval", "step": step, "return": value}
            for job in jobs for step, value in returns.items()]
    logs = pd.DataFrame(rows)
    assert claims.prior_phase(logs, jobs).endswith("at steps 0, 500 equals its step-0 evaluation, the prior's.")
    logs.loc[(logs["algo"] == "pk-sac") & (logs["seed"] == 1) & (logs["step"] == 500), "return"] = -9.0
    assert claims.prior_phase(logs, jobs).endswith("does not all equal its step-0 evaluation.")
    logs.loc[(logs["algo"] == "sac") & (logs["step"] == 500), "return"] = -1.0  # a baseline's curve does not count
    logs.loc[(logs["algo"] == "pk-sac") & (logs["seed"] == 1) & (logs["step"] == 500), "return"] = -10.0
    assert claims.prior_phase(logs, jobs).endswith("the prior's.")


def test_data_readme_lists_the_stored_runs():
    begin, end = claims.STORED_RUNS_SECTION
    stored = (DATA / "README.md").read_text().split(begin)[1].split(end)[0]
    assert stored.strip() == claims.stored_runs_markdown().strip(), \
        "data/README.md's table of stored runs is stale: run `python -m pkpaper docs` (make figures)"


def _git(*args) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=DATA).stdout.strip()


def test_stored_runs_reads_the_runs_records(tmp_path):
    current, older = TRAINING_CODE_SINCE, _git("rev-parse", f"{TRAINING_CODE_SINCE}^")  # the rerun's root and its parent
    jobs = cartpole_curves.jobs(quick=False)
    stale = dataclasses.replace(jobs[3], steps=jobs[3].steps // 2)  # a run of an older definition of the job

    def store(job, commit, dirty=False, wall=60.0):
        stem = job.stem(runs_folder(tmp_path))
        stem.parent.mkdir(parents=True, exist_ok=True)
        stem.with_suffix(".csv").write_text("step\n")
        stem.with_suffix(".json").write_text(json.dumps({"job": dataclasses.asdict(job), "commit": commit,
                                                         "dirty": dirty, "wall_time_s": wall}))
    for job, commit, dirty, wall in ((jobs[0], current, False, 3600.0), (jobs[1], older, True, 1800.0),
                                     (jobs[2], current, False, 360.0), (stale, older, False, 60.0)):
        store(job, commit, dirty, wall)
    table = stored_runs(tmp_path).set_index("experiment")
    assert table.loc["cartpole_curves"].to_dict() == {
        "runs": len(jobs), "stored": 3, "other_protocol": 1, "older_code": 1, "other_recipe": 0,
        "commits": f"{current[:7]} ×2, {older[:7]} ×1", "dirty": 1, "core_h": 1.6, "longest_min": 60.0}
    store(jobs[4], "0" * 40)
    with pytest.raises(ValueError, match="is not in this checkout's history"):
        stored_runs(tmp_path)
    (runs_folder(tmp_path) / jobs[4].stem(Path()).with_suffix(".csv")).unlink()
    # idp_cost_table reads idp_curves' runs and trains none of its own
    assert "idp_cost_table" not in table.index and table.loc["idp_curves", "stored"] == 0
    (tmp_path / "README.md").write_text("no markers here\n")
    with pytest.raises(ValueError, match="needs the lines"):
        claims.write_stored_runs(tmp_path)
    begin, end = claims.STORED_RUNS_SECTION
    (tmp_path / "README.md").write_text(f"head\n{begin}\nstale table\n{end}\ntail\n")
    text = claims.write_stored_runs(tmp_path).read_text()
    assert text.startswith(f"head\n{begin}\n| experiment") and text.endswith(f"{end}\ntail\n") and "stale table" not in text


def test_level_with_base_by_hand():
    finals = {("sac", ""): [-100, -110, -120], ("td3", ""): [-100, -110, -120], ("pk-sac", ""): [-100, -105, -110],
              ("pk-td3", ""): [-500, -600, -700], ("pk-td3", "paper"): [-110, -115, -120]}
    table = pd.DataFrame([{"algo": algo, "variant": variant or np.nan, "seed": seed, "eval_0": -1000.0, "eval_20000": value}
                          for (algo, variant), values in finals.items() for seed, value in enumerate(values)])
    assert claims.level_with_base(table, "pk-sac")["level"] and claims.level_with_base(table, "pk-td3", "paper")["level"]
    level = claims.level_with_base(table, "pk-td3")
    assert not level["level"] and level["pk"] == pytest.approx(-600) and level["base"] == pytest.approx(-110)
    assert -120 <= level["base low"] <= -110
    # by seed: pk-sac − sac = 0, +5, +10; pk-td3 (as printed) − td3 = −10, −5, 0
    assert (level["paired"], level["below"], level["seeds"]) == (pytest.approx(-490), 3, 3)
    as_printed = claims.level_with_base(table, "pk-td3", "paper")
    assert (as_printed["paired"], as_printed["below"]) == (pytest.approx(-5), 2)
    shown = claims.pendulum_table(table)
    assert shown["level with its base?"].to_dict() == {
        "SAC": "", "TD3": "", "PK-SAC": "yes", "PK-TD3": "no", "PK-TD3 (as printed)": "yes"}
    assert shown.loc["PK-SAC", "final return − its base's, by seed"] == "+5 on average, below on 0/3 seeds"
    assert shown.loc["PK-TD3 (as printed)", "final return − its base's, by seed"] == "-5 on average, below on 2/3 seeds"
    with pytest.raises(ValueError, match="no runs of 'pk-sac' variant 'paper'"):
        claims.level_with_base(table, "pk-sac", "paper")


def test_frozen_psi_reading_applies_its_stated_rule_by_hand():
    """Below the base on 5/5 seeds with ψ frozen: ψ's training does not make the gap; on 1/5: it does; one agent
    each way: no reading."""
    from pkpaper.experiments.pendulum_validation import FROZEN_PSI

    def table(sac_frozen, td3_frozen):
        finals = {("sac", ""): [-100] * 5, ("td3", ""): [-100] * 5, ("pk-sac", ""): [-110] * 5, ("pk-td3", ""): [-110] * 5,
                  ("pk-sac", FROZEN_PSI): sac_frozen, ("pk-td3", FROZEN_PSI): td3_frozen}
        return pd.DataFrame([{"algo": algo, "variant": variant or np.nan, "seed": seed, "eval_20000": value}
                             for (algo, variant), values in finals.items() for seed, value in enumerate(values)])
    below, level = [-200] * 5, [-90, -95, -100, -80, -105]
    reading = claims.frozen_psi_reading(table(below, below))
    assert "PK-SAC with ψ frozen ends below SAC on 5/5 seeds, -100 on average (further below than with ψ trained)" in reading
    assert "with ψ trained on 5/5, -10" in reading and "does not make the recipe's gap, for either agent" in reading
    reading = claims.frozen_psi_reading(table(level, level))
    assert "below SAC on 1/5 seeds, +6 on average; with" in reading and "makes the recipe's gap, for both agents" in reading
    assert "no reading for both" in claims.frozen_psi_reading(table(below, level))


def test_frozen_true_psi_reading_applies_its_stated_rule_by_hand():
    """ψ trained: −10 by seed, ψ frozen at ψ₀: −100. Frozen at the true ψ, below on 1/5 seeds: the gap lies in ψ's
    training or start; below on 5/5 at −20 (nearer −10): ψ₀'s prior made the larger gap; at −90: freezing makes it."""
    from pkpaper.experiments.pendulum_validation import FROZEN_PSI, FROZEN_TRUE_PSI

    def table(true_sac, true_td3):
        finals = {("sac", ""): [-100] * 5, ("td3", ""): [-100] * 5, ("pk-sac", ""): [-110] * 5, ("pk-td3", ""): [-110] * 5,
                  ("pk-sac", FROZEN_PSI): [-200] * 5, ("pk-td3", FROZEN_PSI): [-200] * 5,
                  ("pk-sac", FROZEN_TRUE_PSI): true_sac, ("pk-td3", FROZEN_TRUE_PSI): true_td3}
        return pd.DataFrame([{"algo": algo, "variant": variant or np.nan, "seed": seed, "eval_20000": value}
                             for (algo, variant), values in finals.items() for seed, value in enumerate(values)])
    level, near_trained, near_frozen = [-90, -95, -100, -80, -105], [-120] * 5, [-190] * 5
    reading = claims.frozen_true_psi_reading(table(level, level))
    assert "PK-SAC with ψ frozen at the true value ends below SAC on 1/5 seeds, +6 on average" in reading
    assert "(ψ trained: -10; ψ frozen at ψ₀: -100)" in reading and "lies in ψ's training or its start" in reading
    assert "ψ₀'s prior, which does not stabilise" in claims.frozen_true_psi_reading(table(near_trained, near_trained))
    assert "freezing ψ makes" in claims.frozen_true_psi_reading(table(near_frozen, near_frozen))
    assert "no reading for both" in claims.frozen_true_psi_reading(table(near_trained, near_frozen))
    three_of_five = [-120, -120, -120, -90, -90]
    assert "no reading for both" in claims.frozen_true_psi_reading(table(three_of_five, three_of_five))


def test_no_prior_reading_applies_its_stated_rule_by_hand():
    """As printed without the prior, below the base on 1/5 seeds: the prior's action makes the gap; on 5/5: the PK
    actor without it does; one agent each way, or 3/5: no reading."""
    from pkpaper.experiments.pendulum_validation import NO_PRIOR

    def table(sac_bare, td3_bare):
        finals = {("sac", ""): [-100] * 5, ("td3", ""): [-100] * 5, ("pk-sac", "paper"): [-110] * 5,
                  ("pk-td3", "paper"): [-400] * 5, ("pk-sac", NO_PRIOR): sac_bare, ("pk-td3", NO_PRIOR): td3_bare}
        return pd.DataFrame([{"algo": algo, "variant": variant or np.nan, "seed": seed, "eval_20000": value}
                             for (algo, variant), values in finals.items() for seed, value in enumerate(values)])
    level, below = [-90, -95, -100, -80, -105], [-120] * 5
    reading = claims.no_prior_reading(table(level, level))
    assert "PK-SAC as printed without the prior ends below SAC on 1/5 seeds, +6 on average (with it: below on 5/5, -10)" in reading
    assert "(with it: below on 5/5, -300)" in reading and "the prior's action makes the as-printed agents' gap" in reading
    assert "the mean difference without the prior is +6 for PK-SAC" not in reading  # PK-SAC as printed ends below
    assert "the mean difference without the prior is -60% of it for PK-SAC and -2% of it for PK-TD3." in reading
    assert "the PK actor without the prior's action makes" in claims.no_prior_reading(table(below, below))
    assert "no reading for both" in claims.no_prior_reading(table(level, below))
    assert "no reading for both" in claims.no_prior_reading(table(*[[-120, -120, -120, -90, -90]] * 2))


def test_prior_stability_names_each_psi_and_its_closed_loop_by_hand():
    """ψ₀'s and the true ψ's rows, and a PK agent's final ψ over its seeds as a range; the radius itself is
    tested against python-control in tests/test_envs_and_lqr.py."""
    from pkpaper.lqr import closed_loop_radius
    task = TASKS["Pendulum-v1"]
    table = pd.DataFrame([{"algo": "sac", "variant": np.nan, "seed": 0, "eval_20000": -150.0},
                          *({"algo": "pk-sac", "variant": np.nan, "seed": seed, "eval_20000": -150.0,
                             "psi_mass": mass, "psi_length": 1.0} for seed, mass in enumerate((0.9, 0.8)))])
    shown = claims.prior_stability(table)
    assert list(shown.index) == ["ψ₀ (every PK run's start)", "true ψ", "PK-SAC, at the end"]
    assert shown.loc["ψ₀ (every PK run's start)", "ψ"] == "mass 0.500, length 0.600"
    assert shown.loc["PK-SAC, at the end", "ψ"] == "mass 0.800–0.900, length 1.000"
    plant = task.controller(task.true_psi)
    radii = [closed_loop_radius(task.controller({"mass": m, "length": 1.0}), plant) for m in (0.8, 0.9)]
    assert shown.loc["PK-SAC, at the end", "closed-loop spectral radius"] == f"{min(radii):.3f}–{max(radii):.3f}"
    assert shown.loc["true ψ", "stabilises the upright"] == "1/1"


def test_idp_exact_start_applies_the_improvement_test_to_the_exact_psi_runs_by_hand():
    name = lambda pk: f"{pk}-{claims.EXACT_START}"  # noqa: E731
    rows = []
    for pk, at_5000 in (("pk-sac", (-100.0, 1.0)), ("pk-td3", (-5000.0, 0.0))):
        for seed in range(5):
            for step, (ret, completed) in ((0, (-3000.0 - 100 * seed, 0.6)), (2500, (-3000.0, 0.6)), (5000, at_5000)):
                rows.append({"algo": name(pk), "label": pk, "seed": seed, "kind": "eval", "step": step,
                             "return": ret, "completed": completed})
    reading = claims.idp_exact_start(pd.DataFrame(rows))
    assert "PK-SAC balances 60 % at step 0 and 100 % at 5 000" in reading and "-100; above the prior's interval" in reading
    assert "PK-TD3 balances 60 % at step 0 and 0 % at 5 000" in reading and "-5000; not above" in reading


def test_penalty_strength_ladder_applies_the_keep_and_improve_tests_by_hand():
    """Five seeds from a prior balancing 60 % (returns −3 000 … −3 400): the recipe holds it (keeps, not above); its
    β/10 rises for PK-SAC (keeps and improves) but not for PK-TD3; δu in action units and no penalty collapse both
    (falls)."""
    from pkpaper.experiments import pk_ablation
    paths = {"recipe": ((0.6, -3000.0), (0.6, -3000.0)),
             pk_ablation.strength_variant(10): ((1.0, -100.0), (0.6, -2900.0)),
             "recipe-no-exploration-units": ((0.0, -15000.0), (0.0, -15000.0)),
             "recipe-no-residual-penalty": ((0.0, -15000.0), (0.0, -15000.0))}
    rows = []
    for variant, (sac, td3) in paths.items():
        for pk, (completed, ret) in (("pk-sac", sac), ("pk-td3", td3)):
            for seed in range(5):
                for step, value in ((0, (0.6, -3000.0 - 100 * seed)), (2500, (completed, ret)), (5000, (completed, ret))):
                    rows.append({"env": DOUBLE_PENDULUM, "algo": f"{pk}-{pk_ablation.PREFIX}{variant}", "label": pk,
                                 "seed": seed, "kind": "eval", "step": step, "completed": value[0], "return": value[1]})
    per_run = pd.DataFrame([{"env": DOUBLE_PENDULUM, "variant": "recipe-no-exploration-units", "exploration": 0.05}])
    table = claims.keep_improve_table(pd.DataFrame(rows), per_run)
    weaker = pk_ablation.LABELS[pk_ablation.strength_variant(10)]
    assert list(dict.fromkeys(table.index.get_level_values("variant"))) == ["recipe", weaker, "recipe − δu in σ units",
                                                                          "recipe − δu penalty"]
    assert table[["keeps", "improves"]].to_dict("index") == {
        ("recipe", "PK-SAC"): {"keeps": True, "improves": False}, ("recipe", "PK-TD3"): {"keeps": True, "improves": False},
        (weaker, "PK-SAC"): {"keeps": True, "improves": True}, (weaker, "PK-TD3"): {"keeps": True, "improves": False},
        ("recipe − δu in σ units", "PK-SAC"): {"keeps": False, "improves": False},
        ("recipe − δu in σ units", "PK-TD3"): {"keeps": False, "improves": False},
        ("recipe − δu penalty", "PK-SAC"): {"keeps": False, "improves": False},
        ("recipe − δu penalty", "PK-TD3"): {"keeps": False, "improves": False}}
    assert table.xs("PK-SAC", level="algo")["weight"].tolist() == ["1", "1/10", "f² = 1/400", "0"]  # f = 0.05
    summary = claims.keep_improve_summary(table)
    assert summary.loc[weaker, "PK-SAC: prior → lowest balance"] == "60 % → 100 % (keeps)"
    assert summary.loc["recipe − δu penalty", "PK-TD3: prior → lowest balance"] == "60 % → 0 % (falls)"
    reading = claims.penalty_strength_reading(table)
    assert f"kept by both agents under: recipe; {weaker};" in reading
    assert f"rises above the prior's interval by 5 000 steps under: {weaker} (PK-SAC)." in reading
    assert "No strength does both for both agents" in reading
    both = pd.DataFrame([{**row, "completed": 1.0, "return": -100.0} if row["step"] > 0 and "weaker" in row["algo"]
                         else row for row in rows])
    assert f"Both hold for both agents under {weaker}" in claims.penalty_strength_reading(
        claims.keep_improve_table(both, per_run))
    with pytest.raises(ValueError, match="reproduce pk_ablation"):
        claims.keep_improve_table(pd.DataFrame(rows).iloc[:0], per_run)


def test_wide_starts_tables_and_reading_apply_the_table_one_tests_by_hand():
    """Three cost-table starts: the exact LQR falls from each (−13 000); trained from the wider starts, PK-SAC's two
    seeds balance from each (−200, above on 3/3, no falls) and PK-TD3's fall (−14 000, below, all fall)."""
    from pkpaper.experiments import idp_cost_table, pk_ablation
    starts = [str(list(v)) for v in idp_cost_table.INITIAL_VELOCITIES]
    row = lambda policy, seed, ret, fell: [{"policy": policy, "seed": seed, "initial_velocity": start, "return": ret,  # noqa: E731
                                            "length": 1000 if not fell else 300, "rail_hits": int(fell), "fell": fell}
                                           for start in starts]
    table_one = pd.DataFrame(row("lqr", np.nan, -13000.0, True) + row("lqr-rail-aware", np.nan, -100.0, False)
                             + row("pk-sac", 0, -14000.0, True) + row("pk-td3", 0, -14000.0, True)
                             + row("pk-sac-paper", 0, -200.0, False))
    name = lambda pk: f"{pk}-{pk_ablation.PREFIX}{pk_ablation.WIDE_STARTS}"  # noqa: E731
    wide = pd.DataFrame(row(name("pk-sac"), 0, -150.0, False) + row(name("pk-sac"), 1, -250.0, False)
                        + row(name("pk-td3"), 0, -14000.0, True) + row(name("pk-td3"), 1, -14000.0, True))
    costs = claims.wide_starts_costs(table_one, wide)
    assert set(costs.index.get_level_values("label")) == {"LQR", "PK-SAC", "PK-TD3", "PK-SAC (wider training starts)",
                                                          "PK-TD3 (wider training starts)"}
    table = claims.wide_starts_table(costs)
    assert table.loc[starts[0], "PK-SAC (wider training starts)"] == "-200 ± 50 (fell 0/2, rail 0/2)"
    assert table.loc[starts[0], "LQR"] == "-13000 (fell 1/1, rail 1/1)"
    assert claims.table_one_test(costs, "PK-SAC (wider training starts)") == (True, 3, 3, 0.0)
    assert claims.table_one_test(costs, "PK-TD3 (wider training starts)") == (False, 0, 3, 1.0)
    label = pk_ablation.LABELS[pk_ablation.WIDE_STARTS]
    kept = pd.DataFrame([{"variant": label, "algo": pk, "keeps": keeps, "improves": False, "lowest balance": low,
                          "prior balance": 0.4} for pk, keeps, low in (("PK-SAC", True, 0.4), ("PK-TD3", False, 0.0))]
                        ).set_index(["variant", "algo"])
    reading = claims.wide_starts_reading(costs, kept)
    assert "PK-SAC keeps its prior on those starts (lowest 40 %, prior 40 %), does not rise" in reading
    assert "is above the exact LQR on 3/3 rows, falling in 0 %" in reading
    assert "PK-TD3 loses its prior" in reading and "on 0/3 rows, falling in 100 %" in reading
    assert "Not both pass the cost table's tests" in reading
    passing = pd.concat([wide[wide["policy"] == name("pk-sac")],
                         wide[wide["policy"] == name("pk-sac")].assign(policy=name("pk-td3"))])
    assert "Both pass the cost table's tests" in claims.wide_starts_reading(claims.wide_starts_costs(table_one, passing), kept)


def test_mecanum_parts_table_puts_the_variants_beside_the_recipe_and_the_lqr_by_hand():
    rows = [{"policy": policy, "seed": seed, "start": start, "cost": cost + seed, "length": 200, "terminated": False}
            for policy, cost in (("pk-sac", 50.0), ("sac", 200.0)) for seed in (0, 2) for start in ("upper", "lower")]
    lqr = [{"policy": "lqr", "seed": np.nan, "start": start, "cost": 44.0, "length": 200, "terminated": False}
           for start in ("upper", "lower")]
    parts = [{"policy": policy, "seed": seed, "start": start, "cost": cost, "length": 200, "terminated": False}
             for policy, cost in (("pk-sac-no-prior-bound", 60.0), ("pk-sac-no-linear-region", 45.0))
             for seed in (0, 1) for start in ("upper", "lower")]
    table = claims.mecanum_parts_table(pd.DataFrame(lqr + rows), pd.DataFrame(lqr + parts))
    assert table["lower"].to_dict() == {"LQR": "44.00 ± 0.00", "PK-SAC": "51.00 ± 1.00",
                                        "PK-SAC (recipe − prior σ inside the box)": "60.00 ± 0.00",
                                        "PK-SAC (recipe − prior σ inside the box − δu penalty × prior's slope)": "45.00 ± 0.00"}
    assert table["seeds ≤ LQR, upper"].tolist() == ["", "0/2", "0/2", "0/2"]
    assert table["no worse than the LQR from both starts"].tolist() == ["", "no", "no", "no"]
    at_lqr = pd.DataFrame(lqr + [{**row, "cost": 44.0} if row["policy"] == "pk-sac-no-linear-region" else row
                                  for row in parts])
    table = claims.mecanum_parts_table(pd.DataFrame(lqr + rows), at_lqr)
    assert table.loc["PK-SAC (recipe − prior σ inside the box − δu penalty × prior's slope)",
                     ["seeds ≤ LQR, lower", "no worse than the LQR from both starts"]].tolist() == ["2/2", "yes"]


def test_incomplete_runs_note_names_each_experiment_with_a_gap():
    stored = pd.DataFrame({"experiment": ["a", "b", "c"], "runs": [10, 10, 4], "stored": [10, 4, 2],
                           "other_protocol": [0, 6, 0], "older_code": [0, 3, 0], "other_recipe": [0, 0, 2]})
    assert claims.incomplete_runs_note(stored) == (
        "Not every experiment's stored runs are of its current definition: `b` (6 stored under another protocol and "
        "3 trained by code older than the rerun's, of 10 runs); `c` (2 trained with another recipe than today's and 2 not "
        "stored, of 4 runs). Their sections read the "
        "summaries written from the runs stored then (`data/README.md`).")
    assert claims.incomplete_runs_note(stored.iloc[:1]) == ""


def test_the_generated_pages_prose_loses_no_words():
    """A doubled space in a sentence is where formatting dropped text (a method applied to a whole implicitly
    concatenated string once replaced every comma of a paragraph)."""
    for page in ("results.md", "performance.md"):
        prose = [line for line in (DOCS / page).read_text().splitlines() if not line.startswith("|")]
        assert not [line for line in prose if "  " in line.strip()], page


def test_residual_share_by_hand():
    """Two seeds of a PK agent with δu at 1 % and 3 % of the prior's rms at step 1 000 (IQM of two values: their
    mean), one as printed at 50 % and 150 %; the baseline's rows carry no diagnostics and are left out."""
    rows = [("PK-SAC", 0, 0.01), ("PK-SAC", 1, 0.03), ("PK-SAC (as printed)", 0, 0.5), ("PK-SAC (as printed)", 1, 1.5)]
    frame = pd.DataFrame([{"label": label, "seed": seed, "step": 1000, "kind": "eval", "residual_rms": share * 0.2,
                           "prior_rms": 0.2} for label, seed, share in rows]
                         + [{"label": "SAC", "seed": 0, "step": 1000, "kind": "eval", "residual_rms": np.nan,
                             "prior_rms": np.nan}])
    shares = claims.residual_share(frame, steps=(1000, 5000)).set_index("label")
    assert shares.loc["PK-SAC", "iqm"] == pytest.approx(0.02) and shares.loc["PK-SAC (as printed)", "iqm"] == 1.0
    assert "SAC" not in shares.index and set(shares["step"]) == {1000}
    text = claims.residual_share_markdown(shares.reset_index())
    assert text.endswith("With the recipe the IQM share stays at or below 0.020; as printed it reaches 1.00.")


def _sb3_baselines_rows(agent, setting, seeds, steps, completed_at):
    """Evaluation rows of ``sb3_baselines.csv``: `completed_at(seed, step)` the balance rate; return −1000·(1 − it)."""
    return [{"agent": agent, "setting": setting, "seed": seed, "step": step, "completed": completed_at(seed, step),
             "return": -1000.0 * (1 - completed_at(seed, step))} for seed in seeds for step in steps]


def test_sb3_baselines_tables_and_reading_by_hand(tmp_path):
    from pkpaper.experiments import sb3_baselines
    steps = range(0, 80_001, 2000)
    rows = _sb3_baselines_rows("sac", "", range(5), steps, lambda seed, step: float(step >= 10_000 * (seed + 1)))
    rows += _sb3_baselines_rows("td3", "", range(5), steps, lambda seed, step: float(seed == 0 and step >= 30_000))
    rows += _sb3_baselines_rows("sb3-sac", "", range(5), steps, lambda seed, step: 0.0)
    rows += _sb3_baselines_rows("sb3-td3", "", range(5), steps, lambda seed, step: 1 / 3 if step >= 40_000 else 0.0)
    for name in sb3_baselines.SETTINGS:  # only the learning rate lifts SB3's SAC: full balance from 20 000 on
        rows += _sb3_baselines_rows("sb3-sac", name, range(3), range(0, 40_001, 2000),
                                    lambda seed, step, lifts=name == "spinup-lr": float(lifts and step >= 20_000))
    pd.DataFrame(rows).to_csv(tmp_path / "sb3_baselines.csv", index=False)  # as the study writes it: "" reads as NaN
    table = pd.read_csv(tmp_path / "sb3_baselines.csv")

    baselines = claims.sb3_baselines_table(table)
    assert list(baselines.index) == ["our SAC", "SB3 SAC", "our TD3", "SB3 TD3"]
    # our SAC's seeds balance from 10 000, 20 000, …, 50 000: at 20 000 two of five, IQM over the middle three = 1/3
    assert baselines.loc["our SAC", "balance at 20 000"].startswith("33 [")
    assert baselines.loc["our SAC", "balance at 80 000"] == "100 [100, 100]"
    assert baselines.loc["our SAC", "seeds balancing every episode"] == "5/5 (from 30 000)"
    assert baselines.loc["our TD3", "seeds balancing every episode"] == "1/5 (from 30 000)"
    assert baselines.loc["SB3 TD3", "seeds balancing every episode"] == "0/5"  # a third of the episodes is not all
    assert baselines.loc["SB3 SAC", "return at 80 000"] == "-1000 [-1000, -1000]"

    settings = claims.sb3_settings_table(table)
    assert settings.loc["SB3 SAC, spinup-lr", "above the defaults"] is True
    assert not any(settings.loc[f"SB3 SAC, {name}", "above the defaults"] for name in sb3_baselines.SETTINGS
                   if name != "spinup-lr")
    assert settings.loc["SB3 SAC, spinup-lr", "mean balance over evaluations"] == "52 [52, 52]"  # 11 of 21 evaluations
    # our SAC on seeds 0–2 to 40 000: balanced from 10 000, 20 000, 30 000
    assert settings.loc["our SAC", "seeds balancing every episode"] == "3/3"
    assert pd.isna(settings.loc["our SAC", "above the defaults"])  # not a setting: an empty cell

    reading = claims.sb3_baselines_reading(baselines, settings)
    assert "it holds for SB3 SAC and SB3 TD3 (" in reading and "`spinup-lr`" in reading
    assert "`spinup-batch`" not in reading
    section = claims.sb3_baselines_section({"sb3_baselines": baselines, "sb3_settings": settings})
    assert section[-1] == reading and claims.markdown(settings) in section
    assert "is not stored yet" in " ".join(claims.sb3_baselines_section({}))


def test_sb3_baselines_tables_name_a_missing_run():
    table = pd.DataFrame(_sb3_baselines_rows("sac", "", range(5), range(0, 40_001, 2000), lambda seed, step: 0.0))
    with pytest.raises(ValueError, match="not every run of 'sac' was evaluated at step"):
        claims.sb3_baselines_table(table)
    with pytest.raises(ValueError, match="lacks a run of seeds"):
        claims.sb3_settings_table(table)


def cost_rows(policy, seed, fell, starts=("a", "b"), part=None):
    """One cost-table episode per start: a fall (−14 000, against the rail) or a balanced episode (−100)."""
    return [{"policy": policy, "seed": seed, "initial_velocity": start, "return": -14000.0 if f else -100.0,
             "length": 30 if f else 1000, "rail_hits": int(f), "fell": f, **({"part": part} if part else {})}
            for start, f in zip(starts, fell)]


def test_cost_parts_count_each_parts_falls_and_the_reading_says_what_psi_and_the_residual_changed_by_hand():
    """Two seeds, two starts. PK-SAC (the recipe) falls everywhere in every part; PK-TD3 as printed falls 4/4 as its
    prior, 1/4 with its learned ψ alone and 2/4 as trained: its ψ removes 3 falls and its δu adds 1."""
    final = pd.DataFrame(cost_rows("lqr", None, (True, True)) + cost_rows("pk-sac", 0, (True, True))
                         + cost_rows("pk-sac", 1, (True, True)) + cost_rows("pk-td3-paper", 0, (False, True))
                         + cost_rows("pk-td3-paper", 1, (True, False)))
    parts = pd.DataFrame(
        [row for seed in (0, 1) for part in ("learned-psi", "initial") for row in cost_rows("pk-sac", seed, (True, True), part=part)]
        + cost_rows("pk-td3-paper", 0, (False, False), part="learned-psi") + cost_rows("pk-td3-paper", 1, (True, False), part="learned-psi")
        + [row for seed in (0, 1) for row in cost_rows("pk-td3-paper", seed, (True, True), part="initial")])
    totals = claims.cost_parts(final, parts)
    assert set(totals.index.get_level_values("label")) == {"PK-SAC", "PK-TD3 (as printed)"}  # the LQR is not a PK agent
    table = claims.cost_parts_table(totals)
    assert list(table.columns) == list(claims.PART_LABELS.values())
    assert table.loc["PK-TD3 (as printed)", claims.PART_LABELS["learned-psi"]] == f"fell 1/4 (rail 1), {(3 * -100 - 14000) / 4:.0f}"
    assert table.loc["PK-SAC", claims.PART_LABELS["final"]] == "fell 4/4 (rail 4), -14000"
    reading = claims.cost_parts_reading(totals)
    assert "PK-SAC falls in 4/4 as its prior, 4/4 with its learned ψ alone and 4/4 as trained: its ψ changes none" in reading
    assert "PK-TD3 (as printed) falls in 4/4 as its prior, 1/4 with its learned ψ alone and 2/4 as trained: its ψ " \
           "removes 3, its δu then adds 1" in reading
    assert reading.endswith("on these starts they act as their prior does.")
    better = final.assign(fell=final["fell"] & ~((final["policy"] == "pk-sac") & (final["seed"] == 0)))
    assert claims.cost_parts_reading(claims.cost_parts(better, parts)).endswith("removes some of its prior's falls.")


def test_strength_costs_apply_the_table_one_tests_along_the_penalty_and_the_reading_finds_a_lone_point_by_hand():
    """The cost table's three starts, the exact LQR falling from each. Along the strengths present (the recipe, ÷3, ÷10,
    ÷30), PK-SAC's two seeds fall everywhere but at ÷10, where they balance from every start (above on 3/3, no falls:
    passes, with its prior kept); PK-TD3 falls everywhere. Its learned ψ alone falls everywhere."""
    from pkpaper.experiments import idp_cost_table, pk_ablation
    starts = [str(list(v)) for v in idp_cost_table.INITIAL_VELOCITIES]
    strengths = ["recipe", *(pk_ablation.strength_variant(k) for k in (3, 10, 30))]
    name = lambda pk, variant: f"{pk}-{pk_ablation.PREFIX}{variant}"  # noqa: E731
    table_one = pd.DataFrame(cost_rows("lqr", None, (True,) * 3, starts) + cost_rows("pk-sac", 0, (True,) * 3, starts))
    passing = pk_ablation.strength_variant(10)
    costs = pd.DataFrame([row for pk in ("pk-sac", "pk-td3") for variant in strengths for seed in (0, 1)
                          for row in cost_rows(name(pk, variant), seed, (not (pk == "pk-sac" and variant == passing),) * 3, starts)])
    parts = pd.DataFrame([row for policy in costs["policy"].unique() for seed in (0, 1)
                          for row in cost_rows(policy, seed, (True,) * 3, starts, part="learned-psi")])
    table = claims.strength_costs(table_one, costs, parts)
    label = pk_ablation.LABELS
    assert list(table.index.get_level_values("variant").unique()) == [label[v] for v in strengths]
    assert table.loc[(label[passing], "PK-SAC")].to_dict() == {"above": 3, "rows": 3, "fell": 0.0, "passes": True,
                                                               "psi alone fell": 1.0}
    assert not table.loc[(label["recipe"], "PK-SAC"), "passes"] and not table["passes"].xs("PK-TD3", level="algo").any()
    summary = claims.strength_costs_summary(table)
    assert summary.loc[label[passing], "PK-SAC from Table I's starts"] == ("above on 3/3 rows, fell 0 % (passes); learned ψ "
                                                                          "alone fell 100 %")
    kept = pd.DataFrame([{"variant": label[v], "algo": pk, "keeps": True} for v in strengths for pk in ("PK-SAC", "PK-TD3")]
                        ).set_index(["variant", "algo"])
    reading = claims.penalty_cost_reading(table, kept)
    assert f"PK-SAC passes under: “{label[passing]}” (with its prior kept: “{label[passing]}”)" in reading
    assert "PK-TD3 passes under: none" in reading
    assert (f"but not the strengths beside it (“{label[pk_ablation.strength_variant(3)]}”, "
            f"“{label[pk_ablation.strength_variant(30)]}”): a point of the ladder") in reading
    assert "for PK-TD3 no strength does" in reading
    dropped = kept.assign(keeps=False)
    assert claims.penalty_cost_reading(table, dropped).endswith("No strength passes Table I with the prior kept for either agent.")
    with pytest.raises(ValueError, match="reproduce pk_ablation"):
        claims.strength_costs(table_one, costs.iloc[:0], parts)


def test_replication_reading_follows_the_rule_stated_before_the_runs_by_hand():
    """PK-SAC at the four replicated strengths; on seeds 0–4 only ÷ 10 passes Table I (and every strength keeps the
    prior). Fresh seeds: (a) the same: the point replicates; (b) ÷ 10 fails Table I: it does not; (c) ÷ 10 and ÷ 30
    pass: it replicates, not as a lone point; (d) ÷ 10 passes Table I but loses the prior: it does not."""
    from pkpaper.experiments import pk_ablation
    point = pk_ablation.strength_variant(10)

    def tables(passing, losing=(), replicated=True):
        name = pk_ablation.replication_variant if replicated else (lambda v: v)
        index = pd.MultiIndex.from_tuples([(pk_ablation.LABELS[name(v)], "PK-SAC") for v in pk_ablation.REPLICATED],
                                          names=["variant", "algo"])
        costs = pd.DataFrame({"passes": [v in passing for v in pk_ablation.REPLICATED]}, index=index)
        kept = pd.DataFrame({"keeps": [v not in losing for v in pk_ablation.REPLICATED]}, index=index)
        return costs, kept
    original = tables({point}, replicated=False)
    reading = claims.replication_reading(*tables({point}), *original)
    assert f"“{pk_ablation.LABELS[pk_ablation.replication_variant(point)]}” passes Table I and keeps the prior" in reading
    assert f"On seeds 0–4: “{pk_ablation.LABELS['recipe']}” fails Table I and keeps the prior" in reading
    assert reading.endswith("and the fails beside it, replicate on the fresh seeds.")
    assert claims.replication_reading(*tables(set()), *original).endswith("does not replicate on the fresh seeds.")
    both = claims.replication_reading(*tables({point, pk_ablation.strength_variant(30)}), *original)
    assert "replicates, and is not a lone point" in both
    assert claims.replication_reading(*tables({point}, losing={point}), *original).endswith(
        "does not replicate on the fresh seeds.")


def test_refinement_experience_counts_falls_against_each_candidates_episode_limit_by_hand():
    """Two seeds alike. ``selected`` (episodes of up to 1 000 steps) finishes episodes of 1 000 and 400 steps by
    5 000: 2 episodes, 1 fall. ``horizon`` (cut at 100) finishes 100, 100 and 60: 3 episodes, 1 fall, where the
    uncut limit would count 3. δu's rms over the prior's at the last evaluation: 0.01 / 0.2 and 0.03 / 0.2."""
    rows = []
    for candidate, lengths, residual in (("selected", (1000, 400), 0.01), ("horizon", (100, 100, 60), 0.03)):
        for algo in ("pk-sac", "pk-td3"):
            for seed in (100, 101):
                common = {"algo": f"{algo}-refine-{candidate}", "label": f"{algo.upper()} (refine-{candidate})", "seed": seed}
                rows += [{**common, "kind": "train", "step": 1000 * (k + 1), "length": n} for k, n in enumerate(lengths)]
                rows += [{**common, "kind": "eval", "step": step, "length": 1000, "residual_rms": residual,
                          "prior_rms": 0.2} for step in (0, 8000)]
    experience = claims.refinement_experience(pd.DataFrame(rows), {"selected": 1000, "horizon": 100})
    by = experience.set_index(["candidate", "agent"])
    assert by.loc[("selected", "PK-SAC"), ["episodes", "falls"]].tolist() == [2, 1]
    assert by.loc[("horizon", "PK-TD3"), ["episodes", "falls"]].tolist() == [3, 1]
    assert by.loc[("horizon", "PK-SAC"), "share"] == pytest.approx(0.03 / 0.2) and (experience["at"] == 8000).all()
    test = "at 5 000: balance, return"
    table = pd.DataFrame({f"PK-SAC {test}": ["60 %, -6000 (not above the prior's 60 %, -6000)"] * 2,
                          f"PK-TD3 {test}": ["60 %, -6000 (not above the prior's 60 %, -6000)",
                                             "100 %, -4000 (above the prior's 60 %, -6000)"]}, index=["selected", "horizon"])
    text = claims.refinement_experience_markdown(experience, table)
    assert "| selected | PK-SAC | 2 (1) | 0.0500 [0.0500, 0.0500] |" in text
    assert ("An agent rises above its prior's interval by 5 000 steps under: horizon (PK-TD3). The most falls in an "
            "agent's training data by then: PK-SAC under “selected” (1 fall; not above its prior at 5 000, δu's rms "
            "0.0500 of the prior's at the end); PK-TD3 under “selected” (1 fall;") in text


def test_psi_drift_is_each_components_last_over_first_evaluation_by_hand():
    """Five seeds alike. Under ``selected`` the pole's length doubles and the mass stays; under ``slowpsi-warmup`` (no ψ
    fit) the length halves and the mass stays: only the length ends on the other side of ψ₀ than under ``selected``.
    A run that logs no ψ (a baseline) is left out."""
    rows = []
    for candidate, length in (("selected", 2.0), ("slowpsi-warmup", 0.5)):
        for algo in ("pk-sac", "pk-td3"):
            for seed in range(100, 105):
                common = {"algo": f"{algo}-refine-{candidate}", "label": f"{algo.upper()} (refine-{candidate})",
                          "seed": seed, "kind": "eval"}
                rows += [{**common, "step": 8000, "psi_mass": 3.0, "psi_length": 0.6 * length},  # out of step order
                         {**common, "step": 0, "psi_mass": 3.0, "psi_length": 0.6}]
    rows.append({"algo": "sac", "label": "SAC", "seed": 100, "kind": "eval", "step": 0})
    drift = claims.psi_drift(claims.by_refinement_candidate(pd.DataFrame(rows)))
    by = drift.set_index(["label", "parameter"])
    assert by.loc[("selected PK-SAC", "length"), ["iqm", "low", "high"]].tolist() == pytest.approx([2.0, 2.0, 2.0])
    assert by.loc[("slowpsi-warmup PK-TD3", "length"), "iqm"] == pytest.approx(0.5)
    assert by.loc[("slowpsi-warmup PK-TD3", "mass"), "iqm"] == pytest.approx(1.0)
    assert len(drift) == 8  # two candidates × two agents × two components; the baseline left out
    text = claims.refinement_psi_markdown(drift, {"mass": 1.1, "length": 0.9})
    assert "| true ψ / ψ₀ |  | 1.10 | 0.90 |" in text
    assert "| slowpsi-warmup | PK-SAC | 1.00 [1.00, 1.00] | 0.50 [0.50, 0.50] |" in text
    assert text.endswith("for every agent: under “slowpsi-warmup”, length.")


def test_the_improvement_cell_tests_both_measures_against_the_upper_ends_of_the_priors_intervals_by_hand():
    """Five seeds whose prior balances 0.6 each (interval [0.6, 0.6]) with returns −6 000 … −5 600: at step 5 000 a
    balance of 0.8 with every return 1 000 higher is above both upper ends (the bootstrap's, of :mod:`pkpaper.stats`);
    the same balance with the prior's returns is not, nor are those returns with the prior's balance."""
    from pkpaper.stats import iqm_interval
    prior = [{"step": 0, "seed": seed, "completed": 0.6, "return": -6000.0 + 100 * seed} for seed in range(5)]
    better = [{**row, "step": 5000, "completed": 0.8, "return": row["return"] + 1000} for row in prior]
    high = iqm_interval([row["return"] for row in prior])[2]
    iqm = float(trim_mean(np.array([row["return"] for row in better]), 0.25))
    assert claims.improvement_cell(pd.DataFrame(prior + better)) == f"80 %, {iqm:.0f} (above the prior's 60 %, {high:.0f})"
    level = [{**row, "return": row["return"] - 1000} for row in better]
    assert "(not above" in claims.improvement_cell(pd.DataFrame(prior + level))
    steady = [{**row, "completed": 0.6} for row in better]
    assert "(not above" in claims.improvement_cell(pd.DataFrame(prior + steady))


def test_the_fit_region_parts_tell_whether_psis_offset_lost_the_balance_by_hand():
    runs = pd.DataFrame({"candidate": ["fit-region"] * 8 + ["fit-region-quarter"] * 4,
                         "algo": ["pk-sac"] * 4 + ["pk-td3"] * 4 + ["pk-sac"] * 4, "seed": list(range(4)) * 3,
                         "balanced": [0.2] * 4 + [0.2] * 4 + [0.5] * 4,
                         "balanced_at_fitted": [0.6] * 4 + [0.3] * 4 + [0.5] * 4, "balanced_initial": [0.6] * 12})
    text = claims.fit_region_parts(runs)
    assert ("PK-SAC, fit-region: 20 % as trained, 60 % with ψ set to ψ̂, 60 % by the prior of step 0 (the offset is what "
            "lost") in text
    assert ("PK-TD3, fit-region: 20 % as trained, 30 % with ψ set to ψ̂, 60 % by the prior of step 0 (the offset does not "
            "account") in text
    assert ("PK-SAC, fit-region-quarter: 50 % as trained, 50 % with ψ set to ψ̂, 60 % by the prior of step 0 (as trained, "
            "within the slack") in text


def test_the_final_actors_table_gives_each_policy_its_parts_by_hand():
    rows = [{"policy": policy, "seed": seed, "part": part, "completed": 0.5, "return": -1000.0}
            for policy, parts in (("pk-td3", ("final", "learned-psi", "initial")), ("sac", ("final",)))
            for part in parts for seed in range(5)]
    table = claims.final_actors_table(pd.DataFrame(rows))
    assert list(table.index) == ["PK-TD3", "SAC"]
    assert table.loc["PK-TD3", "the prior of step 0: balanced, return"] == "50 % [50 %, 50 %], -1000 [-1000, -1000]"
    assert table.loc["SAC", "δu removed: balanced, return"] == ""


def test_the_calibration_cost_table_counts_the_chosen_sigmas_and_the_steps_by_hand():
    table = pd.DataFrame({"env": [CARTPOLE] * 3 + [DOUBLE_PENDULUM], "algo": ["pk-sac", "pk-sac", "pk-sac", "pk-td3"],
                          "seed": [0, 1, 2, 0], "fraction": [0.2, 0.1, 0.2, 0.05], "steps": [2000, 3000, 2500, 14000]})
    rows = claims.calibration_cost_table(table)
    assert rows.loc[("CartPole", "PK-SAC")].to_dict() == {"σ / a_max (seeds)": "0.2 (2), 0.1 (1)",
                                                          "environment steps, median": "2500", "range": "2000–3000",
                                                          "seeds": 3}
    assert rows.loc[("double pendulum", "PK-TD3"), "environment steps, median"] == "14000"


def test_the_reproduce_reading_splits_the_time_over_the_target_by_hand(tmp_path):
    """10 800 s = 3 h replayed, 9 000 s = 2.5 h with a free PK module: 0.5 h of the 1 h over the 2-hour target."""
    pd.DataFrame({"suite": ["make reproduce"], "replayed_wall_s_2_workers": [10800.0], "free_pk_wall_s_2_workers": [9000.0]}
                 ).to_csv(tmp_path / "reproduce_budget_totals.csv", index=False)
    assert performance.reproduce_reading(tmp_path).startswith(
        "`make reproduce` replays to 3.00 h against the target's 2 h; with a free PK module it would take 2.50 h, so the "
        "PK module's cost accounts for 0.50 h of the 1.00 h over the target")


def test_the_fit_region_offsets_are_read_per_candidate_by_hand():
    """log(e / 1) = 1 is the largest offset of the first candidate, log(1 / e²) = −2 of the second."""
    psi = pd.DataFrame({"candidate": ["fit-region", "fit-region", "fit-region-quarter"], "algo": ["pk-sac", "pk-td3", "pk-td3"],
                        "seed": [100, 101, 102], "psi_mass": [np.e, 1.0, 1.0], "fitted_mass": [1.0, 1.0, np.e**2],
                        "multiplier": [1e-3, 0.5, 2.0]})
    text = claims.fit_region_offsets(psi)
    assert ("fit-region: the multiplier ended between 1.0e-03 and 5.0e-01, the offset reached 1.00 (mass, PK-SAC seed 100; "
            "median |offset| 0.50)") in text
    assert "fit-region-quarter: the multiplier ended between 2.0e+00 and 2.0e+00, the offset reached -2.00 (mass, PK-TD3 seed 102" in text
