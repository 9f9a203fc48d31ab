"""Batched fixed-step simulation of the nonlinear closed loop (Numba), for tuning and ROA grids.

GA/PSO tuning simulates a whole population per generation and a region-of-attraction (ROA)
grid simulates thousands of initial states; every row is the nonlinear plant of
:mod:`dipcontrol.model._generated` under the saturated affine feedback ``u = u_eq - K (x - x_ref)``,
or under one :class:`~dipcontrol.control.time_varying.TimeVaryingFeedback` shared by all rows (the
Monte Carlo and ROA runs of a tracked plan). A NumPy time loop over the batch pays interpreter
overhead on every step and SciPy's integrators take one system at a time, so the time loop is
a Numba kernel (``cache=True``, ``parallel=True``). It steps ``BLOCK = 32`` rows at once as
structure-of-arrays lanes (state ``(6, 32)``, each RK4 stage one loop over the lanes that
LLVM vectorises); blocks are dealt round-robin to the threads. Rows stop independently: a
stopped lane is masked (still computed, never taken) and a block ends when all its rows have
stopped. Rows without rig effects (tuning, ROA grids, Monte Carlo over parameters) take a
second, leaner kernel, the "ideal loop" (see the comment above ``LANES``): the whole RK4 step
in one loop over up to 32 rows in flight per thread, a stopped row's lane refilled at once.
A batch that mixes both sends each row to its own kernel; each row's result is the same as
alone. ``fastmath`` is limited to ``contract, nsz, arcp, afn``: no ``nnan``/``ninf`` (the
kernel tests for non-finite states) and no ``reassoc`` (it would undo the Cody-Waite reduction).

Hand-written here, and why
--------------------------
- Not the physics: the kernel calls the generated ``mass_matrix`` and ``forcing`` and
  :func:`dipcontrol.model.plant.solve_symmetric3`, compiled unchanged by Numba, but with their
  ``sin``/``cos`` bound to readers of an ``_Angle(sin, cos)`` pair, and ``theta1 - theta2`` of
  two pairs given by ``sin(a - b) = sa cb - ca sb``, ``cos(a - b) = ca cb + sa sb``. That is one
  ``sincos`` per angle per evaluation instead of six trig calls.
- The ``sincos`` itself (:func:`_sincos`): a libm call would stop LLVM from vectorising the
  lane loop, so it is a branch-free Cody-Waite reduction to ``|r| <= pi / 4`` and Taylor
  polynomials, within about an ulp of libm for ``|theta| < 1.6e6`` rad (bounded, not exact,
  beyond: a row that far has long fallen unless ``fall_angle = inf``).
  A regenerated model that uses the angles any other way fails to compile (a Numba typing
  error); it cannot silently run wrong.
- Numba's cache checks only this file's time stamp, so the kernel is a closure over a hash of
  the source of the functions it compiles from other files: regenerated physics recompiles
  instead of loading stale machine code.

Integration
-----------
Classical RK4 with step ``h`` from ``t = 0``: ``h = dt``, or with a controller period
``sample_time`` ``Ts``, ``h = Ts / n_sub`` with ``n_sub = ceil(Ts / dt - 1e-9)``. The control is
a zero-order hold: ``u`` is computed from the state at the start of every step (every
``n_sub``-th step with ``Ts``), saturated to ``|u| <= u_max`` and held over the four stages. The
integrals are extra RK4 states (integrands evaluated at the four stage states and times), so
state and integrals are 4th-order accurate in ``h`` for this ZOH system (the effort increment
``h u^2`` of a step without a lag is exact). Against the continuous-time law
``u(t) = -K (x(t) - x_ref)`` the hold itself makes the error first order in ``dt``. The kernel takes
``ceil(t_final / h - 1e-9)`` steps; the last one is shortened to end at ``t_final`` exactly (a
remainder under ``1e-9 h`` stretches the last step instead).

Rig effects
-----------
The keyword options reproduce the sampled loop (:mod:`dipcontrol.sim.sampled`) for a state-feedback
controller, convention for convention (the tests cross-check the two), with per-row values:

- sensors: at a sample the controller sees ``y = [x, theta1, theta2] + noise``, rounded to
  ``cart_resolution`` and to ``2 pi / counts_per_rev`` (half to even, as ``np.round``), as the
  positions, and ``(y_k - y_{k-1}) / Ts`` (0 at the first sample) as the velocities. A row
  without sensor effects (no quantum, zero noise) sees the true state, as in the rig.
- noise: one ``(n_samples, 3)`` block per row (or one shared), ``n_samples`` the number of
  samples; pre-drawn, or drawn for row i as ``default_rng(seed_i).normal(0, 1, (n_samples,
  3)) * noise_std_i``, the same numbers as the rig's successive ``rng.normal(0, 1, 3)``. It is
  held in memory: 24 bytes per row and sample (24 MB for 1000 rows of 1000 samples).
- ``delay``: a command reaches the actuator ``round(delay / h)`` steps after it was computed
  (a FIFO per row); the force is 0 until the first command arrives.
- ``actuator_tau``: the applied force ``f`` follows ``tau df/dt = u - f`` from ``f(0) = 0`` as
  a fifth RK4 stage variable (it does not depend on the plant state, so its four stage values
  come first); ``effort`` and ``quadratic`` integrate ``f^2`` at the stages and ``max_abs_u`` is
  the largest ``|f|`` at step ends. Without a lag ``max_abs_u`` is the largest force applied
  (0 while nothing has arrived).

Where the rig differs, the batch keeps its own rules: the rig takes a full last step past a
``t_final`` that is not a whole number of steps, checks stops only after steps and also stops
at ``|state| >= 1e4`` ("diverged"). With quantised angles the loop runs open between code
changes, so rounding differences between the two grow at the open-loop rate (about 8 / s for
the default :class:`Params`): in the tested runs 1e-12 to 1e-11 after 1.5 s, 1e-6 after 3 s.

Stopping
--------
A row stops early (its integrals stop there, ``t_end < t_final``) when, at ``t = 0`` or after
a step, ``|theta1|`` or ``|theta2| > fall_angle`` ("fell", checked first) or ``|x| > x_max``
("left_track"). A step that would give a non-finite (or beyond ~1e307) state or integral, or a
non-finite ``u``, is not taken: the row is "diverged" with ``t_end``, ``x_final`` and integrals
of its last finite state, so no NaN leaves the kernel. With ``settle_tol``, a row whose
``max |e_i|`` and ``max |velocity|`` are below ``settle_tol`` after a step stops as "completed"
with ``t_end < t_final``. Its integrals then lack the tail: for ``itse`` at most
``sum(W) settle_tol^2 (t_final^2 - t_end^2) / 2`` while the row stays settled, for
``quadratic`` and ``effort`` the same order; ``last_outside`` is final for bands wider than
``settle_tol``. Every loop is bounded by the step count (at most 1e8 steps).

``last_outside[:, i]`` is the last time ``|e_i| > band_i``: ``t_end`` if still outside then,
else the last entry into the band, interpolated linearly between step ends (the band is
closed, as in :mod:`dipcontrol.analysis.metrics`); 0 if never outside.

The law
-------
At every controller sample the kernel evaluates ``u = u_eq - K (x_seen - x_ref)`` (products
summed in state order) per row, or, with ``feedback``, the table at the sample time ``t = k h``
exactly as :meth:`TimeVaryingFeedback.at` and ``__call__`` do: interval ``i`` with
``t[i] <= t < t[i + 1]`` (first values before ``t[0]``, ``i = m - 2, w = 1`` from ``t[-1]`` on)
and ``(1 - w) a[i] + w a[i + 1]`` for K, u_ff and x_ref. A one-knot table is the constant law
and gives the same numbers as passing its ``K``, ``x_ref`` and ``u_eq``. With ``feedback`` the
errors of the integrals, bands and ``settle_tol`` are measured from its end set-point.

Bounds
------
Before allocating, the call refuses (one-line :class:`~dipcontrol.errors.ConfigError`, saying
how to get past it) more than 1e8 steps per row, more than
:data:`dipcontrol.validation.MAX_WORK_STEPS` row-steps in all, and a planned allocation (the
noise, 24 bytes per row and sample, twice while it is drawn; inputs, lanes and outputs about
600 bytes per row) beyond :data:`dipcontrol.validation.MEMORY_FRACTION` of the machine's memory:
simulate fewer rows per call (chunks), a larger ``dt`` or a longer ``sample_time``. Timings are
printed by ``benchmarks/bench_batch.py``, measured in the same run as a plain baseline.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import math
import operator
import types
from collections import namedtuple
from dataclasses import dataclass

import numba
import numpy as np
from numba.extending import overload

from dipcontrol.control.time_varying import TimeVaryingFeedback
from dipcontrol.errors import ConfigError, ParameterError
from dipcontrol.model import _generated as gen
from dipcontrol.model.params import Params
from dipcontrol.model.plant import solve_symmetric3
from dipcontrol.validation import check_memory, check_steps, floats, positive

__all__ = ["COMPLETED", "DIVERGED", "FELL", "LEFT_TRACK", "STATUS_NAMES", "BatchResult", "simulate_batch"]

#: Row status names, indexed by the codes in :attr:`BatchResult.status`.
STATUS_NAMES = ("completed", "fell", "left_track", "diverged")
COMPLETED, FELL, LEFT_TRACK, DIVERGED = range(4)

_N_PARAMS = len(Params().as_tuple())
_MAX_STEPS = 100_000_000  # bound on the time loop (about 10 s of kernel time per row)
_STEP_SLACK = 1e-9  # fraction of dt below which a remainder of t_final / dt is not a step
BLOCK = 32  # rows stepped together, one SIMD lane each
#: LLVM fast-math flags of the kernel: fused multiply-add, no signed zeros, reciprocals. Not
#: ``nnan``/``ninf`` (the kernel tests for non-finite states) nor ``reassoc`` (it would undo
#: the Cody-Waite reduction of :func:`_sincos`).
_FASTMATH = {"contract", "nsz", "arcp", "afn"}


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Outcome of :func:`simulate_batch` for n rows (SI units).

    Attributes
    ----------
    status : (n,) int8 codes into :data:`STATUS_NAMES`
    t_end : (n,) time the row stopped, s (``t_final`` unless it fell, left, diverged or settled)
    x_final : (n, 6) state at ``t_end``
    max_abs_u : (n,) largest applied (saturated, delayed or lagged) ``|u|``, N
    effort : (n,) integral of ``u^2 dt`` of the applied force, N^2 s (``J_optim`` uses ``R / 2``
        times this)
    itse : (n,) integral of ``t e' W e dt``, ``e = x - x_ref``, ``W = diag(error_weight)``
    quadratic : (n,) integral of ``e' diag(q_diag) e + r u^2 dt`` (NaN if neither was given)
    last_outside : (n, 6) last time ``|e_i| > band_i``, s (0 if never; NaN without ``band``)
    """

    status: np.ndarray
    t_end: np.ndarray
    x_final: np.ndarray
    max_abs_u: np.ndarray
    effort: np.ndarray
    itse: np.ndarray
    quadratic: np.ndarray
    last_outside: np.ndarray

    def status_names(self) -> list[str]:
        """Status name of every row."""
        return [STATUS_NAMES[code] for code in self.status]


