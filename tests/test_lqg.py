"""LQG from onboard sensors: the LQR on a Kalman filter's estimate, the filter running in the compiled
time loop (control.LQG, system.EstimatorFeedback, simulate/estimator.py; docs/model.md §21).

The paper's quarter car (5 bridge modes, 20 m/s, dt = 2.5e-4 s), the paper's baseline weights.

1. The design: plant model + compensator have the regulator's and the estimator's poles (separation
   principle, through ``control.lqg``); the regulator is the vehicle-design LQR's.
2. All vehicle states (and the tire deflection) measured with negligible noise, on the approach road
   (a rigid deck, where the filter's model is the plant): the crossing tends to the full-state
   vehicle-design LQR crossing, linearly in the noise.
3. The paper's class C case with the default sensors (body accelerometer, travel sensor): the body
   acceleration RMS of passive > LQG > full-state LQR, and how much of the benefit is kept as the
   sensors get noisier.
4. On a road drawn from the filter's own road model, on the approach road, the innovations are white
   (normalised autocorrelation at lags 1..20 within 4/sqrt(N)); on the ISO road, whose slope is
   band-limited where the model's is white, the accelerometer's innovations are not.
5. Seeds, the derived wheel-acceleration sensor, the force limit, and bad input.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from vbikit import bridge, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError

DT = 2.5e-4
SPEED = 20.0
WEIGHTS = (1e8, 1e12, 1e14)
STATES = ("u_s", "u_u", "u_s'", "u_u'", "tire_deflection")


@pytest.fixture(scope="module")
def sysm():
    beam = bridge.paper_beam()
    return system.coupled_system(beam, vehicle.QuarterCar(), SPEED, modes=bridge.modes(beam, 5))


@pytest.fixture(scope="module")
def paper(sysm):
    plan = simulate.prepare(sysm, DT)
    E = simulate.road_inputs(plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0]))
    return plan, E


@pytest.fixture(scope="module")
def approach(sysm):
    """40 m of approach road before the span: the wheel on a rigid deck for 2 s."""
    plan = simulate.prepare(sysm, DT, x_start=-40.0, t_after=0.0)
    E = simulate.road_inputs(plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0]))
    return plan, E


def _pole_distance(a, b) -> float:
    d = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    i, j = linear_sum_assignment(d)
    return float(d[i, j].max())


@pytest.mark.parametrize("design", ["vehicle", "coupled"])
def test_separation_principle_and_the_regulator(paper, design):
    """Measured: the closed-loop poles of the model with the compensator equal the union of the
    regulator's and the estimator's to 2.5e-14 (vehicle design: 5 + 5 poles) and 3.5e-15 (coupled:
    15 + 15) of the largest, 3.6e3 1/s; the regulator rows are the LQR's of the same design model."""
    plan, _ = paper
    d = control.LQG(weights=WEIGHTS, design=design).design_on(plan)
    reg = np.linalg.eigvals(d.A - d.B @ d.K)
    est = np.linalg.eigvals(d.A - d.filter.L[0] @ d.C_y)
    union = np.r_[reg, est]
    scale = np.abs(union).max()
    assert _pole_distance(d.compensator.poles[0], union) <= 1e-10 * scale
    assert _pole_distance(est, d.filter.poles[0]) <= 1e-10 * scale
    assert np.all(union.real < 0) and d.filter.ok[0] and d.gains.ok[0]
    # the regulator: the LQR's gains of the same design
    x = [-1.0] if design == "vehicle" else [plan.system.length / 2]
    g = control.design_gains(plan.system, WEIGHTS, x, "road-aware", design)
    zc = d.index >= 0
    np.testing.assert_allclose(d.K[0, zc], g.K[0, 0, d.index[zc]], rtol=1e-12, atol=0.0)
    assert d.K[0, ~zc] == pytest.approx(g.h[0, 0], rel=1e-12)


