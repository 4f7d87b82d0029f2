"""Statistics over seeds and runs: arrays and frames in, numbers out, no file I/O.

The aggregate conventions follow Agarwal et al., "Deep RL at the edge of the statistical precipice"
(NeurIPS 2021, the ``rliable`` library's ``metrics.py``): the interquartile mean (IQM) over runs and
a percentile bootstrap over runs, stratified by task when several tasks are pooled.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

TRIM = 0.25
"""Share cut from each end for the interquartile mean."""


def iqm(values) -> float:
    """Interquartile mean of `values`: the mean of the middle 50 % (``scipy.stats.trim_mean``, 25 %
    cut at each end). Raises ValueError for an empty or non-finite input."""
    values = _finite(values, "iqm")
    return float(stats.trim_mean(values, TRIM))


def iqm_interval(*strata, confidence: float = 0.95, resamples: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """IQM of the pooled `strata` (one array of per-run scores per task) and its stratified
    percentile bootstrap interval: each resample draws runs with replacement within every stratum
    (``scipy.stats.bootstrap`` resamples each sample independently), then pools them.

    Returns ``(iqm, low, high)``; when every score is equal (or there is one score) the interval is
    that point. Seeded by `seed`, so a table is reproducible.
    """
    if not strata:
        raise ValueError("iqm_interval needs at least one array of scores")
    strata = tuple(_finite(s, "iqm_interval") for s in strata)
    pooled = np.concatenate(strata)
    point = float(stats.trim_mean(pooled, TRIM))
    if pooled.size == 1 or np.all(pooled == pooled[0]):
        return point, point, point
    if any(s.size < 2 for s in strata):
        raise ValueError("a stratified bootstrap needs at least two runs in every stratum")

    def statistic(*samples, axis):
        return stats.trim_mean(np.concatenate(samples, axis=axis), TRIM, axis=axis)

    interval = stats.bootstrap(strata, statistic, n_resamples=resamples, confidence_level=confidence,
                               method="percentile", rng=np.random.default_rng(seed))
    return point, float(interval.confidence_interval.low), float(interval.confidence_interval.high)


def iqm_curves(logs: pd.DataFrame, column: str = "return", by: str = "algo") -> pd.DataFrame:
    """Per `by` value and evaluation step of a tidy log (``kind == "eval"`` rows): the IQM of
    `column` over seeds with its 95 % interval (:func:`iqm_interval`) and the number of seeds;
    columns `by`, step, iqm, low, high, seeds."""
    evals = logs[logs["kind"] == "eval"]
    rows = [{by: key, "step": step, **dict(zip(("iqm", "low", "high"), iqm_interval(group[column]))),
             "seeds": len(group)} for (key, step), group in evals.groupby([by, "step"])]
    return pd.DataFrame(rows)


def first_step_reaching(steps, values, threshold: float) -> float:
    """The first of `steps` (in order) whose value reaches `threshold`; NaN if none does."""
    steps, values = np.asarray(steps, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if steps.shape != values.shape:
        raise ValueError(f"steps and values differ in shape: {steps.shape} vs {values.shape}")
    order = np.argsort(steps, kind="stable")
    reached = np.flatnonzero(values[order] >= threshold)
    return float(steps[order][reached[0]]) if reached.size else float("nan")


def steps_to_threshold(logs: pd.DataFrame, threshold: float, by: str = "algo") -> pd.DataFrame:
    """Per run (`by`, seed) of a tidy log: the first evaluation step whose return reaches
    `threshold` (NaN if none), the budget (last evaluation step), and the first (step 0) and last
    evaluation returns."""
    evals = logs[logs["kind"] == "eval"].sort_values("step")
    rows = [{by: key, "seed": seed, "steps": first_step_reaching(run["step"], run["return"], threshold),
             "budget": int(run["step"].max()), "first_return": float(run["return"].iloc[0]),
             "final_return": float(run["return"].iloc[-1])}
            for (key, seed), run in evals.groupby([by, "seed"])]
    return pd.DataFrame(rows)


def improvement(cost, baseline_cost) -> float:
    """How much lower `cost` is than `baseline_cost`, in percent of the baseline:
    100 · (baseline − cost) / baseline (costs: lower is better)."""
    cost, baseline_cost = float(cost), float(baseline_cost)
    if baseline_cost == 0 or not np.isfinite(baseline_cost):
        raise ValueError(f"improvement needs a finite, non-zero baseline cost, got {baseline_cost}")
    return 100.0 * (baseline_cost - cost) / baseline_cost


def improvement_interval(cost, baseline_cost, confidence: float = 0.95, resamples: int = 2000,
                         seed: int = 0) -> tuple[float, float, float]:
    """:func:`improvement` of the mean of `cost` over the mean of `baseline_cost` (one score per seed of each agent)
    and its percentile bootstrap interval, each agent's seeds resampled apart (``scipy.stats.bootstrap`` with two
    independent samples, as :func:`iqm_interval` stratifies).

    Returns ``(improvement, low, high)`` in percent; seeded by `seed`."""
    cost, baseline_cost = _finite(cost, "improvement_interval"), _finite(baseline_cost, "improvement_interval")
    if cost.size < 2 or baseline_cost.size < 2:
        raise ValueError("improvement_interval needs at least two seeds of each agent")
    point = improvement(cost.mean(), baseline_cost.mean())
    if np.all(cost == cost[0]) and np.all(baseline_cost == baseline_cost[0]):
        return point, point, point

    def statistic(ours, baseline, axis):
        base = baseline.mean(axis=axis)
        return 100.0 * (base - ours.mean(axis=axis)) / base

    interval = stats.bootstrap((cost, baseline_cost), statistic, n_resamples=resamples, confidence_level=confidence,
                               method="percentile", rng=np.random.default_rng(seed))
    return point, float(interval.confidence_interval.low), float(interval.confidence_interval.high)


def total_variation(signal) -> float:
    """Σ |a_{t+1} − a_t| of a 1-d signal (0 for fewer than two samples)."""
    signal = np.asarray(signal, dtype=np.float64)
    if signal.ndim != 1:
        raise ValueError(f"total_variation takes a 1-d signal, got shape {signal.shape}")
    return float(np.abs(np.diff(signal)).sum())


def balance_rate(lengths, horizon: int) -> float:
    """The share of episodes that lasted the whole `horizon` (the pendulums' balance rate)."""
    lengths = np.asarray(lengths)
    if lengths.size == 0:
        raise ValueError("balance_rate needs at least one episode length")
    if horizon < 1:
        raise ValueError(f"horizon must be positive, got {horizon}")
    return float(np.mean(lengths >= horizon))


def _finite(values, who: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise ValueError(f"{who} needs finite values, got {values.tolist()}")
    return values


