"""The generated physics compiled for the batch kernels, on angles given as (sin, cos) pairs.

:func:`rhs` is ``dz/dt`` of one state (a 6-tuple ``[x, xdot, theta1, theta1dot, theta2,
theta2dot]``, SI units) under a force ``u`` (N), from the generated ``mass_matrix`` and
``forcing`` and :func:`dipcontrol.model.plant.solve_symmetric3`, compiled unchanged but with
their ``sin``/``cos`` reading :class:`Angle` pairs made by one :func:`sincos` per angle.
"""

from __future__ import annotations

import math
import operator
import types
from collections import namedtuple

import numba
import numpy as np
from numba.extending import overload

from dipcontrol.model import _generated as gen
from dipcontrol.model.plant import solve_symmetric3

Angle = namedtuple("Angle", ("sin", "cos"))
"""An angle as its sine and cosine; ``a - b`` of two pairs is the pair of the difference."""


def _is_angle(ty: numba.types.Type) -> bool:
    return isinstance(ty, numba.types.NamedUniTuple) and ty.instance_class is Angle


@overload(operator.sub)
def _angle_difference(a, b):
    """``theta1 - theta2`` on two Angle pairs, by the difference formulas."""
    if _is_angle(a) and _is_angle(b):
        return lambda a, b: Angle(a.sin * b.cos - a.cos * b.sin, a.cos * b.cos + a.sin * b.sin)
    return None


@numba.njit(inline="always")
def _angle_sin(angle):
    return angle.sin


@numba.njit(inline="always")
def _angle_cos(angle):
    return angle.cos


def _compile_on_angles(func: types.FunctionType) -> numba.core.registry.CPUDispatcher:
    """Numba-compile a generated function with its ``sin``/``cos`` reading Angle pairs."""
    scope = dict(func.__globals__, sin=_angle_sin, cos=_angle_cos)
    return numba.njit(inline="always")(types.FunctionType(func.__code__, scope, func.__name__))


mass_matrix = _compile_on_angles(gen.mass_matrix)
"""The generated mass matrix ``M(q)``, compiled for the kernels."""
forcing = _compile_on_angles(gen.forcing)
"""The generated forcing vector ``F(q, qdot, u)``, compiled for the kernels."""
solve3 = numba.njit(inline="always")(solve_symmetric3)
"""The symmetric 3 x 3 solve of the model, compiled and inlined for the kernels."""

# Cody-Waite split of pi/2 (33 + 33 + 53 bits): k * _PIO2_1 and k * _PIO2_2 are exact for
# |k| < 2^20, so the reduced angle is exact to rounding for |theta| < 1.6e6 rad.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_TWO_OVER_PI = 2.0 / math.pi
# Taylor coefficients (-1)^j / n! of sin (n = 3, 5, ..., 15) and cos (n = 4, 6, ..., 16): on
# |r| <= pi / 4 the first term left out is below 5e-17 (sin) and 2e-18 (cos).
_S3, _S5, _S7, _S9, _S11, _S13, _S15 = ((-1) ** j / math.factorial(2 * j + 1) for j in range(1, 8))
_C4, _C6, _C8, _C10, _C12, _C14, _C16 = ((-1) ** j / math.factorial(2 * j) for j in range(2, 9))


@numba.njit(inline="always")
def sincos(a: float) -> tuple[float, float]:
    """``(sin a, cos a)`` within about an ulp, without branches or calls (so it vectorises)."""
    k = np.rint(a * _TWO_OVER_PI)
    r = ((a - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    r = min(max(r, -0.8), 0.8)  # bounded (not exact) beyond |a| ~ 1.6e6 rad
    r2 = r * r
    s = r + r * r2 * (_S3 + r2 * (_S5 + r2 * (_S7 + r2 * (_S9 + r2 * (_S11 + r2 * (_S13 + r2 * _S15))))))
    c = (
        1.0
        - 0.5 * r2
        + r2 * r2 * (_C4 + r2 * (_C6 + r2 * (_C8 + r2 * (_C10 + r2 * (_C12 + r2 * (_C14 + r2 * _C16))))))
    )
    q = k - 4.0 * np.floor(0.25 * k)  # quadrant 0..3 of a
    odd = (q == 1.0) | (q == 3.0)
    sa = c if odd else s
    ca = s if odd else c
    return (-sa if q >= 2.0 else sa), (-ca if (q == 1.0) | (q == 2.0) else ca)


@numba.njit(inline="always")
def rhs(p: tuple, z: tuple, u: float) -> tuple:
    """dz/dt (6-tuple) of the state z (6-tuple) under the force u, N; p: the 13 parameters."""
    th1 = Angle(*sincos(z[2]))
    th2 = Angle(*sincos(z[4]))
    m = mass_matrix(p, th1, th2)
    f = forcing(p, z[0], z[1], th1, z[3], th2, z[5], u)
    a = solve3(m[0], m[1], m[2], m[3], m[4], m[5], f[0], f[1], f[2])
    return (z[1], a[0], z[3], a[1], z[5], a[2])


@numba.njit(inline="always")
def column_state(A: np.ndarray, j0: int, i: int) -> tuple:
    """The 6 entries ``A[j0:j0 + 6, i]`` (a state or a set-point), as a tuple."""
    return (A[j0, i], A[j0 + 1, i], A[j0 + 2, i], A[j0 + 3, i], A[j0 + 4, i], A[j0 + 5, i])


@numba.njit(inline="always")
def column_params(A: np.ndarray, j0: int, i: int) -> tuple:
    """The 13 parameters (``Params.as_tuple()`` order) in ``A[j0:j0 + 13, i]``, as a tuple."""
    return column_state(A, j0, i) + column_state(A, j0 + 6, i) + (A[j0 + 12, i],)
