"""simulate.estimator_trace on general plans (several axles, vehicles, lift-off: the LQG as a law of the one
loop): the estimate is the law's states, the innovations ``y_k - C_f x_hat_k - d_f F_k`` are formed from the
crossing's sensor outputs, their noise and the applied forces (docs/model.md §21)."""

import numpy as np

from vbikit import bridge, config, control, road, simulate, system, vehicle


def test_the_quarter_car_s_general_twin_traces_what_the_estimator_kernel_traces():
    """The quarter car's LQG on its general twin (the loop) and on the one-wheel estimator kernel: the same
    estimate (1e-13 of its peak) and innovations (1e-12), two independent implementations."""
    qc = system.coupled_system(bridge.paper_beam(), vehicle.QuarterCar(), speed=20.0, n_modes=3)
    plan = simulate.prepare(qc, 1e-3)
    twin = simulate.general_plan(plan)
    prof = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0])
    lqg = control.LQG(force_limit=3000.0)
    a = simulate.estimator_trace(plan, prof, lqg.feedback(plan))
    b = simulate.estimator_trace(twin, prof, lqg.feedback(twin))
    assert a.x_hat.shape == b.x_hat.shape and a.innovation.shape == b.innovation.shape
    assert np.max(np.abs(a.x_hat - b.x_hat)) <= 1e-13 * np.max(np.abs(a.x_hat))
    assert np.max(np.abs(a.innovation - b.innovation)) <= 1e-12 * np.max(np.abs(a.innovation))


def test_a_convoy_s_trace_gives_its_forces_and_noisy_innovations():
    """Two half cars with lift-off on class E, each its own LQG: the recorded forces are -K x_hat of the traced
    estimate (1e-12), every innovation's RMS is at least its sensor's noise (the innovation's variance is
    C P C^T + V >= V), and ``store=False`` keeps no histories."""
    s = config.loads('[[vehicles]]\nmodel = "half-car"\ncount = 2\nheadway = 20.0\n[bridge]\nlength = 16.0\n'
                     'n_modes = 2\n[simulation]\ndt = 1e-3\nspeed = 25.0\nlift_off = true\n[road]\nclass = "E"\n'
                     '[controller]\nkind = "lqg"\ndesign = "vehicle"\n')
    plan = config.build_plan(s)
    fb = config.build_controller(s).feedback(plan)
    prof = config.build_road(s, plan)
    tr = simulate.estimator_trace(plan, prof, fb, store=False)
    assert tr.x_hat.shape[0] == 1 and tr.innovation.shape == (1, len(fb.sensors), plan.nt)
    assert tr.results.histories == {}
    r = simulate.simulate(plan, prof, fb)
    F = np.stack([r.histories[f"actuator_force_{i}"][0] for i in range(1, 5)])
    Fk = -np.einsum("af,ft->at", np.asarray(fb.K)[0], tr.x_hat[0])
    # from step 1 on (the start's forces are the law's equilibrium solve, with the forces' own feedthrough)
    assert np.max(np.abs(Fk[:, 1:] - F[:, 1:])) <= 1e-12 * np.max(np.abs(F))
    rms = np.sqrt(np.mean(tr.innovation[0] ** 2, axis=1))
    # the sample RMS of nt ~ 2,500 noise samples is within a few % of the noise's std; 0.8 is far below that
    assert np.all(rms >= 0.8 * np.asarray(fb.noise_std))
