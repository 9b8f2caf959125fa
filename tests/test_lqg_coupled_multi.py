"""The LQG of a vehicle with several actuators, coupled design (docs/model.md §21, "Several actuators"): the
bridge modes in the filter and the regulator, frozen with the front contact point at midspan."""

import numpy as np
import pytest

from vbikit import config, control, simulate
from vbikit.control.lqg_general import fleet_designs

BASE = ('[bridge]\nn_modes = 5\n[simulation]\ndt = 5e-4\nspeed = 20.0\n[road]\nclass = "C"\n'
        '[controller]\nkind = "lqg"\nr = 1e-4\n')


def _case(veh, design, extra=""):
    s = config.loads(veh + BASE + f'design = "{design}"\n' + extra)
    plan = config.build_plan(s)
    ctl = config.build_controller(s)
    return s, plan, ctl


@pytest.mark.parametrize("veh", ['[vehicle]\nmodel = "half-car"\n', '[vehicle]\nmodel = "truck"\n'])
def test_the_coupled_design_s_regulator_and_filter(veh):
    """Its regulator is the multi-input LQR's constant-schedule coupled design at midspan (exactly: the same
    Riccati solution), its filter holds the vehicle design's states plus every bridge mode (two states each)
    and is stable, and the crossing differs from the vehicle-only design's."""
    s, plan, ctl = _case(veh, "coupled")
    d = ctl.design_on(plan)
    _, plan_v, ctl_v = _case(veh, "vehicle")
    dv = ctl_v.design_on(plan_v)
    assert d.Phi.shape[0] == dv.Phi.shape[0] + 2 * plan.system.n_modes
    w, how = control.controllers._kind_weights(np.atleast_2d(ctl.weights), plan.system)
    g = control.MultiLQR(weights=w, weighting=how, design="coupled", schedule="constant", r=1e-4,
                         position=0.5 * plan.system.length).gains(plan)
    zc = d.index >= 0
    np.testing.assert_allclose(d.K[:, :, zc], g.K[:, 0][:, :, d.index[zc]], rtol=0, atol=1e-12 * np.abs(g.K).max())
    np.testing.assert_allclose(d.K[:, :, ~zc], g.h[:, 0], rtol=0, atol=1e-12 * np.abs(g.h).max())
    assert np.max(np.linalg.eigvals(d.A - d.filter.L[0] @ d.C_y).real) < 0.0
    assert np.max(np.abs(np.linalg.eigvals(d.Phi))) < 1.0
    prof = config.build_road(s, plan)
    Fc = simulate.simulate(plan, prof, ctl.feedback(plan)).histories["actuator_force_1"]
    Fv = simulate.simulate(plan_v, config.build_road(s, plan_v), ctl_v.feedback(plan_v)).histories["actuator_force_1"]
    assert np.all(np.isfinite(Fc)) and np.max(np.abs(Fc - Fv)) > 1e-6 * np.max(np.abs(Fv))


def test_a_convoy_s_coupled_lqg_runs_per_vehicle():
    """Two half cars, each its own coupled LQG: each car's design is the coupled design of that car alone on the
    bridge (regulator to 1e-12 of its largest gain, the filter with every bridge mode), and the convoy runs with
    lift-off (finite)."""
    s, plan, ctl = _case('[[vehicles]]\nmodel = "half-car"\ncount = 2\nheadway = 20.0\n', "coupled")
    s = config.with_values(s, {"simulation.lift_off": True, "road.class": "E"})
    plan = config.build_plan(s)
    _, alone, ctl1 = _case('[vehicle]\nmodel = "half-car"\n', "coupled")
    d1 = ctl1.design_on(alone)
    designs = fleet_designs(config.build_controller(s), plan)
    assert len(designs) == 2
    for _, d in designs:
        assert d.Phi.shape == d1.Phi.shape
        np.testing.assert_allclose(d.K, d1.K, rtol=0, atol=1e-12 * np.abs(d1.K).max())
    r = simulate.simulate(plan, config.build_road(s, plan), config.build_controller(s).feedback(plan))
    assert all(np.all(np.isfinite(v)) for v in r.histories.values())
