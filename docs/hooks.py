"""MkDocs hooks of the dipcontrol site (``hooks:`` in mkdocs.yml).

Before each build:

- the figures of ``docs/figures.py`` (``FIGURES``: file name -> a function that draws that figure
  and saves it to the path it is given) are drawn into ``docs/generated/``, so that a page shows
  ``![...](generated/balance.png)``; without ``docs/figures.py`` there are none;
- the notebooks of ``examples/notebooks/`` are copied to ``docs/generated/notebooks/``, where
  mkdocs-jupyter executes them (their kernel imports this checkout's ``src``);
- the API reference is checked: every module of ``dipcontrol`` has a ``::: module`` line in a page
  of ``docs/api/``, and every public name has a docstring. A miss is a warning, which fails
  ``mkdocs build --strict``.

:class:`CommentDocstrings` is a griffe extension (``extensions:`` of mkdocstrings in mkdocs.yml):
the ``#:`` comment above a module-level constant is that constant's docstring, as in the source.

After the build, the docstrings' cross-references (``:class:`~dipcontrol.sim.Trajectory```,
``:func:`simulate```, reST roles as the source writes them) become links to the objects' anchors
in the API reference: a full ``dipcontrol.`` path that names no documented object is a broken
reference, a warning; a short name links where it names exactly one documented object.

Nothing is kept between builds: every build draws every figure. A file is rewritten only when its
bytes change, so that ``mkdocs serve`` (which watches ``docs/``) does not rebuild in a loop.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import logging
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import griffe

log = logging.getLogger("mkdocs.hooks.dipcontrol")

#: The folder under ``docs/`` that the hook writes (git-ignored).
GENERATED = "generated"
#: The matplotlib backend of the notebooks' kernels: their plots are shown inline as PNG.
KERNEL_BACKEND = "module://matplotlib_inline.backend_inline"
#: A module's ``::: dotted.name`` line in an API page.
DIRECTIVE = re.compile(r"^:::\s+([\w.]+)\s*$", re.MULTILINE)


def _root(config) -> Path:
    return Path(config["config_file_path"]).resolve().parent


def on_config(config):
    """Put this checkout's ``src`` first on the path of the build and of the notebooks' kernels."""
    src = str(_root(config) / "src")
    if src not in sys.path:
        sys.path.insert(0, src)
    paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and p != src]
    os.environ["PYTHONPATH"] = os.pathsep.join([src, *paths])
    return config


def on_pre_build(config) -> None:
    root, docs = _root(config), Path(config["docs_dir"]).resolve()
    with tempfile.TemporaryDirectory(prefix="dipcontrol-docs-") as tmp:
        fresh = Path(tmp)
        draw_figures(docs / "figures.py", fresh)
        copy_notebooks(root / "examples" / "notebooks", fresh / "notebooks")
        sync(fresh, docs / GENERATED)
    # the kernels that mkdocs-jupyter starts later inherit this (the figures were drawn with Agg)
    os.environ["MPLBACKEND"] = KERNEL_BACKEND
    if (docs / "api").is_dir():
        for problem in api_problems(root / "src", docs / "api"):
            log.warning(problem)


def load_figures(figures_py: Path) -> dict[str, Callable[[Path], None]]:
    """The ``FIGURES`` of a figures module (file name -> drawing function); {} if there is none."""
    if not figures_py.is_file():
        return {}
    spec = importlib.util.spec_from_file_location("dipcontrol_docs_figures", figures_py)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    figures = module.FIGURES
    for name in figures:
        if Path(name).name != name:
            raise ValueError(f"{figures_py}: figure name {name!r} is not a plain file name")
    return dict(figures)


def draw_figures(figures_py: Path, out: Path) -> list[Path]:
    """Draw every figure of ``figures_py`` into ``out``; the paths written, in ``FIGURES`` order."""
    figures = load_figures(figures_py)
    if not figures:
        return []
    os.environ.setdefault("SOURCE_DATE_EPOCH", "0")  # no date in an SVG or PDF: the same bytes
    import matplotlib

    matplotlib.use("Agg", force=True)
    matplotlib.rcParams["svg.hashsalt"] = "dipcontrol-docs"
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, draw in figures.items():
        start = time.perf_counter()
        path = out / name
        draw(path)
        plt.close("all")
        if not path.is_file():
            raise RuntimeError(f"{figures_py}: FIGURES[{name!r}] saved nothing to {path}")
        log.info("figure %s drawn in %.1f s", name, time.perf_counter() - start)
        written.append(path)
    return written


def copy_notebooks(source: Path, out: Path) -> list[Path]:
    """Copy the ``*.ipynb`` of ``source`` into ``out``; the copies."""
    notebooks = sorted(source.glob("*.ipynb"))
    out.mkdir(parents=True, exist_ok=True)
    return [Path(shutil.copy2(nb, out / nb.name)) for nb in notebooks]


def sync(fresh: Path, target: Path) -> None:
    """Make ``target`` hold exactly the files of ``fresh``, writing only those whose bytes differ."""
    wanted = {p.relative_to(fresh) for p in fresh.rglob("*") if p.is_file()}
    if target.exists():
        for path in sorted(target.rglob("*"), reverse=True):
            rel = path.relative_to(target)
            if path.is_file() and rel not in wanted:
                path.unlink()
            elif path.is_dir() and not any(path.iterdir()):
                path.rmdir()
    for rel in sorted(wanted):
        new, old = fresh / rel, target / rel
        if old.is_file() and old.read_bytes() == new.read_bytes():
            continue
        old.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(new, old)


def package_modules(src: Path, package: str = "dipcontrol") -> list[str]:
    """The dotted names of the package's public modules (no ``_private`` ones, no ``__main__``)."""
    names = []
    for path in sorted((src / package).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if any(p.startswith("_") for p in parts):
            continue
        names.append(".".join(parts))
    return names


def documented_modules(api: Path) -> list[str]:
    """The ``::: name`` lines of the API pages, in page order."""
    return [m for page in sorted(api.glob("*.md")) for m in DIRECTIVE.findall(page.read_text("utf-8"))]


def api_problems(src: Path, api: Path) -> Iterator[str]:
    """What the API reference misses: modules without a page, public names without a docstring."""
    modules, documented = package_modules(src), documented_modules(api)
    for name in sorted(set(modules) - set(documented)):
        yield f"API reference: module {name} has no '::: {name}' line in {api}/*.md"
    for name in sorted(set(documented) - set(modules)):
        yield f"API reference: '::: {name}' in {api}/*.md is not a public module of dipcontrol"
    for path in undocumented(src):
        yield f"API reference: public name {path} has no docstring"


def undocumented(src: Path) -> list[str]:
    """Public modules of ``dipcontrol``, their public classes and functions, and the names of their
    ``__all__``, without a docstring, as griffe reads them (a lazy export is found by importing its
    package). Methods are not asked: a protocol's methods (``reset``, ``describe``) are documented
    by the protocol."""
    loader = griffe.GriffeLoader(
        search_paths=[str(src)], extensions=griffe.load_extensions(CommentDocstrings)
    )
    package = loader.load("dipcontrol")
    loader.resolve_aliases(external=False)
    missing: list[str] = []

    def visit(obj) -> None:
        if not obj.docstring:
            missing.append(obj.path)
        for name, member in obj.members.items():
            if name.startswith("_"):
                continue
            if member.is_alias:  # a name a package exports: asked where it is defined
                if name not in _exports(obj):
                    continue
                try:
                    target = member.final_target
                except griffe.AliasResolutionError:
                    missing.append(f"{member.path} (griffe finds no {member.target_path})")
                    continue
                if not target.docstring:
                    missing.append(f"{member.path} (= {target.path})")
            else:
                defined = obj.is_module and (member.is_class or member.is_function)
                if member.is_module or defined or (member.is_attribute and name in _exports(obj)):
                    visit(member)
        if obj.is_module and "__all__" in obj.members:
            missing.extend(_undocumented_lazy_exports(package, obj))

    visit(package)
    return sorted(set(missing))


def _undocumented_lazy_exports(package, module) -> Iterator[str]:
    """The names of ``module.__all__`` that it loads on first use, without a docstring where defined."""
    loaded = importlib.import_module(module.path)
    for name in loaded.__all__:
        if name.startswith("__") or name in module.members:
            continue
        value = getattr(loaded, name)
        if isinstance(getattr(value, "__module__", None), str) and hasattr(value, "__qualname__"):
            paths = [f"{value.__module__}.{value.__qualname__}"]
        else:  # a constant: the modules that assign it
            paths = [m.path + "." + name for m in _modules(package) if _assigns(m, name, value)]
        targets = [package.modules_collection.get_member(p) for p in paths if _has(package, p)]
        if not targets:
            yield f"{module.path}.{name} (griffe finds no definition of it)"
        elif not any(t.docstring for t in targets):
            yield f"{module.path}.{name} (= {targets[0].path})"


def _modules(module) -> Iterator:
    yield module
    for name, member in module.members.items():
        if not member.is_alias and member.is_module and not name.startswith("_"):
            yield from _modules(member)


def _assigns(module, name: str, value) -> bool:
    member = module.members.get(name)
    if member is None or member.is_alias or not member.is_attribute:
        return False
    return getattr(importlib.import_module(module.path), name, None) is value


def _has(package, path: str) -> bool:
    try:
        package.modules_collection.get_member(path)
    except (KeyError, ValueError):
        return False
    return True


class CommentDocstrings(griffe.Extension):
    """The ``#:`` comment lines right above a module-level assignment are its docstring."""

    def on_attribute_instance(self, *, node, attr, agent, **kwargs) -> None:
        if attr.docstring is not None or not attr.parent or not attr.parent.is_module or not attr.lineno:
            return
        lines = attr.parent.lines
        first = attr.lineno - 1  # the index of the line above the assignment
        while first > 0 and lines[first - 1].startswith("#:"):
            first -= 1
        comment = [line[2:].removeprefix(" ") for line in lines[first : attr.lineno - 1]]
        if comment:
            attr.docstring = griffe.Docstring(
                "\n".join(comment), lineno=first + 1, endlineno=attr.lineno - 1, parent=attr
            )


def _exports(obj) -> set[str]:
    """The names of a module's ``__all__`` that griffe could read (none if it is computed)."""
    return {str(e) for e in (getattr(obj, "exports", None) or ())}


#: A reST cross-reference as mkdocstrings renders it: the role, then the target in a code span.
ROLE = re.compile(r":(?:class|func|meth|attr|mod|data|exc|obj):<code>(~?)([\w.]+)</code>")
ANCHOR = re.compile(r'id="(dipcontrol[\w.]*)"')


def on_post_build(config) -> None:
    site = Path(config["site_dir"])
    pages = sorted(site.rglob("*.html"))
    anchors: dict[str, Path] = {}
    for page in pages:
        for name in ANCHOR.findall(page.read_text(encoding="utf-8")):
            anchors.setdefault(name, page)
    for page in pages:
        html = page.read_text(encoding="utf-8")
        linked = ROLE.sub(functools.partial(cross_reference, page=page, anchors=anchors), html)
        if linked != html:
            page.write_text(linked, encoding="utf-8")


def resolve(target: str, anchors: dict[str, Path]) -> str | None:
    """The anchor a reference names: itself; for a re-exported name (``dipcontrol.simulate``) the
    object's own home; else the one documented object whose name it ends (None: none or several)."""
    name = target.lstrip(".")
    if name in anchors:
        return name
    home = _home(name)
    if home in anchors:
        return home
    ends = [a for a in anchors if a.endswith("." + name)]
    return ends[0] if len(ends) == 1 else None


def _home(name: str) -> str | None:
    """``module.qualname`` of the class, function or method a dotted ``dipcontrol`` path names
    (through re-exports and inheritance), if any."""
    parts = name.split(".")
    if parts[0] != "dipcontrol":
        return None
    for cut in range(len(parts) - 1, 0, -1):  # the longest importable module, then attributes
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        qualname = getattr(obj, "__qualname__", None)
        module = getattr(obj, "__module__", None)
        return f"{module}.{qualname}" if qualname and module else None
    return None


def cross_reference(match: re.Match, *, page: Path, anchors: dict[str, Path]) -> str:
    """A link to the referenced object, or its name as code when it is not documented."""
    short, target = match.group(1) == "~", match.group(2)
    text = target.rsplit(".", 1)[-1] if short else target.lstrip(".")
    anchor = resolve(target, anchors)
    if anchor is None:
        private = any(part.startswith("_") for part in target.split("."))
        if target.startswith("dipcontrol.") and not private:
            log.warning(f"broken reference {target} in {page.name}: no documented object has that name")
        return f"<code>{text}</code>"
    href = os.path.relpath(anchors[anchor], page.parent).replace(os.sep, "/")
    return f'<a href="{href}#{anchor}"><code>{text}</code></a>'
