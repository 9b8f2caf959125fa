"""Vehicles with several axles (docs/model.md §17): half car, truck, tractor-trailer, generic form.

- Static wheel loads carry the weight and balance the moments (2-axle half car and truck,
  tractor-trailer about the tractor's centre of gravity), to 1e-9 relative.
- A 3-axle truck's loads equal a hand solution (rigid body on three series springs
  k_eff = k_s k_u / (k_s + k_u) plus the unsprung weights: vertical and moment equilibrium with
  the compatibility z + a_i theta), not the code's solve, to 1e-9 relative.
- Matrices symmetric, M positive definite, actuator columns = T^T, suspension rows = T.
- A symmetric half car (axles at +-a, I_b = m_b a^2, equal axles) has the natural frequencies of
  the quarter car with m_s = m_b / 2 (each twice), inerter included, to 1e-9 relative.
- Tractor-trailer hinge: the hinge's vertical displacement from either body's coordinates is the
  same for random coordinate vectors; the kinetic energy of the reduced mass matrix equals the
  bodies' energy computed in full coordinates.
- Each validation error is one ParameterError naming the field.
- A quarter car written as a generic vehicle gives QuarterCar's matrices and load exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from vbikit import vehicle
from vbikit.errors import ParameterError

G = vehicle.G
RTOL = 1e-9


def _weight(v):
    if isinstance(v, vehicle.TractorTrailer):
        return G * (v.m_tractor + v.m_trailer + sum(v.m_u))
    return G * (v.m_b + sum(v.m_u))


# ------------------------------------------------------------------ static loads

@pytest.mark.parametrize("v", [vehicle.HalfCar(), vehicle.Truck(), vehicle.TractorTrailer()],
                         ids=["half-car", "truck", "tractor-trailer"])
def test_static_loads_carry_the_weight(v):
    W = v.matrices().loads
    assert np.all(W > 0)
    assert W.sum() == pytest.approx(_weight(v), rel=RTOL)
    assert np.all(v.matrices(gravity=False).loads == 0.0)


@pytest.mark.parametrize("v", [vehicle.HalfCar(), vehicle.Truck(), vehicle.Truck(axles=(1.2, -2.0, -3.3),
                               m_u=700.0, k_s=1e6, c_s=1e4, b_s=0.0, k_u=3.5e6, c_u=0.0)],
                         ids=["half-car", "truck", "truck-3"])
def test_static_loads_balance_the_moment_about_the_cg(v):
    W = v.matrices().loads
    a, m_u = np.array(v.axles), np.array(v.m_u)
    # body moment about its CG: the suspension forces W_i - m_u,i g have no moment
    assert np.sum(a * (W - G * m_u)) == pytest.approx(0.0, abs=RTOL * _weight(v) * np.max(np.abs(a)))


def test_tractor_trailer_moment_about_the_tractor_cg():
    v = vehicle.TractorTrailer()
    W = v.matrices().loads
    x_r = v.hinge_tractor - v.hinge_trailer
    x = np.concatenate([v.tractor_axles, x_r + np.array(v.trailer_axles)])
    moment_of_weight = G * (v.m_trailer * x_r + np.sum(x * np.array(v.m_u)))
    assert np.sum(x * W) == pytest.approx(moment_of_weight, rel=RTOL)
    # and the trailer alone: its axles and the hinge carry it, the hinge force balances both bodies
    nt = len(v.tractor_axles)
    S_r = W[nt:] - G * np.array(v.m_u[nt:])  # suspension forces on the trailer
    hinge = G * v.m_trailer - S_r.sum()
    assert hinge > 0
    assert np.sum(np.array(v.trailer_axles) * S_r) + v.hinge_trailer * hinge == pytest.approx(0.0, abs=1e-6)


def test_three_axle_truck_matches_the_hand_solution():
    a = np.array([2.0, -1.5, -2.8])
    m_b, m_u = 12000.0, np.array([600.0, 900.0, 800.0])
    k_s, k_u = np.array([3e5, 8e5, 6e5]), np.array([1.5e6, 3e6, 2.5e6])
    v = vehicle.Truck(m_b=m_b, I_b=40000.0, axles=tuple(a), m_u=tuple(m_u), k_s=tuple(k_s), c_s=1e4,
                      b_s=(0.0, 50.0, 0.0), k_u=tuple(k_u), c_u=0.0)
    # hand solution: each suspension + tire is a series spring k_eff; the axle weight only compresses
    # its tire, which lowers the body point by m_u g / k_u. Suspension force on the body
    # S_i = -k_eff,i (z + a_i theta + m_u,i g / k_u,i); equilibrium sum S = m_b g, sum a S = 0.
    k_eff = k_s * k_u / (k_s + k_u)
    d0 = G * m_u / k_u
    A = np.array([[np.sum(k_eff), np.sum(k_eff * a)], [np.sum(k_eff * a), np.sum(k_eff * a * a)]])
    rhs = np.array([-m_b * G - np.sum(k_eff * d0), -np.sum(k_eff * a * d0)])
    z, th = np.linalg.solve(A, rhs)
    S = -k_eff * (z + a * th + d0)
    W_hand = S + G * m_u
    np.testing.assert_allclose(v.matrices().loads, W_hand, rtol=RTOL)
    # statically indeterminate: a stiffer middle axle takes more (the hand solution is not a lever rule)
    stiff = vehicle.Truck(m_b=m_b, I_b=40000.0, axles=tuple(a), m_u=tuple(m_u), k_s=(3e5, 2e6, 6e5), c_s=1e4,
                          b_s=0.0, k_u=tuple(k_u), c_u=0.0)
    assert stiff.matrices().loads[1] > W_hand[1] * 1.05


# ------------------------------------------------------------------ matrices

def _T_half(v):
    n = len(v.axles)
    T = np.zeros((n, 2 + n))
    T[:, 0], T[:, 1], T[np.arange(n), 2 + np.arange(n)] = 1.0, v.axles, -1.0
    return T


@pytest.mark.parametrize("v", [vehicle.HalfCar(b_s=(150.0, 250.0)), vehicle.Truck(b_s=300.0),
                               vehicle.TractorTrailer(b_s=(100, 200, 300, 300, 300)),
                               vehicle.GenericVehicle(actuators=[[1.0, -1.0]], suspensions=[[1.0, -1.0]],
                                                      suspension_wheel=[0])],
                         ids=["half-car", "truck", "tractor-trailer", "generic"])
def test_matrices_symmetric_mass_positive_definite(v):
    m = v.matrices()
    for A in (m.M, m.C, m.K):
        np.testing.assert_allclose(A, A.T, rtol=0, atol=1e-12 * np.max(np.abs(A)))
    assert np.linalg.eigvalsh(m.M)[0] > 0
    assert np.linalg.eigvalsh(m.K)[0] > -1e-9 * np.max(np.abs(m.K))  # springs only store energy
    np.testing.assert_allclose(m.actuators, m.suspensions.T)
    assert m.n_wheels == len(m.loads) == len(m.suspension_wheel) and m.offsets[0] == 0
    assert np.all(np.diff(m.offsets) <= 0)


def test_half_car_matrices_are_the_equations():
    v = vehicle.HalfCar(b_s=(150.0, 250.0))
    m, T = v.matrices(), _T_half(v)
    np.testing.assert_allclose(m.actuators, T.T)
    np.testing.assert_allclose(m.suspensions, T)
    np.testing.assert_allclose(m.M, np.diag([v.m_b, v.I_b, *v.m_u]) + T.T @ np.diag(v.b_s) @ T)
    np.testing.assert_allclose(m.K, T.T @ np.diag(v.k_s) @ T)
    np.testing.assert_allclose(m.C, T.T @ np.diag(v.c_s) @ T)
    assert m.wheels == (2, 3) and m.offsets[1] == pytest.approx(v.axles[1] - v.axles[0])
    assert [name for name, _ in m.accelerations] == ["body_acceleration", "pitch_acceleration"]


def test_symmetric_half_car_has_the_quarter_car_frequencies():
    a, m_b = 1.4, 1460.0 * 2
    qc = vehicle.QuarterCar()
    hc = vehicle.HalfCar(m_b=m_b, I_b=m_b * a**2, axles=(a, -a), m_u=qc.m_u, k_s=qc.k_s, c_s=qc.c_s,
                         b_s=qc.b_s, k_u=qc.k_u, c_u=qc.c_u)

    def eig(m):
        K = m.K.copy()
        for w, k in zip(m.wheels, m.k_u):
            K[w, w] += k
        return np.sort(np.linalg.eigvals(np.linalg.solve(m.M, K)).real)

    lam_q, lam_h = eig(qc.matrices()), eig(hc.matrices())
    np.testing.assert_allclose(lam_h, np.sort(np.repeat(lam_q, 2)), rtol=RTOL)
    # an unsymmetric inertia splits them again (the test can fail)
    other = vehicle.HalfCar(m_b=m_b, I_b=0.7 * m_b * a**2, axles=(a, -a), m_u=qc.m_u, k_s=qc.k_s,
                            c_s=qc.c_s, b_s=qc.b_s, k_u=qc.k_u, c_u=qc.c_u)
    assert not np.allclose(eig(other.matrices()), lam_h, rtol=1e-3)


def test_tractor_trailer_hinge_compatibility():
    v = vehicle.TractorTrailer(b_s=(100, 200, 300, 300, 300))
    m = v.matrices()
    rng = np.random.default_rng(13)
    (_, z_t), (_, th_t), (_, z_r_row), (_, th_r) = m.accelerations
    assert (z_t, th_t, th_r) == (0, 1, 2)
    for p in rng.standard_normal((20, m.n_dof)):
        z_r = z_r_row @ p  # the trailer's CG, read like its acceleration output
        from_tractor = p[z_t] + v.hinge_tractor * p[th_t]
        from_trailer = z_r + v.hinge_trailer * p[th_r]
        assert from_tractor == pytest.approx(from_trailer, rel=1e-12, abs=1e-12)
    # the reduced mass matrix stores the bodies' kinetic energy (b_s = 0: masses only)
    plain = vehicle.TractorTrailer().matrices()
    for pd in rng.standard_normal((5, m.n_dof)):
        z_r = plain.accelerations[2][1] @ pd
        energy = (v.m_tractor * pd[0]**2 + v.I_tractor * pd[1]**2 + v.m_trailer * z_r**2
                  + v.I_trailer * pd[2]**2 + np.sum(np.array(v.m_u) * pd[3:]**2))
        assert pd @ plain.M @ pd == pytest.approx(energy, rel=1e-12)


def test_tractor_trailer_suspension_rows_read_each_body():
    v = vehicle.TractorTrailer()
    m, L = v.matrices(), v.hinge_map()
    rng = np.random.default_rng(3)
    p = rng.standard_normal(m.n_dof)
    q = L @ p  # [z_t, th_t, z_r, th_r, u]
    nt = len(v.tractor_axles)
    for i in range(m.suspensions.shape[0]):
        body, a = (0, v.tractor_axles[i]) if i < nt else (2, v.trailer_axles[i - nt])
        assert m.suspensions[i] @ p == pytest.approx(q[body] + a * q[body + 1] - q[4 + i], rel=1e-12, abs=1e-12)
    assert m.wheels == tuple(range(3, 3 + 5))
    np.testing.assert_allclose(m.offsets, [0.0, -3.0, -10.6, -11.7, -12.8])


def test_three_plus_two_tractor_trailer():
    v = vehicle.TractorTrailer(tractor_axles=(0.6, -2.4, -3.7), trailer_axles=(-3.0, -4.3), m_u=800.0,
                               k_s=8e5, c_s=1e4, b_s=0.0, k_u=3e6, c_u=1e4)
    m = v.matrices()
    assert m.n_wheels == 5 and m.n_dof == 8
    assert m.loads.sum() == pytest.approx(G * (v.m_tractor + v.m_trailer + 5 * 800.0), rel=RTOL)


def test_scalar_and_list_per_axle_values():
    v = vehicle.HalfCar(m_u=[40, 45], k_s=20000, c_u=0)
    assert v.m_u == (40.0, 45.0) and v.k_s == (20000.0, 20000.0) and isinstance(v.axles, tuple)
    assert vehicle.vehicle_keys("half-car") == ("m_b", "I_b", "axles", "m_u", "k_s", "c_s", "b_s", "k_u", "c_u", "h_cg")
    assert vehicle.vehicle_keys("truck") == vehicle.vehicle_keys("half-car")
    assert {"M", "C", "K", "wheels", "gravity", "suspension_wheel"} <= set(vehicle.vehicle_keys("generic"))


# ------------------------------------------------------------------ generic

def test_generic_quarter_car_equals_quarter_car():
    qc = vehicle.QuarterCar(m_s=1200.0, m_u=90.0, k_s=3e4, c_s=2000.0, b_s=250.0, k_u=2e6, c_u=500.0)
    ref = qc.matrices()
    gv = vehicle.GenericVehicle(M=ref.M.tolist(), C=ref.C.tolist(), K=ref.K.tolist(), wheels=[1], offsets=[0.0],
                                k_u=[2e6], c_u=[500.0], gravity=[1200.0, 90.0], actuators=[[1.0, -1.0]],
                                accelerations=[["body_acceleration", 0]], suspensions=[[1.0, -1.0]],
                                suspension_wheel=[0])
    m = gv.matrices()
    for k in ("M", "C", "K", "offsets", "k_u", "c_u", "actuators", "suspensions"):
        np.testing.assert_array_equal(getattr(m, k), getattr(ref, k), err_msg=k)
    # the load by the solve (K + K_t) u = -g m equals (m_s + m_u) g up to rounding
    np.testing.assert_allclose(m.loads, ref.loads, rtol=1e-14)
    assert m.wheels == ref.wheels and m.accelerations == ref.accelerations and m.suspension_wheel == (0,)
    assert m.load == pytest.approx((1200.0 + 90.0) * G, rel=1e-14)
    # defaults: the paper's quarter car
    d = vehicle.GenericVehicle().matrices()
    np.testing.assert_array_equal(d.M, vehicle.QuarterCar().matrices().M)
    assert d.dof_names == ("q_0", "q_1") and d.actuators.shape == (2, 0) and d.accelerations == (("body_acceleration", 0),)
    np.testing.assert_allclose(d.loads, vehicle.QuarterCar().matrices().loads, rtol=1e-14)


def test_generic_half_car_reproduces_the_half_car():
    hc = vehicle.HalfCar(b_s=(100.0, 120.0))
    ref = hc.matrices()
    gv = vehicle.GenericVehicle(M=ref.M.tolist(), C=ref.C.tolist(), K=ref.K.tolist(), wheels=[2, 3],
                                offsets=ref.offsets.tolist(), k_u=list(hc.k_u), c_u=list(hc.c_u),
                                gravity=[hc.m_b, 0.0, *hc.m_u], actuators=ref.actuators.T.tolist(),
                                accelerations=[["body_acceleration", 0], ["pitch_acceleration", 1]],
                                suspensions=ref.suspensions.tolist(), suspension_wheel=[0, 1], dof_names=ref.dof_names)
    np.testing.assert_allclose(gv.matrices().loads, ref.loads, rtol=1e-12)



def test_generic_suspensions_from_a_scenario():
    """A scenario's numbers are floats (config._param): suspension_wheel = [0, 1] was refused as "[0.0, 1.0] must
    give ... a contact point", so no generic vehicle of a TOML file had suspensions (benchmarks/bench_combinations.py)."""
    from vbikit import config

    T = [[1.0, 1.3, -1.0, 0.0], [1.0, -1.5, 0.0, -1.0]]
    K = (np.array(T).T @ np.diag([18000.0, 22000.0]) @ np.array(T)).tolist()
    s = config.from_dict({"vehicle": {"model": "generic", "M": np.diag([690.0, 1222.0, 40.0, 45.0]).tolist(),
                                      "C": np.zeros((4, 4)).tolist(), "K": K, "wheels": [2, 3], "offsets": [0.0, -2.8],
                                      "k_u": [2e5, 2e5], "c_u": [0.0, 0.0], "gravity": [690.0, 0.0, 40.0, 45.0],
                                      "actuators": T, "suspensions": T, "suspension_wheel": [0, 1]}})
    vm = s.fleet[0].vehicle.matrices()
    assert vm.suspension_wheel == (0, 1) and all(type(j) is int for j in vm.suspension_wheel)
    np.testing.assert_array_equal(vm.suspensions, T)


