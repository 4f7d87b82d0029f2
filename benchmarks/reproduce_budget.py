"""Where the time of `make reproduce` and of each study goes, from the wall times recorded in the
stored runs' JSONs. Usage::

    python benchmarks/reproduce_budget.py [--workers 2]

For each suite (``make reproduce``: the paper's artifacts; then each study of ``make studies``) it
sums the recorded wall times per environment and algorithm (a study: only the runs that ``make
reproduce`` does not train already), and replays the suite's process pool:
the jobs in the order :func:`pkpaper.experiments.reproduce` submits them (longest estimate first),
each started on the first worker to become free, taking its recorded time. That gives the wall
time of one invocation from scratch on `workers` cores, as far as the recorded times are those of
a pool of that size (the sweeps that stored them ran 2 workers, partly beside other work:
``data/README.md``). It is a replay of stored timings, recorded at different commits, not a timing
of HEAD. Writes benchmarks/results/reproduce_budget.csv (one row per suite, environment and
algorithm) and prints the per-suite totals.
"""

from __future__ import annotations

import argparse
import heapq
import json
from pathlib import Path

import pandas as pd

from pkpaper.experiments import DATA, EXPERIMENTS, STUDIES, runs_folder, sweep_order

RESULTS = Path(__file__).resolve().parent / "results" / "reproduce_budget.csv"


def suites() -> dict[str, list]:
    """Suite name → its unique jobs, in the order the sweep submits them; a study's are those that
    ``make reproduce`` does not train already (its shared runs are stored with the paper's)."""
    artifacts = sweep_order(EXPERIMENTS)
    return {"make reproduce": artifacts,
            **{study: [job for job in sweep_order((study,)) if job not in artifacts] for study in STUDIES}}


def replay(wall_times: list[float], workers: int) -> float:
    """Wall time of running jobs of these durations, in this order, on a pool of `workers`."""
    free_at = [0.0] * workers
    for duration in wall_times:
        heapq.heappush(free_at, heapq.heappop(free_at) + duration)
    return max(free_at)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    rows, totals = [], []
    for suite, jobs in suites().items():
        timed = []
        for job in jobs:
            path = job.stem(runs_folder(DATA)).with_suffix(".json")
            if not path.exists():
                continue
            record = json.loads(path.read_text())
            timed.append({"suite": suite, "env": job.env_id, "algo": job.name, "steps": job.steps,
                          "wall_s": record["wall_time_s"], "commit": record["commit"][:7]})
        runs = pd.DataFrame(timed)
        rows.append(runs.groupby(["suite", "env", "algo"], sort=False).agg(
            runs=("wall_s", "size"), steps=("steps", "first"), wall_s=("wall_s", "sum"),
            commit=("commit", "first")).reset_index())
        complete = len(timed) == len(jobs)
        totals.append({"suite": suite, "runs": len(jobs), "stored": len(timed), "core_s": runs["wall_s"].sum(),
                       f"replayed_wall_s_{args.workers}_workers": replay(list(runs["wall_s"]), args.workers)
                       if complete else float("nan")})
    table = pd.concat(rows, ignore_index=True)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.3f")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    summary = pd.DataFrame(totals)
    print()
    print(summary.to_string(index=False, float_format=lambda x: f"{x:.0f}"))
    for row in totals:
        wall = row[f"replayed_wall_s_{args.workers}_workers"]
        if row["stored"] < row["runs"]:
            print(f"{row['suite']}: {row['runs'] - row['stored']} of {row['runs']} runs not stored, no replay")
        else:
            hours, minutes = divmod(round(wall / 60), 60)
            print(f"{row['suite']}: {row['core_s']:.0f} s of one core, one invocation on {args.workers} workers "
                  f"≈ {hours} h {minutes:02d} min (replayed)")


if __name__ == "__main__":
    main()
