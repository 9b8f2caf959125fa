"""Benchmark: one swarm iteration of the weight tuning per controller and fitness (issue 15, Deliver 5).

The paper's quarter car (class C, 20 m/s, its controlled step): the evaluation of 100 weight vectors
(one PSO iteration) with the LQR or the LQG in the loop, fitness H or comfort; for the LQG the
parts: its designs (100 Riccati solutions, one Kalman filter, the compensator checks), the sensor
noise and the batched estimator kernel. Then a whole PSO, 100 x 100, of the LQG with the comfort
fitness.
Run: python benchmarks/bench_tune_fitness.py [--pso]
"""

import sys
import time

import numpy as np
from _timing import best

from vbikit import config, pso, simulate, tuning


def main():
    s = config.load()
    X = 10 ** np.random.default_rng(3).uniform(5, 15, (100, 3))
    for controller in ("lqr", "lqg"):
        for fitness in ("H", "comfort"):
            prob = tuning.tuning_problem(s, fitness=fitness, controller=controller)
            t = best(lambda: tuning.evaluate(prob, X), n=3)
            print(f"{controller} {fitness:7s}: 100 weight vectors ({prob.plan.nt} steps) {t * 1e3:.0f} ms")
    prob = tuning.tuning_problem(s, controller="lqg")
    t_fb = best(lambda: tuning._lqg_feedback(prob, X), n=3)
    fb, _ = tuning._lqg_feedback(prob, X)
    t_noise = best(lambda: fb.noise(range(100), prob.plan.nt), n=3)
    E = np.tile(prob.road_inputs, (1, 1, 100))
    t_sim = best(lambda: simulate.simulate(prob.plan, E, fb, store=False, outputs=tuning.RATIO_KEYS), n=3)
    print(f"  lqg parts: designs and feedback {t_fb * 1e3:.0f} ms, sensor noise {t_noise * 1e3:.0f} ms, "
          f"batched estimator crossings (noise included) {t_sim * 1e3:.0f} ms")
    if "--pso" in sys.argv:
        prob = tuning.tuning_problem(s, fitness="comfort", controller="lqg")
        t0 = time.perf_counter()
        r = tuning.tune(prob, pso.PSOOptions(particles=100, iterations=100), seed=0)
        print(f"PSO of the LQG's weights, 100 x 100, comfort: {time.perf_counter() - t0:.1f} s; theta = "
              f"{', '.join(f'{x:.3g}' for x in r.theta)}, ratios {', '.join(f'{x:.3f}' for x in r.ratios)}, "
              f"feasible {r.feasible}")


if __name__ == "__main__":
    main()
