"""Where PK-SAC's and PK-TD3's extra time per environment step goes, part by part.

Each variant below runs the off-policy training loop's own rhythm (``update_every`` = 50 steps of
acting, then 50 gradient updates) in PHASES timed phases, the variants interleaved phase by phase
in a rotating order, so that a slow minute of the machine falls on all of them alike (a
back-to-back comparison like ``agent_bench.py``'s takes each variant's minutes as they come). Per variant: the median time per step of acting (actor, environment step, replay
store) and of updating, and their sum. The variants differ by one part each, so the differences
of neighbours split PK's extra time per step into:

* ``prior_apply``: ``pk-*-fixed-gain`` − the baseline, a PK actor whose K is a constant (the prior
  û applied to every batch and action, no K(ψ) computed: the floor of any speed-up of K(ψ));
* ``gain``: ``pk-*-paper`` − ``pk-*-fixed-gain``, K(ψ) itself (linearisation, certified DARE
  solve, K, their backward: ``pk_profile.py`` splits it further);
* ``psi_penalty``: ``pk-*-no-residual-penalty`` − ``pk-*-paper``, the recipe's penalty on ψ and its fit of ψ to the
  transitions (``psi_fit``: a Gauss–Newton step every 40 updates);
* ``residual_penalty``: ``pk-*`` − ``pk-*-no-residual-penalty``, the recipe's penalty on δu (on the
  actor loss's own residual, :meth:`~pkpaper.recipe.RecipeHooks.regularizer`).

Then, for ``pk-*`` (the recipe, the targets' variant), INSIDE_PHASES more phases with timers around
its parts (:func:`inside`), ms per step measured directly rather than as a difference of two noisy
totals: K(ψ)'s forward and backward (``gain_forward``, ``gain_backward``; the target's measure), of
them the certified DARE solve and its backward (``dare_solve``, ``dare_backward``: the compiled
kernel's, or ``pkpaper.dlqr._solve_and_certify``), the prior's control law on every batch and action
(``prior_apply_inside``), the recipe's ψ fit (``psi_fit``) and its regularizer (``regularizer``). In the
same phases the base algorithm's agent runs beside it, phase for phase, and both agents' steps are timed in
disjoint segments, so that PK's extra time per step is split into directly timed differences
(``segment_*``, PK − base, ms per step; they sum to PK's extra time in these phases): acting (the actor
on one observation, the environment, the replay buffer), the critic's step (``critic_step``, with the
ψ fit), the actor's update in three (``_update_actor``: the actor loss's forward; its regularizer and
backward, K's backward among it; the actor's Adam step) and the rest of the update (the critic's targets,
the target networks).

The recipe's exploration calibration runs before training and is not part of the time per step,
so no variant calibrates. ``allowance_ms`` is what the target (PK time per step ≤ 1.1 × the
baseline's) leaves the PK module: 0.1 × the baseline's time per step. One torch thread; the BLAS
kernel and OpenBLAS variables are recorded. Usage::

    python benchmarks/step_profile.py [--phases 30]

writes benchmarks/results/step_profile.csv (one row per environment and variant) and
benchmarks/results/step_parts.csv (the split above, ms per step).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from pkpaper import dlqr, pk, recipe
from pkpaper.agents import seed_everything
from pkpaper.agents.replay import ReplayBuffer
from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.recipe import PAPER_AS_PRINTED
from pkpaper.runner import Job, numerics, build_agent

RESULTS = Path(__file__).resolve().parent / "results"
LOOP = {"start_steps": 0, "update_after": 100, "update_every": 50}
WARMUP_PHASES = 3
INSIDE_PHASES = 10
INSIDE_PARTS = ("gain_forward", "gain_backward", "dare_solve", "dare_backward", "prior_apply_inside", "psi_fit",
                "regularizer")
SEGMENTS = ("acting", "critic_step", "actor_forward", "actor_backward", "actor_adam", "rest_of_update")
NO_RESIDUAL_PENALTY = {"residual_penalty": 0.0, "calibrate_exploration": False}
RECIPE = {"calibrate_exploration": False}


def variants(base: str) -> dict[str, tuple[str, dict, bool]]:
    """name → (algorithm, config overrides, constant gain) for one base algorithm."""
    pk = f"pk-{base}"
    return {
        base: (base, {}, False),
        f"{pk}-fixed-gain": (pk, PAPER_AS_PRINTED, True),
        f"{pk}-paper": (pk, PAPER_AS_PRINTED, False),
        f"{pk}-no-residual-penalty": (pk, NO_RESIDUAL_PENALTY, False),
        pk: (pk, RECIPE, False),
    }


class Runner:
    """One variant's agent, environment and buffer, advanced one phase (acting, then updating) at a time."""

    def __init__(self, env_id: str, algo: str, config: dict, constant_gain: bool):
        job = Job(env_id, algo, 0, 10**6, config={**LOOP, **config})
        seed_everything(0)
        self.env = job.make_env()
        self.agent, _ = build_agent(job, self.env)
        if constant_gain:
            for actor in (self.agent.actor, getattr(self.agent, "actor_targ", None)):
                if actor is not None:
                    with torch.no_grad():
                        gain = actor.prior.gain()
                    actor.prior.gain = lambda gain=gain: gain
        self.buffer = ReplayBuffer(self.env.observation_space.shape[0], self.env.action_space.shape[0], 100_000)
        self.rng = np.random.default_rng(0)
        self.obs, _ = self.env.reset(seed=0)
        self.every = LOOP["update_every"]

    def phase(self) -> tuple[float, float]:
        """(acting, updating) wall time of one phase, each in ms per step."""
        start = time.perf_counter()
        for _ in range(self.every):
            action = self.agent.act(self.obs, deterministic=False)
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            self.buffer.store(self.obs, action, reward, next_obs, terminated)
            self.obs = self.env.reset()[0] if terminated or truncated else next_obs
        middle = time.perf_counter()
        for _ in range(self.every):
            self.agent.update(self.buffer.sample(self.agent.config.batch_size, self.rng))
        end = time.perf_counter()
        return 1e3 * (middle - start) / self.every, 1e3 * (end - middle) / self.every


