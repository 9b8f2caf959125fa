"""Tuning behind a real actuator (issue 21: tuning works for every controller): the hook laws (an active law's
actuator, a semi-active damper's valve) and the multi-input LQR of a half car are tuned on the crossings
``vbikit simulate`` runs with the ``[controller]`` actuator (bandwidth, rate limit, sampling)."""

import numpy as np
import pytest

from vbikit import config, control, simulate, tuning

QC = ('[bridge]\nlength = 16.0\nn_modes = 2\n[simulation]\nspeed = 25.0\ndt = 1e-3\nt_after = 0.0\n'
      '[controller]\nkind = "skyhook"\nc_min = 100.0\nc_max = 5000.0\nforce_limit = 3000.0\n')
REAL = {"controller.bandwidth": 15.0, "controller.rate_limit": 1e5, "controller.sample_rate": 250.0}


@pytest.mark.parametrize("mode", ["semi-active", "active"])
def test_hook_fitness_behind_the_actuator_equals_its_crossings(mode):
    """The fitness ratios of two c_sky values equal those of the law's own crossing through control.Actuated
    (the scenario path) over the passive reference, to 1e-12; and they differ from the ideal actuator's."""
    s = config.with_values(config.loads(QC), {"controller.mode": mode, **REAL})
    prob = tuning.hook_problem(s, "skyhook")
    ideal = tuning.hook_problem(config.with_values(config.loads(QC), {"controller.mode": mode}), "skyhook")
    assert prob.actuator == s.controller.actuator() and ideal.actuator is None
    c = np.array([[1500.0], [4000.0]])
    ev, ev0 = tuning.evaluate_hook(prob, c), tuning.evaluate_hook(ideal, c)
    E = prob.road_inputs
    keys = tuning.RATIO_KEYS
    for i, (c_sky,) in enumerate(c):
        law = control.Skyhook(c_sky=c_sky, mode=mode, c_min=100.0, c_max=5000.0, force_limit=3000.0)
        fb = control.Actuated(law, s.controller.actuator()).feedback(prob.plan)
        act = simulate.simulate(prob.plan, E, fb, store=False, outputs=keys).rms()
        want = np.array([act[k][0] for k in keys]) / prob.passive[0]
        np.testing.assert_allclose(ev.ratios[i], want, rtol=1e-12)
    assert np.max(np.abs(ev.ratios - ev0.ratios)) > 1e-3  # the actuator is in the tuning's crossings
    np.testing.assert_array_equal(prob.passive, ideal.passive)  # the passive reference has no actuator


def test_half_car_multi_input_tuning_behind_the_actuator():
    """The multi-input LQR tuning of a half car behind a 20 Hz, 500 Hz-sampled actuator: its ratios equal the
    tuned weights' crossing through control.Actuated to 1e-12, and differ from the ideal actuator's."""
    text = ('[vehicle]\nmodel = "half-car"\nc_s = 300.0\n[bridge]\nlength = 16.0\nn_modes = 2\n'
            '[simulation]\nspeed = 25.0\ndt = 1e-3\nt_after = 0.0\n[controller]\nkind = "lqr"\ndesign = "vehicle"\n'
            'weights = [1e8, 2.29e8, 1.86e11, 4.17e12]\nforce_limit = 3000.0\n')
    s = config.loads(text + "bandwidth = 20.0\nsample_rate = 500.0\n")
    prob = tuning.multi_problem(s)
    ideal = tuning.multi_problem(config.loads(text))
    assert prob.actuator is not None and ideal.actuator is None
    W = np.array([prob.start, prob.start * 3.0])
    ev, ev0 = tuning.evaluate_multi(prob, W), tuning.evaluate_multi(ideal, W)
    for i, w in enumerate(W):
        lqr = control.MultiLQR(weights=tuple(w), design="vehicle", force_limit=3000.0)
        fb = control.Actuated(lqr, s.controller.actuator()).feedback(prob.plan)
        act = simulate.simulate(prob.plan, prob.road_inputs, fb, store=False, outputs=prob.keys).rms()
        want = np.array([act[k][0] for k in prob.keys]) / prob.passive[0]
        np.testing.assert_allclose(ev.ratios[i], want, rtol=1e-12)
    assert np.max(np.abs(ev.ratios - ev0.ratios)) > 1e-3
