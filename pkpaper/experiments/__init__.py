"""The paper's experiments, the studies beyond it, their budgets, and the single entry point
``python -m pkpaper reproduce``.

Each :class:`Experiment` names the training runs it needs (:class:`~pkpaper.runner.Job`\\ s) and a
``summarise`` step that turns finished runs into the tables the notebooks draw. All selected
experiments' runs go into one process pool (longest first, so both cores stay busy to the end);
runs shared by two experiments are trained once. Finished runs are never redone: rerunning after
an interruption continues where it stopped.

Output, under ``data/`` (or a scratch folder in quick mode):

* ``runs/<env>/<algo>/seed<S>.{csv,json,pt}`` — one training run (see :mod:`pkpaper.runner`);
* the summaries written by each experiment (see the experiment modules);
* ``reproduce_log.csv`` — one row per invocation and experiment: runs trained, wall time, commit.

The paper's artifacts (:data:`EXPERIMENTS`, ``make reproduce``) train each PK agent twice: with the
package's recipe (:mod:`pkpaper.recipe`, the default) and as printed (variant ``paper``,
:data:`~pkpaper.recipe.PAPER_AS_PRINTED`; see :func:`~pkpaper.experiments.common.with_paper_variants`). The studies
(:data:`STUDIES`, ``make studies``) have their own budget. Every experiment module offers
``jobs(quick)`` and ``summarise(out, quick)`` (:class:`~pkpaper.experiments.common.Experiment`).

Quick mode (``--quick`` or :func:`reproduce(quick=True) <reproduce>`): one seed, a few thousand
steps, a subset of algorithms, never into ``data/``; ``make test`` runs it end to end.
"""

from __future__ import annotations

import json
import time
import warnings
from collections import Counter
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd

from pkpaper.experiments import (adoption_trial, calibration_cost, cartpole_curves, idp_cost_table, idp_curves, idp_early_actors,
                                 idp_final_actors, lqr_baselines, mecanum_parts,
                                 mecanum_tracking, model_knowledge, pendulum_validation, pk_ablation, recipe_fit_region, recipe_long_runs,
                                 recipe_refinement, recipe_replication, recipe_selection, sb3_baselines, sb3_comparison)
from pkpaper.experiments.common import Experiment
from pkpaper.paths import DATA, SCRATCH, runs_folder
from pkpaper.runner import Job, provenance, recipe_differences, sweep, trained_since, training_code_since

QUICK_OUT = SCRATCH / "quick"
"""Default output folder of quick mode."""


_STEP_COST = {"sac": 1.0, "td3": 0.6, "pg": 0.1, "ppo": 0.2, "pk-sac": 2.3, "pk-td3": 1.4, "pk-pg": 0.2, "pk-ppo": 0.4,
              "sb3-sac": 1.0, "pk-sb3-sac": 2.0, "sb3-td3": 0.6, "pk-sb3-td3": 1.4}


def _estimated_cost(job: Job) -> float:
    return job.steps * _STEP_COST[job.algo]


_MODULES = {"cartpole_curves": cartpole_curves, "idp_curves": idp_curves, "idp_cost_table": idp_cost_table,
            "mecanum_tracking": mecanum_tracking, "pk_ablation": pk_ablation, "model_knowledge": model_knowledge,
            "lqr_baselines": lqr_baselines, "pendulum_validation": pendulum_validation,
            "recipe_selection": recipe_selection, "recipe_refinement": recipe_refinement,
            "recipe_replication": recipe_replication, "adoption_trial": adoption_trial, "recipe_long_runs": recipe_long_runs,
            "recipe_fit_region": recipe_fit_region, "idp_final_actors": idp_final_actors,
            "idp_early_actors": idp_early_actors, "calibration_cost": calibration_cost,
            "sb3_comparison": sb3_comparison, "sb3_baselines": sb3_baselines,
            "mecanum_parts": mecanum_parts}


def _experiments() -> dict[str, Experiment]:
    return {name: Experiment(module.jobs, module.summarise) for name, module in _MODULES.items()}


EXPERIMENTS = ("cartpole_curves", "idp_curves", "idp_cost_table", "mecanum_tracking")
"""The paper's artifacts: the default of :func:`reproduce` (``make reproduce``), in the order their
summaries are written."""

