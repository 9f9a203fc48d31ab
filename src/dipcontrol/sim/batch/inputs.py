"""Normalisation of :func:`~dipcontrol.sim.batch.simulate_batch`'s inputs into kernel inputs.

Every input becomes checked per-row arrays (one row is shared by all n rows), the time grid is
checked against the work and memory bounds before anything large is allocated, and the result
is bundled in the named tuples the kernels take: :class:`RowInputs`, :class:`StepRules` and
:class:`RigInputs`. The caller's values are :class:`BatchEffects` (the per-row form of
:class:`~dipcontrol.sim.rig.RigEffects`, checked in :meth:`BatchEffects.rows`),
:class:`BatchLimits` and :class:`BatchCosts`. Bad input raises one line of
:class:`~dipcontrol.errors.ConfigError`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from dipcontrol.control.contract import AffineLaw
from dipcontrol.control.time_varying import TimeVaryingFeedback
from dipcontrol.errors import ConfigError, ParameterError
from dipcontrol.model.params import Params
from dipcontrol.sim.rig import RigEffects, force_noise_draw
from dipcontrol.validation import (
    check_memory,
    check_steps,
    float_rows,
    floats,
    limit,
    nonnegative_vector,
    positive,
    require,
)

N_PARAMS = len(Params().as_tuple())
"""Number of physical parameters in a row of ``params`` for the double (``Params.as_tuple()``;
5 N + 3 for N links)."""
MAX_STEPS = 100_000_000  # bound on the time loop (about 10 s of kernel time per row)
"""Bound on the time loop, steps (about 10 s of kernel time per row)."""
_STEP_SLACK = 1e-9  # fraction of dt below which a remainder of t_final / dt is not a step


class RowInputs(NamedTuple):
    """Per-row inputs of both kernels, n rows (SI units)."""

    P: np.ndarray | tuple  #: (n, 5N+3) rows of ``Params.as_tuple()``, or one shared tuple
    K: np.ndarray  #: (n, 2N+2) gains, N per state unit
    X0: np.ndarray  #: (n, 2N+2) initial states
    XR: np.ndarray  #: (n, 2N+2) set-points
    UEQ: np.ndarray  #: (n,) feed-forward forces, N
    QD: np.ndarray  #: (n, 2N+2) state weights of ``quadratic``
    R: np.ndarray  #: (n,) force weights of ``quadratic``


class StepRules(NamedTuple):
    """The time grid, the integrals' weights and the stop rules, shared by all rows."""

    w: np.ndarray  #: (2N+2,) diagonal of ``W`` in ``itse``
    band: np.ndarray  #: (2N+2,) bands on ``|e_i|``, inf: not tracked
    dt: float  #: RK4 step h, s
    n_steps: int  #: steps to ``t_final`` (the last one shortened to end there)
    t_final: float  #: end time, s
    u_max: float  #: saturation, N (inf: none)
    x_max: float  #: track limit, m (inf: none)
    fall_angle: float  #: rad (inf: never)
    settle_tol: float  #: stop once settled within it (0: never)


class RigInputs(NamedTuple):
    """Inputs of the block kernel only: the tabulated law and the rig effects, n rows."""

    TT: np.ndarray  #: (m,) knot times of a time-varying law, s ((0,): the constant law)
    TK: np.ndarray  #: (m, 2N+2) its gains
    TU: np.ndarray  #: (m,) its feed-forward forces, N
    TX: np.ndarray  #: (m, 2N+2) its planned states
    n_sub: int  #: RK4 steps per controller sample
    Ts: float  #: controller period, s
    DELAY: np.ndarray  #: (n,) int64 delay, steps
    TAU: np.ndarray  #: (n,) actuator time constant, s (0: no lag)
    QUANTUM: np.ndarray  #: (n, 2) cart (m) and angle (rad) quanta (0: exact)
    SENSOR: np.ndarray  #: (n,) bool: the row has sensor effects
    noise: np.ndarray  #: (m, n_samples, N+1) noise on [x, theta1, ..., thetaN], m = 0, 1 or n
    FNOISE: np.ndarray  #: (m, n_samples) force noise added to the command, N, m = 0 or n
    RESPONSE: np.ndarray  #: (n,) factor k of the response law u = u_prev + k (u_des - u_prev) (1: none)
    PUSH: np.ndarray  #: (n, P, 4) pulses [t_on, t_off (s), channel 0 cart / k link k, size N or N m]
    VTAU: np.ndarray  #: (n,) time constant of the velocity estimate's low-pass, s (0: differences)


