"""Hook laws (semi-active dampers) and real actuators on general plans: several actuators, lift-off
(the one loop simulate/loop.py, docs/model.md §19, §20, §22)."""

from dataclasses import replace

import numpy as np
import pytest

from dense_reference import dense_steps
from vbikit import bridge, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError

DT = 5e-4
A_HALF = 1.4  # half the wheelbase of the symmetric half car


@pytest.fixture(scope="module")
def paper():
    beam = bridge.paper_beam()
    return beam, bridge.modes(beam, 5)


@pytest.fixture(scope="module")
def quarter(paper):
    """The paper's quarter car as a one-wheel plan and as a general plan (lift-off allowed, on a class A
    road that never lifts the wheel), and the road."""
    beam, md = paper
    sq = system.coupled_system(beam, vehicle.QuarterCar(), 20.0, modes=md)
    prof = road.harmonic_profiles(road.RoadSpec("A"), seeds=[4, 5])
    return simulate.prepare(sq, DT, -10.0), simulate.prepare(sq, DT, -10.0, lift_off=True), prof


@pytest.fixture(scope="module")
def half(paper):
    """The default half car (unequal axles, I_b != m_b a_1 a_2: the two ends couple) with a small
    passive damper, so that the semi-active dampers do most of the damping; class C."""
    beam, md = paper
    hc = vehicle.HalfCar(c_s=300.0)
    plan = simulate.prepare(system.coupled_system(beam, hc, 20.0, modes=md), DT)
    return plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0, 1])


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _worst(r1, r2, names=None):
    return max(_rel(r2.histories[k], r1.histories[k]) for k in (names or r1.names))


@pytest.mark.parametrize("law", [control.Skyhook(c_sky=4000.0), control.Hybrid(c_sky=3000.0, c_ground=1500.0,
                                                                                 c_min=200.0, c_max=4000.0),
                                 control.Groundhook(c_ground=3000.0, mode="active"),
                                 control.Skyhook(c_sky=1e5, c_max=2000.0, force_limit=200.0)])
def test_general_kernel_on_a_quarter_car_is_the_one_wheel_kernel(quarter, law):
    """The damper (or active law) on the quarter car's general plan equals the one-wheel semi-active kernel
    (its closed-form regimes), the force limit and the saturation counts included. Measured: 1e-13 of
    each output's peak."""
    p1, p2, prof = quarter
    a = simulate.simulate(p1, prof, law.feedback(p1))
    b = simulate.simulate(p2, prof, law.feedback(p2))
    assert p2.general is not None and a.names == b.names
    assert _worst(a, b) < 1e-10
    assert np.array_equal(a.saturated, b.saturated)
    assert (a.saturated.sum() > 0) == (law.force_limit is not None)


@pytest.mark.parametrize("act", [dict(bandwidth=100.0), dict(sample_rate=1000.0, delay=1),
                                 dict(sample_rate=1000.0, bandwidth=300.0), dict(rate_limit=5e6),
                                 dict(bandwidth=1000.0, sample_rate=2000.0, delay=1)])
def test_general_kernel_on_a_quarter_car_is_the_one_wheel_actuator(quarter, act):
    """The paper's LQR through a real actuator on the quarter car's general plan equals the one-wheel
    actuator kernel, the rate limit acting at 15 and 45 steps included. Measured: 1e-14 of the peak. (A
    rate limit far below what the design asks, e.g. 2e5 N/s, makes the loop chatter at the limit: both
    kernels agree for the first 900 steps, then rounding decides the chattering; a 50 Hz lag
    destabilises this design, see tests/test_actuator.py.)"""
    p1, p2, prof = quarter
    lqr = control.LQR(weights=(1e8, 1e12, 1e14))
    ac = system.Actuator(**act)
    a = simulate.simulate(p1, prof, replace(lqr.feedback(p1), actuator=ac))
    b = simulate.simulate(p2, prof, replace(lqr.feedback(p2), actuator=ac))
    assert _worst(a, b) < 1e-10
    assert np.array_equal(a.saturated, b.saturated)
    if "rate_limit" in act:
        assert a.saturated.sum() > 0


@pytest.mark.parametrize("law", [control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0),
                                 control.Hybrid(c_sky=3000.0, c_ground=1500.0, c_min=200.0, c_max=4000.0),
                                 control.Skyhook(c_sky=4000.0, mode="active")])
