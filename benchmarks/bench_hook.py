"""Benchmark: skyhook crossings (semi-active damper kernel) and the PSO of a skyhook's damping (issue 15).

One semi-active skyhook crossing of the paper's case (a conventional car whose only damper is the
controllable one), a batch of 100, and the PSO of c_sky, 100 particles x 100 iterations, comfort fitness.
Run: python benchmarks/bench_hook.py
"""

import time

from _timing import best

from vbikit import config, control, pso, simulate, tuning

TARGET = 2e-3  # s, issue 15: one skyhook crossing
COST = ("body_acceleration", "suspension_travel", "tire_deflection")


def main():
    s = config.loads('[vehicle]\nb_s = 0\nc_s = 0\n[controller]\nkind = "skyhook"\nc_sky = 4000\nc_min = 200\n'
                     'c_max = 6000\n')
    plan = config.build_plan(s, config.build_system(s), controlled=False)
    prof = config.build_road(s, plan)
    E = simulate.road_inputs(plan, prof)
    fb = config.build_controller(s).feedback(plan)
    t1 = best(lambda: simulate.simulate(plan, E, fb, store=False), n=20)
    E100 = simulate.road_inputs(plan, config.build_road(s, plan, seeds=list(range(100))), workers=2)
    t100 = best(lambda: simulate.simulate(plan, E100, fb, store=False), n=3)
    print(f"semi-active skyhook ({plan.nt} steps, dt {plan.dt:g} s, all outputs): one crossing {t1 * 1e3:.2f} ms, "
          f"100 crossings {t100 * 1e3:.0f} ms")
    print(f"  issue 15's target, one skyhook crossing under {TARGET * 1e3:g} ms: {t1 * 1e3:.2f} ms "
          f"({'met' if t1 < TARGET else 'NOT met'}; a loaded machine is slower)")
    p2 = config.build_plan(s, config.build_system(s))  # the step of `vbikit simulate` under a controller
    E2 = simulate.road_inputs(p2, prof)
    fb2 = config.build_controller(s).feedback(p2)
    t2 = best(lambda: simulate.simulate(p2, E2, fb2, store=False), n=20)
    t3 = best(lambda: simulate.simulate(p2, E2, fb2, store=False, outputs=COST), n=20)
    print(f"  at the controlled default step ({p2.nt} steps, dt {p2.dt:g} s): {t2 * 1e3:.2f} ms all outputs, "
          f"{t3 * 1e3:.2f} ms the 3 cost outputs")
    for fitness in ("H", "comfort"):
        prob = tuning.hook_problem(s, "skyhook", fitness=fitness)
        t0 = time.perf_counter()
        r = tuning.tune_hook(prob, pso.PSOOptions(particles=100, iterations=100), seed=0)
        print(f"PSO of c_sky, 100 x 100, {fitness} fitness: {time.perf_counter() - t0:.1f} s; c_sky = {r.theta[0]:.0f} "
              f"N s/m, ratios {', '.join(f'{x:.3f}' for x in r.ratios)}, feasible {r.feasible}")
    assert isinstance(control.Skyhook(), control.Hook)


if __name__ == "__main__":
    main()