@dataclass(frozen=True)
class BatchLimits:
    """The limits and stop rules of a batch (SI units).

    Parameters
    ----------
    u_max : float, optional
        Saturation ``|u| <= u_max`` (N); None: none.
    x_max : float, optional
        Track limit ``|x| <= x_max`` (m); None: none.
    fall_angle : float, optional
        A row falls when any ``|theta_i|`` exceeds it (rad); default pi/2, inf: never.
    settle_tol : float, optional
        Stop a row once ``max |e_i|`` and ``max |velocity|`` are below it; None: never.
    """

    u_max: float | None = None
    x_max: float | None = None
    fall_angle: float = np.pi / 2
    settle_tol: float | None = None


@dataclass(frozen=True, eq=False)
class BatchCosts:
    """The integrals a batch measures besides the effort.

    Parameters
    ----------
    error_weight : array_like, shape (2N+2,), optional
        Diagonal of ``W`` >= 0 in ``itse``; default 1 on the positions, 0 on the velocities.
    q_diag : ndarray, shape (2N+2,) or (n, 2N+2), optional
        State weights >= 0 of ``quadratic``.
    r : float or ndarray, shape (n,), optional
        Force weight >= 0 of ``quadratic``. With neither ``q_diag`` nor ``r``, ``quadratic`` is
        NaN.
    band : ndarray, shape (2N+2,), optional
        Bands >= 0 on ``|e_i|`` for ``last_outside`` (inf: component not tracked); without it
        ``last_outside`` is NaN.
    """

    error_weight: Any = None
    q_diag: Any = None
    r: Any = None
    band: Any = None


