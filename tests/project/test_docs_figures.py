"""The documentation's figures (docs/figures.py): every entry is a PNG of the documented size in the
built site (the build's hook draws them, ``docs/hooks.py``)."""

from __future__ import annotations

import importlib.util
import struct
from pathlib import Path

import pytest
from _helpers import ROOT

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _figures_module():
    spec = importlib.util.spec_from_file_location("dipcontrol_docs_figures", ROOT / "docs" / "figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FIGURES = _figures_module()


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the PNG's IHDR chunk (read here, not by the code under test)."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def test_every_capability_page_has_its_figure():
    pages = ["balance", "tune", "rig-and-lqg", "swing-up", "nmpc", "mujoco-gym", "pareto"]
    assert sorted(FIGURES.FIGURES) == sorted(f"{p}.png" for p in pages)
    for page in pages:
        text = (ROOT / "docs" / f"{page}.md").read_text(encoding="utf-8")
        assert f"(generated/{page}.png)" in text, f"docs/{page}.md does not show generated/{page}.png"


@pytest.mark.slow
@pytest.mark.parametrize("name", list(FIGURES.FIGURES))
def test_figure_is_a_png_of_the_documented_width(name, site):
    path = site / "generated" / name
    assert path.stat().st_size > 10_000, f"{name} is nearly empty"
    width, height = _png_size(path)
    assert width == 800  # WIDTH_PX, as the module docstring states
    assert 300 <= height <= 1000
