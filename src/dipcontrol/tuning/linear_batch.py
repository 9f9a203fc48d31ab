"""Exact, batched scoring of LQR weight candidates on a linear plant (no time stepping).

GA/PSO tuning scores a whole population of (Q, R) candidates per generation. On the linear
plant every piece of that score has a closed form: the CARE solution ``S`` and gain ``K``,
and the infinite-horizon integrals of quadratic forms of the closed-loop state, which are
quadratic forms of Lyapunov solutions. This module computes them for the whole population at
once with stacked NumPy linear algebra; an ill-posed candidate gets ``ok=False`` / NaN rows,
never an exception.

CARE (:func:`care_batch`): one batched ``eig`` of the Hamiltonians, stable eigenvectors
``[U1; U2]`` give ``S = U2 U1^-1``, then Newton-Kleinman corrections to the rounding floor; a
row is accepted only on a certificate (relative residual below 1e-10, a Hurwitz closed loop).
Lyapunov equations (:func:`lyapunov_batch`): one batched LU over the nx(nx+1)/2 unknowns of
the symmetric solution. The public functions run with BLAS on one thread. The method in
full, and why it is hand-written: ``docs/design/tuning.md``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dipcontrol.blas import one_blas_thread
from dipcontrol.errors import DipcontrolError

_EPS = np.finfo(float).eps
# Poles closer to the imaginary axis than this (relative to the largest pole) count as
# unstable: a defective pair on the axis is computed up to ~sqrt(eps) off it.
_AXIS_MARGIN = np.sqrt(_EPS)
_NEWTON_TARGET = 64 * _EPS  # relative CARE residual at which refinement stops
_NEWTON_MAX_STEPS = 4  # quadratic convergence needs 1-2 from the eigenvector start
_CARE_TOL = 1e-10  # relative CARE residual an accepted candidate must reach

_Result = TypeVar("_Result")

__all__ = [
    "CareBatch",
    "JOptimTerms",
    "QuadraticIntegrals",
    "care_batch",
    "j_optim_terms",
    "lqr_cost",
    "lyapunov_batch",
    "quadratic_integrals",
]


@dataclass(frozen=True)
class CareBatch:
    """Stabilising CARE solutions for a batch of n weight candidates.

    Attributes
    ----------
    S : ndarray, shape (n, nx, nx)
        Solution of ``A^T S + S A - S B R^-1 B^T S + Q = 0``.
    K : ndarray, shape (n, nu, nx)
        Optimal gain ``R^-1 B^T S`` (``u = -K x``; u in N for the DIP).
    poles : ndarray of complex, shape (n, nx)
        Closed-loop poles of ``A - B K`` (1/s), sorted by real part: the stable eigenvalues of
        the Hamiltonian.
    ok : ndarray of bool, shape (n,)
        True where the candidate is well posed and solved; other rows are NaN.
    """

    S: NDArray[np.float64]
    K: NDArray[np.float64]
    poles: NDArray[np.complex128]
    ok: NDArray[np.bool_]


class QuadraticIntegrals(NamedTuple):
    """``i0 = ∫ z'Pz dt`` and ``i1 = ∫ t z'Pz dt`` over [0, inf), each (n,)."""

    i0: NDArray[np.float64]
    i1: NDArray[np.float64]


class JOptimTerms(NamedTuple):
    """The two terms of paper eq. (30), each (n,): ``J_optim = effort + itse``.

    effort : ``1/2 ∫ u'Ru dt``; itse : ``∫ t z'Ez dt``, the integral of time-weighted squared error.
    """

    effort: NDArray[np.float64]
    itse: NDArray[np.float64]


def _batch_kernel(func: Callable[..., _Result]) -> Callable[..., _Result]:
    """Run a public batch function on one BLAS thread and without floating-point warnings.

    The stacked matrices are tiny, so BLAS threads only add wake-up stalls (see the module
    docstring). Bad candidates (inf weights, R near 0) overflow on purpose and are reported
    through ``ok`` / NaN rows, so their warnings carry no information.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> _Result:
        with one_blas_thread(), np.errstate(all="ignore"):
            return func(*args, **kwargs)

    return wrapper