@dataclass(frozen=True, eq=False)
class BatchEffects:
    """The rig effects of a batch: the fields of :class:`~dipcontrol.sim.rig.RigEffects`, each
    one value shared by every row or one per row (SI units; checked by :meth:`rows`).

    Parameters
    ----------
    sample_time : float, optional
        Controller period ``Ts`` (s), > 0, shared; None: the law's, else ``dt``.
    noise_std : array_like, shape (N+1,) or (n, N+1), optional
        Standard deviations (m, rad) of the noise on ``[x, theta1, ..., thetaN]``; row i's noise
        is ``default_rng(seed_i).normal(0, 1, (n_samples, N+1)) * noise_std_i``, the successive
        draws of :func:`~dipcontrol.sim.rig.sensor_noise`.
    counts_per_rev : int or array_like, shape (n,), optional
        Angle encoder counts per revolution; 0 or None: exact.
    cart_resolution : float or array_like, shape (n,), optional
        Cart encoder resolution (m); 0 or None: exact.
    delay : float or array_like, shape (n,), optional
        Computation delay (s), >= 0 and < ``t_final``; default 0.
    actuator_tau : float or array_like, shape (n,), optional
        Time constant of the actuator lag (s), >= 0; default 0: none.
    seed : int or array_like, shape (n,), optional
        Whole-number seeds of the sensor noise and the force noise; default 0.
    force_noise_std : float or array_like, shape (n,), optional
        Standard deviation (N) of the noise added to the command at each controller sample,
        before the response law and the saturation, drawn by
        :func:`~dipcontrol.sim.rig.force_noise_draw`; default 0.
    response : float or array_like, shape (n,), optional
        Factor ``k > 0`` of the response law ``u = u_prev + k (u_des - u_prev)``; 1: none.
    pushes : array_like, shape (P, 4) or (n, P, 4), optional
        Pulses ``[t_on, t_off, channel, size]`` (:data:`~dipcontrol.sim.rig.Push`).
    velocity_tau : float or array_like, shape (n,), optional
        Low-pass time constant of the differenced velocities (s), >= 0; default 0
        (:func:`~dipcontrol.sim.rig.velocity_estimate`).
    noise : ndarray, shape (n, n_samples, N+1), optional
        Pre-drawn sensor noise (m, rad), one row per controller sample, instead of ``noise_std``.
    force_noise : ndarray, shape (n_samples,) or (n, n_samples), optional
        Pre-drawn force noise (N), instead of ``force_noise_std``.
    """

    sample_time: float | None = None
    noise_std: Any = None
    counts_per_rev: Any = None
    cart_resolution: Any = None
    delay: Any = 0.0
    actuator_tau: Any = 0.0
    seed: Any = 0
    force_noise_std: Any = 0.0
    response: Any = 1.0
    pushes: Any = None
    velocity_tau: Any = 0.0
    noise: Any = None
    force_noise: Any = None

    @classmethod
    def of(cls, effects: RigEffects | Sequence[RigEffects]) -> BatchEffects:
        """One :class:`~dipcontrol.sim.rig.RigEffects` shared by every row, or one per row.

        The rows must share the sample time; rows without noise get zeros, rows with fewer
        pulses are padded with pulses that are never on.
        """
        rows = [effects] if isinstance(effects, RigEffects) else list(effects)
        if not rows or not all(isinstance(e, RigEffects) for e in rows):
            raise ConfigError("BatchEffects.of takes a RigEffects or a non-empty sequence of them")
        periods = {e.sample_time for e in rows}
        if len(periods) > 1:
            raise ConfigError(f"the rows of a batch share one sample_time, got {sorted(map(str, periods))}")
        noisy = [e.noise_std for e in rows if e.noise_std is not None]
        noise_std = None
        if noisy:
            quiet = (0.0,) * len(noisy[0])
            noise_std = [quiet if e.noise_std is None else e.noise_std for e in rows]
        n_pulses = max(len(e.pushes) for e in rows)
        pushes = None
        if n_pulses:
            pushes = np.zeros((len(rows), n_pulses, 4))  # padding [0, 0, 0, 0] is never on
            for i, e in enumerate(rows):
                if e.pushes:
                    pushes[i, : len(e.pushes)] = e.pushes

        def column(name: str, off: Any = None) -> Any:
            values = [getattr(e, name) for e in rows]
            return [off if v is None else v for v in values] if len(rows) > 1 else values[0]

        return cls(
            sample_time=rows[0].sample_time,
            noise_std=noise_std[0] if noise_std and len(rows) == 1 else noise_std,
            counts_per_rev=column("counts_per_rev", 0),
            cart_resolution=column("cart_resolution", 0.0),
            delay=column("delay"),
            actuator_tau=column("actuator_tau"),
            seed=column("seed"),
            force_noise_std=column("force_noise_std"),
            response=column("response"),
            pushes=pushes,
            velocity_tau=column("velocity_tau"),
        )

    def rows(self, n_links: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The checked per-row arrays (m rows each, m = 1 or n), and the noise inputs.

        Returns ``(per_row, drawn)``: ``per_row`` the effects by name, ``drawn`` the pre-drawn
        ``noise``, or ``noise_std`` and ``seeds``, or nothing (see :func:`noise_rows`).
        """
        per_row = {
            "delay": _effect_rows("delay", self.delay, ">= 0 s (0: none)"),
            "actuator_tau": _effect_rows("actuator_tau", self.actuator_tau, ">= 0 s (0: no lag)"),
            "counts_per_rev": _effect_rows(
                "counts_per_rev",
                0 if self.counts_per_rev is None else self.counts_per_rev,
                "a whole number >= 0 (0: exact angles)",
                whole=True,
            ),
            "cart_resolution": _effect_rows(
                "cart_resolution",
                0 if self.cart_resolution is None else self.cart_resolution,
                ">= 0 m (0: exact cart position)",
            ),
            "velocity_tau": _effect_rows("velocity_tau", self.velocity_tau, ">= 0 s (0: plain differences)"),
            "force_noise_std": _effect_rows("force_noise_std", self.force_noise_std, ">= 0 N"),
        }
        per_row.update(disturbance_rows(self.force_noise, self.response, self.pushes, n_links))
        if self.force_noise is not None and np.any(per_row["force_noise_std"] > 0):
            raise ConfigError("give either force_noise (pre-drawn) or force_noise_std, not both")
        if np.any(per_row["force_noise_std"] > 0):
            per_row["seeds"] = _seed_rows(self.seed)
        return per_row, noise_rows(self.noise, self.noise_std, self.seed, n_links)


class Law(NamedTuple):
    """The checked control law of a batch: a constant law per row, or one tabulated law for all."""

    K: np.ndarray | None
    x_ref: np.ndarray | None
    u_eq: np.ndarray | float | None
    table: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  #: TT, TK, TU, TX
    sample_time: float | None


class StepGrid(NamedTuple):
    """The time grid of a batch: RK4 step h (s), ``n_sub`` steps per period Ts (s)."""

    t_final: float
    h: float
    n_sub: int
    Ts: float
    n_steps: int
    n_samples: int  #: controller samples, ceil(n_steps / n_sub)


def _no_table(n_states: int) -> tuple[np.ndarray, ...]:
    return (np.zeros(0), np.zeros((0, n_states)), np.zeros(0), np.zeros((0, n_states)))


def law_inputs(law: AffineLaw, sample_time: float | None, n_states: int = 6) -> Law:
    """The constant law ``K, x_ref, u_eq``, or ``feedback`` as a table (one knot: constant)."""
    if not isinstance(law, AffineLaw):
        raise ConfigError(
            f"law must be an AffineLaw (K, x_ref, u_eq, or feedback), got {type(law).__name__}; "
            "a controller gives it with linear_law()"
        )
    K, x_ref, u_eq, feedback = law.K, law.x_ref, law.u_eq, law.feedback
    if feedback is None:
        if K is None:
            raise ConfigError("give K (a gain per row or one shared) or feedback")
        return Law(K, x_ref, u_eq, _no_table(n_states), sample_time)
    if not isinstance(feedback, TimeVaryingFeedback):
        raise ConfigError(f"feedback must be a TimeVaryingFeedback, got {type(feedback).__name__}")
    if K is not None or x_ref is not None or u_eq is not None:
        raise ConfigError("give either feedback or K (with x_ref, u_eq), not both")
    table = _table(feedback)
    if table[1].shape[1] != n_states:
        raise ConfigError(
            f"the feedback has {table[1].shape[1]} states, the plant {n_states}; "
            "make the law on the same params"
        )
    K, x_ref, u_eq = np.zeros(n_states), feedback.x_ref, 0.0
    if len(table[0]) == 1 and np.array_equal(table[3][0], x_ref):  # the constant law
        K, u_eq = table[1][0], table[2][0]
        table = _no_table(n_states)
    if feedback.sample_time is not None:
        if sample_time is not None and abs(sample_time - feedback.sample_time) > 1e-12 * feedback.sample_time:
            raise ConfigError(
                f"the feedback was made for a {feedback.sample_time} s period; "
                f"sample_time {sample_time} s differs"
            )
        sample_time = feedback.sample_time
    return Law(K, x_ref, u_eq, table, sample_time)


def row_inputs(
    params: np.ndarray,
    x0: ArrayLike,
    law: Law,
    q_diag: ArrayLike | None,
    r: ArrayLike | None,
) -> dict[str, np.ndarray]:
    """Checked per-row arrays (m rows each, m = 1 or n) of the law, the start and the weights.

    ``params`` (already checked by :func:`param_rows`) sets the state size 2N+2 of the others.
    """
    ns = 2 * links_of(params) + 2
    rows, cube = f"({ns},) or (n, {ns})", f"({ns},), (n, {ns}) or (n, 1, {ns})"
    return {
        "params": params,
        "K": float_rows("K", law.K, ns, cube, allow_3d=True),
        "x0": float_rows("x0", x0, ns, rows),
        "x_ref": float_rows("x_ref", np.zeros(ns) if law.x_ref is None else law.x_ref, ns, rows),
        "u_eq": float_rows("u_eq", 0.0 if law.u_eq is None else law.u_eq, None, "scalar or (n,) (N)"),
        "q_diag": _weight_rows("q_diag", np.zeros(ns) if q_diag is None else q_diag, ns, rows),
        "r": _weight_rows("r", 0.0 if r is None else r, None, "scalar or (n,)"),
    }


def disturbance_rows(
    force_noise: ArrayLike | None, response: ArrayLike, pushes: ArrayLike | None, n_links: int = 2
) -> dict[str, np.ndarray]:
    """Checked per-row force noise (m, n_samples), response factors (m,) and pulses (m, P, 4).

    A pulse's channel is 0 (the cart) or a link 1..``n_links``.
    """
    out = {"response": _effect_rows("response", response, "> 0 (1: no response law)")}
    if np.any(out["response"] == 0):
        raise ConfigError("response must be > 0 (1: no response law; k = 0 would never move)")
    if force_noise is not None:
        arr = floats("force_noise", force_noise)
        arr = arr[None, :] if arr.ndim == 1 else arr
        if arr.ndim != 2 or not np.all(np.isfinite(arr)):
            raise ConfigError(
                f"force_noise must be a finite array (n_samples,) or (n, n_samples) (N), got {arr.shape}"
            )
        out["force_noise"] = arr
    if pushes is not None:
        arr = floats("pushes", pushes)
        arr = arr[None] if arr.ndim == 2 else arr
        if arr.ndim != 3 or arr.shape[2] != 4 or not np.all(np.isfinite(arr)):
            raise ConfigError(f"pushes must be a finite array (P, 4) or (n, P, 4), got shape {arr.shape}")
        if not np.all(np.isin(arr[..., 2], np.arange(n_links + 1.0))) or np.any(arr[..., 1] < arr[..., 0]):
            raise ConfigError(
                f"pushes rows are [t_on, t_off >= t_on (s), channel 0 (cart) or 1..{n_links} (link), "
                "size (N or N m)]"
            )
        out["pushes"] = arr
    return out


def noise_rows(
    noise: ArrayLike | None, noise_std: ArrayLike | None, seeds: ArrayLike | None, n_links: int = 2
) -> dict[str, np.ndarray]:
    """The noise inputs that take part in the row count: the array, or its std and seeds
    (whole numbers >= 0, one shared or one per row)."""
    if noise is not None and noise_std is not None:
        raise ConfigError("give either noise (pre-drawn) or noise_std, not both")
    ny = n_links + 1
    outputs = ", ".join(["x", *(f"theta{i}" for i in range(1, ny))])
    if noise is not None:
        arr = floats("noise", noise)
        if arr.ndim != 3 or arr.shape[2] != ny or not np.all(np.isfinite(arr)):
            raise ConfigError(
                f"noise must be a finite array (n, n_samples, {ny}) of noise on "
                f"[{outputs}], got shape {arr.shape}"
            )
        return {"noise": arr}
    if noise_std is None:
        return {}
    units = ", ".join(["m", *["rad"] * n_links])
    std = float_rows("noise_std", noise_std, ny, f"({ny},) or (n, {ny}) ({units})")
    return {
        "noise_std": require("noise_std", std, std >= 0, f">= 0 ({units})"),
        "seeds": _seed_rows(seeds),
    }


def row_count(per_row: dict[str, np.ndarray], drawn: dict[str, np.ndarray]) -> int:
    """The batch size n: the common row count of the inputs with more than one row (else 1)."""
    counts = {name: len(a) for name, a in {**per_row, **drawn}.items() if len(a) != 1}
    if len(set(counts.values())) > 1:
        given = ", ".join(f"{name} has {m}" for name, m in counts.items())
        raise ConfigError(f"row counts differ ({given}); give each either one row or n rows")
    return next(iter(counts.values()), 1)


def step_grid(
    n: int, t_final: float, dt: float, sample_time: float | None, drawn: dict[str, np.ndarray]
) -> StepGrid:
    """The time grid of n rows, refused beyond the step, work and memory bounds."""
    t_final = positive("t_final", t_final, unit="s")
    dt = positive("dt", dt, unit="s")
    Ts = dt if sample_time is None else positive("sample_time", sample_time, unit="s")
    n_sub = max(1, math.ceil(Ts / dt - _STEP_SLACK))
    h = Ts / n_sub
    n_steps = max(1, math.ceil(t_final / h - _STEP_SLACK))
    if n_steps > MAX_STEPS:
        raise ConfigError(
            f"t_final / dt = {t_final / h:.3g} steps per row is more than "
            f"{MAX_STEPS:.0e}; increase dt or shorten t_final"
        )
    check_steps(
        float(n) * n_steps,
        f"simulate_batch of {n} rows x {n_steps} steps",
        "simulate fewer rows per call (chunks), a larger dt or a shorter t_final",
    )
    n_samples = (n_steps + n_sub - 1) // n_sub
    noise_rows = n if drawn and ("noise" not in drawn or len(drawn["noise"]) > 1) else 1
    # noise (and its draw) 2 x 8 bytes per output, row and sample; inputs, lanes and outputs per row
    ny = drawn["noise" if "noise" in drawn else "noise_std"].shape[-1] if drawn else 0  # outputs N+1
    planned = (16.0 * ny * noise_rows * n_samples if drawn else 0.0) + 8.0 * n * (N_PARAMS + 64)
    check_memory(
        planned,
        f"simulate_batch of {n} rows x {n_samples} controller samples",
        "simulate fewer rows per call (chunks), or a longer sample_time",
    )
    return StepGrid(t_final, h, n_sub, Ts, n_steps, n_samples)


def kernel_inputs(
    n: int, per_row: dict[str, np.ndarray], drawn: dict[str, np.ndarray], law: Law, grid: StepGrid
) -> tuple[RowInputs, RigInputs]:
    """The per-row inputs broadcast to n rows, and the rig inputs (noise drawn here)."""
    # Fresh C-ordered writable copies: one Numba signature whatever the caller passed.
    rows = {name: np.array(np.broadcast_to(a, (n, *a.shape[1:])), order="C") for name, a in per_row.items()}
    late = rows["delay"][rows["delay"] >= grid.t_final]
    if late.size:
        raise ConfigError(
            f"delay {late[0]:g} s is not shorter than t_final {grid.t_final:g} s; "
            "shorten the delay or simulate longer"
        )
    noise_arr = _noise(drawn, grid.n_samples, links_of(rows["params"]) + 1)
    force_noise = rows.get("force_noise", np.zeros((0, grid.n_samples)))
    if "seeds" in rows:  # drawn from force_noise_std, one stream per row
        force_noise = np.array(
            [
                force_noise_draw(int(seed), std, grid.n_samples)
                for seed, std in zip(rows["seeds"], rows["force_noise_std"], strict=True)
            ]
        )
    if force_noise.shape[1] != grid.n_samples:
        raise ConfigError(
            f"force_noise must have {grid.n_samples} columns (one per controller sample), "
            f"got {force_noise.shape[1]}"
        )
    response = rows["response"] if "response" in rows else np.ones(n)
    quantum = np.zeros((n, 2))  # cart (m) and angle (rad) quanta, 0: exact
    quantum[:, 0] = rows["cart_resolution"]
    np.divide(2 * np.pi, rows["counts_per_rev"], out=quantum[:, 1], where=rows["counts_per_rev"] > 0)
    noisy = (
        np.broadcast_to(np.any(noise_arr != 0, axis=(1, 2)), (n,))
        if len(noise_arr)
        else np.zeros(n, dtype=bool)
    )
    # without sensor effects or a velocity filter: the true state
    sensor = noisy | np.any(quantum > 0, axis=1) | (rows["velocity_tau"] > 0)
    loop = RowInputs(
        rows["params"], rows["K"], rows["x0"], rows["x_ref"], rows["u_eq"], rows["q_diag"], rows["r"]
    )
    rig = RigInputs(
        *law.table,
        n_sub=grid.n_sub,
        Ts=grid.Ts,
        DELAY=np.rint(rows["delay"] / grid.h).astype(np.int64),
        TAU=rows["actuator_tau"],
        QUANTUM=quantum,
        SENSOR=sensor,
        noise=noise_arr,
        FNOISE=force_noise,
        RESPONSE=response,
        PUSH=rows.get("pushes", np.zeros((n, 0, 4))),
        VTAU=rows["velocity_tau"],
    )
    return loop, rig


def step_rules(
    grid: StepGrid,
    u_max: float | None,
    x_max: float | None,
    fall_angle: float,
    settle_tol: float | None,
    error_weight: ArrayLike | None,
    band: ArrayLike | None,
    n_links: int = 2,
) -> StepRules:
    """The checked weights, bands and stop rules on the grid."""
    scalars = (
        limit("u_max", u_max, "N"),
        limit("x_max", x_max, "m"),
        positive("fall_angle", fall_angle, allow_inf=True, unit="rad"),
        0.0 if settle_tol is None else positive("settle_tol", settle_tol),
    )
    ns = 2 * n_links + 2
    if error_weight is None:  # the positions, as the paper's ITSE
        error_weight = np.tile([1.0, 0.0], n_links + 1)
    w = nonnegative_vector("error_weight", error_weight, "the diagonal of W", size=ns)
    bands = (
        np.full(ns, np.inf)
        if band is None
        else nonnegative_vector("band", band, "inf: not tracked", True, ns)
    )
    return StepRules(w, bands, grid.h, grid.n_steps, grid.t_final, *scalars)


def ideal_rows(rig: RigInputs) -> np.ndarray:
    """(n,) bool: rows without rig effects under a constant law, which the ideal loop can take."""
    if rig.n_sub != 1 or len(rig.TT):
        return np.zeros(len(rig.SENSOR), dtype=bool)
    plain = ~rig.SENSOR & (rig.DELAY == 0) & (rig.TAU == 0.0) & (rig.RESPONSE == 1.0)
    if len(rig.FNOISE) or rig.PUSH.shape[1]:
        plain[:] = False
    return plain


def select(rows: RowInputs, rig: RigInputs, index: np.ndarray) -> tuple[RowInputs, RigInputs]:
    """The inputs of rows ``index`` only (C-ordered copies; shared noise stays shared)."""
    taken = RowInputs(*(np.ascontiguousarray(a[index]) for a in rows))
    per_row = {
        name: np.ascontiguousarray(getattr(rig, name)[index])
        for name in ("DELAY", "TAU", "QUANTUM", "SENSOR", "RESPONSE", "PUSH", "VTAU")
    }
    noise = rig.noise if len(rig.noise) <= 1 else np.ascontiguousarray(rig.noise[index])
    force_noise = rig.FNOISE if len(rig.FNOISE) == 0 else np.ascontiguousarray(rig.FNOISE[index])
    return taken, rig._replace(**per_row, noise=noise, FNOISE=force_noise)


def _noise(drawn: dict[str, np.ndarray], n_samples: int, ny: int) -> np.ndarray:
    """(m, n_samples, ny) noise on the ny = N+1 outputs, m = 1 (shared) or n; (0, 1, ny) without.

    Row i of drawn noise is ``default_rng(seed_i).normal(0, 1, (n_samples, ny)) * noise_std_i``,
    the values of :meth:`dipcontrol.sim.rig.RigEffects.measure`'s successive draws.
    """
    if "noise" in drawn:
        arr = drawn["noise"]
        if arr.shape[1] != n_samples:
            raise ConfigError(
                f"noise must have shape (n, {n_samples}, {ny}): one row per controller sample, "
                f"got {arr.shape}"
            )
        return np.ascontiguousarray(arr)
    if not drawn:
        return np.zeros((0, 1, ny))
    normal = np.stack(
        [np.random.default_rng(int(seed)).normal(0.0, 1.0, (n_samples, ny)) for seed in drawn["seeds"]]
    )  # one generator per row: setup, not the loop
    return np.ascontiguousarray(normal * drawn["noise_std"][:, None, :])


def links_of(params: np.ndarray) -> int:
    """Number of links N of parameter rows (m, 5 N + 3)."""
    return (params.shape[-1] - 3) // 5


def param_rows(params: Params | np.ndarray) -> np.ndarray:
    """(m, 5N+3) parameter rows; every distinct row must be a valid :class:`Params`.

    Without a :class:`Params`, the row width gives N; 13 (the double) for a malformed array.
    """
    if isinstance(params, Params):
        return np.array([params.as_tuple()])
    width = np.shape(params)[-1] if np.ndim(params) in (1, 2) else N_PARAMS
    width = width if width >= 8 and (width - 3) % 5 == 0 else N_PARAMS
    arr = float_rows(
        "params", params, width, f"({width},) or (n, {width}) (rows of Params.as_tuple(), 5 N + 3 values)"
    )
    unique, first = np.unique(arr, axis=0, return_index=True)
    for row, index in zip(unique, first, strict=True):
        try:
            Params.from_tuple([float(v) for v in row])
        except ParameterError as exc:
            raise ParameterError(f"params row {index}: {exc}") from None
    return arr


def _table(feedback: TimeVaryingFeedback) -> tuple[np.ndarray, ...]:
    """The knot tables (t, K (m, 2N+2), u_ff, x_plan) of a time-varying law, C-ordered copies."""
    return (
        np.array(feedback.t, dtype=float),
        np.array(feedback.K[:, 0, :], dtype=float),
        np.array(feedback.u_ff, dtype=float),
        np.array(feedback.x_plan, dtype=float),
    )


def _weight_rows(name: str, value: ArrayLike, width: int | None, form: str) -> np.ndarray:
    arr = float_rows(name, value, width, form)
    return require(name, arr, arr >= 0, ">= 0 (weights of squares)")


def _effect_rows(name: str, value: ArrayLike, rule: str, whole: bool = False) -> np.ndarray:
    """(m,) per-row values >= 0 of a rig effect (whole numbers if ``whole``)."""
    arr = float_rows(name, value, None, "scalar or (n,)")
    ok = arr >= 0
    if whole:
        ok &= arr == np.floor(arr)
    return require(name, arr, ok, rule)


def _seed_rows(seeds: ArrayLike) -> np.ndarray:
    arr = np.asarray(seeds)
    rule = "whole numbers >= 0, one shared or one per row"
    if arr.ndim > 1 or arr.dtype.kind not in "iu":
        raise ConfigError(f"seeds must be {rule}, got {arr.dtype} values of shape {arr.shape}")
    return require("seeds", arr.reshape(-1), arr.reshape(-1) >= 0, rule)
