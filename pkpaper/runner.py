"""Training runs and sweeps: one (environment, algorithm, seed) job → one CSV log, one JSON record,
one saved policy.

A run builds its agent from the algorithm name alone — ``sac``, ``td3``, ``pg``, ``ppo`` with the
default MLP actor, ``pk-sac``, ``pk-td3``, ``pk-pg``, ``pk-ppo`` with the PK actor of the
environment's :class:`~pkpaper.tasks.Task` — so a PK agent and its baseline differ only in the actor.

Files of a job under ``out/<env>/<name>/`` (``<env>`` is the id with "/" replaced by "__", ``<name>``
the algorithm, or ``<algo>-<variant>`` for a named variant such as ``pk-sac-paper``):

* ``seed<S>.csv`` — the tidy log (:class:`~pkpaper.agents.common.RunLog`); written last, atomically,
  so its presence means the run finished;
* ``seed<S>.json`` — the job, the full hyperparameter dataclass, torch threads, package versions,
  git commit and wall time;
* ``seed<S>.pt`` — the final actor's ``state_dict`` (under a deployment guard, ``guard_every``, the actor it
  deployed; reload with :func:`load_agent`).

A sweep skips every job whose CSV exists; a run killed midway loses only its own progress.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import subprocess
import time
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

import pkpaper.envs  # noqa: F401  (registers the environments)
from pkpaper import dlqr
from pkpaper.agents import PPO, SAC, TD3, VPG, PPOConfig, SACConfig, TD3Config, VPGConfig, seed_everything
from pkpaper.agents.off_policy import train_off_policy
from pkpaper.agents.on_policy import train_on_policy
from pkpaper.pk import PKDeterministicActor, PKGaussianActor, PKSquashedGaussianActor
from pkpaper.recipe import Recipe
from pkpaper.sb3 import SB3Agent, SB3SACConfig, SB3TD3Config, train_sb3
from pkpaper.tasks import TASKS

ALGORITHMS = ("sac", "td3", "pg", "ppo", "pk-sac", "pk-td3", "pk-pg", "pk-ppo", "sb3-sac", "pk-sb3-sac", "sb3-td3",
              "pk-sb3-td3")
"""Algorithm names accepted by :class:`Job`, the CLI and the experiments: ``sb3-sac`` and ``sb3-td3`` are
Stable-Baselines3's SAC and TD3 with their defaults, ``pk-sb3-sac`` and ``pk-sb3-td3``
:class:`pkpaper.sb3.PKSAC` and :class:`~pkpaper.sb3.PKTD3` (with the recipe; as printed, SB3's algorithm
with :class:`~pkpaper.sb3.PKSACPolicy` or :class:`~pkpaper.sb3.PKTD3Policy`)."""

SB3_BASES = ("sb3-sac", "sb3-td3")
"""The base algorithms that are Stable-Baselines3's own (its SAC and TD3, whether or not a job wraps them as PK)."""

_BASE = {"sac": (SAC, SACConfig), "td3": (TD3, TD3Config), "pg": (VPG, VPGConfig), "ppo": (PPO, PPOConfig),
         "sb3-sac": (SB3Agent.sac, SB3SACConfig), "sb3-td3": (SB3Agent.td3, SB3TD3Config)}
_RECIPE_FIELDS = frozenset(f.name for f in dataclasses.fields(Recipe))

VARIANT_LABELS = {"paper": "as printed", "no-residual-penalty": "recipe − δu penalty",
                  "no-prior-bound": "recipe − prior σ inside the box",
                  "no-linear-region": "recipe − prior σ inside the box − δu penalty × prior's slope",
                  "frozen-psi": "recipe, ψ frozen", "frozen-true-psi": "recipe, ψ frozen at the true value",
                  "paper-no-prior": "as printed, without the prior"}
"""Display names of job variants; other variants are shown by their name."""
_VERSIONED = ("torch", "numpy", "scipy", "gymnasium", "mujoco", "control", "pandas", "numba", "stable-baselines3")


_PROTOCOL_FIELDS = ("steps", "eval_every", "eval_episodes", "env_kwargs", "model", "initial_psi")
"""The fields of a :class:`Job` that fix what its run's files hold, checked by :meth:`Job.done`."""


