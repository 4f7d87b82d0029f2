"""The claims layer: the generated results and performance pages are what the stored data gives
(regenerated and compared with the committed files), and its tables compute what they say on
hand-made inputs."""

import numpy as np
import pandas as pd
import pytest

from pkpaper import claims, performance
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
