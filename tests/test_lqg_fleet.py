"""LQG on several vehicles: each vehicle its own filter and regulator, the fleet's law their block-diagonal
stack (control/lqg_general.py ``feedback_fleet``, docs/model.md §21 "Several vehicles").

1. A fleet of one vehicle through the fleet path is the vehicle's own LQG crossing (its sensor rows made
   from the vehicle alone on the bridge, not from the plan's rows), with lift-off.
2. Three half cars far apart: each vehicle of the convoy, while nothing it does differs from being alone
   (the first across the bridge, the others on the approach road), gives the crossing of that vehicle alone
   with the noise stream the convoy gives it.
3. Two half cars with every vehicle state measured, noise -> 0, on the approach road: the convoy's LQG tends
   to the full-state MultiLQR designed on the whole convoy at once (block-diagonal up to rounding), linearly
   in the noise.
4. Lift-off on a convoy: the forces applied are the regulator's on the stacked filter replayed in numpy on
   the recorded outputs (the vehicles' sensor rows are the plan's output rows, on the bridge too).
5. Noise streams per vehicle; the scenario path and the CLI; bad input one line, exit code 2.
"""

import json
from dataclasses import fields, replace

import numpy as np
import pytest

from vbikit import bridge, cli, config, control, road, simulate, system, vehicle
from vbikit.control.lqg_general import FleetEstimatorFeedback, fleet_designs, fleet_parts
from vbikit.errors import ParameterError

DT = 1e-3
SENS = ("body_acceleration", "pitch_acceleration", "suspension_travel")
HALF = vehicle.HalfCar(c_s=300.0)


@pytest.fixture(scope="module")
def paper():
    beam = bridge.paper_beam()
    return beam, bridge.modes(beam, 5)


def convoy(paper, starts, v=HALF, speed=20.0):
    beam, md = paper
    return system.coupled_system(beam, modes=md, fleet=[system.Placed(v, x, speed) for x in starts])


def alone(paper, v=HALF, speed=20.0):
    beam, md = paper
    return system.coupled_system(beam, v, speed, modes=md)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_a_fleet_of_one_is_the_vehicle_alone(paper):
    """Lift-off on class E (wheels fly): the fleet path's sensor rows come from the vehicle alone on the bridge
    at its positions, the plain path's from the plan's own output rows. Measured: bit-identical (1,138 airborne
    wheel-steps)."""
    prof = road.harmonic_profiles(road.RoadSpec("E"), seeds=[2])
    law = control.LQG(sensors=SENS, design="vehicle", seed=5)
    p1 = simulate.prepare(convoy(paper, [-10.0]), DT, lift_off=True)
    p0 = simulate.prepare(alone(paper), DT, -10.0, lift_off=True)
    fb1, fb0 = law.feedback(p1), law.feedback(p0)
    assert isinstance(fb1, FleetEstimatorFeedback) and not isinstance(fb0, FleetEstimatorFeedback)
    assert fb1.sensors == fb0.sensors == ("body_acceleration", "pitch_acceleration", "suspension_travel_1",
                                          "suspension_travel_2")
    a, b = simulate.simulate(p1, prof, fb1), simulate.simulate(p0, prof, fb0)
    assert b.airborne.sum() > 100 and np.array_equal(a.airborne, b.airborne)
    assert a.names == b.names
    worst = max(_rel(a.histories[k], b.histories[k]) for k in b.names if np.abs(b.histories[k]).max() > 0)
    assert worst < 1e-12


def _names(k: int) -> dict:
    """Vehicle ``k``'s (from 0) outputs in a convoy of half cars -> the names of the vehicle alone."""
    return {f"body_acceleration_{k + 1}": "body_acceleration", f"pitch_acceleration_{k + 1}": "pitch_acceleration",
            f"suspension_travel_{2 * k + 1}": "suspension_travel_1", f"suspension_travel_{2 * k + 2}":
            "suspension_travel_2", f"actuator_force_{2 * k + 1}": "actuator_force_1",
            f"actuator_force_{2 * k + 2}": "actuator_force_2"}


