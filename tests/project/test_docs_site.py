"""The documentation site: the build's hook (figures, notebooks, API checks), the API reference's
coverage of every public name, and the built site in headless Chromium.

The tests that need a built site use ``site/`` when ``make docs`` made it from the current
sources, and otherwise build one into a temporary folder (a few minutes: the notebooks run).
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util
import inspect
import os
import re
import textwrap
from html.parser import HTMLParser
from pathlib import Path

import pytest
from _browser import NO_CHROMIUM, chromium, dump_dom
from _helpers import ROOT, mkdocs_build

SRC, DOCS = ROOT / "src", ROOT / "docs"
PACKAGE = SRC / "dipcontrol"
#: A module's ``::: dotted.name`` line in an API page.
DIRECTIVE = re.compile(r"^:::\s+([\w.]+)\s*$", re.MULTILINE)
#: The capability pages that the navigation lists (their titles in mkdocs.yml).
CAPABILITIES = ["Balance", "Tune", "Rig and LQG", "Swing-up", "NMPC", "MuJoCo and Gymnasium", "Pareto fronts"]
NOTEBOOKS = sorted(p.stem for p in (ROOT / "examples" / "notebooks").glob("*.ipynb"))


def _load_hooks():
    spec = importlib.util.spec_from_file_location("dipcontrol_docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks = _load_hooks()


# --- the hook ------------------------------------------------------------------------------------


def _figures_module(folder: Path, body: str) -> Path:
    path = folder / "figures.py"
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


SQUARES = """
    import matplotlib.pyplot as plt

    def _square(path):
        fig, ax = plt.subplots(figsize=(2, 2))
        ax.plot([0, 1, 1, 0, 0], [0, 0, 1, 1, 0])
        fig.savefig(path)

    FIGURES = {"one.png": _square, "two.svg": _square}
"""


def test_hook_draws_every_figure_of_the_figures_module(tmp_path):
    figures = _figures_module(tmp_path, SQUARES)
    written = hooks.draw_figures(figures, tmp_path / "out")
    assert [p.name for p in written] == ["one.png", "two.svg"]
    assert (tmp_path / "out" / "one.png").read_bytes().startswith(b"\x89PNG")
    assert b"<svg" in (tmp_path / "out" / "two.svg").read_bytes()
    # drawn again, the same bytes: `mkdocs serve` rewrites nothing, so it does not rebuild in a loop
    again = hooks.draw_figures(figures, tmp_path / "again")
    assert [p.read_bytes() for p in again] == [p.read_bytes() for p in written]


def test_hook_without_a_figures_module_draws_nothing(tmp_path):
    assert hooks.draw_figures(tmp_path / "figures.py", tmp_path / "out") == []
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("FIGURES = {'a.png': lambda path: None}", "saved nothing"),
        ("FIGURES = {'../a.png': lambda path: None}", "not a plain file name"),
    ],
)
def test_hook_refuses_a_figure_it_cannot_place(tmp_path, body, message):
    with pytest.raises((RuntimeError, ValueError), match=message):
        hooks.draw_figures(_figures_module(tmp_path, body), tmp_path / "out")


def test_sync_writes_only_what_changed_and_removes_what_is_gone(tmp_path):
    fresh, target = tmp_path / "fresh", tmp_path / "target"
    (fresh / "notebooks").mkdir(parents=True)
    (fresh / "a.png").write_bytes(b"a")
    (fresh / "notebooks" / "n.ipynb").write_bytes(b"{}")
    hooks.sync(fresh, target)
    (target / "stale.png").write_bytes(b"old")
    (target / "gone").mkdir()
    (target / "gone" / "x.png").write_bytes(b"x")
    os.utime(target / "a.png", (0, 0))
    (fresh / "notebooks" / "n.ipynb").write_bytes(b'{"cells": []}')
    hooks.sync(fresh, target)
    assert sorted(str(p.relative_to(target)) for p in target.rglob("*")) == [
        "a.png",
        "notebooks",
        "notebooks/n.ipynb",
    ]
    assert (target / "a.png").stat().st_mtime == 0  # unchanged: not rewritten
    assert (target / "notebooks" / "n.ipynb").read_bytes() == b'{"cells": []}'


def test_a_page_shows_a_figure_that_the_build_made(tmp_path):
    """A small site with the hook: the page's image exists only because the build drew it;
    without the hook, ``--strict`` fails on the missing image."""
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text("# Home\n\n![one](generated/one.png)\n", encoding="utf-8")
    _figures_module(docs, SQUARES)
    config = tmp_path / "mkdocs.yml"
    exclude = "exclude_docs: |\n  /figures.py\n"
    config.write_text(f"site_name: t\nhooks: [{DOCS / 'hooks.py'}]\n{exclude}", encoding="utf-8")
    built = mkdocs_build(config, tmp_path / "site", "--strict")
    assert built.returncode == 0, built.stderr
    assert (tmp_path / "site" / "generated" / "one.png").read_bytes().startswith(b"\x89PNG")
    assert 'src="generated/one.png"' in (tmp_path / "site" / "index.html").read_text(encoding="utf-8")
    assert not (tmp_path / "site" / "figures.py").exists()
    # the same site without the hook (and a fresh docs/ folder): the image is missing
    (docs / "generated" / "one.png").unlink()
    config.write_text(f"site_name: t\n{exclude}", encoding="utf-8")
    unhooked = mkdocs_build(config, tmp_path / "site2", "--strict")
    assert unhooked.returncode != 0 and "generated/one.png" in unhooked.stderr


# --- the API reference's pages and the public names ----------------------------------------------


def _modules() -> list[str]:
    """The package's modules, from the files: no private ones, no __main__, no generated code."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        parts = parts[:-1] if parts[-1] == "__init__" else parts
        if not any(p.startswith("_") for p in parts):
            names.append(".".join(parts))
    return names


