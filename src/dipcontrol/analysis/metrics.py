"""Step-response metrics of sampled signals: MATLAB's ``stepinfo`` (both definitions) and more.

:func:`step_info` (its result, :class:`StepInfo`) gives the step-response characteristics of a
sampled response in MATLAB's classic and R2021b definitions; :func:`steady_state_error` and
:func:`max_abs` measure the end and the peak of a record. Why ``step_info`` is hand-written,
MATLAB's sources and the choices made where they leave room: ``docs/design/metrics.md``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from dipcontrol.sim.outcome import band_entry

_MATLAB_NAMES: dict[str, str] = {
    "rise_time": "RiseTime",
    "transient_time": "TransientTime",
    "settling_time": "SettlingTime",
    "settling_min": "SettlingMin",
    "settling_max": "SettlingMax",
    "overshoot": "Overshoot",
    "undershoot": "Undershoot",
    "peak": "Peak",
    "peak_time": "PeakTime",
}


@dataclass(frozen=True)
class StepInfo:
    """Step-response characteristics of one sampled response, as :func:`step_info` returns them.

    Attributes
    ----------
    rise_time, transient_time, settling_time, peak_time : float
        Times (s); NaN when undefined (see :func:`step_info`).
    settling_min, settling_max, peak : float
        Levels, in signal units.
    overshoot, undershoot : float
        Percent of ``|yfinal - yinit|``.
    yinit : float
        The baseline used (``y[0]`` for the classic definition), signal units.
    yfinal : float
        The steady-state value used, signal units.
    definition : {"classic", "r2021b"}
        MATLAB R2010-R2021a, or R2021b and later.
    settling_band : float
        Half-width of the band about ``yfinal`` that ``settling_time`` enters, signal units.
    """

    rise_time: float
    transient_time: float
    settling_time: float
    settling_min: float
    settling_max: float
    overshoot: float
    undershoot: float
    peak: float
    peak_time: float
    yinit: float
    yfinal: float
    definition: str
    settling_band: float

    def to_dict(self) -> dict[str, float | str]:
        """Return every field as a plain Python float (NaN kept), ``definition`` as str."""
        return {k: (v if isinstance(v, str) else float(v)) for k, v in asdict(self).items()}

    def matlab_names(self) -> dict[str, float]:
        """Return the nine ``stepinfo`` characteristics keyed by MATLAB's field names."""
        return {matlab: float(getattr(self, name)) for name, matlab in _MATLAB_NAMES.items()}


