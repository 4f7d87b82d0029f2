"""Fig. 3 (right) of the paper: training curves on the double pendulum with widened initial states.

PK-SAC and PK-TD3 for 20 000 steps (the paper shows their first 1 000), SAC and TD3 for 80 000
(the paper: "training extended beyond 80,000 steps, yet these algorithms consistently failed"),
5 seeds, on ``pkpaper/InvertedDoublePendulumQuadratic-v0`` with the task's widened initial states
(positions U(±0.1), velocities N(0, 0.3²)) for training and evaluation alike, on the environment's
default "charged" protocol (a fall, y_tip ≤ 1, ends the episode and costs 11.52 per remaining step;
see :class:`~pkpaper.envs.double_pendulum.InvertedDoublePendulumQuadraticEnv`). Deterministic
evaluation: 3 episodes of up to 1 000 steps every 250 steps (PK) or 2 000 steps (SAC, TD3); the
logs record each evaluation's mean return, mean length and balance rate (``completed``: the share
of episodes that balanced the whole horizon). The PK agents run with the recipe (:mod:`pkpaper.recipe`,
its setting chosen by :mod:`~pkpaper.experiments.recipe_selection` on seeds these runs do not use) and as
printed (variant ``paper``).

Summary: ``idp_lqr.csv``, the exact-parameter LQR over 20 evaluation episodes from the same
distribution (the figure's reference line; with ``fell`` per episode for its balance rate).
"""

from __future__ import annotations

from pathlib import Path

from pkpaper.envs import DOUBLE_PENDULUM
from pkpaper.experiments.common import with_paper_variants
from pkpaper.lqr import LQRPolicy, evaluate
from pkpaper.runner import Job
from pkpaper.tasks import TASKS

ALGORITHMS = ("sac", "td3", "pk-sac", "pk-td3")
SEEDS = (0, 1, 2, 3, 4)
STEPS = {"sac": 80_000, "td3": 80_000, "pk-sac": 20_000, "pk-td3": 20_000}
EVAL_EVERY = {"sac": 2000, "td3": 2000, "pk-sac": 250, "pk-td3": 250}
QUICK_ALGORITHMS, QUICK_STEPS = ("pk-td3",), 1000
LQR_EPISODES = 20


def jobs(quick: bool) -> list[Job]:
    if quick:
        return [Job(DOUBLE_PENDULUM, algo, 0, QUICK_STEPS, eval_every=500, eval_episodes=1) for algo in QUICK_ALGORITHMS]
    return with_paper_variants([Job(DOUBLE_PENDULUM, algo, seed, STEPS[algo], eval_every=EVAL_EVERY[algo],
                                    eval_episodes=3) for algo in ALGORITHMS for seed in SEEDS])


def summarise(out: Path, quick: bool) -> None:
    task = TASKS[DOUBLE_PENDULUM]
    policy = LQRPolicy(task.controller(task.true_psi), -1, 1)
    lqr = evaluate(policy, DOUBLE_PENDULUM, 2 if quick else LQR_EPISODES, seed=10_000, env_kwargs=task.env_kwargs)
    lqr.assign(policy="lqr-exact").to_csv(Path(out) / "idp_lqr.csv", index=False)
