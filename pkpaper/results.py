"""Reading finished experiments back and writing the notebooks' tables: file I/O only.

Statistics over the frames read here live in :mod:`pkpaper.stats`; the claims computed from them
in :mod:`pkpaper.claims`. Nothing here trains.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pkpaper.paths import DATA, FIGURES, runs_folder
from pkpaper.runner import Job, load_log


def load_runs(jobs: list[Job], out: Path = DATA) -> pd.DataFrame:
    """The logs of `jobs` stacked into one tidy frame (columns of :func:`~pkpaper.runner.load_log`);
    a missing run raises FileNotFoundError naming it."""
    return pd.concat([load_log(job, runs_folder(out)) for job in jobs], ignore_index=True)


def load_table(name: str, out: Path = DATA) -> pd.DataFrame:
    """The stored summary `name` (e.g. ``"idp_lqr.csv"``) under `out`; a missing one raises
    FileNotFoundError saying which command writes it."""
    path = Path(out) / name
    if not path.exists():
        raise FileNotFoundError(f"missing result {path}: run `make reproduce` (or python -m pkpaper reproduce)")
    return pd.read_csv(path)


def write_table(table: pd.DataFrame, name: str, float_format: str = "%.2f") -> list[Path]:
    """Write `table` as figures/<name>.csv and figures/<name>.tex."""
    FIGURES.mkdir(parents=True, exist_ok=True)
    paths = [FIGURES / f"{name}.csv", FIGURES / f"{name}.tex"]
    table.to_csv(paths[0], float_format=float_format)
    paths[1].write_text(table.to_latex(float_format=lambda x: float_format % x, na_rep="--"))
    return paths