def test_symmetric_half_car_is_two_quarter_cars(paper, law):
    """Axles at +/-a, I_b = m_b a^2, m_b = 2 m_s: the half car's two ends are two quarter cars (the
    front on the road at x_w, the rear a wheelbase behind), and the hook law at each axle (skyhook on
    the body velocity at the attachment point, z_b' +/- a theta') is the quarter car's. Compared while
    the half car is on the approach road (the bridge would couple the ends), the quarter cars run by
    the one-wheel kernel. Measured: 6e-14 (forces), 5e-15 (travel, tire force, body acceleration)."""
    beam, md = paper
    qc, a = vehicle.QuarterCar(b_s=0.0, c_s=300.0), A_HALF
    hc = vehicle.HalfCar(m_b=2 * qc.m_s, I_b=2 * qc.m_s * a**2, axles=(a, -a), m_u=qc.m_u, k_s=qc.k_s, c_s=qc.c_s,
                         b_s=qc.b_s, k_u=qc.k_u, c_u=qc.c_u)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0])
    x0 = -30.0
    ph = simulate.prepare(system.coupled_system(beam, hc, 20.0, modes=md), DT, x0)
    h = simulate.simulate(ph, prof, law.feedback(ph))
    n = int(np.argmax(ph.x_c >= 0.0))  # the steps before the front wheel reaches the span
    ends = []
    for x in (x0, x0 - 2 * a):
        pq = simulate.prepare(system.coupled_system(beam, qc, 20.0, modes=md), DT, x)
        ends.append(simulate.simulate(pq, prof, law.feedback(pq)))
    worst = 0.0
    for i, q in enumerate(ends, start=1):
        for k in ("suspension_travel", "actuator_force", "tire_force", "suspension_velocity"):
            worst = max(worst, _rel(h.histories[f"{k}_{i}"][0, :n], q.histories[k][0, :n]))
    acc = [q.histories["body_acceleration"][0, :n] for q in ends]
    worst = max(worst, _rel(h.histories["body_acceleration"][0, :n], 0.5 * (acc[0] + acc[1])),
                _rel(h.histories["pitch_acceleration"][0, :n], (acc[0] - acc[1]) / (2 * a)))
    print(f"\nsymmetric half car vs two quarter cars ({law.describe()}): {worst:.1e}")
    assert n > 2000 and worst < 1e-10


@pytest.mark.parametrize("lift_off", [False, True])
@pytest.mark.parametrize("law", [control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0),
                                 control.Groundhook(c_ground=4000.0, c_min=0.0, c_max=3000.0),
                                 control.Hybrid(c_sky=1e4, c_ground=2000.0, c_min=100.0, c_max=3000.0,
                                                force_limit=500.0)])
def test_every_damper_dissipates_at_every_step(paper, half, law, lift_off):
    """Each damper of the half car (coupled through the pitching body and the bridge): F_a v_a <= 0 at
    every step, c_min |v_a| <= |F_a| <= c_max |v_a| (|F_a| <= the limit where it clips), mean power <= 0;
    with lift-off on a class D road (wheels fly) the same, and the airborne set and the damper regimes
    are found together."""
    plan, prof = half
    if lift_off:
        beam, md = paper
        plan = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(c_s=300.0), 20.0, modes=md), DT,
                                lift_off=True)
        prof = road.harmonic_profiles(road.RoadSpec("E"), seeds=[0])
    r = simulate.simulate(plan, prof, law.feedback(plan))
    for i in (1, 2):
        F, v = r.histories[f"actuator_force_{i}"], r.histories[f"suspension_velocity_{i}"]
        assert np.all(F * v <= 0.0)
        assert np.all(np.abs(F) <= law.c_max * np.abs(v) * (1 + 1e-9) + 1e-9)
        if law.force_limit is None:
            assert np.all(np.abs(F) >= law.c_min * np.abs(v) * (1 - 1e-9) - 1e-9)
        else:
            assert np.max(np.abs(F)) <= law.force_limit
    if law.force_limit is not None:
        assert r.saturated.sum() > 0
    if lift_off:
        assert max(v_[0] for v_ in r.airborne_share().values()) > 0.0
    assert np.all(r.actuator_power()[0] <= 0.0)


def test_dampers_on_several_vehicles(paper):
    """A quarter car, a moving force and a half car on the span together: one hybrid damper per suspension
    (actuators numbered in order, suspensions by wheel), each dissipating at every step."""
    beam, md = paper
    fl = system.coupled_system(beam, modes=md, fleet=[system.Placed(vehicle.QuarterCar(), 0.0, 20.0),
                                                      system.Placed(vehicle.MovingForce(), -10.0, 20.0),
                                                      system.Placed(vehicle.HalfCar(), -30.0, 25.0)])
    plan = simulate.prepare(fl, DT)
    law = control.Hybrid(c_sky=3000.0, c_ground=1000.0, c_min=100.0, c_max=4000.0)
    g, _ = control.hook_rows(fl, 3000.0, 1000.0)
    assert g.shape == (3, fl.n_state)
    r = simulate.simulate(plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[2]), law.feedback(plan))
    for i, w in ((1, 1), (2, 3), (3, 4)):
        F, v = r.histories[f"actuator_force_{i}"], r.histories[f"suspension_velocity_{w}"]
        assert np.all(F * v <= 0.0) and np.sqrt(np.mean(F**2)) > 10.0
    assert r.actuator_power()[0][0] < 0.0


