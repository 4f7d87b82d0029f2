"""Command line: ``python -m pkpaper train|sweep|reproduce|docs …`` (``--help`` on each)."""

from __future__ import annotations

import argparse
import ast
import itertools
import sys
from pathlib import Path

import torch

from pkpaper import dlqr
from pkpaper.pk import GAIN_PATHS
from pkpaper.runner import ALGORITHMS, BACKENDS, Job, run, sweep


def _override(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        raise argparse.ArgumentTypeError(f"{text!r}: the value must be a Python literal (number, bool, tuple)") from None


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=_positive, required=True, help="environment steps per run")
    parser.add_argument("--out", type=Path, required=True, help="output folder (files go to OUT/<env>/<algo>/seed<S>.*)")
    parser.add_argument("--eval-every", type=_positive, default=1000, help="steps between evaluations (default 1000)")
    parser.add_argument("--eval-episodes", type=_positive, default=5, help="episodes per evaluation (default 5)")
    parser.add_argument("--set", type=_override, action="append", default=[], metavar="KEY=VALUE",
                        help="override a hyperparameter of the algorithm's config, e.g. --set start_steps=0")
    parser.add_argument("--threads", type=_positive, default=1, help="torch threads per run (default 1)")
    parser.add_argument("--variant", default="", help="a name for this configuration: files go to OUT/<env>/<algo>-<variant>/")
    parser.add_argument("--model", default="", help="PK only (with --variant and --psi): a structurally different partial "
                                                    "model of the task, e.g. tip-mass (pkpaper.tasks, alternative_models)")
    parser.add_argument("--psi", type=_override, action="append", default=[], metavar="NAME=VALUE",
                        help="PK only (with --variant): the initial value of every unknown parameter, e.g. "
                             "--psi masscart=1.3 --psi masspole=0.07 --psi length=0.65")


def _add_backend_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workers", type=_positive, default=None, help="processes or Ray CPUs (default: one per core)")
    parser.add_argument("--backend", choices=BACKENDS, default="pool",
                        help="pool: processes on this machine (default); ray: Ray tasks (pip install -e '.[ray]')")
    parser.add_argument("--address", default=None,
                        help="with --backend ray: the cluster to join (e.g. auto); default: start a local Ray instance")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pkpaper", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="train one (environment, algorithm, seed)")
    train.add_argument("--env", required=True, help="gymnasium id, e.g. pkpaper/CartPoleContinuous-v0")
    train.add_argument("--algo", required=True, choices=ALGORITHMS)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_run_options(train)

    many = commands.add_parser("sweep", help="train every (environment, algorithm, seed) combination in a process pool")
    many.add_argument("--env", nargs="+", required=True, dest="envs")
    many.add_argument("--algo", nargs="+", required=True, choices=ALGORITHMS, dest="algos")
    many.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    _add_backend_options(many)
    _add_run_options(many)

    reproduce = commands.add_parser("reproduce", help="rerun the paper's experiments (or named studies) into data/ (resumable)")
    reproduce.add_argument("experiments", nargs="*",
                           help="names (default: the paper's artifacts; the studies, e.g. pk_ablation, by name)")
    reproduce.add_argument("--quick", action="store_true", help="1 seed, short budgets, into a scratch folder")
    reproduce.add_argument("--out", type=Path, default=None, help="output folder (default data/, or scratch/ if --quick)")
    _add_backend_options(reproduce)

    docs = commands.add_parser("docs", help="regenerate docs/results.md and data/README.md's table of stored runs from "
                                             "data/, and docs/performance.md from benchmarks/results/ (make figures runs it)")
    docs.add_argument("--data", type=Path, default=None, help="stored results (default data/)")

    args = parser.parse_args(argv)
    if args.command == "docs":
        from pkpaper.claims import write_results, write_stored_runs
        from pkpaper.performance import write_performance
        try:
            print(write_results(*([args.data] if args.data else [])))
            print(write_stored_runs(*([args.data] if args.data else [])))
            print(write_performance())
        except FileNotFoundError as error:
            parser.error(str(error))
        return 0
    if args.command in ("sweep", "reproduce") and args.address is not None and args.backend != "ray":
        parser.error("--address needs --backend ray")
    if args.command == "reproduce":
        from pkpaper.experiments import EXPERIMENTS, STUDIES, reproduce as run_experiments
        unknown = set(args.experiments) - set(EXPERIMENTS + STUDIES)
        if unknown:
            parser.error(f"unknown experiment(s) {sorted(unknown)}; choose from {', '.join(EXPERIMENTS + STUDIES)}")
        try:
            run_experiments(args.experiments or list(EXPERIMENTS), quick=args.quick, out=args.out, workers=args.workers,
                            backend=args.backend, address=args.address)
        except ImportError as error:
            parser.error(str(error))
        return 0

    common = dict(steps=args.steps, config=dict(args.set), eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                  variant=args.variant, model=args.model, initial_psi=dict(args.psi) if args.psi else None)
    try:
        if args.command == "train":
            jobs = [Job(env_id=args.env, algo=args.algo, seed=args.seed, **common)]
        else:
            jobs = [Job(env_id=e, algo=a, seed=s, **common) for e, a, s in itertools.product(args.envs, args.algos, args.seeds)]
    except ValueError as error:
        parser.error(str(error))
    if args.command == "train":
        torch.set_num_threads(args.threads)
        if jobs[0].is_pk and not args.quiet:
            path = jobs[0].task.controller().gain_path
            print(f"K(ψ): the DARE, the gain and their gradient run on the {dlqr.kernel()} kernel "
                  f"({'compiled by numba' if dlqr.kernel() == 'numba' else 'NumPy, numba not installed'}); "
                  f"gain path {path!r}: {GAIN_PATHS[path]}")
        print(run(jobs[0], args.out, progress=not args.quiet))
    else:
        try:
            paths = sweep(jobs, args.out, workers=args.workers, threads=args.threads, backend=args.backend,
                          address=args.address)
        except ImportError as error:
            parser.error(str(error))
        for path in paths:
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