@pytest.mark.parametrize("noise, tol", [(1e-6, 1e-3), (1e-8, 3e-5)])
def test_all_states_measured_without_noise_is_the_lqr(approach, noise, tol):
    """Measured on the approach road (x < 0, 8,000 steps), the largest difference from the
    full-state vehicle-design LQR relative to the LQR's peak: noise 1e-6 (m, m/s): body acceleration
    5.0e-4, force 2.6e-4; noise 1e-8: 1.8e-5, 1.6e-5 (linear in the noise). The trapezoidal filter
    sees no discretisation error; the first-order-hold one floors at 2e-2 (its exact exponential is
    not the plant's trapezoidal step: an O(dt^2) model error, 4.8e-3 at dt/2)."""
    plan, E = approach
    lqr = simulate.simulate(plan, E, control.LQR(weights=WEIGHTS, design="vehicle").feedback(plan))
    lqg = simulate.simulate(plan, E, control.LQG(weights=WEIGHTS, sensors=STATES, noise=(noise,) * 5).feedback(plan))
    off = plan.x_c < 0
    for k in ("body_acceleration", "actuator_force", "suspension_travel", "tire_deflection"):
        a, b = lqg.histories[k][0, off], lqr.histories[k][0, off]
        err = np.abs(a - b).max() / np.abs(b).max()
        assert err < tol, (k, err)
    if noise == 1e-6:
        foh = simulate.simulate(plan, E, control.LQG(weights=WEIGHTS, sensors=STATES, noise=(noise,) * 5,
                                                    discretisation="foh").feedback(plan))
        a, b = foh.histories["actuator_force"][0, off], lqr.histories["actuator_force"][0, off]
        assert np.abs(a - b).max() / np.abs(b).max() > 10 * tol


def test_default_sensors_keep_the_benefit_on_the_paper_case(paper):
    """Measured (class C, seed 0, body acceleration RMS on the bridge, m/s^2): passive 6.924,
    full-state LQR 1.9560 (vehicle design; 1.9556 coupled), LQG from a body accelerometer and a travel
    sensor 1.9561 at the default noise (0.05 m/s^2, 0.1 mm per sample), 1.982 at 10x, 2.543 at
    100x, 5.173 at 1000x the noise: 100 %, 99.5 %, 88 %, 35 % of the LQR's benefit."""
    plan, E = paper

    def rms(fb):
        return simulate.simulate(plan, E, fb, store=False, outputs=("body_acceleration",)).rms()["body_acceleration"][0]

    passive = rms(None)
    lqr = rms(control.LQR(weights=WEIGHTS, design="vehicle").feedback(plan))
    base = np.array([control.SENSORS["body_acceleration"], control.SENSORS["suspension_travel"]])
    lqg = [rms(control.LQG(weights=WEIGHTS, noise=tuple(f * base)).feedback(plan)) for f in (1.0, 10.0, 100.0)]
    print(f"\n[lqg] passive {passive:.4f}, LQR {lqr:.4f}, LQG " + ", ".join(f"{x:.4f}" for x in lqg))
    assert passive > lqg[2] > lqg[1] > lqg[0] > lqr
    kept = (passive - np.array(lqg)) / (passive - lqr)
    assert kept[0] > 0.999 and 0.98 < kept[1] < 0.999 and 0.8 < kept[2] < 0.95
    # the coupled filter (bridge modes estimated, frozen at midspan): 1.9562, the bridge barely moves the car
    assert rms(control.LQG(weights=WEIGHTS, design="coupled").feedback(plan)) == pytest.approx(lqg[0], rel=1e-3)
    # road-blind: the LQG follows the road-blind LQR (8.678; worse than passive with these weights)
    blind = rms(control.LQR(weights=WEIGHTS, design="vehicle", reading="road-blind").feedback(plan))
    assert rms(control.LQG(weights=WEIGHTS, reading="road-blind").feedback(plan)) == pytest.approx(blind, rel=1e-3)


