"""The package's architecture: imports run one way, and no private name crosses a module.

The import graph is read from the source with :mod:`ast` (every ``import`` statement,
function-level ones included; only imports under ``if TYPE_CHECKING:`` are left out, as they
never run). Importing ``a.b.c`` also runs the package ``a.b``, so that edge is counted too,
except from a module inside ``a.b`` itself (Python has initialised a package before any of its
submodules runs, so those edges cannot close a cycle at import time).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "dipcontrol"


def _module_name(path: Path) -> str:
    parts = ["dipcontrol", *path.relative_to(SRC).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in SRC.rglob("*.py")}


def _runtime_nodes(tree: ast.AST):
    """Every node except those inside ``if TYPE_CHECKING:`` blocks."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            stack.extend(node.orelse)
            continue
        yield node
        stack.extend(ast.iter_child_nodes(node))


def _imports(name: str, path: Path) -> set[str]:
    """dipcontrol modules that ``name`` imports at run time (with their parent packages)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
        for target in targets:
            while target.startswith("dipcontrol.") and not name.startswith(target + "."):
                if target in MODULES:
                    found.add(target)
                target = target.rsplit(".", 1)[0]
    found.discard(name)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _cycles() -> list[list[str]]:
    """One cycle per strongly connected component of size > 1 (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    comps: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(GRAPH[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return comps


def test_the_graph_sees_function_level_imports():
    """A check of the checker: known function-level imports are edges."""
    assert "dipcontrol.viz" in GRAPH["dipcontrol.sim.trajectory"]  # Trajectory.plot
    assert "dipcontrol.sim.batch" in GRAPH["dipcontrol.robustness"]
    assert "dipcontrol.sim" in GRAPH["dipcontrol.robustness"]  # the parent package of sim.batch
    assert "dipcontrol.sim" not in GRAPH["dipcontrol.sim.core"]  # ... but not from inside it


def test_no_import_cycle():
    assert _cycles() == []


def test_simulation_stages_import_only_to_their_left():
    """model -> linearisation -> controllers -> sim -> metrics; sim does not import the CLI,
    the runner, tuning or the robustness analyses."""
    later = (
        "dipcontrol.cli",
        "dipcontrol.runner",
        "dipcontrol.tuning",
        "dipcontrol.robustness",
        "dipcontrol.report",
        "dipcontrol.scenario",
    )
    for name, deps in GRAPH.items():
        if name.startswith(
            (
                "dipcontrol.sim",
                "dipcontrol.controllers",
                "dipcontrol.model",
                "dipcontrol.metrics",
                "dipcontrol.estimation",
            )
        ):
            assert not [d for d in deps if d.startswith(later)], name
    assert not [d for d in GRAPH["dipcontrol.tuning.objectives"] if d in ("dipcontrol.robustness",)]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_name_is_imported_across_modules(name):
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dipcontrol"):
            private = [
                a.name
                for a in node.names
                if a.name.startswith("_") and node.module != "dipcontrol" and a.name != "__version__"
            ]
            assert not private, f"{name} imports {private} from {node.module}"
