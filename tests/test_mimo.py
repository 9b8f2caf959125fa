"""LQR with several actuators (issue 15 item 1; docs/model.md §9, "Several actuators").

What is checked, and against what:

1. Gains against python-control's ``control.lqr`` on the vehicle-only design of the half car
   (8 vehicle states + 2 road states), both readings, per-kind and per-axle weights, with and
   without an actuator-force weight; and on the coupled design at two positions.
2. A half car with symmetric axles at +/-a, I_b = m_b a^2 and equal axles decouples into two
   quarter cars: with the cost of the two quarter cars (body 2 theta_1, pitch 2 theta_1 a^2) its
   vehicle-only gains are the quarter car's single-input gains, per axle.
3. The quarter car through the multi-input route equals the single-input fast path (coupled).
4. Scale invariance: weights and actuator weight scaled together give the same gains.
5. Every design's closed loop is stable at every schedule position (recomputed from
   ``system.state_space``), and the rigid-road row too.
6. A closed-loop half-car crossing on class C: LQR lowers body and pitch acceleration RMS
   against passive (measured 0.767 -> 0.396 m/s^2, 0.549 -> 0.403 rad/s^2).
7. Bad input: one clear ParameterError.

Measured numbers are in the docstrings (``pytest -s`` prints them).
"""

from __future__ import annotations

import numpy as np
import pytest

from vbikit import bridge, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError

ct = pytest.importorskip("control")  # python-control, the test-only reference

SPEED = 20.0
N_MODES = 5


@pytest.fixture(scope="module")
def half():
    return system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(), speed=SPEED, n_modes=N_MODES)


@pytest.fixture(scope="module")
def half_plan(half):
    return simulate.prepare(half, 2.5e-4)


def _augmented(dm, Wy, R_a, g=0):
    """The road-augmented design problem of position ``g`` as python-control takes it."""
    n, nw, m = dm.A.shape[1], dm.a.size, dm.B.shape[1]
    A = np.block([[dm.A[g], dm.A_r[g]], [np.zeros((nw, n)), -np.diag(dm.a)]])
    B = np.vstack([dm.B, np.zeros((nw, m))])
    E = np.hstack([dm.E[g], dm.E_r[g]])
    Q0 = np.diag(Wy)
    Q, R = E.T @ Q0 @ E, dm.F.T @ Q0 @ dm.F + R_a
    return A, B, 0.5 * (Q + Q.T), 0.5 * (R + R.T), E.T @ Q0 @ dm.F


def _reference(dm, Wy, R_a, reading, g=0):
    A, B, Q, R, N = _augmented(dm, Wy, R_a, g)
    n = dm.A.shape[1]
    if reading == "road-blind":
        A, B, Q, N = A[:n, :n], B[:n], Q[:n, :n], N[:n]
    K, _, _ = ct.lqr(A, B, Q, R, N)
    return K


def _ours(gains, dm, reading, g=0):
    K = gains.K[0, g][:, dm.index]
    return np.hstack([K, gains.h[0, g]]) if reading == "road-aware" else K


