"""Generate :mod:`dipcontrol.model._generated` (NumPy) and :mod:`dipcontrol.model._generated_casadi` (CasADi).

The numeric path never imports SymPy: this module turns :func:`dipcontrol.model.symbolic.derive`
into plain arithmetic with common subexpressions eliminated and writes it to committed modules.
Both backends are printed from the same expressions by the same printer; only the module that
supplies ``sin`` and ``cos`` differs (NumPy's ufuncs, or CasADi's symbolic ``sin``/``cos``, so the
trajectory optimiser of :mod:`dipcontrol.planning.plan` differentiates the very same equations).
A test regenerates both sources and fails if either differs from the committed file.
Run ``python -m dipcontrol.model.codegen`` after changing the derivation.

Every generated function takes the parameter tuple ``p`` (order of
:data:`dipcontrol.model.symbolic.PARAM_NAMES`) and scalars or NumPy arrays, and returns a tuple of
scalars or arrays; constant entries stay Python numbers (callers broadcast). The functions use
only ``sin``/``cos`` and arithmetic, so Numba can compile them unchanged.
"""

from __future__ import annotations

from pathlib import Path

import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from dipcontrol.model.symbolic import PARAM_NAMES, SymbolicModel, derive

TARGET = Path(__file__).with_name("_generated.py")
"""The generated NumPy module that :func:`main` writes."""
CASADI_TARGET = Path(__file__).with_name("_generated_casadi.py")
"""The CasADi backend: the same functions with CasADi's sin and cos (SX or MX arguments)."""

_HEADER = '''"""Equations of motion generated from the Lagrangian by :mod:`dipcontrol.model.codegen`.

Do not edit: run ``python -m dipcontrol.model.codegen`` to regenerate (a test checks it is current).
Generated with SymPy {version}.{extra}
"""

from {module} import cos, sin

'''
_BACKENDS = {
    "numpy": ("numpy", ""),
    "casadi": (
        "casadi",
        "\nCasADi backend: imported only by the trajectory optimiser, never by ``import dipcontrol``.",
    ),
}


class _Printer(NumPyPrinter):
    """NumPy printer that writes ``sin(x)`` instead of ``numpy.sin(x)``."""

    def __init__(self) -> None:
        super().__init__({"fully_qualified_modules": False, "inline": True})


def _function(name: str, doc: str, args: list[sp.Symbol], exprs: list[sp.Expr]) -> str:
    printer = _Printer()
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c"), optimizations="basic")
    lines = [
        f"def {name}(p, {', '.join(str(a) for a in args)}):",
        f'    """{doc}"""',
        f"    {', '.join(PARAM_NAMES)} = p",
    ]
    lines += [f"    {sym} = {printer.doprint(expr)}" for sym, expr in replacements]
    outs = ", ".join(printer.doprint(e) for e in reduced)
    lines.append(f"    return ({outs},)")
    return "\n".join(lines) + "\n"


def generate_source(model: SymbolicModel | None = None, backend: str = "numpy") -> str:
    """Python source of the generated module for ``backend`` ("numpy" or "casadi"), as a string.

    The CasADi module holds ``mass_matrix`` and ``forcing`` (what a collocation needs; CasADi
    differentiates them itself), the NumPy module every function.
    """
    if backend not in _BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {', '.join(_BACKENDS)}")
    m = model or derive()
    x, th1, th2 = m.q
    xd, th1d, th2d = m.qd
    state = [x, xd, th1, th1d, th2, th2d]
    mm = m.mass_matrix
    residual = mm * m.qdd - m.forcing
    dr_dq = residual.jacobian(m.q)
    dr_dqd = residual.jacobian(m.qd)
    dr_du = residual.diff(m.u)
    point_names = ("cart", "com1", "hinge2", "com2", "tip")
    parts = [
        _function(
            "mass_matrix",
            "Upper triangle (m11, m12, m13, m22, m23, m33) of M(q).",
            [th1, th2],
            [mm[0, 0], mm[0, 1], mm[0, 2], mm[1, 1], mm[1, 2], mm[2, 2]],
        ),
        _function(
            "forcing",
            "Right-hand side F(q, qd, u) of M(q) qdd = F, as (F1, F2, F3).",
            [*state, m.u],
            list(m.forcing),
        ),
        _function("energy", "Kinetic and potential energy (T, V) in J.", state, [m.T, m.V]),
        _function(
            "points",
            "x, y of " + ", ".join(point_names) + " (m), flattened.",
            [x, th1, th2],
            [c for n in point_names for c in m.points[n]],
        ),
        _function(
            "residual_jacobian",
            "Row-major dR/dq (3x3), dR/dqd (3x3), dR/du (3) of R = M(q) qdd - F.",
            [*state, *m.qdd, m.u],
            [*dr_dq, *dr_dqd, *dr_du],
        ),
    ]
    if backend == "casadi":
        parts = parts[:2]
    module, extra = _BACKENDS[backend]
    return _HEADER.format(version=sp.__version__, module=module, extra=extra) + "\n\n".join(parts)


def main() -> None:
    """Regenerate the committed modules."""
    TARGET.write_text(generate_source(), encoding="utf-8")
    CASADI_TARGET.write_text(generate_source(backend="casadi"), encoding="utf-8")


if __name__ == "__main__":
    main()
