"""The comfort fitness on a vehicle with several axles (issue 21: every tuning takes every fitness): the
W_k-weighted RMS of each body's vertical acceleration over the passive one, plus a force penalty; feasible when
every other cost output is at most passive (docs/model.md §10)."""

import json

import numpy as np
import pytest

from vbikit import cli, config, control, metrics, simulate, tuning

HALF = ('[vehicle]\nmodel = "half-car"\nc_s = 300.0\n[bridge]\nlength = 16.0\nn_modes = 2\n'
        '[simulation]\nspeed = 25.0\ndt = 1e-3\nt_after = 0.0\n[pso]\nroad_seeds = [0, 1]\n')
LQR = '[controller]\nkind = "lqr"\ndesign = "vehicle"\nweights = [1e8, 2.29e8, 1.86e11, 4.17e12]\nforce_limit = 3000.0\n'


def _direct(plan, E, fb, keys):
    """Each road's plain RMS of ``keys``, W_k RMS of the body acceleration and mean actuator force RMS (kN)."""
    m = plan.system.vehicle.actuators.shape[1]
    forces = [f"actuator_force_{a + 1}" for a in range(m)]
    res = simulate.simulate(plan, E, fb, store=["body_acceleration"], outputs=tuple(keys) + tuple(forces))
    rms = res.rms()
    return (np.stack([rms[k] for k in keys], axis=1), metrics.weighted_body_rms(res),
            np.mean([rms[f] for f in forces], axis=0) / 1e3)


def test_multi_input_comfort_equals_its_crossings():
    """The comfort ratios, H and feasibility of two weight vectors equal those formed from the crossings
    themselves (one weight vector at a time, the passive car's on the same roads), to 1e-12."""
    s = config.loads(HALF + LQR)
    prob = tuning.multi_problem(s, fitness="comfort", force_penalty=0.05)
    keys = prob.keys
    assert keys[0] == "body_acceleration" and prob.passive_wk.shape == (2, 1)
    W = np.array([prob.start, prob.start * np.array([1.0, 1.0, 10.0, 1.0])])
    ev = tuning.evaluate_multi(prob, W)
    E = prob.road_inputs
    pas, pas_wk, _ = _direct(prob.plan, E, None, keys)
    np.testing.assert_allclose(prob.passive_wk[:, 0], pas_wk, rtol=1e-12)
    for i, w in enumerate(W):
        fb = control.MultiLQR(weights=tuple(w), design="vehicle", force_limit=3000.0).feedback(prob.plan)
        M, wk, force = _direct(prob.plan, E, fb, keys)
        want = (M / pas).mean(axis=0)
        want[0] = (wk / pas_wk).mean()
        np.testing.assert_allclose(ev.ratios[i], want, rtol=1e-12)
        assert ev.H[i] == pytest.approx(want[0] + 0.05 * force.mean(), rel=1e-12)
        assert ev.feasible[i] == bool(np.all(want[1:] <= 1.0))
    assert not np.allclose(ev.ratios[0], ev.ratios[1])


def test_half_car_skyhook_comfort_equals_its_crossings():
    s = config.loads(HALF + '[controller]\nkind = "skyhook"\nmode = "active"\nforce_limit = 3000.0\n')
    prob = tuning.hook_problem(s, "skyhook", fitness="comfort")
    ev = tuning.evaluate_hook(prob, np.array([[2000.0]]))
    E = prob.road_inputs
    pas, pas_wk, _ = _direct(prob.plan, E, None, prob.keys)
    fb = control.Skyhook(c_sky=2000.0, mode="active", force_limit=3000.0).feedback(prob.plan)
    M, wk, force = _direct(prob.plan, E, fb, prob.keys)
    want = (M / pas).mean(axis=0)
    want[0] = (wk / pas_wk).mean()
    np.testing.assert_allclose(ev.ratios[0], want, rtol=1e-12)
    assert ev.H[0] == pytest.approx(want[0], rel=1e-12)  # no force penalty


def test_multi_input_comfort_through_the_cli(tmp_path, capsys):
    """vbikit optimize --fitness comfort on a half car: best.json's fitness kind, ratios named with the weighted
    body acceleration, its fitness that of its weights (evaluate_multi), and best.toml runs them."""
    cfg = tmp_path / "h.toml"
    cfg.write_text(HALF + LQR)
    out = tmp_path / "o"
    assert cli.main(["optimize", "--config", str(cfg), "--fitness", "comfort", "--force-penalty", "0.02",
                     "--particles", "4", "--iterations", "2", "--quiet", "--out", str(out)]) == 0
    best = json.loads((out / "best.json").read_text())
    assert best["fitness_kind"] == "comfort" and best["force_penalty"] == 0.02
    assert list(best["ratios"])[0] == "weighted_body_acceleration"
    prob = tuning.multi_problem(config.loads(HALF + LQR), fitness="comfort", force_penalty=0.02)
    ev = tuning.evaluate_multi(prob, np.array([list(best["weights"].values())]))
    # best.json's fitness is the swarm's (a batch of 4 particles): each case's numbers do not depend on the batch
    # around it, and JSON keeps 17 digits; 1e-9 leaves room for the last digits of the RMS sums
    assert ev.H[0] == pytest.approx(best["fitness"], rel=1e-9)
    again = config.load(out / "best.toml")
    np.testing.assert_allclose(again.controller.weights, list(best["weights"].values()), rtol=1e-12)
