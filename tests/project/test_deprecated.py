"""The flat layout's module paths (0.1) still work for one release, with a DeprecationWarning."""

from __future__ import annotations

import importlib
import importlib.util
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from _helpers import ROOT

from dipcontrol._deprecated import MOVED

CHANGELOG = ROOT / "CHANGELOG.md"


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_path_warns_and_gives_the_same_objects(old):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*import from {MOVED[old][0]}"):
        module = importlib.import_module(old)
    for target in MOVED[old]:
        new = importlib.import_module(target)
        names = getattr(new, "__all__", None) or [n for n in vars(new) if not n.startswith("_")]
        assert names, target
        for name in names:
            assert getattr(module, name) is getattr(new, name), f"{old}.{name}"


def test_the_warning_points_at_the_importing_code():
    sys.modules.pop("dipcontrol.controllers", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from dipcontrol.controllers import LQR  # noqa: F401
    where = [Path(w.filename).name for w in caught if w.category is DeprecationWarning]
    assert where == [Path(__file__).name]


def test_import_dipcontrol_gym_still_registers_the_environment():
    pytest.importorskip("gymnasium", reason="the gym extra is not installed")
    code = (
        "import warnings; warnings.simplefilter('ignore');"
        "import gymnasium, dipcontrol.gym; gymnasium.make('dipcontrol/DoublePendulumCart-v0')"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_python_m_of_an_old_path_runs_the_new_module():
    """runpy takes the code of the new module, so ``python -m dipcontrol.codegen`` still works."""
    spec = importlib.util.find_spec("dipcontrol.codegen")
    new = importlib.util.find_spec("dipcontrol.model.codegen")
    assert spec.loader.get_code("dipcontrol.codegen").co_filename == new.origin


def test_the_changelog_lists_every_move():
    text = CHANGELOG.read_text(encoding="utf-8")
    for old, targets in MOVED.items():
        assert f"`{old}`" in text, old
        for target in targets:
            assert f"`{target}`" in text, target