#: Below this many candidates the eigen-decompositions run on one thread.
_SPLIT_ROWS = 32


@functools.cache
def _helper_thread() -> ThreadPoolExecutor:
    """One worker thread beside the caller's: LAPACK releases the GIL, so two cores work."""
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="dipcontrol-eig")


def _eig_rows(H: NDArray) -> tuple[NDArray, NDArray]:
    """``np.linalg.eig`` of a stack (n, m, m), its two halves on two threads for large n.

    The stacked eigen-decompositions are most of a CARE batch; on this 2-core machine two
    halves on two threads take about 55 % of the time of one call (3.4 ms -> 1.9 ms for 100
    Hamiltonians of 12 x 12, ``benchmarks/bench_tuning.py``). The results are the same
    numbers: each matrix is decomposed alone either way.
    """
    n = len(H)
    if n < _SPLIT_ROWS:
        return np.linalg.eig(H)
    half = n // 2
    future = _helper_thread().submit(np.linalg.eig, H[half:])
    w1, V1 = np.linalg.eig(H[:half])
    w2, V2 = future.result()
    return np.concatenate((w1, w2)), np.concatenate((V1, V2))


@_batch_kernel
def care_batch(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike) -> CareBatch:
    """Solve the continuous algebraic Riccati equation for a batch of (Q, R) weights.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix (1/s), shared by the batch.
    B : array_like, shape (nx, nu)
        Input matrix, shared by the batch.
    Q : array_like, shape (n, nx, nx) or (n, nx)
        State weights, or their diagonals. A single full matrix must be passed as ``Q[None]``
        (an (nx, nx) array is read as nx diagonals).
    R : array_like, shape (n, nu, nu), (n, nu) or (n,)
        Input weights, their diagonals, or (when nu = 1) scalars.

    Returns
    -------
    CareBatch
        The solutions, gains and poles, with ``ok`` per candidate.

    Raises
    ------
    DipcontrolError
        On malformed shapes.

    Notes
    -----
    Only the symmetric parts of Q and R enter the cost, so they are symmetrised. Candidates
    with non-finite weights, R not positive definite, or no stabilising solution (Hamiltonian
    eigenvalues on the imaginary axis, singular U1, residual or closed loop not certified) get
    ``ok=False`` and NaN rows; they never raise.
    """
    A, B = _plant(A, B)
    nx, nu = B.shape
    Q = _candidate_weights(Q, nx, "Q")
    n = Q.shape[0]
    R = _input_weights(R, nu, n)

    ok = _finite_rows(Q) & _finite_rows(R)
    R = _where_rows(ok, R, np.eye(nu))
    r_eig = np.linalg.eigvalsh(R)
    ok &= r_eig[:, 0] > nu * _EPS * np.abs(r_eig).max(axis=1)
    R = _where_rows(ok, R, np.eye(nu))
    G = B @ np.linalg.solve(R, B.T)  # B R^-1 B^T, (n, nx, nx)

    H = np.concatenate(
        (
            np.concatenate((np.broadcast_to(A, G.shape), -G), axis=2),
            np.concatenate((-Q, np.broadcast_to(-A.T, G.shape)), axis=2),
        ),
        axis=1,
    )
    ok &= _finite_rows(H)
    # Placeholder for bad rows: a Hamiltonian whose stable subspace is [I; 0] (S = 0).
    H = _where_rows(ok, H, np.diag(np.r_[-np.ones(nx), np.ones(nx)]))
    w, V = _eig_rows(H)
    # Sorted by real part, then imaginary (np.sort's order): the first nx are the stable ones.
    stable = np.argsort(w, axis=1)[:, :nx]
    poles = np.take_along_axis(w, stable, axis=1).astype(complex)  # of A - B K, the solution's
    U = np.take_along_axis(V, stable[:, None, :], axis=2)
    U1, U2 = U[:, :nx], U[:, nx:]
    U1_inv = _solve_rows(U1, np.eye(nx))
    S = _sym((U2 @ U1_inv).real)  # U2 U1^-1

    def modal_correction(rows: NDArray, K: NDArray, residual: NDArray) -> NDArray:
        return _modal_lyapunov(U1[rows], U1_inv[rows], poles[rows], residual)

    def exact_correction(rows: NDArray, K: NDArray, residual: NDArray) -> NDArray:
        return _solve_lyapunov(A - B @ K, residual[:, None])[:, 0]

    S, K, rel_residual = _newton_refine(A, B, Q, R, S, ok, (modal_correction, exact_correction))
    ok &= (rel_residual < _CARE_TOL) & _is_hurwitz(poles)
    Acl = A - B @ K
    checked = np.flatnonzero(ok)
    doubtful = checked[~_lyapunov_certificate(Acl[checked], S[checked])]
    if doubtful.size:
        ok[doubtful] = _is_hurwitz(_poles(Acl[doubtful]))
    for M in (S, K, poles):
        M[~ok] = np.nan
    return CareBatch(S=S, K=K, poles=poles, ok=ok)


