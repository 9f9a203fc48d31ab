"""Batched fixed-step simulation of the nonlinear closed loop (Numba), for tuning and ROA grids.

GA/PSO tuning simulates a whole population per generation and a region-of-attraction (ROA)
grid simulates thousands of initial states; every row is the nonlinear plant of
:mod:`dipcontrol._generated` under the saturated state feedback ``u = -K (x - x_ref)``.
A NumPy time loop over the batch pays interpreter overhead on every step and SciPy's
integrators take one system at a time, so the time loop is a Numba kernel (``cache=True``,
``fastmath=False``, ``parallel=True``: rows are dealt round-robin to the threads, which
balances rows that stop early).

Hand-written here, and why
--------------------------
- Not the physics: the kernel calls the generated ``mass_matrix`` and ``forcing`` and
  :func:`dipcontrol.model.solve_symmetric3`, compiled unchanged by Numba, but with their
  ``sin``/``cos`` bound to readers of an ``_Angle(sin, cos)`` pair, and ``theta1 - theta2`` of
  two pairs given by ``sin(a - b) = sa cb - ca sb``, ``cos(a - b) = ca cb + sa sb``. That is one
  ``sincos`` per angle per evaluation instead of six trig calls (25 % off the step time).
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
closed, as in :mod:`dipcontrol.metrics`); 0 if never outside.

Speed
-----
Measured on this 2-core KVM Xeon (Numba 0.68, NumPy 2.4, Python 3.11), best of 5 wall
times, rows near upright under the LQR gain of Q = I, R = 1, ``u_max = 50``:

===================================================  ==========  ==========
work                                                 2 threads   1 thread
===================================================  ==========  ==========
100 rows x 10 s at 1 ms (a PSO generation)           0.063 s     0.122 s
10,000 rows x 5 s at 1 ms, none stopping early       3.1 s       6.1 s
10,000 rows x 5 s at 1 ms, +-0.6 rad angle grid      1.6 s       3.1 s
1000 rows x 5 s at 1 ms, Ts 5 ms, noise, 2 ms delay  0.37 s      0.65 s
===================================================  ==========  ==========

That is about 120 ns per row and RK4 step on one core, and the two threads scale by 1.95;
the +-0.6 rad grid has 58 % of its rows fall or leave the 2 m track early. The last row is the
Monte Carlo case (``noise_std = (1e-4, 1e-3, 1e-3)``, one seed per row): 0.05 s of it draws
the noise, and a step costs about 4 % more than without effects. With the effects off the
kernel runs as fast as before they existed (within 1 %, interleaved single-thread runs).
Other jobs on the machine slow the parallel case first (the median is up to 2x the best).
The first call compiles the kernel in about 5 s; later processes load it from the cache in
about 0.3 s (plus 0.5 s to import Numba and the package). Validating an ``(n, 13)`` parameter array
builds one :class:`Params` per distinct row: 0.2 s for 10,000 distinct rows.
"""

from __future__ import annotations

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

from dipcontrol import _generated as gen
from dipcontrol.errors import DipcontrolError, ParameterError
from dipcontrol.model import solve_symmetric3
from dipcontrol.params import Params

__all__ = ["COMPLETED", "DIVERGED", "FELL", "LEFT_TRACK", "STATUS_NAMES", "BatchResult",
           "simulate_batch"]

#: Row status names, indexed by the codes in :attr:`BatchResult.status`.
STATUS_NAMES = ("completed", "fell", "left_track", "diverged")
COMPLETED, FELL, LEFT_TRACK, DIVERGED = range(4)

_N_PARAMS = len(Params().as_tuple())
_MAX_STEPS = 100_000_000  # bound on the time loop (about 10 s of kernel time per row)
_STEP_SLACK = 1e-9  # fraction of dt below which a remainder of t_final / dt is not a step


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


@numba.njit(inline="always")
def _derivative(p, z, u):
    """dz/dt (6-tuple) of state z (6-tuple) under force u."""
    th1 = _Angle(np.sin(z[2]), np.cos(z[2]))
    th2 = _Angle(np.sin(z[4]), np.cos(z[4]))
    m = _mass_matrix(p, th1, th2)
    f = _forcing(p, z[0], z[1], th1, z[3], th2, z[5], u)
    a = _solve3(m[0], m[1], m[2], m[3], m[4], m[5], f[0], f[1], f[2])
    return (z[1], a[0], z[3], a[1], z[5], a[2])