STUDIES = ("recipe_selection", "recipe_refinement", "recipe_replication", "adoption_trial", "recipe_long_runs",
           "recipe_fit_region", "pk_ablation", "idp_final_actors", "idp_early_actors", "calibration_cost", "model_knowledge", "lqr_baselines",
           "pendulum_validation", "sb3_comparison", "sb3_baselines", "mecanum_parts")
"""Studies beyond the paper's artifacts (``make studies``), also accepted by :func:`reproduce`: the
selection of the recipe's setting, its second round on the current code, the replication of that round's choice on
fresh seeds, its trial on the paper's artifacts and its long runs on the development seeds, a trust region around the fitted prior on them, the recipe's ablation, the double pendulum's final actors and its PK actors at 5 000 steps over many starts, the environment steps of the artifacts' exploration calibrations, the model-knowledge study, four validations (the classical LQR baselines with
the double pendulum's protocols; our SAC and TD3 against a peer on Pendulum-v1; SB3 with the recipe beside our agents; SB3's SAC
and TD3 beside ours on the double pendulum, with the ablation of the settings that separate them), and the recipe's weak-prior parts
measured on the held-out Mecanum task."""


def _unique(jobs) -> list[Job]:
    """Jobs shared by several experiments run once; the same files with two settings is an error."""
    by_stem: dict[Path, Job] = {}
    for job in jobs:
        other = by_stem.setdefault(job.stem(Path()), job)
        if other != job:
            raise ValueError(f"two experiments define {job.stem(Path())} differently: {other} vs {job}")
    return list(by_stem.values())


def sweep_order(names: Sequence[str], quick: bool = False) -> list[Job]:
    """The unique jobs of the experiments `names`, in the order :func:`reproduce` submits them to
    the sweep (the longest estimate first, so both cores stay busy to the end)."""
    experiments = _experiments()
    unknown = set(names) - set(experiments)
    if unknown:
        raise ValueError(f"unknown experiment(s) {sorted(unknown)}; choose from {', '.join(EXPERIMENTS + STUDIES)}")
    return sorted(_unique(job for name in names for job in experiments[name].jobs(quick)), key=_estimated_cost,
                  reverse=True)


def reproduce(names: Sequence[str] = EXPERIMENTS, quick: bool = False, out: Path | None = None,
              workers: int | None = None, progress: bool = True, backend: str = "pool",
              address: str | None = None) -> Path:
    """Train every unfinished run of the experiments `names`, then write their summaries; return `out`.

    `backend` and `address` choose where the runs execute (:func:`pkpaper.runner.sweep`). Every finished run in `out`
    is kept, whatever code trained it; a warning names how many of them are of code older than
    the one rerun's root, :func:`~pkpaper.runner.training_code_since` (:func:`older_code_runs`; not counting the
    :data:`HISTORICAL` ones), and another how many trained with another recipe than their job's today
    (:func:`other_recipe_runs`)."""
    jobs, experiments = sweep_order(names, quick), _experiments()
    out = Path(out) if out is not None else (QUICK_OUT if quick else DATA)
    if quick and out.resolve() == DATA.resolve():
        raise ValueError("quick mode never writes into data/: pass another --out")
    todo = sum(not job.done(runs_folder(out)) for job in jobs)
    historical = {job.stem(Path()) for name in names if name in HISTORICAL for job in experiments[name].jobs(quick)}
    kept = older_code_runs([job for job in jobs if job.stem(Path()) not in historical], runs_folder(out))
    if kept:
        warnings.warn(f"{len(kept)} finished runs in {runs_folder(out)} were trained by code older than the one "
                      f"rerun's root (e.g. {kept[0].stem(Path())}, older than {training_code_since(kept[0])[:7]}, "
                      "runner.training_code_since): they are kept, not retrained, as every "
                      "finished run is; move them out of the folder to retrain them", stacklevel=2)
    other_recipe = other_recipe_runs(jobs, runs_folder(out))
    if other_recipe:
        warnings.warn(f"{len(other_recipe)} finished runs in {runs_folder(out)} trained with another recipe than "
                      f"their job's today (e.g. {other_recipe[0].stem(Path())}: "
                      f"{'; '.join(recipe_differences(other_recipe[0], runs_folder(out)))}): they are kept, not "
                      "retrained, as every finished run is; move them out of the folder to retrain them", stacklevel=2)
    record = provenance()  # the tree the invocation started from: its own summaries below would mark it dirty
    start = time.perf_counter()
    sweep(jobs, runs_folder(out), workers=workers, progress=progress, backend=backend, address=address)
    trained = time.perf_counter() - start
    rows = []
    for name in names:
        began = time.perf_counter()
        experiments[name].summarise(out, quick)
        rows.append({"experiment": name, "summary_s": round(time.perf_counter() - began, 1)})
    log = pd.DataFrame(rows).assign(
        finished=datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), quick=quick, runs=len(jobs),
        runs_trained_now=todo, training_wall_s=round(trained, 1), commit=record["commit"], dirty=record["dirty"])
    path = out / "reproduce_log.csv"
    log.to_csv(path, mode="a", header=not path.exists(), index=False)
    return out


