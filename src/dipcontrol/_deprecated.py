"""The module paths of the flat layout (0.1), kept for one release as deprecated aliases.

Importing ``dipcontrol.controllers`` (say) warns with a :class:`DeprecationWarning` naming the
new home and gives a module whose public names are those of the new modules: the same objects,
so ``isinstance`` and identity hold. ``python -m dipcontrol.codegen`` still runs the generator.
One finder on ``sys.meta_path`` serves every old path, so that no package folder is padded with
shim files; ``CHANGELOG.md`` lists the same moves.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
import warnings
from typing import Any

MOVED: dict[str, tuple[str, ...]] = {
    "dipcontrol._validation": ("dipcontrol.validation",),
    "dipcontrol.serialization": ("dipcontrol.formats",),
    "dipcontrol.params": ("dipcontrol.model.params",),
    "dipcontrol.symbolic": ("dipcontrol.model.symbolic",),
    "dipcontrol.codegen": ("dipcontrol.model.codegen",),
    "dipcontrol.linear": ("dipcontrol.model.linear",),
    "dipcontrol.casadi_model": ("dipcontrol.model.casadi_model",),
    "dipcontrol.contract": ("dipcontrol.control.contract",),
    "dipcontrol.controllers": ("dipcontrol.control.state_feedback", "dipcontrol.control.time_varying"),
    "dipcontrol.tvlqr": ("dipcontrol.control.tvlqr",),
    "dipcontrol.nmpc": ("dipcontrol.control.nmpc",),
    "dipcontrol.presets": ("dipcontrol.control.presets", "dipcontrol.analysis.paper"),
    "dipcontrol.ekf": ("dipcontrol.estimation.ekf", "dipcontrol.estimation.output_feedback"),
    "dipcontrol.sim.effects": ("dipcontrol.sim.rig",),
    "dipcontrol.metrics": ("dipcontrol.analysis.metrics", "dipcontrol.sim.outcome"),
    "dipcontrol.performance": ("dipcontrol.analysis.evaluation",),
    "dipcontrol.recovery": ("dipcontrol.analysis.equal_tilt",),
    "dipcontrol.robustness": ("dipcontrol.analysis.robustness",),
    "dipcontrol.comparison": ("dipcontrol.analysis.paper",),
    "dipcontrol.swingup": ("dipcontrol.workflows.swingup", "dipcontrol.analysis.swingup_robustness"),
    "dipcontrol.mujoco": ("dipcontrol.interop.mujoco",),
    "dipcontrol.gym": ("dipcontrol.interop.gym",),
    "dipcontrol.animation": ("dipcontrol.viz.animation",),
    "dipcontrol.report": ("dipcontrol.viz.report",),
    "dipcontrol.scenario": ("dipcontrol.io.scenario", "dipcontrol.io.controller_spec"),
    "dipcontrol.staging": ("dipcontrol.io.results",),
    "dipcontrol.runner": ("dipcontrol.workflows.run",),
}
"""Old module path -> the modules that now hold its public names (first one first)."""


class _AliasLoader(importlib.abc.Loader):
    """Makes the old module: the new modules' public names, with a DeprecationWarning."""

    def __init__(self, old: str, targets: tuple[str, ...]) -> None:
        self.old, self.targets = old, targets

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        module = types.ModuleType(spec.name, f"Deprecated alias of {', '.join(self.targets)}.")
        for target in reversed(self.targets):
            new = importlib.import_module(target)
            names = getattr(new, "__all__", None) or [n for n in vars(new) if not n.startswith("_")]
            module.__dict__.update({n: getattr(new, n) for n in names})
        return module

    def exec_module(self, module: types.ModuleType) -> None:
        warnings.warn(
            f"{self.old} is deprecated and will be removed in the next release; "
            f"import from {' or '.join(self.targets)}",
            DeprecationWarning,
            stacklevel=2,  # the importing line (warnings skips the import machinery's frames)
        )

    def get_code(self, fullname: str) -> Any:
        """The first target's code, so that ``python -m OLD`` runs the new module."""
        spec = importlib.util.find_spec(self.targets[0])
        return spec.loader.get_code(self.targets[0])


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname not in MOVED:
            return None
        targets = MOVED[fullname]
        origin = importlib.util.find_spec(targets[0]).origin
        return importlib.util.spec_from_loader(fullname, _AliasLoader(fullname, targets), origin=origin)


def install() -> None:
    """Put the finder on ``sys.meta_path`` once."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.append(_AliasFinder())
