"""Where `make reproduce`'s time goes: the wall times recorded in the stored runs' JSONs, summed per
environment and algorithm, and the share of the PK runs. Usage::

    python benchmarks/reproduce_budget.py

prints the table (seconds of one core; with 2 workers the wall time is about half the total) and
writes benchmarks/results/reproduce_budget.csv. The runs were recorded at different commits and
partly on a shared machine (``data/README.md``), so this apportions the budget; it does not time HEAD.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from pkpaper.experiments import DATA, runs_folder

RESULTS = Path(__file__).resolve().parent / "results" / "reproduce_budget.csv"


def main() -> None:
    rows = []
    for path in sorted(runs_folder(DATA).glob("*/*/seed*.json")):
        record = json.loads(path.read_text())
        # the run's folder is its Job.name: the algorithm, or <algo>-<variant> (e.g. pk-sac-paper)
        rows.append({"env": record["job"]["env_id"], "algo": path.parent.name, "steps": record["job"]["steps"],
                     "wall_s": record["wall_time_s"], "commit": record["commit"][:7]})
    runs = pd.DataFrame(rows)
    table = runs.groupby(["env", "algo"]).agg(runs=("wall_s", "size"), steps=("steps", "first"),
                                              wall_s=("wall_s", "sum"), commit=("commit", "first")).reset_index()
    table["share"] = table["wall_s"] / table["wall_s"].sum()
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.3f")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    pk = table["algo"].str.startswith("pk-")
    print(f"\ntotal {table['wall_s'].sum():.0f} s of one core (≈ {table['wall_s'].sum() / 2 / 60:.0f} min on 2 workers); "
          f"PK runs {table.loc[pk, 'wall_s'].sum():.0f} s ({table.loc[pk, 'share'].sum():.0%})")


if __name__ == "__main__":
    main()