@_batch_kernel
def lyapunov_batch(Acl: ArrayLike, P: ArrayLike) -> NDArray[np.float64]:
    """Solve ``Acl^T X + X Acl + P = 0`` for a batch (also for repeated, defective poles).

    Parameters
    ----------
    Acl : array_like, shape (n, nx, nx)
        Matrices (1/s).
    P : array_like, shape (nx, nx) or (n, nx, nx)
        Right-hand sides, shared or one per row; symmetrised (X is then symmetric; the
        integrals only see the symmetric part).

    Returns
    -------
    X : ndarray, shape (n, nx, nx)
        The solutions. NaN rows where the inputs are not finite or LAPACK finds the equation
        singular (``λi + λj = 0`` for two poles); near-singular rows are as accurate as their
        conditioning allows.
    """
    Acl = _matrix_batch(Acl)
    n, nx = Acl.shape[:2]
    P = _shared_or_batch(P, n, nx, "P")
    return _solve_lyapunov(Acl, P[:, None])[:, 0]


@_batch_kernel
def quadratic_integrals(Acl: ArrayLike, z0: ArrayLike, P: ArrayLike) -> QuadraticIntegrals:
    """Closed-form ``∫ z'Pz dt`` and ``∫ t z'Pz dt`` over [0, inf) for ``z' = Acl z``.

    Parameters
    ----------
    Acl : array_like, shape (n, nx, nx)
        Closed-loop matrices (1/s).
    z0 : array_like, shape (nx,) or (n, nx)
        Initial states, shared or one per row.
    P : array_like, shape (nx, nx) or (n, nx, nx)
        Weights, shared or one per row (symmetrised).

    Returns
    -------
    QuadraticIntegrals
        ``i0``, ``i1``, each of shape (n,): +inf where Acl is not Hurwitz (divergence, whatever
        z0), NaN where Acl is not finite.

    Notes
    -----
    ``I0 = z0'X z0`` and ``I1 = z0'Y z0`` with ``Acl^T X + X Acl + P = 0`` and
    ``Acl^T Y + Y Acl + X = 0``.
    """
    Acl = _matrix_batch(Acl)
    n, nx = Acl.shape[:2]
    z0 = _states(z0, n, nx)
    P = _shared_or_batch(P, n, nx, "P")
    poles = _poles(Acl)
    solve = _LyapunovOperator(Acl)
    X = solve(P[:, None])
    Y = solve(X)
    i0, i1 = _integral_values(poles, z0, np.concatenate((X, Y), axis=1)).T
    return QuadraticIntegrals(i0=i0, i1=i1)


