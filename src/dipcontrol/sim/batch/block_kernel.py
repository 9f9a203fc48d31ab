"""The block kernel: rows with rig effects (or a tabulated law), ``BLOCK`` rows at a time.

It steps ``BLOCK = 32`` rows together as structure-of-arrays lanes (state ``(6, BLOCK)``, each
RK4 stage one loop over the lanes that LLVM vectorises), with sensors (noise, quantisation,
velocities from :func:`~dipcontrol.sim.rig.velocity_estimate`), delay, actuator lag and a
time-varying law; blocks are dealt
round-robin to the threads. Force noise, the first-order response law and pushes (pulses of
force on the cart or torque on a link) act on the command or the plant as the benchmark's
suite defines them (:mod:`dipcontrol.analysis.benchmark`). The conventions are in
``docs/design/batch-kernel.md``.

Its helpers, and those of :mod:`.chain_physics`, are plain jitted functions that LLVM inlines:
Numba's own ``inline="always"`` made each kernel three to four times longer to compile for the
same machine code (the design page has the figures). The double's generated physics keeps it.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numba
import numpy as np

from dipcontrol.sim.batch.bands import updated_last_outside
from dipcontrol.sim.batch.chain_physics import chain_derivatives, chain_link_torques
from dipcontrol.sim.batch.jit import FASTMATH, compile_kernel, physics_key, rebind, rebound
from dipcontrol.sim.batch.physics import Angle, column_params, column_state, mass_matrix, rhs, sincos, solve3
from dipcontrol.sim.batch.result import COMPLETED, DIVERGED, FELL, LEFT_TRACK
from dipcontrol.sim.rig import velocity_estimate

if TYPE_CHECKING:
    from dipcontrol.sim.batch.inputs import RigInputs, RowInputs, StepRules
    from dipcontrol.sim.batch.result import KernelOutputs

BLOCK = 32  # rows stepped together, one SIMD lane each
"""Rows the block kernel steps together, one SIMD lane each."""
# Sizes of the chain the kernel is compiled for, compile-time constants that
# :func:`make_block_kernel` rebinds per N (these are the double's): states 2N+2, parameters
# 5N+3, measured positions N+1 ([x, theta1..thetaN]).
NS, NP, NY = 6, 13, 3


@numba.njit
def _derivatives(PB, Z, F, s, D):
    """D[:, i] = dz/dt of lane i's state Z[:, i] under the force F[s, i] (one vectorised loop)."""
    for i in range(BLOCK):
        d = rhs(column_params(PB, 0, i), column_state(Z, 0, i), F[s, i])
        for r in range(6):
            D[r, i] = d[r]


@numba.njit
def _add_link_torques(PB, Z, G, D):
    """D[:, i] += the accelerations of lane i's link torques G[1:3, i] (N m), by superposition.

    The double's generated ``M(q)``; the chain's kernel has
    :func:`~dipcontrol.sim.batch.chain_physics.chain_link_torques` in its place.
    """
    for i in range(BLOCK):
        m = mass_matrix(column_params(PB, 0, i), Angle(*sincos(Z[2, i])), Angle(*sincos(Z[4, i])))
        a = solve3(m[0], m[1], m[2], m[3], m[4], m[5], 0.0, G[1, i], G[2, i])
        D[1, i] += a[0]
        D[3, i] += a[1]
        D[5, i] += a[2]


@numba.njit
def _axpy(out, Z, a, D):
    """out = Z + a D over the block."""
    for r in range(Z.shape[0]):
        for i in range(BLOCK):
            out[r, i] = Z[r, i] + a * D[r, i]


@numba.njit
def _weighted_square(Z, i, ref, w):
    """sum_j w_j (Z[j, i] - ref[j, i])^2 for one lane."""
    total = 0.0
    for j in range(NS):
        total += w[j, i] * (Z[j, i] - ref[j, i]) ** 2
    return total


@numba.njit
def _fallen(Z, i, fall_angle):
    """Whether lane i has a link beyond the fall angle."""
    fell = abs(Z[2, i]) > fall_angle
    for j in range(4, NS, 2):
        fell = fell | (abs(Z[j, i]) > fall_angle)
    return fell


_velocity = numba.njit(velocity_estimate)  # the one estimate of every loop


@numba.njit
def _quantised(v, quantum):
    """v rounded to a multiple of quantum (half to even, as np.round); quantum 0: unchanged."""
    return np.rint(v / quantum) * quantum if quantum > 0.0 else v


@numba.njit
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