@dataclass(frozen=True)
class Job:
    """One training run.

    Attributes:
        env_id: a registered gymnasium id; PK algorithms need one of :data:`pkpaper.tasks.TASKS`.
        algo: one of :data:`ALGORITHMS`.
        seed: seeds torch, numpy, the environment, its action space and (offset by 10 000) the
            evaluation environment.
        steps: environment steps (on-policy runs complete their last epoch).
        config: overrides of the algorithm's hyperparameter dataclass, e.g. ``{"start_steps": 0}``,
            and, for PK algorithms, of the PK actor's :class:`~pkpaper.recipe.Recipe` (e.g.
            :data:`~pkpaper.recipe.PAPER_AS_PRINTED`). PK off-policy agents default to
            ``start_steps=0``: uniform random warm-up would discard the prior the PK module brings.
        eval_every: steps between deterministic evaluations (and one at step 0).
        eval_episodes: episodes per evaluation.
        env_kwargs: keyword arguments of ``gymnasium.make``; ``None`` takes the task's
            :attr:`~pkpaper.tasks.Task.env_kwargs` (the paper's setting) for every algorithm alike.
        variant: a name for this job's `config` (e.g. ``"paper"`` for
            :data:`~pkpaper.recipe.PAPER_AS_PRINTED`): its files go to ``<algo>-<variant>/`` so that
            variants of one algorithm live side by side; empty for the algorithm's defaults.
        model: PK only: a structurally different partial model, by its name in the task's
            :attr:`~pkpaper.tasks.Task.alternative_models`; empty for the task's own model.
        initial_psi: PK only: the ψ the model starts from; ``None`` for the task's
            :attr:`~pkpaper.tasks.Task.initial_psi`. Give a job with either a `variant` name.
    """

    env_id: str
    algo: str
    seed: int
    steps: int
    config: dict = field(default_factory=dict)
    eval_every: int = 1000
    eval_episodes: int = 5
    env_kwargs: dict | None = None
    variant: str = ""
    model: str = ""
    initial_psi: dict | None = None

    def __post_init__(self):
        if self.algo not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; choose one of {', '.join(ALGORITHMS)}")
        if self.env_id not in gym.registry:
            raise ValueError(f"unknown environment {self.env_id!r}: not registered with gymnasium")
        if self.algo.startswith("pk-") and self.env_id not in TASKS:
            raise ValueError(f"{self.algo} needs a partial model; pkpaper has one for {', '.join(TASKS)}, not for "
                             f"{self.env_id!r} (for your own system build the PK actor in Python, see the README)")
        if (self.model or self.initial_psi is not None) and not self.is_pk:
            raise ValueError(f"{self.algo} has no partial model: model and initial_psi are for pk- algorithms")
        if (self.model or self.initial_psi is not None) and not self.variant:
            raise ValueError("a job with its own model or initial ψ needs a variant name (its runs' folder)")
        if self.model or self.initial_psi is not None:
            TASKS[self.env_id].with_knowledge(self.model, self.initial_psi)  # a ValueError if they do not fit
        if self.variant and not self.variant.replace("-", "").isalnum():
            raise ValueError(f"variant must be letters, digits and '-', got {self.variant!r}")
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"seed must be an integer in [0, 2**32), got {self.seed} (numpy and gymnasium seeds are unsigned)")
        if self.steps < 1 or self.eval_every < 1 or self.eval_episodes < 1:
            raise ValueError("steps, eval_every and eval_episodes must be positive")
        _, config_class = _BASE[self.base_algo]
        names = {f.name for f in dataclasses.fields(config_class)} | (_RECIPE_FIELDS if self.is_pk else set())
        unknown = set(self.config) - names
        if unknown & _RECIPE_FIELDS:
            raise ValueError(f"{sorted(unknown & _RECIPE_FIELDS)} belong to the PK recipe; {self.algo} has no prior")
        if unknown:
            raise ValueError(f"{config_class.__name__} has no field(s) {sorted(unknown)}; fields: {sorted(names)}")
        self.hyperparameters(), self.recipe()  # a ValueError naming any field out of its range

    @property
    def base_algo(self) -> str:
        return self.algo.removeprefix("pk-")

    @property
    def name(self) -> str:
        """The algorithm, suffixed with the variant if there is one: the run's folder and the
        ``algo`` column of its log."""
        return f"{self.algo}-{self.variant}" if self.variant else self.algo

    @property
    def label(self) -> str:
        """Display name: ``PK-SAC``, ``PK-SAC (as printed)``, ``PK-PG (ablation-recipe)``
        (variants named in :data:`VARIANT_LABELS` by their display name)."""
        algo = self.algo.upper()
        return f"{algo} ({VARIANT_LABELS.get(self.variant, self.variant)})" if self.variant else algo

    @property
    def task(self):
        """The :class:`~pkpaper.tasks.Task` a PK agent of this job is built from: the environment's,
        with this job's `model` and `initial_psi`."""
        return TASKS[self.env_id].with_knowledge(self.model, self.initial_psi)

    @property
    def is_pk(self) -> bool:
        return self.algo.startswith("pk-")

    def make_env(self) -> gym.Env:
        kwargs = self.env_kwargs if self.env_kwargs is not None else getattr(TASKS.get(self.env_id), "env_kwargs", {})
        return gym.make(self.env_id, **kwargs)

    def hyperparameters(self):
        """The algorithm's config dataclass with this job's overrides applied."""
        _, config_class = _BASE[self.base_algo]
        names = {f.name for f in dataclasses.fields(config_class)}
        # uniform random warm-up would discard the prior (our agents' start_steps, SB3's learning_starts)
        defaults = {name: 0 for name in ("start_steps", "learning_starts") if self.is_pk and name in names}
        return config_class(**{**defaults, **{k: v for k, v in self.config.items() if k in names}})

    def recipe(self) -> Recipe | None:
        """The PK actor's recipe with this job's overrides applied; ``None`` for a baseline."""
        if not self.is_pk:
            return None
        return Recipe(**{k: v for k, v in self.config.items() if k in _RECIPE_FIELDS})

    def stem(self, out: Path) -> Path:
        """``out/<env>/<algo>/seed<S>``, the path of this job's files without suffix."""
        return Path(out) / self.env_id.replace("/", "__") / self.name / f"seed{self.seed}"

    def protocol_differences(self, out: Path) -> list[str]:
        """How the finished run stored under this job's name in `out` differs from this job in
        :data:`_PROTOCOL_FIELDS`, one ``"<field> <there> there, <here> here"`` each; empty where they agree or
        nothing is stored. The config is not compared: a stored run records it as it was written then, against
        the defaults of its commit (its JSON's ``hyperparameters`` and ``recipe`` hold the values that ran)."""
        record = self.stem(out).with_suffix(".json")
        if not record.exists():
            return []
        recorded = json.loads(record.read_text())["job"]
        ours = json.loads(json.dumps(dataclasses.asdict(self), default=list))
        return [f"{key} {recorded[key]!r} there, {ours[key]!r} here"
                for key in _PROTOCOL_FIELDS if key in recorded and recorded[key] != ours[key]]

    def done(self, out: Path) -> bool:
        """Whether `out` holds this job's finished run. A finished run under this job's name with another
        protocol (:meth:`protocol_differences`: one name, two definitions) is a ``ValueError`` naming what
        differs."""
        stem = self.stem(out)
        if not stem.with_suffix(".csv").exists():
            return False
        differ = self.protocol_differences(out)
        if differ:
            raise ValueError(f"{stem}.csv is the finished run of another job with this name: " + "; ".join(differ)
                             + " (give one of the two a variant name, or move the old run away)")
        return True