@pytest.mark.parametrize("reading", ["road-aware", "road-blind"])
def test_vehicle_gains_match_python_control(half, reading):
    """Vehicle-only designs of the half car against ``control.lqr``: 10 random per-kind weight vectors
    (log-uniform), 3 per-axle ones and 3 with an actuator-force weight. Measured: at most 5e-12
    relative (the tolerance is 1e-8); our residuals (<= 2e-15) are below python-control's (<= 2e-12)."""
    rng = np.random.default_rng(15)
    names, kinds = control.cost_outputs(half)
    assert names == ("body_acceleration", "pitch_acceleration", "suspension_travel_1", "suspension_travel_2",
                     "tire_deflection_1", "tire_deflection_2")
    dm = control.multi_design_model(half, [-1.0], reading, "vehicle")
    worst = worst_res = 0.0
    cases = [(10 ** rng.uniform([6, 6, 9, 10], [9, 9, 13, 15]), "kind", 0.0) for _ in range(10)]
    cases += [(10 ** rng.uniform([6, 6, 9, 9, 10, 10], [9, 9, 13, 13, 15, 15]), "output", 0.0) for _ in range(3)]
    # a pitch weight near zero: the actuator-force weight makes R definite (cond(R) up to ~1e2 here; at
    # cond(R) = 1e7 python-control's residual is 3e-8, ours 8e-12, and the gains differ by 1e-7)
    for _ in range(3):
        w = 10 ** rng.uniform([6, 0, 9, 10], [9, 1, 13, 15])
        cases.append((w, "kind", w[0] * np.diag(10 ** rng.uniform(-7, -5, 2))))
    for w, weighting, R_a in cases:
        g = control.multi_design_gains(half, w, [-1.0], reading, "vehicle", r=R_a, weighting=weighting)
        Wy = (w[kinds] if weighting == "kind" else w)
        Kref = _reference(dm, Wy / Wy[0], np.asarray(R_a) / Wy[0], reading)
        err = np.max(np.abs(_ours(g, dm, reading) - Kref)) / np.max(np.abs(Kref))
        worst = max(worst, err)
        worst_res = max(worst_res, g.residual.max())
        assert g.ok.all() and g.residual.max() < control.RESIDUAL_TOL
    print(f"\nvehicle-only gains vs python-control ({reading}): max relative difference {worst:.1e}, "
          f"largest residual {worst_res:.1e}")
    assert worst < 1e-8


def test_coupled_gains_match_python_control(half):
    """Coupled road-aware designs (22 states + 2 road states) at 10 m and midspan against
    ``control.lqr``. Measured: 1.4e-12 relative."""
    w = (1e8, 2e8, 1e10, 1e12)
    x = np.array([10.0, half.length / 2])
    g = control.multi_design_gains(half, w, x, "road-aware", "coupled")
    _, kinds = control.cost_outputs(half)
    dm = control.multi_design_model(half, x, "road-aware", "coupled")
    Wy = np.asarray(w)[kinds]
    worst = 0.0
    for j in range(2):
        Kref = _reference(dm, Wy / Wy[0], 0.0, "road-aware", j)
        worst = max(worst, np.max(np.abs(_ours(g, dm, "road-aware", j) - Kref)) / np.max(np.abs(Kref)))
    print(f"\ncoupled gains vs python-control: max relative difference {worst:.1e}")
    assert worst < 1e-7 and g.residual.max() < 1e-12


@pytest.mark.parametrize("reading", ["road-aware", "road-blind"])
def test_symmetric_half_car_gains_are_the_quarter_cars(reading):
    """Axles at +/-a, I_b = m_b a^2, m_b = 2 m_s and the quarter car's axle: the half car is two
    quarter cars. Weighing body 2 theta_1 and pitch 2 theta_1 a^2 (= theta_1 times the sum of the
    squared body-point accelerations over the axles), its vehicle-only gains are the quarter car's
    single-input gains, per axle: K_i = [Kq_us, +-a Kq_us, Kq_uu on axle i], road gains diagonal.
    Measured: 6e-15 relative (tolerance 1e-9)."""
    qc, a = vehicle.QuarterCar(), 1.4
    hc = vehicle.HalfCar(m_b=2 * qc.m_s, I_b=2 * qc.m_s * a**2, axles=(a, -a), m_u=qc.m_u, k_s=qc.k_s,
                         c_s=qc.c_s, b_s=qc.b_s, k_u=qc.k_u, c_u=qc.c_u)
    beam = bridge.paper_beam()
    sq = system.coupled_system(beam, qc, speed=SPEED, n_modes=3)
    sh = system.coupled_system(beam, hc, speed=SPEED, n_modes=3)
    worst = 0.0
    for th in [(1e8, 1e12, 1e14), (1.096e14, 8.542e9, 1.448e6), (1e8, 1e10, 1e12)]:
        gq = control.design_gains(sq, th, [-1.0], reading, "vehicle")
        gh = control.multi_design_gains(sh, (2 * th[0], 2 * th[0] * a**2, th[1], th[2]), [-1.0], reading, "vehicle")
        Kq = {s: gq.K[0, 0, sq.state_index(s)] for s in ("u_s", "u_u", "u_s'", "u_u'")}
        K = gh.K[0, 0]
        expect = np.zeros_like(K)
        for i, (sign, wheel) in enumerate(((1.0, "u_1"), (-1.0, "u_2"))):
            for vel in ("", "'"):
                expect[i, sh.state_index("z_b" + vel)] = Kq["u_s" + vel]
                expect[i, sh.state_index("theta" + vel)] = sign * a * Kq["u_s" + vel]
                expect[i, sh.state_index(wheel + vel)] = Kq["u_u" + vel]
        scale = np.max(np.abs(expect))
        worst = max(worst, np.max(np.abs(K - expect)) / scale)
        h_expect = gq.h[0, 0] * np.eye(2)
        worst = max(worst, np.max(np.abs(gh.h[0, 0] - h_expect)) / max(abs(gq.h[0, 0]), 1e-300)
                    if reading == "road-aware" else 0.0)
        if reading == "road-blind":
            assert np.all(gh.h == 0.0)
    print(f"\nsymmetric half car vs two quarter cars ({reading}): max relative difference {worst:.1e}")
    assert worst < 1e-9