# ------------------------------------------------------------------ validation

BAD = [
    (vehicle.HalfCar, dict(axles=(1.0,)), "vehicle.axles"),
    (vehicle.HalfCar, dict(axles=(-1.5, 1.3)), "vehicle.axles"),
    (vehicle.HalfCar, dict(axles=(1.0, 1.0)), "vehicle.axles"),
    (vehicle.HalfCar, dict(axles=[1.0, "x"]), "vehicle.axles"),
    (vehicle.HalfCar, dict(m_b=0.0), "vehicle.m_b"),
    (vehicle.HalfCar, dict(I_b=-5.0), "vehicle.I_b"),
    (vehicle.HalfCar, dict(m_u=(40.0,)), "vehicle.m_u"),
    (vehicle.HalfCar, dict(m_u=(40.0, 0.0)), "vehicle.m_u"),
    (vehicle.HalfCar, dict(k_s=(1e4, -1.0)), "vehicle.k_s"),
    (vehicle.HalfCar, dict(k_s=0.0), "vehicle.k_s"),
    (vehicle.HalfCar, dict(c_s=(1e3, -1.0)), "vehicle.c_s"),
    (vehicle.HalfCar, dict(b_s=-1.0), "vehicle.b_s"),
    (vehicle.HalfCar, dict(k_u=(2e5, 2e5, 2e5)), "vehicle.k_u"),
    (vehicle.HalfCar, dict(c_u=float("nan")), "vehicle.c_u"),
    (vehicle.Truck, dict(axles=(3.0, 1.0, -1.0, -2.0), m_u=700.0, k_s=1e6, c_s=1e3, b_s=0.0, k_u=3e6, c_u=0.0),
     "vehicle.axles"),
    (vehicle.TractorTrailer, dict(m_trailer=0.0), "vehicle.m_trailer"),
    (vehicle.TractorTrailer, dict(I_tractor=-1.0), "vehicle.I_tractor"),
    (vehicle.TractorTrailer, dict(tractor_axles=(0.5,)), "vehicle.tractor_axles"),
    (vehicle.TractorTrailer, dict(trailer_axles=(-4.0, -2.9, -1.8)), "vehicle.trailer_axles"),
    (vehicle.TractorTrailer, dict(trailer_axles=(7.0, -2.9, -4.0)), "vehicle.hinge_trailer"),
    (vehicle.TractorTrailer, dict(hinge_tractor=2.0, hinge_trailer=2.0, trailer_axles=(1.5, -2.9, -4.0)),
     "vehicle.trailer_axles"),
    (vehicle.TractorTrailer, dict(hinge_tractor=float("inf")), "vehicle.hinge_tractor"),
    (vehicle.TractorTrailer, dict(m_u=(700.0, 1100.0)), "vehicle.m_u"),
    (vehicle.TractorTrailer, dict(k_u=(1.75e6, -3.5e6, 3.5e6, 3.5e6, 3.5e6)), "vehicle.k_u"),
    (vehicle.GenericVehicle, dict(M=[[1.0, 0.0]]), "vehicle.M"),
    (vehicle.GenericVehicle, dict(M=[[1.0, 0.0], [0.0, 0.0]]), "vehicle.M"),
    (vehicle.GenericVehicle, dict(M=[[1.0, 0.0], [0.0, -1.0]]), "vehicle.M"),
    (vehicle.GenericVehicle, dict(K=[[1.0, 2.0], [0.0, 1.0]]), "vehicle.K"),
    (vehicle.GenericVehicle, dict(C=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "vehicle.C"),
    (vehicle.GenericVehicle, dict(K=[["a", 0.0], [0.0, 1.0]]), "vehicle.K"),
    (vehicle.GenericVehicle, dict(wheels=[2]), "vehicle.wheels"),
    (vehicle.GenericVehicle, dict(wheels=[1, 1], offsets=[0.0, -1.0], k_u=[1e6, 1e6], c_u=[0.0, 0.0]),
     "vehicle.wheels"),
    (vehicle.GenericVehicle, dict(wheels=[1.5]), "vehicle.wheels"),
    (vehicle.GenericVehicle, dict(offsets=[0.0, -1.0]), "vehicle.offsets"),
    (vehicle.GenericVehicle, dict(offsets=[1.0]), "vehicle.offsets"),
    (vehicle.GenericVehicle, dict(wheels=[0, 1], offsets=[0.0, 1.0], k_u=[1e6, 1e6], c_u=[0.0, 0.0]),
     "vehicle.offsets"),
    (vehicle.GenericVehicle, dict(k_u=[1e6, 1e6]), "vehicle.k_u"),
    (vehicle.GenericVehicle, dict(k_u=[0.0]), "vehicle.k_u"),
    (vehicle.GenericVehicle, dict(c_u=[-1.0]), "vehicle.c_u"),
    (vehicle.GenericVehicle, dict(gravity=[1.0]), "vehicle.gravity"),
    (vehicle.GenericVehicle, dict(actuators=[[1.0, -1.0, 0.0]]), "vehicle.actuators"),
    (vehicle.GenericVehicle, dict(accelerations=[["body_acceleration", 5]]), "vehicle.accelerations"),
    (vehicle.GenericVehicle, dict(suspensions=[[1.0, -1.0], [1.0, 0.0]], suspension_wheel=[0]),
     "vehicle.suspension_wheel"),
    (vehicle.GenericVehicle, dict(suspensions=[[1.0, -1.0]]), "vehicle.suspension_wheel"),
    (vehicle.GenericVehicle, dict(suspensions=[[1.0, -1.0]], suspension_wheel=[3]), "vehicle.suspension_wheel"),
    (vehicle.GenericVehicle, dict(dof_names=["a"]), "vehicle.dof_names"),
]


@pytest.mark.parametrize("cls,kw,field", BAD, ids=[f"{c.__name__}-{f}-{i}" for i, (c, _, f) in enumerate(BAD)])
def test_validation_names_the_field(cls, kw, field):
    with pytest.raises(ParameterError) as e:
        cls(**kw)
    msg = str(e.value)
    assert field in msg and "\n" not in msg


def test_generic_unsupported_body_is_one_error():
    # a free mass with no spring to the wheel: K + K_t singular -> the loads are undefined
    with pytest.raises(ParameterError, match="vehicle.K"):
        vehicle.GenericVehicle(K=[[0.0, 0.0], [0.0, 0.0]]).matrices()
    assert np.all(vehicle.GenericVehicle(K=[[0.0, 0.0], [0.0, 0.0]]).matrices(gravity=False).loads == 0)


def test_acceleration_row_is_checked():
    m = vehicle.HalfCar().matrices()
    with pytest.raises(ParameterError, match="one per degree of freedom"):
        vehicle.VehicleMatrices(M=m.M, C=m.C, K=m.K, wheels=m.wheels, offsets=m.offsets, k_u=m.k_u, c_u=m.c_u,
                                actuators=m.actuators, loads=m.loads, accelerations=(("x", np.ones(3)),),
                                suspensions=m.suspensions, suspension_wheel=m.suspension_wheel,
                                dof_names=m.dof_names)
