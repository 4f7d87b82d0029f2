"""pytest hooks for the whole suite: one intra-op thread for torch, and one line per notebook
with its wall time (nbval runs each notebook as one item per cell)."""

from collections import defaultdict
from pathlib import Path

import torch

_NOTEBOOK_SECONDS: dict[str, float] = defaultdict(float)


def pytest_configure(config):
    # the suite's networks are small: a second intra-op thread buys nothing, and on a 2-core machine
    # it contends with the sweep workers the tests start (and with any other work), which stalls every step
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