def test_quarter_car_through_the_multi_route_equals_the_fast_path():
    """The quarter car's coupled road-aware designs by the multi-input route (Hamiltonian start,
    Newton-Kleinman, road gains by one linear solve) against the single-input fast path (secular
    equation of the return difference) at 5 positions. Measured: 4e-15 relative."""
    sq = system.coupled_system(bridge.paper_beam(), vehicle.QuarterCar(), speed=SPEED, n_modes=N_MODES)
    x = np.linspace(0.0, sq.length, 5)
    th = (1e8, 1e12, 1e14)
    g1 = control.design_gains(sq, th, x)
    gm = control.multi_design_gains(sq, th, x)  # three weights: the quarter car has no pitch output
    err = max(np.max(np.abs(gm.K[0, :, 0] - g1.K[0])) / np.max(np.abs(g1.K[0])),
              np.max(np.abs(gm.h[0, :, 0, 0] - g1.h[0])) / np.max(np.abs(g1.h[0])))
    print(f"\nquarter car, multi-input route vs fast path: max relative difference {err:.1e}")
    assert err < 1e-8


def test_scale_invariance(half):
    """Weights and actuator weight scaled by 1e3 together: the same gains (the design normalises by the
    body-acceleration weight). Measured: identical to the last bit or within 1e-15."""
    x = np.array([0.0, 20.0, half.length, -5.0])
    w = np.array([1e8, 3e7, 1e11, 1e13])
    R = np.diag([1e-5, 2e-5])
    a = control.multi_design_gains(half, w, x, r=R)
    b = control.multi_design_gains(half, 1e3 * w, x, r=1e3 * R)
    for u, v in ((a.K, b.K), (a.h, b.h)):
        assert np.max(np.abs(u - v)) <= 1e-13 * np.max(np.abs(u))
    # and a different ratio gives different gains (the test can fail)
    c = control.multi_design_gains(half, w * [1, 1, 10, 1], x, r=R)
    assert np.max(np.abs(c.K - a.K)) > 1e-3 * np.max(np.abs(a.K))


def test_warm_start_along_the_schedule_gives_the_same_gains(half):
    """Designs warm-started from the neighbouring position (Newton-Kleinman from its solution) equal
    the Hamiltonian-started ones. Measured: 1.8e-10 relative (the gains on the nearly undamped bridge
    modes are the sensitive part; both residuals <= 1e-15); some warm starts do not stabilise the
    nearly undamped bridge modes and restart from the Hamiltonian (route "hamiltonian")."""
    x = np.linspace(0.0, half.length, 13)
    w = np.array([[1e8, 2e8, 1e10, 1e12], [1e9, 1e8, 1e11, 1e13]])
    cold = control.multi_design_gains(half, w, x)
    warm = control.multi_design_gains(half, w, x, warm=True)
    assert np.all(cold.route == "hamiltonian") and np.any(warm.route == "warm")
    err = np.max(np.abs(warm.K - cold.K)) / np.max(np.abs(cold.K))
    print(f"\nwarm vs cold starts: {err:.1e}, routes {dict(zip(*np.unique(warm.route, return_counts=True)))}")
    assert err < 1e-8 and warm.residual.max() < 1e-12


