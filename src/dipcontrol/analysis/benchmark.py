"""The robustness benchmark of a cart-pendulum controller: the suite, its cases and its scores.

After RealAIGym's benchmark of the acrobot and pendubot (dfki-ric-underactuated-lab
``double_pendulum``, ``analysis/benchmark.py``), for the cart: six criteria, 743 cases for the double
(:data:`SUITE`, one table), each a 10 s run from the task's start with ``|u| <= 20 N`` and
``|x| <= 0.5 m``, a success when the cart never left the track and the state at 10 s is inside
the box :data:`SUCCESS_BOX` (edges inside). A criterion's score is the fraction of its cases
that pass; a noise level passes when more than half of its repetitions pass; the robustness
score is the mean of the six. The performance score of the nominal run is
``S = success (1 - (1/5) sum tanh(pi c_i / n_i))`` over :data:`COSTS` with the normalisations
:data:`NORMALISATIONS`. Where the cases run is :mod:`dipcontrol.analysis.benchmark_runs`; the
choices that differ from RealAIGym's, and why, are in ``docs/benchmark.md``.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dipcontrol.errors import ConfigError
from dipcontrol.model.params import Params
from dipcontrol.sim.outcome import band_settling_times, settling_bands

TASKS = ("swingup", "balance")
"""The two tasks: swing up from hanging at rest, or balance from a 3 deg equal tilt at rest."""
T_FINAL = 10.0
"""Length of every run, s; the success box is checked at its end."""
U_MAX = 20.0
"""Force limit of every run, N."""
X_MAX = 0.5
"""Track limit of every run, m."""
SAMPLE_TIME = 0.002
"""Controller period of a continuous-time law, s (a sampled controller keeps its own)."""
DT = 1e-3
"""Largest RK4 step of every run, s."""
BALANCE_TILT = float(np.deg2rad(3.0))
"""Equal tilt of every link at the start of ``balance``, rad."""
SUCCESS_BOX = {"angle": 0.1, "angle_rate": 1.0, "cart": 0.1, "cart_rate": 0.5}
"""Half-widths of the success box about upright at rest: ``|wrap(theta_i)|`` (rad),
``|theta_i dot|`` (rad/s), ``|x|`` (m), ``|x dot|`` (m/s); the edges count as inside."""
PUSH_WINDOW = {"swingup": (3.0, 8.0), "balance": (0.5, 8.0)}
"""Interval of the push start times per task, s (after any plan of at most 3 s for swingup)."""
PUSH_FRACTION = (0.1, 0.3)
"""Size of a pulse as a fraction of ``U_MAX``: a cart force of ``a U_MAX`` N, or a link torque
of ``a U_MAX LINK_ARM`` N m."""
LINK_ARM = 0.1
"""Lever arm that turns a pulse's force into a link torque, m."""
COSTS = ("time", "energy", "force_cost", "smoothness", "velocity_cost")
"""The five costs of the performance score (see :func:`performance_costs`)."""
NORMALISATIONS = {
    "swingup": {"time": 10.0, "energy": 50.0, "force_cost": 400.0, "smoothness": 2.0, "velocity_cost": 400.0},
    "balance": {"time": 10.0, "energy": 5.0, "force_cost": 40.0, "smoothness": 0.5, "velocity_cost": 10.0},
}
"""``n_i`` of the performance score per task, in the units of :func:`performance_costs`."""


@dataclass(frozen=True)
class Sweep:
    """One row of the suite: a criterion's parameter swept over ``n_levels`` levels.

    ``low``, ``high``: the levels' range (``scale="relative"``: factors on the nominal value;
    ``"absolute"``: values in ``unit``; ``"profile"``: profile numbers); ``repetitions`` per
    level (noise: seeded draws; else 1).
    """

    criterion: str
    parameter: str
    low: float
    high: float
    n_levels: int
    repetitions: int
    scale: str
    unit: str

    def levels(self) -> NDArray[np.float64]:
        """The ``n_levels`` levels, evenly spaced from ``low`` to ``high``."""
        return np.linspace(self.low, self.high, self.n_levels)


def sensor_noise_max(n_links: int = 2) -> tuple[float, ...]:
    """The sensor noise std (N+1,) at level 1: 1 mm on ``x``, 10 mrad on each ``theta_i``."""
    return (1e-3, *(1e-2,) * n_links)