def test_a_fixed_damper_is_a_passive_damper_on_a_half_car(paper, half):
    """c_min = c_max = c at every axle: the crossing equals the passive half car with c_s + c (1e-12)."""
    plan, prof = half
    beam, md = paper
    r = simulate.simulate(plan, prof, control.Skyhook(c_sky=0.0, c_min=2000.0, c_max=2000.0).feedback(plan))
    ref = simulate.simulate(simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(c_s=2300.0), 20.0, modes=md),
                                             DT), prof)
    names = [k for k in ref.names if not k.startswith(("actuator_force", "suspension_velocity"))]
    assert _worst(ref, r, names) < 1e-10
    for i in (1, 2):  # the damper's force is -c v
        v = r.histories[f"suspension_velocity_{i}"]
        assert _rel(r.histories[f"actuator_force_{i}"], -2000.0 * v) < 1e-12


def test_semi_active_skyhook_helps_the_half_car(half):
    """Skyhook at both axles (c_sky 4000 N s/m, a 200..6000 N s/m damper) lowers the half car's body
    and pitch acceleration below the passive car with c_s = 1000 N s/m at each axle."""
    plan, prof = half
    beam = plan.system
    passive = simulate.simulate(simulate.prepare(
        system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(c_s=1300.0), 20.0, modes=beam.modes), DT),
        prof, store=False).rms()
    semi = simulate.simulate(plan, prof, control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0).feedback(plan),
                             store=False).rms()
    print(f"\nhalf car class C: body {passive['body_acceleration']} -> {semi['body_acceleration']} m/s^2, pitch "
          f"{passive['pitch_acceleration']} -> {semi['pitch_acceleration']} rad/s^2")
    assert np.all(semi["body_acceleration"] < 0.9 * passive["body_acceleration"])
    assert np.all(semi["pitch_acceleration"] < passive["pitch_acceleration"])


def test_hook_rows_of_a_pitching_body(half):
    """Skyhook gains act on the body velocity at each attachment point, z_b' + a_i theta'; groundhook on
    the axle's velocity; the damper reads the suspension velocity z_b' + a_i theta' - u_i'."""
    plan, _ = half
    s = plan.system
    g, sv = control.hook_rows(s, 1000.0, 300.0)
    a = vehicle.HalfCar().axles
    for i in range(2):
        assert g[i, s.state_index("z_b'")] == 1000.0 and g[i, s.state_index("theta'")] == pytest.approx(1000.0 * a[i])
        assert g[i, s.state_index(f"u_{i + 1}'")] == -300.0 and np.count_nonzero(g[i]) == 3
        assert sv[i, s.state_index(f"u_{i + 1}'")] == -1.0 and sv[i, s.state_index("theta'")] == pytest.approx(a[i])
    fb = control.Skyhook(mode="active").feedback(plan)
    assert fb.K.shape == (1, 1, 2, s.n_state) and fb.h.shape == (1, 1, 2, 2)


def test_hook_laws_need_an_actuator_along_each_suspension(paper):
    """A vehicle without actuators, or whose actuators do not act along its suspensions, takes no hook law."""
    beam, md = paper
    for veh in (vehicle.GenericVehicle(actuators=()), vehicle.MovingMass()):
        plan = simulate.prepare(system.coupled_system(beam, veh, 20.0, modes=md), DT, lift_off=True)
        with pytest.raises(ParameterError, match="suspension"):
            control.Skyhook().feedback(plan)