def _as_series(name: str, values: ArrayLike) -> np.ndarray:
    """Convert to a finite 1-D float array, or raise a one-line ValueError naming ``name``."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of real numbers ({exc})") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D (one sample per time point), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf; pass finite samples only")
    return arr


def _as_level(name: str, value: float) -> float:
    """Convert a scalar level (yfinal, yinit) to a finite float or raise a ValueError."""
    if np.ndim(value) != 0:
        raise ValueError(f"{name} must be a scalar, got shape {np.shape(value)}")
    try:
        level = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not np.isfinite(level):
        raise ValueError(f"{name} must be finite, got {level}")
    return level


def _first_reach(t: np.ndarray, progress: np.ndarray, level: float) -> tuple[float, int]:
    """Interpolated time at which ``progress`` first reaches ``level``, and the first sample index
    at or past it; ``(nan, -1)`` if it never does."""
    reached = progress >= level
    if not reached.any():
        return float("nan"), -1
    k = int(np.argmax(reached))
    if k == 0:
        return float(t[0]), 0
    frac = (level - progress[k - 1]) / (progress[k] - progress[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1])), k


def _settling_time(t: np.ndarray, y: np.ndarray, yfinal: float, tol: float) -> float:
    """First time after which ``|y - yfinal| <= tol`` holds to the end of the record (band exit
    interpolated); NaN if the last sample is outside the band."""
    deviation = y - yfinal
    outside = np.abs(deviation) > tol
    if not outside.any():
        return float(t[0])
    k = outside.size - 1 - int(np.argmax(outside[::-1]))  # last sample outside the band
    if k == outside.size - 1:
        return float("nan")
    return float(band_entry(t[k], t[k + 1], deviation[k], deviation[k + 1], tol))


def step_info(
    t: ArrayLike,
    y: ArrayLike,
    yfinal: float | None = None,
    yinit: float | None = None,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepInfo:
    """Step-response characteristics of sampled data, as MATLAB's ``stepinfo``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (s), strictly increasing, n >= 2.
    y : array_like, shape (n,)
        Response samples (signal units), finite.
    yfinal : float, optional
        Steady-state value; default ``y[-1]``.
    yinit : float, optional
        Value before the step. None selects the classic definition (baseline ``y[0]``); a
        number selects the R2021b definition relative to ``yinit``.
    settling_threshold : float, optional
        Band half-width as a fraction (0 < ST < 1); default 0.02 (2 %).
    rise_limits : tuple of (float, float), optional
        Fractions ``lo < hi`` of the way from baseline to ``yfinal``, in [0, 1]; default
        (0.1, 0.9).

    Returns
    -------
    StepInfo
        Times in s, levels in signal units, overshoot and undershoot in percent; NaN where the
        characteristic is undefined (see Notes).

    Raises
    ------
    ValueError
        When ``t`` or ``y`` is not finite, their lengths differ, there are fewer than 2
        samples, ``t`` is not strictly increasing, or ``settling_threshold`` or ``rise_limits``
        is out of range.

    Notes
    -----
    The definitions, side by side: ``b`` is the baseline, ``d = yfinal - b``, ``s = sign(d)``,
    ``e(t) = |y(t) - yfinal|``, ``ST`` = ``settling_threshold``, ``lo, hi`` = ``rise_limits``.

    The columns: classic (``yinit=None``, MATLAB R2010 - R2021a) and r2021b (``yinit`` given,
    MATLAB R2021b and later).

    | | classic | r2021b |
    | --- | --- | --- |
    | baseline ``b`` | ``y[0]`` | ``yinit`` |
    | ``yfinal`` | ``y[-1]`` unless given | ``y[-1]`` unless given |
    | RiseTime | t(``y`` first at ``b + hi d``) - t(``y`` first at ``b + lo d``) | same, ``b = yinit`` |
    | SettlingTime | first time after which ``e <= ST * max(e)`` | same, ``e <= ST * abs(d)`` |
    | TransientTime | = SettlingTime | the classic band: ``e <= ST * max(e)`` |
    | SettlingMin, SettlingMax | min, max of ``y`` from the first sample at or past ``b + hi d`` | same |
    | Overshoot | ``100 max(0, max s (y - yfinal)) / abs(d)`` | same, ``b = yinit`` |
    | Undershoot | ``100 max(0, max s (b - y)) / abs(d)`` | same, ``b = yinit`` |
    | Peak, PeakTime | ``max abs(y)`` and the time of its first sample | same |

    Crossing times (rise levels, band exit) are interpolated linearly between samples;
    ``peak``, ``peak_time``, ``settling_min`` and ``settling_max`` are sample values. The band is
    closed: ``e == tol`` counts as inside. A signal that never leaves the band is settled at
    ``t[0]``.

    What is NaN, and why:

    - ``rise_time`` (and ``settling_min``, ``settling_max``): the response never reaches
      ``b + hi d`` (it has not risen), or ``d == 0`` (no step to rise through).
    - ``settling_time`` / ``transient_time``: the last sample is outside the band, i.e. the
      record ends unsettled (diverging, offset, or a sustained oscillation caught away from the
      target). On finite data an undamped oscillation that happens to end while passing through
      the band cannot be told from a response that settles just before the record ends; give
      ``yfinal`` (the known target) rather than relying on ``y[-1]`` for such records.
    - ``overshoot``, ``undershoot``: ``d == 0`` (a percentage of a zero step).
    """
    t_arr = _as_series("t", t)
    y_arr = _as_series("y", y)
    if t_arr.size != y_arr.size:
        raise ValueError(f"t and y must have the same length, got {t_arr.size} and {y_arr.size}")
    if t_arr.size < 2:
        raise ValueError(f"need at least 2 samples, got {t_arr.size}")
    if not np.all(np.diff(t_arr) > 0):
        raise ValueError("t must be strictly increasing; sort the samples and drop duplicates")
    if not 0.0 < settling_threshold < 1.0:
        raise ValueError(f"settling_threshold must lie in (0, 1), got {settling_threshold}")
    if np.shape(rise_limits) != (2,):
        raise ValueError(f"rise_limits must be a pair (lo, hi), got {rise_limits!r}")
    lo, hi = (float(v) for v in rise_limits)
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"rise_limits must satisfy 0 <= lo < hi <= 1, got ({lo}, {hi})")

    y_final = float(y_arr[-1]) if yfinal is None else _as_level("yfinal", yfinal)
    classic = yinit is None
    base = float(y_arr[0]) if classic else _as_level("yinit", yinit)
    step = y_final - base
    nan = float("nan")

    # Classic band: a fraction of the largest error (MATLAB R2021a); R2021b: of the step size.
    peak_band = settling_threshold * float(np.max(np.abs(y_arr - y_final)))
    band = peak_band if classic else settling_threshold * abs(step)
    transient = _settling_time(t_arr, y_arr, y_final, peak_band)
    settling = transient if classic else _settling_time(t_arr, y_arr, y_final, band)

    rise = overshoot = undershoot = settling_min = settling_max = nan
    if step != 0.0:
        progress = (y_arr - base) / step  # 0 at the baseline, 1 at yfinal, whatever the sign
        t_lo, _ = _first_reach(t_arr, progress, lo)
        t_hi, k_hi = _first_reach(t_arr, progress, hi)
        if k_hi >= 0:
            rise = t_hi - t_lo
            settling_min = float(np.min(y_arr[k_hi:]))
            settling_max = float(np.max(y_arr[k_hi:]))
        overshoot = 100.0 * max(0.0, float(np.max(progress)) - 1.0)
        undershoot = 100.0 * max(0.0, -float(np.min(progress)))

    k_peak = int(np.argmax(np.abs(y_arr)))
    return StepInfo(
        rise_time=rise,
        transient_time=transient,
        settling_time=settling,
        settling_min=settling_min,
        settling_max=settling_max,
        overshoot=overshoot,
        undershoot=undershoot,
        peak=float(abs(y_arr[k_peak])),
        peak_time=float(t_arr[k_peak]),
        yinit=base,
        yfinal=y_final,
        definition="classic" if classic else "r2021b",
        settling_band=band,
    )


def steady_state_error(y: ArrayLike, target: ArrayLike, tail: float = 0.05) -> float | np.ndarray:
    """Absolute error between the mean of the end of a record and its target.

    ``|mean(y[..., -m:]) - target|`` with ``m = max(1, round(tail * n))`` samples, so that a
    small residual oscillation averages out instead of being read at one arbitrary sample.

    Parameters
    ----------
    y : (n,) or (..., n) array_like
        Samples with time along the last axis (signal units), finite, n >= 1.
    target : float or array_like broadcastable to ``y.shape[:-1]``
        Desired steady-state value (signal units).
    tail : float
        Fraction of the record averaged, 0 < tail <= 1 (default the last 5 %).

    Returns
    -------
    float or (...) ndarray
        Error in signal units; a float for a 1-D ``y``.
    """
    y_arr = np.asarray(y, dtype=float)
    target_arr = np.asarray(target, dtype=float)
    if y_arr.ndim == 0 or y_arr.shape[-1] == 0:
        raise ValueError(f"y must have at least one sample along its last axis, got {y_arr.shape}")
    if not (np.all(np.isfinite(y_arr)) and np.all(np.isfinite(target_arr))):
        raise ValueError("y and target must be finite; a diverged record has no steady state")
    if not 0.0 < tail <= 1.0:
        raise ValueError(f"tail must lie in (0, 1], got {tail}")
    m = max(1, round(tail * y_arr.shape[-1]))
    try:
        err = np.abs(np.mean(y_arr[..., -m:], axis=-1) - target_arr)
    except ValueError:
        raise ValueError(
            f"target shape {target_arr.shape} does not broadcast to y.shape[:-1] {y_arr.shape[:-1]}"
        ) from None
    return float(err) if err.ndim == 0 else err


def max_abs(u: ArrayLike) -> float:
    """Largest magnitude in a signal, e.g. the peak actuator force (same units as ``u``).

    Parameters
    ----------
    u : array_like, any shape, non-empty and finite

    Returns
    -------
    float
        ``max |u|`` over all entries.
    """
    u_arr = np.asarray(u, dtype=float)
    if u_arr.size == 0:
        raise ValueError("u is empty; pass at least one sample")
    if not np.all(np.isfinite(u_arr)):
        raise ValueError("u contains NaN or inf; pass finite samples only")
    return float(np.max(np.abs(u_arr)))
