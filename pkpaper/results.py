"""Reading finished experiments back: learning curves, steps to a threshold, tables on disk.

The notebooks call these helpers and draw; nothing here trains.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from pkpaper.experiments import DATA, runs_folder
from pkpaper.plotting import FIGURES
from pkpaper.runner import ALGORITHMS, Job, load_log

VARIANT_LABELS = {"paper": "as printed"}
"""Display names of job variants (others are shown as they are named)."""


def label(name: str) -> str:
    """Display name of a run's :attr:`~pkpaper.runner.Job.name`: ``pk-sac`` → ``PK-SAC``, ``pg`` → ``PG``,
    ``pk-sac-paper`` → ``PK-SAC (as printed)``."""
    for algo in sorted(ALGORITHMS, key=len, reverse=True):
        if name == algo:
            return algo.upper()
        if name.startswith(algo + "-"):
            variant = name.removeprefix(algo + "-")
            return f"{algo.upper()} ({VARIANT_LABELS.get(variant, variant)})"
    raise ValueError(f"{name!r} is not an algorithm of pkpaper.runner.ALGORITHMS, with or without a variant")


def load_runs(jobs: list[Job], out: Path = DATA) -> pd.DataFrame:
    """The logs of `jobs` stacked into one tidy frame; a missing run raises FileNotFoundError naming it."""
    return pd.concat([load_log(job, runs_folder(out)) for job in jobs], ignore_index=True)


def load_table(name: str, out: Path = DATA) -> pd.DataFrame:
    path = Path(out) / name
    if not path.exists():
        raise FileNotFoundError(f"missing result {path}: run `make reproduce` (or python -m pkpaper reproduce)")
    return pd.read_csv(path)


def iqm(values, confidence: float = 0.95, resamples: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """Interquartile mean of `values` (one per seed) and its `confidence` bootstrap interval.

    The conventions of Agarwal et al. (NeurIPS 2021) for few seeds: the IQM (``scipy.stats.trim_mean``
    with 25 % cut at each end) and a percentile bootstrap over seeds (``scipy.stats.bootstrap``);
    with one task the stratified bootstrap is the plain one. Seeded, so a table is reproducible.
    Returns (iqm, low, high); with one value the interval is that value.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise ValueError(f"iqm needs finite values, got {values.tolist()}")
    point = float(stats.trim_mean(values, 0.25))
    if values.size == 1 or np.all(values == values[0]):
        return point, point, point
    interval = stats.bootstrap((values,), lambda v, axis: stats.trim_mean(v, 0.25, axis=axis), n_resamples=resamples,
                               confidence_level=confidence, method="percentile", rng=np.random.default_rng(seed))
    return point, float(interval.confidence_interval.low), float(interval.confidence_interval.high)


def eval_curves(logs: pd.DataFrame) -> pd.DataFrame:
    """Per algorithm and evaluation step: mean, std (over seeds, ddof 0) and number of seeds."""
    evals = logs[logs["kind"] == "eval"]
    return (evals.groupby(["algo", "step"])["return"].agg(mean="mean", std=lambda r: r.std(ddof=0), seeds="count")
            .reset_index())


def iqm_curves(logs: pd.DataFrame, column: str = "return") -> pd.DataFrame:
    """Per algorithm and evaluation step: the IQM of `column` over seeds with its 95 % bootstrap
    interval (:func:`iqm`) and the number of seeds; columns algo, step, iqm, low, high, seeds."""
    evals = logs[logs["kind"] == "eval"]
    rows = [{"algo": algo, "step": step, **dict(zip(("iqm", "low", "high"), iqm(group[column]))), "seeds": len(group)}
            for (algo, step), group in evals.groupby(["algo", "step"])]
    return pd.DataFrame(rows)


def steps_to_threshold(logs: pd.DataFrame, threshold: float) -> pd.DataFrame:
    """Per run: the first evaluation step whose return reaches `threshold` (NaN if none does), and
    the first (step 0) and last evaluation returns."""
    evals = logs[logs["kind"] == "eval"].sort_values("step")
    rows = []
    for (algo, seed), run in evals.groupby(["algo", "seed"]):
        reached = run.loc[run["return"] >= threshold, "step"]
        rows.append({"algo": algo, "seed": seed, "steps": float(reached.iloc[0]) if len(reached) else np.nan,
                     "budget": int(run["step"].max()), "first_return": run["return"].iloc[0],
                     "final_return": run["return"].iloc[-1]})
    return pd.DataFrame(rows)


def summarise_steps(per_run: pd.DataFrame) -> pd.DataFrame:
    """Per algorithm: mean and std of steps-to-threshold over the seeds that reached it, how many
    did, the budget, and the mean first and final evaluation returns."""
    table = per_run.groupby("algo").agg(
        reached=("steps", lambda s: int(s.notna().sum())), seeds=("seed", "count"),
        steps_mean=("steps", "mean"), steps_std=("steps", lambda s: s.std(ddof=0)), budget=("budget", "max"),
        first_return=("first_return", "mean"), final_return=("final_return", "mean"))
    return table.reset_index()


def write_table(table: pd.DataFrame, name: str, float_format: str = "%.2f") -> list[Path]:
    """Write `table` as figures/<name>.csv and figures/<name>.tex."""
    FIGURES.mkdir(parents=True, exist_ok=True)
    paths = [FIGURES / f"{name}.csv", FIGURES / f"{name}.tex"]
    table.to_csv(paths[0], float_format=float_format)
    paths[1].write_text(table.to_latex(float_format=lambda x: float_format % x, na_rep="--"))
    return paths