@numba.njit(inline="always")
def _axpy(z, a, k):
    """z + a k for 6-tuples."""
    return (z[0] + a * k[0], z[1] + a * k[1], z[2] + a * k[2],
            z[3] + a * k[3], z[4] + a * k[4], z[5] + a * k[5])


@numba.njit(inline="always")
def _rk4_sum(k1, k2, k3, k4):
    """k1 + 2 k2 + 2 k3 + k4 for 6-tuples."""
    return (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0], k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1],
            k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2], k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3],
            k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4], k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])


@numba.njit(inline="always")
def _weighted_square(z, ref, w):
    """sum_i w_i (z_i - ref_i)^2 for 6-tuples."""
    total = 0.0
    for i in range(6):
        total += w[i] * (z[i] - ref[i]) ** 2
    return total


@numba.njit(inline="always")
def _row6(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5])


@numba.njit(inline="always")
def _vec6(a):
    return (a[0], a[1], a[2], a[3], a[4], a[5])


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
def _stop_code(z, fall_angle, x_max):
    if abs(z[2]) > fall_angle or abs(z[4]) > fall_angle:
        return FELL
    if abs(z[0]) > x_max:
        return LEFT_TRACK
    return COMPLETED


@numba.njit(inline="always")
def _settled(z, ref, tol):
    for i in range(6):
        if abs(z[i] - ref[i]) >= tol:
            return False
    return abs(z[1]) < tol and abs(z[3]) < tol and abs(z[5]) < tol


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


