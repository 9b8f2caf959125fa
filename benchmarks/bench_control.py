"""Benchmark: LQR designs (LQR issue): frozen gains for one weight vector and for a batch of 100,
and one LQR crossing; the coupled designs by the secular equation (``care_family``, the default)
against the Hamiltonian route (``care``). Run: python benchmarks/bench_control.py
"""


import numpy as np
from _timing import best

from vbikit import config, control, simulate


def main():
    s = config.with_values(config.load(), {"controller.kind": "lqr"})
    plan = config.build_plan(s)
    prof = config.build_road(s, plan)
    r = prof.on_grid(plan.x_c[0], s.simulation.speed * plan.dt, plan.nt)
    W = 10 ** np.random.default_rng(0).uniform(5, 15, (100, 3))
    for design, schedule in [("coupled", "frozen"), ("coupled", "constant"), ("vehicle", "frozen")]:
        one = control.LQR(weights=W[0], design=design, schedule=schedule)
        many = control.LQR(weights=W, design=design, schedule=schedule)
        t1 = best(lambda: one.feedback(plan))
        t100 = best(lambda: many.feedback(plan, on_failure="flag"), n=2)
        fb = one.feedback(plan)
        ts = best(lambda: simulate.simulate(plan, r, fb, store=False))
        print(f"{design:8s} {schedule:8s} ({len(one.positions(plan)) + 1} designs per weight vector): "
              f"design 1 {t1 * 1e3:.1f} ms, design 100 {t100 * 1e3:.0f} ms, one LQR crossing {ts * 1e3:.2f} ms "
              f"(dt {plan.dt:g} s)")
    # one swarm's frozen coupled designs: 100 weight vectors x 17 positions, plus the rigid road
    x = np.r_[control.LQR().positions(plan), -1.0]
    cache = {}
    for method in ("auto", "hamiltonian"):
        t = best(lambda: control.design_gains(plan.system, W, x, on_failure="flag", method=method, cache=cache), n=3)
        print(f"100 x {x.size} designs, method {method:11s}: {t * 1e3:.1f} ms ({t / (100 * x.size) * 1e6:.1f} us "
              f"per design, 2 threads)")


if __name__ == "__main__":
    main()
