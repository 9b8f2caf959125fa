"""Benchmark: one LQG crossing of a half car on a general plan (control.LQG, the one loop, simulate/loop.py;
docs/model.md §21, "Several actuators").

The paper's bridge (5 modes, 20 m/s, class C, dt = 5e-4 s), the default half car under the LQG from its
body vertical and pitch accelerometers and both travel sensors (vehicle design, road-aware): the design
(filter, multi-input gains, discretisation, dense sensor rows on the plan), one crossing with the three
outputs of a fitness and with all outputs, against the full-state MultiLQR crossing on the same plan; and
with lift-off allowed.
Run: python benchmarks/bench_lqg_general.py
"""

from _timing import best

from vbikit import bridge, control, road, simulate, system, vehicle

SENS = ("body_acceleration", "pitch_acceleration", "suspension_travel")
COST = ("body_acceleration", "suspension_travel_1", "tire_deflection_1")


def main():
    beam = bridge.paper_beam()
    sysm = system.coupled_system(beam, vehicle.HalfCar(), 20.0, modes=bridge.modes(beam, 5))
    plan = simulate.prepare(sysm, 5e-4)
    E = simulate.road_inputs(plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0]))
    lqg = control.LQG(sensors=SENS, design="vehicle")
    fb = lqg.feedback(plan)
    lqr = control.MultiLQR(design="vehicle", schedule="constant").feedback(plan)
    print(f"half car: {plan.nt} steps of {plan.dt:g} s, {sysm.n_state} states; {lqg.describe()}; "
          f"{len(fb.sensors)} sensor rows, {fb.Phi.shape[0]} filter states")
    print(f"  design (filter, gains, discretisation, sensor rows): {best(lambda: lqg.feedback(plan), n=5) * 1e3:.1f} ms")
    for label, outs in (("the 3 cost outputs", COST), ("all outputs", None)):
        t_g = best(lambda: simulate.simulate(plan, E, fb, store=False, outputs=outs), n=10)
        t_r = best(lambda: simulate.simulate(plan, E, lqr, store=False, outputs=outs), n=10)
        print(f"  one crossing, statistics only, {label}: LQG {t_g * 1e3:.2f} ms ({t_g / plan.nt * 1e6:.2f} us per "
              f"step), full-state MultiLQR {t_r * 1e3:.2f} ms")
    pl = simulate.prepare(sysm, 5e-4, lift_off=True)
    fl = lqg.feedback(pl)
    t_l = best(lambda: simulate.simulate(pl, E, fl, store=False, outputs=COST), n=10)
    print(f"  with lift-off allowed (no wheel flies on class C), the 3 cost outputs: {t_l * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
