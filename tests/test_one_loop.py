"""The one time loop (simulate/loop.py, docs/model.md §22): laws as data, constraints, the same numbers.

What is checked, and against what:

1. A static state-space law ``u = D y`` over the coupled state and the road is the LQR's feedback:
   ``D = -[K h]`` of a constant design gives the LQR crossing (quarter car: the one-wheel kernel; half
   car: the lane kernel of linear feedback) to 1e-12.
2. A continuous law with states: its forces replayed in numpy from the recorded measurements
   (``u = C xi + D y`` with ``xi`` integrated by the trapezoidal rule from the recorded ``y``) to 1e-9,
   and its states against scipy's ``lsim`` of the same law (exact for piecewise-linear input) to
   the trapezoidal rule's error.
3. A discrete law (``dt`` = the simulation step) replayed in numpy: ``xi[k+1] = A xi[k] + B y[k]``.
4. Clipped-optimal: ``F v <= 0`` and ``c_min |v| <= |F| <= c_max |v|`` at every step; with
   ``c_min = c_max = c`` it is the passive car with its damper increased by ``c`` (1e-10).
5. The hook laws' dampers on general plans run in the loop (tests/test_general_control.py keeps
   comparing them with the one-wheel semi-active kernel).
6. The scenario: ``[controller] kind = "state-space"`` and ``"clipped-optimal"`` through ``vbikit
   simulate``; bad input one line, exit 2.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.signal as ssig

from vbikit import bridge, cli, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError

DT = 5e-4


@pytest.fixture(scope="module")
def beam_modes():
    beam = bridge.paper_beam()
    return beam, bridge.modes(beam, 4)


@pytest.fixture(scope="module")
def quarter(beam_modes):
    beam, md = beam_modes
    sq = system.coupled_system(beam, vehicle.QuarterCar(), 20.0, modes=md)
    return simulate.prepare(sq, DT, -5.0), road.harmonic_profiles(road.RoadSpec("C"), seeds=[3])


@pytest.fixture(scope="module")
def half(beam_modes):
    beam, md = beam_modes
    hc = vehicle.HalfCar(c_s=300.0)
    return simulate.prepare(system.coupled_system(beam, hc, 20.0, modes=md), DT), \
        road.harmonic_profiles(road.RoadSpec("C"), seeds=[0])


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _worst(r1, r2):
    return max(_rel(r1.histories[k], r2.histories[k]) for k in r2.names)


def _state_names(plan):
    sysm = plan.system
    base = [f"q_{k + 1}" for k in range(sysm.modes.n)] + list(sysm.vehicle.dof_names)
    return base + [b + "'" for b in base]


def test_static_law_is_the_lqr_on_a_quarter_car(quarter):
    """D = -[K h] of the paper's LQR at one position (constant schedule), as a state-space law on the
    quarter car: the loop (on the plan's general twin) gives the one-wheel kernel's crossing. Measured:
    3e-15."""
    plan, prof = quarter
    lqr = control.LQR(weights=(1e8, 1e12, 1e14), schedule="constant")
    fb = lqr.feedback(plan)
    fb = dataclasses.replace(fb, K_off=fb.K[:, 0], h_off=fb.h[:, 0])  # one gain on and off the span, as the law
    K, h = np.asarray(fb.K)[0, 0], float(np.asarray(fb.h)[0, 0])
    names = _state_names(plan) + ["road_1"]
    law = control.StateSpaceLaw(A=[], B=[], C=[], D=-np.r_[K, h][None], inputs=names)
    a = simulate.simulate(plan, prof, fb)
    b = simulate.simulate(plan, prof, law)
    assert a.names == b.names
    assert _worst(b, a) < 1e-12


def test_static_law_is_the_multi_input_lqr_on_a_half_car(half):
    """The half car's multi-input LQR (vehicle design, constant schedule) as a static law: the crossing
    of the linear-feedback kernels to 1e-12."""
    plan, prof = half
    lqr = control.MultiLQR(weights=(1e8, 1.96e8, 1e10, 1e12), design="vehicle", schedule="constant")
    fb = lqr.feedback(plan)
    fb = dataclasses.replace(fb, K_off=fb.K[:, 0], h_off=fb.h[:, 0])
    K, h = np.asarray(fb.K)[0, 0], np.asarray(fb.h)[0, 0]
    names = _state_names(plan) + [f"road_{j + 1}" for j in range(plan.system.vehicle.n_wheels)]
    law = control.StateSpaceLaw(A=[], B=[], C=[], D=-np.c_[K, h], inputs=names)
    a = simulate.simulate(plan, prof, fb)
    b = simulate.simulate(plan, prof, law)
    assert _worst(b, a) < 1e-12


def _filtered_skyhook(plan, tau=0.01, c=3000.0, dt=None):
    """A skyhook on the body velocity seen through a first-order filter: xi' = (v - xi) / tau, u = -c xi
    at each suspension (a law with states on a named output)."""
    m = plan.system.vehicle.actuators.shape[1]
    if dt is None:
        A, B = -np.eye(m) / tau, np.eye(m) / tau
    else:
        a = np.exp(-dt / tau)
        A, B = a * np.eye(m), (1 - a) * np.eye(m)
    vel = ["u_s'"] if m == 1 else ["z_b'"] * 0 + [f"suspension_velocity_{i + 1}" for i in range(m)]
    return control.StateSpaceLaw(A=A, B=B, C=-c * np.eye(m), D=np.zeros((m, m)), inputs=vel, dt=dt)


def test_continuous_law_replayed(half):
    """The loop's forces are C xi + D y of the law integrated by the trapezoidal rule from the recorded
    measurements (1e-9 of the peak force), and its states follow scipy's lsim of the same law to the
    trapezoidal rule's error (h / tau = 0.05: 2e-4 of the peak)."""
    plan, prof = half
    law = _filtered_skyhook(plan)
    r = simulate.simulate(plan, prof, law)
    y = np.stack([r.histories[f"suspension_velocity_{i + 1}"][0] for i in range(2)], axis=1)
    F = np.stack([r.histories[f"actuator_force_{i + 1}"][0] for i in range(2)], axis=1)
    h2 = 0.5 * plan.dt
    I = np.eye(2)
    L, N, Bt = I - h2 * law.A, I + h2 * law.A, h2 * law.B
    xi = np.zeros((plan.nt, 2))
    for k in range(plan.nt - 1):
        xi[k + 1] = np.linalg.solve(L, N @ xi[k] + Bt @ (y[k] + y[k + 1]))
    u = xi @ law.C.T
    assert _rel(u, F) < 1e-9
    _, _, xs = ssig.lsim(ssig.StateSpace(law.A, law.B, np.eye(2), np.zeros((2, 2))), y, plan.t)
    assert _rel(xs @ law.C.T, F) < 2e-3
    assert np.max(np.abs(F)) > 50.0  # the law acts


def test_discrete_law_replayed(half):
    """A discrete law at the simulation step: u[k] = C xi[k] with xi[k+1] = A xi[k] + B y[k] from the
    recorded measurements, to 1e-10 of the peak."""
    plan, prof = half
    law = _filtered_skyhook(plan, dt=plan.dt)
    r = simulate.simulate(plan, prof, law)
    y = np.stack([r.histories[f"suspension_velocity_{i + 1}"][0] for i in range(2)], axis=1)
    F = np.stack([r.histories[f"actuator_force_{i + 1}"][0] for i in range(2)], axis=1)
    xi = np.zeros((plan.nt, 2))
    for k in range(plan.nt - 1):
        xi[k + 1] = law.A @ xi[k] + law.B @ y[k]
    assert _rel(xi @ law.C.T, F) < 1e-10


def test_law_on_acceleration_has_feedthrough(half):
    """A law on the body acceleration, which the force itself moves (d_a F): the loop solves the
    feedthrough at every step exactly; u = D y holds at every step to 1e-10."""
    plan, prof = half
    law = control.StateSpaceLaw(A=[], B=[], C=[], D=[[-200.0], [-150.0]], inputs=["body_acceleration"])
    r = simulate.simulate(plan, prof, law)
    acc = r.histories["body_acceleration"][0]
    for i, d in enumerate((-200.0, -150.0)):
        assert _rel(d * acc, r.histories[f"actuator_force_{i + 1}"][0]) < 1e-10


def test_force_limit_of_a_law(half):
    """force_limit clips every force; the crossing counts the clipped steps."""
    plan, prof = half
    law = control.StateSpaceLaw(A=[], B=[], C=[], D=[[-5000.0], [-5000.0]], inputs=["body_acceleration"],
                                force_limit=100.0)
    r = simulate.simulate(plan, prof, law)
    for i in (1, 2):
        assert np.max(np.abs(r.histories[f"actuator_force_{i}"])) <= 100.0 * (1 + 1e-12)
    assert r.saturated[0] > 0


@pytest.mark.parametrize("lift", [False, True])
def test_clipped_optimal_is_passive(beam_modes, lift):
    """Clipped-optimal on the half car (class D, lift-off off and on): every force dissipates and lies in
    the damper's band at every step; the LQR's desired force is realised where it dissipates."""
    beam, md = beam_modes
    plan = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(c_s=300.0), 20.0, modes=md), DT,
                            lift_off=lift)
    prof = road.harmonic_profiles(road.RoadSpec("D"), seeds=[1])
    law = control.ClippedOptimal(control.MultiLQR(weights=(1e8, 1.96e8, 1e10, 1e12), design="vehicle"),
                                 c_min=100.0, c_max=4000.0)
    r = simulate.simulate(plan, prof, law.feedback(plan))
    for i in (1, 2):
        F = r.histories[f"actuator_force_{i}"][0]
        v = r.histories[f"suspension_velocity_{i}"][0]
        assert np.all(F * v <= 1e-9 * np.max(np.abs(F * v)))
        tol = 1e-9 * np.max(np.abs(F)) + 1e-12
        assert np.all(np.abs(F) >= 100.0 * np.abs(v) - tol) and np.all(np.abs(F) <= 4000.0 * np.abs(v) + tol)
        assert np.max(np.abs(F)) > 10.0
    p, a = r.actuator_power()
    assert p[0] <= 0.0


