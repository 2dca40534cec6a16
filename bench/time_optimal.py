"""Benchmark table of the time-optimal Lift bound (wallmo.system.studies.time_optimal): toppra against
numerical integration, grid convergence and conditions.  Needs toppra (the test extra).

    python bench/time_optimal.py
"""
from __future__ import annotations

import numpy as np

from wallmo.system.studies.time_optimal import FRICTION_MODES, guard_segment_end, lift_time_optimal, limiting_joints, max_velocity_curve, safe_lift_time_optimal


def main() -> None:
    import time
    names = ("tau1", "tau2", "tau3")
    print("Time-optimal Lift, 0.3 m straight up from q0 = LIFT_Q0, from rest, end velocity free,")
    print("|tau| <= tau_max = (1000 N.m, 3600 N, 412 N.m), viscous friction k_f qd.\n")
    print(f"{'m3 [kg]':>8} {'toppra [s]':>12} {'integration [s]':>16} {'rel diff':>10} "
          f"{'sd_end [m/s]':>13} {'min MVC [m/s]':>14}  limiting")
    for m3 in (40.0, 90.0, 130.0):
        t0 = time.perf_counter()
        t_tp = lift_time_optimal(m3, method="toppra")
        dt_tp = time.perf_counter() - t0
        t_in = lift_time_optimal(m3, method="integration")
        rows = limiting_joints(m3, n=21)
        active = sorted({names[r[4]] for r in rows})
        tau = np.array([r[3] for r in rows])
        mvc = min(max_velocity_curve(s, m3, sd_hi=1e4) for s in np.linspace(0.0, 0.3, 13))
        print(f"{m3:8.0f} {t_tp:12.6f} {t_in:16.6f} {(t_tp - t_in) / t_in:10.1e} "
              f"{rows[-1][2]:13.4f} {mvc:14.1f}  {', '.join(active)} "
              f"at its limit all along; |tau| max = {np.abs(tau).max(axis=0).round(1).tolist()}"
              f"  (toppra {dt_tp:.2f} s)")
    print("\nGrid convergence, toppra 90 kg (collocation, uniform grid of N intervals):")
    t_ref = lift_time_optimal(90.0, method="integration")
    line = []
    for n in (50, 100, 200, 500, 1000, 2000, 4000):
        t = lift_time_optimal(90.0, grid=n)
        line.append(f"N={n}: {t:.7f} ({(t - t_ref) / t_ref:+.1e})")
    print("  " + "; ".join(line))
    print(f"  integration (adaptive DOP853, rtol 1e-10): {t_ref:.7f}")
    print("\nConditions, 90 kg (toppra N=2000 | integration):")
    for fr in FRICTION_MODES:
        for sd_end, label in ((None, "end free"), (0.0, "end at rest")):
            a = lift_time_optimal(90.0, friction=fr, sd_end=sd_end)
            b = lift_time_optimal(90.0, method="integration", friction=fr, sd_end=sd_end)
            print(f"  friction={fr:9s} {label:12s} {a:.6f} | {b:.6f}")

    print(f"\nSafe bound: at rest at the end of the joint-limit guard's segment (s = "
          f"{guard_segment_end():.6f} m), timed at 0.3 m (toppra N=2000 | integration | end free):")
    for m3 in (40.0, 60.0, 90.0, 110.0, 130.0):
        a = safe_lift_time_optimal(m3)
        b = safe_lift_time_optimal(m3, method="integration")
        print(f"  {m3:5.0f} kg  {a:.7f} | {b:.7f} ({a - b:+.1e} s) | "
              f"{lift_time_optimal(m3, method='integration'):.7f}")


if __name__ == "__main__":
    main()
