"""Benchmark: one LQG crossing from onboard sensors (control.LQG, simulate/estimator.py; docs/model.md §21).

The paper's quarter car (5 modes, 20 m/s, class C, dt = 2.5e-4 s, 13,001 steps) under the default
LQG (body accelerometer and travel sensor, vehicle design, road-aware): the design (filter, gains,
discretisation and sensor rows on the plan), one crossing with all outputs and with the five the
controller results need (force RMS, peak and power), and the three of the fitness, against the full-state LQR crossing on the same plan; and the kernel alone.
Issue 15's target: one LQG crossing under 3 ms (printed against it); and the LQG through a real actuator.
Run: python benchmarks/bench_lqg.py
"""

import numpy as np
from _timing import best

from vbikit import bridge, control, road, simulate, system, vehicle
from vbikit.simulate.estimator import Estimator, ideal, run_estimator_actuated
from vbikit.simulate.kernels import Accumulators, OutputRows, Record, columns

OUTS = ("body_acceleration", "suspension_travel", "tire_deflection", "actuator_force", "suspension_velocity")
COST = OUTS[:3]  # the outputs of the paper's fitness (what tuning computes)
TARGET = 3e-3  # s, issue 15


def main():
    beam = bridge.paper_beam()
    sysm = system.coupled_system(beam, vehicle.QuarterCar(), 20.0, modes=bridge.modes(beam, 5))
    plan = simulate.prepare(sysm, 2.5e-4)
    E = simulate.road_inputs(plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0]))
    lqg = control.LQG()
    lqr = control.LQR(design="vehicle").feedback(plan)
    fb = lqg.feedback(plan)
    print(f"paper case: {plan.nt} steps of {plan.dt:g} s, {sysm.n_state} states; LQG: {lqg.describe()}")
    print(f"  design (filter, gains, discretisation, sensor rows): {best(lambda: lqg.feedback(plan)) * 1e3:.1f} ms")
    for label, outs in (("all outputs", None), ("5 outputs (with force and power)", OUTS), ("the 3 cost outputs", COST)):
        t_g = best(lambda: simulate.simulate(plan, E, fb, store=False, outputs=outs), n=20)
        t_r = best(lambda: simulate.simulate(plan, E, lqr, store=False, outputs=outs), n=20)
        print(f"  one crossing, statistics only, {label}: LQG {t_g * 1e3:.2f} ms, full-state LQR {t_r * 1e3:.2f} ms")
    t_g = best(lambda: simulate.simulate(plan, E, fb, store=False, outputs=COST), n=20)
    print(f"  issue 15's target, one LQG crossing (the 3 cost outputs) under {TARGET * 1e3:g} ms: {t_g * 1e3:.2f} ms "
          f"({'met' if t_g < TARGET else 'NOT met'}; a loaded machine is slower)")
    sel = tuple(plan.outputs.index(o) for o in OUTS)
    es = Estimator(Phi=fb.Phi, G0=fb.Gamma0, G1=fb.Gamma1, K=fb.K,
                   sensors=OutputRows(fb.C_y, fb.D_y, fb.d_y, fb.d_0y), scols=columns(fb.C_y),
                   noise=fb.noise(range(1), plan.nt), index=fb.index, C_f=fb.C_f, d_f=fb.d_f, limit=-1.0,
                   trace=np.zeros((0, 0, 0)))
    oy = plan.output_arrays(sel)
    cy = columns(oy.C)
    ny = len(sel)
    rec = Record(win=plan.on_bridge, store=np.full(ny, -1, dtype=np.int64), i_act=3, i_vel=4)
    acc = Accumulators(hist=np.empty((0, 1, plan.nt)), s_sum=np.zeros((2, ny, 1)), s_sq=np.zeros((2, ny, 1)),
                       s_min=np.zeros((2, ny, 1)), s_max=np.zeros((2, ny, 1)), s_neg=np.zeros((2, ny, 1), dtype=np.int64),
                       s_pow=np.zeros((2, 2, 1)), sat=np.zeros(1, dtype=np.int64), road_ok=np.zeros(1))
    Ec = np.ascontiguousarray(E)
    act0 = ideal(plan.nt)
    t_k = best(lambda: run_estimator_actuated(plan.steps, oy, cy, es, act0, rec, Ec, acc), n=20)
    t_n = best(lambda: fb.noise(range(1), plan.nt), n=20)
    print(f"  of which the kernel (5 outputs, statistics included) {t_k * 1e3:.2f} ms ({t_k / plan.nt * 1e9:.0f} ns "
          f"per step); drawing the sensor noise {t_n * 1e3:.2f} ms (the plan keeps it: not in the crossing)")
    act = control.Actuated(lqg, system.Actuator(bandwidth=100.0, sample_rate=1000.0, delay=1)).feedback(plan)
    t_a = best(lambda: simulate.simulate(plan, E, act, store=False, outputs=COST), n=20)
    print(f"  through a 100 Hz actuator sampled at 1 kHz with a one-sample delay (3 cost outputs): {t_a * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