def _model_road(plan, seed):
    """A road drawn from the filter's model r' = -a r + w (w white of the class C intensity), stepped
    by the trapezoidal rule as the time loop steps it: r (m) and the slope r'/v under the wheel."""
    a = 2 * math.pi * control.DEFAULT_N_MIN * SPEED
    W = 2 * math.pi**2 * road.N_0**2 * road.ISO_CLASSES["C"] * SPEED
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(plan.nt) * math.sqrt(W / DT)
    r = np.empty(plan.nt)
    r[0] = rng.standard_normal() * math.sqrt(W / (2 * a))
    for k in range(plan.nt - 1):
        r[k + 1] = (r[k] * (1 - a * DT / 2) + DT / 2 * (w[k] + w[k + 1])) / (1 + a * DT / 2)
    return r[None], ((-a * r + w) / SPEED)[None]


def _acf(x, lags=20):
    x = x - x.mean()
    return np.array([x[:-k] @ x[k:] for k in range(1, lags + 1)]) / (x @ x)


def test_innovations_of_a_correctly_modelled_filter_are_white(sysm):
    """Measured (16,000 steps on the approach road after 1 s, 1/sqrt(N) = 7.9e-3): the largest
    normalised autocorrelation at lags 1..20 is 1.5e-2 (body accelerometer) and 1.7e-2 (travel
    sensor) on the model's road (1.8..3.5 / sqrt(N) over the seeds 1..6 of road and noise: the maximum
    of 20 lags of a white sequence exceeds 3 / sqrt(N) about one time in twenty); on the ISO road the accelerometer's lag-1 autocorrelation is 0.88
    (its slope, band-limited at n_max, is read through the tire damper and the inerter, and is not
    the model's white noise)."""
    plan = simulate.prepare(sysm, DT, x_start=-100.0, t_after=0.0)
    fb = control.LQG(weights=WEIGHTS).feedback(plan)
    win = plan.x_c < 0
    win[: int(round(1.0 / DT))] = False
    N = int(win.sum())
    tr = simulate.estimator_trace(plan, _model_road(plan, 1), fb, store=False)
    for i, s in enumerate(fb.sensors):
        a = _acf(tr.innovation[0, i, win])
        assert np.abs(a).max() < 4 / math.sqrt(N), (s, np.abs(a).max())
    iso = simulate.estimator_trace(plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0]), fb, store=False)
    assert _acf(iso.innovation[0, 0, win])[0] > 0.5


def test_seeds_are_reproducible_and_per_case(paper):
    plan, E = paper
    run = [simulate.simulate(plan, E, control.LQG(weights=WEIGHTS, seed=s).feedback(plan)) for s in (3, 3, 4)]
    F = [r.histories["actuator_force"][0] for r in run]
    np.testing.assert_array_equal(F[0], F[1])
    assert not np.array_equal(F[0], F[2])
    # case b of a batch draws its own noise: the first case of a batch of two is the single run
    two = simulate.simulate(plan, np.ascontiguousarray(np.repeat(E, 2, axis=2)),
                            control.LQG(weights=WEIGHTS, seed=3).feedback(plan), workers=2)
    np.testing.assert_array_equal(two.histories["actuator_force"][0], F[0])
    assert not np.array_equal(two.histories["actuator_force"][1], F[0])


def test_wheel_acceleration_is_the_wheel_row_of_the_state_space(sysm):
    """The derived row (force balance m_s u_s'' + m_u u_u'' = -F_t) is the state-space row of u_u'."""
    x = np.array([-1.0, 7.0, 22.5, 40.0])
    ss = system.state_space(sysm, x)
    om = system.output_map(sysm, x, ss=ss)
    C, D_r, d_a, d_0 = control.sensor_rows(sysm, om, ("wheel_acceleration",))
    i = sysm.state_index("u_u'")
    scale = np.abs(ss.A[:, i]).max()
    assert np.abs(C[:, 0] - ss.A[:, i]).max() <= 1e-12 * scale
    assert np.abs(D_r[:, 0] - ss.B_r[:, i]).max() <= 1e-12 * np.abs(ss.B_r[:, i]).max()
    assert d_a[0] == pytest.approx(ss.b[i], rel=1e-12)
    assert np.abs(d_0[:, 0] - ss.f[:, i]).max() <= 1e-9


