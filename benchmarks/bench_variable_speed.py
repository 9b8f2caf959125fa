"""Benchmark: a braking truck convoy beside the same convoy at constant speed (issue 24).

A convoy of 5 two-axle trucks (VBI-2D's truck, 20 m headway) on the paper's bridge, 5 modes, dt 1e-3 s,
class C road, passive and LQR (vehicle design, r = 1e-3): at a constant 25 m/s and braking at -2 m/s^2 from
25 m/s (the last truck leaves the span at about 12 m/s). The braking crossing is longer (more steps), so
the comparison that matters is per step: the one loop runs both, and a braking plan solves every step with
every vehicle coupled (its steps off the span depend on the speed: docs/model.md §23), which costs in
prepare, not in the loop. CPU time (``time.process_time``), best of 5 after a warm-up.
Run: python benchmarks/bench_variable_speed.py

Measured 2026-12-25 (2 cores, a helper's tests on the other core):

    convoy of 5 trucks      steps   prepare   passive (per step)    LQR (per step)
    constant 25 m/s         6,201   1.85 s    10.5 ms (1.69 us)     34.5 ms (5.56 us)
    braking -2 m/s^2        8,377   1.99 s    12.2 ms (1.45 us)     43.9 ms (5.24 us)

braking / constant per step: passive 0.86, LQR 0.94 (issue 24: within 10 %); the braking crossing takes
35 % more steps (it is slower on the span).
"""

from __future__ import annotations

import time

from _timing import best

from vbikit import bridge, control, motion, road, simulate, system, vehicle


def convoy(prof=None, n=5, headway=20.0):
    return [system.Placed(vehicle.Truck(), -i * headway, 25.0, motion=prof) for i in range(n)]


def main() -> None:
    beam = bridge.paper_beam()
    prof = motion.SpeedProfile(speed=25.0, acceleration=-2.0)
    E = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0])
    lqr = control.MultiLQR(design="vehicle", r=1e-3)
    rows = []
    for name, fleet in (("constant 25 m/s", convoy()), ("braking -2 m/s^2", convoy(prof))):
        s = system.coupled_system(beam, fleet=fleet, n_modes=5)
        t0 = time.process_time()
        plan = simulate.prepare(s, 1e-3)
        t_prep = time.process_time() - t0
        Ein = simulate.road_inputs(plan, E)
        fb = lqr.feedback(plan)
        t_pas = best(lambda: simulate.simulate(plan, Ein, None, store=False), 5, time.process_time)
        t_lqr = best(lambda: simulate.simulate(plan, Ein, fb, store=False), 5, time.process_time)
        rows.append((name, plan.nt, t_prep, t_pas, t_lqr))
    print("convoy of 5 trucks, paper bridge, 5 modes, dt 1e-3 s (CPU time, best of 5):")
    print(f"  {'':18s} {'steps':>7s} {'prepare':>9s} {'passive':>9s} {'per step':>9s} {'LQR':>9s} {'per step':>9s}")
    for name, nt, tp, ta, tl in rows:
        print(f"  {name:18s} {nt:7d} {tp:8.2f}s {ta * 1e3:7.1f}ms {ta / nt * 1e6:7.2f}us {tl * 1e3:7.1f}ms "
              f"{tl / nt * 1e6:7.2f}us")
    (_, n0, _, a0, l0), (_, n1, _, a1, l1) = rows
    print(f"  braking / constant per step: passive {a1 / n1 / (a0 / n0):.2f}, LQR {l1 / n1 / (l0 / n0):.2f}")


if __name__ == "__main__":
    main()
