"""The package's architecture: layers import one way, no cycle, no private name crosses a module.

The import graph is read from the source with :mod:`ast` (every ``import`` statement,
function-level ones included, and the module paths of ``lazy_exports(__name__, {...})`` tables,
which are imports on first use; only imports under ``if TYPE_CHECKING:`` are left out, as they
never run). Importing ``a.b.c`` also runs the package ``a.b``, so that edge is counted too,
except from a module inside ``a.b`` itself (Python has initialised a package before any of its
submodules runs, so those edges cannot close a cycle at import time).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from _helpers import ROOT

SRC = ROOT / "src" / "dipcontrol"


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
        elif isinstance(node, ast.Call) and getattr(node.func, "id", None) == "lazy_exports":
            table = node.args[1]
            if isinstance(table, ast.Name):  # a module-level dict given by name
                table = next(
                    n.value
                    for n in ast.parse(path.read_text(encoding="utf-8")).body
                    if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", None) == table.id
                )
            targets = [v.value for v in table.values if isinstance(v, ast.Constant)]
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


#: The layers, bottom first. A module may import its own layer and the layers below it; within
#: a layer the graph must have no cycle (test_no_import_cycle). The package ``dipcontrol`` itself
#: (the short public surface, and the aliases of the old paths) sits on top.
LAYERS: list[tuple[str, ...]] = [
    (
        "dipcontrol.errors",
        "dipcontrol.interrupts",
        "dipcontrol.validation",
        "dipcontrol.formats",
        "dipcontrol.lazy",
        "dipcontrol.blas",
    ),
    ("dipcontrol.model",),
    ("dipcontrol.control", "dipcontrol.estimation"),
    ("dipcontrol.sim",),
    ("dipcontrol.planning", "dipcontrol.analysis", "dipcontrol.tuning"),
    ("dipcontrol.interop", "dipcontrol.viz", "dipcontrol.io"),
    ("dipcontrol.hardware",),
    ("dipcontrol.workflows",),
    ("dipcontrol.cli", "dipcontrol.__main__"),
    ("dipcontrol", "dipcontrol._deprecated"),
]


def _layer(name: str) -> int:
    """Index in LAYERS of the longest package prefix of ``name``."""
    best, best_len = None, -1
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = i, len(prefix)
    assert best is not None, f"{name} is in no layer: add it to LAYERS"
    return best


def test_the_graph_sees_function_level_and_lazy_imports():
    """A check of the checker: known function-level and lazy imports are edges."""
    assert "dipcontrol.sim.batch" in GRAPH["dipcontrol.analysis.robustness"]
    assert "dipcontrol.sim" in GRAPH["dipcontrol.analysis.robustness"]  # the parent package of sim.batch
    assert "dipcontrol.sim" not in GRAPH["dipcontrol.sim.core"]  # ... but not from inside it
    assert "dipcontrol.interop.mujoco" in GRAPH["dipcontrol.workflows.run"]  # a function-level import
    assert "dipcontrol.analysis.robustness" in GRAPH["dipcontrol.analysis"]  # a lazy_exports table


def test_the_layer_checker_finds_an_upward_import():
    """A check of the checker: an import of viz from sim (as Trajectory.plot once did) is upward."""
    assert _layer("dipcontrol.viz.plots") > _layer("dipcontrol.sim.trajectory")
    assert _layer("dipcontrol.model.plant") == _layer("dipcontrol.model")
    assert _layer("dipcontrol.errors") == 0


def test_no_import_cycle():
    assert _cycles() == []


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_go_down_the_layers(name):
    upward = sorted(d for d in GRAPH[name] if _layer(d) > _layer(name))
    assert not upward, f"{name} (layer {_layer(name)}) imports from higher layers: {upward}"


def test_package_folders_hold_at_most_twelve_modules():
    for folder in [SRC, *(p for p in SRC.rglob("*") if p.is_dir() and (p / "__init__.py").exists())]:
        modules = [p for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
        assert len(modules) <= 12, f"{folder.relative_to(SRC.parent)} holds {len(modules)} modules"


def test_no_hand_written_module_is_over_650_lines():
    for path in SRC.rglob("*.py"):
        if path.name.startswith("_generated"):
            continue  # written by dipcontrol.model.codegen
        lines = len(path.read_text(encoding="utf-8").splitlines())
        assert lines <= 650, f"{path.relative_to(SRC.parent)} has {lines} lines"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_private_name_is_imported_across_modules(name):
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dipcontrol"):
            private = [
                a.name
                for a in node.names
                if a.name.startswith("_")
                and f"{node.module}.{a.name}" not in MODULES  # a private module, not a private name
                and a.name != "__version__"
            ]
            assert not private, f"{name} imports {private} from {node.module}"


@pytest.mark.slow
def test_no_near_copy_of_six_lines_across_modules():
    """pylint's duplicate-code check over the package (generated modules and tests exempt)."""
    pytest.importorskip("pylint", reason="the dev extra is not installed")
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pylint",
            "--disable=all",
            "--enable=duplicate-code",
            "--min-similarity-lines=6",
            "--ignore-patterns=_generated.*",
            "--score=n",
            str(SRC),
        ],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stdout


def test_no_package_exports_a_name_that_one_of_its_modules_has():
    """``package.name`` would be the export or the submodule depending on what was imported
    first (importing ``package.name`` sets the attribute), so no export shares a module's name."""
    for name, path in MODULES.items():
        if path.name != "__init__.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        exported = {
            elt.value
            for node in tree.body
            if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "__all__"
            for elt in getattr(node.value, "elts", [])
            if isinstance(elt, ast.Constant)
        }
        submodules = {m.rpartition(".")[2] for m in MODULES if m.rpartition(".")[0] == name}
        assert not exported & submodules, f"{name} exports {sorted(exported & submodules)}"