# ------------------------------------------------------------------ compiled physics
_Angle = namedtuple("_Angle", ("sin", "cos"))


def _is_angle(ty: numba.types.Type) -> bool:
    return isinstance(ty, numba.types.NamedUniTuple) and ty.instance_class is _Angle


@overload(operator.sub)
def _angle_difference(a, b):
    """``theta1 - theta2`` on two _Angle pairs, by the difference formulas."""
    if _is_angle(a) and _is_angle(b):
        return lambda a, b: _Angle(a.sin * b.cos - a.cos * b.sin, a.cos * b.cos + a.sin * b.sin)
    return None


@numba.njit(inline="always")
def _angle_sin(angle):
    return angle.sin


@numba.njit(inline="always")
def _angle_cos(angle):
    return angle.cos


def _compile_on_angles(func: types.FunctionType) -> numba.core.registry.CPUDispatcher:
    """Numba-compile a generated function with its ``sin``/``cos`` reading _Angle pairs."""
    scope = dict(func.__globals__, sin=_angle_sin, cos=_angle_cos)
    return numba.njit(inline="always")(types.FunctionType(func.__code__, scope, func.__name__))


_mass_matrix = _compile_on_angles(gen.mass_matrix)
_forcing = _compile_on_angles(gen.forcing)
_solve3 = numba.njit(inline="always")(solve_symmetric3)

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
def _sincos(a):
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
def _derivatives(PB, Z, F, s, D):
    """D[:, i] = dz/dt of lane i's state Z[:, i] under the force F[s, i] (one vectorised loop)."""
    for i in range(BLOCK):
        p = (
            PB[0, i],
            PB[1, i],
            PB[2, i],
            PB[3, i],
            PB[4, i],
            PB[5, i],
            PB[6, i],
            PB[7, i],
            PB[8, i],
            PB[9, i],
            PB[10, i],
            PB[11, i],
            PB[12, i],
        )
        th1 = _Angle(*_sincos(Z[2, i]))
        th2 = _Angle(*_sincos(Z[4, i]))
        m = _mass_matrix(p, th1, th2)
        f = _forcing(p, Z[0, i], Z[1, i], th1, Z[3, i], th2, Z[5, i], F[s, i])
        a = _solve3(m[0], m[1], m[2], m[3], m[4], m[5], f[0], f[1], f[2])
        D[0, i] = Z[1, i]
        D[1, i] = a[0]
        D[2, i] = Z[3, i]
        D[3, i] = a[1]
        D[4, i] = Z[5, i]
        D[5, i] = a[2]


@numba.njit(inline="always")
def _axpy(out, Z, a, D):
    """out = Z + a D over the block."""
    for r in range(6):
        for i in range(BLOCK):
            out[r, i] = Z[r, i] + a * D[r, i]


@numba.njit(inline="always")
def _weighted_square(Z, i, ref, w):
    """sum_j w_j (Z[j, i] - ref[j, i])^2 for one lane."""
    total = 0.0
    for j in range(6):
        total += w[j, i] * (Z[j, i] - ref[j, i]) ** 2
    return total


@numba.njit(inline="always")
def _last_outside(last, e_old, e_new, band, t_old, h, t_new):
    """Update of the last time |e| > band over a step from (t_old, e_old) to (t_new, e_new)."""
    out_new = abs(e_new) - band
    if out_new > 0.0:
        return t_new
    out_old = abs(e_old) - band
    if out_old > 0.0:
        return t_old + h * out_old / (out_old - out_new)  # band entry, interpolated
    return last


@numba.njit(inline="always")
def _quantised(v, quantum):
    """v rounded to a multiple of quantum (half to even, as np.round); quantum 0: unchanged."""
    return np.rint(v / quantum) * quantum if quantum > 0.0 else v


@numba.njit(inline="always")
def _lag_stages(f, u, tau, h):
    """Forces at the four RK4 stages and at the step end of ``tau df/dt = u - f`` (tau > 0)."""
    l1 = (u - f) / tau
    f2 = f + h / 2 * l1
    l2 = (u - f2) / tau
    f3 = f + h / 2 * l2
    l3 = (u - f3) / tau
    f4 = f + h * l3
    l4 = (u - f4) / tau
    return f, f2, f3, f4, f + h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)


