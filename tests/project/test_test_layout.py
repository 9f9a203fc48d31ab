"""The test suite mirrors the package: a folder of tests per subpackage, no test file outside one.

``pytest tests/sim`` is what a change in ``src/dipcontrol/sim`` runs; ``tests/project`` holds the
checks that cross every layer (architecture, docs site, README, notebooks).
"""

from __future__ import annotations

from _helpers import ROOT

TESTS = ROOT / "tests"
SUBPACKAGES = sorted(p.name for p in (ROOT / "src" / "dipcontrol").iterdir() if (p / "__init__.py").is_file())
#: The one folder of tests that belong to no single subpackage.
CROSS_CUTTING = "project"


def _test_folders() -> list[str]:
    return sorted(p.name for p in TESTS.iterdir() if p.is_dir() and list(p.glob("test_*.py")))


def test_every_subpackage_has_its_folder_of_tests():
    missing = [name for name in SUBPACKAGES if not list((TESTS / name).glob("test_*.py"))]
    assert not missing, f"subpackages without tests/<name>/test_*.py: {missing}"


def test_every_folder_of_tests_is_a_subpackage_or_the_cross_cutting_one():
    assert SUBPACKAGES, "no subpackage found under src/dipcontrol"
    assert set(_test_folders()) == {*SUBPACKAGES, CROSS_CUTTING}


def test_no_test_file_lies_outside_a_folder():
    assert not sorted(p.name for p in TESTS.glob("test_*.py"))


def test_test_file_names_are_unique_across_folders():
    """pytest imports each test file as a top-level module (rootdir-relative, no __init__.py)."""
    names = [p.name for p in TESTS.glob("*/test_*.py")]
    assert len(names) == len(set(names))
