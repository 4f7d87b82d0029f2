"""Which training settings move ψ to an LQR that balances Table I's starts: every double-pendulum run of the ablation
taken apart from the cost table's starts.

For each double-pendulum PK run of :mod:`pkpaper.experiments.pk_ablation` (every variant, seeds 0–4 and the
replications' seeds) whose final actor is stored, the cost table's episodes
(:func:`pkpaper.experiments.idp_cost_table.agent_episodes`) of the final actor, of it with δu removed at the ψ it
learned, and of it as at step 0 (ψ₀, δu removed). The ablation's summary does the same for
``pk_ablation.COST_TABLE_VARIANTS`` only, whose ``.pt`` are committed; the other variants' ``.pt`` are not committed
(``data/README.md``), so this tool reads them from a folder that holds them (``make studies`` writes them) and names
the runs it finds without one.

Usage: ``python tools/learned_psi_cost_table.py [--data DIR]``; writes ``tools/results/learned_psi_cost_table.csv``
(the columns of ``idp_cost_table_parts.csv``, the final actor as part ``final``) and prints, per variant and agent,
the share of the episodes that fell for each part.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
import torch
from tqdm.auto import tqdm

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_cost_table, pk_ablation
from pkpaper.paths import DATA, runs_folder

RESULTS = Path(__file__).resolve().parent / "results" / "learned_psi_cost_table.csv"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA, help="the data folder whose stored runs are read")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    jobs = [job for job in pk_ablation.jobs(quick=False) if job.env_id == DOUBLE_PENDULUM]
    stored = [job for job in jobs if job.stem(runs_folder(args.data)).with_suffix(".pt").exists()]
    missing = sorted({job.name for job in jobs} - {job.name for job in stored})
    if missing:
        print(f"no stored final actor for {len(missing)} run names, left out: {', '.join(missing)}")
    rows = []
    for job in tqdm(stored, desc="runs"):
        final, parts = idp_cost_table.agent_episodes([job], args.data)
        rows += [{**row, "part": "final"} for row in final] + parts
    of = {job.name: (job.variant.removeprefix(pk_ablation.PREFIX), job.algo) for job in jobs}
    table = pd.DataFrame(rows)
    table[["variant", "algo"]] = table["policy"].map(of).tolist()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False, float_format="%.6g")
    shares = table.groupby(["variant", "algo", "part"], sort=False)["fell"].mean().unstack("part")
    print(shares[["initial", "learned-psi", "final"]].to_string(float_format=lambda x: f"{x:.2f}"))


if __name__ == "__main__":
    main()
