"""Batched fixed-step simulation of the nonlinear closed loop (Numba), for tuning and ROA grids.

:func:`simulate_batch` runs n rows at once, each the nonlinear plant of N links (2N+2 states)
under the saturated law ``u = u_eq - K (x - x_ref)`` (or one shared
:class:`~dipcontrol.control.time_varying.TimeVaryingFeedback`), by classical RK4 with a
zero-order hold, and returns a :class:`BatchResult` of per-row status codes and integrals. The
double runs its generated model (:mod:`dipcontrol.model._generated`): rows without rig effects
take the ideal-loop kernel (:mod:`.ideal_kernel`), the others the block kernel
(:mod:`.block_kernel`). Any other N runs the block kernel compiled for N on the closed form of
the chain (:mod:`.chain_physics`). :mod:`.inputs` checks and bundles the inputs,
:mod:`.physics` compiles the generated model, :mod:`.jit` keys the compiled cache.

The design, the integration, rig-effect and stopping conventions and the bounds are in
``docs/design/batch-kernel.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dipcontrol.control.contract import AffineLaw
from dipcontrol.errors import ConfigError, warn_deprecated
from dipcontrol.model.params import Params
from dipcontrol.sim.batch.block_kernel import run_blocks
from dipcontrol.sim.batch.ideal_kernel import run_ideal
from dipcontrol.sim.batch.inputs import (
    BatchCosts,
    BatchEffects,
    BatchLimits,
    ideal_rows,
    kernel_inputs,
    law_inputs,
    links_of,
    param_rows,
    row_count,
    row_inputs,
    select,
    step_grid,
    step_rules,
)
from dipcontrol.sim.batch.result import (
    COMPLETED,
    DIVERGED,
    FELL,
    LEFT_TRACK,
    STATUS_NAMES,
    BatchResult,
    empty_outputs,
)
from dipcontrol.sim.rig import RigEffects

__all__ = [
    "COMPLETED",
    "DIVERGED",
    "FELL",
    "LEFT_TRACK",
    "STATUS_NAMES",
    "AffineLaw",
    "BatchCosts",
    "BatchEffects",
    "BatchLimits",
    "BatchResult",
    "simulate_batch",
]

IDEAL_LOOP = True
"""Whether rows without rig effects take the ideal-loop kernel. Set it to False to send every
row to the block kernel (the rig-effects path), as the tests and ``benchmarks/bench_batch.py``
do to compare the two kernels; every row's result is the same either way."""

CHAIN_PHYSICS = False
"""Whether the double, too, runs the general path (the block kernel on the closed form of the
chain) instead of its generated model; the tests and ``benchmarks/bench_batch.py`` set it to
compare the two."""


