"""The performance page: what the PK module costs, computed from the timing scripts' CSVs in
``benchmarks/results/`` and rendered into ``docs/performance.md`` (with the DARE layer's figure).

Like :mod:`pkpaper.claims` for results, no number on that page is typed: ``python -m pkpaper
docs`` (part of ``make figures``) regenerates it from the CSVs, and ``make benchmarks`` remeasures
them. Timings are of this project's 2-core CPU machine; ratios within one run are the meaningful
numbers.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pkpaper.claims import markdown
from pkpaper.paths import BENCHMARK_RESULTS, DOCS
from pkpaper.plotting import save_figure, use_style

TARGETS = {"PK-SAC / SAC per training step": ("≤", 1.1), "PK-TD3 / TD3 per training step": ("≤", 1.1),
           "K(ψ) forward + backward in training, ms per step": ("≤", 0.5),
           "PK actor / MLP actor, forward + backward": ("≤", 1.5), "our SAC / SB3 SAC, steps per second": ("≥", 1.0),
           "make reproduce on 2 workers, replayed (h)": ("≤", 2.0),
           "exploration calibration, % of a 5 000-step run": ("≤", 5.0)}
"""The performance targets (issue #23 of this project) per measure: comparison and bound."""

STEP_PARTS = {"prior_apply": "prior û applied (constant K)", "gain": "K(ψ)", "psi_penalty": "ψ penalty and ψ fit",
              "residual_penalty": "δu penalty"}
"""Columns of ``step_parts.csv`` that are differences of two of ``benchmarks/step_profile.py``'s variants (ms per
environment step), and what they measure."""

INSIDE_PARTS = {"gain_forward": "K(ψ) forward", "gain_backward": "K(ψ) backward", "dare_solve": "of them: DARE solve",
                "dare_backward": "of them: DARE backward", "prior_apply_inside": "prior's control law",
                "psi_fit": "ψ fit", "regularizer": "recipe's regularizer"}
"""Columns of ``step_parts.csv`` timed directly inside the recipe's training (ms per environment step)."""

SEGMENTS = {"segment_acting": "acting", "segment_critic_step": "critic's step (with the ψ fit)",
            "segment_actor_forward": "actor loss's forward",
            "segment_actor_backward": "actor loss's regularizer and backward (with K's backward)",
            "segment_actor_adam": "actor's Adam step", "segment_rest_of_update": "rest of the update"}
"""Columns of ``step_parts.csv`` that split PK's extra time per step into segments of the training step, each the
segment's time in the PK agent less its base algorithm's, both timed in the same phases (ms per environment step)."""

TASKS = {"pkpaper/CartPoleContinuous-v0": "CartPole", "pkpaper/InvertedDoublePendulumQuadratic-v0": "double pendulum",
         "pkpaper/MecanumTrack-v0": "Mecanum", "Pendulum-v1": "Pendulum-v1"}


def _read(results: Path, name: str) -> pd.DataFrame:
    path = Path(results) / name
    if not path.exists():
        raise FileNotFoundError(f"missing benchmark result {path}: run `make benchmarks`")
    return pd.read_csv(path)


def targets_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """Each target's measure (CartPole and the double pendulum, SAC before TD3, where it has several),
    its bound and whether it is met."""
    profile = _read(results, "step_profile.csv").set_index(["env", "variant"])["time_per_step_vs_base"]
    parts = _read(results, "step_parts.csv")
    calibration = _read(results, "calibration.csv")
    actor = _read(results, "pk_actor.csv").set_index("actor")["forward_backward_ms"]
    agents = _read(results, "agents.csv")
    totals = _read(results, "reproduce_budget_totals.csv").set_index("suite")
    envs = ("pkpaper/CartPoleContinuous-v0", "pkpaper/InvertedDoublePendulumQuadratic-v0")
    measured = {
        "PK-SAC / SAC per training step": [profile[(env, "pk-sac")] for env in envs],
        "PK-TD3 / TD3 per training step": [profile[(env, "pk-td3")] for env in envs],
        "K(ψ) forward + backward in training, ms per step": list(parts.sort_values(["base", "env"])
                                                                 .eval("gain_forward + gain_backward")),
        "PK actor / MLP actor, forward + backward": [actor["pk"] / actor["mlp"]],
        "our SAC / SB3 SAC, steps per second": list(agents["our_sac_vs_sb3_sac"].dropna()),
        "make reproduce on 2 workers, replayed (h)": [totals.loc["make reproduce", "replayed_wall_s_2_workers"] / 3600],
        "exploration calibration, % of a 5 000-step run": list(100 * calibration[calibration["env"].isin(envs)]
                                                             .sort_values(["algo", "env"])["share_of_5000_step_run"]),
    }
    rows = []
    for measure, values in measured.items():
        sign, bound = TARGETS[measure]
        met = all(v <= bound for v in values) if sign == "≤" else all(v >= bound for v in values)
        rows.append({"measure": measure, "measured": ", ".join(f"{v:.2f}" for v in values),
                     "target": f"{sign} {bound:g}", "met": met})
    return pd.DataFrame(rows)


def step_parts_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """PK's time per training step split into its parts by differences of variants, ms per step."""
    parts = _read(results, "step_parts.csv")
    table = parts.assign(task=parts["env"].map(TASKS), agent=parts["base"].str.upper())
    return table.set_index(["task", "agent"])[list(STEP_PARTS)].rename(columns=STEP_PARTS)


def inside_parts_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """The recipe's parts timed inside training, ms per step, beside PK's whole extra time per step (the recipe's
    step minus its base algorithm's) and what the timed parts leave of it."""
    parts = _read(results, "step_parts.csv")
    step = _read(results, "step_profile.csv").set_index(["env", "variant"])["step_ms"]
    extra = [step[(env, f"pk-{base}")] - step[(env, base)] for env, base in zip(parts["env"], parts["base"])]
    timed = parts[["gain_forward", "gain_backward", "prior_apply_inside", "psi_fit", "regularizer"]].sum(axis=1)
    table = parts.assign(task=parts["env"].map(TASKS), agent=parts["base"].str.upper())
    table = table.set_index(["task", "agent"])[list(INSIDE_PARTS)].rename(columns=INSIDE_PARTS)
    table["PK's extra time per step"] = extra
    table["not in the timed parts"] = np.array(extra) - timed.to_numpy()
    return table


def segments_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """PK's extra time per step by segment of the training step (:data:`SEGMENTS`, ms per step) and their sum."""
    parts = _read(results, "step_parts.csv")
    table = parts.assign(task=parts["env"].map(TASKS), agent=parts["base"].str.upper())
    table = table.set_index(["task", "agent"])[list(SEGMENTS)].rename(columns=SEGMENTS)
    table["sum: PK's extra time per step"] = table.sum(axis=1)
    return table


RUN_STEPS = 5000
"""The run length against which the calibration's share is measured (the target's)."""


def calibration_allowance_s(step_ms, share: float = TARGETS["exploration calibration, % of a 5 000-step run"][1] / 100):
    """The longest calibration whose share of a :data:`RUN_STEPS`-step run of training steps of `step_ms` is `share`:
    c / (c + N·t) = share ⇔ c = share / (1 − share) · N·t."""
    return share / (1 - share) * RUN_STEPS * np.asarray(step_ms) / 1e3


def calibration_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """The exploration calibration per task and PK agent: seconds, the σ it chose, the agent's time
    per training step, the calibration's share of a 5 000-step run and the longest calibration the target allows; and
    where its time goes, from the second calibration ``calibration_bench.py`` times per policy call: the environment
    steps, the policy's calls and seconds, and the rest of that calibration's time per environment step."""
    table = _read(results, "calibration.csv")
    rest_us = 1e6 * (table["split_calibration_s"] - table["policy_s"]) / table["env_steps"]
    return pd.DataFrame({"task": table["env"].map(TASKS), "agent": table["algo"].str.upper(),
                         "calibration (s)": table["calibration_s"].map(lambda x: f"{x:.2f}"),
                         "σ / a_max": table["sigma_fraction"].map(lambda x: f"{x:g}"),
                         "training step (ms)": table["step_ms"].map(lambda x: f"{x:.2f}"),
                         "share of 5 000 steps": table["share_of_5000_step_run"].map(lambda x: f"{100 * x:.1f} %"),
                         "target's longest (s)": calibration_allowance_s(table["step_ms"]).round(2),
                         "environment steps": table["env_steps"], "policy calls": table["policy_calls"],
                         "policy (s)": table["policy_s"].map(lambda x: f"{x:.2f}"),
                         "the rest per environment step (µs)": rest_us.map(lambda x: f"{x:.0f}")})


def allowance_reading(table: pd.DataFrame) -> str:
    """One sentence from :func:`step_allowance_table`: which PK variants fit the 1.1 target's allowance, and the share
    of the allowance that K(ψ) alone takes."""
    def fitting(column):
        rows = [f"{task} {agent}" for (task, agent), row in table.iterrows() if row[column] <= row["allowed extra (10 %)"]]
        return ", ".join(rows) if rows else "none"
    gain_share = 100 * table["K(ψ) forward + backward in training"] / table["allowed extra (10 %)"]
    constant = fitting("prior's law, constant K")
    left = table["PK as printed"] - table["K(ψ) forward + backward in training"]
    law = table["prior's law, constant K"]
    return (f"Within the allowance: the prior's law with a constant K on {constant}; PK as "
            f"printed on {fitting('PK as printed')}; PK with the recipe on {fitting('PK with the recipe')}. K(ψ)'s "
            f"forward and backward alone, within its own target, take {gain_share.min():.0f}–{gain_share.max():.0f} % "
            f"of the allowance. PK as printed less them leaves {left.min():.2f}–{left.max():.2f} ms per step, of which "
            f"the prior's law with a constant K takes {law.min():.2f}–{law.max():.2f} ms; no timer splits the rest.")


def reproduce_reading(results: Path = BENCHMARK_RESULTS) -> str:
    """One sentence from ``reproduce_budget_totals.csv``: how much of ``make reproduce``'s replayed time over the 2-hour
    target the PK module's cost accounts for (the replay with a free PK module)."""
    row = _read(results, "reproduce_budget_totals.csv").set_index("suite").loc["make reproduce"]
    replayed, free = row["replayed_wall_s_2_workers"] / 3600, row["free_pk_wall_s_2_workers"] / 3600
    bound = TARGETS["make reproduce on 2 workers, replayed (h)"][1]
    return (f"`make reproduce` replays to {replayed:.2f} h against the target's {bound:g} h; with a free PK module it "
            f"would take {free:.2f} h, so the PK module's cost accounts for {replayed - free:.2f} h of the "
            f"{max(replayed - bound, 0):.2f} h over the target and the rest is the runs' other work, as the stored runs "
            "timed it (`data/README.md` says under which load they trained).")


def calibration_reading(results: Path = BENCHMARK_RESULTS) -> str:
    """One sentence from ``calibration.csv``: the calibrations longer than the target allows, and the share of the timed
    calibration's time that its policy calls took, the rest being the environment's steps and the calibration's loop."""
    table = _read(results, "calibration.csv")
    over = [f"{TASKS[row.env]} {row.algo.upper()}" for row in table.itertuples()
            if row.calibration_s > calibration_allowance_s(row.step_ms)]
    policy_share = 100 * table["policy_s"] / table["split_calibration_s"]
    return (f"Longer than the target allows: {', '.join(over) if over else 'none'}. In the timed calibrations the "
            f"policy's calls took {policy_share.min():.0f}–{policy_share.max():.0f} % of the time, the environment's "
            "steps and the calibration's loop the rest.")


def step_allowance_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """Per task and agent (ms per training step, ``step_profile.py``'s medians): the base algorithm's step, the extra
    time the 1.1 target allows (a tenth of it), and PK's extra time over the base in three of its variants, the prior's
    law with a constant K, PK as printed (K(ψ) in the graph, no recipe) and PK with the recipe, beside the K(ψ) forward
    and backward timed inside the recipe's training."""
    step = _read(results, "step_profile.csv").set_index(["env", "variant"])["step_ms"]
    rows = {}
    for part in _read(results, "step_parts.csv").itertuples():
        base = step[(part.env, part.base)]

        def extra(variant):
            return step[(part.env, f"pk-{part.base}{variant}")] - base
        rows[(TASKS[part.env], part.base.upper())] = {
            "base step": base, "allowed extra (10 %)": 0.1 * base, "prior's law, constant K": extra("-fixed-gain"),
            "PK as printed": extra("-paper"), "PK with the recipe": extra(""),
            "K(ψ) forward + backward in training": part.gain_forward + part.gain_backward}
    return pd.DataFrame(rows).T.rename_axis(["task", "agent"])


def gain_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """K(ψ) outside training per task (``benchmarks/pk_profile.py``, ms per call): the gain path, the
    linearisation in the graph and by the complex step, the solve without autograd, and forward + backward
    at a new ψ, on the gain path and with the closed form in the graph (the autograd path)."""
    profile = _read(results, "pk_profile.csv").set_index("task")
    columns = {"linearize_closed_form_forward_backward": "linearisation in the graph, forward + backward",
               "linearize_complex_step": "linearisation and ∂/∂ψ by the complex step",
               "gain_no_grad_solve": "K without autograd", "gain_forward_backward_new_psi": "K forward + backward",
               "gain_forward_backward_closed_form_graph_new_psi": "K forward + backward, autograd path",
               "gain_per_sac_update_between_sac_updates": "per SAC update, between SAC updates"}
    table = profile[list(columns)].rename(columns=columns).map(lambda x: "" if pd.isna(x) else f"{float(x):.2f}")
    table.insert(0, "gain path", profile["gain_path"])
    table.index = table.index.map(TASKS)
    table.index.name = "task"
    return table


def kernels(results: Path = BENCHMARK_RESULTS) -> str:
    """The processor (where recorded), DARE and BLAS kernels of the step profile."""
    row = _read(results, "step_profile.csv").iloc[0]
    processor = f"{row['cpu']}, " if isinstance(row.get("cpu"), str) else ""
    return f"{processor}DARE kernel `{row.get('dlqr_kernel', 'numpy')}`, BLAS `{row['blas']}`"


def dlqr_table(results: Path = BENCHMARK_RESULTS) -> pd.DataFrame:
    """Forward + backward time per call (ms, median) of the DARE layer and its two references."""
    timing = _read(results, "dlqr.csv")
    timing["case"] = [f"n={r.n}, m={r.m}, batch {r.batch}" for r in timing.itertuples()]
    table = timing.pivot(index="case", columns="method", values="total_ms")[["pkpaper", "scipy+kronecker", "unrolled"]]
    return table.loc[timing["case"].unique()]


def plot_dlqr(table: pd.DataFrame) -> plt.Figure:
    """Bars of :func:`dlqr_table` on a log scale."""
    use_style()
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    colors = {"pkpaper": "#1f5fa8", "scipy+kronecker": "#e69f9a", "unrolled": "#aaaaaa"}
    labels = {"pkpaper": "pkpaper (doubling + adjoint)", "scipy+kronecker": "SciPy loop + Kronecker (paper)",
              "unrolled": "autograd, 200 Riccati steps"}
    width = 0.27
    for i, method in enumerate(table.columns):
        ax.bar(np.arange(len(table)) + (i - 1) * width, table[method], width, color=colors[method], label=labels[method])
    ax.set_xticks(np.arange(len(table)), [c.replace(", batch", "\nbatch") for c in table.index])
    ax.set(yscale="log", ylabel="forward + backward (ms, median)", title="Differentiable LQR: time per call")
    ax.set_ylim(top=table.to_numpy().max() * 8)
    ax.legend(ncols=3, fontsize=8, loc="upper center")
    return fig


def render_performance(results: Path = BENCHMARK_RESULTS) -> str:
    """The markdown of ``docs/performance.md`` from the CSVs in `results`."""
    dlqr = dlqr_table(results)
    envs = _read(results, "envs.csv").assign(env=lambda f: f["env"].map(TASKS))
    ray = _read(results, "ray_sweep.csv")[["backend", "jobs", "steps_per_job", "workers", "wall_s"]]
    totals = _read(results, "reproduce_budget_totals.csv").set_index("suite")
    # an incomplete suite has no replay (reproduce_budget.py): say how much of it is stored instead of "nan"
    hours = (totals[["replayed_wall_s_2_workers", "free_pk_wall_s_2_workers"]] / 3600).map(
        lambda h: "not all stored" if pd.isna(h) else f"{h:.2f}")
    runs = totals.apply(lambda suite: f"{suite.runs:.0f}" if suite.stored == suite.runs
                        else f"{suite.stored:.0f} of {suite.runs:.0f} stored", axis=1).rename("runs")
    totals = pd.concat([runs, totals["core_s"].map(lambda s: f"{s:.0f}"), hours.rename(columns={
        "replayed_wall_s_2_workers": "replayed on 2 workers (h)", "free_pk_wall_s_2_workers": "with a free PK module (h)"})],
        axis=1)
    sections = [
        "# Performance",
        "Generated by `python -m pkpaper docs` (part of `make figures`) from the CSVs in `benchmarks/results/`, which "
        "`make benchmarks` remeasures (provenance in `benchmarks/results/README.md`); do not edit by hand. Measured on "
        f"this project's 2-core CPU machine, one torch thread ({kernels(results)}); ratios within one run are the "
        "meaningful numbers.",
        "## Targets",
        markdown(targets_table(results), index=False),
        "Per training step: `benchmarks/step_profile.py` (the variants interleaved phase by phase, medians; PK with the "
        "recipe, calibration excluded). PK actor: `benchmarks/pk_actor_bench.py` (batch 100, 256×256, a new ψ each "
        "call). Our SAC against SB3's: `benchmarks/agent_bench.py`. `make reproduce`: `benchmarks/reproduce_budget.py` "
        "replays the 2-worker pool from the stored runs' wall times. Calibration: `benchmarks/calibration_bench.py`.",
        "## Where PK's time per step goes",
        "Milliseconds per environment step, timed inside the recipe's training (`step_profile.py`'s `pk-sac` and "
        "`pk-td3`; the prior's control law is timed apart from K, the regularizer with any evaluation inside it). "
        "\"Not in the timed parts\" is PK's extra time per step less the timed parts: the work no timer covers (among "
        "it autograd through the prior in the actor's loss and ψ's Adam step) and the noise of two medians:",
        markdown(inside_parts_table(results).map(lambda x: f"{x:.2f}")),
        "The same phases split into segments of the training step, each timed in the PK agent and in its base "
        "algorithm's, which runs beside it phase for phase (PK − base, ms per step; \"rest of the update\": the "
        "critic's targets, with SAC's K forward and that of TD3's target actor, and the target networks). The critic's step holds no PK work but "
        "the ψ fit, and the Adam step none but ψ's; what a segment holds beyond the parts above (autograd through the "
        "prior and the regularizer, and any slowing of the base's own work beside PK's) is the difference of the two "
        "tables:",
        markdown(segments_table(results).map(lambda x: f"{x:.2f}")),
        "The same extra time split by differences between two of `step_profile.py`'s variants (each a difference of "
        "two noisy medians, so a part of a few tenths, or a negative one, is within their noise):",
        markdown(step_parts_table(results).map(lambda x: f"{x:.2f}")),
        "K(ψ) outside training, per call (ms; the Mecanum task's gain table is 64 DAREs in one batch):",
        markdown(gain_table(results)),
        "Against the 1.1 target's allowance (ms per training step; the base's step and the variants as "
        "`step_profile.py` measures them above, K(ψ) as timed inside the recipe's training):",
        markdown(step_allowance_table(results).map(lambda x: f"{x:.2f}")),
        allowance_reading(step_allowance_table(results)),
        "## The exploration calibration",
        "The recipe's calibration runs once before training; its episodes run in lockstep, one policy call per "
        "step for all of them. \"Target's longest\" is the calibration that would be 5 % of a 5 000-step run of the "
        "agent's training steps:",
        markdown(calibration_table(results), index=False),
        calibration_reading(results),
        "## The differentiable LQR layer",
        "`benchmarks/dlqr_bench.py`: forward + backward per call (ms, median) of `pkpaper.dlqr` against the paper's "
        "recipe (SciPy's solver looped over the batch, Proposition 1's Kronecker backward) and autograd through 200 "
        "unrolled Riccati steps.",
        "![DARE layer timing](../figures/dlqr_timing.png)",
        markdown(dlqr.map(lambda x: f"{x:.3g}")),
        "## Environments, sweeps and the full rerun",
        "Environment steps per second (`benchmarks/env_bench.py`):",
        markdown(envs, index=False),
        "A two-job sweep on the process pool and on Ray, Ray's start-up included (`benchmarks/ray_sweep_bench.py`):",
        markdown(ray, index=False),
        "Each suite's one-core seconds and its 2-worker wall time, replayed from the stored runs "
        "(`benchmarks/reproduce_budget.py`; \"free PK module\": every PK-SAC and PK-TD3 run on CartPole and the "
        "double pendulum divided by its cost per training step over its base algorithm's, as `step_profile.py` "
        "measures it above; the other PK runs, whose cost is not profiled, keep their times). The times are those "
        "of the machine that trained each suite's runs, which `data/README.md` names:",
        markdown(totals),
        reproduce_reading(results),
    ]
    return "\n\n".join(sections) + "\n"


def write_performance(results: Path = BENCHMARK_RESULTS, path: Path = DOCS / "performance.md") -> Path:
    """Write :func:`render_performance` into `path` and the DARE layer's figure into ``figures/``."""
    fig = plot_dlqr(dlqr_table(results))
    save_figure(fig, "dlqr_timing")
    plt.close(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_performance(results))
    return path