@numba.njit(error_model="numpy")
def _simulate_row(i, P, K, X0, XR, QD, R, w, band, dt, n_steps, t_final, u_max, x_max,
                  fall_angle, settle_tol, n_sub, Ts, DELAY, TAU, QUANTUM, SENSOR, noise,
                  status, t_end, x_final, max_abs_u, effort, itse, quadratic, last_outside):
    """Run row i and write its outputs (see the module docstring for the conventions)."""
    p = (P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5], P[i, 6], P[i, 7], P[i, 8],
         P[i, 9], P[i, 10], P[i, 11], P[i, 12])
    k, ref, q, r = _row6(K, i), _row6(XR, i), _row6(QD, i), R[i]
    wt, bd = _vec6(w), _vec6(band)
    with_q = q[0] + q[1] + q[2] + q[3] + q[4] + q[5] > 0.0
    tau, sensor, cart_q, angle_q = TAU[i], SENSOR[i], QUANTUM[i, 0], QUANTUM[i, 1]
    noisy, i_noise = noise.shape[0] > 0, i if noise.shape[0] > 1 else 0
    fifo = np.zeros(DELAY[i])  # commands in flight, one per step (a ring buffer)
    head = 0
    z = _row6(X0, i)
    t, u_peak, eff, ise, quad = 0.0, 0.0, 0.0, 0.0, 0.0
    lo = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # last_outside, kept in registers until the end
    f, u_cmd, y_old = 0.0, 0.0, (0.0, 0.0, 0.0)  # lagged force, held command, last y
    sample, sub = 0, 0  # controller samples taken, steps since the last one
    code = _stop_code(z, fall_angle, x_max)
    step = 0
    while code == COMPLETED and step < n_steps:
        t0 = step * dt
        h = dt if step < n_steps - 1 else t_final - t0
        if sub == 0:  # a controller sample
            x_seen = z
            if sensor:
                y = (z[0], z[2], z[4])
                if noisy:
                    y = (y[0] + noise[i_noise, sample, 0], y[1] + noise[i_noise, sample, 1],
                         y[2] + noise[i_noise, sample, 2])
                y = (_quantised(y[0], cart_q), _quantised(y[1], angle_q),
                     _quantised(y[2], angle_q))
                v = (0.0, 0.0, 0.0) if sample == 0 else (
                    (y[0] - y_old[0]) / Ts, (y[1] - y_old[1]) / Ts, (y[2] - y_old[2]) / Ts)
                x_seen, y_old = (y[0], v[0], y[1], v[1], y[2], v[2]), y
            u_cmd = -(k[0] * (x_seen[0] - ref[0]) + k[1] * (x_seen[1] - ref[1])
                      + k[2] * (x_seen[2] - ref[2]) + k[3] * (x_seen[3] - ref[3])
                      + k[4] * (x_seen[4] - ref[4]) + k[5] * (x_seen[5] - ref[5]))
            if not np.isfinite(u_cmd):
                code = DIVERGED
                break
            u_cmd = min(max(u_cmd, -u_max), u_max)
            sample += 1
        sub = sub + 1 if sub < n_sub - 1 else 0
        u = u_cmd
        if fifo.size > 0:  # the command computed DELAY steps ago arrives now
            u, fifo[head] = fifo[head], u_cmd
            head = head + 1 if head < fifo.size - 1 else 0
        if tau > 0.0:
            f1, f2, f3, f4, f_new = _lag_stages(f, u, tau, h)
            u2 = (f1 * f1 + 2.0 * (f2 * f2 + f3 * f3) + f4 * f4) / 6.0  # mean of f^2 (RK4)
        else:
            f1, f2, f3, f4, f_new = u, u, u, u, u
            u2 = u * u
        k1 = _derivative(p, z, f1)
        z2 = _axpy(z, 0.5 * h, k1)
        k2 = _derivative(p, z2, f2)
        z3 = _axpy(z, 0.5 * h, k2)
        k3 = _derivative(p, z3, f3)
        z4 = _axpy(z, h, k3)
        k4 = _derivative(p, z4, f4)
        z_new = _axpy(z, h / 6.0, _rk4_sum(k1, k2, k3, k4))
        t_mid = t0 + 0.5 * h
        d_ise = h / 6.0 * (t0 * _weighted_square(z, ref, wt)
                           + 2.0 * t_mid * (_weighted_square(z2, ref, wt)
                                            + _weighted_square(z3, ref, wt))
                           + (t0 + h) * _weighted_square(z4, ref, wt))
        d_eff = h * u2
        d_quad = r * d_eff
        if with_q:  # skipped for zero state weights (5 % of the step time)
            d_quad += h / 6.0 * (_weighted_square(z, ref, q) + 2.0 * (
                _weighted_square(z2, ref, q) + _weighted_square(z3, ref, q))
                + _weighted_square(z4, ref, q))
        if not np.isfinite(z_new[0] + z_new[1] + z_new[2] + z_new[3] + z_new[4] + z_new[5]
                           + d_ise + d_quad + d_eff + f_new):
            code = DIVERGED
            break
        t_new = t_final if step == n_steps - 1 else t0 + h
        lo = (_last_outside(lo[0], z[0] - ref[0], z_new[0] - ref[0], bd[0], t0, h, t_new),
              _last_outside(lo[1], z[1] - ref[1], z_new[1] - ref[1], bd[1], t0, h, t_new),
              _last_outside(lo[2], z[2] - ref[2], z_new[2] - ref[2], bd[2], t0, h, t_new),
              _last_outside(lo[3], z[3] - ref[3], z_new[3] - ref[3], bd[3], t0, h, t_new),
              _last_outside(lo[4], z[4] - ref[4], z_new[4] - ref[4], bd[4], t0, h, t_new),
              _last_outside(lo[5], z[5] - ref[5], z_new[5] - ref[5], bd[5], t0, h, t_new))
        z, t, f = z_new, t_new, f_new
        u_peak = max(u_peak, abs(f_new if tau > 0.0 else u))
        eff += d_eff
        ise += d_ise
        quad += d_quad
        step += 1
        code = _stop_code(z, fall_angle, x_max)
        if code == COMPLETED and settle_tol > 0.0 and _settled(z, ref, settle_tol):
            break
    status[i] = code
    t_end[i] = t
    for j in range(6):
        x_final[i, j] = z[j]
        last_outside[i, j] = lo[j]
    max_abs_u[i] = u_peak
    effort[i] = eff
    itse[i] = ise
    quadratic[i] = quad


def _make_kernel(physics_key: str) -> numba.core.registry.CPUDispatcher:
    """The parallel kernel; ``physics_key`` enters Numba's cache key (see module docstring)."""

    def kernel(P, K, X0, XR, QD, R, w, band, dt, n_steps, t_final, u_max, x_max, fall_angle,
               settle_tol, n_sub, Ts, DELAY, TAU, QUANTUM, SENSOR, noise, n_chunks, status,
               t_end, x_final, max_abs_u, effort, itse, quadratic, last_outside):
        physics_key  # noqa: B018 - referenced so that it is a closure cell (the cache key)
        n = P.shape[0]
        for chunk in numba.prange(n_chunks):
            for i in range(chunk, n, n_chunks):
                _simulate_row(i, P, K, X0, XR, QD, R, w, band, dt, n_steps, t_final, u_max,
                              x_max, fall_angle, settle_tol, n_sub, Ts, DELAY, TAU, QUANTUM,
                              SENSOR, noise, status, t_end, x_final, max_abs_u, effort, itse,
                              quadratic, last_outside)

    return numba.njit(cache=True, parallel=True, fastmath=False, error_model="numpy")(kernel)