def test_force_limit_and_results(paper):
    plan, E = paper
    r = simulate.simulate(plan, E, control.LQG(weights=WEIGHTS, force_limit=3000.0).feedback(plan))
    F = r.histories["actuator_force"][0]
    assert np.abs(F).max() <= 3000.0 and r.saturated[0] > 0
    mean_power, mean_abs = r.actuator_power()
    assert np.isfinite(mean_power[0]) and mean_abs[0] > 0


def test_bad_input(paper, sysm):
    plan, E = paper
    with pytest.raises(ParameterError, match="not available"):
        control.LQG(sensors=("body_acceleration", "gps"))
    with pytest.raises(ParameterError, match="one finite number > 0 per sensor"):
        control.LQG(noise=(0.05,))
    with pytest.raises(ParameterError, match="discretisation"):
        control.LQG(discretisation="euler")
    with pytest.raises(ParameterError, match="names a sensor twice"):
        control.LQG(sensors=("suspension_travel", "suspension_travel"))
    fb = control.LQG(weights=WEIGHTS).feedback(plan)
    with pytest.raises(ParameterError, match="must be a system.Actuator"):
        replace(fb, actuator=10.0)
    with pytest.raises(ParameterError, match="faster than the time step"):
        simulate.simulate(plan, E, _act(fb, sample_rate=2.0 / DT))
    with pytest.raises(ParameterError, match="build the feedback on the plan"):
        simulate.simulate(plan.head(100), E[:100], fb)
    general = simulate.prepare(sysm, DT, lift_off=True)  # (an LQG built on it runs: tests/test_lqg_general.py)
    with pytest.raises(ParameterError, match="estimator.*one-wheel plan"):
        simulate.simulate(general, None, fb)


def test_lqg_through_the_config_and_cli(tmp_path, capsys):
    """[controller] kind = "lqg": the filter's road model from [road], its sensors, noise and seed from
    [controller]; the CLI runs it; the registry, the config kinds and the CLI choices agree."""
    import json

    from vbikit import cli, config, control

    s = config.loads('[controller]\nkind = "lqg"\ndesign = "vehicle"\nsensors = ["body_acceleration", '
                     '"suspension_travel"]\nnoise = [0.05, 1e-4]\nnoise_seed = 3\n[road]\nclass = "B"\n')
    law = config.build_controller(s)
    assert isinstance(law, control.LQG) and law.seed == 3 and law.road_class == "B" and law.design == "vehicle"
    assert tuple(law.noise) == (0.05, 1e-4)
    assert config.loads(config.to_toml(s)).controller == s.controller
    f = tmp_path / "lqg.toml"
    f.write_text(config.to_toml(s))
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["rms"]["actuator_force"] > 0.0 and d["controller"].startswith("LQG")
    assert tuple(control.CONTROLLERS) == config.CONTROLLER_KINDS


# --------------------------------------------------------------------------- LQG through a real actuator


def _act(fb, **kw):
    return replace(fb, actuator=system.Actuator(**kw))


def test_lqg_through_an_actuator_tends_to_the_ideal_one(paper):
    """Sampled at the simulation rate without lag it is the LQG's crossing bit for bit; as the bandwidth
    grows the lag's error falls (300 Hz -> 3 kHz: 0.12 -> 6e-4 of the peak force) to rounding (30 kHz:
    a = exp(-2 pi f_c dt) = 4e-21, below 1e-12)."""
    plan, E = paper
    fb = control.LQG().feedback(plan)
    ref = simulate.simulate(plan, E, fb, store=["actuator_force", "body_acceleration"])
    same = simulate.simulate(plan, E, _act(fb, sample_rate=1.0 / DT), store=["actuator_force", "body_acceleration"])
    for k in ref.histories:
        np.testing.assert_array_equal(same.histories[k], ref.histories[k])
    err = []
    for f_c in (300.0, 3000.0, 30000.0):
        r = simulate.simulate(plan, E, _act(fb, bandwidth=f_c), store=["actuator_force"], outputs=["actuator_force"])
        F, F0 = r.histories["actuator_force"], ref.histories["actuator_force"]
        err.append(float(np.max(np.abs(F - F0)) / np.max(np.abs(F0))))
    assert err[0] > 0.05 and err[1] < err[0] / 100 and err[2] < 1e-12, err