@pytest.mark.parametrize("reading,design,schedule", [
    ("road-aware", "coupled", "frozen"), ("road-blind", "coupled", "frozen"),
    ("road-aware", "vehicle", "frozen"), ("road-aware", "coupled", "constant"),
])
def test_closed_loops_are_stable_at_every_position(half_plan, reading, design, schedule):
    """Each schedule position's closed loop ``A(x) - B K(x)`` recomputed from ``system.state_space``
    (the road states are exogenous and stable) has every pole in the left half plane; the feedback
    has one gain row per actuator. Measured: the slowest poles are the bridge modes, -1.1e-6 1/s."""
    c = control.MultiLQR(weights=(1e8, 2e8, 1e10, 1e12), reading=reading, design=design, schedule=schedule,
                         grid=9)
    fb, info = c.feedback_with_info(half_plan)
    s = half_plan.system
    m, nz, nw = 2, s.n_state, 2
    G = fb.grid.size
    assert fb.K.shape == (1, G, m, nz) and fb.h.shape == (1, G, m, nw)
    assert fb.K_off.shape == (1, m, nz) and fb.h_off.shape == (1, m, nw)
    assert info.ok.all() and np.all(info.max_real < 0) and info.residual.max() < 1e-12
    if design == "coupled" and schedule == "frozen":
        xs = fb.grid
        Ks = fb.K[0]
        # the grid is design positions on the span; the same designs serve design == "vehicle"
        ss = system.state_space(s, xs)
        worst = max(np.linalg.eigvals(ss.A[g] - ss.B @ Ks[g]).real.max() for g in range(G))
        assert worst < 0
        # far from the modes' decay, clearly stable vehicle poles and no stray instability
        ss_off = system.state_space(s, [-10.0])
        assert np.linalg.eigvals(ss_off.A[0] - ss_off.B @ fb.K_off[0]).real.max() < 0
    if reading == "road-blind":
        assert np.all(fb.h == 0.0)
    else:
        assert np.all(np.abs(np.diagonal(fb.h[0], axis1=1, axis2=2)) > 0)


def test_half_car_crossing_lowers_body_acceleration(half_plan):
    """``LQR(weights).feedback(plan)`` on a half-car plan (the paper's theta with the pitch weighed at
    half the wheelbase), class C, seed 0, through the general kernel: body and pitch acceleration
    RMS below passive. Measured: 0.767 -> 0.396 m/s^2 (-48 %), 0.549 -> 0.403 rad/s^2, 279 and 332 N
    RMS at the front and rear actuators."""
    prof = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0])
    passive = simulate.simulate(half_plan, prof).rms()
    lqr = control.LQR(weights=(1e8, 1e10, 1e12))
    fb = lqr.feedback(half_plan)
    active = simulate.simulate(half_plan, prof, fb).rms()
    ratio = active["body_acceleration"][0] / passive["body_acceleration"][0]
    print(f"\nhalf car class C: body acceleration RMS {passive['body_acceleration'][0]:.3f} -> "
          f"{active['body_acceleration'][0]:.3f} m/s^2 (ratio {ratio:.3f}), pitch "
          f"{passive['pitch_acceleration'][0]:.3f} -> {active['pitch_acceleration'][0]:.3f} rad/s^2, actuator "
          f"{active['actuator_force_1'][0]:.0f} / {active['actuator_force_2'][0]:.0f} N RMS")
    assert 0.2 < ratio < 0.7
    assert active["pitch_acceleration"][0] < passive["pitch_acceleration"][0]
    assert active["actuator_force_1"][0] > 0 and active["actuator_force_2"][0] > 0
    # the delegation is MultiLQR with the stated per-kind weights
    wb = half_plan.system.vehicle.offsets[0] - half_plan.system.vehicle.offsets[-1]
    same = control.MultiLQR(weights=(1e8, 1e8 * (wb / 2) ** 2, 1e10, 1e12)).feedback(half_plan)
    assert np.array_equal(same.K, fb.K) and np.array_equal(same.h, fb.h)


