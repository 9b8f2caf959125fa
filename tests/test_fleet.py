"""Several contact points, several vehicles and unilateral tires (issue 13; docs/model.md §18).

The general kernels (simulate/loop.py, compressed.py) against exact properties of the linear
model (superposition, independence of far-apart vehicles, the fast one-wheel
kernels) and against the contact law (no tensile contact force, no lift-off
without tension).
"""

import warnings

import numpy as np
import pytest

from vbikit import bridge, metrics, simulate, system, vehicle
from vbikit.errors import ParameterError
from vbikit.road import RoadSpec, harmonic_profiles

DT = 5e-4


@pytest.fixture(scope="module")
def paper():
    beam = bridge.paper_beam()
    return beam, bridge.modes(beam, 5)


def fleet(paper, parts, **kw):
    beam, modes = paper
    return system.coupled_system(beam, modes=modes, fleet=[system.Placed(v, x, sp) for v, x, sp in parts], **kw)


@pytest.fixture(scope="module")
def rough():
    return harmonic_profiles(RoadSpec(road_class="C"), seeds=[4])


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_moving_forces_at_different_speeds_superpose(paper):
    """Two moving forces at 20 and 25 m/s: every deck output is the sum of the single-force crossings."""
    beam, modes = paper
    P1, P2 = vehicle.MovingForce(P=1e5), vehicle.MovingForce(P=2e5)
    both = simulate.simulate(simulate.prepare(fleet(paper, [(P1, 0.0, 20.0), (P2, -15.0, 25.0)]), DT, t_after=0.5))
    t_end = both.t[-1]
    one = simulate.simulate(simulate.prepare(system.coupled_system(beam, P1, 20.0, modes=modes), DT, 0.0,
                                             t_after=t_end - beam.length / 20.0))
    two = simulate.simulate(simulate.prepare(system.coupled_system(beam, P2, 25.0, modes=modes), DT, -15.0,
                                             t_after=t_end - (beam.length + 15.0) / 25.0))
    assert one.t.size == two.t.size == both.t.size
    for k in ("bridge_midspan_displacement", "bridge_midspan_moment", "bridge_midspan_shear",
              "bridge_midspan_acceleration", "bridge_reaction_left"):
        assert rel(both.histories[k][0], one.histories[k][0] + two.histories[k][0]) < 1e-12, k
    # the window runs from the first force on to the last off
    x0 = both.x_c[0]
    assert both.on_bridge.sum() == pytest.approx((beam.length + 15.0) / 25.0 / DT, abs=2)
    assert x0 == 0.0


def test_far_apart_vehicles_do_not_interact_before_the_second_arrives(paper, rough):
    """While the second quarter car is on the approach, the first's response equals the first alone."""
    beam, modes = paper
    q = vehicle.QuarterCar()
    sys2 = fleet(paper, [(q, 0.0, 20.0), (q, -200.0, 20.0)])
    plan2 = simulate.prepare(sys2, DT)
    assert plan2.names[:2] == ("body_acceleration_1", "body_acceleration_2")
    r2 = simulate.simulate(plan2, rough)
    r1 = simulate.simulate(simulate.prepare(system.coupled_system(beam, q, 20.0, modes=modes), DT, 0.0), rough)
    m = int(200.0 / 20.0 / DT) - 1  # the second car reaches the span at t = 10 s
    for k1, k2 in (("body_acceleration", "body_acceleration_1"), ("tire_force", "tire_force_1"),
                   ("bridge_midspan_displacement", "bridge_midspan_displacement"),
                   ("bridge_midspan_moment", "bridge_midspan_moment")):
        a, b = r2.histories[k2][0][:min(m, r1.t.size)], r1.histories[k1][0][:min(m, r1.t.size)]
        assert rel(a, b) < 1e-12, k1
    assert plan2.t[-1] == pytest.approx((beam.length + 200.0) / 20.0 + 1.0, abs=DT)


def test_stiff_vehicles_tend_to_moving_forces(paper):
    """Stiff suspensions and tires and light masses: the deck sees moving forces at the axle positions."""
    diffs = []
    for eps in (1.0, 1e-2):
        q = vehicle.QuarterCar(m_s=1460.0 * eps, m_u=80.0 * eps, b_s=0.0, k_s=1e8, k_u=1e9, c_s=1e4, c_u=1e3)
        sv = fleet(paper, [(q, 0.0, 20.0), (q, -6.0, 20.0)], gravity=False)
        W = 1540.0 * vehicle.G
        sf = fleet(paper, [(vehicle.MovingForce(P=W), 0.0, 20.0), (vehicle.MovingForce(P=W), -6.0, 20.0)])
        # the same loads on both (the vehicle's gravity switched off, its static loads given here)
        sv = system.CoupledSystem(modes=sv.modes, vehicle=_with_loads(sv.vehicle, [W, W]), speed=sv.speed,
                                  C_b=sv.C_b, speeds=sv.speeds, x_start=sv.x_start)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rv = simulate.simulate(simulate.prepare(sv, 1e-4, t_after=0.2))
        rf = simulate.simulate(simulate.prepare(sf, 1e-4, t_after=0.2))
        diffs.append(rel(rv.histories["bridge_midspan_moment"][0], rf.histories["bridge_midspan_moment"][0]))
    assert diffs[0] < 5e-3 and diffs[1] < 2e-4 and diffs[1] < diffs[0] / 10