HISTORICAL = ("recipe_selection",)
"""Experiments whose stored runs are a record of how a choice was made: they keep the code they were made with, and
:func:`stored_runs` does not count them as of older code."""


def older_code_runs(jobs: Sequence[Job], folder: Path) -> list[Job]:
    """The jobs of `jobs` whose finished run in the runs folder `folder` was trained at a commit older than
    its :func:`~pkpaper.runner.training_code_since` (:func:`~pkpaper.runner.trained_since`, asked once per commit and
    root)."""
    commits = [(job, json.loads(job.stem(folder).with_suffix(".json").read_text())["commit"], training_code_since(job))
               for job in jobs if job.done(folder) and job.stem(folder).with_suffix(".json").exists()]
    current = {pair: trained_since(*pair) for pair in {(commit, since) for _, commit, since in commits}}
    return [job for job, commit, since in commits if not current[commit, since]]


def other_recipe_runs(jobs: Sequence[Job], folder: Path) -> list[Job]:
    """The jobs of `jobs` whose finished run in the runs folder `folder` trained with another recipe than the job's
    today (:func:`~pkpaper.runner.recipe_differences`): runs of the recipe's earlier defaults."""
    return [job for job in jobs if job.done(folder) and recipe_differences(job, folder)]


def stored_runs(out: Path = DATA) -> pd.DataFrame:
    """Where the runs stored under `out` come from, one row per experiment of :data:`EXPERIMENTS` +
    :data:`STUDIES` that trains runs, each run counted under the first of them that defines it, read from the runs' JSON
    records (:func:`~pkpaper.runner.run`): ``runs`` defined, ``stored`` (finished), ``other_protocol`` (finished
    runs under a job's name whose protocol differs from the job's, :meth:`~pkpaper.runner.Job.protocol_differences`:
    stale runs that a rerun must replace, not counted in the later columns), ``older_code`` (stored runs trained at a
    commit older than their :func:`~pkpaper.runner.training_code_since`, :func:`older_code_runs`; 0 for the
    :data:`HISTORICAL` experiments), ``other_recipe`` (stored runs trained with another recipe than their job's today,
    :func:`other_recipe_runs`), ``commits`` (each short hash with its number of runs, most runs first),
    ``dirty`` (runs trained from a tree with uncommitted changes), ``core_h`` (the runs' wall times summed, in hours of
    one core) and ``longest_min`` (the longest run, in minutes)."""
    experiments, seen, rows = _experiments(), set(), []
    for name in EXPERIMENTS + STUDIES:
        records, done, other_protocol = [], [], 0
        jobs = [job for job in _unique(experiments[name].jobs(False)) if job.stem(Path()) not in seen]
        seen |= {job.stem(Path()) for job in jobs}
        if not jobs:  # an experiment that reads others' runs or trains nothing
            continue
        for job in jobs:
            record = job.stem(runs_folder(out)).with_suffix(".json")
            if job.protocol_differences(runs_folder(out)):
                other_protocol += 1
            elif job.done(runs_folder(out)) and record.exists():
                records.append(json.loads(record.read_text()))
                done.append(job)
        commits = Counter(record["commit"][:7] for record in records)
        older = 0 if name in HISTORICAL else len(older_code_runs(done, runs_folder(out)))
        other_recipe = len(other_recipe_runs(done, runs_folder(out)))
        wall = [record["wall_time_s"] for record in records]
        rows.append({"experiment": name, "runs": len(jobs), "stored": len(records), "other_protocol": other_protocol,
                     "older_code": older, "other_recipe": other_recipe, "commits": ", ".join(f"{commit} ×{count}" for commit, count in commits.most_common()),
                     "dirty": sum(bool(record["dirty"]) for record in records),
                     "core_h": round(sum(wall) / 3600, 2), "longest_min": round(max(wall, default=0) / 60, 1)})
    return pd.DataFrame(rows)