@pytest.mark.parametrize("kw,match", [
    (dict(weights=(1e8, 1e8, 1e12)), "four numbers"),
    (dict(weights=(0.0, 1e8, 1e12, 1e14)), "body-acceleration weight"),
    (dict(weights=(1e8, 0.0, 1e12, 1e14)), "singular"),
    (dict(weights=(1e8, 1e8, 1e12, 1e14, 1.0), weighting="output"), "one entry per cost output"),
    (dict(weights=(1e8, 1e8, 1e12, 1e14), r=-1.0), "positive semi-definite"),
    (dict(weights=(1e8, 1e8, 1e12, 1e14), r=(1.0, 2.0, 3.0)), "controller.r"),
])
def test_bad_input(half, kw, match):
    with pytest.raises(ParameterError, match=match):
        control.multi_design_gains(half, x_c=[10.0], **kw)


@pytest.mark.parametrize("kw", [dict(weights=(1.0, np.nan, 1.0, 1.0)), dict(weighting="axle"), dict(r="x"),
                                dict(reading="blind"), dict(grid=1)])
def test_bad_controller(kw):
    with pytest.raises(ParameterError):
        control.MultiLQR(**kw)


def test_three_axle_truck_needs_an_actuator_weight():
    """Three actuators on one body: bounce and pitch acceleration weigh only two combinations of the
    forces, so R is singular without an actuator-force weight (one clear error); with r > 0 the
    designs are checked and their closed loops stable."""
    truck = vehicle.Truck(axles=(2.5, -1.5, -2.9), m_u=900.0, k_s=6e6, c_s=1e4, b_s=0.0, k_u=1.75e6, c_u=0.0)
    s = system.coupled_system(bridge.paper_beam(), truck, speed=SPEED, n_modes=3)
    with pytest.raises(ParameterError, match="actuator-force weight r > 0"):
        control.multi_design_gains(s, (1e8, 1e8, 1e10, 1e12), [10.0])
    g = control.multi_design_gains(s, (1e8, 1e8, 1e10, 1e12), [10.0, 30.0, -5.0], r=1e-2)
    assert g.K.shape == (1, 3, 3, s.n_state) and g.h.shape == (1, 3, 3, 3)
    assert g.ok.all() and np.all(g.max_real < 0) and g.residual.max() < 1e-12


# ---------------------------------------------------------------------------- wheelbase preview

@pytest.mark.parametrize("method,order,tol", [("chain", 16, 2e-2), ("pade", 2, 2e-3), ("pade", 4, 1e-7)])
def test_delay_models_approximate_the_delay(method, order, tol):
    """The delay models' frequency response against exp(-i w tau) at w tau = 0.5 (a (p, p) Padé
    approximant is exact to order 2p; a chain of p lags to first order: error ~ (w tau)^2 / 2p)."""
    tau = 0.14
    A, b, c, d = control.delay_model(tau, order, method)
    w = 0.5 / tau
    H = c @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, b) + d
    assert abs(H - np.exp(-0.5j)) < tol
    assert abs(c @ np.linalg.solve(-A, b) + d - 1.0) < 1e-12  # unit static gain