def build_agent(job: Job, env: gym.Env):
    """The agent of `job` for `env`'s spaces, and ψ's logger (``None`` for baselines)."""
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    low, high = env.action_space.low, env.action_space.high
    agent_class, _ = _BASE[job.base_algo]
    config = job.hyperparameters()
    controller, recipe = (job.task.controller(), job.recipe()) if job.is_pk else (None, None)
    if job.base_algo in SB3_BASES:
        agent = agent_class(env, config, job.seed, controller, recipe)
        # the PK actor trains its own copy of the controller
        return agent, controller and agent.model.actor.controller.model.psi
    if job.base_algo in ("pg", "ppo"):
        actor = PKGaussianActor(controller, obs_dim, act_dim, recipe, hidden=config.hidden) if controller else None
        return agent_class(obs_dim, act_dim, low, high, config, actor=actor), controller and controller.model.psi
    if not np.allclose(low, -high) or not np.allclose(high, high.flat[0]):
        raise ValueError(f"{job.algo} needs a symmetric action box with one bound, got [{low}, {high}]")
    limit = float(high.flat[0])
    head = PKSquashedGaussianActor if job.base_algo == "sac" else PKDeterministicActor
    actor = head(controller, obs_dim, act_dim, limit, recipe, hidden=config.hidden) if controller else None
    extra = {"seed": job.seed} if job.base_algo == "td3" else {}
    return agent_class(obs_dim, act_dim, limit, config, actor=actor, **extra), controller and controller.model.psi


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def cpu() -> str:
    """The processor: on Linux ``/proc/cpuinfo``'s model name with its family and model numbers, elsewhere
    :func:`platform.processor`. The architecture and BLAS kernel that runs recorded before it did not tell apart two
    machines whose runs round differently (``data/README.md``)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.processor()
    fields = {}
    for line in lines:
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    return f"{fields.get('model name', platform.processor())}, family {fields.get('cpu family', '?')} model {fields.get('model', '?')}"


def numerics() -> dict:
    """What the last digits of a PK run depend on: the processor (:func:`cpu`), the DARE kernel
    (:func:`pkpaper.dlqr.kernel`), the BLAS kernel NumPy runs (threadpoolctl) and the OpenBLAS variables that select it."""
    from threadpoolctl import threadpool_info

    info = next((i for i in threadpool_info() if i.get("user_api") == "blas"), {})
    return {"cpu": cpu(), "dlqr_kernel": dlqr.kernel(),
            "blas": " ".join(str(info.get(k, "")) for k in ("internal_api", "version", "architecture")).strip(),
            **{name: os.environ.get(name, "") for name in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}}


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


TRAINING_CODE_SINCE = "933a8422299e3bb56350374fd26f29c5dd71fbbb"
"""The last commit that changed a run's floating-point path (issue #23: fused Adam, the control law as one affine map
in the observation's dtype), from which the one rerun of issue #24 descends: a stored run trained at a commit that does
not descend from it is of older code (:func:`trained_since`). ``tools/stored_run_check.py`` retrains stored runs at
HEAD and compares them bit for bit."""


SB3_OWN_CODE_SINCE = "a1dfaf3a995b1f829d42f3d506243d9e4ee7cd3e"
"""Where the one rerun begins for Stable-Baselines3's own SAC and TD3 without a PK actor: :data:`TRAINING_CODE_SINCE`'s
changes are our agents' optimiser and the PK actor's control law, neither on their path, so their runs of this commit or
a descendant are of the final code. ``tools/stored_run_check.py --experiments`` retrains such runs at HEAD and, from a
worktree, at this commit, to compare the two on one machine (``tools/README.md``)."""


def training_code_since(job: Job) -> str:
    """The commit whose descendants train `job`'s runs as the final code does: :data:`SB3_OWN_CODE_SINCE` for SB3's
    own agents (:data:`SB3_BASES`, not PK), :data:`TRAINING_CODE_SINCE` for every other run."""
    return SB3_OWN_CODE_SINCE if job.base_algo in SB3_BASES and not job.is_pk else TRAINING_CODE_SINCE


def trained_since(commit: str, since: str = TRAINING_CODE_SINCE) -> bool:
    """Whether `commit` (a run's recorded commit) is `since` or one of its descendants, by git in this checkout; a
    commit the checkout does not have is a ``ValueError`` that says so."""
    try:
        known = subprocess.run(["git", "cat-file", "-e", f"{commit}^{{commit}}"], capture_output=True,
                               cwd=Path(__file__).parent)
        if known.returncode:
            raise ValueError(f"commit {commit} is not in this checkout's history (a shallow clone?): cannot tell "
                             f"whether it is older than {since[:7]}")
        return subprocess.run(["git", "merge-base", "--is-ancestor", since, commit], capture_output=True,
                              cwd=Path(__file__).parent).returncode == 0
    except OSError as error:
        raise ValueError(f"git is needed to compare a run's commit with {since[:7]}: {error}") from None


def provenance() -> dict:
    """Python, package versions, git commit (and whether the tree had uncommitted changes), torch
    threads, and the kernels of :func:`numerics`."""
    versions = {name: _version(name) for name in _VERSIONED}
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                                cwd=Path(__file__).parent).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                                    text=True, cwd=Path(__file__).parent).stdout.strip())
    except (OSError, subprocess.CalledProcessError):
        commit, dirty = None, None
    return {"python": platform.python_version(), "versions": versions, "commit": commit, "dirty": dirty,
            "torch_threads": torch.get_num_threads(), "machine": platform.machine(), **numerics()}


def start_training(job: Job):
    """What `job`'s training starts from: after the run's seeding, its training and evaluation environments and its
    agent with ψ's logger (:func:`build_agent` on the training environment)."""
    seed_everything(job.seed)
    env, eval_env = job.make_env(), job.make_env()
    agent, psi = build_agent(job, env)
    return env, eval_env, agent, psi


def run(job: Job, out: Path, progress: bool = True) -> Path:
    """Train `job` unless its CSV exists in `out`; return the CSV's path."""
    csv = job.stem(out).with_suffix(".csv")
    if job.done(out):
        return csv
    csv.parent.mkdir(parents=True, exist_ok=True)
    env, eval_env, agent, psi = start_training(job)
    train = {"pg": train_on_policy, "ppo": train_on_policy, "sb3-sac": train_sb3, "sb3-td3": train_sb3}.get(
        job.base_algo, train_off_policy)
    origin = provenance()  # the code as it was when the run started
    start = time.perf_counter()
    log = train(agent, env, eval_env, job.steps, seed=job.seed, eval_every=job.eval_every,
                eval_episodes=job.eval_episodes, psi=psi, progress=progress)
    wall = time.perf_counter() - start
    log.insert(0, "seed", job.seed)
    log.insert(0, "algo", job.name)
    log.insert(0, "env", job.env_id)
    record = {"job": dataclasses.asdict(job), "hyperparameters": dataclasses.asdict(agent.config),
              "wall_time_s": round(wall, 1), **origin}
    if job.is_pk:
        record["recipe"] = dataclasses.asdict(job.recipe())
        record["gain_path"] = job.task.controller().gain_path  # how K(ψ) and its gradient were computed
    if getattr(agent, "exploration_calibration", None) is not None:
        record["exploration_calibration"] = agent.exploration_calibration
    stem = job.stem(out)
    # a deployment guard's run saves the actor it deployed, the one its evaluations played
    deployed = getattr(agent, "deployed_actor", agent.actor)
    _atomic_write(stem.with_suffix(".pt"), lambda p: torch.save(deployed.state_dict(), p))
    _atomic_write(stem.with_suffix(".json"), lambda p: p.write_text(json.dumps(record, indent=2, default=list) + "\n"))
    _atomic_write(csv, lambda p: log.to_csv(p, index=False, float_format="%.10g"))
    return csv


RECIPE_FIELDS_ADDED_OFF = {"psi_fit": False, "linear_region": False, "prior_within_exploration": False}
"""Recipe fields that are on by default today but were added switched off: a run whose JSON record lacks one
trained before it existed, that is without it. A field missing from a record and not named here takes its
default, which is what the recipe did before it existed."""


def recorded_job(job: Job, out: Path) -> Job:
    """`job` with the recipe its finished run recorded (``seed<S>.json``), so that a PK actor is rebuilt as it
    trained even when the recipe's defaults have changed since; `job` itself for a baseline or a run without
    a record. A record with a field this :class:`~pkpaper.recipe.Recipe` does not have is an error."""
    record = job.stem(out).with_suffix(".json")
    recipe = json.loads(record.read_text()).get("recipe") if job.is_pk and record.exists() else None
    if recipe is None:
        return job
    unknown = set(recipe) - _RECIPE_FIELDS
    if unknown:
        raise ValueError(f"{record} was trained with recipe field(s) {sorted(unknown)}, which this version's Recipe "
                         "does not have: rebuild it with the commit its record names")
    defaults = dataclasses.asdict(Recipe())
    recorded = {name: recipe.get(name, RECIPE_FIELDS_ADDED_OFF.get(name, defaults[name])) for name in _RECIPE_FIELDS}
    return dataclasses.replace(job, config={**job.config, **recorded})


def recipe_differences(job: Job, out: Path) -> list[str]:
    """How the recipe that the finished run of `job` in `out` trained with (:func:`recorded_job`) differs from the one
    `job` trains with today, one ``"<field> <there> there, <here> here"`` each: a run of the recipe's earlier defaults,
    which a rerun must replace. Empty for a baseline, for a run whose record holds no recipe, and where they agree."""
    if not job.is_pk:
        return []
    there, here = dataclasses.asdict(recorded_job(job, out).recipe()), dataclasses.asdict(job.recipe())
    return [f"{name} {there[name]!r} there, {here[name]!r} here" for name in here if there[name] != here[name]]


def load_agent(job: Job, out: Path):
    """Rebuild the agent of a finished `job` with its saved final actor (for evaluation), a PK actor with the
    recipe its run recorded (:func:`recorded_job`)."""
    weights = job.stem(out).with_suffix(".pt")
    if not weights.exists():
        raise FileNotFoundError(f"no saved policy {weights}: run the job first (python -m pkpaper sweep …)")
    job = recorded_job(job, out)
    seed_everything(job.seed)
    env = job.make_env()
    agent, _ = build_agent(job, env)
    agent.actor.load_state_dict(torch.load(weights, weights_only=True))
    env.close()
    return agent


def load_log(job: Job, out: Path) -> pd.DataFrame:
    """The tidy log of a finished `job`, its ``algo`` column holding :attr:`Job.name` and its
    ``label`` column :attr:`Job.label`."""
    csv = job.stem(out).with_suffix(".csv")
    if not csv.exists():
        raise FileNotFoundError(f"missing result {csv}: run the experiment first (make reproduce)")
    return pd.read_csv(csv).assign(algo=job.name, label=job.label)


BACKENDS = ("pool", "ray")
"""Sweep backends: this machine's process pool (default) or Ray tasks (``pip install -e .[ray]``)."""


def _init_worker(threads: int) -> None:
    torch.set_num_threads(threads)


def _run_quietly(job: Job, out: Path) -> Path:
    return run(job, out, progress=False)


def _pool_results(todo: list[Job], out: Path, workers: int, threads: int):
    """(job, error or None) for each job as it finishes in a spawn process pool."""
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_init_worker,
                             initargs=(threads,)) as pool:
        futures = {pool.submit(_run_quietly, job, out): job for job in todo}
        for future in as_completed(futures):
            error = future.exception()
            yield futures[future], error


