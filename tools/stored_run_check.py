"""Does each stored run still come out of the current code? For seed 0 of every (environment, run
name) of the paper's artifacts (or of the experiments named, e.g. a study), retrain the first few evaluations at HEAD on this machine (one torch
thread, as the sweeps run) and compare the evaluation returns with the stored log, bit for bit.
Usage::

    python tools/stored_run_check.py [--experiments NAME ...] [--seeds 0 1] [--runs ENV:NAME ...] [--data DIR] [--out CSV]

writes tools/results/stored_run_check.csv (or `--out`): per run, its recorded commit and processor (runs
from before processors were recorded say so) beside this machine's, the steps rerun,
whether the evaluations are identical, and the rerun's evaluation returns. A mismatch means the stored run
was made by code (or on a machine) whose floating-point path differs from HEAD's on this machine: it is
rerun, not kept. Run from a worktree of the stored run's own commit (``PYTHONPATH=<worktree>``, ``--data``
this checkout's ``data/``), it tells the two apart: where only the machine differs, that commit reruns to
the same returns as HEAD.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from pkpaper.experiments import EXPERIMENTS, STUDIES, sweep_order
from pkpaper.paths import DATA, runs_folder
from pkpaper.runner import run

try:
    from pkpaper.runner import cpu
except ImportError:  # run from a worktree of a commit older than the processor's record (see the docstring)
    from platform import processor as cpu

RESULTS = Path(__file__).resolve().parent / "results" / "stored_run_check.csv"


def prefix_steps(job) -> int:
    """Two evaluations past the first updates: off-policy agents update from step 1 000 on, the
    policy-gradient ones once per 4 000-step epoch."""
    return 8000 if job.base_algo in ("pg", "ppo") else max(2500, 2 * job.eval_every)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS), choices=EXPERIMENTS + STUDIES,
                        help="whose runs (default: the paper's artifacts)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--runs", nargs="+", metavar="ENV:NAME", help="only these runs (default: every run)")
    parser.add_argument("--data", type=Path, default=DATA, help="the data folder whose stored runs are compared")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    jobs = [job for job in sweep_order(args.experiments)
            if job.seed in args.seeds and (args.runs is None or f"{job.env_id}:{job.name}" in args.runs)]
    unknown = set(args.runs or ()) - {f"{job.env_id}:{job.name}" for job in jobs}
    if unknown:
        raise SystemExit(f"no run of {args.experiments} with --seeds {args.seeds} is named {sorted(unknown)}")
    if not jobs:
        raise SystemExit(f"no run of {args.experiments} has --seeds {args.seeds}")
    rows, scratch, this_cpu = [], Path(tempfile.mkdtemp()), cpu()
    for job in tqdm(jobs, desc="stored runs"):
        short = replace(job, steps=prefix_steps(job))
        rerun = pd.read_csv(run(short, scratch, progress=False)).query("kind == 'eval'")["return"].to_numpy()
        stem = job.stem(runs_folder(args.data))
        stored = pd.read_csv(stem.with_suffix(".csv")).query("kind == 'eval'")["return"].to_numpy()[:len(rerun)]
        record = json.loads(stem.with_suffix(".json").read_text())
        rows.append({"env": job.env_id, "run": job.name, "seed": job.seed, "commit": record["commit"][:7],
                     "stored_cpu": record.get("cpu", "not recorded"), "this_cpu": this_cpu,
                     "steps_rerun": short.steps, "evaluations": len(rerun),
                     "identical": bool(np.array_equal(rerun, stored)),
                     "max_abs_difference": float(np.max(np.abs(rerun - stored))),
                     "rerun_returns": " ".join(map(repr, rerun.tolist()))})
    table = pd.DataFrame(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False, float_format="%.6g")
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
