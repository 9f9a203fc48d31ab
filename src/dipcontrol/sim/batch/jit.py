"""How the batch kernels are compiled: Numba options and the key of their on-disk cache.

Numba's cache checks only the time stamp of the file that defines a kernel, so each kernel is a
closure over :func:`physics_key`, a hash of every source text it compiles (the cell's value
enters Numba's cache index): a changed physics, step rule or constant recompiles instead of
loading stale machine code.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import types
from collections.abc import Callable, Mapping
from pathlib import Path

import numba

from dipcontrol.model import _generated as gen
from dipcontrol.model.plant import solve_symmetric3
from dipcontrol.sim.rig import velocity_estimate

FASTMATH = {"contract", "nsz", "arcp", "afn"}
"""LLVM fast-math flags of the kernels: fused multiply-add, no signed zeros, reciprocals. Not
``nnan``/``ninf`` (the kernels test for non-finite states) nor ``reassoc`` (it would undo
the Cody-Waite reduction of :func:`~dipcontrol.sim.batch.physics.sincos`)."""

COMPILED_MODULES = ("bands", "block_kernel", "chain_physics", "ideal_kernel", "jit", "physics", "result")
"""Modules of this package whose text the kernels compile: those that define jitted functions
or overloads, and the package modules they take compiled-in constants from."""


def compiled_sources() -> dict[str, str]:
    """The source texts the kernels compile, by file (or function) name.

    The files of :data:`COMPILED_MODULES`, the generated model module (``mass_matrix`` and
    ``forcing``), :func:`dipcontrol.model.plant.solve_symmetric3` and
    :func:`dipcontrol.sim.rig.velocity_estimate`.
    """
    here = Path(__file__).parent
    texts = {
        f"sim/batch/{name}.py": (here / f"{name}.py").read_text(encoding="utf-8") for name in COMPILED_MODULES
    }
    texts["model/_generated.py"] = inspect.getsource(gen)
    texts["model/plant.py:solve_symmetric3"] = inspect.getsource(solve_symmetric3)
    texts["sim/rig.py:velocity_estimate"] = inspect.getsource(velocity_estimate)
    return texts


def cache_key(sources: Mapping[str, str]) -> str:
    """SHA-256 hex digest of the named source texts (independent of their order)."""
    digest = hashlib.sha256()
    for name in sorted(sources):
        for part in (name, sources[name]):
            digest.update(part.encode())
            digest.update(b"\0")
    return digest.hexdigest()


@functools.cache
def physics_key() -> str:
    """:func:`cache_key` of :func:`compiled_sources`, computed once per process."""
    return cache_key(compiled_sources())


def compile_kernel(kernel: Callable) -> numba.core.registry.CPUDispatcher:
    """``kernel`` compiled as a cached, parallel Numba function with :data:`FASTMATH`."""
    return numba.njit(cache=True, parallel=True, fastmath=FASTMATH, error_model="numpy")(kernel)


def rebind(func: types.FunctionType, **names: object) -> types.FunctionType:
    """A copy of the Python function ``func`` with the globals ``names`` replaced.

    Numba freezes globals as compile-time constants and resolves callees by name, so a kernel
    compiled from the copy has other sizes (the chain's N) or other physics built in.
    """
    scope = dict(func.__globals__, **names)
    return types.FunctionType(func.__code__, scope, func.__name__, func.__defaults__, func.__closure__)


def rebound(
    dispatcher: numba.core.registry.CPUDispatcher, **names: object
) -> numba.core.registry.CPUDispatcher:
    """A jitted function (same options) compiled from :func:`rebind` of ``dispatcher``'s Python source."""
    options = {k: v for k, v in dispatcher.targetoptions.items() if k != "nopython"}  # njit's own
    return numba.njit(**options)(rebind(dispatcher.py_func, **names))