_kernel = _make_kernel(hashlib.sha256("".join(
    inspect.getsource(f) for f in (gen.mass_matrix, gen.forcing, solve_symmetric3)
).encode()).hexdigest())


# ------------------------------------------------------------------ validation
def _floats(name: str, value) -> np.ndarray:
    try:
        return np.array(value, dtype=float, order="C")
    except (TypeError, ValueError):
        raise DipcontrolError(f"{name} must be a number or an array of numbers, got {value!r}"
                              ) from None


def _rows(name: str, value, width: int | None, form: str, allow_3d: bool = False) -> np.ndarray:
    """``value`` as a finite float array (m, width), or (m,) when width is None."""
    arr = _floats(name, value)
    if allow_3d and arr.ndim == 3 and arr.shape[1] == 1:
        arr = arr[:, 0, :]
    ok = arr.ndim <= 1 if width is None else arr.ndim in (1, 2) and arr.shape[-1] == width
    if not ok:
        raise DipcontrolError(f"{name} must have shape {form}, got {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise DipcontrolError(f"{name} contains NaN or inf; give finite values")
    return arr.reshape(-1) if width is None else arr.reshape(-1, width)


def _require(name: str, arr: np.ndarray, ok: np.ndarray, rule: str) -> np.ndarray:
    """``arr``, or a one-line error naming its first entry that breaks ``rule``."""
    bad = arr[~ok]
    if bad.size:
        raise DipcontrolError(f"{name} must be {rule}, got {bad.flat[0]:g}")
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
        raise DipcontrolError(f"seeds must be {rule}, got {arr.dtype} values of shape {arr.shape}")
    return _require("seeds", arr.reshape(-1), arr.reshape(-1) >= 0, rule)


def _noise_rows(noise, noise_std, seeds) -> dict[str, np.ndarray]:
    """The noise inputs that take part in the row count: the array, or its std and seeds."""
    if noise is not None and (noise_std is not None or seeds is not None):
        raise DipcontrolError("give either noise (pre-drawn) or noise_std and seeds, not both")
    if noise is not None:
        arr = _floats("noise", noise)
        if arr.ndim != 3 or arr.shape[2] != 3 or not np.all(np.isfinite(arr)):
            raise DipcontrolError(f"noise must be a finite array (n, n_samples, 3) of noise on "
                                  f"[x, theta1, theta2], got shape {arr.shape}")
        return {"noise": arr}
    if (noise_std is None) != (seeds is None):
        raise DipcontrolError("noise_std and seeds go together: give both (or pass noise)")
    if noise_std is None:
        return {}
    std = _rows("noise_std", noise_std, 3, "(3,) or (n, 3) (m, rad, rad)")
    return {"noise_std": _require("noise_std", std, std >= 0, ">= 0 (m, rad, rad)"),
            "seeds": _seed_rows(seeds)}


def _noise(drawn: dict[str, np.ndarray], n_samples: int) -> np.ndarray:
    """(m, n_samples, 3) noise, m = 1 (shared) or n; (0, 1, 3) without noise.

    Row i of drawn noise is ``default_rng(seed_i).normal(0, 1, (n_samples, 3)) * noise_std_i``,
    the values of :meth:`dipcontrol.sim.effects.RigEffects.measure`'s successive draws.
    """
    if "noise" in drawn:
        arr = drawn["noise"]
        if arr.shape[1] != n_samples:
            raise DipcontrolError(f"noise must have shape (n, {n_samples}, 3): one row per "
                                  f"controller sample, got {arr.shape}")
        return np.ascontiguousarray(arr)
    if not drawn:
        return np.zeros((0, 1, 3))
    normal = np.stack([np.random.default_rng(int(seed)).normal(0.0, 1.0, (n_samples, 3))
                       for seed in drawn["seeds"]])  # one generator per row: setup, not the loop
    return np.ascontiguousarray(normal * drawn["noise_std"][:, None, :])


def _param_rows(params: Params | np.ndarray) -> np.ndarray:
    """(m, 13) parameter rows; every distinct row must be a valid :class:`Params`."""
    if isinstance(params, Params):
        return np.array([params.as_tuple()])
    arr = _rows("params", params, _N_PARAMS,
                f"({_N_PARAMS},) or (n, {_N_PARAMS}) (rows of Params.as_tuple())")
    unique, first = np.unique(arr, axis=0, return_index=True)
    for row, index in zip(unique, first):
        try:
            Params(*(float(v) for v in row))
        except ParameterError as exc:
            raise ParameterError(f"params row {index}: {exc}") from None
    return arr


def _vector6(name: str, value, allow_inf: bool, meaning: str) -> np.ndarray:
    arr = _floats(name, value)
    if (arr.shape != (6,) or np.any(np.isnan(arr)) or np.any(arr < 0)
            or (not allow_inf and np.any(np.isinf(arr)))):
        raise DipcontrolError(f"{name} must be 6 numbers >= 0 ({meaning}), got {value!r}")
    return arr


def _positive(name: str, value: float | None, allow_inf: bool = True) -> float:
    """A number > 0; None and inf mean "no limit" where allowed, else they are errors."""
    if value is None and allow_inf:
        return math.inf
    v = float(_floats(name, value)) if value is not None and np.ndim(value) == 0 else math.nan
    if not v > 0 or (math.isinf(v) and not allow_inf):
        limit = "" if allow_inf else " and finite"
        raise DipcontrolError(f"{name} must be a number > 0{limit}, got {value!r}")
    return v


def simulate_batch(params: Params | np.ndarray, K: np.ndarray, x0: np.ndarray, t_final: float,
                   dt: float = 1e-3, x_ref: np.ndarray | None = None,
                   u_max: float | None = None, x_max: float | None = None,
                   fall_angle: float = np.pi / 2,
                   error_weight: np.ndarray | tuple = (1, 0, 1, 0, 1, 0),
                   q_diag: np.ndarray | None = None, r: np.ndarray | float | None = None,
                   band: np.ndarray | None = None,
                   settle_tol: float | None = None, *, sample_time: float | None = None,
                   delay: np.ndarray | float = 0.0, actuator_tau: np.ndarray | float = 0.0,
                   noise: np.ndarray | None = None, noise_std: np.ndarray | None = None,
                   seeds: np.ndarray | int | None = None,
                   counts_per_rev: np.ndarray | int | None = None,
                   cart_resolution: np.ndarray | float | None = None) -> BatchResult:
    """Simulate n closed loops ``u = sat(-K (x - x_ref))`` on the nonlinear plant at once.

    Parameters
    ----------
    params : one :class:`Params`, or (n, 13) rows of ``Params.as_tuple()`` values
    K : (6,) shared gain or (n, 6) per row (also (n, 1, 6), as from a batched CARE)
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

    Rig effects (keyword only; the module docstring's "Rig effects" gives the conventions):

    sample_time : controller period ``Ts``, s, > 0 (None: ``dt``)
    delay : scalar or (n,) computation delay, s, >= 0 and < ``t_final``
    actuator_tau : scalar or (n,) time constant of the actuator lag, s, >= 0 (0: none)
    noise : (n, n_samples, 3) pre-drawn noise on [x, theta1, theta2] (m, rad, rad), one row per
        controller sample, ``n_samples = ceil(n_steps / n_sub)``; or
    noise_std, seeds : (3,) or (n, 3) standard deviations (m, rad, rad) and a scalar or (n,)
        whole-number seeds to draw it from, as :class:`dipcontrol.sim.effects.RigEffects` does
    counts_per_rev : scalar or (n,) angle encoder counts per revolution (0 or None: exact)
    cart_resolution : scalar or (n,) cart encoder resolution, m (0 or None: exact)

    The batch size n is the common row count of params, K, x0, x_ref, q_diag, r and the rig
    effects (an input with one row is shared). The module docstring gives the integration and
    stopping rules.
    """
    per_row = {
        "params": _param_rows(params),
        "K": _rows("K", K, 6, "(6,), (n, 6) or (n, 1, 6)", allow_3d=True),
        "x0": _rows("x0", x0, 6, "(6,) or (n, 6)"),
        "x_ref": _rows("x_ref", np.zeros(6) if x_ref is None else x_ref, 6, "(6,) or (n, 6)"),
        "q_diag": _weight_rows("q_diag", np.zeros(6) if q_diag is None else q_diag, 6,
                               "(6,) or (n, 6)"),
        "r": _weight_rows("r", 0.0 if r is None else r, None, "scalar or (n,)"),
        "delay": _effect_rows("delay", delay, ">= 0 s (0: none)"),
        "actuator_tau": _effect_rows("actuator_tau", actuator_tau, ">= 0 s (0: no lag)"),
        "counts_per_rev": _effect_rows(
            "counts_per_rev", 0 if counts_per_rev is None else counts_per_rev,
            "a whole number >= 0 (0: exact angles)", whole=True),
        "cart_resolution": _effect_rows(
            "cart_resolution", 0 if cart_resolution is None else cart_resolution,
            ">= 0 m (0: exact cart position)"),
    }
    drawn = _noise_rows(noise, noise_std, seeds)
    counts = {name: len(a) for name, a in {**per_row, **drawn}.items() if len(a) != 1}
    if len(set(counts.values())) > 1:
        given = ", ".join(f"{name} has {m}" for name, m in counts.items())
        raise DipcontrolError(f"row counts differ ({given}); give each either one row or n rows")
    n = next(iter(counts.values()), 1)
    # Fresh C-ordered writable copies: one Numba signature whatever the caller passed.
    rows = {name: np.array(np.broadcast_to(a, (n, *a.shape[1:])), order="C")
            for name, a in per_row.items()}
    t_final = _positive("t_final", t_final, allow_inf=False)
    dt = _positive("dt", dt, allow_inf=False)
    Ts = dt if sample_time is None else _positive("sample_time", sample_time, allow_inf=False)
    n_sub = max(1, math.ceil(Ts / dt - _STEP_SLACK))
    h = Ts / n_sub
    n_steps = max(1, math.ceil(t_final / h - _STEP_SLACK))
    if n_steps > _MAX_STEPS:
        raise DipcontrolError(f"t_final / dt = {t_final / h:.3g} steps is more than "
                              f"{_MAX_STEPS:.0e}; increase dt or shorten t_final")
    late = rows["delay"][rows["delay"] >= t_final]
    if late.size:
        raise DipcontrolError(f"delay {late[0]:g} s is not shorter than t_final {t_final:g} s; "
                              "shorten the delay or simulate longer")
    noise_rows = _noise(drawn, (n_steps + n_sub - 1) // n_sub)
    quantum = np.zeros((n, 2))  # cart (m) and angle (rad) quanta, 0: exact
    quantum[:, 0] = rows["cart_resolution"]
    np.divide(2 * np.pi, rows["counts_per_rev"], out=quantum[:, 1],
              where=rows["counts_per_rev"] > 0)
    noisy = np.broadcast_to(np.any(noise_rows != 0, axis=(1, 2)), (n,)) if len(noise_rows) \
        else np.zeros(n, dtype=bool)
    sensor = noisy | np.any(quantum > 0, axis=1)  # without sensor effects: the true state
    scalars = (_positive("u_max", u_max), _positive("x_max", x_max),
               _positive("fall_angle", fall_angle),
               0.0 if settle_tol is None else _positive("settle_tol", settle_tol, allow_inf=False))
    w = _vector6("error_weight", error_weight, False, "the diagonal of W")
    bands = np.full(6, np.inf) if band is None else _vector6("band", band, True,
                                                            "inf: not tracked")
    out = BatchResult(status=np.zeros(n, dtype=np.int8), t_end=np.zeros(n),
                      x_final=np.zeros((n, 6)), max_abs_u=np.zeros(n), effort=np.zeros(n),
                      itse=np.zeros(n), quadratic=np.zeros(n), last_outside=np.zeros((n, 6)))
    _kernel(rows["params"], rows["K"], rows["x0"], rows["x_ref"], rows["q_diag"], rows["r"],
            w, bands, h, n_steps, t_final, *scalars, n_sub, Ts,
            np.rint(rows["delay"] / h).astype(np.int64), rows["actuator_tau"], quantum, sensor,
            noise_rows, min(numba.get_num_threads(), n), out.status, out.t_end, out.x_final,
            out.max_abs_u, out.effort, out.itse, out.quadratic, out.last_outside)
    if q_diag is None and r is None:
        out.quadratic[:] = np.nan
    if band is None:
        out.last_outside[:] = np.nan
    return out