def test_lqg_command_sampled_held_and_delayed(paper):
    """At 1 kHz (every 4th step) with zero-order hold the force is constant between sample instants; with
    a one-sample delay the force applied at a sample is the command -K x_hat read at the previous one."""
    plan, E = paper
    fb = control.LQG().feedback(plan)
    s = simulate.sample_instants(plan, 1000.0)
    first = np.flatnonzero(s)
    held = np.maximum.accumulate(np.where(s, np.arange(plan.nt), 0))  # the last sample at or before each step
    r = simulate.simulate(plan, E, _act(fb, sample_rate=1000.0), store=["actuator_force"], outputs=["actuator_force"])
    F = r.histories["actuator_force"][0]
    np.testing.assert_array_equal(F, F[held])
    tr = simulate.estimator_trace(plan, E, _act(fb, sample_rate=1000.0, delay=1), store=["actuator_force"],
                                  outputs=["actuator_force"])
    F = tr.results.histories["actuator_force"][0]
    u = -(fb.K[0] @ tr.x_hat[0])  # the command of the estimate at every step
    np.testing.assert_allclose(F[first[1:]], u[first[:-1]], rtol=1e-12, atol=1e-9)
    assert np.max(np.abs(F - u)) > 0.1 * np.max(np.abs(u))  # not the command of the same step


def test_the_filter_is_told_the_force_delivered(approach):
    """The filter's input is the force the actuator delivers, so on the approach road (the filter's model is
    the plant) its error obeys e' = A_f e + G_w w - L v whatever the actuator does: the same error history
    with a 100 Hz actuator sampled at 1 kHz with a one-sample delay as with the ideal actuator (to 1e-5 of
    its RMS), while the force differs by about half its peak."""
    plan, E = approach
    fb = control.LQG().feedback(plan)
    err, force = [], []
    for f in (fb, _act(fb, bandwidth=100.0, sample_rate=1000.0, delay=1)):
        tr = simulate.estimator_trace(plan, E, f, store=["suspension_velocity", "actuator_force"],
                                      outputs=["suspension_velocity", "actuator_force"])
        v = tr.results.histories["suspension_velocity"][0]
        err.append(v - (tr.x_hat[0, 2] - tr.x_hat[0, 3]))  # filter states u_s, u_u, u_s', u_u', r
        force.append(tr.results.histories["actuator_force"][0])
    assert tuple(fb.index[2:4]) == (plan.system.state_index("u_s'"), plan.system.state_index("u_u'"))
    rms = np.sqrt(np.mean(err[0] ** 2))
    assert np.max(np.abs(err[1] - err[0])) < 1e-5 * rms  # 3e-6 measured: rounding, the force being larger
    assert np.max(np.abs(force[1] - force[0])) > 0.3 * np.max(np.abs(force[0]))


def test_lqg_with_a_100_hz_actuator_through_the_cli(tmp_path, capsys):
    """[controller] kind = "lqg" with bandwidth = 100: the LQG through the actuator, run by the CLI, which
    reports the actuator force's RMS and peak and the mean power; the lag costs force (29.5 kN RMS ideal)."""
    import json

    from vbikit import cli, config

    s = config.loads('[controller]\nkind = "lqg"\ndesign = "vehicle"\nbandwidth = 100.0\n')
    law = config.build_controller(s)
    assert isinstance(law, control.Actuated) and isinstance(law.controller, control.LQG)
    assert "100 Hz lag" in law.describe()
    f = tmp_path / "lqg_act.toml"
    f.write_text(config.to_toml(s))
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["controller"].startswith("LQG") and "100 Hz lag" in d["controller"]
    assert 35e3 < d["rms"]["actuator_force"] < 50e3 and d["peak"]["actuator_force"] > d["rms"]["actuator_force"]
    assert d["mean_abs_actuator_power"] > abs(d["mean_actuator_power"]) > 0.0