def test_a_faster_actuator_tends_to_the_ideal_one_on_a_half_car(half):
    """The multi-input LQR (constant vehicle-only design) through one actuator per axle: as the
    bandwidth grows the forces tend to the ideal actuator's (each decade at least 10x); sampled at the
    simulation rate without lag it is the ideal feedback (1e-12); a rate limit holds at every axle."""
    plan, prof = half
    fb = control.MultiLQR(weights=(1e8, 1e8, 1e10, 1e12), design="vehicle", schedule="constant").feedback(plan)
    ideal = simulate.simulate(plan, prof, fb)
    names = ["actuator_force_1", "actuator_force_2", "body_acceleration"]

    def run(**act):
        return simulate.simulate(plan, prof, replace(fb, actuator=system.Actuator(**act)))

    assert _worst(ideal, run(sample_rate=1.0 / DT), names) < 1e-12
    errs = [_worst(ideal, run(bandwidth=bw), names) for bw in (300.0, 3e3, 3e4)]
    print(f"\nhalf car LQR, actuator lag 300 Hz / 3 kHz / 30 kHz: {errs}")
    assert errs[0] > 10 * errs[1] > 100 * errs[2] and errs[2] < 1e-4
    rate = 5e4
    r = run(rate_limit=rate, sample_rate=1000.0, delay=1)
    for i in (1, 2):
        F = r.histories[f"actuator_force_{i}"]
        assert np.max(np.abs(np.diff(F, axis=1))) <= rate * DT * (1 + 1e-12)
    assert r.saturated.sum() > 0
    # zero-order hold: without lag every force changes only at the sample instants
    inst = simulate.sample_instants(plan, 500.0)
    r = run(sample_rate=500.0)
    for i in (1, 2):
        changes = np.flatnonzero(np.diff(r.histories[f"actuator_force_{i}"][0]) != 0.0) + 1
        assert set(changes) <= set(np.flatnonzero(inst))


def test_actuated_feedback_with_lift_off(paper):
    """An actuator with lag on a half car whose wheels fly (class E, lift-off): the airborne set is
    found with the actuator forces; with an infinitely fast actuator (no lag, a rate limit never reached)
    it is the ideal feedback's crossing (1e-12)."""
    beam, md = paper
    plan = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(), 20.0, modes=md), DT, lift_off=True)
    prof = road.harmonic_profiles(road.RoadSpec("E"), seeds=[0])
    fb = control.Skyhook(c_sky=3000.0, mode="active").feedback(plan)
    ideal = simulate.simulate(plan, prof, fb)
    assert max(v[0] for v in ideal.airborne_share().values()) > 0.0
    fast = simulate.simulate(plan, prof, replace(fb, actuator=system.Actuator(rate_limit=1e12)))
    assert _worst(ideal, fast) < 1e-12
    lag = simulate.simulate(plan, prof, replace(fb, actuator=system.Actuator(bandwidth=20.0)))
    assert 0.0 < _rel(lag.histories["actuator_force_1"], ideal.histories["actuator_force_1"]) < 1.0
    for k in ("contact_force_1", "contact_force_2"):
        assert np.all(lag.histories[k] >= -1e-6)


