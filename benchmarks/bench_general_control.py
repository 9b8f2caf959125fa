"""Benchmark: hook laws and real actuators on a half car (general plans: the one loop, simulate/loop.py; issue 15).

One crossing and a batch of 100 of the default half car (c_s = 300 N s/m per axle) on the paper's
bridge, class C at 20 m/s: passive, the semi-active skyhook at both axles, the multi-input LQR
(vehicle-only, constant) with the ideal actuator and through a 100 Hz actuator per axle sampled at
1 kHz with a one-sample delay.
Run: python benchmarks/bench_general_control.py
"""

from dataclasses import replace

from _timing import best

from vbikit import bridge, control, road, simulate, system, vehicle


def main():
    beam = bridge.paper_beam()
    s = system.coupled_system(beam, vehicle.HalfCar(c_s=300.0), 20.0, modes=bridge.modes(beam, 5))
    plan = simulate.prepare(s, 5e-4)
    one = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0])
    many = road.harmonic_profiles(road.RoadSpec("C"), seeds=list(range(100)))
    lqr = control.MultiLQR(weights=(1e8, 1e8, 1e10, 1e12), design="vehicle", schedule="constant").feedback(plan)
    cases = {"passive": None,
             "semi-active skyhook": control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0).feedback(plan),
             "LQR, ideal actuator": lqr,
             "LQR, 100 Hz actuator at 1 kHz, delay 1": replace(lqr, actuator=system.Actuator(
                 bandwidth=100.0, sample_rate=1000.0, delay=1))}
    for name, fb in cases.items():
        t1 = best(lambda: simulate.simulate(plan, one, fb, store=False), n=5)
        t100 = best(lambda: simulate.simulate(plan, many, fb, store=False), n=2)
        rms = simulate.simulate(plan, one, fb, store=False).rms()["body_acceleration"][0]
        print(f"half car {name} ({plan.nt} steps): one crossing {t1 * 1e3:.1f} ms, 100 crossings "
              f"{t100 * 1e3:.0f} ms; body acceleration {rms:.3f} m/s^2")


if __name__ == "__main__":
    main()
