"""Does a code change keep the results? Short runs of every PK algorithm on every task, trained at
one commit, compared with the same runs trained at another: bit for bit (the default), or within a
relative tolerance (``--rtol``) for a change that alters only the summation order, such as the
compiled DARE kernel against the NumPy core (``PKPAPER_DLQR_KERNEL=numpy`` runs the oracle).

A speed-up that keeps the floating-point path keeps every stored run valid; one that changes the
summation order does not, and every stored run it touches must be regenerated (see
``stored_run_check.py``). Training amplifies a last-digit difference from the first gradient
updates on, so a tolerance holds for the evaluations before learning has moved the policy apart and
says little after: ``compare`` prints, per run, the first step whose evaluation differs beyond it.
Usage, from the repository root::

    python tools/same_results_check.py run OUT_NEW
    git worktree add /tmp/old <old commit>
    cd /tmp/old && PYTHONPATH=/tmp/old python <its copy of this script> run OUT_OLD
    python tools/same_results_check.py compare OUT_OLD OUT_NEW

``compare`` checks every logged column but the wall time (numbers within ``--rtol``, the rest
exactly) and, bit for bit only, the saved state dicts; it prints one line per run and exits with 1
if any differs (a run that NEW lacks is listed, not counted as differing). With ``--experiments`` it
compares the runs of those experiments instead of the short runs above, e.g. a full rerun of
``make reproduce`` in another folder against the stored runs::

    python tools/same_results_check.py compare data/runs OUT/runs --experiments cartpole_curves idp_curves \
        idp_cost_table mecanum_tracking

``rerun`` trains some of those experiments' runs in full into a runs folder (``--runs`` and ``--seeds`` select
them), for example on another machine or under another BLAS kernel, for ``compare`` to set against the stored::

    OPENBLAS_CORETYPE=Haswell python tools/same_results_check.py rerun OUT --experiments idp_curves \
        --runs pkpaper/InvertedDoublePendulumQuadratic-v0:pk-sac --seeds 0
    python tools/same_results_check.py compare data/runs OUT --experiments idp_curves
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM, MECANUM
from pkpaper.experiments import sweep_order
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.runner import Job, sweep


def jobs() -> list[Job]:
    """PK-SAC and PK-TD3 with the recipe and as printed, PK-PPO and PK-PG on CartPole; PK-SAC and
    PK-TD3 on the double pendulum; PK-SAC on the Mecanum track: each past its first updates."""
    return [*(Job(CARTPOLE, algo, 0, 2000, eval_every=500) for algo in ("pk-sac", "pk-td3")),
            *(Job(CARTPOLE, algo, 0, 2000, eval_every=500, config=PAPER_AS_PRINTED, variant="paper")
              for algo in ("pk-sac", "pk-td3")),
            *(Job(CARTPOLE, algo, 0, 8000, eval_every=4000) for algo in ("pk-ppo", "pk-pg")),
            *(Job(DOUBLE_PENDULUM, algo, 0, 1500, eval_every=500) for algo in ("pk-sac", "pk-td3")),
            Job(MECANUM, "pk-sac", 0, 1200, eval_every=600)]


def equal(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(equal(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    return a == b


def first_difference(a: pd.DataFrame, b: pd.DataFrame, rtol: float) -> int | None:
    """The first step at which the logs differ beyond `rtol` (numbers) or at all (text); None if none."""
    if list(a.columns) != list(b.columns) or len(a) != len(b):
        return -1
    numeric = [c for c in a.columns if pd.api.types.is_numeric_dtype(a[c]) and c != "step"]
    close = np.isclose(a[numeric].to_numpy(float), b[numeric].to_numpy(float), rtol=rtol, atol=0.0, equal_nan=True)
    text = [c for c in a.columns if c not in numeric]
    same = close.all(axis=1) & (a[text].astype(str).to_numpy() == b[text].astype(str).to_numpy()).all(axis=1)
    return None if same.all() else int(a["step"].iloc[int(np.argmin(same))])


def compare(old: Path, new: Path, rtol: float = 0.0, runs: list[Job] | None = None) -> bool:
    """Whether every run of `runs` (default :func:`jobs`) that `new` holds is the same in the runs folders `old` and
    `new` (a run `new` has not finished, as in a rerun still under way, is listed and counted apart)."""
    counts = {"same": 0, "different": 0, "not in NEW": 0}
    for job in jobs() if runs is None else runs:
        a, b = job.stem(old), job.stem(new)
        if not b.with_suffix(".csv").exists():
            counts["not in NEW"] += 1
            print(f"{'not in NEW':>28}  {job.env_id} {job.name} seed {job.seed}")
            continue
        logs = [pd.read_csv(stem.with_suffix(".csv")).drop(columns="wall_time") for stem in (a, b)]
        step = first_difference(*logs, rtol)
        states_differ = rtol == 0.0 and not equal(*(torch.load(stem.with_suffix(".pt"), weights_only=False)
                                                    for stem in (a, b)))
        verdict = (f"DIFFERENT from step {step}" if step is not None
                   else "logs same, state dicts DIFFERENT" if states_differ else "same")
        counts["same" if verdict == "same" else "different"] += 1
        print(f"{verdict:>28}  {job.env_id} {job.name} seed {job.seed}")
    print(", ".join(f"{count} {what}" for what, count in counts.items()))
    return counts["different"] == 0


def selected(runs: list[Job], names: list[str] | None, seeds: list[int] | None) -> list[Job]:
    """The jobs of `runs` named ``ENV:NAME`` in `names` and with a seed in `seeds` (``None``: every one); a name
    that no job has is an error."""
    unknown = set(names or ()) - {f"{job.env_id}:{job.name}" for job in runs}
    if unknown:
        raise SystemExit(f"no such run in these experiments: {', '.join(sorted(unknown))}")
    return [job for job in runs if (names is None or f"{job.env_id}:{job.name}" in names)
            and (seeds is None or job.seed in seeds)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("run").add_argument("out", type=Path)
    compare_parser = commands.add_parser("compare")
    compare_parser.add_argument("old", type=Path)
    compare_parser.add_argument("new", type=Path)
    compare_parser.add_argument("--rtol", type=float, default=0.0, help="relative tolerance on numbers (default 0: bit for bit)")
    compare_parser.add_argument("--experiments", nargs="+", help="compare these experiments' runs instead of the short runs")
    rerun_parser = commands.add_parser("rerun")
    rerun_parser.add_argument("out", type=Path)
    rerun_parser.add_argument("--experiments", nargs="+", required=True)
    rerun_parser.add_argument("--runs", nargs="+", metavar="ENV:NAME", help="only these runs (default: every run)")
    rerun_parser.add_argument("--seeds", type=int, nargs="+", help="only these seeds (default: every seed)")
    args = parser.parse_args()
    if args.command == "run":
        sweep(jobs(), args.out, workers=2, progress=False)
    elif args.command == "rerun":
        sweep(selected(sweep_order(args.experiments), args.runs, args.seeds), args.out, workers=2, progress=False)
    elif not compare(args.old, args.new, args.rtol, sweep_order(args.experiments) if args.experiments else None):
        sys.exit(1)


if __name__ == "__main__":
    main()
