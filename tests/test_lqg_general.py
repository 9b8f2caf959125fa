"""LQG on general plans: several actuators, several contact points, lift-off (control/lqg_general.py,
the one loop simulate/loop.py, docs/model.md §21 "Several actuators", §22).

1. A quarter car on a general plan (lift-off allowed, a class A road that never lifts the wheel) gives the
   one-wheel LQG kernel's numbers.
2. Half car: separation principle of the design; its regulator rows are the multi-input vehicle design's.
3. Half car with every vehicle state and the tire deflections measured with negligible noise, on the
   approach road: the crossing tends to the full-state MultiLQR's, linearly in the noise.
4. Lift-off (class E, both wheels fly): the forces the kernel applied are the regulator's on the estimate
   of a filter replayed in numpy on the recorded sensor outputs (the new level solved exactly with the
   airborne corrections).
5. Noise seeded and reproducible; the config and the CLI.
"""

import json

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from vbikit import bridge, cli, config, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError

DT = 5e-4
SENS = ("body_acceleration", "pitch_acceleration", "suspension_travel")


@pytest.fixture(scope="module")
def paper():
    beam = bridge.paper_beam()
    return beam, bridge.modes(beam, 5)


@pytest.fixture(scope="module")
def half(paper):
    beam, md = paper
    return system.coupled_system(beam, vehicle.HalfCar(c_s=300.0), 20.0, modes=md)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("law", [control.LQG(), control.LQG(sensors=("body_acceleration", "wheel_acceleration",
                                                                        "suspension_travel"), force_limit=1500.0)])
def test_quarter_car_on_a_general_plan_is_the_one_wheel_kernel(paper, law):
    """Measured: 1.2e-14 (default sensors) and 1.4e-13 (three sensors, the force clipped at about half the
    steps) of each output's peak; the same clipped steps."""
    beam, md = paper
    sq = system.coupled_system(beam, vehicle.QuarterCar(), 20.0, modes=md)
    p1, p2 = simulate.prepare(sq, DT, -10.0), simulate.prepare(sq, DT, -10.0, lift_off=True)
    prof = road.harmonic_profiles(road.RoadSpec("A"), seeds=[4, 5])
    a = simulate.simulate(p1, prof, law.feedback(p1))
    fb2 = law.feedback(p2)
    assert p2.general is not None and isinstance(fb2, system.GeneralEstimatorFeedback)
    b = simulate.simulate(p2, prof, fb2)
    assert a.names == b.names and b.airborne.sum() == 0
    assert max(_rel(b.histories[k], a.histories[k]) for k in a.names if np.abs(a.histories[k]).max() > 0) < 1e-10
    assert np.array_equal(a.saturated, b.saturated)
    assert (a.saturated.sum() > 0) == (law.force_limit is not None)


def _pole_distance(a, b) -> float:
    d = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    i, j = linear_sum_assignment(d)
    return float(d[i, j].max())


@pytest.mark.parametrize("reading", ["road-aware", "road-blind"])
def test_half_car_separation_principle_and_the_regulator(half, reading):
    """Measured (road-aware: 10 + 10 poles, the largest 4.2e2 1/s): the closed-loop poles of the model with the
    compensator are the regulator's and the estimator's to 2.7e-14 of the largest; the regulator rows are
    the multi-input vehicle design's (the paper's weights per kind, ``LQR.multi``)."""
    plan = simulate.prepare(half, DT)
    d = control.LQG(sensors=SENS, design="vehicle", reading=reading).design_on(plan)
    m, nw = 2, 2
    assert d.K.shape[1] == m and d.B.shape[1] == m and d.C_y.shape[0] == 4
    reg = np.linalg.eigvals(d.A - d.B @ d.K[0])
    est = np.linalg.eigvals(d.A - d.filter.L[0] @ d.C_y)
    union = np.r_[reg, est]
    scale = np.abs(union).max()
    assert _pole_distance(d.compensator.poles[0], union) <= 1e-10 * scale
    assert np.all(union.real < 0) and d.filter.ok[0] and d.gains.ok[0]
    g = control.MultiLQR(reading=reading, design="vehicle", schedule="constant").gains(plan)
    zc = d.index >= 0
    np.testing.assert_allclose(d.K[0][:, zc], g.K[0, -1][:, d.index[zc]], rtol=1e-12, atol=1e-12 * np.abs(d.K).max())
    if reading == "road-aware":
        assert np.array_equal(d.index[~zc], -(np.arange(nw) + 1))
        np.testing.assert_allclose(d.K[0][:, ~zc], g.h[0, -1], rtol=1e-12)


