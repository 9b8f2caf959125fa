"""Wheelbase preview with the coupled design (was refused: vehicle-only only): the preview design of
``control.preview_gains`` on the coupled model frozen with the front axle at one position (the constant schedule;
the preview filter's gains are one design, so the frozen schedule stays one clear error)."""

import numpy as np
import pytest

from vbikit import config, control, simulate
from vbikit.errors import VbikitError

W = (1e8, 1.96e8, 1e10, 1e12)


def _plan(stiffer=1.0):
    s = config.loads('[vehicle]\nmodel = "half-car"\n[bridge]\nn_modes = 3\n'
                     f'youngs_modulus = {3.5e10 * stiffer}\n[simulation]\ndt = 2.5e-4\nspeed = 20.0\n')
    return s, config.build_plan(s)


def _gap(plan):
    """The largest relative difference of the coupled and the vehicle-only preview gains on the vehicle."""
    pv = control.MultiLQR(weights=W, design="vehicle", preview=4, r=1e-4)._preview(plan)
    pc = control.MultiLQR(weights=W, design="coupled", schedule="constant", preview=4, r=1e-4)._preview(plan)
    N, nd = plan.system.n_modes, plan.system.n_dof
    q = np.arange(N, nd)
    idx = np.r_[q, nd + q]
    modes = np.r_[np.arange(N), nd + np.arange(N)]
    assert np.max(np.abs(pc.K[:, :, modes])) > 0.0 and np.all(pv.K[:, :, modes] == 0.0)  # gains on the bridge
    return max(np.max(np.abs(pc.K[:, :, idx] - pv.K[:, :, idx])) / np.max(np.abs(pv.K[:, :, idx])),
               np.max(np.abs(pc.H_filter - pv.H_filter)) / np.max(np.abs(pv.H_filter)))


def test_the_coupled_preview_tends_to_the_vehicle_only_one_on_a_stiff_bridge():
    """On the paper's bridge the coupled preview differs from the vehicle-only one by 9.1e-5 of the largest gain
    (measured 2026-12-25: a light half car on a heavy deck; asserted within a factor 3); on a bridge 1e4 times
    stiffer the deck hardly moves and the difference shrinks (measured 4.1e-6, 22x less; at least 10x asked)."""
    g1, g2 = _gap(_plan()[1]), _gap(_plan(1e4)[1])
    assert 9.1e-5 / 3 < g1 < 9.1e-5 * 3
    assert g2 < 0.1 * g1


def test_the_coupled_preview_through_the_scenario_and_the_frozen_schedule_refused():
    text = ('[vehicle]\nmodel = "half-car"\n[bridge]\nn_modes = 3\n[simulation]\ndt = 5e-4\nspeed = 20.0\n'
            '[road]\nclass = "C"\n[controller]\nkind = "lqr"\npreview = 4\nr = 1e-4\ndesign = "coupled"\n')
    s = config.loads(text + 'schedule = "constant"\n')
    plan = config.build_plan(s)
    r = simulate.simulate(plan, config.build_road(s, plan), config.build_controller(s).feedback(plan))
    assert all(np.all(np.isfinite(v)) for v in r.histories.values())
    with pytest.raises(VbikitError, match="schedule = 'constant'"):  # at construction, before any work
        config.loads(text)