def test_each_vehicle_of_a_far_apart_convoy_is_that_vehicle_alone(paper):
    """Three half cars 60 m apart (one on the span at a time). The first until the second reaches the span, the
    second and third until they reach it (on the rigid approach road: the bridge's motion does not reach them),
    equal the vehicle alone, its noise drawn from the stream the convoy gives it ((seed, b) for the first,
    (seed, b, v) for vehicle v). Measured: 7.9e-14 (the first, its whole crossing, and the bridge) of each output's
    peak; the others (3.5 s and 6.5 s of approach) bit-identical (the copies share one design)."""
    H, x0 = 60.0, -10.0
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0])
    law = control.LQG(sensors=SENS, design="vehicle", seed=3)
    pf = simulate.prepare(convoy(paper, [x0, x0 - H, x0 - 2 * H]), DT)
    fb = law.feedback(pf)
    assert fb.vehicles == ((1, 4), (2, 4), (3, 4)) and fb.Phi.shape == (3 * 10, 3 * 10)
    assert fb.sensors[4:8] == ("body_acceleration_2", "pitch_acceleration_2", "suspension_travel_3",
                               "suspension_travel_4")
    rf = simulate.simulate(pf, prof, fb)
    L = pf.system.length
    enters = [int(np.argmax(pf.X[:, 2 * k] >= 0.0)) for k in range(3)]  # the step vehicle k's front reaches the span
    for k in range(3):
        pk = simulate.prepare(alone(paper), DT, x0 - k * H)
        f1 = law.feedback(pk)
        fk = FleetEstimatorFeedback(**{f.name: getattr(f1, f.name) for f in fields(f1)}, vehicles=((k + 1, 4),))
        rk = simulate.simulate(pk, prof, fk)
        n = min(rk.t.size, enters[1]) if k == 0 else enters[k]
        assert n > 1000
        names = dict(_names(k), **({"bridge_midspan_displacement": "bridge_midspan_displacement",
                                    "bridge_midspan_moment": "bridge_midspan_moment"} if k == 0 else {}))
        for kf, ka in names.items():
            assert _rel(rf.histories[kf][0, :n], rk.histories[ka][0, :n]) < 1e-12, (k, kf)
        if k == 0:
            assert pk.X[n - 1, 1] > L  # the first's whole crossing is compared
    # the noise streams differ between the vehicles
    v = fb.noise([0], pf.nt)[0]
    assert np.abs(np.corrcoef(v[:, 0], v[:, 4])[0, 1]) < 0.05


@pytest.mark.parametrize("noise, tol", [(1e-6, 2e-3), (1e-8, 2e-5)])
def test_a_convoy_with_every_state_measured_tends_to_its_multi_lqr(paper, noise, tol):
    """Two half cars 15 m apart on 40 m of approach road (every contact point on the rigid deck: the filters'
    model is the plant), every vehicle state and the tire deflections measured: the largest difference from
    the full-state vehicle-design MultiLQR of the whole convoy (one Riccati equation over both vehicles, the
    paper's weights per kind of one half car) relative to its peak. Measured: noise 1e-6: 7.6e-4 (the worst
    of body, pitch and the four forces of both vehicles; 4.3e-4 the best); 1e-8: 8.3e-6 (linear in the noise)."""
    pf = simulate.prepare(convoy(paper, [-40.0, -55.0]), DT, t_after=0.0)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0])
    w = control.LQR().multi(simulate.prepare(alone(paper), DT, -40.0)).weights  # one half car's weights per kind
    lqr = simulate.simulate(pf, prof, control.MultiLQR(weights=w, design="vehicle", schedule="constant").feedback(pf))
    law = control.LQG(sensors=("vehicle_states", "tire_deflection"), noise=(noise, noise))
    fb = law.feedback(pf)
    assert fb.sensors[8:10] == ("tire_deflection_1", "tire_deflection_2") and len(fb.sensors) == 2 * 10
    assert fb.sensors[10] == "z_b_2"
    lqg = simulate.simulate(pf, prof, fb)
    off = np.all(pf.X < 0.0, axis=1)
    assert off.sum() > 1500
    worst = 0.0
    for k in ("body_acceleration_1", "body_acceleration_2", "pitch_acceleration_1", "pitch_acceleration_2",
              "actuator_force_1", "actuator_force_2", "actuator_force_3", "actuator_force_4"):
        a, b = lqg.histories[k][0, off], lqr.histories[k][0, off]
        worst = max(worst, np.abs(a - b).max() / np.abs(b).max())
    assert worst < tol
    assert worst > tol / 100  # the noise's effect, not a coincidence of the two laws