@functools.cache
def suite(n_links: int = 2) -> tuple[Sweep, ...]:
    """The suite of a chain of ``n_links`` links (N = 2: :data:`SUITE`).

    The model sweeps are the parameters that N links have: ``M``, every link's ``m_i``, ``l_i``
    and ``J_i`` (+-25 %), ``L_i`` of all but the last link (+-10 %; the last one's length only
    places its tip), ``b0`` (0-2 N s/m) and every ``b_i`` (0-0.05 N m s): 5 N + 1 rows, for N = 2
    the issue's 11. Sensor noise is on the N + 1 measured channels; pushes hit the cart or a link.
    """
    idx = range(1, n_links + 1)
    thetas = ", ".join(["x", *(f"theta{i}" for i in idx)])
    sensor = f"sensor noise std ({thetas}) = level x (1 mm{', 10 mrad' * n_links})"
    relative = ["M", *(f"{a}{i}" for a in ("m", "l", "J") for i in idx)]
    return (
        *(Sweep("model", name, 0.75, 1.25, 21, 1, "relative", "") for name in relative),
        *(Sweep("model", f"L{i}", 0.9, 1.1, 21, 1, "relative", "") for i in idx[:-1]),
        Sweep("model", "b0", 0.0, 2.0, 21, 1, "absolute", "N s/m"),
        *(Sweep("model", f"b{i}", 0.0, 0.05, 21, 1, "absolute", "N m s") for i in idx),
        Sweep("sensor_noise", sensor, 0.0, 1.0, 21, 10, "absolute", ""),
        Sweep("force_noise", "force noise std", 0.0, 2.0, 21, 10, "absolute", "N"),
        Sweep("response", "k of u = u_prev + k (u_des - u_prev)", 0.1, 2.0, 21, 1, "absolute", ""),
        Sweep("delay", "measurement delay", 0.0, 0.04, 21, 1, "absolute", "s"),
        Sweep("pushes", "push profile", 0.0, 49.0, 50, 1, "profile", ""),
    )


SUITE: tuple[Sweep, ...] = suite(2)
"""The double's suite, one row per swept parameter (743 cases; rendered in ``docs/benchmark.md``)."""
CRITERIA = ("model", "sensor_noise", "force_noise", "response", "delay", "pushes")
"""The six criteria, in the order of :data:`SUITE`."""


def seed_rule(n_links: int = 2) -> str:
    """How every case's seed is chosen: from its index, so a case gives the same result anywhere."""
    count = sum(s.n_levels * s.repetitions for s in suite(n_links))
    return f"seed = the case's index in the full suite (0..{count - 1})"


SEED_RULE = seed_rule(2)
"""The double's :func:`seed_rule`."""


@dataclass(frozen=True)
class Case:
    """One case of the suite: its index (also its seed), criterion, parameter, level and repetition."""

    index: int
    criterion: str
    parameter: str
    level: float
    repetition: int

    @property
    def seed(self) -> int:
        """The case's seed (:data:`SEED_RULE`)."""
        return self.index


@dataclass(frozen=True)
class CaseSetup:
    """What one case changes: the simulated plant and the rig effects (SI units; 0 / None: off)."""

    params: Params
    noise_std: tuple[float, ...] | None
    force_noise_std: float
    response: float
    delay: float
    pushes: NDArray[np.float64]  # (P, 4) [t_on, t_off, channel, size]


def suite_cases(n_links: int = 2) -> list[Case]:
    """The cases of :func:`suite` (N = 2: the 743 of :data:`SUITE`), in order (index = position)."""
    cases: list[Case] = []
    for sweep in suite(n_links):
        for level in sweep.levels():
            for rep in range(sweep.repetitions):
                cases.append(Case(len(cases), sweep.criterion, sweep.parameter, float(level), rep))
    return cases


def nominal_case(n_links: int = 2) -> Case:
    """The nominal run of the performance score: the nominal plant without effects (index and
    seed one past the suite's last)."""
    return Case(len(suite_cases(n_links)), "nominal", "nominal plant, no rig effects", 0.0, 0)


def reduced_cases(levels: int, repetitions: int, profiles: int, n_links: int = 2) -> list[Case]:
    """A smaller suite with the full suite's indices and seeds: per sweep ``levels`` evenly
    chosen levels (the ends included), ``repetitions`` per noise level, ``profiles`` pushes."""
    if levels < 2 or repetitions < 1 or profiles < 1:
        raise ConfigError("a reduced suite needs levels >= 2, repetitions >= 1 and profiles >= 1")
    keep: list[Case] = []
    cases = suite_cases(n_links)
    for sweep in suite(n_links):
        own = [c for c in cases if c.criterion == sweep.criterion and c.parameter == sweep.parameter]
        values = sorted({c.level for c in own})
        n = profiles if sweep.scale == "profile" else levels
        picked = {values[round(j)] for j in np.linspace(0, len(values) - 1, min(n, len(values)))}
        keep += [c for c in own if c.level in picked and c.repetition < repetitions]
    return keep


