"""pkpaper.stats against hand-computed values and SciPy."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from pkpaper.stats import (balance_rate, first_step_reaching, improvement, improvement_interval, iqm, iqm_curves, iqm_interval,
                           steps_to_threshold, total_variation)


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm([1, 2, 3, 4, 100, -100, 5, 6]) == pytest.approx(np.mean([1, 2, 3, 4]) + 1.0)  # middle four: 2, 3, 4, 5
    assert iqm([3.0]) == 3.0
    with pytest.raises(ValueError, match="finite"):
        iqm([1.0, np.nan])
    with pytest.raises(ValueError, match="finite"):
        iqm([])


def test_iqm_interval_is_scipys_percentile_bootstrap_for_one_task():
    values = np.array([10.0, 12.0, 15.0, 9.0, 30.0])
    point, low, high = iqm_interval(values, resamples=500, seed=3)
    reference = scipy_stats.bootstrap((values,), lambda v, axis: scipy_stats.trim_mean(v, 0.25, axis=axis),
                                      n_resamples=500, method="percentile", rng=np.random.default_rng(3))
    assert point == pytest.approx(scipy_stats.trim_mean(values, 0.25))
    assert (low, high) == (reference.confidence_interval.low, reference.confidence_interval.high)
    assert low <= point <= high
    assert iqm_interval([2.0, 2.0, 2.0]) == (2.0, 2.0, 2.0)


def test_stratified_bootstrap_resamples_within_each_task():
    # two tasks on very different scales: a stratified resample always holds two runs of each
    easy, hard = np.array([100.0, 101.0]), np.array([0.0, 1.0])
    point, low, high = iqm_interval(easy, hard, resamples=400, seed=0)
    assert point == pytest.approx(scipy_stats.trim_mean(np.r_[easy, hard], 0.25))  # 1 and 100 → 50.5
    # every stratified resample has the two middle values 1|0 and 100|101, so the IQM stays in [50, 51]
    assert 50.0 <= low <= high <= 51.0
    with pytest.raises(ValueError, match="two runs in every stratum"):
        iqm_interval(easy, np.array([5.0]))


def test_steps_to_threshold_by_hand():
    assert first_step_reaching([0, 500, 1000], [10, 480, 500], 475) == 500.0
    assert first_step_reaching([1000, 0, 500], [500, 10, 480], 475) == 500.0  # order by step
    assert np.isnan(first_step_reaching([0, 500], [1, 2], 475))
    logs = pd.DataFrame({"algo": ["a"] * 6 + ["b"] * 3, "seed": [0, 0, 0, 1, 1, 1, 0, 0, 0], "kind": "eval",
                         "step": [0, 500, 1000] * 3, "return": [10, 480, 500, 10, 100, 476, 5, 6, 7]})
    per_run = steps_to_threshold(logs, 475)
    assert per_run["steps"].tolist()[:2] == [500.0, 1000.0] and np.isnan(per_run["steps"].iloc[2])
    assert per_run["final_return"].tolist() == [500, 476, 7] and per_run["budget"].tolist() == [1000] * 3


def test_iqm_curves_per_step():
    logs = pd.DataFrame({"algo": "a", "kind": ["eval"] * 4 + ["train"], "step": [0, 0, 10, 10, 10],
                         "seed": [0, 1, 0, 1, 1], "return": [1.0, 3.0, 5.0, 5.0, 99.0]})
    curves = iqm_curves(logs).set_index("step")
    assert curves.loc[0, "iqm"] == 2.0 and curves.loc[10, "iqm"] == 5.0 and curves.loc[10, "seeds"] == 2


def test_improvement_total_variation_and_balance_rate():
    assert improvement(75.0, 100.0) == 25.0
    assert improvement(120.0, 100.0) == pytest.approx(-20.0)
    with pytest.raises(ValueError, match="non-zero baseline"):
        improvement(1.0, 0.0)
    assert total_variation([0.0, 1.0, -1.0, -1.0]) == 3.0
    assert total_variation([2.0]) == 0.0
    with pytest.raises(ValueError, match="1-d"):
        total_variation(np.zeros((2, 2)))
    assert balance_rate([1000, 15, 1000, 999], 1000) == 0.5
    with pytest.raises(ValueError, match="at least one"):
        balance_rate([], 1000)


def test_improvement_interval_lies_within_the_improvements_that_resampled_means_can_give():
    # each resample's means lie in [50, 60] and [100, 120], so its improvement in [100·40/100, 100·70/120]
    point, low, high = improvement_interval([50.0, 60.0], [100.0, 120.0])
    assert point == pytest.approx(100 * (110 - 55) / 110)
    assert 40.0 <= low <= point <= high <= 100 * 70 / 120
    assert low < point < high


def test_improvement_interval_spans_zero_where_the_seeds_overlap_and_is_a_point_where_none_vary():
    _, low, high = improvement_interval([60.0, 220.0, 80.0, 210.0, 65.0], [190.0, 155.0, 90.0, 360.0, 150.0])
    assert low < 0 < high
    assert improvement_interval([50.0, 50.0], [100.0, 100.0]) == (50.0, 50.0, 50.0)
    with pytest.raises(ValueError, match="two seeds"):
        improvement_interval([50.0], [100.0, 90.0])
    with pytest.raises(ValueError, match="improvement_interval"):
        improvement_interval([50.0, np.nan], [100.0, 90.0])