def profile(env_id: str, base: str, phases: int) -> pd.DataFrame:
    runners = {name: Runner(env_id, *spec) for name, spec in variants(base).items()}
    names = list(runners)
    for _ in range(WARMUP_PHASES):
        for runner in runners.values():
            runner.phase()
    times = {name: [] for name in names}
    for k in tqdm(range(phases), desc=f"{env_id} {base}", leave=False):
        for name in names[k % len(names):] + names[:k % len(names)]:
            times[name].append(runners[name].phase())
    rows = []
    for name in names:
        acting, updating = np.array(times[name]).T
        step = acting + updating
        rows.append({"env": env_id, "variant": name, "acting_ms": np.median(acting), "update_ms": np.median(updating),
                     "step_ms": np.median(step), "step_ms_q25": np.quantile(step, 0.25),
                     "step_ms_q75": np.quantile(step, 0.75)})
    table = pd.DataFrame(rows)
    base_step = table.loc[table["variant"] == base, "step_ms"].iloc[0]
    table["time_per_step_vs_base"] = table["step_ms"] / base_step
    table["allowance_ms"] = 0.1 * base_step
    return table


def inside(env_id: str, base: str, variant: str) -> dict[str, float]:
    """ms per step spent, in INSIDE_PHASES phases of `variant` with timers around them, in K(ψ)'s forward
    (``PKController._solve``) and backward, of them in the certified DARE solve and its backward (whichever
    kernel runs), in the prior's control law (``PKController.apply``), the recipe's ψ fit and its regularizer;
    and ``segment_*``, each of :data:`SEGMENTS` in `variant` less the same segment of `base`, whose agent runs
    the same phases, interleaved."""
    runners = {"pk": Runner(env_id, *variants(base)[variant]), "base": Runner(env_id, *variants(base)[base])}
    for _ in range(WARMUP_PHASES):
        for runner in runners.values():
            runner.phase()
    spent = dict.fromkeys(INSIDE_PARTS, 0.0)
    segments = {id(runner.agent): dict.fromkeys((*SEGMENTS, "update", "actor_update", "actor_step"), 0.0)
                for runner in runners.values()}
    targets = [(dlqr, "_solve_and_certify", "dare_solve"), (pk.PKController, "_solve", "gain_forward"),
               (pk.PKController, "apply", "prior_apply_inside"), (recipe.RecipeHooks, "_fit_step", "psi_fit"),
               (recipe.RecipeHooks, "regularizer", "regularizer")]
    if dlqr.kernel() == "numba":
        from pkpaper import _dlqr_numba
        targets += [(_dlqr_numba, "solve", "dare_solve"), (_dlqr_numba, "solve_complex_step", "dare_solve"),
                    (_dlqr_numba, "backward", "dare_backward"), (_dlqr_numba, "backward_complex_step", "dare_backward")]
    agent_class = type(runners["pk"].agent)
    agent_module = sys.modules[agent_class.__module__]
    # each agent's segments: its update, and within it its critic's step and actor's update (the agent is the
    # first argument of all three), within that the actor's step (regularizer, backward, Adam: the actor first)
    segment_targets = [(agent_class, "update", "update"), (agent_module, "critic_step", "critic_step"),
                       (agent_class, "_update_actor", "actor_update"), (agent_module, "actor_step", "actor_step")]
    owner_of = {id(runner.agent.actor): runner.agent for runner in runners.values()}
    originals = [(owner, name, owner.__dict__[name]) for owner, name, _ in targets + segment_targets]
    backwards = [(function, function.backward) for function in (dlqr._DareFunction, pk._GainFromPsi)]

    def timed(name, function):
        def call(*args):
            start = time.perf_counter()
            result = function(*args)
            spent[name] += time.perf_counter() - start
            return result
        return call

    def segment(name, function):
        def call(first, *args):
            start = time.perf_counter()
            result = function(first, *args)
            times = segments[id(owner_of.get(id(first), first))]
            times[name] += time.perf_counter() - start
            return result
        return call
    for (owner, name, part), (_, _, function) in zip(targets, originals):
        setattr(owner, name, timed(part, function))
    for owner, name, part in segment_targets:
        setattr(owner, name, segment(part, owner.__dict__[name]))

    def adam_step(agent, step):
        def call(*args, **kwargs):
            start = time.perf_counter()
            result = step(*args, **kwargs)
            segments[id(agent)]["actor_adam"] += time.perf_counter() - start
            return result
        return call
    for runner in runners.values():  # the actor's Adam step, per agent (an attribute of the instance, undone below)
        runner.agent.pi_optimizer.step = adam_step(runner.agent, runner.agent.pi_optimizer.step)
    dlqr._DareFunction.backward = staticmethod(timed("dare_backward", dlqr._DareFunction.backward))
    pk._GainFromPsi.backward = staticmethod(timed("gain_backward", pk._GainFromPsi.backward))
    try:
        for k in range(INSIDE_PHASES):
            for name in ("pk", "base") if k % 2 == 0 else ("base", "pk"):
                acting, _ = runners[name].phase()
                segments[id(runners[name].agent)]["acting"] += acting * runners[name].every / 1e3
    finally:
        for owner, name, function in originals:
            setattr(owner, name, function)
        for function, backward in backwards:
            function.backward = staticmethod(backward)
        for runner in runners.values():
            del runner.agent.pi_optimizer.step
    steps = INSIDE_PHASES * runners["pk"].every
    row = {name: 1e3 * seconds / steps for name, seconds in spent.items()}
    pk_segments, base_segments = (segments[id(runners[name].agent)] for name in ("pk", "base"))
    for times in (pk_segments, base_segments):
        times["rest_of_update"] = times.pop("update") - times["critic_step"] - times["actor_update"]
        times["actor_forward"] = times.pop("actor_update") - times["actor_step"]
        times["actor_backward"] = times.pop("actor_step") - times["actor_adam"]
    row.update({f"segment_{name}": 1e3 * (pk_segments[name] - base_segments[name]) / steps for name in SEGMENTS})
    return row


