"""A controller given as a Python function on a general plan (several contact points or actuators):
simulate/callables.py, the one loop's step in numpy (docs/model.md §22)."""

import numpy as np
import pytest

from vbikit import bridge, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError

DT = 5e-4
LQR_W = (1e8, 1e8, 1e10, 1e12)


@pytest.fixture(scope="module")
def paper():
    beam = bridge.paper_beam()
    return beam, bridge.modes(beam, 5)


@pytest.fixture(scope="module")
def half(paper):
    beam, md = paper
    plan = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(c_s=300.0), 20.0, modes=md), DT)
    return plan, road.harmonic_profiles(road.RoadSpec("C"), seeds=[0, 1])


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_the_general_twin_runs_a_python_controller_as_the_one_wheel_plan_does(paper):
    """The quarter car's general twin (compressed step rows, the loop's layout) and its one-wheel plan (dense
    step rows) run the same Python controller through two implementations of the same predictor-corrector
    step: every output agrees to 1e-9 (measured: 3.7e-14, the two plans' step rows differ by rounding)."""
    beam, md = paper
    plan = simulate.prepare(system.coupled_system(beam, vehicle.QuarterCar(), 20.0, modes=md), DT)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0, 1])
    fb = control.LQR(schedule="constant").feedback(plan)
    K, h, L = fb.K[0, 0], fb.h[0, 0], plan.system.length

    def law(z, x_c, r):  # (B, nz), m, (B,) -> (B,)
        return -(z @ K + h * r) if 0.0 <= x_c <= L else -(z @ fb.K_off[0] + fb.h_off[0] * r)

    one = simulate.simulate(plan, prof, law)
    twin = simulate.simulate(simulate.general_plan(plan), prof, law)
    worst = max(_rel(twin.histories[name], one.histories[name]) for name in one.names)
    print(f"\nquarter car, Python LQR, general twin against one-wheel plan: worst {worst:.1e}")
    assert worst < 1e-9


def test_a_linear_python_controller_on_a_half_car_agrees_with_its_exact_feedback(half):
    """The multi-input LQR (constant vehicle-only design) written as a Python function F = f(z, x_c, r) on a half
    car (two actuators, two contact points): its on-bridge RMS agrees with the exact implicit treatment of the
    same law (system.Feedback, the compiled loop) to O(dt^2): 1e-3 (measured: 1.5e-7); zero force is the
    passive crossing to 1e-12."""
    plan, prof = half
    fb = control.MultiLQR(weights=LQR_W, design="vehicle", schedule="constant").feedback(plan)
    K, H = fb.K[0, 0], fb.h[0, 0]  # (m, nz), (m, n_w)
    Ko, Ho = fb.K_off[0], fb.h_off[0]
    L = plan.system.length
    seen = {}

    def law(z, x_c, r):  # (B, nz), m, (B, n_w) -> (B, m)
        seen["shapes"] = (z.shape, r.shape)
        on = 0.0 <= x_c <= L
        return -(z @ (K if on else Ko).T + r @ (H if on else Ho).T)

    exact = simulate.simulate(plan, prof, fb).rms()
    generic = simulate.simulate(plan, prof, law).rms()
    assert seen["shapes"] == ((2, plan.system.n_state), (2, 2))
    worst = max(abs(generic[k][0] / exact[k][0] - 1.0) for k in exact if abs(exact[k][0]) > 0)
    print(f"\nhalf car, Python LQR against the exact feedback: worst on-bridge RMS {worst:.1e}")
    assert worst < 1e-3
    zero = simulate.simulate(plan, prof, lambda z, x, r: np.zeros((z.shape[0], 2))).rms()
    passive = simulate.simulate(plan, prof).rms()
    for k in passive:
        assert zero[k][0] == pytest.approx(passive[k][0], rel=1e-12, abs=1e-300), k
    # the actuator power of the Python law is the exact feedback's (the same O(dt^2) gap; measured 9.3e-9)
    pe = simulate.simulate(plan, prof, fb).stats.power[0, 0]
    pg = simulate.simulate(plan, prof, law).stats.power[0, 0]
    assert np.allclose(pg, pe, rtol=1e-6)


def test_a_python_controller_on_a_convoy_and_its_refusals(paper):
    """Two quarter cars (two actuators): a Python law runs (a nonlinear one: a force capped at 500 N stays
    within it and sits at the cap a share of the time, measured 33 % and 51 %, so the cap acts); a wrong shape,
    NaN, or a plan with lift-off get one clear error."""
    beam, md = paper
    q = vehicle.QuarterCar()
    s = system.coupled_system(beam, modes=md, fleet=[system.Placed(q, 0.0, 20.0), system.Placed(q, -20.0, 20.0)])
    plan = simulate.prepare(s, DT)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[3])
    iv = [plan.system.n_modes + 2 * i for i in range(2)]  # each body's displacement

    def capped(z, x_c, r):
        return np.clip(-1e5 * z[:, iv], -500.0, 500.0)

    res = simulate.simulate(plan, prof, capped)
    for i in (1, 2):
        F = res.histories[f"actuator_force_{i}"]
        assert np.max(np.abs(F)) <= 500.0 and np.mean(np.abs(F) >= 500.0 - 1e-9) > 0.1
    with pytest.raises(ParameterError, match="finite actuator forces"):
        simulate.simulate(plan, None, lambda z, x, r: np.zeros(z.shape[0]))
    with pytest.raises(ParameterError, match="finite actuator forces"):
        simulate.simulate(plan, None, lambda z, x, r: np.full((z.shape[0], 2), np.nan))
    with pytest.raises(ParameterError, match="without lift-off"):
        simulate.simulate(simulate.prepare(s, DT, lift_off=True), None, capped)
