"""Reset seeds of the episodes a run plays besides its training: disjoint across runs and purposes.

A run seeded s trains from ``env.reset(seed=s)`` on. Its deterministic evaluations, the probe states of its
diagnostics, its exploration calibration and its deployment guard's tests reset their environments from seeds of their own
(:func:`episode_seeds`): a block of :data:`STRIDE` seeds per run and purpose. So runs with different seeds
never share an evaluation start, and the seeds over which results are aggregated are independent samples of
the initial states too; runs with the same seed (two algorithms, two variants) see the same starts, which
keeps their comparison paired.
"""

from __future__ import annotations

EVALUATION, PROBES, CALIBRATION, GUARD = "evaluation", "probes", "calibration", "guard"
"""The purposes of a run's extra episodes."""

STRIDE = 10_000
"""Seeds per run and purpose: the most episodes of one purpose a run may play."""

_BASE = {EVALUATION: 10_000_000, PROBES: 20_000_000, CALIBRATION: 30_000_000, GUARD: 40_000_000}
MAX_RUN_SEED = 10_000_000 // STRIDE - 1
"""The largest run seed whose blocks stay within its purpose's range."""


def episode_seeds(purpose: str, seed: int, count: int) -> range:
    """The reset seeds of `count` episodes of `purpose` (:data:`EVALUATION`, :data:`PROBES`,
    :data:`CALIBRATION`, :data:`GUARD`) for the run seeded `seed`: ``base(purpose) + STRIDE · seed`` onwards."""
    if purpose not in _BASE:
        raise ValueError(f"unknown purpose {purpose!r}; choose from {', '.join(_BASE)}")
    if not 0 <= seed <= MAX_RUN_SEED:
        raise ValueError(f"run seed {seed} outside 0…{MAX_RUN_SEED}, the seeds whose episode blocks stay disjoint")
    if not 0 <= count <= STRIDE:
        raise ValueError(f"{count} {purpose} episodes: a run has at most {STRIDE} seeds per purpose")
    start = _BASE[purpose] + STRIDE * seed
    return range(start, start + count)
