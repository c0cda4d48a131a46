"""The dependency rule of the README's architecture section, checked on the source (every
import, inside functions too): the runtime imports nothing of the offline side or of the
commands; the packages form no cycle."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OFFLINE_LIBRARIES = ("casadi", "sklearn", "torch", "stable_baselines3")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Absolute module names ``path`` imports, wherever the import statement stands."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import"
            names.add(node.module)
    return names


def layer(module: str) -> str:
    """runtime, commands, optimization, learning, or the top-level name of a library."""
    top = module.split(".")[0]
    if top == "crunner_gym":
        return "commands" if module.startswith(("crunner_gym.experiments", "crunner_gym.cli")) else "runtime"
    return top


def unit(module: str) -> str:
    """The node of the package graph: a subpackage or top-level module of crunner_gym, or a package."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "crunner_gym" and len(parts) > 1 else parts[0]


def _graph() -> dict[str, set[str]]:
    """Project module -> the project modules it imports."""
    graph = {}
    for package in ("crunner_gym", "optimization", "learning"):
        for path in (ROOT / package).rglob("*.py"):
            graph[_module_name(path)] = {m for m in _imports(path) if layer(m) in
                                         ("runtime", "commands", "optimization", "learning")}
            graph[_module_name(path)] |= {m for m in _imports(path) if m.split(".")[0] in OFFLINE_LIBRARIES}
    return graph


# what each layer may import (the commands may import everything)
ALLOWED = {"runtime": {"runtime"}, "optimization": {"runtime", "optimization", "casadi"},
           "learning": {"runtime", "optimization", "learning", *OFFLINE_LIBRARIES}}


def test_layers_import_only_downwards():
    assert "crunner_gym.gait.walker" in _graph()           # the checker sees the project's modules
    wrong = sorted(f"{m} imports {dep}" for m, deps in _graph().items() if layer(m) in ALLOWED
                   for dep in deps if layer(dep) not in ALLOWED[layer(m)])
    assert not wrong, "\n".join(wrong)


def test_no_cycle_between_packages():
    graph = _graph()
    units = {unit(m) for m in graph}
    edges: dict[str, set[str]] = {}
    for m, deps in graph.items():
        edges.setdefault(unit(m), set()).update(unit(d) for d in deps if unit(d) != unit(m) and unit(d) in units)
    edges.pop("crunner_gym", None)     # the top-level __init__ only registers the envs
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        if state.get(node) == 1:
            pytest.fail("import cycle: " + " -> ".join(path[path.index(node):] + [node]))
        if state.get(node) == 2:
            return
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            visit(nxt, path + [node])
        state[node] = 2

    for node in sorted(edges):
        visit(node, [])


def test_the_rule_catches_a_violation():
    """The checker itself: a runtime module importing the OCP is flagged."""
    assert layer("crunner_gym.gait.walker") == "runtime" and "optimization" not in ALLOWED["runtime"]
    assert layer("crunner_gym.experiments.walk") == "commands" and layer("torch.nn") == "torch"
    tree = ast.parse("def f():\n    from optimization.ocp import WalkingOCP\n")
    assert [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)] == ["optimization.ocp"]


@pytest.mark.slow
def test_gym_make_without_the_offline_libraries():
    """gym.make, reset and step with casadi, scikit-learn, torch and SB3 made unimportable."""
    code = ("import sys\n"
            f"for name in {OFFLINE_LIBRARIES!r}: sys.modules[name] = None\n"
            "import gymnasium as gym, numpy as np, crunner_gym\n"
            "env = gym.make('CRunner-v5'); env.reset(seed=0)\n"
            "print(env.step(np.zeros(1, dtype=np.float32))[0].shape)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd="/")
    assert out.returncode == 0, out.stderr
    assert "(43,)" in out.stdout