@_batch_kernel
def j_optim_terms(
    A: ArrayLike,
    B: ArrayLike,
    K: ArrayLike,
    R: ArrayLike,
    z0: ArrayLike,
    error_weight: ArrayLike,
    poles: ArrayLike | None = None,
) -> JOptimTerms:
    """The terms of paper eq. (30) for ``u = -K z``: ``J_optim = effort + itse``.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix (1/s), shared by the batch.
    B : array_like, shape (nx, nu)
        Input matrix, shared by the batch.
    K : array_like, shape (n, nu, nx)
        Gains (``CareBatch.K``).
    R : array_like, shape (n, nu, nu), (n, nu) or (n,)
        Input weights, their diagonals, or (when nu = 1) scalars.
    z0 : array_like, shape (nx,) or (n, nx)
        Initial error state (SI units, rad).
    error_weight : array_like, shape (nx, nx) or (n, nx, nx)
        ``E`` with ``e^2 = z'Ez``; the paper's is ``diag(1, 0, 1, 0, 1, 0)`` (cart error, theta1,
        theta2).
    poles : array_like, shape (n, nx), optional
        Poles of ``A - B K`` when known (``CareBatch.poles``), else computed here; they decide
        only which rows converge (+inf otherwise).

    Returns
    -------
    JOptimTerms
        ``effort = 1/2 ∫ u'Ru dt`` and ``itse = ∫ t e^2 dt``, each of shape (n,): +inf where the
        closed loop is not Hurwitz, NaN where K is not finite.
    """
    Acl, K, R = _closed_loop(A, B, K, R)
    n, nx = Acl.shape[:2]
    z0 = _states(z0, n, nx)
    E = _shared_or_batch(error_weight, n, nx, "error_weight")
    poles = _poles(Acl) if poles is None else _given_poles(poles, n, nx)
    solve = _LyapunovOperator(Acl)
    X = solve(np.stack((K.swapaxes(1, 2) @ R @ K, E), axis=1))
    Y = solve(X[:, 1:])
    effort2, itse = _integral_values(poles, z0, np.concatenate((X[:, :1], Y), axis=1)).T
    return JOptimTerms(effort=0.5 * effort2, itse=itse)


@_batch_kernel
def lqr_cost(
    A: ArrayLike, B: ArrayLike, K: ArrayLike, Q: ArrayLike, R: ArrayLike, z0: ArrayLike
) -> NDArray[np.float64]:
    """Quadratic cost ``∫ (z'Qz + u'Ru) dt`` over [0, inf) for ``u = -K z``, shape (n,).

    For the LQR gain it equals ``z0' S z0``; the paper's ``J_lqr`` (eq. (28)) is half of it.
    Shapes as in :func:`care_batch` (Q, R) and :func:`j_optim_terms` (K, z0); +inf where the
    closed loop is not Hurwitz, NaN where K is not finite.
    """
    Acl, K, R = _closed_loop(A, B, K, R)
    n, nx = Acl.shape[:2]
    z0 = _states(z0, n, nx)
    Q = _candidate_weights(Q, nx, "Q", n)
    poles = _poles(Acl)
    X = _solve_lyapunov(Acl, (Q + K.swapaxes(1, 2) @ R @ K)[:, None])
    return _integral_values(poles, z0, X)[:, 0]


# --- numerical core -------------------------------------------------------------------


def _newton_refine(
    A: NDArray,
    B: NDArray,
    Q: NDArray,
    R: NDArray,
    S: NDArray,
    ok: NDArray,
    corrections: tuple[Callable[[NDArray, NDArray, NDArray], NDArray], ...],
) -> tuple[NDArray, NDArray, NDArray]:
    """Newton-Kleinman steps ``Acl^T dS + dS Acl = -Res(S)`` on the rows that need them.

    Each solver of ``corrections`` (called with the rows, their K and residual) takes in turn
    the rows above the target that the previous ones could not improve. A row stops at the
    target residual or when a step no longer halves it (its rounding floor, set by the
    conditioning of the candidate, if an earlier step of the same solver did halve it); a
    step that does not help is dropped. Returns S, its gain K and the relative CARE residual.
    """
    residual, rel, K = _care_residual(A, B, Q, R, S)
    todo_next = ok & (rel > _NEWTON_TARGET)
    for correction in corrections:
        active, improved = todo_next.copy(), np.zeros_like(ok)
        for _ in range(_NEWTON_MAX_STEPS):
            todo = np.flatnonzero(active)
            if todo.size == 0:
                break
            S_new = _sym(S[todo] + correction(todo, K[todo], residual[todo]))
            residual_new, rel_new, K_new = _care_residual(A, B, Q[todo], R[todo], S_new)
            better = rel_new < rel[todo]  # NaN compares False: the previous iterate stays
            halved = rel_new < 0.5 * rel[todo]
            improved[todo] |= halved
            active[todo] = halved & (rel_new > _NEWTON_TARGET)
            keep = todo[better]
            S[keep], K[keep] = S_new[better], K_new[better]
            residual[keep], rel[keep] = residual_new[better], rel_new[better]
        todo_next = todo_next & ~improved & (rel > _NEWTON_TARGET)
    return S, K, rel


