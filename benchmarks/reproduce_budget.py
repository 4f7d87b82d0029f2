"""Where the time of `make reproduce` and of each study goes, from the wall times recorded in the
stored runs' JSONs. Usage::

    python benchmarks/reproduce_budget.py [--workers 2] [--data data] [--out benchmarks/results]

For each suite (``make reproduce``: the paper's artifacts; then each study of ``make studies``) it
sums the recorded wall times per environment and algorithm (a study: only the runs that ``make
reproduce`` does not train already), and replays the suite's process pool:
the jobs in the order :func:`pkpaper.experiments.reproduce` submits them (longest estimate first),
each started on the first worker to become free, taking its recorded time. That gives the wall
time of one invocation from scratch on `workers` cores, as far as the recorded times are those of
a pool of that size (the sweeps that stored them ran 2 workers, partly beside other work:
``data/README.md``). It is a replay of stored timings, recorded at different commits, not a timing
of HEAD. A second replay estimates what a free PK module would give: every PK run's recorded
time divided by its PK module's cost, the PK agent's time per training step over its base algorithm's as
``benchmarks/step_profile.py`` measures them, interleaved in one process
(``benchmarks/results/step_profile.csv``). It is an estimate, not a bound: the whole run, evaluation included,
is divided by a ratio of training steps, and in a fixed order shorter jobs can end a pool later. The profile
covers PK-SAC and PK-TD3 on CartPole and the double pendulum; the other PK runs keep their recorded times. (Per-step rates of different stored runs are no measure of that cost:
their budgets, warm-ups and evaluations differ.) Writes
reproduce_budget.csv (one row per suite, environment and algorithm) and reproduce_budget_totals.csv (one
row per suite: core-seconds, both replays) into ``--out`` (default benchmarks/results, which
``docs/performance.md`` shows), from the runs under ``--data`` (default data/, the stored runs; another
output folder of ``python -m pkpaper reproduce --out`` replays that invocation's own runs).
"""

from __future__ import annotations

import argparse
import heapq
import json
from pathlib import Path

import pandas as pd

from pkpaper.experiments import EXPERIMENTS, STUDIES, sweep_order
from pkpaper.paths import DATA, runs_folder

RESULTS_FOLDER = Path(__file__).resolve().parent / "results"
PROFILE = RESULTS_FOLDER / "step_profile.csv"


def suites() -> dict[str, list]:
    """Suite name → its unique jobs, in the order the sweep submits them; a study's are those that
    ``make reproduce`` does not train already (its shared runs are stored with the paper's); a study
    that trains nothing is left out."""
    artifacts = sweep_order(EXPERIMENTS)
    studies = {study: [job for job in sweep_order((study,)) if job not in artifacts] for study in STUDIES}
    return {"make reproduce": artifacts, **{study: jobs for study, jobs in studies.items() if jobs}}


def clock(seconds: float) -> str:
    hours, minutes = divmod(round(seconds / 60), 60)
    return f"{hours} h {minutes:02d} min"


def replay(wall_times: list[float], workers: int) -> float:
    """Wall time of running jobs of these durations, in this order, on a pool of `workers`."""
    free_at = [0.0] * workers
    for duration in wall_times:
        heapq.heappush(free_at, heapq.heappop(free_at) + duration)
    return max(free_at)


def pk_cost_ratios(profile: pd.DataFrame) -> dict[tuple[str, str], float]:
    """(environment, PK algorithm) → its time per training step over its base algorithm's, from
    ``step_profile.py``'s table (`profile`): the rows of the recipe's variant, named as the algorithm (``pk-sac``
    beside ``sac``)."""
    pk = profile[profile["variant"].isin("pk-" + profile["variant"])]
    return {(env, variant): ratio for env, variant, ratio in zip(pk["env"], pk["variant"], pk["time_per_step_vs_base"])}


def free_pk_wall_times(jobs: list, runs: pd.DataFrame, ratios: dict[tuple[str, str], float]) -> list[float]:
    """The recorded wall times, each PK run's divided by its PK module's cost (`ratios`, from
    :func:`pk_cost_ratios`; a PK run whose cost is not profiled keeps its own)."""
    return [wall / ratios.get((job.env_id, job.algo), 1.0) if job.is_pk else wall
            for job, wall in zip(jobs, runs["wall_s"])]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--data", type=Path, default=DATA, help="output folder whose runs/ to replay (default data/)")
    parser.add_argument("--out", type=Path, default=RESULTS_FOLDER, help="folder for the two CSVs")
    args = parser.parse_args()
    if not runs_folder(args.data).is_dir():
        raise SystemExit(f"no runs folder {runs_folder(args.data)}: --data must be an output folder of "
                         "`python -m pkpaper reproduce --out`")
    stored = {}
    for suite, jobs in suites().items():
        records = [(job, json.loads(path.read_text())) for job in jobs
                   if (path := job.stem(runs_folder(args.data)).with_suffix(".json")).exists()]
        runs = pd.DataFrame([{"suite": suite, "env": job.env_id, "algo": job.name, "steps": job.steps,
                              "wall_s": record["wall_time_s"], "commit": record["commit"][:7]} for job, record in records],
                            columns=["suite", "env", "algo", "steps", "wall_s", "commit"])  # a suite with none stored: no rows
        stored[suite] = (jobs, [job for job, _ in records], runs)
    ratios = pk_cost_ratios(pd.read_csv(PROFILE))
    rows, totals = [], []
    for suite, (jobs, stored_jobs, runs) in stored.items():
        rows.append(runs.groupby(["suite", "env", "algo"], sort=False).agg(
            runs=("wall_s", "size"), steps=("steps", "first"), wall_s=("wall_s", "sum"),
            commit=("commit", "first")).reset_index())
        complete = len(stored_jobs) == len(jobs)
        nan = float("nan")
        totals.append({"suite": suite, "runs": len(jobs), "stored": len(stored_jobs), "core_s": runs["wall_s"].sum(),
                       f"replayed_wall_s_{args.workers}_workers":
                           replay(list(runs["wall_s"]), args.workers) if complete else nan,
                       f"free_pk_wall_s_{args.workers}_workers":
                           replay(free_pk_wall_times(stored_jobs, runs, ratios), args.workers) if complete else nan})
    table = pd.concat(rows, ignore_index=True)
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "reproduce_budget.csv", index=False, float_format="%.3f")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    summary = pd.DataFrame(totals)
    summary.to_csv(args.out / "reproduce_budget_totals.csv", index=False, float_format="%.1f")
    print()
    print(summary.to_string(index=False, float_format=lambda x: f"{x:.0f}"))
    for row in totals:
        wall = row[f"replayed_wall_s_{args.workers}_workers"]
        if row["stored"] < row["runs"]:
            print(f"{row['suite']}: {row['runs'] - row['stored']} of {row['runs']} runs not stored, no replay")
        else:
            print(f"{row['suite']}: {row['core_s']:.0f} s of one core, one invocation on {args.workers} workers "
                  f"≈ {clock(wall)} (replayed), {clock(row[f'free_pk_wall_s_{args.workers}_workers'])} if the PK "
                  "module cost nothing")


if __name__ == "__main__":
    main()
