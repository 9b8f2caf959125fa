"""Benchmark: LQR with several actuators (``control.MultiLQR``, ``control.multi_design_gains``) on the
paper's bridge (5 modes) at 20 m/s: the half car (2 actuators, 22 coupled states + 2 road states), a
3-axle truck and the tractor-trailer (5 actuators; these two with an actuator-force weight r, since
their accelerations do not weigh every combination of the actuator forces). Frozen-schedule designs, Hamiltonian start against
the neighbouring position's warm start, a batch of 100 weight vectors (one swarm iteration), and one
closed-loop crossing on class C against passive; the wheelbase preview designs on the rigid road and in
the time loop of the coupled crossing.
Run: python benchmarks/bench_mimo.py
"""

import dataclasses

import numpy as np
from _timing import best

from vbikit import bridge, control, road, simulate, system, vehicle


def main():
    beam = bridge.paper_beam()
    prof = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0])
    half = system.coupled_system(beam, vehicle.HalfCar(), 20.0, n_modes=5)
    x50 = np.r_[np.linspace(0.0, beam.length, 50), -5.0]
    w = (1e8, 2e8, 1e10, 1e12)
    for warm in (False, True):
        cache = {}
        g = control.multi_design_gains(half, w, x50, warm=warm, cache=cache)
        t = best(lambda: control.multi_design_gains(half, w, x50, warm=warm, cache=cache), n=3)
        t_new = best(lambda: control.multi_design_gains(half, w, x50, warm=warm), n=3)
        print(f"half car, frozen schedule on 50 positions + rigid road ({'warm' if warm else 'Hamiltonian'} starts): "
              f"{t * 1e3:.0f} ms with the design models cached, {t_new * 1e3:.0f} ms from scratch; "
              f"Newton steps {np.bincount(g.iterations.ravel()).tolist()}, "
              f"largest residual {g.residual.max():.1e}")
    rng = np.random.default_rng(0)
    W = 10 ** rng.uniform([7, 7, 9, 11], [9, 9, 12, 14], size=(100, 4))
    x18 = np.r_[np.linspace(0.0, beam.length, control.DEFAULT_GRID), -5.0]
    cache = {}
    control.multi_design_gains(half, W[:1], x18, cache=cache)
    t = best(lambda: control.multi_design_gains(half, W, x18, cache=cache), n=2)
    print(f"half car, 100 weight vectors x {x18.size} positions (one swarm iteration): {t:.2f} s "
          f"({t / W.shape[0] / x18.size * 1e3:.2f} ms per design)")

    plan = simulate.prepare(half, 2.5e-4)
    lqr = control.LQR(weights=(1e8, 1e10, 1e12))
    fb = lqr.feedback(plan)
    simulate.simulate(plan, prof, fb)
    t_fb = best(lambda: lqr.feedback(plan), n=3)
    t_sim = best(lambda: simulate.simulate(plan, prof, fb), n=3)
    pas = simulate.simulate(plan, prof).rms()
    act = simulate.simulate(plan, prof, fb).rms()
    print(f"half car crossing, class C, dt 2.5e-4 s ({plan.nt} steps): feedback design {t_fb * 1e3:.0f} ms, "
          f"closed-loop crossing {t_sim * 1e3:.0f} ms; body acceleration RMS {pas['body_acceleration'][0]:.3f} -> "
          f"{act['body_acceleration'][0]:.3f} m/s^2, pitch {pas['pitch_acceleration'][0]:.3f} -> "
          f"{act['pitch_acceleration'][0]:.3f} rad/s^2")

    for name, v in (("truck, 3 axles", vehicle.Truck(axles=(2.5, -1.5, -2.9), m_u=900.0, k_s=6e6, c_s=1e4, b_s=0.0, k_u=1.75e6, c_u=0.0)),
                    ("tractor-trailer, 5 axles", vehicle.TractorTrailer())):
        s = system.coupled_system(beam, v, 20.0, n_modes=5)
        p = simulate.prepare(s, 2.5e-4)
        # more actuators than weighted accelerations (bounce and pitch of each body): r > 0 is needed
        c = control.LQR(weights=(1e8, 1e10, 1e12), r=1e-2)
        fb, info = c.feedback_with_info(p)
        simulate.simulate(p, prof, fb)
        t_fb = best(lambda c=c, p=p: c.feedback(p), n=2)
        t_sim = best(lambda p=p, fb=fb: simulate.simulate(p, prof, fb), n=2)
        pas = simulate.simulate(p, prof).rms()
        act = simulate.simulate(p, prof, fb).rms()
        print(f"{name}: {fb.K.shape[2]} actuators, {s.n_state} states; design {t_fb * 1e3:.0f} ms "
              f"(largest residual {info.residual.max():.1e}, slowest pole {info.max_real.max():.2e} 1/s), "
              f"crossing {t_sim * 1e3:.0f} ms; body acceleration RMS "
              f"{pas['body_acceleration' if 'body_acceleration' in pas else 'body_acceleration_1'][0]:.3f} -> "
              f"{act['body_acceleration' if 'body_acceleration' in act else 'body_acceleration_1'][0]:.3f} m/s^2, "
              f"actuator force RMS {max(v[0] for k, v in act.items() if k.startswith('actuator_force')) / 1e3:.1f} kN "
              "(largest)")

    preview(half)
    preview_coupled(half, plan)


