"""The built documentation site, shared by the tests of the docs, the notebooks and the figures.

The site is built once per run: pytest-xdist sends every test that uses the ``site`` fixture to
one worker (the ``xdist_group`` below, with ``--dist loadgroup``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _helpers import ROOT, mkdocs_build

SRC, DOCS = ROOT / "src", ROOT / "docs"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "site" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("site"))


@pytest.fixture(scope="session")
def site(tmp_path_factory) -> Path:
    """The built site: ``site/`` if it is newer than every source, else a build into a tmp folder."""
    index = ROOT / "site" / "index.html"
    sources = [ROOT / "mkdocs.yml", ROOT / "CHANGELOG.md", *SRC.rglob("*.py")]
    sources += [p for p in DOCS.rglob("*") if p.is_file() and "generated" not in p.relative_to(DOCS).parts]
    sources += list((ROOT / "examples" / "notebooks").glob("*.ipynb"))
    if index.is_file() and index.stat().st_mtime >= max(p.stat().st_mtime for p in sources):
        return index.parent
    out = tmp_path_factory.mktemp("site")
    built = mkdocs_build(ROOT / "mkdocs.yml", out)  # not --strict: `make docs` is the strict build
    assert built.returncode == 0, built.stderr[-5000:]
    return out
