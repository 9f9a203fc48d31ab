"""The example notebooks execute without error (nbclient, a fresh kernel each)."""

from __future__ import annotations

import os

import pytest
from _helpers import ROOT

nbformat = pytest.importorskip("nbformat", reason="the notebooks extra is not installed")
nbclient = pytest.importorskip("nbclient", reason="the notebooks extra is not installed")
pytest.importorskip("ipykernel", reason="the notebooks extra is not installed")

NOTEBOOKS = sorted((ROOT / "examples" / "notebooks").glob("*.ipynb"))
SRC = str(ROOT / "src")
#: Seconds one cell may run before nbclient stops the kernel (the longest cell takes ~20 s).
CELL_TIMEOUT = 1800


def test_there_are_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04"]


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    # the kernel imports this checkout's dipcontrol, and writes nothing beside the notebook
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [SRC, os.environ.get("PYTHONPATH")])))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(path, as_version=4)
    # a cell's time limit only stops a hung kernel: no loaded machine comes near it (speed is
    # measured in benchmarks/, never asserted here)
    nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    shown = {k for o in outputs if o.output_type in ("display_data", "execute_result") for k in o.data}
    assert "image/png" in shown or "text/html" in shown  # the plots display inline
