"""``benchmarks/reproduce_budget.py``: its pool replay against a step-by-step simulation of a process pool,
and its "free PK module" bound against the profile it reads."""

import importlib.util
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from pkpaper.paths import ROOT

spec = importlib.util.spec_from_file_location("reproduce_budget", ROOT / "benchmarks" / "reproduce_budget.py")
reproduce_budget = importlib.util.module_from_spec(spec)
spec.loader.exec_module(reproduce_budget)


def simulated_pool(durations: list[float], workers: int, tick: float = 0.5) -> float:
    """A pool advanced in ticks: each idle worker takes the next job in order; the time the last job ends."""
    remaining, queue, clock = [0.0] * workers, list(durations), 0.0
    while queue or any(r > 0 for r in remaining):
        for worker in range(workers):
            if remaining[worker] <= 0 and queue:
                remaining[worker] = queue.pop(0)
        clock += tick
        remaining = [r - tick for r in remaining]
    return clock


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_replay_matches_a_simulated_pool(workers):
    rng = np.random.default_rng(0)
    for _ in range(50):
        durations = list(rng.integers(1, 9, size=rng.integers(1, 7)) * 0.5)  # multiples of the tick: exact
        assert reproduce_budget.replay(durations, workers) == pytest.approx(simulated_pool(durations, workers))


def test_free_pk_divides_only_profiled_pk_runs_by_their_profiled_ratio():
    profile = pd.DataFrame({"env": ["cart", "cart", "cart", "pole", "pole"],
                            "variant": ["sac", "pk-sac", "pk-sac-paper", "td3", "pk-td3"],
                            "time_per_step_vs_base": [1.0, 1.25, 1.5, 1.0, 2.0]})
    ratios = reproduce_budget.pk_cost_ratios(profile)
    assert ratios == {("cart", "pk-sac"): 1.25, ("pole", "pk-td3"): 2.0}  # the recipe's rows, named as the algorithm
    jobs = [SimpleNamespace(env_id="cart", algo="pk-sac", is_pk=True),    # profiled: divided
            SimpleNamespace(env_id="cart", algo="sac", is_pk=False),      # no PK module: kept
            SimpleNamespace(env_id="mecanum", algo="pk-sac", is_pk=True),  # not profiled: kept
            SimpleNamespace(env_id="pole", algo="pk-td3", is_pk=True)]
    runs = pd.DataFrame({"wall_s": [100.0, 80.0, 60.0, 40.0]})
    assert reproduce_budget.free_pk_wall_times(jobs, runs, ratios) == [80.0, 80.0, 60.0, 20.0]
