"""Wall time of the same two-job sweep on the process pool and on a local Ray instance.

Two 2 000-step CartPole runs (PK-TD3 and TD3), 2 workers, into fresh scratch folders; Ray's time
includes starting and stopping its local instance, as a user's `--backend ray` pays it. Needs the
optional extra (``pip install -e '.[ray]'``). Usage::

    python benchmarks/ray_sweep_bench.py

writes benchmarks/results/ray_sweep.csv.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pandas as pd

from pkpaper.envs import CARTPOLE
from pkpaper.paths import SCRATCH
from pkpaper.runner import Job, numerics, sweep

RESULTS = Path(__file__).resolve().parent / "results" / "ray_sweep.csv"
OUT = SCRATCH / "ray_sweep_bench"
JOBS = [Job(CARTPOLE, algo, 0, 2000, eval_every=1000, eval_episodes=2) for algo in ("pk-td3", "td3")]


def main() -> None:
    rows = []
    for backend in ("pool", "ray"):
        out = OUT / backend
        shutil.rmtree(out, ignore_errors=True)
        start = time.perf_counter()
        sweep(JOBS, out, workers=2, progress=False, backend=backend)
        rows.append({"backend": backend, "jobs": len(JOBS), "steps_per_job": JOBS[0].steps, "workers": 2,
                     "wall_s": time.perf_counter() - start})
    table = pd.DataFrame(rows).assign(**numerics())
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS, index=False, float_format="%.2f")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.1f}"))


if __name__ == "__main__":
    main()
