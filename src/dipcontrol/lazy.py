"""Lazily loaded package exports: a package names its public objects without importing them.

``__getattr__ = lazy_exports(__name__, {"name": "module", ...})`` in a package's ``__init__``
imports ``module`` on the first access of ``package.name`` (PEP 562), so that importing the
package stays light (no SciPy, Numba, CasADi or Matplotlib until they are used).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from typing import Any


def lazy_exports(package: str, table: dict[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` that loads ``table[name]`` (a module path) on first access."""

    def load(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(table[name]), name)
        setattr(sys.modules[package], name, value)
        return value

    return load
