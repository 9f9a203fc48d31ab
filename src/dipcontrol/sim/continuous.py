"""The continuous reference path: SciPy's DOP853 with terminal events, in chunks.

A continuous controller (``sample_time is None``) is evaluated inside the integrator,
``dx/dt = f(x, sat(controller(t, x)))``; a sampled one is applied with a zero-order hold, the
force computed at each sample and held while the plant is integrated to the next. Chunks
(controller samples, or about a tenth of the run, at most 1 s) keep a partial trajectory when
the wall-time budget runs out mid-run.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.integrate import solve_ivp

from dipcontrol.control.contract import AffineLaw
from dipcontrol.sim.closed_loop import ClosedLoop, WallTimeError
from dipcontrol.sim.trajectory import Trajectory


def run_continuous(loop: ClosedLoop, rtol: float = 1e-9, atol: float = 1e-11) -> Trajectory:
    """Integrate ``loop`` with DOP853 (tolerances ``rtol``, ``atol``) and record it."""
    sample_time = loop.controller.sample_time
    t_final = loop.t_final
    grid = loop.output_grid()
    chunk = sample_time if sample_time is not None else max(loop.dt_out, min(1.0, t_final / 10))
    bounds = np.append(np.arange(0.0, t_final - 1e-12 * t_final, chunk), t_final)
    if sample_time is None:  # a continuous law's knots are kinks of the right-hand side
        bounds = _with_knots(bounds, loop.controller.linear_law(), 1e-12 * t_final)
    fns = loop.event_functions()
    n = loop.n_states
    holds: list[tuple[float, float]] = []  # (time, force) of every zero-order-hold update
    z = np.concatenate([loop.x0, np.zeros(3)])
    ts, zs = [grid[:1]], [z[None, :]]
    status = message = None
    t_event = float("nan")
    for t0, t1 in itertools.pairwise(bounds):
        if sample_time is None:

            def fun(t, zz):
                return loop.rhs(t, zz, loop.force(t, zz[:n]))
        else:
            u_hold = loop.force(t0, z[:n])
            holds.append((t0, u_hold))

            def fun(t, zz, u_hold=u_hold):
                return loop.rhs(t, zz, u_hold)

        inside = grid[(grid > t0) & (grid <= t1)]
        on_grid = len(inside) and inside[-1] == t1
        t_eval = inside if on_grid else np.append(inside, t1)  # t1 for the next chunk's start
        try:
            with np.errstate(all="ignore"):
                sol = solve_ivp(
                    fun, (t0, t1), z, method="DOP853", rtol=rtol, atol=atol, events=fns, t_eval=t_eval
                )
        except WallTimeError:
            status, message, t_event = "diverged", WallTimeError.message, t0
            break
        except (ValueError, ArithmeticError) as exc:
            status, message, t_event = "diverged", f"integration failed: {exc}", t0
            break
        t_out = np.asarray(sol.t, dtype=float)
        z_out = np.asarray(sol.y, dtype=float).reshape(len(z), -1).T  # [] when no output
        keep = np.isin(t_out, inside)
        ts.append(t_out[keep])
        zs.append(z_out[keep])
        if sol.status == 1:  # a terminal event
            te = next(e[0] for e in sol.t_events if len(e))
            ze = next(e[0] for e in sol.y_events if len(e))
            ts.append(np.array([te]))
            zs.append(ze[None, :])
            status, message = loop.classify(ze)
            t_event = float(te)
            break
        if sol.status < 0:
            status, message, t_event = "diverged", f"integration failed: {sol.message}", t0
            break
        z = z_out[-1]
    t_all, z_all = np.concatenate(ts), np.concatenate(zs)
    xs = z_all[:, :n]
    if sample_time is not None:
        # the force actually held at each output time (the latest update at or before it)
        t_hold, u_hold = np.array(holds).T
        us = u_hold[np.clip(np.searchsorted(t_hold, t_all + 1e-12, side="right") - 1, 0, None)]
    else:
        us = np.array(
            [loop.force(t, x) if np.all(np.isfinite(x)) else np.nan for t, x in zip(t_all, xs, strict=True)]
        )
    return loop.finish(
        t_all, z_all, us, status, message, t_event, method="dop853", dt=None, rtol=rtol, atol=atol
    )


def _with_knots(bounds: np.ndarray, law: AffineLaw | None, tol: float) -> np.ndarray:
    """``bounds`` (sorted, s) with the knots of a time-varying ``law`` inside them added, so that
    no DOP853 step crosses a kink of the piecewise-linear law (its error estimate assumes a
    smooth right-hand side); knots within ``tol`` of a bound are merged into it."""
    feedback = law.feedback if law is not None else None
    if feedback is None:
        return bounds
    knots = feedback.t[(feedback.t > bounds[0] + tol) & (feedback.t < bounds[-1] - tol)]
    merged = np.sort(np.concatenate([bounds, knots]))
    return merged[np.append(True, np.diff(merged) > tol)]
