"""The package's structure: its import graph has no cycle, and the public API is importable from
``pkpaper`` itself."""

import ast
from pathlib import Path

import pkpaper
from pkpaper.paths import ROOT

PACKAGE = ROOT / "pkpaper"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module → the pkpaper modules it imports at any level (a function's lazy import included).
    ``from package import name`` points at the submodule ``package.name`` where there is one."""
    modules = {module_name(path): path for path in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                edges |= {alias.name for alias in node.names if alias.name in modules}
            elif isinstance(node, ast.ImportFrom) and node.module in modules:
                submodules = {f"{node.module}.{alias.name}" for alias in node.names} & set(modules)
                edges |= submodules or {node.module}
                if len(submodules) < len(node.names):
                    edges.add(node.module)
        graph[name] = edges - {name}
    return graph


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for succ in sorted(graph[node]):
            if state.get(succ) == 1:
                return stack[stack.index(succ):] + [succ]
            if succ not in state and (found := visit(succ)):
                return found
        state[node] = 2
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert "pkpaper.results" in graph and "pkpaper.experiments.common" in graph["pkpaper.experiments.cartpole_curves"]
    assert cycle(graph) is None, " → ".join(cycle(graph))


def test_the_cycle_finder_finds_one():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": set()}) is None


def test_paths_and_stats_import_nothing_from_pkpaper():
    graph = import_graph()
    assert graph["pkpaper.paths"] == set() and graph["pkpaper.stats"] == set()


def test_public_api():
    for name in ("dare", "lqr_gain", "DareError", "PartialModel", "CartPoleModel", "DoublePendulumModel", "UnicycleModel",
                 "PKController", "PKTrackingController", "PKDeterministicActor", "PKSquashedGaussianActor",
                 "PKGaussianActor", "Recipe", "PAPER_AS_PRINTED", "SAC", "SACConfig", "TD3", "TD3Config", "VPG",
                 "VPGConfig", "PPO", "PPOConfig", "train_off_policy", "train_on_policy", "TASKS", "__version__"):
        assert hasattr(pkpaper, name), name
    assert set(pkpaper.__all__) <= set(dir(pkpaper))
    assert pkpaper.__version__[0].isdigit()


def test_every_benchmark_and_tool_script_imports(monkeypatch):
    """The timing scripts and regression tools are not run by the suite (minutes each), but they
    must keep up with the package's API: each is imported (its ``main`` is not called), with its own folder first on
    the path, as ``python tools/<script>.py`` runs it (a tool may import a sibling)."""
    import importlib.util

    monkeypatch.syspath_prepend(str(ROOT / "tools"))
    scripts = sorted((ROOT / "benchmarks").glob("*.py")) + sorted((ROOT / "tools").glob("*.py"))
    assert len(scripts) >= 10
    for path in scripts:
        spec = importlib.util.spec_from_file_location(f"script_{path.stem}", path)
        spec.loader.exec_module(importlib.util.module_from_spec(spec))