def _modal_lyapunov(U1: NDArray, U1_inv: NDArray, poles: NDArray, P: NDArray) -> NDArray:
    """Approximate X (n, nx, nx) with ``Acl0^T X + X Acl0 + P = 0`` in the eigenbasis of Acl0.

    ``Acl0 = U1 diag(poles) U1^-1`` is the closed loop of the eigenvector start: the stable
    eigenvectors of the Hamiltonian diagonalise it. With ``X = U1^-T M U1^-1`` the equation
    is diagonal, ``M_ij = -(U1^T P U1)_ij / (p_i + p_j)``. Its error grows with the condition
    of U1, but it only corrects a Newton iterate: its residual is measured afterwards.
    """
    M = -(U1.swapaxes(-1, -2) @ P @ U1) / (poles[..., :, None] + poles[..., None, :])
    return _sym((U1_inv.swapaxes(-1, -2) @ M @ U1_inv).real)


def _lyapunov_certificate(Acl: NDArray, S: NDArray) -> NDArray:
    """(n,) True where ``S > 0`` and ``Acl^T S + S Acl < 0`` beyond rounding: Acl is Hurwitz.

    Lyapunov's theorem. For a CARE solution ``Acl^T S + S Acl = -(Q + K^T R K)`` up to the
    residual, so this holds whenever Q > 0 and S > 0; an eigenvalue check decides the rest.
    The shifts bound the rounding of the products (a few ulps of the norms).
    """
    nx = S.shape[-1]
    AtS = Acl.swapaxes(1, 2) @ S
    s_norm = _fro(S)[:, None, None]
    eye = np.eye(nx)
    return _positive_definite(S - nx * _EPS * s_norm * eye) & _positive_definite(
        -(AtS + AtS.swapaxes(1, 2)) - 4 * nx * _EPS * _fro(Acl)[:, None, None] * s_norm * eye
    )


def _positive_definite(M: NDArray) -> NDArray:
    """(n,) True where the symmetric M is positive definite: one batched Cholesky.

    LAPACK stops the whole batch at the first failure, so the rows are screened by their
    eigenvalues only then.
    """
    try:
        np.linalg.cholesky(M)
        return np.ones(len(M), dtype=bool)
    except np.linalg.LinAlgError:
        return np.linalg.eigvalsh(M)[:, 0] > 0


