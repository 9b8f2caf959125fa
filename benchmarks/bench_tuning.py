"""Benchmark: the paper's PSO run (100 particles x 100 iterations) on the paper's case.

Times the full run for each schedule/design, the batched evaluation of one
swarm against particle-by-particle evaluation with the same code, and the
accuracy of the default dt at the optimum (RMS ratios against dt/4).
Run: python benchmarks/bench_tuning.py [--quick]
"""

import sys
import time
from dataclasses import replace

import numpy as np

from vbikit import config, tuning


def main(quick=False):
    s = config.load()
    P, I = (20, 10) if quick else (100, 100)
    rows = []
    for design, schedule in [("coupled", "frozen"), ("coupled", "constant"), ("vehicle", "frozen")]:
        prob = tuning.tuning_problem(s, design=design, schedule=schedule)
        tuning.evaluate(prob, np.full((2, 3), 1e10))  # warm-up (numba, caches)
        opts = replace(tuning.pso_options(s), particles=P, iterations=I)
        t0 = time.perf_counter()
        tr = tuning.tune(prob, opts, seed=0)
        wall = time.perf_counter() - t0
        # batched vs one-by-one evaluation of one swarm
        X = 10 ** np.random.default_rng(1).uniform(5, 15, (P, 3))
        t0 = time.perf_counter()
        ev = tuning.evaluate(prob, X)
        t_batch = time.perf_counter() - t0
        t0 = time.perf_counter()
        single = np.array([tuning.evaluate(prob, X[i])["H"][0] for i in range(P)])
        t_single = time.perf_counter() - t0
        agree = np.nanmax(np.abs(single - ev["H"]) / np.abs(ev["H"]))
        # accuracy of the default dt at the optimum
        s4 = config.with_values(s, {"simulation.dt": prob.plan.dt / 4})
        prob4 = tuning.tuning_problem(s4, design=design, schedule=schedule)
        r1 = tuning.evaluate(prob, tr.theta)["ratios"][0]
        r4 = tuning.evaluate(prob4, tr.theta)["ratios"][0]
        rows.append((design, schedule, wall, tr.H, tr.theta, t_batch, t_single, agree, np.max(np.abs(r1 / r4 - 1))))
    print(f"PSO {P} particles x {I} iterations, paper case (class C, 20 m/s, 5 modes, dt {prob.plan.dt:g} s)")
    for d, sc, wall, H, th, tb, ts, ag, acc in rows:
        print(f"  {d:8s} {sc:8s}: {wall:6.2f} s wall, H = {H:.5f}, theta = ({', '.join(f'{x:.3g}' for x in th)})")
        print(f"      one swarm: batched {tb * 1e3:.0f} ms, one by one {ts * 1e3:.0f} ms (x{ts / tb:.1f}); "
              f"max rel. diff {ag:.1e}; M/P at the optimum vs dt/4: {acc:.1e}")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
