"""The claims layer: the generated results and performance pages are what the stored data gives
(regenerated and compared with the committed files), and its tables compute what they say on
hand-made inputs."""

import numpy as np
import pandas as pd
import pytest

from pkpaper import claims, performance
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.paths import DOCS


def test_results_page_is_what_data_gives():
    assert (DOCS / "results.md").read_text() == claims.render_results(), \
        "docs/results.md is stale: run `python -m pkpaper docs` (make figures)"


def test_performance_page_is_what_the_benchmarks_give():
    assert (DOCS / "performance.md").read_text() == performance.render_performance(), \
        "docs/performance.md is stale: run `python -m pkpaper docs` (make figures)"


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


def test_mecanum_improvement_and_variation_by_hand():
    episodes = pd.DataFrame({"policy": ["lqr", "sac", "sac", "pk-sac", "pk-sac", "pk-sac-paper"] * 2,
                             "seed": [None, 0, 1, 0, 1, 0] * 2, "start": ["upper"] * 6 + ["lower"] * 6,
                             "cost": [50, 100, 100, 60, 80, 90, 40, 80, 120, 50, 50, 99]})
    costs = claims.mecanum_costs(episodes)
    table = claims.mecanum_table(costs)
    assert table.loc["upper", "improvement (ours with the recipe)"] == "30.0 %"  # 70 against 100
    assert table.loc["lower", "improvement (ours with the recipe)"] == "50.0 %"  # 50 against 100
    assert table.loc["upper", "improvement (paper)"] == "27.3 %" and table.loc["lower", "improvement (paper)"] == "39.9 %"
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
