"""Swing-up benchmark: shortest T, force, plan solve time and start convergence, beside the anchors.

The paper's plant (habib-ayankoso) from down-down, |x| <= 0.5 m (the plan keeps 5 cm and 10 % of
the force as margins). Every plan is then tracked by TVLQR and simulated (DOP853, saturated, on
the track); the ten robustness cases run on a T = 2.0 s plan. Timings are wall-clock on this
machine (noisy when the cores are shared).
"""

from __future__ import annotations

import time

from dipcontrol.planning import plan_swingup
from dipcontrol.swingup import robustness_cases

ANCHORS = [
    "zcartpole 0.16 (Opti + IPOPT, HS N=100, TVLQR): T 2.2/2.0/1.8/1.6 s at 20/19.9/34.4/80 N, "
    "45-84 s per plan",
    "plain Hermite-Simpson N=80, IPOPT, fixed T: 2.5 s at <= 20 N, 2.0 s at <= 80 N, 2.3-4.4 s per solve",
    "TVLQR on that 2.5 s plan: leaves the rail with masses +20 % or lengths +10 %, fails with J x 2",
]


def main() -> None:
    print("anchors:")
    for line in ANCHORS:
        print("  " + line)
    print("\nshortest swing-up (multi-start, 3 starts per mirror pair of windings, N = 50):")
    print(f"{'u_max':>6} {'T (s)':>7} {'max|u|':>7} {'max|x|':>7} {'solve (s)':>9} {'starts':>7} "
          f"{'solves':>6} {'closed loop':>12}")
    for u_max in (20.0, 40.0):
        plan = plan_swingup(u_max=u_max, T=None, N=50, starts=3)
        run = plan.simulate()
        st = plan.stats
        print(f"{u_max:6.0f} {plan.T:7.3f} {plan.max_abs_u:7.2f} {plan.max_abs_x:7.3f} "
              f"{st.solve_seconds:9.2f} {st.starts_converged:>3}/{st.starts_tried:<3} {st.solves:6d} "
              f"{run.status:>12}")
    print("\none initial guess, one winding (0, 1), fixed T, N = 50 (best of 3):")
    for T in (2.5, 2.0, 1.6):
        best = min((_timed(T) for _ in range(3)), key=lambda r: r[0])
        print(f"  T = {T} s: {best[0]:.2f} s, converged {best[1]}")
    plan = plan_swingup(T=2.0, N=50, starts=3)
    print(f"\nrobustness, T = {plan.T} s plan (TVLQR defaults), controller designed on the nominal plant:")
    rows = robustness_cases(plan)
    for r in rows:
        print(f"  {r['case']:30s} {r['status']:12s} max|u| {r['max_abs_u']:6.2f} N  "
              f"max|x| {r['max_abs_x']:.3f} m")
    print(f"  {sum(r['success'] for r in rows)} of {len(rows)} cases swing up and stay on the rail")


def _timed(T: float) -> tuple[float, bool]:
    from dipcontrol.planning import PlanningError

    clock = time.perf_counter()
    try:
        plan_swingup(T=T, N=50, starts=1, windings=(0, 1))
        ok = True
    except PlanningError:
        ok = False
    return time.perf_counter() - clock, ok


if __name__ == "__main__":
    main()