def _directives() -> list[str]:
    pages = sorted((DOCS / "api").glob("*.md"))
    return [m for page in pages for m in DIRECTIVE.findall(page.read_text("utf-8"))]


def test_cross_references_link_to_the_documented_object(tmp_path, caplog):
    """reST roles in docstrings become links: by full path, by a re-export's home, by a unique
    short name; a full dipcontrol path that names nothing documented is a broken reference."""
    api = tmp_path / "api" / "sim" / "index.html"
    anchors = {
        "dipcontrol.sim.core.simulate": api,
        "dipcontrol.sim.trajectory.Trajectory": api,
        "dipcontrol.interop.mujoco.simulate": api,
    }
    page = tmp_path / "index.html"

    def render(html):
        return hooks.ROLE.sub(lambda m: hooks.cross_reference(m, page=page, anchors=anchors), html)

    linked = render(":class:<code>~dipcontrol.sim.trajectory.Trajectory</code>")
    assert (
        linked
        == '<a href="api/sim/index.html#dipcontrol.sim.trajectory.Trajectory"><code>Trajectory</code></a>'
    )
    assert "#dipcontrol.sim.core.simulate" in render(":func:<code>dipcontrol.simulate</code>")  # its home
    assert "#dipcontrol.sim.trajectory.Trajectory" in render(":class:<code>.trajectory.Trajectory</code>")
    assert render(":func:<code>simulate</code>") == "<code>simulate</code>"  # two objects: no link
    with caplog.at_level("WARNING"):
        assert render(":func:<code>dipcontrol.sim.nothing</code>") == "<code>dipcontrol.sim.nothing</code>"
    assert "broken reference dipcontrol.sim.nothing" in caplog.text


def test_the_api_pages_document_each_module_once():
    directives = _directives()
    assert sorted(directives) == sorted(_modules())  # a new module without a page fails here
    assert len(set(directives)) == len(directives)
    assert "dipcontrol.model.plant" in directives and "dipcontrol.sim.batch.jit" in directives
    assert hooks.documented_modules(DOCS / "api") == directives
    assert hooks.package_modules(SRC) == _modules()


def test_the_nav_lists_every_page():
    nav = re.findall(r":\s*([\w./-]+\.(?:md|ipynb))\s*$", (ROOT / "mkdocs.yml").read_text("utf-8"), re.M)
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md") if "generated" not in p.parts}
    assert pages <= set(nav), sorted(pages - set(nav))
    assert {f"generated/notebooks/{stem}.ipynb" for stem in NOTEBOOKS} <= set(nav)
    assert len(NOTEBOOKS) == 4


def test_every_public_name_has_a_docstring():
    """What ``mkdocs build --strict`` refuses (the hook warns): a public module, a public class or
    function of a module, or a name in an ``__all__``, without a docstring (``#:`` for a constant)."""
    missing = hooks.undocumented(SRC)
    assert not missing, f"{len(missing)} public names without a docstring:\n" + "\n".join(missing)


@functools.cache
def _module_body(module: str) -> list[ast.stmt]:
    """The top-level statements of a dipcontrol module's source (parsed once)."""
    path = SRC / Path(*module.split("."))
    path = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    return ast.parse(path.read_text("utf-8")).body


def _public_names() -> dict[str, str]:
    """Each public name of dipcontrol -> the anchor id of its entry in the API reference.

    The modules, the public classes and functions each module defines (read with ``ast``), and the
    names of each package's and module's ``__all__`` (imported: lazy exports resolve on access),
    each at the path of the module that defines it.
    """
    names: dict[str, str] = {}
    for module in _modules():
        names[module] = module
        body = _module_body(module)
        for node in body:
            if isinstance(node, (ast.ClassDef, ast.FunctionDef)) and not node.name.startswith("_"):
                names[f"{module}.{node.name}"] = f"{module}.{node.name}"
        if not any(isinstance(n, ast.Name) and n.id == "__all__" for node in body for n in ast.walk(node)):
            continue
        loaded = importlib.import_module(module)
        for name in loaded.__all__:
            if name.startswith("__"):  # __version__
                continue
            value = getattr(loaded, name)
            if inspect.isclass(value) or inspect.isfunction(value):
                names[f"{module}.{name}"] = f"{value.__module__}.{value.__qualname__}"
            else:  # a constant
                names[f"{module}.{name}"] = _defined_at(value, name)
    return names


