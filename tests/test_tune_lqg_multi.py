"""Tuning the LQG of a vehicle with several actuators (issue 21: every controller tunes on every vehicle): the
regulator's three weights theta of the scenario's LQG (its filter, sensors and noise fixed), one filter and P
regulators per iteration, every particle on road s on the sensor noise of case s (common random numbers)."""

import json

import numpy as np
import pytest

from vbikit import cli, config, simulate, tuning

HALF = ('[vehicle]\nmodel = "half-car"\nc_s = 300.0\n[bridge]\nlength = 16.0\nn_modes = 2\n'
        '[simulation]\nspeed = 25.0\ndt = 1e-3\nt_after = 0.0\n[pso]\nroad_seeds = [0, 1]\n'
        '[controller]\nkind = "lqg"\ndesign = "vehicle"\nforce_limit = 3000.0\n')


@pytest.mark.parametrize("fitness", ["H", "comfort"])
def test_multi_input_lqg_fitness_is_its_crossings(fitness):
    """Two weight vectors: each particle's first road is the LQG's own crossing of that road (the noise of case
    0, what vbikit simulate draws) to 1e-12; the fitness's roads share the noise across particles, so two
    particles with the same weights give the same numbers on every road."""
    s = config.loads(HALF)
    prob = tuning.multi_problem(s, controller="lqg", fitness=fitness)
    assert prob.names == ("theta_1", "theta_2", "theta_3") and prob.lqg is not None
    W = np.array([prob.start, prob.start * np.array([1.0, 10.0, 1.0]), prob.start])
    ev = tuning.evaluate_multi(prob, W)
    np.testing.assert_array_equal(ev.M[0], ev.M[2])  # common random numbers
    assert not np.allclose(ev.M[0], ev.M[1])
    for i in range(2):
        lqg = config.with_values(s, {"controller.weights": [float(x) for x in W[i]]})
        fb = config.build_controller(lqg).feedback(prob.plan)
        rms = simulate.simulate(prob.plan, prob.road_inputs[:, :, :1], fb, store=False, outputs=prob.keys).rms()
        np.testing.assert_allclose(ev.M[i, 0], [rms[k][0] for k in prob.keys], rtol=1e-12)


def test_multi_input_lqg_through_the_cli(tmp_path):
    """vbikit optimize --controller lqg on a half car: best.json's controller, three weights theta, and best.toml
    an LQG with them."""
    cfg = tmp_path / "h.toml"
    cfg.write_text(HALF)
    out = tmp_path / "o"
    assert cli.main(["optimize", "--config", str(cfg), "--controller", "lqg", "--particles", "4", "--iterations",
                     "2", "--quiet", "--out", str(out)]) == 0
    best = json.loads((out / "best.json").read_text())
    assert best["controller"] == "lqg" and list(best["weights"]) == ["theta_1", "theta_2", "theta_3"]
    again = config.load(out / "best.toml")
    assert again.controller.kind == "lqg"
    np.testing.assert_allclose(again.controller.weights, list(best["weights"].values()), rtol=1e-12)