def _run_as_ray_task(job: Job, out: Path, threads: int) -> Path:
    _init_worker(threads)
    return _run_quietly(job, out)


def _ray_results(todo: list[Job], out: Path, workers: int | None, threads: int, address: str | None):
    """(job, error or None) for each job as it finishes as a Ray task of one CPU.

    Without `address`, a local Ray instance with `workers` CPUs is started and shut down after;
    with one (e.g. ``"auto"`` or ``"ray://head:10001"``), the sweep joins that cluster, whose nodes
    must see `out` (a shared filesystem) and have pkpaper installed."""
    try:
        import ray
    except ImportError:
        raise ImportError("the Ray backend needs Ray: pip install -e '.[ray]'") from None
    started = not ray.is_initialized()
    if started:
        options = {"address": address} if address else {"num_cpus": workers}
        ray.init(**options, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(_run_as_ray_task)
        pending = {task.remote(job, Path(out).resolve(), threads): job for job in todo}
        while pending:
            (ready,), _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(ready)
            try:
                ray.get(ready)
                yield job, None
            except ray.exceptions.RayError as error:
                yield job, error
    finally:
        if started:
            ray.shutdown()


def sweep(jobs: Iterable[Job], out: Path, workers: int | None = None, threads: int = 1, progress: bool = True,
          backend: str = "pool", address: str | None = None) -> list[Path]:
    """Run the unfinished `jobs` with `threads` torch threads each; return the CSV paths of all jobs.

    ``backend="pool"`` runs them in a pool of `workers` processes on this machine (default: one per
    core); ``backend="ray"`` runs each as a Ray task of one CPU, on a local Ray instance with
    `workers` CPUs or, given `address`, on that cluster (see :func:`_ray_results`). Either way the
    files are the same, finished jobs are skipped, and a failing job is reported by name while the
    others go on; after the rest have finished, the first error is re-raised."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    jobs = list(jobs)
    todo = [job for job in jobs if not job.done(out)]
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    errors = []
    if todo:
        results = (_pool_results(todo, out, workers, threads) if backend == "pool"
                   else _ray_results(todo, out, workers, threads, address))
        bar = tqdm(results, total=len(todo), disable=not progress, desc=f"sweep ({backend}, {workers} workers)")
        for job, error in bar:
            if error is None:
                bar.write(f"done {job.env_id} {job.algo} seed {job.seed}")
            else:
                errors.append((job, error))
                bar.write(f"FAILED {job.env_id} {job.algo} seed {job.seed}: {error!r}")
    if errors:
        job, error = errors[0]
        raise RuntimeError(f"{len(errors)} of {len(todo)} runs failed; first: {job}") from error
    return [job.stem(out).with_suffix(".csv") for job in jobs]