def _with_loads(vm, loads):
    from dataclasses import replace
    return replace(vm, loads=np.asarray(loads, dtype=float))


def test_feedback_in_the_general_kernel_equals_the_fast_kernel(paper, rough):
    """A quarter car's linear feedback through the general kernel (lift-off allowed, none happening on a
    class A road) equals the fast one-wheel kernel, saturation included."""
    beam, modes = paper
    sq = system.coupled_system(beam, vehicle.QuarterCar(), 20.0, modes=modes)
    nz = sq.n_state
    K = np.zeros((1, 1, nz))
    K[0, 0, sq.state_index("u_s'")] = 4000.0  # skyhook-like body-velocity feedback
    fb = system.Feedback(K=K, h=np.zeros((1, 1)), grid=np.array([0.0]), force_limit=60.0)
    smooth = harmonic_profiles(RoadSpec(road_class="A"), seeds=[4])
    fast = simulate.simulate(simulate.prepare(sq, DT, -10.0), smooth, fb)
    gen_plan = simulate.prepare(sq, DT, -10.0, lift_off=True)
    gen = simulate.simulate(gen_plan, smooth, fb)
    assert gen_plan.general is not None and fast.names == gen.names
    for k in fast.names:
        scale = max(np.max(np.abs(fast.histories[k])), 1e-300)
        assert np.max(np.abs(fast.histories[k] - gen.histories[k])) <= 1e-10 * scale, k
    assert fast.saturated[0] > 0 and gen.saturated[0] == fast.saturated[0]
    assert gen.airborne_share()["airborne_share"][0] == 0.0


def test_rank_two_feedback_acts_on_each_vehicle(paper, rough):
    """Two quarter cars far apart with one actuator each and a block-diagonal gain: while the second is
    off the span, the first behaves as alone under its own gain (the rank-2 solve is exact)."""
    beam, modes = paper
    q = vehicle.QuarterCar()
    sq = system.coupled_system(beam, q, 20.0, modes=modes)
    s2 = fleet(paper, [(q, 0.0, 20.0), (q, -300.0, 20.0)])
    K1 = np.zeros((1, 1, sq.n_state))
    K1[0, 0, sq.state_index("u_s'")] = 3000.0
    K1[0, 0, sq.state_index("u_u")] = -2e4
    K2 = np.zeros((1, 1, 2, s2.n_state))
    K2[0, 0, 0, s2.state_index("u_s_1'")] = 3000.0
    K2[0, 0, 0, s2.state_index("u_u_1")] = -2e4
    K2[0, 0, 1, s2.state_index("u_s_2'")] = 1000.0
    r1 = simulate.simulate(simulate.prepare(sq, DT, 0.0), rough,
                           system.Feedback(K=K1, h=np.zeros((1, 1)), grid=np.array([0.0])))
    r2 = simulate.simulate(simulate.prepare(s2, DT), rough,
                           system.Feedback(K=K2, h=np.zeros((1, 1, 2, 2)), grid=np.array([0.0])))
    m = r1.t.size
    for k1, k2 in (("body_acceleration", "body_acceleration_1"), ("actuator_force", "actuator_force_1"),
                   ("bridge_midspan_moment", "bridge_midspan_moment")):
        assert rel(r2.histories[k2][0][:m], r1.histories[k1][0]) < 1e-11, k1
    assert np.any(r2.histories["actuator_force_2"][0] != 0.0)


def test_lift_off_never_pulls_and_changes_nothing_without_tension(paper, rough):
    """Lift-off on the paper's class C road: no tensile contact force; the wheel flies part of the time.
    On a smooth road (no tension) lift-off changes nothing, bit for bit."""
    q = vehicle.QuarterCar()
    s2 = fleet(paper, [(q, 0.0, 20.0), (q, -12.0, 20.0)])
    lin = simulate.prepare(s2, DT)
    lift = simulate.prepare(s2, DT, lift_off=True)
    a, b = simulate.simulate(lin), simulate.simulate(lift)
    for k in a.names:
        assert np.array_equal(a.histories[k], b.histories[k]), k
    assert a.airborne_share() == {} and b.airborne_share()["airborne_share_1"][0] == 0.0
    rl = simulate.simulate(lift, rough)
    rn = simulate.simulate(lin, rough)
    W = s2.vehicle.loads
    for j in (1, 2):
        assert rn.minimum(window="record")[f"contact_force_{j}"][0] < 0.0  # the linear model pulls
        assert rl.minimum(window="record")[f"contact_force_{j}"][0] >= -1e-9 * W[j - 1]
        share = rl.airborne_share()[f"airborne_share_{j}"][0]
        assert 0.02 < share < 0.5
        # airborne samples are exactly those with no contact force
        N = rl.histories[f"contact_force_{j}"][0]
        on = rl.on_bridge
        assert np.sum(N[on] <= 1e-9 * W[j - 1]) == pytest.approx(share * on.sum(), abs=0.01 * on.sum())