def test_clipped_optimal_with_a_fixed_damper_is_a_passive_damper(beam_modes):
    """c_min = c_max = c: the damper adds c to each suspension's damping whatever the LQR asks: the
    passive half car with c_s + c. Measured: 1e-14."""
    beam, md = beam_modes
    c = 1200.0
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[2])
    p1 = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(c_s=300.0), 20.0, modes=md), DT)
    p2 = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(c_s=300.0 + c), 20.0, modes=md), DT)
    law = control.ClippedOptimal(control.MultiLQR(weights=(1e8, 1.96e8, 1e10, 1e12), design="vehicle"),
                                 c_min=c, c_max=c)
    a = simulate.simulate(p1, prof, law.feedback(p1))
    b = simulate.simulate(p2, prof, None)
    for k in ("body_acceleration", "pitch_acceleration", "suspension_travel_1", "tire_force_2",
              "bridge_midspan_displacement"):
        assert _rel(a.histories[k], b.histories[k]) < 1e-10


def test_clipped_optimal_on_a_quarter_car(quarter):
    """The quarter car (a one-wheel plan) runs the clipped-optimal damper through its general twin."""
    plan, prof = quarter
    law = control.ClippedOptimal(control.LQR(weights=(1e8, 1e12, 1e14)), c_min=0.0, c_max=3000.0)
    r = simulate.simulate(plan, prof, law.feedback(plan))
    F, v = r.histories["actuator_force"][0], r.histories["suspension_velocity"][0]
    assert np.all(F * v <= 1e-9 * np.max(np.abs(F * v))) and np.max(np.abs(F)) > 10.0
    assert r.names == simulate.simulate(plan, prof, None).names