MIXED = [(HALF, -5.0, 20.0), (vehicle.MovingForce(P=2e4), -15.0, 22.0), (vehicle.QuarterCar(), -25.0, 18.0)]


@pytest.mark.parametrize("mixed", [False, True], ids=["two half cars", "half car, moving force, quarter car"])
def test_lift_off_convoy_forces_are_the_regulators_on_the_replayed_filter(paper, mixed):
    """Class E with lift-off, the vehicles on the span together: two half cars 10 m apart, or a half car, a moving
    force and a quarter car at 20, 22 and 18 m/s (the force carries no law; the cars' contact points are 1-2 and
    4). Replaying the stacked filter in numpy on the recorded outputs named by the sensors plus the case's noise,
    with the recorded forces, the recorded forces are ``-K x_hat``. Measured: 8.3e-14 and 1.9e-14 of their peak
    (1,943 and 3,973 airborne wheel-steps); the contact forces never pull."""
    beam, md = paper
    if mixed:
        sy = system.coupled_system(beam, modes=md, fleet=[system.Placed(*p) for p in MIXED])
        sens = ("body_acceleration", "suspension_travel")
    else:
        sy, sens = convoy(paper, [-5.0, -15.0]), SENS
    pf = simulate.prepare(sy, DT, lift_off=True)
    prof = road.harmonic_profiles(road.RoadSpec("E"), seeds=[0])
    fb = control.LQG(sensors=sens, design="vehicle").feedback(pf)
    m = pf.system.vehicle.actuators.shape[1]
    if mixed:
        assert fb.vehicles == ((1, 3), (3, 2)) and fb.sensors[3:] == ("body_acceleration_2", "suspension_travel_4")
        assert sorted(int(-j - 1) for j in fb.index if j < 0) == [0, 1, 3]  # the road under the cars' wheels
    res = simulate.simulate(pf, prof, fb)
    assert res.airborne.sum() > 100
    assert min(res.histories[f"contact_force_{j + 1}"].min() for j in range(pf.system.vehicle.n_wheels)) >= -1e-9
    E = simulate.road_inputs(pf, prof)
    z0 = pf.general.s0 @ E[0, 0::2, 0]
    xh = np.array([z0[j] if j >= 0 else E[0, 2 * (-j - 1), 0] for j in fb.index])
    y = np.stack([res.histories[s][0] for s in fb.sensors], axis=1) + fb.noise([0], pf.nt)[0]
    F = np.stack([res.histories[f"actuator_force_{a + 1}"][0] for a in range(m)], axis=1)
    err = np.zeros(pf.nt)
    for k in range(pf.nt - 1):
        xh = fb.Phi @ xh + fb.Gamma0 @ np.r_[F[k], y[k]] + fb.Gamma1 @ np.r_[F[k + 1], y[k + 1]]
        err[k + 1] = np.abs(F[k + 1] + fb.K[0] @ xh).max()
    assert err.max() / np.abs(F).max() < 1e-9
    if mixed:  # a sensor one of the vehicles does not have: one line naming it
        with pytest.raises(ParameterError, match=r"^vehicle 3 of the fleet \(u_s, u_u\): state 'pitch_acceleration'"):
            control.LQG(sensors=SENS, design="vehicle").feedback(pf)


