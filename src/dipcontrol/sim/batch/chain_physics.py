"""The closed form of the chain of N links, compiled for the block kernel (any N, lanes at once).

:func:`chain_derivatives` is the general kernel's physics: for every lane of a block it
assembles ``M(q)`` and ``F(q, qd, u)`` of :mod:`dipcontrol.model.chain` (the formulas of its
module docstring) and solves the (N+1) x (N+1) system by Gaussian elimination on the upper
triangle (``M`` is symmetric positive definite, so no pivoting); :func:`chain_link_torques`
solves the same ``M(q)`` for the accelerations of pushes on links (the benchmark's suite).
Every loop has the lanes innermost, so that LLVM vectorises it over the block as it does the
generated double's physics. Hand-written because ``np.linalg.solve`` takes one system at a
time (a call per lane and stage) and allocates. N is read from the state's row count, 2 N + 2.
"""

from __future__ import annotations

import numba
import numpy as np

from dipcontrol.sim.batch.physics import sincos


@numba.njit
def _chain_mass(PB, Z, W, n):
    """Into the scratch ``W``: sin, cos, ``h_k``, the total link mass and ``M(q)`` of every lane.

    -> the views ``(SN, CS, H, B, FAC, A)`` of ``W``; ``B`` (the right-hand side) is left to
    the caller. Only the upper triangle of ``A`` is filled.
    """
    nq = n + 1
    SN, CS, H, B = W[:n], W[n : 2 * n], W[2 * n : 3 * n], W[3 * n : 3 * n + nq]
    MU, FAC = W[3 * n + nq], W[3 * n + nq + 1]
    A = W[3 * n + nq + 2 :].reshape((nq, nq, W.shape[1]))
    MU[:] = 0.0
    for k in range(n):
        for i in range(W.shape[1]):
            SN[k, i], CS[k, i] = sincos(Z[2 + 2 * k, i])
    for k in range(n - 1, -1, -1):  # h_k and c_kk from the mass beyond link k, outwards in
        for i in range(W.shape[1]):
            m, L, l, J = PB[1 + k, i], PB[1 + n + k, i], PB[1 + 2 * n + k, i], PB[1 + 3 * n + k, i]  # noqa: E741
            H[k, i] = m * l + L * MU[i]
            A[k + 1, k + 1, i] = J + m * l * l + L * L * MU[i]
            MU[i] += m
    for i in range(W.shape[1]):
        A[0, 0, i] = PB[0, i] + MU[i]
    for k in range(n):
        for i in range(W.shape[1]):
            A[0, k + 1, i] = H[k, i] * CS[k, i]
    for r in range(n):
        for k in range(r + 1, n):  # c_rk = L_r h_k (r < k), times cos of theta_r - theta_k
            for i in range(W.shape[1]):
                c = PB[1 + n + r, i] * H[k, i]
                A[r + 1, k + 1, i] = c * (CS[r, i] * CS[k, i] + SN[r, i] * SN[k, i])
    return SN, CS, H, B, FAC, A


@numba.njit
def _chain_solve(A, B, FAC):
    """``B <- A^-1 B`` in every lane, by elimination on the upper triangle (A[r, j] = A[j, r])."""
    nq = B.shape[0]
    for j in range(nq):
        for r in range(j + 1, nq):
            for i in range(B.shape[1]):
                FAC[i] = A[j, r, i] / A[j, j, i]
            for c in range(r, nq):
                for i in range(B.shape[1]):
                    A[r, c, i] -= FAC[i] * A[j, c, i]
            for i in range(B.shape[1]):
                B[r, i] -= FAC[i] * B[j, i]
    for r in range(nq - 1, -1, -1):  # back substitution, the accelerations into B
        for c in range(r + 1, nq):
            for i in range(B.shape[1]):
                B[r, i] -= A[r, c, i] * B[c, i]
        for i in range(B.shape[1]):
            B[r, i] /= A[r, r, i]


@numba.njit
def chain_derivatives(PB, Z, F, s, D):
    """D[:, i] = dz/dt of lane i's state Z[:, i] (2N+2 rows) under the force F[s, i], N.

    ``PB`` holds each lane's ``Params.as_tuple()`` (5 N + 3 rows): ``M, m1..mN, L1..LN,
    l1..lN, J1..JN, g, b0, b1..bN``.
    """
    n = (Z.shape[0] - 2) // 2
    nq, lanes = n + 1, Z.shape[1]
    W = np.empty((3 * n + nq + 2 + nq * nq, lanes))  # one scratch block: a single allocation
    SN, CS, H, B, FAC, A = _chain_mass(PB, Z, W, n)
    for i in range(lanes):
        B[0, i] = F[s, i] - PB[2 + 4 * n, i] * Z[1, i]
    for k in range(n):
        for i in range(lanes):
            w = Z[3 + 2 * k, i]
            B[0, i] += H[k, i] * SN[k, i] * w * w
            # gravity and joint friction: tau_k - tau_{k+1}, tau_k = b_k (w_k - w_{k-1})
            w_in = Z[1 + 2 * k, i] if k > 0 else 0.0
            tau = PB[3 + 4 * n + k, i] * (w - w_in)
            tau_out = PB[4 + 4 * n + k, i] * (Z[5 + 2 * k, i] - w) if k < n - 1 else 0.0
            B[k + 1, i] = PB[1 + 4 * n, i] * H[k, i] * SN[k, i] - tau + tau_out
    for r in range(n):
        for k in range(r + 1, n):  # c_rk = L_r h_k (r < k), times sin of theta_r - theta_k
            for i in range(lanes):
                c = PB[1 + n + r, i] * H[k, i]
                sin_rk = SN[r, i] * CS[k, i] - CS[r, i] * SN[k, i]
                wr, wk = Z[3 + 2 * r, i], Z[3 + 2 * k, i]
                B[r + 1, i] -= c * sin_rk * wk * wk
                B[k + 1, i] += c * sin_rk * wr * wr
    _chain_solve(A, B, FAC)
    for k in range(nq):
        for i in range(lanes):
            D[2 * k, i] = Z[2 * k + 1, i]
            D[2 * k + 1, i] = B[k, i]


@numba.njit
def chain_link_torques(PB, Z, G, D):
    """D[:, i] += the accelerations ``M(q)^-1 [0, G[1:, i]]`` of lane i's link torques (N m).

    ``G`` has N+1 rows (row 0, the cart's push, is in the force already); a torque on link k
    is the generalised force on its absolute angle theta_k.
    """
    n = (Z.shape[0] - 2) // 2
    W = np.empty((3 * n + n + 1 + 2 + (n + 1) * (n + 1), Z.shape[1]))
    _, _, _, B, FAC, A = _chain_mass(PB, Z, W, n)
    for i in range(Z.shape[1]):
        B[0, i] = 0.0
    for k in range(n):
        for i in range(Z.shape[1]):
            B[k + 1, i] = G[k + 1, i]
    _chain_solve(A, B, FAC)
    for k in range(n + 1):
        for i in range(Z.shape[1]):
            D[2 * k + 1, i] += B[k, i]