@numba.njit
def _knot_blend(T, k, w, L):
    """``L[j, :] = (1 - w) T[k, j] + w T[k + 1, j]`` in every lane, for a (m, 2N+2) knot table."""
    for j in range(T.shape[1]):
        v = (1.0 - w) * T[k, j] + w * T[k + 1, j]
        for i in range(BLOCK):
            L[j, i] = v


@numba.njit
def _law_from_table(TT, TK, TU, TX, t, knot, LK, LR, LU):
    """The tabulated law at time t into every lane, as ``TimeVaryingFeedback.at``; -> knot.

    ``knot`` is the interval of the previous sample (times only grow): it moves forward to the
    last ``i`` with ``TT[i] <= t``, which is ``searchsorted(TT, t, 'right') - 1``.
    """
    m = TT.shape[0]
    if m == 1:
        for i in range(BLOCK):
            for j in range(TK.shape[1]):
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
    _knot_blend(TK, k, w, LK)
    _knot_blend(TX, k, w, LR)
    u_ff = (1.0 - w) * TU[k] + w * TU[k + 1]
    for i in range(BLOCK):
        LU[i] = u_ff
    return knot


@numba.njit(fastmath=FASTMATH, error_model="numpy")
def _simulate_block(b, loop, rules, rig, out):
    """Run rows ``b BLOCK ...`` together, one lane each, and write their outputs into ``out``.

    Lanes past the last row repeat it and are inactive from the start. A stopped lane keeps
    being computed with the others (a masked lane costs what an active one does) but nothing
    of it is taken; the block ends when no lane is active.
    """
    P, K, X0, XR, UEQ, QD, R = loop
    w, band, dt, n_steps, t_final, u_max, x_max, fall_angle, settle_tol = rules
    TT, TK, TU, TX, n_sub, Ts, DELAY, TAU, QUANTUM, SENSOR, noise, FNOISE, RESPONSE, PUSH, VTAU = rig
    status, t_end, x_final, max_abs_u, effort, itse, quadratic, last_outside = out
    n = P.shape[0]
    first = b * BLOCK
    rows = min(BLOCK, n - first)
    PB = np.empty((NP, BLOCK))
    lanes6 = np.empty((15, NS, BLOCK))  # states, stages, derivatives, law and weights by lane
    Z, ZN, Z2, Z3, Z4 = lanes6[0], lanes6[1], lanes6[2], lanes6[3], lanes6[4]
    D1, D2, D3, D4 = lanes6[5], lanes6[6], lanes6[7], lanes6[8]
    LK, LR, XRB, QB, WB = lanes6[9], lanes6[10], lanes6[11], lanes6[12], lanes6[13]
    XS = lanes6[14]  # the state the controller sees
    YOLD = np.zeros((NY, BLOCK))  # last measured positions
    lanes = np.zeros((18, BLOCK))  # scalars by lane
    D_ISE, D_EFF, D_QUAD = lanes[15], lanes[16], lanes[17]  # the step's integrals
    LU, RB, TAUB, CQ, AQ = lanes[0], lanes[1], lanes[2], lanes[3], lanes[4]
    FS = np.empty((4, BLOCK))  # applied force at the four RK4 stages
    FN, F, U_CMD, U_APP, U2 = lanes[5], lanes[6], lanes[7], lanes[8], lanes[9]
    T_END, PEAK, EFF, ISE, QUAD = lanes[10], lanes[11], lanes[12], lanes[13], lanes[14]
    LO = np.zeros((NS, BLOCK))
    DEL = np.zeros(BLOCK, dtype=np.int64)
    HEAD = np.zeros(BLOCK, dtype=np.int64)
    NOISE_ROW = np.zeros(BLOCK, dtype=np.int64)
    SENS = np.zeros(BLOCK, dtype=np.bool_)
    VTB = np.zeros(BLOCK)  # the velocity filter's time constant by lane
    ACTIVE = np.zeros(BLOCK, dtype=np.bool_)
    TAKE = np.zeros(BLOCK, dtype=np.bool_)  # lanes whose step is taken
    CODE = np.zeros(BLOCK, dtype=np.int8)
    ROW = np.zeros(BLOCK, dtype=np.int64)
    G = np.zeros((NY, BLOCK))  # pushes held over the sample: cart force (N), link torques (N m)
    for i in range(BLOCK):
        row = first + min(i, rows - 1)
        ROW[i] = row
        for j in range(NP):
            PB[j, i] = P[row, j]
        for j in range(NS):
            Z[j, i], LK[j, i], LR[j, i] = X0[row, j], K[row, j], XR[row, j]
            XRB[j, i], QB[j, i], WB[j, i] = XR[row, j], QD[row, j], w[j]
        LU[i], RB[i], TAUB[i] = UEQ[row], R[row], TAU[row]
        CQ[i], AQ[i], SENS[i], DEL[i] = QUANTUM[row, 0], QUANTUM[row, 1], SENSOR[row], DELAY[row]
        NOISE_ROW[i] = row if noise.shape[0] > 1 else 0
        VTB[i] = VTAU[row]
        if _fallen(Z, i, fall_angle):
            CODE[i] = FELL
        elif abs(Z[0, i]) > x_max:
            CODE[i] = LEFT_TRACK
        ACTIVE[i] = i < rows and CODE[i] == COMPLETED
    any_sensor, any_lag, with_q = SENS.any(), (TAUB > 0.0).any(), (QB > 0.0).any()
    any_delay = DEL.max() > 0
    track_band = (band < np.inf).any()
    noisy = noise.shape[0] > 0
    force_noisy, pushed = FNOISE.shape[0] > 0, PUSH.shape[1] > 0
    any_response = False
    for i in range(BLOCK):
        any_response |= RESPONSE[ROW[i]] != 1.0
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
            if pushed:  # the pulses on at the sample, held until the next one
                for i in range(BLOCK):
                    for j in range(NY):
                        G[j, i] = 0.0
                    for k in range(PUSH.shape[1]):
                        if PUSH[ROW[i], k, 0] <= t0 < PUSH[ROW[i], k, 1]:
                            G[int(PUSH[ROW[i], k, 2]), i] += PUSH[ROW[i], k, 3]
            if not any_sensor:  # the controller sees the true state
                for j in range(NS):
                    for i in range(BLOCK):
                        XS[j, i] = Z[j, i]
            else:
                for i in range(BLOCK):
                    if not SENS[i]:  # without sensor effects the controller sees the state
                        for j in range(NS):
                            XS[j, i] = Z[j, i]
                        continue
                    for j in range(NY):  # y = [x, theta1, ..., thetaN] and the velocity estimate
                        y = Z[2 * j, i]
                        if noisy:
                            y += noise[NOISE_ROW[i], sample, j]
                        y = _quantised(y, CQ[i] if j == 0 else AQ[i])
                        v = 0.0 if sample == 0 else _velocity(XS[2 * j + 1, i], y, YOLD[j, i], Ts, VTB[i])
                        XS[2 * j, i], XS[2 * j + 1, i] = y, v
                        YOLD[j, i] = y
            n_active = 0
            for i in range(BLOCK):  # u = u_eq - K (x - x_ref), the order of TimeVaryingFeedback
                Kx = (XS[0, i] - LR[0, i]) * LK[0, i]
                for j in range(1, NS):
                    Kx += (XS[j, i] - LR[j, i]) * LK[j, i]
                u = LU[i] - Kx
                if force_noisy:
                    u += FNOISE[ROW[i] if FNOISE.shape[0] > 1 else 0, sample]
                if any_response and RESPONSE[ROW[i]] != 1.0:  # u = u_prev + k (u_des - u_prev)
                    u = U_CMD[i] + RESPONSE[ROW[i]] * (u - U_CMD[i])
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
        if pushed:  # a push on the cart adds to the applied force (not to the effort)
            for s in range(4):
                for i in range(BLOCK):
                    FS[s, i] += G[0, i]
        _derivatives(PB, Z, FS, 0, D1)
        if pushed:
            _add_link_torques(PB, Z, G, D1)
        _axpy(Z2, Z, 0.5 * h, D1)
        _derivatives(PB, Z2, FS, 1, D2)
        if pushed:
            _add_link_torques(PB, Z2, G, D2)
        _axpy(Z3, Z, 0.5 * h, D2)
        _derivatives(PB, Z3, FS, 2, D3)
        if pushed:
            _add_link_torques(PB, Z3, G, D3)
        _axpy(Z4, Z, h, D3)
        _derivatives(PB, Z4, FS, 3, D4)
        if pushed:
            _add_link_torques(PB, Z4, G, D4)
        for r in range(NS):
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
            total = ZN[0, i]
            for j in range(1, NS):
                total += ZN[j, i]
            finite = np.isfinite(total + d_ise + d_quad + d_eff + FN[i])
            CODE[i] = DIVERGED if ACTIVE[i] & (not finite) else CODE[i]  # the step is not taken
            TAKE[i] = ACTIVE[i] & finite
        if track_band:
            for j in range(NS):
                for i in range(BLOCK):
                    last = updated_last_outside(
                        LO[j, i], Z[j, i] - XRB[j, i], ZN[j, i] - XRB[j, i], band[j], t0, h, t_new
                    )
                    LO[j, i] = last if TAKE[i] else LO[j, i]
        n_active = 0
        for i in range(BLOCK):  # take the step where it is taken, then the stop rules
            take = TAKE[i]
            for j in range(NS):
                Z[j, i] = ZN[j, i] if take else Z[j, i]
            F[i] = FN[i] if take else F[i]
            T_END[i] = t_new if take else T_END[i]
            PEAK[i] = max(PEAK[i], abs(FN[i])) if take else PEAK[i]
            EFF[i] += D_EFF[i] if take else 0.0
            ISE[i] += D_ISE[i] if take else 0.0
            QUAD[i] += D_QUAD[i] if take else 0.0
            fell = _fallen(Z, i, fall_angle)
            left = abs(Z[0, i]) > x_max
            CODE[i] = (FELL if fell else LEFT_TRACK if left else CODE[i]) if take else CODE[i]
            settled = abs(Z[1, i]) < settle_tol
            for j in range(3, NS, 2):
                settled = settled & (abs(Z[j, i]) < settle_tol)
            for j in range(NS):
                settled = settled & (abs(Z[j, i] - XRB[j, i]) < settle_tol)
            ACTIVE[i] = take & (not (fell | left | settled))
            n_active += ACTIVE[i]
        step += 1
    for i in range(rows):
        row = first + i
        status[row] = CODE[i]
        t_end[row] = T_END[i]
        for j in range(NS):
            x_final[row, j] = Z[j, i]
            last_outside[row, j] = LO[j, i]
        max_abs_u[row] = PEAK[i]
        effort[row] = EFF[i]
        itse[row] = ISE[i]
        quadratic[row] = QUAD[i]