@pytest.mark.parametrize("noise, tol", [(1e-6, 2e-3), (1e-8, 2e-5)])
def test_half_car_all_states_measured_tends_to_the_multi_lqr(half, noise, tol):
    """Measured on the approach road (x_c < 0, 40 m, both wheels on a rigid deck: the filter's model is the
    plant), the largest difference from the full-state vehicle-design MultiLQR relative to its peak: noise
    1e-6 (m, m/s): body 5.3e-4, pitch 5.5e-4, forces 7.5e-4 and 6.9e-4; 1e-8: 6.8e-6, 5.0e-6, 7.4e-6, 7.9e-6
    (linear in the noise)."""
    plan = simulate.prepare(half, DT, x_start=-40.0, t_after=0.0)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0])
    lqr = simulate.simulate(plan, prof, control.MultiLQR(design="vehicle", schedule="constant").feedback(plan))
    law = control.LQG(sensors=("vehicle_states", "tire_deflection"), noise=(noise, noise))
    fb = law.feedback(plan)
    assert fb.sensors[-2:] == ("tire_deflection_1", "tire_deflection_2") and len(fb.sensors) == 2 * 4 + 2
    lqg = simulate.simulate(plan, prof, fb)
    off = plan.x_c < 0
    for k in ("body_acceleration", "pitch_acceleration", "actuator_force_1", "actuator_force_2", "suspension_travel_2"):
        a, b = lqg.histories[k][0, off], lqr.histories[k][0, off]
        assert np.abs(a - b).max() / np.abs(b).max() < tol, k


def test_lift_off_the_forces_are_the_regulators_on_the_replayed_filter(half):
    """Class E lifts both wheels (about 1,300 airborne steps); the sensors are outputs of the plan, so the
    filter can be replayed in numpy on the recorded outputs plus the case's noise, with the recorded forces.
    Measured: the recorded forces equal ``-K x_hat`` of the replayed estimate to 1e-12 of their peak; the
    contact forces never pull."""
    plan = simulate.prepare(half, DT, lift_off=True)
    prof = road.harmonic_profiles(road.RoadSpec("E"), seeds=[0])
    fb = control.LQG(sensors=SENS, design="vehicle").feedback(plan)
    res = simulate.simulate(plan, prof, fb)
    assert res.airborne.sum() > 500
    assert min(res.histories[f"contact_force_{j}"].min() for j in (1, 2)) >= -1e-9
    E = simulate.road_inputs(plan, prof)
    z0 = plan.general.s0 @ E[0, 0::2, 0]
    xh = np.array([z0[j] if j >= 0 else E[0, 2 * (-j - 1), 0] for j in fb.index])
    y = np.stack([res.histories[s][0] for s in fb.sensors], axis=1) + fb.noise([0], plan.nt)[0]
    F = np.stack([res.histories[f"actuator_force_{a}"][0] for a in (1, 2)], axis=1)
    err = np.zeros(plan.nt)
    for k in range(plan.nt - 1):
        xh = fb.Phi @ xh + fb.Gamma0 @ np.r_[F[k], y[k]] + fb.Gamma1 @ np.r_[F[k + 1], y[k + 1]]
        err[k + 1] = np.abs(F[k + 1] + fb.K[0] @ xh).max()
    assert err.max() / np.abs(F).max() < 1e-9