def _defined_at(value, name: str) -> str:
    """The module that assigns ``name`` at its top level to ``value`` (a constant), as module.name."""
    for module in _modules():
        for node in _module_body(module):
            targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
            names = {n.id for t in targets if t is not None for n in ast.walk(t) if isinstance(n, ast.Name)}
            if name in names and getattr(importlib.import_module(module), name, None) is value:
                return f"{module}.{name}"
    raise AssertionError(f"no module of dipcontrol assigns {name}")


def _anchors(site: Path) -> set[str]:
    ids = set()
    for page in (site / "api").rglob("index.html"):
        ids.update(re.findall(r'\bid="(dipcontrol[\w.]*)"', page.read_text("utf-8")))
    return ids


@pytest.mark.slow
def test_every_public_name_has_a_page_in_the_api_reference(site):
    names = _public_names()
    assert {"dipcontrol.model.plant.DoublePendulumCart", "dipcontrol.sim.core.simulate"} <= set(names)
    assert names["dipcontrol.DoublePendulumCart"] == "dipcontrol.model.plant.DoublePendulumCart"
    assert names["dipcontrol.LQR"] == "dipcontrol.control.state_feedback.LQR"  # a lazy export
    assert names["dipcontrol.model.EQUILIBRIA"] == "dipcontrol.model.plant.EQUILIBRIA"
    anchors = _anchors(site)
    missing = sorted(f"{name} (#{anchor})" for name, anchor in names.items() if anchor not in anchors)
    assert not missing, f"{len(missing)} public names without an entry in the API reference: {missing}"


@pytest.mark.slow
def test_the_notebooks_are_executed_pages_with_their_plots(site):
    for stem in NOTEBOOKS:
        page = (site / "generated" / "notebooks" / stem / "index.html").read_text("utf-8")
        assert "data:image/png;base64," in page, stem  # a plot, drawn by the build's kernel
        assert "jp-OutputArea-output" in page, stem


@pytest.mark.slow
def test_the_changelog_page_is_the_changelog(site):
    page = (site / "changelog" / "index.html").read_text("utf-8")
    headings = re.findall(r"^#+ (.+)$", (ROOT / "CHANGELOG.md").read_text("utf-8"), re.M)
    assert headings and all(h.split("`")[0].strip() in page for h in headings[:5])


# --- in the browser ------------------------------------------------------------------------------


class _Dom(HTMLParser):
    """The text of the navigation's links, and of the rendered signatures, of one page."""

    def __init__(self):
        super().__init__()
        self.nav: list[str] = []
        self.signatures: list[str] = []
        self._open: list[tuple[str, list[str]]] = []  # (tag, the list its text goes to)

    def handle_starttag(self, tag, attrs):
        classes = (dict(attrs).get("class") or "").split()
        target = None
        if "md-nav__link" in classes:
            self.nav.append("")
            target = self.nav
        elif "doc-signature" in classes:
            self.signatures.append("")
            target = self.signatures
        if target is not None:
            self._open.append((tag, target))
        elif self._open and tag == self._open[-1][0]:
            self._open.append((tag, self._open[-1][1]))

    def handle_endtag(self, tag):
        if self._open and tag == self._open[-1][0]:
            self._open.pop()

    def handle_data(self, data):
        if self._open:
            target = self._open[-1][1]
            target[-1] += data


def _parse(dom: str) -> _Dom:
    page = _Dom()
    page.feed(dom)
    page.nav = [" ".join(t.split()) for t in page.nav]
    page.signatures = ["".join(t.split()) for t in page.signatures]
    return page


@pytest.mark.browser
@pytest.mark.slow
def test_the_site_in_chromium(site, tmp_path):
    if chromium() is None:
        pytest.skip(NO_CHROMIUM)
    home = _parse(dump_dom(site / "index.html", tmp_path))
    for title in [*CAPABILITIES, "Getting started", "Conventions", "Benchmarks", "Architecture"]:
        assert title in home.nav, (title, home.nav)
    for title in ["API reference", "model", "sim", "cli", "Notebooks", "Design notes", "Changelog"]:
        assert title in home.nav, (title, home.nav)
    api = _parse(dump_dom(site / "api" / "model" / "index.html", tmp_path))
    assert "API reference" in api.nav
    assert any(s.startswith("DoublePendulumCart(params") for s in api.signatures), api.signatures
    sim = _parse(dump_dom(site / "api" / "sim" / "index.html", tmp_path))
    wanted = re.compile(r"simulate\(plant.*,controller.*,x0.*,t_final.*,options.*=None,\*\*keywords")
    assert any(wanted.match(s) for s in sim.signatures), sim.signatures
