"""The example notebooks execute without error: the site's build runs each in a fresh kernel
(mkdocs-jupyter, ``execute: true`` and ``allow_errors: false`` in mkdocs.yml, so a cell that
raises fails the build), and its pages carry what the notebooks displayed."""

from __future__ import annotations

import re

import pytest
from _helpers import ROOT

NOTEBOOKS = sorted((ROOT / "examples" / "notebooks").glob("*.ipynb"))
MKDOCS = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")


def test_there_are_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04"]


def test_the_build_executes_the_notebooks_and_refuses_errors():
    assert re.search(r"^\s*execute: true$", MKDOCS, re.M)
    assert re.search(r"^\s*allow_errors: false$", MKDOCS, re.M)


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, site):
    page = (site / "generated" / "notebooks" / path.stem / "index.html").read_text("utf-8")
    assert "jp-OutputArea-output" in page  # the cells ran and their outputs are on the page
    assert "data:image/png;base64," in page or "<table" in page  # the plots display inline
    assert "Traceback (most recent call last)" not in page
