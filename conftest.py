"""pytest hooks for the whole suite: one intra-op thread for torch, and one line per notebook
with its wall time (nbval runs each notebook as one item per cell)."""

from collections import defaultdict
from pathlib import Path

import torch

_NOTEBOOK_SECONDS: dict[str, float] = defaultdict(float)


def pytest_configure(config):
    # one intra-op thread, as the sweep workers and the benchmarks use: on a 2-core machine a second one
    # competes with whatever else runs (the worker pools some tests start, a sweep) and stalls small-network steps
    torch.set_num_threads(1)


def pytest_runtest_logreport(report):
    path = report.nodeid.split("::", 1)[0]
    if path.endswith(".ipynb"):
        _NOTEBOOK_SECONDS[path] += report.duration


def pytest_terminal_summary(terminalreporter):
    if _NOTEBOOK_SECONDS:
        terminalreporter.section("notebook wall times")
        for path, seconds in sorted(_NOTEBOOK_SECONDS.items()):
            terminalreporter.write_line(f"{Path(path).name}: {seconds:.1f} s")