def preview_coupled(half, plan):
    """Wheelbase preview in the time loop of the coupled crossing (the half car on the paper's bridge,
    class C, 4 seeds, on-bridge window): each preview design against the road-aware vehicle design
    without preview (same weights), the coupled frozen design and passive; the crossing's time."""
    names, kinds = control.cost_outputs(half)
    w = np.array((1e8, 1.96e8, 1e10, 1e12))
    wy = w[kinds] / w[0]
    prof = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0, 1, 2, 3])
    designs = {"passive": None,
               "road-aware, coupled frozen": control.MultiLQR(weights=w).feedback(plan),
               "road-aware, vehicle (no preview)": control.MultiLQR(weights=w, design="vehicle").feedback(plan)}
    for method, orders in (("chain", (4, 8, 16, 32, 64)), ("pade", (2, 4))):
        for p in orders:
            designs[f"{method} {p}"] = control.MultiLQR(weights=w, design="vehicle", preview=p,
                                                        preview_method=method).feedback(plan)
    fb16 = designs["chain 16"]
    rest = np.zeros_like(fb16.S_f)
    rest[:, 0] = 1.0  # the chain at rest on r_1(0)
    designs["chain 16, started at rest"] = dataclasses.replace(fb16, S_f=rest)
    rows = {}
    for k, fb in designs.items():
        r = simulate.simulate(plan, prof, fb, store=False).rms()
        J = sum(wy[i] * r[n] ** 2 for i, n in enumerate(names))
        F = np.max([r[a] for a in r if a.startswith("actuator_force")], axis=0) if fb is not None else np.zeros(4)
        rows[k] = np.array([r["body_acceleration"].mean(), r["pitch_acceleration"].mean(), J.mean(), F.mean()])
    base = rows["road-aware, vehicle (no preview)"]
    print("wheelbase preview in the coupled crossing, half car on the paper's bridge, class C, 4 seeds, on the "
          "bridge (mean; change vs the vehicle design without preview):")
    for k, m in rows.items():
        d = 100 * (m / base - 1)
        print(f"  {k:34s} body {m[0]:.3f} m/s^2 ({d[0]:+.1f} %), pitch {m[1]:.3f} rad/s^2 ({d[1]:+.1f} %), "
              f"cost {m[2]:.3f} ({d[2]:+.1f} %), largest actuator {m[3]:.0f} N RMS")
    one = simulate._road_inputs_general(plan, road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0]))
    for k in ("road-aware, vehicle (no preview)", "chain 16", "chain 64", "pade 4"):
        t = best(lambda k=k: simulate.simulate(plan, one, designs[k], store=False), n=5)
        print(f"  one crossing ({plan.nt} steps, statistics only, the road read once), {k}: {t * 1e3:.1f} ms")


def preview(half):
    """Wheelbase preview on the rigid road (class C, 4 seeds, 400 m each): the design cost and the body
    and pitch acceleration RMS of each preview design against the road-aware design without preview."""
    names, kinds = control.cost_outputs(half)
    w = np.array((1e8, 1.96e8, 1e10, 1e12))
    wy = w[kinds] / w[0]
    g = control.multi_design_gains(half, w, [-1.0], "road-aware", "vehicle")
    designs = {"passive": (np.zeros_like(g.K[0, 0]), np.zeros_like(g.h[0, 0]), {}),
               "road-aware, no preview": (g.K[0, 0], g.h[0, 0], {})}
    for method, orders in (("chain", (4, 8, 16, 32, 64)), ("pade", (2, 4))):
        for p in orders:
            pg = control.preview_gains(half, w, p, method)
            args = (pg.K[0], np.c_[pg.h_front[0], np.zeros(2)], {"A_f": pg.A_f, "b_f": pg.b_f, "H_f": pg.H_filter[0]})
            designs[f"{method} {p}"] = args
            if method == "chain":
                designs[f"{method} {p}, road sampled"] = args[:2] + ({**args[2], "sampled": True},)
    rows = {}
    for seed in range(4):
        prof = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[seed])
        for k, (K, h, kw) in designs.items():
            r = control.preview_crossing(half, prof, K, h, outputs=names, distance=400.0, **kw)
            J = sum(wy[i] * r[n] ** 2 for i, n in enumerate(names))
            rows.setdefault(k, []).append((r["body_acceleration"], r["pitch_acceleration"], J))
    base = np.mean(rows["road-aware, no preview"], axis=0)
    print("wheelbase preview, half car on the rigid road, class C, 4 seeds x 400 m (mean; change vs no preview):")
    for k, v in rows.items():
        m = np.mean(v, axis=0)
        d = 100 * (m / base - 1)
        print(f"  {k:24s} body {m[0]:.3f} m/s^2 ({d[0]:+.1f} %), pitch {m[1]:.3f} rad/s^2 ({d[1]:+.1f} %), "
              f"cost {m[2]:.3f} ({d[2]:+.1f} %)")


if __name__ == "__main__":
    main()
