"""Does the critic see the improvement the double pendulum's PK agents do not make?

On the double pendulum the recipe keeps the prior but does not improve on it by 5 000 steps (docs/results.md).
A better controller is known and near: the rail-aware LQR (:data:`pkpaper.tasks.IDP_RAIL_AWARE` at the true ψ)
balances more of the training starts than the prior. This tool asks whether the agent's own critic, after the
steps in which the claim asks for an improvement, values the move toward that controller, and whether the
recipe's actor loss would let the actor make it.

For seeds 0–4 of the Fig. 3b PK-SAC and PK-TD3 jobs with the recipe (:mod:`pkpaper.experiments.idp_curves`),
it retrains the job for each budget of :data:`STEPS` (5 000: where the claims table asks for an improvement;
20 000: the run's end), with the same seeding, calibration and updates as the stored run's first steps (the script
checks its evaluations against the stored log), then rolls the trained actor
out, deterministic, from :data:`EPISODES` of the run's evaluation starts and on the states it visits compares
the actor's action a(s) with the target controller's a*(s) (the rail-aware LQR and the exact-ψ LQR, squashed by
tanh as a PK actor applies its prior). Along the line of actions a_t(s) = a(s) + t·(a*(s) − a(s)), t ∈ :data:`GRID`,
with the critic the actor loss uses (TD3: Q1; SAC: min(Q1, Q2)) it records

* ``move_rms_over_sigma``: the rms of a* − a in units of the run's calibrated σ (the scale of the replay data's
  spread around the prior);
* ``critic_gain``: mean Q(s, a*) − mean Q(s, a), over the states' mean |Q| (the recipe's scale s);
* ``critic_gain_q1``, ``critic_gain_q2``: the same gain by each of the twin critics alone, trained on the same data
  from different initial weights (where they disagree in sign, the gain lies within the critics' own spread);
* ``penalty_gain``: the recipe's δu penalty at a* minus at a, over the same scale (the price of the move);
* ``t_critic``: the t in the grid where the critic's mean is highest (0: the critic prefers the actor's action);
* ``t_recipe``: the t where the recipe's actor loss −mean Q + s·β/f²·mean(slope·δu_t²) is lowest, δu_t the residual
  that makes the actor act a_t and the δu penalty as :meth:`~pkpaper.recipe.RecipeHooks.regularizer` forms it (β, f,
  the prior's slope; SAC's entropy term and the ψ penalty, which the line does not change, left out);
* ``critic_gain_discounted``: the critic's gain with each state weighted by γ^k, k its step in its episode (the
  discounted state weighting of the policy-gradient theorem, where ``critic_gain`` weighs every visited state alike),
  over the same scale; question, stated before its runs: is it positive in most runs where ``critic_gain`` is not?
  Reading: if yes, the critic is right on the early states where the move pays, and its verdict against the move
  comes from the weighting of the states (see ``--line``'s third reading);
* ``critic_gain_falling``, ``penalty_gain_falling``: the critic's gain and the penalty's price on the states of the
  actor's episodes that fall only (empty where none falls), where ``--line`` finds the move paying; question, stated
  before its runs (5 000 steps, after the other columns had been measured): is the critic's gain there positive in
  most runs, and above the penalty's price? Reading: if it is positive in most runs where ``critic_gain`` is not, the
  critic sees the move where it pays and the states of the balanced episodes, where it does not, outweigh them; if
  not, the critic misjudges the move on the very states where it pays. The same with ``--variant horizon`` (5 000
  steps, asked after the rows without it): is it positive in at least 8 of the 10 runs? Reading: if yes, more falls in
  the data let the critic see the move where it pays, and what stops the actor there is the penalty's price; if not,
  more falls alone do not give it that either;
* ``sign_agreement``: the share of |a* − a| on states where ∂Q/∂a at the actor's action has the sign of a* − a;
* the balance rates of the actor and of the target from the same starts (the gain the move would bring).

Whether the move pays in small steps, as an actor that follows the critic's gradient would make it, is asked of the
environment, not of the critic, by ``--line``: for each run's initial prior (step 0) and its stored final actor (the
run's 20 000 steps), the policy a_t = a + t·(a* − a), t ∈ :data:`LINE`, from the same starts: the share balanced and
the mean return. If they rise from t = 0 on, small steps toward a* pay and a critic that sees no gain along them is
wrong; if they first fall, the improvement is not reachable by small steps along that line.

Whether the move pays in the objective the critic estimates, the γ-discounted return, or only in the undiscounted
return the evaluations count, is asked by the same ``--line`` rollouts (asked after the runs above had shown the
critic's sign, and after the horizon variant below): for each policy a_t also the mean γ-discounted return from the start
(``discounted_from_start``, the objective whose gradient the policy-gradient theorem gives), the mean over every state
the policy visits of its γ-discounted return-to-go (``discounted_over_visits``, the values a critic trained on that
policy's data estimates, on average), with γ the job's, and the median step at which its falls happen
(``fall_step_median``). Question: from t = 0 to t = ¼ (the first small step an actor following the critic's gradient
would take), does each discounted column rise in most (actor, run) pairs, as the undiscounted return does? Reading,
by the rail-aware target's 20 pairs:

* both rise in at least 15: the move pays in the critic's own objective, on the states its data hold, and the critic
  misjudges it;
* both fall in at least 15: the critic's sign is right for its objective and the improvement lies beyond the
  discount's horizon;
* the value from the start rises and the value over the visits falls in at least 15: the move pays on the early states
  of the episodes that fall and costs on the many states of the balanced ones, so a critic right about its objective,
  whose actor loss weighs every replayed state alike (not by γ^k, as the policy-gradient theorem weighs them), is
  asked to trade a gain on few states for a cost on many (``critic_gain_discounted`` below asks the critic itself);
* otherwise, none of these readings is supported.

The first two readings were stated before these columns were computed; the third was added after a trial of three
episodes of seed 0's PK-SAC showed its pattern, before the measured runs.

Whether the critic sees the move when its data hold more falls is asked by ``--variant horizon``
(:data:`VARIANTS`): the same jobs with their training episodes cut at the discount's horizon
(:attr:`~pkpaper.agents.off_policy.OffPolicyConfig.cut_at_horizon`), which in the recipe refinement's runs gave the
double pendulum's agents more falls by 5 000 steps (docs/results.md counts them). Question, stated before its runs:
does the critic then value the move above the actor's action in most runs at both budgets, where with the full episodes
(``results/critic_direction.csv``) it did not at 20 000 steps? Reading: if yes, the falls the data lack are what the
critic misses; if not, more falls alone do not give it the direction.

Whether PK-TD3's critic misjudges the move because its targets average the critics over actions outside the data is
asked by ``--variant target-noise`` (asked after every measurement above and after ``--coverage``; question and
reading stated before its runs): the PK-TD3 jobs with TD3's target policy smoothing noise at 0.05 a_max, the calibrated
σ of every double-pendulum run here (``sigma_fraction``), and its clip in Spinning Up's proportion (0.125 a_max),
instead of Spinning Up's 0.2 a_max (clip 0.5), which the recipe leaves as it is while it sets the exploration noise to
σ: the backup then evaluates actions about four σ from the actor's, outside the band the replay data span, where the
critic extrapolates. Question: does the
critic then value the move toward the rail-aware LQR (``critic_gain`` > 0) in at least 4 of the 5 runs at both budgets,
as with the stock noise it does not (``results/critic_direction.csv``)? And, second, does the actor then balance more
of the 20 starts than the same seed's stock run at 20 000 steps in at least 4 of the 5? Reading: if the first holds,
the smoothing noise's reach outside the data is a cause of PK-TD3's critic's misjudgement (not of PK-SAC's, whose
backup samples the actor's own σ); if the second holds too, scaling it to σ is a candidate for the recipe's next
selection round; if neither, it is not what stops PK-TD3.

Whether the critic is wrong about its own policy's values, or right and the move does not pay as a deviation of one
step, is asked by ``--monte-carlo`` (asked after every measurement above; question and reading stated before its
runs): for each job retrained to 5 000 steps, on the states of every :data:`MONTE_CARLO_EVERY`-th step before
:data:`MONTE_CARLO_UNTIL` of the actor's episodes from :data:`MONTE_CARLO_EPISODES` of its evaluation starts, the simulator is restored to the state and played on to the
episode's end from a (the actor's action), a_¼ and a* (:data:`MONTE_CARLO_T`), then the actor: the true discounted
return of each, Q^π(s, ·), once with the actor's deterministic action after the first step (the policy the
evaluations and ``--line`` score) and once with its exploring action (the policy whose data the critic learns
from; one draw each, seeded). Per run and t, the γ^k-weighted mean of Q^π(s, a_t) − Q^π(s, a) over the recipe's
scale (``mc_gain_*``), beside the critic's on the same states (``critic_gain_sampled``), and the share of states where
the critic's gain has the sign of the true one (``sign_match_*``; the deterministic continuation's needs no draw). Question: is the true gain at t = ¼
positive in at least 8 of the 10 runs, for both continuations? Reading: if yes, the move pays as a small deviation
of one step (as the first-order link between ``--line``'s rise and the policy gradient says it must), and where the
critic's gain on the same states is not positive the critic is wrong about Q^π: the remedy is a better estimate of
Q near the prior; if not, a critic right about Q^π does not give that direction either, and the remedy lies outside
the critic. Second question, asked after those runs had given ``sign_match_exploring`` near one half (from one draw
per state): on the deterministic continuation's true gain, which no draw blurs, does the critic's per-state sign match
it on more than half of the states in at least 15 of the 20 (run, t) rows? Reading: if yes, state by state the
critic mostly ranks a_t against a rightly; if not, state by state it ranks them no better than a coin would.

Whether the critic misjudges the move for want of data on the move's actions is asked by ``--coverage`` (asked after
every measurement above; question and reading stated before its runs): each job is retrained to
:data:`COVERAGE_STEPS`, and a copy of its agent refits its critics alone, with the actor and ψ fixed, on new
transitions from the training starts, in two arms: the actor's own exploring actions (``own``, the control: what a
refit on fresh data of the same policy does), or those actions moved a share t of the way to the rail-aware LQR's,
t = ¼, ½, ¾, 1 by episode (``move``: data on the move's actions; a diagnostic, since a* uses the true ψ and the
rail-aware structure an agent does not know). Question: with the ``move`` arm's data, is the critic's gain toward the
rail-aware LQR (``critic_gain``, and ``critic_gain_falling``) positive in at least 8 of the 10 runs, where with the
``own`` arm's it is not? Reading: if yes, the critic misjudges the move for want of data on its actions, and a remedy
is exploration along the moves a model suggests; if both arms' gains are positive in at least 8, the refit on fresh
data alone changes the verdict and the arms do not separate coverage from it; if the ``move`` arm's is not, the critic
misjudges the move even from data on its actions, and more coverage is not the remedy.

Usage: ``PYTHONHASHSEED=0 python tools/critic_direction.py [--workers 2]``; each run's rows go to
``tools/results/critic_direction/`` as it finishes (a rerun skips those present), the table to
``tools/results/critic_direction.csv`` (with ``--variant``, under the variant's name). ``--line`` (trains nothing; reads ``data/runs/``) writes
``tools/results/critic_direction_line.csv``; ``--coverage`` writes its per-run rows to
``tools/results/critic_direction/coverage/`` and its table to ``tools/results/critic_direction_coverage.csv``; ``--monte-carlo``
likewise to ``.../monte_carlo/`` and ``tools/results/critic_direction_monte_carlo.csv``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from pkpaper import seeding
from pkpaper.agents import seed_everything
from pkpaper.agents.common import evaluate_policy
from pkpaper.agents.off_policy import train_off_policy
from pkpaper.agents.on_policy import discounted_cumsum
from pkpaper.agents.replay import ReplayBuffer
from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments import idp_curves
from pkpaper.lqr import LQRPolicy
from pkpaper.paths import DATA, runs_folder
from pkpaper.runner import build_agent, load_agent, load_log, start_training
from pkpaper.tasks import IDP_RAIL_AWARE, TASKS

STEPS, EPISODES = (5_000, 20_000), 20
GRID = np.linspace(0.0, 1.5, 31)
LINE = (0.0, 0.25, 0.5, 0.75, 1.0)
COVERAGE_STEPS, COVERAGE_TRANSITIONS, COVERAGE_UPDATES = 5_000, 5_000, 5_000
"""``--coverage``: the training budget after which the critics are refitted, on how many new transitions, with how
many updates (as many of each as the run's own first 5 000 steps hold at most)."""
MONTE_CARLO_EPISODES, MONTE_CARLO_EVERY, MONTE_CARLO_UNTIL, MONTE_CARLO_T = 10, 10, 100, (0.25, 1.0)
"""``--monte-carlo``: the visited states it takes (every tenth step before step 100, where γ^k weighs most, of the
actor's episodes from the first ten of the run's evaluation starts), and the shares t of the way to the rail-aware LQR at which it compares the true and the critic's gain."""
STRIDE_OF_STATES = 10_000
"""``--monte-carlo`` seeds the exploring play from a run's state i with (run seed) · this + i."""
VARIANTS = {"horizon": {"cut_at_horizon": True}, "target-noise": {"target_noise": 0.05, "noise_clip": 0.125}}
"""``--variant`` name → the settings its jobs train with (its rows in ``results/critic_direction/<name>/``)."""
VARIANT_ALGOS = {"target-noise": ("pk-td3",)}
"""``--variant`` name → the algorithms it trains, where not all of :func:`recipe_jobs`' (a TD3 setting: TD3 only)."""
RESULTS = Path(__file__).parent / "results"
PARTS = RESULTS / "critic_direction"


def recipe_jobs() -> list:
    """The Fig. 3b PK-SAC and PK-TD3 jobs with the recipe."""
    return [job for job in idp_curves.jobs(False) if job.algo in ("pk-sac", "pk-td3") and not job.variant]


def targets() -> dict[str, LQRPolicy]:
    task = TASKS[DOUBLE_PENDULUM]
    return {"rail-aware LQR": LQRPolicy(IDP_RAIL_AWARE.controller(task.true_psi), -1, 1, "tanh"),
            "exact-ψ LQR": LQRPolicy(task.controller(task.true_psi), -1, 1, "tanh")}


def rollout(act, env, start: int) -> tuple[list[np.ndarray], np.ndarray, bool]:
    """The observations and rewards of one deterministic episode from `start`, and whether it stayed up to the end."""
    obs, _ = env.reset(seed=start)
    states, rewards, done, fell = [], [], False, False
    while not done:
        states.append(obs)
        obs, reward, terminated, truncated, _ = env.step(act(obs))
        rewards.append(reward)
        done, fell = terminated or truncated, fell or terminated
    return states, np.array(rewards), not fell


def critic_of(agent):
    if type(agent).__name__ == "SAC":
        return lambda o, a: torch.min(agent.q1(o, a), agent.q2(o, a))
    return agent.q1


def trained(job, steps: int):
    """`job` trained for `steps` as its stored run's first steps: its training and evaluation environments, its agent,
    and whether its evaluations match the stored log's (``None`` for a job with other settings, which has none)."""
    torch.set_num_threads(1)
    short = dataclasses.replace(job, steps=steps)
    env, eval_env, agent, psi = start_training(short)
    log = train_off_policy(agent, env, eval_env, steps, seed=short.seed, eval_every=short.eval_every,
                           eval_episodes=short.eval_episodes, psi=psi, progress=False)
    same_as_stored = None
    if not job.variant:
        stored = load_log(job, runs_folder(DATA))
        ours, theirs = (frame[frame["kind"] == "eval"].set_index("step")["return"] for frame in (log, stored))
        same_as_stored = bool(np.allclose(ours.values, theirs.loc[ours.index].values, rtol=1e-6))
    return env, eval_env, agent, same_as_stored


def measure(job, steps: int) -> list[dict]:
    env, eval_env, agent, same_as_stored = trained(job, steps)
    rows = measured(agent, eval_env, job, steps, same_as_stored)
    env.close()
    eval_env.close()
    return rows


def measured(agent, eval_env, job, steps: int, same_as_stored: bool | None) -> list[dict]:
    """The rows of :func:`measure` for the trained `agent`, one per target."""
    actor, critic = agent.actor, critic_of(agent)
    limit = actor.act_limit
    pre_tanh = lambda action: torch.atanh((action / limit).clamp(-1 + 1e-6, 1 - 1e-6))
    starts = seeding.episode_seeds(seeding.EVALUATION, job.seed, EPISODES)
    act = lambda obs: agent.act(obs, deterministic=True)
    visited, balanced, discounting, falling = [], [], [], []
    for start in starts:
        states, _, up = rollout(act, eval_env, start)
        visited += states
        balanced.append(up)
        discounting.append(agent.config.gamma ** np.arange(len(states)))
        falling.append(np.full(len(states), not up))
    o = torch.as_tensor(np.array(visited), dtype=torch.float32)
    weight = torch.as_tensor(np.concatenate(discounting), dtype=torch.float32)
    fell = torch.as_tensor(np.concatenate(falling))
    recipe = actor.recipe
    unit = float(actor.recipe_unit) / recipe.exploration_reference if recipe.residual_in_exploration_units else 1.0
    with torch.no_grad():
        a = torch.as_tensor(np.array([act(x) for x in visited]), dtype=torch.float32)
        mean = pre_tanh(a)
        residual = actor.residual(o)
        slope = 1 - torch.tanh(actor._unbounded_prior_mean(o).float()).pow(2) if recipe.linear_region else torch.ones_like(a)
        scale = critic(o, a).abs().mean()
    a_req = a.clone().requires_grad_(True)
    gradient = torch.autograd.grad(critic(o, a_req).sum(), a_req)[0]
    rows, at_target = [], int(np.argmin(np.abs(GRID - 1)))
    for name, target in targets().items():
        target_balanced = evaluate_policy(target, eval_env, EPISODES, starts.start)["completed"]
        with torch.no_grad():
            a_star = torch.as_tensor(np.array([target(x) for x in visited]), dtype=torch.float32)
            d = a_star - a
            values, losses, penalties = [], [], []
            gain_per_state = critic(o, a_star) - critic(o, a)
            discounted_gain = float((weight * gain_per_state).sum() / weight.sum())
            def penalty_per_state(a_t):
                residual_t = residual + pre_tanh(a_t) - mean  # the δu that would make the actor act a_t
                return scale * recipe.residual_penalty / unit**2 * (slope * residual_t.pow(2)).mean(-1)
            falling_price = (penalty_per_state(a_star) - penalty_per_state(a))[fell]
            twins = {twin: float(q(o, a_star).mean() - q(o, a).mean()) / float(scale) for twin, q in
                     (("q1", agent.q1), ("q2", agent.q2))}
            for t in GRID:
                a_t = a + t * d
                q = critic(o, a_t).mean()
                values.append(float(q))
                penalty = penalty_per_state(a_t).mean()
                losses.append(float(-q + penalty))
                penalties.append(float(penalty))
        agree = ((torch.sign(gradient) == torch.sign(d)).float() * d.abs()).sum() / d.abs().sum()
        rows.append({"algo": job.name, "seed": job.seed, "steps": steps, "same_as_stored": same_as_stored,
                     "target": name, "states": len(visited), "sigma_fraction": unit * recipe.exploration_reference,
                     "move_rms_over_sigma": float(d.pow(2).mean().sqrt()) / (unit * limit),
                     "critic_gain": (values[at_target] - values[0]) / float(scale),
                     "penalty_gain": (penalties[at_target] - penalties[0]) / float(scale),
                     "critic_gain_discounted": discounted_gain / float(scale),
                     "critic_gain_falling": float(gain_per_state[fell].mean() / scale) if fell.any() else np.nan,
                     "penalty_gain_falling": float(falling_price.mean() / scale) if fell.any() else np.nan,
                     "critic_gain_q1": twins["q1"], "critic_gain_q2": twins["q2"],
                     "t_critic": float(GRID[int(np.argmax(values))]), "t_recipe": float(GRID[int(np.argmin(losses))]),
                     "sign_agreement": float(agree), "actor_balanced": float(np.mean(balanced)),
                     "target_balanced": target_balanced})
    return rows


def refit_critics(agent, env, arm: str, seed: int) -> None:
    """:data:`COVERAGE_UPDATES` critic-only updates of `agent` on :data:`COVERAGE_TRANSITIONS` new transitions of
    `env` from the training starts :func:`~pkpaper.seeding.episode_seeds` gives the probes of run `seed`: the agent's
    own exploring actions (arm ``"own"``) or, in each episode, the line's action a + t·(a* − a) at the episode's t
    from :data:`LINE`'s nonzero values in turn, a the agent's exploring action and a* the rail-aware LQR's (arm
    ``"move"``). The actor, ψ included, is left as it is (checked)."""
    seed_everything(seed)
    rng = np.random.default_rng(seed)
    target, steps_of_t = targets()["rail-aware LQR"], [t for t in LINE if t > 0]
    buffer = ReplayBuffer(env.observation_space.shape[0], env.action_space.shape[0], COVERAGE_TRANSITIONS)
    for episode, start in enumerate(seeding.episode_seeds(seeding.PROBES, seed, COVERAGE_TRANSITIONS)):
        if buffer.size == COVERAGE_TRANSITIONS:
            break
        t = steps_of_t[episode % len(steps_of_t)] if arm == "move" else 0.0
        obs, _ = env.reset(seed=start)
        done = False
        while not done and buffer.size < COVERAGE_TRANSITIONS:
            a = agent.act(obs, deterministic=False)
            action = (a + t * (target(obs) - a)).astype(np.float32)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            buffer.store(obs, action, reward, next_obs, terminated)
            obs, done = next_obs, terminated or truncated
    actor_before = {name: value.clone() for name, value in agent.actor.state_dict().items()}
    agent.actor.recipe = dataclasses.replace(agent.actor.recipe, critic_warmup=agent.updates + COVERAGE_UPDATES + 1,
                                             psi_fit=False)  # neither the actor's step nor ψ's fit
    for _ in range(COVERAGE_UPDATES):
        agent.update(buffer.sample(agent.config.batch_size, rng))
    changed = [name for name, value in agent.actor.state_dict().items() if not torch.equal(value, actor_before[name])]
    if changed:
        raise RuntimeError(f"the critics' refit changed the actor's {changed}")


def coverage(job) -> list[dict]:
    """:func:`measure`'s rows after :data:`COVERAGE_STEPS` steps, for each arm of :func:`refit_critics` (column ``arm``)."""
    env, eval_env, agent, same_as_stored = trained(job, COVERAGE_STEPS)
    rows = []
    for arm in ("own", "move"):
        refit = copy.deepcopy(agent)
        refit_critics(refit, env, arm, job.seed)
        rows += [{**row, "arm": arm} for row in measured(refit, eval_env, job, COVERAGE_STEPS, same_as_stored)]
    env.close()
    eval_env.close()
    return rows


def along_the_line(job) -> list[dict]:
    """The policies a + t·(a* − a) of the run's initial prior and of its stored final actor, from the run's
    evaluation starts: per actor, target and t in :data:`LINE`, the share balanced, the mean return, the mean
    discounted return from the start and over the visited states, and the median step of the falls."""
    torch.set_num_threads(1)
    env = job.make_env()
    initial, _ = build_agent(job, env)
    actors = {"initial prior": initial, "final actor": load_agent(job, runs_folder(DATA))}
    starts = seeding.episode_seeds(seeding.EVALUATION, job.seed, EPISODES)
    rows = []
    for actor_name, agent in actors.items():
        for target_name, target in targets().items():
            for t in LINE:
                def act(obs, t=t, target=target):
                    a = agent.act(obs, deterministic=True)
                    return (a + t * (target(obs) - a)).astype(np.float32)
                episodes = [rollout(act, env, start) for start in starts]
                to_go = [discounted_cumsum(rewards, agent.config.gamma) for _, rewards, _ in episodes]
                falls = [len(rewards) for _, rewards, up in episodes if not up]
                rows.append({"algo": job.name, "seed": job.seed, "actor": actor_name, "target": target_name, "t": t,
                             "balanced": np.mean([up for *_, up in episodes]),
                             "return_mean": np.mean([rewards.sum() for _, rewards, _ in episodes]),
                             "discounted_from_start": np.mean([values[0] for values in to_go]),
                             "discounted_over_visits": np.concatenate(to_go).mean(),
                             "fall_step_median": np.median(falls) if falls else np.nan})
    env.close()
    return rows


def part_path(job, steps: int) -> Path:
    return PARTS / job.variant / f"{job.algo}-seed{job.seed}-steps{steps}.csv"


def run_and_store(job_and_steps) -> Path:
    path = part_path(*job_and_steps)
    pd.DataFrame(measure(*job_and_steps)).to_csv(path, index=False, float_format="%.6g")
    return path


def restore(env, start: int, qpos: np.ndarray, qvel: np.ndarray, step: int) -> None:
    """`env` (the double pendulum under its time limit) reset to the simulator state (`qpos`, `qvel`) at `step` of the
    episode from `start`, its step counts set so that the fall charge and the time limit count from `step`."""
    env.reset(seed=start, options={"initial_position": qpos, "initial_velocity": qvel})
    layer = env
    while hasattr(layer, "env"):  # gymnasium keeps the time limit's count in the TimeLimit wrapper only
        if isinstance(layer, gym.wrappers.TimeLimit):
            layer._elapsed_steps = step
        layer = layer.env
    env.unwrapped._steps = step


def true_value(env, start, qpos, qvel, step: int, first_action: np.ndarray, act, gamma: float) -> float:
    """The discounted return to the episode's end from the restored state after `first_action`, then `act`."""
    restore(env, start, qpos, qvel, step)
    value, discount, action, done = 0.0, 1.0, first_action, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(action)
        value += discount * reward
        discount *= gamma
        done = terminated or truncated
        action = act(obs)
    return value


def monte_carlo(job) -> list[dict]:
    """The rows of ``--monte-carlo`` for `job` (module docstring), one per t of :data:`MONTE_CARLO_T`."""
    env, eval_env, agent, same_as_stored = trained(job, 5_000)
    critic, target, gamma = critic_of(agent), targets()["rail-aware LQR"], agent.config.gamma
    states, weights = [], []
    for start in seeding.episode_seeds(seeding.EVALUATION, job.seed, MONTE_CARLO_EPISODES):
        obs, _ = eval_env.reset(seed=start)
        done, step = False, 0
        while not done:
            if step % MONTE_CARLO_EVERY == 0 and step < MONTE_CARLO_UNTIL:
                data = eval_env.unwrapped.data
                states.append((obs, start, data.qpos.copy(), data.qvel.copy(), step))
                weights.append(gamma ** step)
            obs, _, terminated, truncated, _ = eval_env.step(agent.act(obs, deterministic=True))
            done, step = terminated or truncated, step + 1
    weight = np.array(weights) / np.sum(weights)
    o = torch.as_tensor(np.array([state[0] for state in states]), dtype=torch.float32)
    a = np.array([agent.act(state[0], deterministic=True) for state in states])
    a_star = np.array([target(state[0]) for state in states])
    continuations = {"deterministic": lambda x: agent.act(x, deterministic=True),
                     "exploring": lambda x: agent.act(x, deterministic=False)}
    with torch.no_grad():
        scale = float(critic(o, torch.as_tensor(a, dtype=torch.float32)).abs().mean())
        critic_values = {t: critic(o, torch.as_tensor(a + t * (a_star - a), dtype=torch.float32)).squeeze(-1).numpy()
                         for t in (0.0, *MONTE_CARLO_T)}
    def values(act, t):
        result = []
        for i, ((_, start, qpos, qvel, step), first) in enumerate(zip(states, a + t * (a_star - a))):
            seed_everything(job.seed * STRIDE_OF_STATES + i)  # the same exploring draws from a state for every t
            if hasattr(agent, "noise_rng"):  # TD3 draws its noise from a generator of its own
                agent.noise_rng = np.random.default_rng(job.seed * STRIDE_OF_STATES + i)
            result.append(true_value(eval_env, start, qpos, qvel, step, first, act, gamma))
        return np.array(result)
    true_values = {name: {t: values(act, t) for t in (0.0, *MONTE_CARLO_T)} for name, act in continuations.items()}
    rows = []
    for t in MONTE_CARLO_T:
        critic_gain = critic_values[t] - critic_values[0.0]
        true_gain = {name: values[t] - values[0.0] for name, values in true_values.items()}
        rows.append({"algo": job.name, "seed": job.seed, "same_as_stored": same_as_stored, "t": t, "states": len(states),
                     "critic_gain_sampled": float(weight @ critic_gain) / scale,
                     **{f"mc_gain_{name}": float(weight @ gain) / scale for name, gain in true_gain.items()},
                     **{f"sign_match_{name}": float(np.mean(np.sign(critic_gain) == np.sign(gain)))
                        for name, gain in true_gain.items()}})
    env.close()
    eval_env.close()
    return rows


PER_RUN_MODES = {"coverage": coverage, "monte_carlo": monte_carlo}
"""The modes that measure each job once (``--coverage``, ``--monte-carlo``): name → the function giving its rows."""


def per_run_path(mode: str, job) -> Path:
    return PARTS / mode / f"{job.algo}-seed{job.seed}.csv"


def per_run_and_store(mode_and_job) -> Path:
    mode, job = mode_and_job
    path = per_run_path(mode, job)
    pd.DataFrame(PER_RUN_MODES[mode](job)).to_csv(path, index=False, float_format="%.6g")
    return path


def per_run_table(mode: str, workers: int) -> pd.DataFrame:
    """The table of `mode` over :func:`recipe_jobs`, measuring the jobs whose rows are missing, each stored as it ends."""
    (PARTS / mode).mkdir(parents=True, exist_ok=True)
    todo = [(mode, job) for job in recipe_jobs() if not per_run_path(mode, job).exists()]
    with ProcessPoolExecutor(workers) as pool:
        for path in pool.map(per_run_and_store, todo):
            print("done", path.name, flush=True)
    table = pd.concat([pd.read_csv(per_run_path(mode, job)) for job in recipe_jobs()], ignore_index=True)
    table.to_csv(RESULTS / f"critic_direction_{mode}.csv", index=False, float_format="%.6g")
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--steps", type=int, nargs="+", default=list(STEPS), help="training budgets to measure after")
    parser.add_argument("--line", action="store_true", help="the policies between each actor and the targets instead")
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="", help="train the jobs with these settings")
    parser.add_argument("--coverage", action="store_true", help="refit the critics on data with and without the move")
    parser.add_argument("--monte-carlo", action="store_true", help="the true gain of the move beside the critic's")
    args = parser.parse_args()
    if args.monte_carlo:
        table = per_run_table("monte_carlo", args.workers)
        gains = ["critic_gain_sampled", "mc_gain_deterministic", "mc_gain_exploring"]
        print("runs (of 10) with a positive gain:\n" + table.groupby("t")[gains].agg(lambda g: int((g > 0).sum())).to_string())
        return
    if args.coverage:
        rail = per_run_table("coverage", args.workers).query("target == 'rail-aware LQR'")
        print(rail.groupby("arm")[["critic_gain", "critic_gain_falling"]].agg(lambda gain: int((gain > 0).sum())))
        return
    if args.line:
        with ProcessPoolExecutor(args.workers) as pool:
            table = pd.DataFrame([row for rows in pool.map(along_the_line, recipe_jobs()) for row in rows])
        table.to_csv(RESULTS / "critic_direction_line.csv", index=False, float_format="%.6g")
        columns = ["balanced", "return_mean", "discounted_from_start", "discounted_over_visits", "fall_step_median"]
        print(table.groupby(["actor", "algo", "target", "t"])[columns].median().round(3).to_string())
        first_step = table[table["t"].isin([0.0, 0.25])].pivot_table(index=["target", "actor", "algo", "seed"], columns="t",
                                                                    values=columns[1:4])
        rises = {column: (first_step[(column, 0.25)] > first_step[(column, 0.0)]).groupby("target").sum()
                 for column in columns[1:4]}
        print("pairs (of 20) in which the column rises from t = 0 to ¼:\n" + pd.DataFrame(rises).to_string())
        return
    jobs = [(dataclasses.replace(job, config={**job.config, **VARIANTS.get(args.variant, {})},
                                variant=args.variant), steps)
            for steps in args.steps for job in recipe_jobs() if job.algo in VARIANT_ALGOS.get(args.variant, (job.algo,))]
    (PARTS / args.variant).mkdir(parents=True, exist_ok=True)
    todo = [job for job in jobs if not part_path(*job).exists()]
    with ProcessPoolExecutor(args.workers) as pool:
        for path in pool.map(run_and_store, todo):
            print("done", path.name, flush=True)
    table = pd.concat([pd.read_csv(part_path(*job)) for job in jobs], ignore_index=True)
    table.to_csv(RESULTS / f"critic_direction{'_' + args.variant if args.variant else ''}.csv", index=False, float_format="%.6g")
    print(table.groupby(["steps", "algo", "target"])[["critic_gain", "critic_gain_discounted", "penalty_gain", "t_critic", "t_recipe", "sign_agreement",
                                             "actor_balanced", "target_balanced", "move_rms_over_sigma"]]
          .median().round(3).to_string())


if __name__ == "__main__":
    main()
