"""Swing-up benchmark: shortest T, force, plan solve time and start convergence, beside the anchors;
then the robustness levers (ten cases, exact simulators, and the 100-plant Monte Carlo through the
batch kernel), a small TVLQR weight search scored by the batch, and the other transfers.

The paper's plant (habib-ayankoso) from down-down, |x| <= 0.5 m (the plan keeps 5 cm and 10 % of
the force as margins unless a lever changes them). Every plan is tracked by TVLQR and simulated
(DOP853, saturated, on the track). Timings are wall-clock on this machine (noisy when the cores
are shared).
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from dipcontrol.analysis.swingup_robustness import (
    monte_carlo_swingup,
    robustness_cases,
    robustness_cases_batch,
)
from dipcontrol.planning.plan import PlanningError, plan_swingup

ANCHORS = [
    "zcartpole 0.16 (Opti + IPOPT, HS N=100, TVLQR): T 2.2/2.0/1.8/1.6 s at 20/19.9/34.4/80 N, "
    "45-84 s per plan",
    "plain Hermite-Simpson N=80, IPOPT, fixed T: 2.5 s at <= 20 N, 2.0 s at <= 80 N, 2.3-4.4 s per solve",
    "TVLQR on that 2.5 s plan: leaves the rail with masses +20 % or lengths +10 %, fails with J x 2",
]
OLD_Q = (20.0, 1.0, 50.0, 1.0, 50.0, 1.0)  # the first default TVLQR weight


def main() -> None:
    print("anchors:")
    for line in ANCHORS:
        print("  " + line)
    print("\nshortest swing-up (multi-start, 3 starts per mirror pair of windings, N = 50):")
    print(
        f"{'u_max':>6} {'T (s)':>7} {'max|u|':>7} {'max|x|':>7} {'solve (s)':>9} {'starts':>7} "
        f"{'solves':>6} {'closed loop':>12}"
    )
    shortest = {}
    for u_max in (20.0, 40.0):
        plan = plan_swingup(u_max=u_max, T=None, N=50, starts=3)
        shortest[u_max] = plan
        run = plan.simulate()
        st = plan.stats
        print(
            f"{u_max:6.0f} {plan.T:7.3f} {plan.max_abs_u:7.2f} {plan.max_abs_x:7.3f} "
            f"{st.solve_seconds:9.2f} {st.starts_converged:>3}/{st.starts_tried:<3} {st.solves:6d} "
            f"{run.status:>12}"
        )
    print("\none initial guess, one winding (0, 1), fixed T, N = 50 (best of 3):")
    for T in (2.5, 2.0, 1.6):
        best = min((_timed(T) for _ in range(3)), key=lambda r: r[0])
        print(f"  T = {T} s: {best[0]:.2f} s, converged {best[1]}")
    levers(shortest[20.0])
    transfers()


def levers(shortest) -> None:
    """Each robustness lever: the ten cases (exact) and 100 plants with +-5 % errors (batch)."""
    plans = {
        "shortest": shortest,
        "T 2.0": plan_swingup(T=2.0, N=50, starts=3),
        "T 2.2": plan_swingup(T=2.2, N=50, starts=3),
        "T 2.5, x_margin 0.15 m": plan_swingup(T=2.5, N=50, starts=3, x_margin=0.15),
        "T 2.5, u_margin 8 N": plan_swingup(T=2.5, N=50, starts=3, u_margin=8.0),
    }
    rows = [
        ("shortest", None, None, True),
        ("T 2.0", OLD_Q, 0.5, False),
        ("T 2.0", OLD_Q, 0.5, True),
        ("T 2.0", OLD_Q, 0.1, True),
        ("T 2.0", None, None, False),
        ("T 2.0", None, None, True),
        ("T 2.2", None, None, True),
        ("T 2.5, x_margin 0.15 m", None, None, True),
        ("T 2.5, u_margin 8 N", None, None, True),
    ]
    print(
        "\nrobustness levers (controller designed on the nominal plant; cases: DOP853 or the 200 Hz rig "
        "loop; Monte Carlo: 100 plants, +-5 %, batch RK4 1 ms; Q default diag(100, 1, 200, 1, 200, 1)):"
    )
    print(
        f"  {'plan':24s} {'T':>5} {'Q':>22} {'R':>4} {'noise case':>18} {'cases':>5} {'MC':>5} "
        f"{'worst|x|':>8} {'worst|u|':>8}  failing"
    )
    for name, Q, R, ekf in rows:
        plan = plans[name]
        ctrl = plan.controller(Q=Q, R=R)
        cases = robustness_cases(plan, ctrl, estimator=ekf)
        mc = monte_carlo_swingup(plan, ctrl, samples=100)
        worst_x = max(mc.worst_abs_x, *(c["max_abs_x"] for c in cases))
        worst_u = max(float(mc.peak_force.max()), *(c["max_abs_u"] for c in cases))
        fails = ", ".join(c["case"] for c in cases if not c["success"]) or "-"
        qtext = "default" if Q is None else "diag" + str(tuple(int(v) for v in Q)).replace(" ", "")
        print(
            f"  {name:24s} {plan.T:5.2f} {qtext:>22} {0.5 if R is None else R:4g} "
            f"{'EKF' if ekf else 'finite diff.':>18} {sum(c['success'] for c in cases):>2}/10 "
            f"{mc.success_rate:5.0%} {worst_x:8.3f} {worst_u:8.2f}  {fails}"
        )
    plan = plans["T 2.0"]
    print(
        "\nTVLQR weight search on the T = 2.0 s plan, scored by the batch (cases with finite-difference "
        "velocities in the noise case, 100 plants):"
    )
    scored = []
    clock = time.perf_counter()
    for qx, qth, R in itertools.product((20, 100, 400), (50, 200), (0.1, 0.5, 2.0)):
        Q = (qx, 1, qth, 1, qth, 1)
        ctrl = plan.controller(Q=Q, R=R, dt=0.01)
        cases = robustness_cases_batch(plan, ctrl, excursions=False)
        plant_cases = sum(c["success"] for c in cases if not c["case"].startswith("sensor"))
        scored.append((plant_cases, monte_carlo_swingup(plan, ctrl, samples=100).success_rate, Q, R))
    scored.sort(key=lambda r: (-r[0], -r[1]))
    print(
        f"  {len(scored)} weights in {time.perf_counter() - clock:.1f} s; best five (plant and rig cases "
        "of 9, Monte Carlo):"
    )
    for n, rate, Q, R in scored[:5]:
        print(f"    Q diag{Q} R {R}: {n}/9, {rate:.0%}")


def transfers() -> None:
    """The same planner for other starts and goals (20 N, 0.5 m)."""
    print("\nother transfers (|u| <= 20 N, |x| <= 0.5 m, shortest T, N = 40):")
    tilt = np.deg2rad(30.0)
    cases = [
        (
            "30 deg equal tilt at rest, through the bottom (windings (1, 1))",
            {"x0": [0, 0, tilt, 0, tilt, 0], "windings": (1, 1)},
        ),
        ("cart transfer 0.3 m while upright", {"x0": "upright", "x_goal": [0.3, 0, 0, 0, 0, 0]}),
        ("swing-down to down-down", {"x0": "upright", "x_goal": "down-down"}),
    ]
    for label, kw in cases:
        clock = time.perf_counter()
        plan = plan_swingup(u_max=20.0, x_max=0.5, N=40, starts=2, **kw)
        run = plan.simulate()
        print(
            f"  {label}: T = {plan.T:.3f} s, plan max|u| {plan.max_abs_u:.2f} N, max|x| "
            f"{plan.max_abs_x:.3f} m; closed loop {run.status}, max|u| {np.abs(run.u).max():.2f} N, max|x| "
            f"{np.abs(run.x[:, 0]).max():.3f} m ({time.perf_counter() - clock:.1f} s)"
        )


def _timed(T: float) -> tuple[float, bool]:
    clock = time.perf_counter()
    try:
        plan_swingup(T=T, N=50, starts=1, windings=(0, 1))
        ok = True
    except PlanningError:
        ok = False
    return time.perf_counter() - clock, ok


if __name__ == "__main__":
    main()
