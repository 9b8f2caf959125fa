"""The paper's theta on a fleet (``LQR.multi``): the pitch acceleration of each vehicle is weighed with that
vehicle's own wheelbase, not the fleet's length (docs/model.md §9, "Several actuators")."""

import numpy as np
import pytest

from vbikit import config, control, simulate
from vbikit.control.controllers import _half_wheelbases, _kind_weights

BASE = ('[bridge]\nlength = 16.0\nn_modes = 2\n[road]\nclass = "C"\nseed = 3\n'
        '[simulation]\nspeed = 25.0\ndt = 1e-3\nt_after = 0.0\nx_start = -2.0\n')
THETA = control.LQR().weights


def _plan(text):
    s = config.loads(BASE + text)
    return s, config.build_plan(s)


def test_each_vehicle_of_a_fleet_its_own_wheelbase():
    _, one = _plan('[vehicle]\nmodel = "half-car"\n')
    _, two = _plan('[[vehicles]]\nmodel = "half-car"\ncount = 2\nheadway = 20.0\n')
    _, mixed = _plan('[[vehicles]]\nmodel = "half-car"\ncount = 2\nheadway = 20.0\n'
                     '[[vehicles]]\nmodel = "truck"\nx_start = -80.0\n')
    l = 2.8  # the half car's wheelbase (vehicle.HalfCar), m
    w1, how1 = _kind_weights(THETA, one.system)
    w2, how2 = _kind_weights(THETA, two.system)
    assert how1 == how2 == "kind"
    np.testing.assert_allclose(w1[0], [THETA[0], THETA[0] * (l / 2) ** 2, THETA[1], THETA[2]], rtol=1e-15)
    np.testing.assert_allclose(w2, w1, rtol=1e-12)  # was THETA[0] (22.8 / 2)^2: the convoy's length
    np.testing.assert_allclose(_half_wheelbases(mixed.system), [1.4, 1.4, 2.5], rtol=1e-12)
    wm, howm = _kind_weights(THETA, mixed.system)
    names, kinds = control.cost_outputs(mixed.system)
    assert howm == "output" and wm.shape == (1, len(names))
    np.testing.assert_allclose(wm[0, kinds == 1], THETA[0] * np.array([1.4, 1.4, 2.5]) ** 2, rtol=1e-12)
    assert np.all(wm[0, kinds == 0] == THETA[0]) and np.all(wm[0, kinds == 3] == THETA[2])


@pytest.mark.parametrize("design", ["vehicle"])
def test_a_far_convoy_s_first_car_is_the_car_alone(design):
    """Two half cars 60 m apart under the vehicle-only LQR of the paper's theta: the cars' designs decouple, so
    until the second car reaches the bridge the first car's crossing is that of the car alone (1e-9 of each
    output's peak); with the fleet's length as wheelbase its pitch weight was 66x too large."""
    ctrl = f'[controller]\nkind = "lqr"\ndesign = "{design}"\n'
    s1, p1 = _plan('[vehicle]\nmodel = "half-car"\n' + ctrl)
    s2, p2 = _plan('[[vehicles]]\nmodel = "half-car"\ncount = 2\nheadway = 60.0\n' + ctrl)
    r1 = simulate.simulate(p1, config.build_road(s1, p1), config.build_controller(s1).feedback(p1))
    r2 = simulate.simulate(p2, config.build_road(s2, p2), config.build_controller(s2).feedback(p2))
    n = min(p1.nt, int(1.8 / p1.dt))  # the second car is 60 m behind: on the approach road until t = 2.3 s
    for q in ("body_acceleration", "pitch_acceleration", "actuator_force_1", "actuator_force_2"):
        a = r1.histories[q][0, :n]
        b = r2.histories[q + "_1" if not q[-1].isdigit() else q][0, :n]
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a)), q
