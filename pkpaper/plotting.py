"""One plotting style for every figure, and byte-stable saving to figures/."""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import matplotlib.pyplot as plt

from pkpaper.paths import FIGURES

COLORS = {
    "PK-SAC": "#c0392b", "SAC": "#e69f9a",
    "PK-TD3": "#1f5fa8", "TD3": "#8fb4de",
    "PK-PG": "#1e8449", "PG": "#93c9a0",
    "PK-PPO": "#7d3c98", "PPO": "#c9a6d6",
    "PK-SAC (as printed)": "#e08e0b", "PK-TD3 (as printed)": "#17a2a8", "PK-PG (as printed)": "#8a8a1e",
    "PK-PPO (as printed)": "#b0578a",
    "LQR": "#333333",
}
"""A PK method and its base algorithm share a hue: dark for PK, light for the baseline; a PK method
as printed (without the recipe) has a hue of its own."""


def use_style() -> None:
    """Paper-like defaults: serif-free, light grid, no top/right spines."""
    mpl.rcParams.update({
        "figure.dpi": 110, "savefig.dpi": 200, "font.size": 10, "axes.titlesize": 11,
        "axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False,
        "legend.frameon": False, "svg.hashsalt": "pkpaper", "pdf.compression": 9,
    })


def save_figure(fig: plt.Figure, name: str) -> list[Path]:
    """Save `fig` as figures/<name>.png and .pdf without timestamps, so reruns give the same bytes."""
    FIGURES.mkdir(parents=True, exist_ok=True)
    paths = [FIGURES / f"{name}.png", FIGURES / f"{name}.pdf"]
    fig.savefig(paths[0], bbox_inches="tight", metadata={"Software": None})
    fig.savefig(paths[1], bbox_inches="tight", metadata={"CreationDate": None, "Producer": None, "Creator": None})
    return paths


def plot_interval_curve(ax: plt.Axes, curve, name: str, color: str | None = None, band_alpha: float = 0.2,
                        **kwargs) -> None:
    """IQM against steps with its 95 % interval as a band of opacity `band_alpha`; `curve` has columns step,
    iqm, low, high. The colour is `color`, else the :data:`COLORS` entry of `name`."""
    color = color or COLORS.get(name)
    ax.plot(curve["step"], curve["iqm"], color=color, label=name, lw=1.8 if name.startswith("PK") else 1.3, **kwargs)
    ax.fill_between(curve["step"], curve["low"], curve["high"], color=color, alpha=band_alpha, lw=0)


def reference_line(ax: plt.Axes, value: float, name: str) -> None:
    """A horizontal reference (e.g. the LQR's return), drawn dashed in the LQR colour."""
    ax.axhline(value, color=COLORS["LQR"], ls="--", lw=1.2, label=name)


def plot_paired_stages(ax: plt.Axes, frame, name: str, color: str | None = None) -> None:
    """One policy's per-seed values across stages (`frame`: columns seed, stage, completed, iqm; stages in order of
    appearance) as thin lines, and the IQM over seeds as a bold line with markers, labelled `name`. The colour is
    `color`, else the :data:`COLORS` entry of `name`."""
    color = color or COLORS.get(name)
    stages = list(dict.fromkeys(frame["stage"]))
    position = {stage: index for index, stage in enumerate(stages)}
    for _, seed in frame.groupby("seed"):
        ax.plot(seed["stage"].map(position), seed["completed"], color=color, lw=0.8, alpha=0.35)
    iqm = frame.drop_duplicates("stage")
    ax.plot(iqm["stage"].map(position), iqm["iqm"], color=color, lw=2.2, marker="o", label=name)
    ax.set_xticks(range(len(stages)), stages)
