"""The one results writer (dipcontrol.io.results.write_results): all or nothing, --force
replaces the folder whole, a non-empty folder is refused, the report is titled with the folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from dipcontrol.errors import ConfigError
from dipcontrol.io.results import DOCUMENTS, INPUTS, SCHEMA, inputs_toml, staged_folder, write_results

#: A minimal analysis document (the schema's keys but ``kind`` and ``versions``).
DOCUMENT = {
    "analysis": "roa",
    "status": "recovered",
    "message": "largest equal tilt recovered 5.00 deg",
    "results": [{"controller": "report", "max_equal_tilt_deg": 5.0, "u_max": 20.0}],
    "command": "dipcontrol analyze roa",
}


def _old_folder(tmp_path: Path) -> Path:
    out = tmp_path / "results"
    out.mkdir()
    (out / "old.txt").write_text("from an earlier run", encoding="utf-8")
    (out / "metrics.json").write_text("{}", encoding="utf-8")
    return out


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _no_staging_left(parent: Path) -> None:
    assert [p.name for p in parent.iterdir() if p.name.startswith(".dipcontrol-")] == []


def test_a_failure_inside_the_block_leaves_the_old_folder_untouched(tmp_path):
    out = _old_folder(tmp_path)
    before = _listing(out)
    with (
        pytest.raises(RuntimeError, match="half-way"),
        write_results(out, kind="analysis", document=DOCUMENT, force=True) as tmp,
    ):
        (tmp / "figure.png").write_bytes(b"not finished")
        raise RuntimeError("half-way")
    assert _listing(out) == before
    _no_staging_left(tmp_path)


def test_a_failure_while_finishing_leaves_nothing(tmp_path):
    out = tmp_path / "new"
    with pytest.raises(OSError), write_results(out, kind="analysis", document=DOCUMENT) as tmp:
        (tmp / "report.html").mkdir()  # the report cannot be written over a folder
    assert not out.exists()
    _no_staging_left(tmp_path)


def test_force_leaves_only_the_new_files(tmp_path):
    out = _old_folder(tmp_path)
    with write_results(out, kind="analysis", document=DOCUMENT, inputs="[analysis]\n", force=True) as tmp:
        (tmp / "roa-report.json").write_text("{}", encoding="utf-8")
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["roa-report.json", DOCUMENTS["analysis"], INPUTS["analysis"], "report.html"])
    written = json.loads((out / "result.json").read_text(encoding="utf-8"))
    assert written["kind"] == "analysis" and set(written) >= SCHEMA["analysis"]
    assert next(iter(written)) == "kind" and written["versions"]["python"]
    _no_staging_left(tmp_path)


def test_a_non_empty_folder_is_refused_without_force(tmp_path):
    out = _old_folder(tmp_path)
    before = _listing(out)
    with (
        pytest.raises(ConfigError, match="is not empty; choose another --out or add --force") as info,
        write_results(out, kind="analysis", document=DOCUMENT),
    ):
        raise AssertionError("the block must not run")
    assert "\n" not in str(info.value) and _listing(out) == before
    _no_staging_left(tmp_path)


def test_an_empty_folder_is_used_without_force(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    with write_results(out, kind="compare", report=False) as tmp:
        (tmp / "linear-cart.png").write_bytes(b"png")
    assert [p.name for p in out.iterdir()] == ["linear-cart.png"]


def test_the_report_is_titled_with_the_folder_not_the_staging(tmp_path):
    out = tmp_path / "my-roa"
    with write_results(out, kind="analysis", document=DOCUMENT) as tmp:
        assert tmp.name.startswith(".dipcontrol-") and tmp.parent == tmp_path
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "<h1>my-roa</h1>" in html and "<title>my-roa — dipcontrol report</title>" in html
    assert ".dipcontrol-" not in html


def test_the_folder_gets_the_usual_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        with write_results(tmp_path / "perm", kind="compare", report=False):
            pass
    finally:
        os.umask(umask)
    assert (tmp_path / "perm").stat().st_mode & 0o777 == 0o755  # not mkdtemp's 0700


def test_bad_kind_and_incomplete_document_write_nothing(tmp_path):
    with (
        pytest.raises(ValueError, match="unknown results kind 'plot'"),
        write_results(tmp_path / "a", kind="plot"),
    ):
        pass
    with (
        pytest.raises(RuntimeError, match=r"the tune document lacks .*nonlinear_status"),
        write_results(tmp_path / "b", kind="tune", document={"status": "fell", "command": None}),
    ):
        pass
    assert list(tmp_path.iterdir()) == []


def test_staged_folder_replaces_the_folder_whole(tmp_path):
    out = _old_folder(tmp_path)
    with staged_folder(out) as tmp:
        (tmp / "new.txt").write_text("new", encoding="utf-8")
    assert [p.name for p in out.iterdir()] == ["new.txt"]
    _no_staging_left(tmp_path)


def test_inputs_toml_drops_none_and_writes_arrays_as_lists():
    import numpy as np

    from dipcontrol.model.params import Params

    text = inputs_toml(
        "tune", {"u_max": None, "tilts_deg": np.array([5.0, 10.0]), "seed": 0}, Params(), "cmd"
    )
    assert text.startswith("# cmd\n[tune]\n") and "u_max" not in text
    assert "tilts_deg = [\n    5.0,\n    10.0,\n]" in text and "[params]\nM = 0.7" in text