def test_lift_off_the_deck_carries_nothing_under_a_flying_wheel(paper, rough):
    """While a wheel flies, the static correction of the deck moment sees no load there: the moment
    equals the modal sum plus the static correction of the contact force actually transmitted (zero)."""
    beam, modes = paper
    sq = system.coupled_system(beam, vehicle.QuarterCar(), 20.0, modes=modes)
    plan = simulate.prepare(sq, DT, lift_off=True)
    r = simulate.simulate(plan, rough)
    N = r.histories["contact_force"][0]
    Mr = r.histories["bridge_midspan_moment"][0]
    # moment = modal part + S(L/2, x_c) N: with N = 0 it is the modal part alone, continuous in time
    fly = N <= 0.0
    assert fly[plan.on_bridge].mean() > 0.05
    jumps = np.abs(np.diff(Mr))
    assert np.max(jumps) < 0.05 * np.max(np.abs(Mr))


def test_static_response_of_an_axle_train_is_the_sum_of_influence_lines(paper):
    """A two-force train: static_response is W_1 I(x, x_c) + W_2 I(x, x_c + s_2); static_peak covers
    first axle on to last axle off; a creeping crossing has DAF -> 1."""
    beam, _ = paper
    s = fleet(paper, [(vehicle.MovingForce(P=1e5), 0.0, 0.5), (vehicle.MovingForce(P=2e5), -4.0, 0.5)])
    x = np.linspace(0.0, beam.length + 4.0, 301)
    got = metrics.static_response(s, "bridge_midspan_moment", x)
    I1 = np.where((x >= 0) & (x <= beam.length), bridge.static_influence(beam, "moment", [22.5], np.clip(x, 0, 45))[0], 0)
    x2 = x - 4.0
    I2 = np.where((x2 >= 0) & (x2 <= beam.length), bridge.static_influence(beam, "moment", [22.5], np.clip(x2, 0, 45))[0],
                  0)
    np.testing.assert_allclose(got, 1e5 * I1 + 2e5 * I2, rtol=1e-12, atol=1e-9)
    # peak: the heavier axle over midspan, the lighter 4 m ahead (simply supported closed form
    # for the elastic supports of the paper bridge is not exact: compare with a dense scan)
    dense = np.max(np.abs(metrics.static_response(s, "bridge_midspan_moment", np.linspace(0, 49, 49001))))
    assert metrics.static_peak(s, "bridge_midspan_moment") == pytest.approx(dense, rel=1e-7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate.simulate(simulate.prepare(s, 0.004, t_after=0.0))
    d = metrics.daf(r, s)
    assert d["bridge_midspan_moment"][0] == pytest.approx(1.0, abs=0.01)


def test_fleet_errors(paper):
    q = vehicle.QuarterCar()
    with pytest.raises(ParameterError, match="overlap"):
        fleet(paper, [(q, 0.0, 20.0), (q, 0.0, 25.0)])
    with pytest.raises(ParameterError, match="never reaches the span"):
        simulate.prepare(fleet(paper, [(q, 0.0, 20.0), (q, 60.0, 20.0)]), DT)
    with pytest.raises(ParameterError, match="vehicles.speed"):
        system.Placed(q, 0.0, -1.0)
    with pytest.raises(ParameterError, match="finite actuator forces"):  # two actuators: (B, 2) forces
        simulate.simulate(simulate.prepare(fleet(paper, [(q, 0.0, 20.0), (q, -20.0, 20.0)]), DT), None,
                          lambda z, x, r: np.zeros(z.shape[0]))


def test_half_car_starts_in_equilibrium_on_the_road_under_both_axles(paper, rough):
    """A constant added to the road changes no output of a passive half-car crossing (the initial state is
    the static equilibrium on the road under every wheel, docs/model.md §5), also starting on the span."""
    beam, modes = paper
    s = system.coupled_system(beam, vehicle.HalfCar(), 20.0, modes=modes)
    for x0 in (-5.0, 10.0):
        plan = simulate.prepare(s, DT, x0, t_after=0.2)
        E = simulate._road_inputs_general(plan, rough)
        E2 = E.copy()
        E2[:, 0::2] += 0.012  # +12 mm under every wheel
        a, b = simulate.simulate(plan, E), simulate.simulate(plan, E2)
        for k in a.names:
            scale = max(np.max(np.abs(a.histories[k])), 1e-12)
            assert np.max(np.abs(a.histories[k] - b.histories[k])) <= 1e-9 * scale, k