def parts(table: pd.DataFrame, base: str) -> dict[str, float]:
    step = table.set_index("variant")["step_ms"]
    pk = f"pk-{base}"
    return {"prior_apply": step[f"{pk}-fixed-gain"] - step[base],
            "gain": step[f"{pk}-paper"] - step[f"{pk}-fixed-gain"],
            "psi_penalty": step[f"{pk}-no-residual-penalty"] - step[f"{pk}-paper"],
            "residual_penalty": step[pk] - step[f"{pk}-no-residual-penalty"],
            "allowance": table.set_index("variant").loc[base, "allowance_ms"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--phases", type=int, default=30)
    args = parser.parse_args()
    torch.set_num_threads(1)
    tables, split = [], []
    for env_id in (CARTPOLE, DOUBLE_PENDULUM):
        for base in ("sac", "td3"):
            table = profile(env_id, base, args.phases)
            tables.append(table)
            split.append({"env": env_id, "base": base, **parts(table, base), **inside(env_id, base, f"pk-{base}")})
            print(table.to_string(index=False, float_format=lambda x: f"{x:.3f}"), flush=True)
    info = {**numerics(), "torch_threads": torch.get_num_threads()}
    RESULTS.mkdir(parents=True, exist_ok=True)
    pd.concat(tables).assign(**info).to_csv(RESULTS / "step_profile.csv", index=False, float_format="%.4f")
    split = pd.DataFrame(split).assign(**info)
    split.to_csv(RESULTS / "step_parts.csv", index=False, float_format="%.4f")
    print(split.to_string(index=False, float_format=lambda x: f"{x:.3f}"))


if __name__ == "__main__":
    main()