@numba.njit(inline="always")
def _law_from_table(TT, TK, TU, TX, t, knot, LK, LR, LU):
    """The tabulated law at time t into every lane, as ``TimeVaryingFeedback.at``; -> knot.

    ``knot`` is the interval of the previous sample (times only grow): it moves forward to the
    last ``i`` with ``TT[i] <= t``, which is ``searchsorted(TT, t, 'right') - 1``.
    """
    m = TT.shape[0]
    if m == 1:
        for i in range(BLOCK):
            for j in range(6):
                LK[j, i], LR[j, i] = TK[0, j], TX[0, j]
            LU[i] = TU[0]
        return knot
    if t <= TT[0]:
        k, w = 0, 0.0
    elif t >= TT[m - 1]:
        k, w = m - 2, 1.0
    else:
        while TT[knot + 1] <= t:
            knot += 1
        k, w = knot, (t - TT[knot]) / (TT[knot + 1] - TT[knot])
    gain = (
        (1.0 - w) * TK[k, 0] + w * TK[k + 1, 0],
        (1.0 - w) * TK[k, 1] + w * TK[k + 1, 1],
        (1.0 - w) * TK[k, 2] + w * TK[k + 1, 2],
        (1.0 - w) * TK[k, 3] + w * TK[k + 1, 3],
        (1.0 - w) * TK[k, 4] + w * TK[k + 1, 4],
        (1.0 - w) * TK[k, 5] + w * TK[k + 1, 5],
    )
    ref = (
        (1.0 - w) * TX[k, 0] + w * TX[k + 1, 0],
        (1.0 - w) * TX[k, 1] + w * TX[k + 1, 1],
        (1.0 - w) * TX[k, 2] + w * TX[k + 1, 2],
        (1.0 - w) * TX[k, 3] + w * TX[k + 1, 3],
        (1.0 - w) * TX[k, 4] + w * TX[k + 1, 4],
        (1.0 - w) * TX[k, 5] + w * TX[k + 1, 5],
    )
    u_ff = (1.0 - w) * TU[k] + w * TU[k + 1]
    for i in range(BLOCK):
        for j in range(6):
            LK[j, i], LR[j, i] = gain[j], ref[j]
        LU[i] = u_ff
    return knot


@numba.njit(fastmath=_FASTMATH, error_model="numpy")
def _simulate_block(
    b,
    P,
    K,
    X0,
    XR,
    UEQ,
    QD,
    R,
    w,
    band,
    TT,
    TK,
    TU,
    TX,
    dt,
    n_steps,
    t_final,
    u_max,
    x_max,
    fall_angle,
    settle_tol,
    n_sub,
    Ts,
    DELAY,
    TAU,
    QUANTUM,
    SENSOR,
    noise,
    status,
    t_end,
    x_final,
    max_abs_u,
    effort,
    itse,
    quadratic,
    last_outside,
):
    """Run rows ``b BLOCK ...`` together, one lane each, and write their outputs.

    Lanes past the last row repeat it and are inactive from the start. A stopped lane keeps
    being computed with the others (a masked lane costs what an active one does) but nothing
    of it is taken; the block ends when no lane is active.
    """
    n = P.shape[0]
    first = b * BLOCK
    rows = min(BLOCK, n - first)
    PB = np.empty((13, BLOCK))
    lanes6 = np.empty((15, 6, BLOCK))  # states, stages, derivatives, law and weights by lane
    Z, ZN, Z2, Z3, Z4 = lanes6[0], lanes6[1], lanes6[2], lanes6[3], lanes6[4]
    D1, D2, D3, D4 = lanes6[5], lanes6[6], lanes6[7], lanes6[8]
    LK, LR, XRB, QB, WB = lanes6[9], lanes6[10], lanes6[11], lanes6[12], lanes6[13]
    XS = lanes6[14]  # the state the controller sees
    YOLD = np.zeros((3, BLOCK))  # last measured positions
    lanes = np.zeros((18, BLOCK))  # scalars by lane
    D_ISE, D_EFF, D_QUAD = lanes[15], lanes[16], lanes[17]  # the step's integrals
    LU, RB, TAUB, CQ, AQ = lanes[0], lanes[1], lanes[2], lanes[3], lanes[4]
    FS = np.empty((4, BLOCK))  # applied force at the four RK4 stages
    FN, F, U_CMD, U_APP, U2 = lanes[5], lanes[6], lanes[7], lanes[8], lanes[9]
    T_END, PEAK, EFF, ISE, QUAD = lanes[10], lanes[11], lanes[12], lanes[13], lanes[14]
    LO = np.zeros((6, BLOCK))
    DEL = np.zeros(BLOCK, dtype=np.int64)
    HEAD = np.zeros(BLOCK, dtype=np.int64)
    NOISE_ROW = np.zeros(BLOCK, dtype=np.int64)
    SENS = np.zeros(BLOCK, dtype=np.bool_)
    ACTIVE = np.zeros(BLOCK, dtype=np.bool_)
    TAKE = np.zeros(BLOCK, dtype=np.bool_)  # lanes whose step is taken
    CODE = np.zeros(BLOCK, dtype=np.int8)
    for i in range(BLOCK):
        row = first + min(i, rows - 1)
        for j in range(13):
            PB[j, i] = P[row, j]
        for j in range(6):
            Z[j, i], LK[j, i], LR[j, i] = X0[row, j], K[row, j], XR[row, j]
            XRB[j, i], QB[j, i], WB[j, i] = XR[row, j], QD[row, j], w[j]
        LU[i], RB[i], TAUB[i] = UEQ[row], R[row], TAU[row]
        CQ[i], AQ[i], SENS[i], DEL[i] = QUANTUM[row, 0], QUANTUM[row, 1], SENSOR[row], DELAY[row]
        NOISE_ROW[i] = row if noise.shape[0] > 1 else 0
        if abs(Z[2, i]) > fall_angle or abs(Z[4, i]) > fall_angle:
            CODE[i] = FELL
        elif abs(Z[0, i]) > x_max:
            CODE[i] = LEFT_TRACK
        ACTIVE[i] = i < rows and CODE[i] == COMPLETED
    any_sensor, any_lag, with_q = SENS.any(), (TAUB > 0.0).any(), (QB > 0.0).any()
    any_delay = DEL.max() > 0
    track_band = (band < np.inf).any()
    noisy = noise.shape[0] > 0
    fifo = np.zeros((max(1, DEL.max()), BLOCK))  # commands in flight, one per step and lane
    table = TT.shape[0] > 0
    knot = 0
    sample, sub = 0, 0  # controller samples taken, steps since the last one
    n_active = ACTIVE.sum()
    step = 0
    while n_active > 0 and step < n_steps:
        t0 = step * dt
        h = dt if step < n_steps - 1 else t_final - t0
        if sub == 0:  # a controller sample
            if table:
                knot = _law_from_table(TT, TK, TU, TX, t0, knot, LK, LR, LU)
            if not any_sensor:  # the controller sees the true state
                for j in range(6):
                    for i in range(BLOCK):
                        XS[j, i] = Z[j, i]
            else:
                for i in range(BLOCK):
                    if not SENS[i]:  # without sensor effects the controller sees the state
                        for j in range(6):
                            XS[j, i] = Z[j, i]
                        continue
                    y0, y1, y2 = Z[0, i], Z[2, i], Z[4, i]
                    if noisy:
                        y0 += noise[NOISE_ROW[i], sample, 0]
                        y1 += noise[NOISE_ROW[i], sample, 1]
                        y2 += noise[NOISE_ROW[i], sample, 2]
                    y0, y1, y2 = _quantised(y0, CQ[i]), _quantised(y1, AQ[i]), _quantised(y2, AQ[i])
                    if sample == 0:
                        v0, v1, v2 = 0.0, 0.0, 0.0
                    else:
                        v0, v1, v2 = (y0 - YOLD[0, i]) / Ts, (y1 - YOLD[1, i]) / Ts, (y2 - YOLD[2, i]) / Ts
                    XS[0, i], XS[1, i], XS[2, i], XS[3, i], XS[4, i], XS[5, i] = y0, v0, y1, v1, y2, v2
                    YOLD[0, i], YOLD[1, i], YOLD[2, i] = y0, y1, y2
            n_active = 0
            for i in range(BLOCK):  # u = u_eq - K (x - x_ref), the order of TimeVaryingFeedback
                u = LU[i] - (
                    (XS[0, i] - LR[0, i]) * LK[0, i]
                    + (XS[1, i] - LR[1, i]) * LK[1, i]
                    + (XS[2, i] - LR[2, i]) * LK[2, i]
                    + (XS[3, i] - LR[3, i]) * LK[3, i]
                    + (XS[4, i] - LR[4, i]) * LK[4, i]
                    + (XS[5, i] - LR[5, i]) * LK[5, i]
                )
                bad = ACTIVE[i] and not np.isfinite(u)  # no step is taken on it
                CODE[i] = DIVERGED if bad else CODE[i]
                ACTIVE[i] = ACTIVE[i] and not bad
                n_active += ACTIVE[i]
                U_CMD[i] = min(max(u, -u_max), u_max)
            sample += 1
            if n_active == 0:
                break
        sub = sub + 1 if sub < n_sub - 1 else 0
        if not any_delay:
            for i in range(BLOCK):
                U_APP[i] = U_CMD[i]
        else:  # the command computed DELAY steps ago arrives now
            for i in range(BLOCK):
                if DEL[i] > 0:
                    U_APP[i], fifo[HEAD[i], i] = fifo[HEAD[i], i], U_CMD[i]
                    HEAD[i] = HEAD[i] + 1 if HEAD[i] < DEL[i] - 1 else 0
                else:
                    U_APP[i] = U_CMD[i]
        if any_lag:
            for i in range(BLOCK):
                if TAUB[i] > 0.0:
                    f1, f2, f3, f4, f_new = _lag_stages(F[i], U_APP[i], TAUB[i], h)
                    U2[i] = (f1 * f1 + 2.0 * (f2 * f2 + f3 * f3) + f4 * f4) / 6.0  # mean f^2
                else:
                    f1 = f2 = f3 = f4 = f_new = U_APP[i]
                    U2[i] = f_new * f_new
                FS[0, i], FS[1, i], FS[2, i], FS[3, i], FN[i] = f1, f2, f3, f4, f_new
        else:
            for i in range(BLOCK):
                u = U_APP[i]
                FS[0, i] = FS[1, i] = FS[2, i] = FS[3, i] = FN[i] = u
                U2[i] = u * u
        _derivatives(PB, Z, FS, 0, D1)
        _axpy(Z2, Z, 0.5 * h, D1)
        _derivatives(PB, Z2, FS, 1, D2)
        _axpy(Z3, Z, 0.5 * h, D2)
        _derivatives(PB, Z3, FS, 2, D3)
        _axpy(Z4, Z, h, D3)
        _derivatives(PB, Z4, FS, 3, D4)
        for r in range(6):
            for i in range(BLOCK):
                ZN[r, i] = Z[r, i] + h / 6.0 * (D1[r, i] + 2.0 * (D2[r, i] + D3[r, i]) + D4[r, i])
        t_mid, t_new = t0 + 0.5 * h, t_final if step == n_steps - 1 else t0 + h
        for i in range(BLOCK):  # the step's integrals; branch-free, so that it vectorises
            d_ise = (
                h
                / 6.0
                * (
                    t0 * _weighted_square(Z, i, XRB, WB)
                    + 2.0 * t_mid * (_weighted_square(Z2, i, XRB, WB) + _weighted_square(Z3, i, XRB, WB))
                    + (t0 + h) * _weighted_square(Z4, i, XRB, WB)
                )
            )
            d_eff = h * U2[i]
            d_quad = RB[i] * d_eff
            if with_q:
                d_quad += (
                    h
                    / 6.0
                    * (
                        _weighted_square(Z, i, XRB, QB)
                        + 2.0 * (_weighted_square(Z2, i, XRB, QB) + _weighted_square(Z3, i, XRB, QB))
                        + _weighted_square(Z4, i, XRB, QB)
                    )
                )
            D_ISE[i], D_EFF[i], D_QUAD[i] = d_ise, d_eff, d_quad
            finite = np.isfinite(
                ZN[0, i]
                + ZN[1, i]
                + ZN[2, i]
                + ZN[3, i]
                + ZN[4, i]
                + ZN[5, i]
                + d_ise
                + d_quad
                + d_eff
                + FN[i]
            )
            CODE[i] = DIVERGED if ACTIVE[i] & (not finite) else CODE[i]  # the step is not taken
            TAKE[i] = ACTIVE[i] & finite
        if track_band:
            for j in range(6):
                for i in range(BLOCK):
                    last = _last_outside(
                        LO[j, i], Z[j, i] - XRB[j, i], ZN[j, i] - XRB[j, i], band[j], t0, h, t_new
                    )
                    LO[j, i] = last if TAKE[i] else LO[j, i]
        n_active = 0
        for i in range(BLOCK):  # take the step where it is taken, then the stop rules
            take = TAKE[i]
            for j in range(6):
                Z[j, i] = ZN[j, i] if take else Z[j, i]
            F[i] = FN[i] if take else F[i]
            T_END[i] = t_new if take else T_END[i]
            PEAK[i] = max(PEAK[i], abs(FN[i])) if take else PEAK[i]
            EFF[i] += D_EFF[i] if take else 0.0
            ISE[i] += D_ISE[i] if take else 0.0
            QUAD[i] += D_QUAD[i] if take else 0.0
            fell = (abs(Z[2, i]) > fall_angle) | (abs(Z[4, i]) > fall_angle)
            left = abs(Z[0, i]) > x_max
            CODE[i] = (FELL if fell else LEFT_TRACK if left else CODE[i]) if take else CODE[i]
            settled = (abs(Z[1, i]) < settle_tol) & (abs(Z[3, i]) < settle_tol) & (abs(Z[5, i]) < settle_tol)
            for j in range(6):
                settled = settled & (abs(Z[j, i] - XRB[j, i]) < settle_tol)
            ACTIVE[i] = take & (not (fell | left | settled))
            n_active += ACTIVE[i]
        step += 1
    for i in range(rows):
        row = first + i
        status[row] = CODE[i]
        t_end[row] = T_END[i]
        for j in range(6):
            x_final[row, j] = Z[j, i]
            last_outside[row, j] = LO[j, i]
        max_abs_u[row] = PEAK[i]
        effort[row] = EFF[i]
        itse[row] = ISE[i]
        quadratic[row] = QUAD[i]


