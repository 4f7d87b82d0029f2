"""The recipe selection rule (pkpaper.experiments.recipe_selection) on hand-made evaluation tables."""

import pandas as pd
import pytest

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.experiments import recipe_selection as selection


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
