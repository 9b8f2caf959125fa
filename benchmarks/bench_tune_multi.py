"""Benchmark: the half car's multi-input LQR PSO (issue 15: 100 particles x 100 iterations, frozen coupled
design, target < 20 s on this 2-core machine).

The paper's bridge (5 modes), the half car of docs/model.md §17 at 20 m/s on class C (seed 0), one
actuator per axle, road-aware reading, coupled design, frozen schedule (17 positions + the rigid
road: 18 Riccati designs of 18 states per weight vector), four per-kind weights. Each iteration is
one batched design of the swarm (Hamiltonian starts, the default) and one batched crossing
(simulate/lanes_feedback.py). Prints the wall time of the run, per iteration the time in the
designs and in the crossings, the Newton-Kleinman steps and how the designs started, and the first
iterations again with each particle's designs warm-started from its previous iteration's.

Run: python benchmarks/bench_tune_multi.py [--iterations N] (default 10: the 100 x 100 time is
extrapolated from them; --iterations 100 runs the whole PSO).
"""

import sys
import time
from dataclasses import replace

import numpy as np

from vbikit import config, tuning

SCENARIO = {"vehicle": {"model": "half-car"}, "controller": {"kind": "lqr"}, "road": {"class": "C", "seed": 0},
            "simulation": {"speed": 20.0}}


def _instrument(log):
    """Time the designs and the crossings of every evaluation (wrapping tuning's module functions)."""
    design, crossing = tuning._multi_feedback, tuning.simulate

    def timed_design(problem, W, S):
        t0 = time.perf_counter()
        fb, info = design(problem, W, S)
        log.append(("design", time.perf_counter() - t0, info))
        return fb, info

    def timed_crossing(*a, **k):
        t0 = time.perf_counter()
        r = crossing(*a, **k)
        log.append(("crossing", time.perf_counter() - t0, None))
        return r

    tuning._multi_feedback, tuning.simulate = timed_design, timed_crossing
    return lambda: setattr(tuning, "_multi_feedback", design) or setattr(tuning, "simulate", crossing)


def run(problem, opts, log, label):
    log.clear()
    t0 = time.perf_counter()
    res = tuning.tune_multi(problem, opts, seed=0)
    wall = time.perf_counter() - t0
    it = [e for e in log if e[0] == "design"][:opts.iterations]
    cr = [e for e in log if e[0] == "crossing"][:opts.iterations]
    d = np.array([e[1] for e in it])
    c = np.array([e[1] for e in cr])
    print(f"{label}: {opts.particles} x {opts.iterations} in {wall:.1f} s; H = {res.H:.4f} "
          f"({'feasible' if res.feasible else 'infeasible'})")
    print(f"  per iteration: designs {d[0]:.2f} s first, then median {np.median(d[1:]):.2f} s; crossings median "
          f"{np.median(c):.2f} s")
    steps = [np.bincount(e[2].iterations.ravel(), minlength=8)[:8].tolist() for e in it[1:]]
    routes = [dict(zip(*np.unique(e[2].route, return_counts=True))) for e in it]
    print(f"  Newton steps (count per number of steps, iterations 2..): {steps[0]} ... {steps[-1]}")
    print(f"  starts: first iteration {routes[0]}, last {routes[-1]}")
    return wall, d, c


def main(iterations=10):
    s = config.from_dict({**SCENARIO, "pso": {"particles": 100, "iterations": iterations}})
    problem = tuning.multi_problem(s)
    tuning.evaluate_multi(problem, np.tile(problem.start, (2, 1)))  # numba compilation, caches
    opts = tuning.pso_options(s)
    log = []
    restore = _instrument(log)
    try:
        wall, d, c = run(problem, opts, log, "Hamiltonian starts (the default)")
        per = (d[1:].mean() + c[1:].mean())
        print(f"  100 x 100 {'measured' if iterations >= 100 else 'extrapolated'}: "
              f"{wall if iterations >= 100 else d[0] + c[0] + 99 * per:.0f} s "
              f"(target < 20 s; machine shared with other jobs: load {open('/proc/loadavg').read().split()[0]})")
        warm = replace(problem, warm=True, starts={})
        run(warm, replace(opts, iterations=min(iterations, 5)), log, "warm starts (each particle's previous design)")
    finally:
        restore()


if __name__ == "__main__":
    n = int(sys.argv[sys.argv.index("--iterations") + 1]) if "--iterations" in sys.argv else 10
    main(n)