# ------------------------------------------------------------------ the ideal loop
# Rows without rig effects (no sensor effects, delay or lag, one step per controller sample, a
# constant law) take a second kernel: each thread keeps up to LANES rows in flight, packed at
# the front of its lanes, and steps them by one loop over the lanes that holds the whole RK4
# step (four derivatives, integrals, bands and stop rules) in registers. A lane whose row stops
# takes the thread's next row (rows keep their own step count) or the last lane's row, so the
# cost follows the rows still running. A shared parameter row is a compile-time choice (a
# tuple of scalars instead of a per-lane table: its argument type); the quadratic weights and
# the bands always run (zero weights and inf bands when unused), so that only two variants
# of this kernel are compiled.
LANES = 32  # rows in flight per thread
_PAD = 8  # the lane loop runs over a multiple of this (no scalar remainder; the rest repeat)
# Rows of the lane table F (NF, LANES): state, gain, set-point, u_eq, r, step count, outputs,
# quadratic weights, parameters, status code and row index of each lane.
_Z, _K, _XR, _UEQ, _R, _STEP, _TEND, _PEAK, _EFF, _ISE, _QUAD, _LO, _QD, _P, _CODE, _ROW = (
    0,
    6,
    12,
    18,
    19,
    20,
    21,
    22,
    23,
    24,
    25,
    26,
    32,
    38,
    51,
    52,
)
_NF = 53


def _lane_params(P, F, i):
    """The 13 parameters of lane ``i``: ``P`` itself when it is the shared tuple."""


@overload(_lane_params, inline="always")
def _lane_params_impl(P, F, i):
    if isinstance(P, numba.types.BaseTuple):
        return lambda P, F, i: P
    return lambda P, F, i: (
        F[_P, i],
        F[_P + 1, i],
        F[_P + 2, i],
        F[_P + 3, i],
        F[_P + 4, i],
        F[_P + 5, i],
        F[_P + 6, i],
        F[_P + 7, i],
        F[_P + 8, i],
        F[_P + 9, i],
        F[_P + 10, i],
        F[_P + 11, i],
        F[_P + 12, i],
    )


@numba.njit(inline="always")
def _quad_states(F, i, d_quad, h, z1, z2, z3, z4, xr):
    """``d_quad`` plus the state part of the quadratic over the step (zero weights: none)."""
    q = (F[_QD, i], F[_QD + 1, i], F[_QD + 2, i], F[_QD + 3, i], F[_QD + 4, i], F[_QD + 5, i])
    return d_quad + h / 6.0 * (_ws(z1, xr, q) + 2.0 * (_ws(z2, xr, q) + _ws(z3, xr, q)) + _ws(z4, xr, q))