def simulate_batch(
    params: Params | np.ndarray,
    law: AffineLaw | None = None,
    x0: np.ndarray | None = None,
    t_final: float | None = None,
    dt: float = 1e-3,
    *,
    effects: RigEffects | BatchEffects | None = None,
    limits: BatchLimits | None = None,
    costs: BatchCosts | None = None,
    **deprecated: Any,
) -> BatchResult:
    """Simulate n closed loops ``u = sat(u_eq - K (x - x_ref))`` on the nonlinear plant at once.

    Parameters
    ----------
    params : Params or ndarray, shape (5N+3,) or (n, 5N+3)
        One plant of N links, or rows of ``Params.as_tuple()`` values, one plant per row (all
        with the same N). The states below have ``ns = 2N+2`` entries
        ``[x, xdot, theta1, theta1dot, ..., thetaN, thetaNdot]``.
    law : AffineLaw
        The law: a constant one (``K`` of shape (ns,), (n, ns) or (n, 1, ns), the last that of a
        batched CARE; ``x_ref`` (ns,) or (n, ns), default zeros; ``u_eq`` (N), scalar or (n,),
        default 0), or a time-varying ``feedback`` shared by every row, evaluated at each
        controller sample as its ``__call__`` does. With ``feedback`` the errors of ``itse``,
        ``quadratic``, ``band`` and ``settle_tol`` are measured from its end set-point
        ``feedback.x_ref``, and its ``sample_time`` is the default period.
    x0 : ndarray, shape (ns,) or (n, ns)
        Initial states.
    t_final : float
        End time (s), > 0.
    dt : float, optional
        RK4 step and zero-order-hold period (s), > 0, default 1e-3; with a sample time, the
        largest step.
    effects : RigEffects or BatchEffects, optional
        Keyword only. The rig effects: one :class:`~dipcontrol.sim.rig.RigEffects` shared by
        every row, or a :class:`BatchEffects` (each field shared or per row); default none.
    limits : BatchLimits, optional
        Keyword only. Saturation, track limit, fall angle and settling stop; default
        :class:`BatchLimits` () (no saturation, no track limit, falls at pi/2).
    costs : BatchCosts, optional
        Keyword only. The weights of ``itse`` and ``quadratic`` and the bands of
        ``last_outside``; default :class:`BatchCosts` ().
    **deprecated
        The loose keywords of the previous release (``K``, ``x_ref``, ``u_eq``, ``feedback``,
        ``u_max``, ``x_max``, ``fall_angle``, ``settle_tol``, ``error_weight``, ``q_diag``,
        ``r``, ``band``, and the effects ``sample_time``, ``delay``, ``actuator_tau``,
        ``noise``, ``noise_std``, ``seeds``, ``counts_per_rev``, ``cart_resolution``,
        ``force_noise``, ``response``, ``pushes``), and a gain array as ``law``: accepted with a
        :class:`DeprecationWarning` for one release.

    Returns
    -------
    BatchResult
        One row per closed loop.

    Raises
    ------
    ConfigError
        When an input is malformed, or the batch is beyond the bounds on memory and work, before
        anything large is allocated.

    Notes
    -----
    The batch size n is the common row count of ``params``, ``x0``, the law, the weights and
    the effects (an input with one row is shared). ``docs/design/batch-kernel.md`` gives the
    conventions of the rig effects ("Rig effects"), the integration and stopping rules, and the
    bounds on memory and work.
    """
    law, effects, limits, costs = _resolve(law, effects, limits, costs, deprecated)
    if x0 is None or t_final is None:
        raise ConfigError("simulate_batch needs x0 and t_final")
    if isinstance(effects, RigEffects):
        effects = BatchEffects.of(effects)
    elif not isinstance(effects, BatchEffects):
        raise ConfigError(f"effects must be a RigEffects or a BatchEffects, got {type(effects).__name__}")
    q_diag, r, band = costs.q_diag, costs.r, costs.band
    rows = param_rows(params)
    n_links = links_of(rows)
    checked = law_inputs(law, effects.sample_time, 2 * n_links + 2)
    per_row = row_inputs(rows, x0, checked, q_diag, r)
    rig_rows, drawn = effects.rows(n_links)
    per_row.update(rig_rows)
    n = row_count(per_row, drawn)
    grid = step_grid(n, t_final, dt, checked.sample_time, drawn)
    loop, rig = kernel_inputs(n, per_row, drawn, checked, grid)
    stops = (limits.u_max, limits.x_max, limits.fall_angle, limits.settle_tol)
    rules = step_rules(grid, *stops, costs.error_weight, band, n_links)
    out = empty_outputs(n, 2 * n_links + 2)
    chain = n_links if n_links != 2 or CHAIN_PHYSICS else None  # None: the generated double
    ideal = ideal_rows(rig) if IDEAL_LOOP and chain is None else np.zeros(n, dtype=bool)
    if ideal.any():
        run_ideal(np.flatnonzero(ideal), loop, rules, out, shared=len(per_row["params"]) == 1)
    if not ideal.all():
        rest = np.flatnonzero(~ideal)
        if len(rest) == n:
            run_blocks(loop, rules, rig, out, chain)
        else:
            part = empty_outputs(len(rest))
            rest_loop, rest_rig = select(loop, rig, rest)
            run_blocks(rest_loop, rules, rest_rig, part)
            for whole, piece in zip(out, part, strict=True):
                whole[rest] = piece
    if q_diag is None and r is None:
        out.quadratic[:] = np.nan
    if band is None:
        out.last_outside[:] = np.nan
    return BatchResult(*out)


DEPRECATED_KEYWORDS = {
    "law": ("K", "x_ref", "u_eq", "feedback"),
    "limits": ("u_max", "x_max", "fall_angle", "settle_tol"),
    "costs": ("error_weight", "q_diag", "r", "band"),
    "effects": (
        *("sample_time", "delay", "actuator_tau", "noise", "noise_std", "seeds", "counts_per_rev"),
        *("cart_resolution", "force_noise", "response", "pushes"),
    ),
}
"""The loose keywords of ``simulate_batch`` kept for one release, by the value they go into
(each the field of the same name; ``seeds`` is :class:`BatchEffects`' ``seed``)."""


def _resolve(
    law: Any, effects: Any, limits: Any, costs: Any, deprecated: dict[str, Any]
) -> tuple[AffineLaw, RigEffects | BatchEffects, BatchLimits, BatchCosts]:
    """The four values of a call, the deprecated loose keywords (with one warning) folded in."""
    given = {"law": {}, "limits": {}, "costs": {}, "effects": {}}
    unknown = sorted(set(deprecated) - {k for names in DEPRECATED_KEYWORDS.values() for k in names})
    if unknown:
        raise TypeError(f"simulate_batch() got unexpected keyword argument(s) {', '.join(unknown)}")
    for value, names in DEPRECATED_KEYWORDS.items():
        for old in names:
            if old in deprecated:
                given[value]["seed" if old == "seeds" else old] = deprecated[old]
    old_gain = law is not None and not isinstance(law, AffineLaw)
    if old_gain:  # a gain array in the place of the law
        given["law"]["K"] = law
        law = None
    current = {"law": law, "effects": effects, "limits": limits, "costs": costs}
    for value, fields in given.items():
        if fields and current[value] is not None:
            raise ConfigError(f"give {value} or its loose keywords ({', '.join(fields)}), not both")
    names = sorted(deprecated) + (["a gain array as law"] if old_gain else [])
    if names:
        warn_deprecated(
            f"simulate_batch's {', '.join(names)}",
            "pass law=AffineLaw(...), effects=RigEffects or BatchEffects(...), "
            "limits=BatchLimits(...), costs=BatchCosts(...)",
            stacklevel=4,
        )
    law = AffineLaw(**given["law"]) if law is None else law
    effects = BatchEffects(**given["effects"]) if effects is None else effects
    limits = BatchLimits(**given["limits"]) if limits is None else limits
    costs = BatchCosts(**given["costs"]) if costs is None else costs
    return law, effects, limits, costs
