"""The ideal-loop kernel: rows without rig effects under a constant law, ``LANES`` in flight.

Each thread keeps up to ``LANES`` rows in flight in a lane table ``F`` (``_NF`` rows by
``LANES`` lanes) and steps them by one loop over the lanes that holds the whole RK4 step; a
lane whose row stops takes the thread's next row. ``docs/design/batch-kernel.md`` tells why.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba
import numpy as np
from numba.extending import overload

from dipcontrol.sim.batch.bands import updated_last_outside
from dipcontrol.sim.batch.jit import FASTMATH, compile_kernel, physics_key
from dipcontrol.sim.batch.physics import column_params, column_state, rhs
from dipcontrol.sim.batch.result import COMPLETED, DIVERGED, FELL, LEFT_TRACK

if TYPE_CHECKING:
    from dipcontrol.sim.batch.inputs import RowInputs, StepRules
    from dipcontrol.sim.batch.result import KernelOutputs

LANES = 32  # rows in flight per thread
"""Rows in flight per thread in the ideal kernel."""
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
    return lambda P, F, i: column_params(F, _P, i)


@numba.njit(inline="always")
def _quad_states(F, i, d_quad, h, z1, z2, z3, z4, xr):
    """``d_quad`` plus the state part of the quadratic over the step (zero weights: none)."""
    q = column_state(F, _QD, i)
    return d_quad + h / 6.0 * (_ws(z1, xr, q) + 2.0 * (_ws(z2, xr, q) + _ws(z3, xr, q)) + _ws(z4, xr, q))


@numba.njit(inline="always")
def _bands(band, F, i, z, zn, xr, t0, h, t_new, take):
    """Update of the lane's last_outside over the step (an inf band: never outside)."""
    for j in range(6):
        last = updated_last_outside(F[_LO + j, i], z[j] - xr[j], zn[j] - xr[j], band[j], t0, h, t_new)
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
def _next_running_row(ORDER, q, stride, X0, x_max, fall_angle, out):
    """``(q, row)``: the next row from ``ORDER[q::stride]`` that runs (-1: none left).

    Rows on the way that stop at t = 0 get their status and ``x_final`` written into ``out``.
    """
    while q < ORDER.shape[0]:
        row = ORDER[q]
        q += stride
        code = _stops_at_start(X0, row, x_max, fall_angle)
        if code == COMPLETED:
            return q, row
        out.status[row] = code
        for j in range(6):
            out.x_final[row, j] = X0[row, j]
    return q, np.int64(-1)


@numba.njit(inline="always")
def _write_lane(F, i, out):
    """Lane ``i``'s outputs into its row of ``out``."""
    row = int(F[_ROW, i])
    out.status[row] = int(F[_CODE, i])
    out.t_end[row] = F[_TEND, i]
    for j in range(6):
        out.x_final[row, j] = F[_Z + j, i]
        out.last_outside[row, j] = F[_LO + j, i]
    out.max_abs_u[row], out.effort[row] = F[_PEAK, i], F[_EFF, i]
    out.itse[row], out.quadratic[row] = F[_ISE, i], F[_QUAD, i]


@numba.njit(fastmath=FASTMATH, error_model="numpy")
def _ideal_chunk(c, n_chunks, ORDER, P, loop, rules, out):
    """Run rows ``ORDER[c::n_chunks]`` of the ideal loop into ``out`` (``P``: 13-tuple or (n, 13))."""
    _, K, X0, XR, UEQ, QD, R = loop
    w, band, dt, n_steps, t_final, u_max, x_max, fall_angle, settle_tol = rules
    F = np.zeros((_NF, LANES))
    STOP = np.zeros(LANES, dtype=np.bool_)
    wt = (w[0], w[1], w[2], w[3], w[4], w[5])
    last_step = float(n_steps - 1)
    q, stride = np.int64(c), np.int64(n_chunks)  # next entry of ORDER for this chunk
    nl = 0  # lanes in flight, packed at the front
    while nl < LANES:
        q, row = _next_running_row(ORDER, q, stride, X0, x_max, fall_angle, out)
        if row < 0:
            break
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
            z = column_state(F, _Z, i)
            xr = column_state(F, _XR, i)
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
            d1 = rhs(p, z, u)
            z2 = _stage(z, 0.5 * h, d1)
            d2 = rhs(p, z2, u)
            z3 = _stage(z, 0.5 * h, d2)
            d3 = rhs(p, z3, u)
            z4 = _stage(z, h, d3)
            d4 = rhs(p, z4, u)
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
            _write_lane(F, i, out)
            q, row = _next_running_row(ORDER, q, stride, X0, x_max, fall_angle, out)
            if row >= 0:
                _load_lane(P, QD, F, i, row, X0, K, XR, UEQ, R)
            else:
                nl -= 1
                for r in range(_NF):
                    F[r, i] = F[r, nl]


def make_ideal_kernel(key: str) -> numba.core.registry.CPUDispatcher:
    """The parallel ideal-loop kernel; ``key`` (:func:`~dipcontrol.sim.batch.jit.physics_key`)
    enters Numba's cache key as a closure cell."""

    def ideal_kernel(ORDER, P, loop, rules, n_chunks, out):
        key  # noqa: B018 - referenced so that it is a closure cell (the cache key)
        for c in numba.prange(n_chunks):
            _ideal_chunk(c, n_chunks, ORDER, P, loop, rules, out)

    return compile_kernel(ideal_kernel)


KERNEL = make_ideal_kernel(physics_key())
"""The compiled ideal kernel for the current physics (rows without rig effects under a constant law)."""


def run_ideal(order: np.ndarray, loop: RowInputs, rules: StepRules, out: KernelOutputs, shared: bool) -> None:
    """Simulate rows ``order`` of ``loop`` on the ideal-loop kernel, writing them into ``out``.

    With ``shared`` (one parameter row for all) the parameters go in as a 13-tuple of scalars, a
    compile-time choice (its own argument type), beside ``loop`` (a tuple cannot be a field of
    a named tuple that Numba hands to a parallel loop).
    """
    P = tuple(float(v) for v in loop.P[0]) if shared else loop.P
    KERNEL(order, P, loop, rules, min(numba.get_num_threads(), -(-len(order) // _PAD)), out)