@numba.njit(inline="always")
def _bands(band, F, i, z, zn, xr, t0, h, t_new, take):
    """Update of the lane's last_outside over the step (an inf band: never outside)."""
    for j in range(6):
        last = _last_outside(F[_LO + j, i], z[j] - xr[j], zn[j] - xr[j], band[j], t0, h, t_new)
        F[_LO + j, i] = last if take else F[_LO + j, i]


def _load_lane(P, QD, F, i, row, X0, K, XR, UEQ, R):
    """Put row ``row`` into lane ``i`` at t = 0."""


@overload(_load_lane, inline="always")
def _load_lane_impl(P, QD, F, i, row, X0, K, XR, UEQ, R):
    per_row = not isinstance(P, numba.types.BaseTuple)

    def impl(P, QD, F, i, row, X0, K, XR, UEQ, R):
        for j in range(6):
            F[_Z + j, i], F[_K + j, i], F[_XR + j, i] = X0[row, j], K[row, j], XR[row, j]
            F[_LO + j, i] = 0.0
            F[_QD + j, i] = QD[row, j]
        if per_row:
            for j in range(13):
                F[_P + j, i] = P[row, j]
        F[_UEQ, i], F[_R, i], F[_ROW, i] = UEQ[row], R[row], row
        for j in (_STEP, _TEND, _PEAK, _EFF, _ISE, _QUAD, _CODE):
            F[j, i] = 0.0

    return impl


@numba.njit(inline="always")
def _ws(z, ref, w):
    """sum_j w_j (z_j - ref_j)^2 of 6-tuples."""
    total = 0.0
    for j in range(6):
        total += w[j] * (z[j] - ref[j]) ** 2
    return total


@numba.njit(inline="always")
def _rhs(p, z, u):
    """dz/dt of the 6-tuple state z under the force u."""
    th1 = _Angle(*_sincos(z[2]))
    th2 = _Angle(*_sincos(z[4]))
    m = _mass_matrix(p, th1, th2)
    f = _forcing(p, z[0], z[1], th1, z[3], th2, z[5], u)
    a = _solve3(m[0], m[1], m[2], m[3], m[4], m[5], f[0], f[1], f[2])
    return (z[1], a[0], z[3], a[1], z[5], a[2])


@numba.njit(inline="always")
def _stage(z, a, d):
    """z + a d of 6-tuples."""
    return (
        z[0] + a * d[0],
        z[1] + a * d[1],
        z[2] + a * d[2],
        z[3] + a * d[3],
        z[4] + a * d[4],
        z[5] + a * d[5],
    )


@numba.njit(inline="always")
def _stops_at_start(X0, row, x_max, fall_angle):
    """Status code of a row that stops at t = 0 (COMPLETED: it runs)."""
    if abs(X0[row, 2]) > fall_angle or abs(X0[row, 4]) > fall_angle:
        return FELL
    if abs(X0[row, 0]) > x_max:
        return LEFT_TRACK
    return COMPLETED


@numba.njit(inline="always")
def _write_lane(F, i, status, t_end, x_final, max_abs_u, effort, itse, quadratic, last_outside):
    row = int(F[_ROW, i])
    status[row] = int(F[_CODE, i])
    t_end[row] = F[_TEND, i]
    for j in range(6):
        x_final[row, j] = F[_Z + j, i]
        last_outside[row, j] = F[_LO + j, i]
    max_abs_u[row], effort[row] = F[_PEAK, i], F[_EFF, i]
    itse[row], quadratic[row] = F[_ISE, i], F[_QUAD, i]