def test_law_bad_input(half):
    plan, _ = half
    with pytest.raises(ParameterError, match="neither an output"):
        simulate.simulate(plan, None, control.StateSpaceLaw(A=[], B=[], C=[], D=[[1.0], [1.0]], inputs=["nope"]))
    with pytest.raises(ParameterError, match="2 actuators"):
        simulate.simulate(plan, None, control.StateSpaceLaw(A=[], B=[], C=[], D=[[1.0]], inputs=["u_b"]))
    with pytest.raises(ParameterError, match="columns"):
        control.StateSpaceLaw(A=[], B=[], C=[], D=[[1.0, 2.0]], inputs=["u_b"])
    with pytest.raises(ParameterError, match="simulation step"):
        simulate.simulate(plan, None, control.StateSpaceLaw(A=[[0.5]], B=[[1.0]], C=[[1.0], [1.0]], D=[[0.0], [0.0]],
                                                            inputs=["body_acceleration"], dt=1e-2))


def _toml(tmp_path, body):
    p = tmp_path / "s.toml"
    p.write_text('[bridge]\nn_modes = 3\n[vehicle]\nmodel = "half-car"\n[simulation]\nt_after = 0.1\n'
                 'dt = 1e-3\n' + body)
    return p


def test_state_space_from_toml(tmp_path, capsys):
    """[controller] kind = "state-space" with matrices and input names through vbikit simulate --json."""
    p = _toml(tmp_path, '[controller]\nkind = "state-space"\nA = [[-100.0, 0.0], [0.0, -100.0]]\n'
                        'B = [[100.0, 0.0], [0.0, 100.0]]\nC = [[-2000.0, 0.0], [0.0, -2000.0]]\n'
                        'D = [[0.0, 0.0], [0.0, 0.0]]\ninputs = ["suspension_velocity_1", "suspension_velocity_2"]\n'
                        'force_limit = 3000.0\n')
    assert cli.main(["simulate", "--config", str(p), "--json"]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    assert "actuator_force_1" in json.dumps(out)
    p2 = _toml(tmp_path, '[controller]\nkind = "clipped-optimal"\nweights = [1e8, 1.96e8, 1e10, 1e12]\n'
                         'design = "vehicle"\nc_min = 100.0\nc_max = 3000.0\n')
    assert cli.main(["simulate", "--config", str(p2), "--json"]) == 0


@pytest.mark.parametrize("body,msg", [
    ('kind = "state-space"\nD = [[1.0, 2.0]]\ninputs = ["body_acceleration"]\n', "columns"),
    ('kind = "state-space"\nD = [[1.0], [1.0]]\ninputs = ["no_such_output"]\n', "neither an output"),
    ('kind = "lqr"\nD = [[1.0], [1.0]]\n', "state-space law"),
    ('kind = "state-space"\nA = [[1.0, 2.0], [1.0]]\nD = [[1.0], [1.0]]\ninputs = ["body_acceleration"]\n',
     "same length"),
])
def test_state_space_toml_bad_input(tmp_path, capsys, body, msg):
    p = _toml(tmp_path, "[controller]\n" + body)
    assert cli.main(["simulate", "--config", str(p), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]


@pytest.mark.parametrize("name", ["state_space", "clipped_optimal"])
def test_loop_examples_keep_their_claim(capsys, name):
    """examples/state_space.toml and clipped_optimal.toml: the law lowers the body acceleration RMS below the
    passive car's (the same car, its passive damper c_s = 300 N s/m), forces within the limit, the damper
    dissipates (measured: 0.445 and 0.541 against 0.914 m/s^2; mean power -26.5 W and -96.0 W)."""
    from pathlib import Path

    ex = str(Path(__file__).resolve().parents[1] / "examples" / f"{name}.toml")

    def run(*extra):
        assert cli.main(["simulate", "--config", ex, "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    law, passive = run(), run("--controller", "passive")
    assert law["rms"]["body_acceleration"] < 0.7 * passive["rms"]["body_acceleration"]
    assert law["mean_actuator_power"] < 0.0
    if name == "state_space":
        assert max(law["peak"]["actuator_force_1"], law["peak"]["actuator_force_2"]) <= 3000.0 * (1 + 1e-12)


def test_lqr_of_a_fleet_is_each_vehicles_own_design(beam_modes):
    """Two half cars at different speeds (no refusal): the vehicle-only multi-input LQR of the fleet is
    block diagonal, each block the vehicle's own design to 1e-9 (the vehicles are uncoupled on the
    rigid road, and the per-kind weights weigh each vehicle's outputs alike); both vehicles' actuators act."""
    beam, md = beam_modes
    hc = vehicle.HalfCar(c_s=300.0)
    W = (1e8, 1.96e8, 1e10, 1e12)
    fleet = [system.Placed(hc, 0.0, 20.0), system.Placed(hc, -20.0, 25.0)]
    sf = system.coupled_system(beam, fleet=fleet, modes=md)
    pf = simulate.prepare(sf, DT)
    fb = control.MultiLQR(weights=W, design="vehicle").feedback(pf)
    p1 = simulate.prepare(system.coupled_system(beam, hc, 20.0, modes=md), DT)
    f1 = control.MultiLQR(weights=W, design="vehicle").feedback(p1)
    K, K1 = np.asarray(fb.K)[0, 0], np.asarray(f1.K)[0, 0]  # (4, nz) and (2, nz1)
    N, n1 = sf.n_modes, hc.matrices().n_dof
    nd = sf.n_dof
    for v in range(2):  # vehicle v's actuators on vehicle v's states (positions, velocities); zero elsewhere
        cols = np.r_[N + v * n1 + np.arange(n1), nd + N + v * n1 + np.arange(n1)]
        cols1 = np.r_[N + np.arange(n1), p1.system.n_dof + N + np.arange(n1)]
        rows = slice(2 * v, 2 * v + 2)
        assert _rel(K[rows][:, cols], K1[:, cols1]) < 1e-9
        other = np.setdiff1d(np.arange(K.shape[1]), cols)
        assert np.max(np.abs(K[rows][:, other])) <= 1e-9 * np.max(np.abs(K1))
    r = simulate.simulate(pf, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0]), fb)
    for i in range(1, 5):
        assert np.max(np.abs(r.histories[f"actuator_force_{i}"])) > 10.0


def test_first_run_notice_on_a_terminal(tmp_path, monkeypatch, capsys):
    """One stderr line when a crossing command runs past NOTICE_AFTER s with no compiled kernels in numba's
    cache, on a terminal only (CI and pipes see none); a bad input fails before it (no line but the error)."""
    import sys

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # an empty cache: what the notice looks for
    assert not cli.kernels_cached()
    (tmp_path / "loop.run_cases-1.py311.nbi").write_bytes(b"")  # the loop cached, the one-wheel kernel not:
    assert not cli.kernels_cached()  # a quarter car's first crossing still compiles
    (tmp_path / "kernels.run_cases-1.py311.nbi").write_bytes(b"")
    assert cli.kernels_cached()
    for p in tmp_path.glob("*.nbi"):
        p.unlink()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    monkeypatch.setattr(cli, "NOTICE_AFTER", 0.0)
    import time

    def slow(args):
        time.sleep(0.5)
        return 0

    class A:
        command, quiet, func = "simulate", False, staticmethod(slow)

    t = cli._first_run_notice(A)
    assert t is not None
    slow(A)
    t.cancel()
    assert "compiling the time-stepping kernels (first run only" in capsys.readouterr().err
    A.quiet = True
    assert cli._first_run_notice(A) is None
    A.quiet, A.command = False, "modes"
    assert cli._first_run_notice(A) is None
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    A.command = "simulate"
    assert cli._first_run_notice(A) is None