def start_state(task: str, n_links: int = 2) -> NDArray[np.float64]:
    """The task's start (2N+2,): hanging at rest (swingup) or a 3 deg equal tilt of every link
    at rest (balance)."""
    angle = {"swingup": np.pi, "balance": BALANCE_TILT}.get(task)
    if angle is not None:
        return np.array([0.0, 0.0, *(angle, 0.0) * n_links])
    raise ConfigError(f"unknown task {task!r}; use {' or '.join(TASKS)}")


def push_profile(seed: int, task: str, n_links: int = 2) -> NDArray[np.float64]:
    """The pulses (P, 4) ``[t_on, t_off, channel, size]`` of the push profile drawn from ``seed``.

    2 or 3 pulses of 50 to 100 ms (whole 10 ms) on one target (0: the cart, a force; 1..N: a
    link, a torque), starting 0.5 ms past a 10 ms mark in :data:`PUSH_WINDOW`, at least 0.5 s
    apart; each of size ``+-a U_MAX`` N (cart) or ``+-a U_MAX LINK_ARM`` N m (link), ``a`` uniform
    in :data:`PUSH_FRACTION`.
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 4))
    target = int(rng.integers(0, n_links + 1))
    lo, hi = PUSH_WINDOW[task]
    slots = np.arange(lo, hi - 0.5 * (n - 1), 0.01)
    first = np.sort(rng.choice(len(slots), n, replace=False))
    starts = slots[first] + 0.5 * np.arange(n) + 5e-4  # at least 0.5 s apart, off the sample grid
    length = 0.01 * rng.integers(5, 11, n)
    size = rng.uniform(*PUSH_FRACTION, n) * U_MAX * rng.choice((-1.0, 1.0), n)
    if target > 0:
        size = size * LINK_ARM
    return np.column_stack([starts, starts + length, np.full(n, float(target)), size])


def case_setup(case: Case, params: Params, task: str) -> CaseSetup:
    """The plant and rig effects of ``case`` for a controller designed on ``params``."""
    plant, noise, force, k, delay = params, None, 0.0, 1.0, 0.0
    pushes = np.zeros((0, 4))
    if case.criterion == "model":
        sweep = next(s for s in suite(params.n_links) if s.parameter == case.parameter)
        nominal = getattr(params, case.parameter)
        value = nominal * case.level if sweep.scale == "relative" else case.level
        plant = dataclasses.replace(params, **{case.parameter: float(value)})
    elif case.criterion == "sensor_noise":
        noise = tuple(float(case.level * s) for s in sensor_noise_max(params.n_links))
    elif case.criterion == "force_noise":
        force = case.level
    elif case.criterion == "response":
        k = case.level
    elif case.criterion == "delay":
        delay = case.level
    elif case.criterion == "pushes":
        pushes = push_profile(case.seed, task, params.n_links)
    return CaseSetup(plant, noise, force, k, delay, pushes)


def wrap_angle(theta: ArrayLike) -> NDArray[np.float64]:
    """Angles wrapped into ``[-pi, pi]`` (rad); an angle already there is returned unchanged
    (so that a box edge stays exact)."""
    theta = np.asarray(theta, dtype=float)
    return np.where(np.abs(theta) <= np.pi, theta, np.mod(theta + np.pi, 2 * np.pi) - np.pi)


def in_success_box(x: ArrayLike) -> NDArray[np.bool_]:
    """Whether states (..., 2N+2) are inside :data:`SUCCESS_BOX` about upright at rest (every
    link; edges inside)."""
    x = np.asarray(x, dtype=float)
    box = SUCCESS_BOX
    angles = np.abs(wrap_angle(x[..., 2::2])) <= box["angle"]
    rates = np.abs(x[..., 3::2]) <= box["angle_rate"]
    cart = (np.abs(x[..., 0]) <= box["cart"]) & (np.abs(x[..., 1]) <= box["cart_rate"])
    return cart & angles.all(axis=-1) & rates.all(axis=-1)


def criterion_scores(cases: list[Case], passed: ArrayLike) -> dict[str, float]:
    """Score of each criterion present in ``cases``: the fraction of its cases (noise: of its
    levels, a level passing when MORE than half of its repetitions pass) that pass."""
    passed = np.asarray(passed, dtype=bool)
    if len(passed) != len(cases):
        raise ConfigError(f"{len(passed)} verdicts for {len(cases)} cases")
    scores: dict[str, float] = {}
    for criterion in CRITERIA:
        idx = [i for i, c in enumerate(cases) if c.criterion == criterion]
        if not idx:
            continue
        if criterion in ("sensor_noise", "force_noise"):
            levels = sorted({cases[i].level for i in idx})
            ok = [
                2 * sum(passed[i] for i in idx if cases[i].level == lv)
                > sum(1 for i in idx if cases[i].level == lv)
                for lv in levels
            ]
            scores[criterion] = float(np.mean(ok))
        else:
            scores[criterion] = float(np.mean(passed[idx]))
    return scores


def level_scores(cases: list[Case], passed: ArrayLike, n_links: int = 2) -> dict[str, list[dict[str, Any]]]:
    """Per sweep of :func:`suite` (``criterion: parameter`` keys), the score at each level: the
    fraction of its repetitions that pass (the curves RealAIGym draws)."""
    passed = np.asarray(passed, dtype=bool)
    out: dict[str, list[dict[str, Any]]] = {}
    for sweep in suite(n_links):
        idx = [
            i
            for i, c in enumerate(cases)
            if c.criterion == sweep.criterion and c.parameter == sweep.parameter
        ]
        if not idx:
            continue
        levels = sorted({cases[i].level for i in idx})
        out[f"{sweep.criterion}: {sweep.parameter}"] = [
            {"level": lv, "score": float(np.mean([passed[i] for i in idx if cases[i].level == lv]))}
            for lv in levels
        ]
    return out


def robustness_score(scores: dict[str, float]) -> float:
    """The mean of the six criterion scores (a criterion left out of a reduced suite counts 0)."""
    return float(sum(scores.get(c, 0.0) for c in CRITERIA) / len(CRITERIA))


def performance_costs(task: str, t: ArrayLike, x: ArrayLike, u: ArrayLike, x0: ArrayLike) -> dict[str, float]:
    """The five costs of a nominal run sampled at the controller period: t (n,) s, x (n, 2N+2), u (n,) N.

    ``time``: swingup, the last time outside :data:`SUCCESS_BOX` (0 if never; ``t[-1]`` if still
    outside), s; balance, the band settling time (:func:`dipcontrol.sim.outcome.settling_bands`
    about upright, the latest of cart and angles), s. ``energy``: ``int |u x dot| dt``, J.
    ``force_cost``: ``int u^2 dt``, N^2 s. ``smoothness``: the std of the force increments, N.
    ``velocity_cost``: ``int (x dot^2 + sum_i theta_i dot^2) dt`` (SI units). Integrals
    by the trapezoid rule.
    """
    t, x, u = np.asarray(t, float), np.asarray(x, float), np.asarray(u, float)
    if task == "swingup":
        outside = ~in_success_box(x)
        time = 0.0 if not outside.any() else float(t[len(t) - 1 - np.argmax(outside[::-1])])
    else:
        xw = x.copy()
        xw[:, 2::2] = wrap_angle(xw[:, 2::2])
        up = np.zeros(x.shape[1])
        time = float(band_settling_times(t, xw, up, settling_bands(x0, up)).max())
    speed = np.sum(x[:, 1::2] ** 2, axis=1)
    return {
        "time": time,
        "energy": float(np.trapezoid(np.abs(u * x[:, 1]), t)),
        "force_cost": float(np.trapezoid(u**2, t)),
        "smoothness": float(np.std(np.diff(u))) if len(u) > 1 else 0.0,
        "velocity_cost": float(np.trapezoid(speed, t)),
    }


def performance_score(task: str, success: bool, costs: dict[str, float]) -> float:
    """``S = success (1 - (1/5) sum tanh(pi c_i / n_i))`` with :data:`NORMALISATIONS` [task]."""
    norm = NORMALISATIONS[task]
    penalty = sum(np.tanh(np.pi * costs[name] / norm[name]) for name in COSTS) / len(COSTS)
    return float(success) * float(1.0 - penalty)


def suite_table(n_links: int = 2) -> list[dict[str, Any]]:
    """:func:`suite` as rows (criterion, parameter, levels, repetitions, cases, seed rule)."""
    rows = []
    for s in suite(n_links):
        if s.scale == "relative":
            levels = f"x {s.low:g} to x {s.high:g} of nominal"
        elif s.scale == "profile":
            levels = f"profiles {s.low:g} to {s.high:g}"
        else:
            levels = f"{s.low:g} to {s.high:g} {s.unit}".strip()
        rows.append(
            {
                "criterion": s.criterion,
                "parameter": s.parameter,
                "levels": f"{s.n_levels}: {levels}",
                "repetitions": s.repetitions,
                "cases": s.n_levels * s.repetitions,
                "seed": seed_rule(n_links),
            }
        )
    return rows