@numba.njit(fastmath=_FASTMATH, error_model="numpy")
def _ideal_chunk(
    c,
    n_chunks,
    ORDER,
    P,
    K,
    X0,
    XR,
    UEQ,
    QD,
    R,
    w,
    band,
    dt,
    n_steps,
    t_final,
    u_max,
    x_max,
    fall_angle,
    settle_tol,
    status,
    t_end,
    x_final,
    max_abs_u,
    effort,
    itse,
    quadratic,
    last_outside,
):
    """Run rows ``ORDER[c::n_chunks]`` of the ideal loop and write their outputs."""
    F = np.zeros((_NF, LANES))
    STOP = np.zeros(LANES, dtype=np.bool_)
    wt = (w[0], w[1], w[2], w[3], w[4], w[5])
    last_step = float(n_steps - 1)
    n_rows = ORDER.shape[0]
    q, stride = np.int64(c), np.int64(n_chunks)  # next entry of ORDER for this chunk
    nl = 0  # lanes in flight, packed at the front
    while nl < LANES and q < n_rows:
        row = ORDER[q]
        q += stride
        code = _stops_at_start(X0, row, x_max, fall_angle)
        if code != COMPLETED:
            status[row] = code
            for j in range(6):
                x_final[row, j] = X0[row, j]
            continue
        _load_lane(P, QD, F, nl, row, X0, K, XR, UEQ, R)
        nl += 1
    for i in range(nl, LANES):  # the spare lanes repeat lane 0 (computed, never taken)
        for r in range(_NF):
            F[r, i] = F[r, 0]
    while nl > 0:
        n_pad = min(LANES, (nl + _PAD - 1) // _PAD * _PAD)
        n_stop = 0
        for i in range(n_pad):  # one RK4 step of every lane (vectorised)
            p = _lane_params(P, F, i)
            z = (F[_Z, i], F[_Z + 1, i], F[_Z + 2, i], F[_Z + 3, i], F[_Z + 4, i], F[_Z + 5, i])
            xr = (F[_XR, i], F[_XR + 1, i], F[_XR + 2, i], F[_XR + 3, i], F[_XR + 4, i], F[_XR + 5, i])
            k = F[_STEP, i]
            t0 = k * dt
            last = k == last_step
            h = t_final - t0 if last else dt
            t_mid, t_new = t0 + 0.5 * h, t_final if last else t0 + h
            # u = u_eq - K (x - x_ref), the order of TimeVaryingFeedback
            u = F[_UEQ, i] - (
                (z[0] - xr[0]) * F[_K, i]
                + (z[1] - xr[1]) * F[_K + 1, i]
                + (z[2] - xr[2]) * F[_K + 2, i]
                + (z[3] - xr[3]) * F[_K + 3, i]
                + (z[4] - xr[4]) * F[_K + 4, i]
                + (z[5] - xr[5]) * F[_K + 5, i]
            )
            u_ok = np.isfinite(u)
            u = min(max(u, -u_max), u_max)
            d1 = _rhs(p, z, u)
            z2 = _stage(z, 0.5 * h, d1)
            d2 = _rhs(p, z2, u)
            z3 = _stage(z, 0.5 * h, d2)
            d3 = _rhs(p, z3, u)
            z4 = _stage(z, h, d3)
            d4 = _rhs(p, z4, u)
            a = h / 6.0
            zn = (
                z[0] + a * (d1[0] + 2.0 * (d2[0] + d3[0]) + d4[0]),
                z[1] + a * (d1[1] + 2.0 * (d2[1] + d3[1]) + d4[1]),
                z[2] + a * (d1[2] + 2.0 * (d2[2] + d3[2]) + d4[2]),
                z[3] + a * (d1[3] + 2.0 * (d2[3] + d3[3]) + d4[3]),
                z[4] + a * (d1[4] + 2.0 * (d2[4] + d3[4]) + d4[4]),
                z[5] + a * (d1[5] + 2.0 * (d2[5] + d3[5]) + d4[5]),
            )
            d_ise = a * (
                t0 * _ws(z, xr, wt)
                + 2.0 * t_mid * (_ws(z2, xr, wt) + _ws(z3, xr, wt))
                + (t0 + h) * _ws(z4, xr, wt)
            )
            d_eff = h * (u * u)
            d_quad = _quad_states(F, i, F[_R, i] * d_eff, h, z, z2, z3, z4, xr)
            take = u_ok & np.isfinite(
                zn[0] + zn[1] + zn[2] + zn[3] + zn[4] + zn[5] + d_ise + d_quad + d_eff + u
            )  # else: not taken, diverged
            _bands(band, F, i, z, zn, xr, t0, h, t_new, take)
            for j in range(6):
                F[_Z + j, i] = zn[j] if take else z[j]
            F[_STEP, i] = k + 1.0 if take else k
            F[_TEND, i] = t_new if take else F[_TEND, i]
            F[_PEAK, i] = max(F[_PEAK, i], abs(u)) if take else F[_PEAK, i]
            F[_EFF, i] += d_eff if take else 0.0
            F[_ISE, i] += d_ise if take else 0.0
            F[_QUAD, i] += d_quad if take else 0.0
            fell = (abs(zn[2]) > fall_angle) | (abs(zn[4]) > fall_angle)
            left = abs(zn[0]) > x_max
            settled = (abs(zn[1]) < settle_tol) & (abs(zn[3]) < settle_tol) & (abs(zn[5]) < settle_tol)
            for j in range(6):
                settled = settled & (abs(zn[j] - xr[j]) < settle_tol)
            code = FELL if fell else LEFT_TRACK if left else COMPLETED
            F[_CODE, i] = code if take else DIVERGED
            stop = (not take) | fell | left | settled | last
            STOP[i] = stop
            n_stop += stop & (i < nl)
        if n_stop == 0:
            continue
        for i in range(nl - 1, -1, -1):  # stopped lanes: outputs out, next row or last lane in
            if not STOP[i]:
                continue
            _write_lane(F, i, status, t_end, x_final, max_abs_u, effort, itse, quadratic, last_outside)
            loaded = False
            while q < n_rows and not loaded:
                row = ORDER[q]
                q += stride
                code = _stops_at_start(X0, row, x_max, fall_angle)
                if code != COMPLETED:
                    status[row] = code
                    for j in range(6):
                        x_final[row, j] = X0[row, j]
                    continue
                _load_lane(P, QD, F, i, row, X0, K, XR, UEQ, R)
                loaded = True
            if not loaded:
                nl -= 1
                for r in range(_NF):
                    F[r, i] = F[r, nl]


def _make_ideal_kernel(physics_key: str) -> numba.core.registry.CPUDispatcher:
    """The parallel kernel of the ideal loop (``physics_key`` as in :func:`_make_kernel`)."""

    def ideal_kernel(
        ORDER,
        P,
        K,
        X0,
        XR,
        UEQ,
        QD,
        R,
        w,
        band,
        dt,
        n_steps,
        t_final,
        u_max,
        x_max,
        fall_angle,
        settle_tol,
        n_chunks,
        status,
        t_end,
        x_final,
        max_abs_u,
        effort,
        itse,
        quadratic,
        last_outside,
    ):
        physics_key  # noqa: B018 - referenced so that it is a closure cell (the cache key)
        for c in numba.prange(n_chunks):
            _ideal_chunk(
                c,
                n_chunks,
                ORDER,
                P,
                K,
                X0,
                XR,
                UEQ,
                QD,
                R,
                w,
                band,
                dt,
                n_steps,
                t_final,
                u_max,
                x_max,
                fall_angle,
                settle_tol,
                status,
                t_end,
                x_final,
                max_abs_u,
                effort,
                itse,
                quadratic,
                last_outside,
            )

    return numba.njit(cache=True, parallel=True, fastmath=_FASTMATH, error_model="numpy")(ideal_kernel)


def _make_kernel(physics_key: str) -> numba.core.registry.CPUDispatcher:
    """The parallel kernel; ``physics_key`` enters Numba's cache key (see module docstring)."""

    def kernel(
        P,
        K,
        X0,
        XR,
        UEQ,
        QD,
        R,
        w,
        band,
        TT,
        TK,
        TU,
        TX,
        dt,
        n_steps,
        t_final,
        u_max,
        x_max,
        fall_angle,
        settle_tol,
        n_sub,
        Ts,
        DELAY,
        TAU,
        QUANTUM,
        SENSOR,
        noise,
        n_chunks,
        status,
        t_end,
        x_final,
        max_abs_u,
        effort,
        itse,
        quadratic,
        last_outside,
    ):
        physics_key  # noqa: B018 - referenced so that it is a closure cell (the cache key)
        n_blocks = (P.shape[0] + BLOCK - 1) // BLOCK
        for chunk in numba.prange(n_chunks):
            for b in range(chunk, n_blocks, n_chunks):
                _simulate_block(
                    b,
                    P,
                    K,
                    X0,
                    XR,
                    UEQ,
                    QD,
                    R,
                    w,
                    band,
                    TT,
                    TK,
                    TU,
                    TX,
                    dt,
                    n_steps,
                    t_final,
                    u_max,
                    x_max,
                    fall_angle,
                    settle_tol,
                    n_sub,
                    Ts,
                    DELAY,
                    TAU,
                    QUANTUM,
                    SENSOR,
                    noise,
                    status,
                    t_end,
                    x_final,
                    max_abs_u,
                    effort,
                    itse,
                    quadratic,
                    last_outside,
                )

    return numba.njit(cache=True, parallel=True, fastmath=_FASTMATH, error_model="numpy")(kernel)


_PHYSICS_KEY = hashlib.sha256(
    "".join(inspect.getsource(f) for f in (gen.mass_matrix, gen.forcing, solve_symmetric3)).encode()
).hexdigest()
_kernel = _make_kernel(_PHYSICS_KEY)
_ideal_kernel = _make_ideal_kernel(_PHYSICS_KEY)


# ------------------------------------------------------------------ validation
def _rows(name: str, value, width: int | None, form: str, allow_3d: bool = False) -> np.ndarray:
    """``value`` as a finite float array (m, width), or (m,) when width is None."""
    arr = floats(name, value)
    if allow_3d and arr.ndim == 3 and arr.shape[1] == 1:
        arr = arr[:, 0, :]
    ok = arr.ndim <= 1 if width is None else arr.ndim in (1, 2) and arr.shape[-1] == width
    if not ok:
        raise ConfigError(f"{name} must have shape {form}, got {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} contains NaN or inf; give finite values")
    return arr.reshape(-1) if width is None else arr.reshape(-1, width)


def _require(name: str, arr: np.ndarray, ok: np.ndarray, rule: str) -> np.ndarray:
    """``arr``, or a one-line error naming its first entry that breaks ``rule``."""
    bad = arr[~ok]
    if bad.size:
        raise ConfigError(f"{name} must be {rule}, got {bad.flat[0]:g}")
    return arr


def _weight_rows(name: str, value, width: int | None, form: str) -> np.ndarray:
    arr = _rows(name, value, width, form)
    return _require(name, arr, arr >= 0, ">= 0 (weights of squares)")


def _effect_rows(name: str, value, rule: str, whole: bool = False) -> np.ndarray:
    """(m,) per-row values >= 0 of a rig effect (whole numbers if ``whole``)."""
    arr = _rows(name, value, None, "scalar or (n,)")
    ok = arr >= 0
    if whole:
        ok &= arr == np.floor(arr)
    return _require(name, arr, ok, rule)


def _seed_rows(seeds) -> np.ndarray:
    arr = np.asarray(seeds)
    rule = "whole numbers >= 0, one shared or one per row"
    if arr.ndim > 1 or arr.dtype.kind not in "iu":
        raise ConfigError(f"seeds must be {rule}, got {arr.dtype} values of shape {arr.shape}")
    return _require("seeds", arr.reshape(-1), arr.reshape(-1) >= 0, rule)


def _noise_rows(noise, noise_std, seeds) -> dict[str, np.ndarray]:
    """The noise inputs that take part in the row count: the array, or its std and seeds."""
    if noise is not None and (noise_std is not None or seeds is not None):
        raise ConfigError("give either noise (pre-drawn) or noise_std and seeds, not both")
    if noise is not None:
        arr = floats("noise", noise)
        if arr.ndim != 3 or arr.shape[2] != 3 or not np.all(np.isfinite(arr)):
            raise ConfigError(
                f"noise must be a finite array (n, n_samples, 3) of noise on "
                f"[x, theta1, theta2], got shape {arr.shape}"
            )
        return {"noise": arr}
    if (noise_std is None) != (seeds is None):
        raise ConfigError("noise_std and seeds go together: give both (or pass noise)")
    if noise_std is None:
        return {}
    std = _rows("noise_std", noise_std, 3, "(3,) or (n, 3) (m, rad, rad)")
    return {
        "noise_std": _require("noise_std", std, std >= 0, ">= 0 (m, rad, rad)"),
        "seeds": _seed_rows(seeds),
    }


def _noise(drawn: dict[str, np.ndarray], n_samples: int) -> np.ndarray:
    """(m, n_samples, 3) noise, m = 1 (shared) or n; (0, 1, 3) without noise.

    Row i of drawn noise is ``default_rng(seed_i).normal(0, 1, (n_samples, 3)) * noise_std_i``,
    the values of :meth:`dipcontrol.sim.rig.RigEffects.measure`'s successive draws.
    """
    if "noise" in drawn:
        arr = drawn["noise"]
        if arr.shape[1] != n_samples:
            raise ConfigError(
                f"noise must have shape (n, {n_samples}, 3): one row per controller sample, got {arr.shape}"
            )
        return np.ascontiguousarray(arr)
    if not drawn:
        return np.zeros((0, 1, 3))
    normal = np.stack(
        [np.random.default_rng(int(seed)).normal(0.0, 1.0, (n_samples, 3)) for seed in drawn["seeds"]]
    )  # one generator per row: setup, not the loop
    return np.ascontiguousarray(normal * drawn["noise_std"][:, None, :])


def _param_rows(params: Params | np.ndarray) -> np.ndarray:
    """(m, 13) parameter rows; every distinct row must be a valid :class:`Params`."""
    if isinstance(params, Params):
        return np.array([params.as_tuple()])
    arr = _rows(
        "params", params, _N_PARAMS, f"({_N_PARAMS},) or (n, {_N_PARAMS}) (rows of Params.as_tuple())"
    )
    unique, first = np.unique(arr, axis=0, return_index=True)
    for row, index in zip(unique, first, strict=True):
        try:
            Params(*(float(v) for v in row))
        except ParameterError as exc:
            raise ParameterError(f"params row {index}: {exc}") from None
    return arr


def _vector6(name: str, value, allow_inf: bool, meaning: str) -> np.ndarray:
    arr = floats(name, value)
    if (
        arr.shape != (6,)
        or np.any(np.isnan(arr))
        or np.any(arr < 0)
        or (not allow_inf and np.any(np.isinf(arr)))
    ):
        raise ConfigError(f"{name} must be 6 numbers >= 0 ({meaning}), got {value!r}")
    return arr


def _limit(name: str, value, unit: str) -> float:
    """A limit > 0; None and inf mean none (inf)."""
    v = positive(name, value, allow_none=True, allow_inf=True, unit=unit)
    return math.inf if v is None else v


def _table(feedback: TimeVaryingFeedback) -> tuple[np.ndarray, ...]:
    """The knot tables (t, K (m, 6), u_ff, x_plan) of a time-varying law, C-ordered copies."""
    return (
        np.array(feedback.t, dtype=float),
        np.array(feedback.K[:, 0, :], dtype=float),
        np.array(feedback.u_ff, dtype=float),
        np.array(feedback.x_plan, dtype=float),
    )


def simulate_batch(
    params: Params | np.ndarray,
    K: np.ndarray | None,
    x0: np.ndarray,
    t_final: float,
    dt: float = 1e-3,
    x_ref: np.ndarray | None = None,
    u_max: float | None = None,
    x_max: float | None = None,
    fall_angle: float = np.pi / 2,
    error_weight: np.ndarray | tuple = (1, 0, 1, 0, 1, 0),
    q_diag: np.ndarray | None = None,
    r: np.ndarray | float | None = None,
    band: np.ndarray | None = None,
    settle_tol: float | None = None,
    *,
    u_eq: np.ndarray | float | None = None,
    feedback: TimeVaryingFeedback | None = None,
    sample_time: float | None = None,
    delay: np.ndarray | float = 0.0,
    actuator_tau: np.ndarray | float = 0.0,
    noise: np.ndarray | None = None,
    noise_std: np.ndarray | None = None,
    seeds: np.ndarray | int | None = None,
    counts_per_rev: np.ndarray | int | None = None,
    cart_resolution: np.ndarray | float | None = None,
) -> BatchResult:
    """Simulate n closed loops ``u = sat(u_eq - K (x - x_ref))`` on the nonlinear plant at once.

    Parameters
    ----------
    params : one :class:`Params`, or (n, 13) rows of ``Params.as_tuple()`` values
    K : (6,) shared gain or (n, 6) per row (also (n, 1, 6), as from a batched CARE); None
        with ``feedback``
    x0 : (6,) or (n, 6) initial states
    t_final : end time, s, > 0
    dt : RK4 step and zero-order-hold period, s, > 0 (the largest step with ``sample_time``)
    x_ref : (6,) or (n, 6) set-point, default zeros
    u_max : saturation ``|u| <= u_max``, N (None: none)
    x_max : track limit ``|x| <= x_max``, m (None: none)
    fall_angle : a row falls when ``|theta1|`` or ``|theta2|`` exceeds it, rad (inf: never)
    error_weight : (6,) diagonal of ``W`` >= 0 in ``itse``
    q_diag, r : (6,) or (n, 6), and scalar or (n,): weights >= 0 of ``quadratic``
    band : (6,) bands >= 0 on ``|e_i|`` for ``last_outside`` (inf: component not tracked)
    settle_tol : stop a row once ``max |e_i|`` and ``max |velocity|`` are below it (None: never)

    The law (keyword only):

    u_eq : scalar or (n,) feed-forward force of the constant law, N (default 0)
    feedback : a :class:`~dipcontrol.control.time_varying.TimeVaryingFeedback` shared by every row,
        ``u = u_ff(t) - K(t) (x - x_ref(t))`` evaluated at each controller sample as its
        ``__call__`` does, instead of ``K``, ``x_ref`` and ``u_eq`` (which must then be None).
        The errors of ``itse``, ``quadratic``, ``band`` and ``settle_tol`` are measured from
        its end set-point ``feedback.x_ref``; its ``sample_time`` is the default period.

    Rig effects (keyword only; the module docstring's "Rig effects" gives the conventions):

    sample_time : controller period ``Ts``, s, > 0 (None: ``dt``)
    delay : scalar or (n,) computation delay, s, >= 0 and < ``t_final``
    actuator_tau : scalar or (n,) time constant of the actuator lag, s, >= 0 (0: none)
    noise : (n, n_samples, 3) pre-drawn noise on [x, theta1, theta2] (m, rad, rad), one row per
        controller sample, ``n_samples = ceil(n_steps / n_sub)``; or
    noise_std, seeds : (3,) or (n, 3) standard deviations (m, rad, rad) and a scalar or (n,)
        whole-number seeds to draw it from, as :class:`dipcontrol.sim.rig.RigEffects` does
    counts_per_rev : scalar or (n,) angle encoder counts per revolution (0 or None: exact)
    cart_resolution : scalar or (n,) cart encoder resolution, m (0 or None: exact)

    The batch size n is the common row count of params, K, x0, x_ref, u_eq, q_diag, r and the
    rig effects (an input with one row is shared). The module docstring gives the integration
    and stopping rules and the bounds on memory and work; inputs beyond them raise
    :class:`~dipcontrol.errors.ConfigError` before anything large is allocated.
    """
    if feedback is not None:
        if not isinstance(feedback, TimeVaryingFeedback):
            raise ConfigError(f"feedback must be a TimeVaryingFeedback, got {type(feedback).__name__}")
        if K is not None or x_ref is not None or u_eq is not None:
            raise ConfigError("give either feedback or K (with x_ref, u_eq), not both")
        table = _table(feedback)
        K, x_ref, u_eq = np.zeros(6), feedback.x_ref, 0.0
        if len(table[0]) == 1 and np.array_equal(table[3][0], x_ref):  # the constant law
            K, u_eq = table[1][0], table[2][0]
            table = (np.zeros(0), np.zeros((0, 6)), np.zeros(0), np.zeros((0, 6)))
        if feedback.sample_time is not None:
            if (
                sample_time is not None
                and abs(sample_time - feedback.sample_time) > 1e-12 * feedback.sample_time
            ):
                raise ConfigError(
                    f"the feedback was made for a {feedback.sample_time} s period; "
                    f"sample_time {sample_time} s differs"
                )
            sample_time = feedback.sample_time
    else:
        if K is None:
            raise ConfigError("give K (a gain per row or one shared) or feedback")
        table = (np.zeros(0), np.zeros((0, 6)), np.zeros(0), np.zeros((0, 6)))
    per_row = {
        "params": _param_rows(params),
        "K": _rows("K", K, 6, "(6,), (n, 6) or (n, 1, 6)", allow_3d=True),
        "x0": _rows("x0", x0, 6, "(6,) or (n, 6)"),
        "x_ref": _rows("x_ref", np.zeros(6) if x_ref is None else x_ref, 6, "(6,) or (n, 6)"),
        "u_eq": _rows("u_eq", 0.0 if u_eq is None else u_eq, None, "scalar or (n,) (N)"),
        "q_diag": _weight_rows("q_diag", np.zeros(6) if q_diag is None else q_diag, 6, "(6,) or (n, 6)"),
        "r": _weight_rows("r", 0.0 if r is None else r, None, "scalar or (n,)"),
        "delay": _effect_rows("delay", delay, ">= 0 s (0: none)"),
        "actuator_tau": _effect_rows("actuator_tau", actuator_tau, ">= 0 s (0: no lag)"),
        "counts_per_rev": _effect_rows(
            "counts_per_rev",
            0 if counts_per_rev is None else counts_per_rev,
            "a whole number >= 0 (0: exact angles)",
            whole=True,
        ),
        "cart_resolution": _effect_rows(
            "cart_resolution",
            0 if cart_resolution is None else cart_resolution,
            ">= 0 m (0: exact cart position)",
        ),
    }
    drawn = _noise_rows(noise, noise_std, seeds)
    counts = {name: len(a) for name, a in {**per_row, **drawn}.items() if len(a) != 1}
    if len(set(counts.values())) > 1:
        given = ", ".join(f"{name} has {m}" for name, m in counts.items())
        raise ConfigError(f"row counts differ ({given}); give each either one row or n rows")
    n = next(iter(counts.values()), 1)
    t_final = positive("t_final", t_final, unit="s")
    dt = positive("dt", dt, unit="s")
    Ts = dt if sample_time is None else positive("sample_time", sample_time, unit="s")
    n_sub = max(1, math.ceil(Ts / dt - _STEP_SLACK))
    h = Ts / n_sub
    n_steps = max(1, math.ceil(t_final / h - _STEP_SLACK))
    if n_steps > _MAX_STEPS:
        raise ConfigError(
            f"t_final / dt = {t_final / h:.3g} steps per row is more than "
            f"{_MAX_STEPS:.0e}; increase dt or shorten t_final"
        )
    check_steps(
        float(n) * n_steps,
        f"simulate_batch of {n} rows x {n_steps} steps",
        "simulate fewer rows per call (chunks), a larger dt or a shorter t_final",
    )
    n_samples = (n_steps + n_sub - 1) // n_sub
    noise_rows = n if drawn and ("noise" not in drawn or len(drawn["noise"]) > 1) else 1
    # noise (and its draw) 2 x 24 bytes per row and sample; inputs, lanes and outputs per row
    planned = (48.0 * noise_rows * n_samples if drawn else 0.0) + 8.0 * n * (_N_PARAMS + 64)
    check_memory(
        planned,
        f"simulate_batch of {n} rows x {n_samples} controller samples",
        "simulate fewer rows per call (chunks), or a longer sample_time",
    )
    # Fresh C-ordered writable copies: one Numba signature whatever the caller passed.
    rows = {name: np.array(np.broadcast_to(a, (n, *a.shape[1:])), order="C") for name, a in per_row.items()}
    late = rows["delay"][rows["delay"] >= t_final]
    if late.size:
        raise ConfigError(
            f"delay {late[0]:g} s is not shorter than t_final {t_final:g} s; "
            "shorten the delay or simulate longer"
        )
    noise_arr = _noise(drawn, n_samples)
    quantum = np.zeros((n, 2))  # cart (m) and angle (rad) quanta, 0: exact
    quantum[:, 0] = rows["cart_resolution"]
    np.divide(2 * np.pi, rows["counts_per_rev"], out=quantum[:, 1], where=rows["counts_per_rev"] > 0)
    noisy = (
        np.broadcast_to(np.any(noise_arr != 0, axis=(1, 2)), (n,))
        if len(noise_arr)
        else np.zeros(n, dtype=bool)
    )
    sensor = noisy | np.any(quantum > 0, axis=1)  # without sensor effects: the true state
    scalars = (
        _limit("u_max", u_max, "N"),
        _limit("x_max", x_max, "m"),
        positive("fall_angle", fall_angle, allow_inf=True, unit="rad"),
        0.0 if settle_tol is None else positive("settle_tol", settle_tol),
    )
    w = _vector6("error_weight", error_weight, False, "the diagonal of W")
    bands = np.full(6, np.inf) if band is None else _vector6("band", band, True, "inf: not tracked")
    out = BatchResult(
        status=np.zeros(n, dtype=np.int8),
        t_end=np.zeros(n),
        x_final=np.zeros((n, 6)),
        max_abs_u=np.zeros(n),
        effort=np.zeros(n),
        itse=np.zeros(n),
        quadratic=np.zeros(n),
        last_outside=np.zeros((n, 6)),
    )
    delay_steps = np.rint(rows["delay"] / h).astype(np.int64)
    ideal = (
        ~sensor & (delay_steps == 0) & (rows["actuator_tau"] == 0.0)
        if n_sub == 1 and len(table[0]) == 0 and _ideal_kernel is not None
        else np.zeros(n, dtype=bool)
    )
    if ideal.any():
        order = np.flatnonzero(ideal)
        shared = len(per_row["params"]) == 1
        _ideal_kernel(
            order,
            tuple(float(v) for v in rows["params"][0]) if shared else rows["params"],
            rows["K"],
            rows["x0"],
            rows["x_ref"],
            rows["u_eq"],
            rows["q_diag"],
            rows["r"],
            w,
            bands,
            h,
            n_steps,
            t_final,
            *scalars,
            min(numba.get_num_threads(), -(-len(order) // _PAD)),
            out.status,
            out.t_end,
            out.x_final,
            out.max_abs_u,
            out.effort,
            out.itse,
            out.quadratic,
            out.last_outside,
        )
    if not ideal.all():
        rest = np.flatnonzero(~ideal)
        part = (
            out
            if len(rest) == n
            else BatchResult(
                status=np.zeros(len(rest), dtype=np.int8),
                t_end=np.zeros(len(rest)),
                x_final=np.zeros((len(rest), 6)),
                max_abs_u=np.zeros(len(rest)),
                effort=np.zeros(len(rest)),
                itse=np.zeros(len(rest)),
                quadratic=np.zeros(len(rest)),
                last_outside=np.zeros((len(rest), 6)),
            )
        )
        sub = {name: a if len(rest) == n else np.ascontiguousarray(a[rest]) for name, a in rows.items()}
        _kernel(
            sub["params"],
            sub["K"],
            sub["x0"],
            sub["x_ref"],
            sub["u_eq"],
            sub["q_diag"],
            sub["r"],
            w,
            bands,
            *table,
            h,
            n_steps,
            t_final,
            *scalars,
            n_sub,
            Ts,
            delay_steps[rest],
            sub["actuator_tau"],
            np.ascontiguousarray(quantum[rest]),
            sensor[rest],
            noise_arr if len(noise_arr) <= 1 or len(rest) == n else np.ascontiguousarray(noise_arr[rest]),
            min(numba.get_num_threads(), -(-len(rest) // BLOCK)),
            part.status,
            part.t_end,
            part.x_final,
            part.max_abs_u,
            part.effort,
            part.itse,
            part.quadratic,
            part.last_outside,
        )
        if part is not out:
            for field in dataclasses.fields(BatchResult):
                getattr(out, field.name)[rest] = getattr(part, field.name)
    if q_diag is None and r is None:
        out.quadratic[:] = np.nan
    if band is None:
        out.last_outside[:] = np.nan
    return out