def test_the_vehicles_designs_and_noise_streams(paper):
    """Each vehicle's design is the design it has alone (the same gains and filter); vehicle 1's noise is the
    vehicle's alone, the others' their own streams; the noise of a case does not depend on the batch."""
    pf = simulate.prepare(convoy(paper, [-10.0, -30.0]), DT)
    law = control.LQG(sensors=SENS, design="vehicle", seed=7)
    parts = fleet_parts(pf.system)
    assert [p.number for p in parts] == [1, 2] and [p.actuators.tolist() for p in parts] == [[0, 1], [2, 3]]
    d0 = law.design_on(simulate.prepare(alone(paper), DT, -10.0))
    for _, d in fleet_designs(law, pf):
        np.testing.assert_allclose(d.K, d0.K, rtol=1e-12, atol=1e-12 * np.abs(d0.K).max())
        np.testing.assert_allclose(d.Phi, d0.Phi, rtol=1e-12, atol=1e-14)
    fb = law.feedback(pf)
    v = fb.noise([0, 1], pf.nt)
    single = law.feedback(simulate.prepare(alone(paper), DT, -10.0))
    assert np.array_equal(v[:, :single.C_y.shape[0], :4], single.noise([0, 1], single.C_y.shape[0]))
    assert np.array_equal(fb.noise([1], pf.nt), v[1:])
    assert not np.allclose(v[0, :, 4:], v[0, :, :4])
    with pytest.raises(ParameterError, match="one design per vehicle"):
        law.design_on(pf)
    # wheel speeds on a vehicle form built by hand (not system.fleet_matrices'): one vehicle
    one = alone(paper)
    assert fleet_parts(replace(one, speeds=np.full(2, 20.0))) is None
    with pytest.raises(ParameterError, match="add up to the 8 sensors"):
        FleetEstimatorFeedback(**{f.name: getattr(fb, f.name) for f in fields(fb) if f.name != "vehicles"},
                               vehicles=((1, 4),))


TOML = """
[simulation]
dt = 0.001
[controller]
kind = "lqg"
design = "vehicle"
sensors = ["body_acceleration", "pitch_acceleration", "suspension_travel"]
[[vehicles]]
model = "half-car"
count = 2
headway = 12.0
"""


def test_lqg_on_a_convoy_through_the_config_and_cli(tmp_path, capsys):
    """``[controller] kind = "lqg"`` on ``[[vehicles]] count = 2`` runs (was refused), with the vehicle-only and
    with the coupled design (each car's own, the bridge with that car on it), half cars and quarter cars."""
    s = config.loads(TOML)
    assert isinstance(config.build_controller(s), control.LQG)
    f = tmp_path / "lqg.toml"
    f.write_text(TOML)
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert all(d["rms"][f"actuator_force_{a}"] > 0.0 for a in (1, 2, 3, 4))
    f.write_text(TOML.replace('design = "vehicle"', 'design = "coupled"'))  # each car's coupled design (2026-12-25)
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    dc = json.loads(capsys.readouterr().out)
    assert all(dc["rms"][f"actuator_force_{a}"] > 0.0 for a in (1, 2, 3, 4))
    # the designs differ (the bridge modes in the filter and regulator): by far more than rounding, 1e-9
    assert abs(dc["rms"]["actuator_force_1"] / d["rms"]["actuator_force_1"] - 1.0) > 1e-9
    q = (TOML.replace('design = "vehicle"', 'design = "coupled"').replace('"half-car"', '"quarter-car"')
         .replace('"pitch_acceleration", ', ""))
    f.write_text(q)
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["rms"]["actuator_force_1"] > 0.0 and d["rms"]["actuator_force_2"] > 0.0