def test_noise_is_seeded_and_reproducible(half):
    plan = simulate.prepare(half, DT)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0, 1])
    law = control.LQG(sensors=SENS, design="vehicle", seed=3)
    fb = law.feedback(plan)
    a = simulate.simulate(plan, prof, fb)
    b = simulate.simulate(plan, prof, law.feedback(plan), chunk=1, workers=2)
    c = simulate.simulate(plan, prof, control.LQG(sensors=SENS, design="vehicle", seed=4).feedback(plan))
    for k in a.names:
        assert np.array_equal(a.histories[k], b.histories[k])
    assert not np.array_equal(a.histories["actuator_force_1"], c.histories["actuator_force_1"])
    assert np.array_equal(fb.noise([1], plan.nt), fb.noise([0, 1], plan.nt)[1:])


def test_bad_input_on_a_half_car(half):
    plan = simulate.prepare(half, DT)
    with pytest.raises(ParameterError, match="not available on this vehicle"):
        control.LQG(sensors=("wheel_acceleration",), design="vehicle").feedback(plan)
    with pytest.raises(ParameterError, match="not available"):
        control.LQG(sensors=("gps_2",))
    fb = control.LQG(design="vehicle").feedback(plan)
    with pytest.raises(ParameterError, match="build the feedback on the plan"):
        simulate.simulate(simulate.prepare(half, DT, -5.0), None, fb)


def test_lqg_behind_a_real_actuator_on_a_half_car(half):
    """The LQG on a general plan runs behind a real actuator in the one loop (was refused): sampled at every
    step without lag it is the ideal actuator's crossing (1e-12 of the peak); a 100 Hz lag changes the forces,
    the filter told the delivered force."""
    plan = simulate.prepare(half, DT)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0])
    law = control.LQG(sensors=SENS, design="vehicle")
    ideal = simulate.simulate(plan, prof, law.feedback(plan))
    every = simulate.simulate(plan, prof, control.Actuated(law, system.Actuator(sample_rate=1 / DT)).feedback(plan))
    for k in ("body_acceleration", "actuator_force_1", "actuator_force_2"):
        h = ideal.histories[k]
        assert np.max(np.abs(every.histories[k] - h)) <= 1e-12 * np.max(np.abs(h))
    lag = simulate.simulate(plan, prof, control.Actuated(law, system.Actuator(bandwidth=100.0)).feedback(plan))
    F = lag.histories["actuator_force_1"]
    assert np.max(np.abs(F - ideal.histories["actuator_force_1"])) > 1e-3 * np.max(np.abs(F))


def test_lqg_on_a_half_car_through_the_config_and_cli(tmp_path, capsys):
    """``[controller] kind = "lqg"`` on a half car runs through ``vbikit simulate``, the vehicle-only and (since
    2026-12-25) the coupled design, whose forces differ."""
    text = ('[vehicle]\nmodel = "half-car"\n[controller]\nkind = "lqg"\ndesign = "vehicle"\n'
            'sensors = ["body_acceleration", "pitch_acceleration", "suspension_travel"]\n')
    s = config.loads(text)
    assert isinstance(config.build_controller(s), control.LQG)
    f = tmp_path / "lqg.toml"
    f.write_text(text)
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["rms"]["actuator_force_1"] > 0.0 and d["rms"]["actuator_force_2"] > 0.0
    assert d["controller"].startswith("LQG")
    f.write_text(text.replace('design = "vehicle"', 'design = "coupled"'))
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    dc = json.loads(capsys.readouterr().out)
    # the designs differ (the bridge modes in the filter and regulator): by far more than rounding, 1e-9
    assert dc["rms"]["actuator_force_1"] > 0.0
    assert abs(dc["rms"]["actuator_force_1"] / d["rms"]["actuator_force_1"] - 1.0) > 1e-9