def _care_residual(
    A: NDArray, B: NDArray, Q: NDArray, R: NDArray, S: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """CARE residual (n, nx, nx), its norm relative to its terms' norms (n,), and K.

    ``S B R^-1 B^T S`` is formed as ``(S B) K`` with ``K = R^-1 (S B)^T``: for large S the
    product ``S (B R^-1 B^T) S`` loses digits to cancellation that B^T S loses only once.
    """
    SB = S @ B
    K = np.linalg.solve(R, SB.swapaxes(1, 2))
    AtS = A.T @ S
    SGS = SB @ K
    residual = AtS + AtS.swapaxes(1, 2) - SGS + Q
    scale = 2 * _fro(AtS) + _fro(SGS) + _fro(Q) + np.finfo(float).tiny
    return residual, _fro(residual) / scale, K


def _solve_lyapunov(Acl: NDArray, P: NDArray) -> NDArray:
    """X (n, m, nx, nx) with ``Acl^T X + X Acl + P = 0`` for m symmetric P (n, m, nx, nx).

    Rows with non-finite input or a singular equation come back NaN (see
    :class:`_LyapunovOperator`).
    """
    return _LyapunovOperator(Acl)(P)


class _LyapunovOperator:
    """The operator ``X -> Acl^T X + X Acl`` on symmetric X, built once for several solves.

    The unknowns are the nx(nx+1)/2 entries of the symmetric X on and above the diagonal:
    one batched LU of (n, 21, 21) for nx = 6, a fifth of the full Kronecker (36, 36) cost.
    Calling it with P (n, m, nx, nx) returns X (n, m, nx, nx); rows with non-finite Acl or P
    or a singular equation come back NaN.
    """

    def __init__(self, Acl: NDArray) -> None:
        n, nx = Acl.shape[:2]
        self.rows, self.cols, operator_map = _lyapunov_map(nx)
        self.good = _finite_rows(Acl)
        At = _where_rows(self.good, Acl, -np.eye(nx)).swapaxes(1, 2)
        m = self.rows.size
        self.L = (At.reshape(n, nx * nx) @ operator_map).reshape(n, m, m)

    def __call__(self, P: NDArray) -> NDArray:
        rows, cols = self.rows, self.cols
        good = self.good & _finite_rows(P)
        rhs = -_where_rows(good, P, 0.0)[:, :, rows, cols].swapaxes(1, 2)
        x = _solve_rows(self.L, rhs).swapaxes(1, 2)
        X = np.empty(P.shape)
        X[:, :, rows, cols] = x
        X[:, :, cols, rows] = x
        X[~good] = np.nan
        return X


@functools.lru_cache(maxsize=8)
def _lyapunov_map(nx: int) -> tuple[NDArray, NDArray, NDArray]:
    """Upper-triangle indices and the (nx^2, m^2) map from ``vec(At)`` to the operator.

    Equation e = (i, j), i <= j, is ``sum_k At[i,k] X[k,j] + At[j,k] X[i,k]``, and each
    X[a,b] is the unknown number ``unknown[a, b]`` of the upper triangle.
    """
    rows, cols = np.triu_indices(nx)
    m = rows.size
    unknown = np.empty((nx, nx), dtype=int)
    unknown[rows, cols] = unknown[cols, rows] = np.arange(m)
    e, i, j = np.arange(m)[:, None], rows[:, None], cols[:, None]
    k = np.arange(nx)[None, :]
    operator_map = np.zeros((nx, nx, m, m))
    np.add.at(operator_map, (i, k, e, unknown[k, j]), 1.0)
    np.add.at(operator_map, (j, k, e, unknown[i, k]), 1.0)
    return rows, cols, operator_map.reshape(nx * nx, m * m)


def _solve_rows(M: NDArray, rhs: NDArray) -> NDArray:
    """Batched ``M^-1 rhs``; NaN rows where M is singular instead of a LinAlgError.

    Singular rows are screened only when LAPACK reports one, which keeps the common path
    to a single batched LU.
    """
    try:
        return np.linalg.solve(M, rhs)
    except np.linalg.LinAlgError:
        sv = np.linalg.svd(M, compute_uv=False)
        regular = sv[:, -1] > M.shape[-1] * _EPS * sv[:, 0]
        X = np.linalg.solve(_where_rows(regular, M, np.eye(M.shape[-1])), rhs)
        X[~regular] = np.nan
        return X


def _integral_values(poles: NDArray, z0: NDArray, X: NDArray) -> NDArray:
    """``z0' X_k z0`` for X (n, m, nx, nx) -> (n, m): +inf if not Hurwitz, NaN if poles NaN."""
    values = np.einsum("bi,bkij,bj->bk", z0, X, z0)
    divergent = np.where(np.isfinite(poles).all(axis=1), np.inf, np.nan)
    return np.where(_is_hurwitz(poles)[:, None], values, divergent[:, None])


def _poles(M: NDArray) -> NDArray:
    """Eigenvalues (n, nx) of a batch of matrices; NaN rows where a matrix is not finite."""
    finite = _finite_rows(M)
    poles = np.linalg.eigvals(_where_rows(finite, M, 0.0)).astype(complex)
    poles[~finite] = np.nan
    return poles


def _is_hurwitz(poles: NDArray) -> NDArray:
    """(n,) True where every pole is left of the axis by the margin (NaN rows are False)."""
    return (poles.real < -_AXIS_MARGIN * np.abs(poles).max(axis=1, keepdims=True)).all(axis=1)


def _sym(M: NDArray) -> NDArray:
    return 0.5 * (M + M.swapaxes(-1, -2))


def _fro(M: NDArray) -> NDArray:
    return np.sqrt((M * M).sum(axis=(-2, -1)))


def _finite_rows(M: NDArray) -> NDArray:
    return np.isfinite(M).all(axis=tuple(range(1, M.ndim)))


def _where_rows(good: NDArray, M: NDArray, fill: ArrayLike) -> NDArray:
    """M with the rows that are not good replaced by fill (M itself, not a copy, if all are)."""
    if good.all():
        return M
    return np.where(good.reshape((-1,) + (1,) * (M.ndim - 1)), M, fill)


# --- argument checks (shapes of the call; per-candidate values are never checked here) --


def _plant(A: ArrayLike, B: ArrayLike) -> tuple[NDArray, NDArray]:
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise DipcontrolError(f"A must be a square (nx, nx) array, got shape {A.shape}")
    if B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise DipcontrolError(
            f"B must have shape (nx, nu) = ({A.shape[0]}, nu), got {B.shape}; "
            "pass one input as a column, B.reshape(-1, 1)"
        )
    if not (np.isfinite(A).all() and np.isfinite(B).all()):
        raise DipcontrolError("A and B must be finite: they are shared by the whole batch")
    return A, B


def _candidate_weights(M: ArrayLike, size: int, name: str, n: int | None = None) -> NDArray:
    """Per-candidate weights: (n, size, size) full or (n, size) diagonal -> symmetric 3-D."""
    M = np.asarray(M, dtype=float)
    if M.ndim == 2 and M.shape[1] == size:
        diagonal = M
        M = np.zeros((*diagonal.shape, size))
        M[:, np.arange(size), np.arange(size)] = diagonal
    elif M.ndim != 3 or M.shape[1:] != (size, size):
        raise DipcontrolError(
            f"{name} must have shape (n, {size}, {size}) or (n, {size}) for diagonal weights, got {M.shape}"
        )
    if n is not None and M.shape[0] != n:
        raise DipcontrolError(f"{name} holds {M.shape[0]} candidates but the batch has {n}")
    return _sym(M)


def _input_weights(R: ArrayLike, nu: int, n: int) -> NDArray:
    R = np.asarray(R, dtype=float)
    if R.ndim == 1:
        if nu != 1:
            raise DipcontrolError(f"R of shape (n,) needs one input, B has nu = {nu}")
        R = R[:, None]
    return _candidate_weights(R, nu, "R", n)


def _closed_loop(A: ArrayLike, B: ArrayLike, K: ArrayLike, R: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Checked ``A - B K`` (n, nx, nx), K (n, nu, nx) and R (n, nu, nu)."""
    A, B = _plant(A, B)
    nx, nu = B.shape
    K = np.asarray(K, dtype=float)
    if K.ndim != 3 or K.shape[1:] != (nu, nx):
        raise DipcontrolError(f"K must have shape (n, {nu}, {nx}), got {K.shape}")
    return A - B @ K, K, _input_weights(R, nu, K.shape[0])


def _matrix_batch(M: ArrayLike) -> NDArray:
    M = np.asarray(M, dtype=float)
    if M.ndim != 3 or M.shape[1] != M.shape[2]:
        raise DipcontrolError(
            f"Acl must be a batch of square matrices (n, nx, nx), got {M.shape}; "
            "add a leading axis for one matrix"
        )
    return M


def _shared_or_batch(M: ArrayLike, n: int, size: int, name: str) -> NDArray:
    M = np.asarray(M, dtype=float)
    if M.shape not in ((size, size), (n, size, size)):
        raise DipcontrolError(
            f"{name} must have shape ({size}, {size}) or ({n}, {size}, {size}), got {M.shape}"
        )
    M = np.broadcast_to(M, (n, size, size))
    return _sym(M)


def _given_poles(poles: ArrayLike, n: int, nx: int) -> NDArray:
    poles = np.asarray(poles, dtype=complex)
    if poles.shape != (n, nx):
        raise DipcontrolError(f"poles must have shape ({n}, {nx}), got {poles.shape}")
    return poles


def _states(z0: ArrayLike, n: int, nx: int) -> NDArray:
    z0 = np.asarray(z0, dtype=float)
    if z0.shape not in ((nx,), (n, nx)):
        raise DipcontrolError(f"z0 must have shape ({nx},) or ({n}, {nx}), got {z0.shape}")
    return np.broadcast_to(z0, (n, nx))
