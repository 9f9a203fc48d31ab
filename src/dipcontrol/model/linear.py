"""Linear state-space model ``dx/dt = A (x - x_eq) + B (u - u_eq)``, ``y = C x + D u``, its
zero-order-hold discretisation (:meth:`LinearModel.discretize`) and the linear-algebra helpers of
the designs: the PBH test (:func:`unreached_unstable_modes`), :func:`psd_sqrt`,
:func:`format_modes`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

from dipcontrol.errors import DipcontrolError

if TYPE_CHECKING:
    import control

    from dipcontrol.model.params import Params


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A linearisation of the plant (NumPy arrays, SI units, state order of the package).

    Attributes
    ----------
    A : (n, n), B : (n, m), C : (p, n), D : (p, m)
    x_eq : (n,) state (zeros when not given) and u_eq : input (N) it was linearised at
    params : the physical parameters (None for a user-built model)
    equilibrium : name of the equilibrium, or "custom"
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x_eq: np.ndarray | None = None
    u_eq: float = 0.0
    params: Params | None = None
    equilibrium: str = "custom"

    def __post_init__(self) -> None:
        if self.x_eq is None:
            object.__setattr__(self, "x_eq", np.zeros(np.shape(self.A)[0]))
        for name in ("A", "B", "C", "D", "x_eq"):
            arr = np.array(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(arr)):
                raise DipcontrolError(f"LinearModel.{name} contains NaN or inf")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        n = self.A.shape[0]
        if self.A.shape != (n, n) or self.B.ndim != 2 or self.B.shape[0] != n:
            raise DipcontrolError(f"A must be (n, n) and B (n, m); got {self.A.shape}, {self.B.shape}")
        if self.C.shape[1:] != (n,) or self.D.shape != (self.C.shape[0], self.B.shape[1]):
            raise DipcontrolError(f"C must be (p, n) and D (p, m); got {self.C.shape}, {self.D.shape}")
        if self.x_eq.shape != (n,):
            raise DipcontrolError(f"x_eq must have shape ({n},), got {self.x_eq.shape}")

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The zero-order-hold discretisation at period ``dt`` (s): ``Ad = e^(A dt)`` (n, n) and
        ``Bd = integral_0^dt e^(A s) ds B`` (n, m), from the exponential of ``[[A, B], [0, 0]] dt``."""
        n, m = self.B.shape
        block = np.zeros((n + m, n + m))
        block[:n, :n], block[:n, n:] = self.A * dt, self.B * dt
        e = scipy.linalg.expm(block)
        return e[:n, :n], e[:n, n:]

    def dynamics(self, x: np.ndarray, u: np.ndarray | float = 0.0) -> np.ndarray:
        """dx/dt for states (n,) or (N, n) and scalar inputs (scalar or (N,))."""
        x = np.asarray(x, dtype=float)
        du = np.asarray(u, dtype=float) - self.u_eq
        return (x - self.x_eq) @ self.A.T + du[..., None] * self.B[:, 0]

    def poles(self) -> np.ndarray:
        """Open-loop poles (eigenvalues of A), sorted by real part."""
        return sorted_eigenvalues(self.A)

    def controllability_matrix(self) -> np.ndarray:
        """[B, AB, ..., A^(n-1) B], shape (n, n m)."""
        blocks = [self.B]
        for _ in range(self.n_states - 1):
            blocks.append(self.A @ blocks[-1])
        return np.hstack(blocks)

    def observability_matrix(self) -> np.ndarray:
        """[C; CA; ...; CA^(n-1)], shape (n p, n)."""
        blocks = [self.C]
        for _ in range(self.n_states - 1):
            blocks.append(blocks[-1] @ self.A)
        return np.vstack(blocks)

    def controllability_rank(self) -> int:
        return int(np.linalg.matrix_rank(self.controllability_matrix()))

    def controllability_condition(self) -> float:
        """2-norm condition number of the controllability matrix (large = nearly uncontrollable)."""
        return float(np.linalg.cond(self.controllability_matrix()))

    def is_controllable(self) -> bool:
        return self.controllability_rank() == self.n_states

    def observability_rank(self) -> int:
        return int(np.linalg.matrix_rank(self.observability_matrix()))

    def is_observable(self) -> bool:
        return self.observability_rank() == self.n_states

    def to_statespace(self) -> control.StateSpace:
        """The model as a python-control ``StateSpace`` (inputs u, outputs y = C x + D u)."""
        import control  # deferred: python-control is slow to import

        return control.ss(self.A, self.B, self.C, self.D)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: matrices as nested lists, poles as [re, im] pairs."""
        return {
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "x_eq": self.x_eq.tolist(),
            "u_eq": self.u_eq,
            "equilibrium": self.equilibrium,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles()],
            "controllable": self.is_controllable(),
            "controllability_rank": self.controllability_rank(),
            "controllability_condition": self.controllability_condition(),
            "observable": self.is_observable(),
        }


def sorted_eigenvalues(matrix: np.ndarray) -> np.ndarray:
    """Eigenvalues of a square matrix, sorted by real part, then by imaginary part."""
    eig = np.linalg.eigvals(matrix)
    return eig[np.lexsort((eig.imag, eig.real))]


def unreached_unstable_modes(
    A: np.ndarray, other: np.ndarray, stacked_rows: bool, continuous: bool
) -> list[complex]:
    """PBH test: eigenvalues of A (n, n) in the closed unstable region that ``other`` does not
    reach (``[A - lam I; other]`` stacked by rows, else ``[A - lam I, other]``, of rank < n)."""
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    unstable = eig[eig.real >= -1e-9] if continuous else eig[np.abs(eig) >= 1 - 1e-9]
    bad = []
    for lam in unstable:
        pencil = A - lam * np.eye(n)
        test = np.vstack([pencil, other]) if stacked_rows else np.hstack([pencil, other])
        if np.linalg.matrix_rank(test, tol=1e-9 * max(1.0, np.abs(test).max())) < n:
            bad.append(complex(lam))
    return bad


def psd_sqrt(M: np.ndarray) -> np.ndarray:
    """Symmetric square root of a symmetric positive semidefinite matrix (negative noise clipped)."""
    w, v = np.linalg.eigh(M)
    return (v * np.sqrt(np.clip(w, 0, None))) @ v.T


def format_modes(values: list[complex]) -> str:
    """Complex values as text, ``"re+imj"`` (4 significant digits), comma-separated."""
    return ", ".join(f"{v.real:.4g}{v.imag:+.4g}j" if abs(v.imag) > 0 else f"{v.real:.4g}" for v in values)
