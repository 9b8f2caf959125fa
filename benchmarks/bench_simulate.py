"""Benchmark: passive crossings of the paper's case (simulation issue).

One crossing after warm-up, a batch of 1,000 road seeds, and how the cost
grows with the number of modes (5, 10, 20, 40) and the batch size
(1, 10, 100, 1,000). Run: python benchmarks/bench_simulate.py
"""

import time

import numpy as np
from _timing import best

from vbikit import config, simulate


def main():
    s = config.load()
    t0 = time.perf_counter()
    system = config.build_system(s)
    t_sys = time.perf_counter() - t0
    plan = config.build_plan(s, system)
    t_prep = best(lambda: config.build_plan(s, system))
    prof1 = config.build_road(s, plan)
    road1 = prof1.on_grid(plan.x_c[0], s.simulation.speed * plan.dt, plan.nt)
    print(f"paper case: {plan.nt} steps of {plan.dt:g} s, {system.n_state} states")
    print(f"  modes + coupled system: {t_sys * 1e3:.1f} ms; prepare (discretise the crossing): {t_prep * 1e3:.1f} ms")
    print(f"  one crossing, all outputs stored: {best(lambda: simulate.simulate(plan, road1)) * 1e3:.2f} ms")
    print(f"  one crossing, statistics only:    {best(lambda: simulate.simulate(plan, road1, store=False)) * 1e3:.2f} ms")
    seeds = list(range(1000))
    prof = config.build_road(s, plan, seeds=seeds)
    t_all = best(lambda: simulate.simulate(plan, prof, store=False), n=3)
    r = prof.on_grid(plan.x_c[0], s.simulation.speed * plan.dt, plan.nt, workers=2)
    t_sim = best(lambda: simulate.simulate(plan, r, store=False), n=3)
    print(f"  1,000 crossings (1,000 road seeds): {t_all:.3f} s with road synthesis, simulation alone {t_sim:.3f} s "
          f"({t_sim / (1000 * plan.nt) * 1e9:.1f} ns per case and step)")
    print("  batch size scaling (statistics only):")
    for B in (1, 10, 100, 1000):
        t = best(lambda: simulate.simulate(plan, (r[0][:B], r[1][:B]), store=False), n=3)
        print(f"    B = {B:5d}: {t * 1e3:8.2f} ms  ({t / (B * plan.nt) * 1e9:7.1f} ns per case and step)")
    print("  number of modes (batch of 100, statistics only):")
    for N in (5, 10, 20, 40):
        sN = config.with_values(s, {"bridge.n_modes": N})
        sysN = config.build_system(sN)
        dtN = min(plan.dt, 1.0 / (simulate.MIN_STEPS_PER_PERIOD * simulate.highest_frequency(sysN, s.road.n_max)))
        dtN = plan.dt / 2 ** int(np.ceil(np.log2(plan.dt / dtN)))  # keep the grid nested (dt / 2^k)
        t0 = time.perf_counter()
        pN = simulate.prepare(sysN, dtN)
        tp = time.perf_counter() - t0
        rN = prof.on_grid(pN.x_c[0], s.simulation.speed * pN.dt, pN.nt)
        t = best(lambda: simulate.simulate(pN, (rN[0][:100], rN[1][:100]), store=False), n=2)
        print(f"    N = {N:2d} ({pN.system.n_state:3d} states, dt {pN.dt:g}): prepare {tp:.2f} s, simulate {t * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