def make_block_kernel(key: str, n_links: int | None = None) -> numba.core.registry.CPUDispatcher:
    """The parallel block kernel; ``key`` (:func:`~dipcontrol.sim.batch.jit.physics_key`) and
    ``n_links`` enter Numba's cache key as closure cells.

    ``n_links`` None: the double's generated physics; a number N >= 1: the closed form of the
    chain (:func:`~dipcontrol.sim.batch.chain_physics.chain_derivatives`), with the sizes
    ``NS, NP, NY`` of N links compiled in.
    """

    def block_kernel(loop, rules, rig, n_chunks, out):
        key, n_links  # noqa: B018 - referenced so that they are closure cells (the cache key)
        n_blocks = (loop.P.shape[0] + BLOCK - 1) // BLOCK
        for chunk in numba.prange(n_chunks):
            for b in range(chunk, n_blocks, n_chunks):
                _simulate_block(b, loop, rules, rig, out)

    if n_links is None:
        return compile_kernel(block_kernel)
    sizes = {"NS": 2 * n_links + 2, "NP": 5 * n_links + 3, "NY": n_links + 1}
    simulate = rebound(
        _simulate_block,
        _derivatives=chain_derivatives,
        _add_link_torques=chain_link_torques,
        _weighted_square=rebound(_weighted_square, **sizes),
        _fallen=rebound(_fallen, **sizes),
        **sizes,
    )
    kernel = rebind(block_kernel, _simulate_block=simulate)
    kernel.__qualname__ = f"{block_kernel.__qualname__}_{n_links}_links"  # its own cache index
    return compile_kernel(kernel)


KERNEL = make_block_kernel(physics_key())
"""The compiled block kernel for the current physics (rows the ideal kernel does not take)."""


@functools.cache
def chain_kernel(n_links: int) -> numba.core.registry.CPUDispatcher:
    """The block kernel on the closed form of a chain of ``n_links`` links (made once per N)."""
    return make_block_kernel(physics_key(), n_links)


def run_blocks(
    loop: RowInputs, rules: StepRules, rig: RigInputs, out: KernelOutputs, n_links: int | None = None
) -> None:
    """Simulate the n rows of ``loop`` (and ``rig``) on the block kernel, writing ``out`` (n rows).

    ``n_links`` None: the double's generated physics; N: the closed form of N links.
    """
    kernel = KERNEL if n_links is None else chain_kernel(n_links)
    kernel(loop, rules, rig, min(numba.get_num_threads(), -(-len(loop.K) // BLOCK)), out)
