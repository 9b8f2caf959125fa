"""Tuning a hook law on a vehicle with several axles (issue 15, 5): the law at every suspension,
the generalised H of the multi-input tuning (every cost output's RMS over passive)."""

import json

import numpy as np
import pytest

from vbikit import cli, config, control, simulate, tuning

HALF = ('[vehicle]\nmodel = "half-car"\nc_s = 300.0\n[bridge]\nn_modes = 3\n[road]\nn_harmonics = 200\n'
        '[controller]\nkind = "skyhook"\nc_min = 200.0\nc_max = 6000.0\nforce_limit = 3000.0\n'
        '[simulation]\ndt = 1e-3\n')


@pytest.fixture(scope="module")
def scenario():
    return config.loads(HALF)


@pytest.mark.parametrize("mode", ["semi-active", "active"])
def test_half_car_hook_fitness_equals_its_crossings(scenario, mode):
    """The generalised H of two c_sky values equals the sum over the six cost outputs of the RMS of
    the law's own crossing (control.Skyhook(...).feedback, one at a time) over the passive car's,
    within rtol 1e-12 (the same kernels, batched against one at a time)."""
    s = config.with_values(scenario, {"controller.mode": mode})
    prob = tuning.hook_problem(s, "skyhook")
    keys = control.cost_outputs(prob.plan.system)[0]
    assert prob.keys == keys and len(keys) == 6
    c = np.array([[1500.0], [6000.0]])
    ev = tuning.evaluate_hook(prob, c)
    E = prob.road_inputs
    # the passive reference: the car without the law; a semi-active car keeps its damper, held at c_passive
    held = None
    if mode == "semi-active":
        law0 = control.Skyhook(mode=mode, c_min=200.0, c_max=6000.0)
        held = tuning._held_damper(law0.feedback(prob.plan), s.controller.passive_damping(), 1)
        assert prob.c_passive == s.controller.passive_damping() == 3100.0
    pas = simulate.simulate(prob.plan, E, held, store=False, outputs=keys).rms()
    for i, (c_sky,) in enumerate(c):
        law = control.Skyhook(c_sky=c_sky, mode=mode, c_min=200.0, c_max=6000.0, force_limit=3000.0)
        act = simulate.simulate(prob.plan, E, law.feedback(prob.plan), store=False, outputs=keys).rms()
        want = np.array([act[k][0] / pas[k][0] for k in keys])
        np.testing.assert_allclose(ev.ratios[i], want, rtol=1e-12)
        assert ev.H[i] == pytest.approx(want.sum(), rel=1e-12)
        assert ev.feasible[i] == bool(np.all(want < 1.0))
    assert not np.allclose(ev.ratios[0], ev.ratios[1])


def test_half_car_skyhook_through_the_cli(tmp_path, capsys, scenario):
    """vbikit optimize on a half-car skyhook scenario: best.json names the numbered outputs, its
    fitness is at most the best of the first iteration's, best.toml runs the tuned law; the comfort fitness
    runs too (since 2026-12-25), its body ratio the W_k-weighted one."""
    cfg = tmp_path / "h.toml"
    cfg.write_text(HALF)
    out = tmp_path / "o"
    assert cli.main(["optimize", "--config", str(cfg), "--particles", "4", "--iterations", "2", "--out", str(out)]) == 0
    best = json.loads((out / "best.json").read_text())
    assert best["controller"] == "skyhook" and set(best["ratios"]) == set(control.cost_outputs(
        config.build_system(scenario))[0])
    first = float((out / "history.csv").read_text().splitlines()[1].split(",")[1])
    assert best["fitness"] <= first
    law = config.build_controller(config.load(out / "best.toml"))
    assert law.c_sky == pytest.approx(best["parameters"]["c_sky"])
    capsys.readouterr()
    assert cli.main(["optimize", "--config", str(cfg), "--fitness", "comfort", "--particles", "4", "--iterations",
                     "2", "--quiet", "--out", str(tmp_path / "o2")]) == 0
    best = json.loads((tmp_path / "o2" / "best.json").read_text())
    assert best["fitness_kind"] == "comfort" and "weighted_body_acceleration" in best["ratios"]