def test_hook_laws_and_actuators_on_a_half_car_through_the_config(tmp_path, capsys):
    """examples/half_car_skyhook.toml: a semi-active skyhook at each axle of a half car from TOML, the
    CLI's numbers those of the API; the active law through a real actuator; a moving force is refused
    in one line before any work."""
    import json
    from pathlib import Path

    from vbikit import cli, config

    ex = Path(__file__).resolve().parents[1] / "examples" / "half_car_skyhook.toml"
    s = config.load(ex)
    law = config.build_controller(s)
    assert law == control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0, force_limit=3000.0)
    plan = config.build_plan(s)
    res = simulate.simulate(plan, config.build_road(s, plan), law.feedback(plan), store=False)
    assert cli.main(["simulate", "--config", str(ex), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["rms"]["body_acceleration"] == pytest.approx(res.rms()["body_acceleration"][0], rel=1e-12)
    assert d["mean_actuator_power"] < 0.0
    assert 0.0 < d["rms"]["actuator_force_1"] and d["rms"]["actuator_force_2"] > 0.0
    f = tmp_path / "active.toml"
    f.write_text(ex.read_text().replace('mode = "semi-active"', 'mode = "active"\nbandwidth = 10.0\nsample_rate = 500.0'))
    act = config.build_controller(config.load(f))
    assert isinstance(act, control.Actuated) and act.actuator == system.Actuator(bandwidth=10.0, sample_rate=500.0)
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    d2 = json.loads(capsys.readouterr().out)
    assert 0.0 < d2["rms"]["body_acceleration"] < 10.0 and d2["peak"]["actuator_force_1"] <= 3000.0
    f.write_text('[vehicle]\nmodel = "moving-force"\n[controller]\nkind = "hybrid"\n')
    assert cli.main(["simulate", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs a vehicle with suspensions and actuators" in err


def _regime(Fd, v, cmin, cmax):
    """The damper law's regime (0 desired force, 1 softest, 2 hardest damper), as the kernel defines it."""
    if Fd * v >= 0.0:
        return 1
    c = -Fd / v
    return 1 if c < cmin else (2 if c > cmax else 0)


def test_the_coupled_dampers_match_a_brute_force_reference(half):
    """An independent reference on the dense step maps (Python): at every step every combination of the
    two dampers' regimes (3^2) is solved and the one consistent with its own F_d and v at the new level
    is taken. The kernel's active-set iteration on the compressed maps gives the same forces (1e-10 of the
    peak; measured 1e-14), and at every step exactly one combination is consistent (the new level is
    unique)."""
    import itertools

    plan, prof = half
    nk = 2000  # steps compared: the first 20 m of the span
    law = control.Hybrid(c_sky=1e4, c_ground=2000.0, c_min=100.0, c_max=3000.0)
    fb = law.feedback(plan)
    r = simulate.simulate(plan, prof, fb)
    g, sv = fb.g[0], fb.s
    E = simulate._road_inputs_general(plan, prof)[:, :, :1]
    T, Gr, Fs, Wa, _, _ = dense_steps(plan)
    h2 = 0.5 * plan.dt
    m, n = g.shape[0], g.shape[1] // 2
    z = plan.general.s0 @ E[0, 0::2, 0]

    def law_force(a, zz, reg):
        Fd, v = -g[a] @ zz, sv[a] @ zz
        return Fd if reg == 0 else -(law.c_min if reg == 1 else law.c_max) * v

    F = np.array([law_force(a, z, _regime(-g[a] @ z, sv[a] @ z, law.c_min, law.c_max)) for a in range(m)])
    hist, multiple = [F.copy()], 0
    for k in range(nk - 1):
        rr = plan.step_row[k]
        e = np.concatenate([E[k, :, 0], E[k + 1, :, 0]])
        Pv = T[rr] @ z + Gr[rr] @ e + Fs[rr] + Wa[rr] @ F
        P = np.concatenate([z[:n] + h2 * (z[n:] + Pv), Pv])
        W = np.vstack([h2 * Wa[rr], Wa[rr]])
        found = []
        for combo in itertools.product(range(3), repeat=m):
            K = np.array([g[a] if c == 0 else (law.c_min if c == 1 else law.c_max) * sv[a] for a, c in enumerate(combo)])
            Fn = np.linalg.solve(np.eye(m) + K @ W, -K @ P)
            zn = P + W @ Fn
            if all(_regime(-g[a] @ zn, sv[a] @ zn, law.c_min, law.c_max) == c for a, c in enumerate(combo)):
                found.append((Fn, zn))
        assert found, f"no consistent regimes at step {k}"
        multiple += len(found) > 1
        F, z = found[0]
        hist.append(F.copy())
    ref = np.array(hist).T
    err = max(_rel(r.histories[f"actuator_force_{a + 1}"][0, :nk], ref[a]) for a in range(m))
    print(f"\ncoupled dampers vs brute-force regimes: {err:.1e}; steps with several consistent regimes: {multiple}")
    assert err < 1e-10 and multiple == 0


def test_batched_dampers_and_actuators_are_the_single_crossings(half):
    """A batch of laws (one per case: c_sky, c_min, c_max per case) over two roads, run in chunks on two
    threads, is bit for bit each crossing alone; the same for a batch through the actuator."""
    plan, prof = half
    laws = [control.Skyhook(c_sky=c, c_min=lo, c_max=hi) for c, lo, hi in ((2000.0, 100.0, 3000.0),
                                                                         (5000.0, 300.0, 8000.0))]
    fbs = [law.feedback(plan) for law in laws]
    batch = system.DamperFeedback(g=np.concatenate([f.g for f in fbs]), s=fbs[0].s,
                                  c_min=[law.c_min for law in laws], c_max=[law.c_max for law in laws])
    r = simulate.simulate(plan, prof, batch, chunk=1, workers=2)
    rr = [simulate.simulate(plan, prof, f, workers=1) for f in fbs]  # each law on both roads
    for b in range(2):
        for k in ("actuator_force_1", "actuator_force_2", "body_acceleration"):
            assert np.array_equal(r.histories[k][b], rr[b].histories[k][b]), k
    fa = control.Skyhook(c_sky=3000.0, mode="active").feedback(plan)
    fa = replace(fa, actuator=system.Actuator(bandwidth=30.0, sample_rate=500.0))
    one = simulate.simulate(plan, prof, fa, chunk=1, workers=2)
    assert np.array_equal(one.histories["actuator_force_2"][1],
                          simulate.simulate(plan, prof, fa, workers=1).histories["actuator_force_2"][1])