def test_wheelbase_preview_lowers_the_design_cost(half):
    """Preview design (a chain of 8 lags between the axles, road-aware, vehicle-only), checked; on the
    rigid road, class C, 200 m, its closed loop fed with the road at the chain's points (the front
    axle's recorded history) has a lower design cost than the road-aware design without preview.
    Measured (seed 0): cost 1.493 -> 1.355 (-9 %), body acceleration 0.514 -> 0.475 m/s^2 (-8 %);
    benchmarks/bench_mimo.py averages 4 seeds."""
    w = (1e8, 1.96e8, 1e10, 1e12)
    pg = control.preview_gains(half, w, order=8)
    assert pg.residual[0] < 1e-12 and pg.max_real[0] < 0
    assert pg.H_filter.shape == (1, 2, 8) and pg.K.shape == (1, 2, half.n_state)
    g = control.multi_design_gains(half, w, [-1.0], "road-aware", "vehicle")
    names, kinds = control.cost_outputs(half)
    wy = np.asarray(w)[kinds] / w[0]
    prof = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0])

    def cost(r):
        return sum(wy[i] * r[n] ** 2 for i, n in enumerate(names))

    base = control.preview_crossing(half, prof, g.K[0, 0], g.h[0, 0], outputs=names)
    prev = control.preview_crossing(half, prof, pg.K[0], np.c_[pg.h_front[0], np.zeros(2)], pg.A_f, pg.b_f,
                                    pg.H_filter[0], outputs=names, sampled=True)
    print(f"\npreview (chain 8, sampled): cost {cost(base):.4f} -> {cost(prev):.4f}, body acceleration "
          f"{base['body_acceleration']:.4f} -> {prev['body_acceleration']:.4f} m/s^2")
    assert cost(prev) < cost(base)


# 50-digit references (mpmath, dps = 50): the stable invariant subspace of the Hamiltonian of the
# road-aware design at midspan (half car, 3 modes, 20 m/s, weights (1e8, 1e10, 1e12, 1e14) per kind),
# built from the same design model, gains on [zeta | road state per wheel]. Regenerate if the paper's
# beam or vehicle.HalfCar change (tests/make_reference_mimo50.py).
_REF_50 = {'coupled': [[407.4395173506089, 64.76862569706626, -314.60841011296924, 33810.21229903792, -15559.311396088047,
              -227855.7012505827, -151549.54167986903, 1.2041839845197877, 0.3714321870074944, -3.551606346137667,
              9051.64100169083, 2047.6427318349697, -1672.557144846158, -2177.1802501817588, 219242.9734005947,
              131576.023166652],
             [359.4214718487906, 63.46434883757858, -276.78057905199563, 23594.291798577913, 23625.605757255842,
              -202777.9452724385, -126040.7858191997, 1.2049956775924129, 0.749338564312757, -3.0964052830488207,
              7825.468552788558, -834.309192911386, -1607.0133629288152, -1792.2811166784481, 184135.63220347272,
              125485.2815843337]],
 'vehicle': [[33810.104497437416, -15558.4599679585, -227865.0784704202, -151540.78951933343, 9052.63151432993,
              2047.8495851564771, -1672.4323532498115, -2177.2309708260814, 219252.93703052093,
              131567.98935359757],
             [23594.331655426096, 23626.341564051087, -202786.719173995, -126033.73791882765, 7826.361299321394,
              -834.1313558854124, -1606.9083203192833, -1792.3212004715429, 184144.85943469746,
              125478.81739371685]]}


@pytest.mark.parametrize("design", ["coupled", "vehicle"])
def test_multi_input_gains_match_50_digit_reference(design):
    """care_batch's multi-input gains against the 50-digit solution: measured normwise 1.4e-15
    (coupled) and 1.8e-15 (vehicle), elementwise 5.7e-15 / 2.7e-15; asserted 1e-11 normwise."""
    s = system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(), 20.0, n_modes=3)
    x = [s.length / 2]
    dm = control.multi_design_model(s, x, "road-aware", design)
    g = control.multi_design_gains(s, (1e8, 1e10, 1e12, 1e14), x, "road-aware", design)
    got = np.hstack([g.K[0, 0][:, dm.index], g.h[0, 0]])
    ref = np.array(_REF_50[design])
    assert np.max(np.abs(got - ref)) / np.max(np.abs(ref)) < 1e-11
