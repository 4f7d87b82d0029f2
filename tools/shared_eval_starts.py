"""Which double-pendulum evaluation starts the runs of `make reproduce` share, under the old and the new seeding.

Until commit ``5963a93`` a run seeded s evaluated from the reset seeds s + 10 000 + e (e < episodes), so runs of
neighbouring seeds shared starts; :mod:`pkpaper.seeding` gives each run a block of its own. For the
double pendulum's seeds and evaluation episodes (``pkpaper.experiments.idp_curves``) this lists, under each
scheme, every distinct start, the run seeds that evaluate from it, and whether the exact-parameter LQR (the
classical baseline of Fig. 3b and Table I) balances it or falls, and how often it touches the rail.

Usage: ``python tools/shared_eval_starts.py`` (seconds); writes ``tools/results/shared_eval_starts.csv``.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pandas as pd

from pkpaper import seeding
from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_curves
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.tasks import TASKS

RESULTS = Path(__file__).resolve().parent / "results" / "shared_eval_starts.csv"
OLD_OFFSET = 10_000
"""The old scheme's evaluation seeds: run seed + this + episode."""


def main() -> None:
    task = TASKS[DOUBLE_PENDULUM]
    exact = LQRPolicy(task.controller(task.true_psi), -1, 1)
    (episodes,) = {job.eval_episodes for job in idp_curves.jobs(quick=False)}
    schemes = {"old: seed + 10 000 + episode": lambda seed: range(seed + OLD_OFFSET, seed + OLD_OFFSET + episodes),
               "new: pkpaper.seeding": lambda seed: seeding.episode_seeds(seeding.EVALUATION, seed, episodes)}
    rows = []
    for scheme, seeds_of in schemes.items():
        runs_of = defaultdict(list)
        for run_seed in idp_curves.SEEDS:
            for reset_seed in seeds_of(run_seed):
                runs_of[reset_seed].append(run_seed)
        for reset_seed, runs in sorted(runs_of.items()):
            episode = evaluate(exact, DOUBLE_PENDULUM, 1, seed=reset_seed, env_kwargs=task.env_kwargs).iloc[0]
            rows.append({"scheme": scheme, "reset_seed": reset_seed, "run_seeds": " ".join(map(str, runs)),
                         "exact_lqr_fell": bool(episode["fell"]), "exact_lqr_rail_hits": int(episode["rail_hits"]),
                         "exact_lqr_length": int(episode["length"])})
    table = pd.DataFrame(rows)
    RESULTS.parent.mkdir(exist_ok=True)
    table.to_csv(RESULTS, index=False)
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
