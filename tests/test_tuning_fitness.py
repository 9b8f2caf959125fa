"""The selectable fitness of the weight tuning (comfort, force penalty) and the LQG in the loop (issue 15, 5)."""

import json

import numpy as np
import pytest

from vbikit import cli, comfort, config, control, simulate, tuning

#: Weight vectors: two feasible for the comfort fitness on the paper's car, one not (travel 1.7 x passive).
THETA = np.array([[1e8, 1e12, 1e14], [1e8, 1e14, 3e14], [1e8, 1e10, 1e10]])


@pytest.fixture(scope="module")
def scenario():
    return config.with_values(config.load(), {"road.n_harmonics": 300})


def _rms(a, on):
    """RMS over the on-bridge window of histories (B, nt), (B,)."""
    a = a[:, on]
    return np.sqrt(np.mean(a * a, axis=1))


@pytest.mark.parametrize("controller", ["lqr", "lqg"])
def test_comfort_fitness_equals_simulate_plus_wk(scenario, controller):
    """The comfort fitness of two weight vectors (LQR and LQG in the loop, force penalty 0.2 per kN)
    equals, within rtol 1e-9, the one computed from first principles: whole crossings with every
    history stored, the body acceleration W_k-filtered (comfort.weighted_acceleration), RMS over
    the on-bridge window, each weight vector on its own (the LQG's noise of a single crossing)."""
    prob = tuning.tuning_problem(scenario, fitness="comfort", force_penalty=0.2, controller=controller)
    ev = tuning.evaluate(prob, THETA)
    plan = config.build_plan(scenario, config.build_system(scenario), controlled=True)
    E = simulate.road_inputs(plan, config.build_road(scenario, plan))
    pas = simulate.simulate(plan, E, None)
    on = pas.on_bridge
    wk = lambda r: _rms(comfort.weighted_acceleration(r.histories["body_acceleration"], 1.0 / plan.dt), on)
    for i, th in enumerate(THETA):
        s = config.with_values(scenario, {"controller.kind": controller, "controller.weights": list(th)})
        act = simulate.simulate(plan, E, config.build_controller(s).feedback(plan))
        ratio = lambda k: (_rms(act.histories[k], on) / _rms(pas.histories[k], on))[0]
        cost = (wk(act) / wk(pas) + 0.2 * _rms(act.histories["actuator_force"], on) / 1e3)[0]
        np.testing.assert_allclose(ev.H[i], cost, rtol=1e-9)
        np.testing.assert_allclose(ev.ratios[i, 1:], [ratio("suspension_travel"), ratio("tire_deflection")],
                                   rtol=1e-9)
        assert ev.feasible[i] == (ratio("suspension_travel") <= 1.0 and ratio("tire_deflection") <= 1.0)
    assert ev.feasible.tolist() == [True, True, False]
    # the penalty is the only difference to the plain comfort ratio
    plain = tuning.evaluate(tuning.tuning_problem(scenario, fitness="comfort", controller=controller), THETA)
    np.testing.assert_array_equal(plain.ratios, ev.ratios)
    assert np.all(ev.H > plain.H)


@pytest.mark.parametrize("controller", ["lqr", "lqg"])
def test_tuning_runs_the_configured_actuator(scenario, controller):
    """[controller] bandwidth/sample_rate put the real actuator in the tuning's loop (LQR and LQG):
    the H ratios of two weight vectors equal those of `vbikit simulate`'s controller
    (config.build_controller, the actuator included) within rtol 1e-9, and differ from the ideal
    actuator's by more than 1e-3."""
    s = config.with_values(scenario, {"controller.bandwidth": 100.0, "controller.sample_rate": 1000.0})
    prob = tuning.tuning_problem(s, controller=controller)
    ev = tuning.evaluate(prob, THETA[:2])
    ideal = tuning.evaluate(tuning.tuning_problem(scenario, controller=controller), THETA[:2])
    plan = config.build_plan(s, config.build_system(s), controlled=True)
    E = simulate.road_inputs(plan, config.build_road(s, plan))
    pas = simulate.simulate(plan, E, None, store=False).rms()
    for i, th in enumerate(THETA[:2]):
        ctl = config.build_controller(config.with_values(s, {"controller.kind": controller,
                                                             "controller.weights": list(th)}))
        act = simulate.simulate(plan, E, ctl.feedback(plan), store=False).rms()
        want = [act[k][0] / pas[k][0] for k in tuning.RATIO_KEYS]
        np.testing.assert_allclose(ev.ratios[i], want, rtol=1e-9)
    assert np.all(np.abs(ev.ratios / ideal.ratios - 1.0).max(axis=1) > 1e-3)


def test_bad_fitness_options_are_parameter_errors(scenario):
    from vbikit.errors import ParameterError

    with pytest.raises(ParameterError, match="fitness"):
        tuning.tuning_problem(scenario, fitness="speed")
    with pytest.raises(ParameterError, match="comfort fitness"):
        tuning.tuning_problem(scenario, force_penalty=1.0)  # a penalty with the fitness H
    with pytest.raises(ParameterError, match="force_penalty"):
        tuning.tuning_problem(scenario, fitness="comfort", force_penalty=-1.0)
    with pytest.raises(ParameterError, match="frozen"):
        tuning.tuning_problem(scenario, controller="lqg", schedule="constant")
    with pytest.raises(ParameterError, match="controller"):
        tuning.tuning_problem(scenario, controller="pid")


def test_lqg_in_the_loop_shares_the_noise_and_is_its_own_controller(scenario):
    """Every particle of an LQG swarm sees the sensor noise of a single crossing (common random
    numbers): a batch equals its vectors one by one, bit for bit; the LQG differs from the LQR
    (the estimate is not the state), and noise-free ideal sensors of every state bring it back."""
    prob = tuning.tuning_problem(scenario, controller="lqg")
    ev = tuning.evaluate(prob, THETA)
    for i in range(THETA.shape[0]):
        np.testing.assert_array_equal(tuning.evaluate(prob, THETA[i]).M[0], ev.M[i])
    lqr = tuning.evaluate(tuning.tuning_problem(scenario), THETA)
    assert np.all(np.abs(ev.ratios[:, 0] / lqr.ratios[:, 0] - 1) > 1e-4)
    # several roads: the first is the single-road problem's, bit for bit; the fitness averages the roads
    two = tuning.evaluate(tuning.tuning_problem(scenario, controller="lqg", road_seeds=(0, 5)), THETA[:2])
    np.testing.assert_array_equal(two.per_seed[:, 0], ev.per_seed[:2, 0])
    np.testing.assert_allclose(two.H, two.per_seed.mean(axis=1).sum(axis=1), rtol=1e-15)


def test_lqg_weight_vector_without_a_design_costs_inf(scenario, monkeypatch):
    """A weight vector whose Riccati design fails (forced here) costs inf and leaves the others unchanged."""
    prob = tuning.tuning_problem(scenario, controller="lqg")
    ev = tuning.evaluate(prob, THETA)
    real = control.design_gains

    def second_fails(*a, **k):
        g = real(*a, **k)
        ok = g.ok.copy()
        ok[1:2] = False
        return g._replace(ok=ok)

    monkeypatch.setattr(control, "design_gains", second_fails)
    evb = tuning.evaluate(prob, THETA)
    np.testing.assert_array_equal(evb.M[[0, 2]], ev.M[[0, 2]])
    assert evb.ok.tolist() == [True, False, True]
    assert tuning._cost(evb)[1] == np.inf and tuning._cost(evb)[0] == tuning._cost(ev)[0]


def test_optimize_lqg_comfort_improves_and_best_toml_reproduces(tmp_path, capsys):
    """vbikit optimize --controller lqg --fitness comfort (6 particles x 3 iterations): the optimum beats
    the scenario's own weights, and `vbikit simulate --config best.toml` gives its W_k ratio and its
    travel and tire ratios (rtol 1e-9)."""
    cfg = tmp_path / "s.toml"
    cfg.write_text('[road]\nn_harmonics = 300\n[controller]\nweights = [1e8, 1e12, 1e14]\n'
                   'sensors = ["body_acceleration", "suspension_travel", "wheel_acceleration"]\n'
                   '[pso]\nlower = 1e6\nupper = 1e14\n')
    out = tmp_path / "run"
    assert cli.main(["optimize", "--config", str(cfg), "--controller", "lqg", "--fitness", "comfort",
                     "--particles", "6", "--iterations", "3", "--landscape", "0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "PSO-LQG" in printed and "fitness comfort" in printed
    best = json.loads((out / "best.json").read_text())
    assert best["controller"] == "lqg" and best["fitness_kind"] == "comfort" and best["schedule"] == "frozen"
    assert best["sensors"] == ["body_acceleration", "suspension_travel", "wheel_acceleration"]
    start = tuning.evaluate(tuning.tuning_problem(config.load(cfg), fitness="comfort", controller="lqg"),
                            [1e8, 1e12, 1e14])
    assert best["feasible"] and best["fitness"] < start.H[0]
    assert config.load(out / "best.toml").controller.kind == "lqg"
    assert cli.main(["simulate", "--config", str(out / "best.toml"), "--json"]) == 0
    summ = json.loads(capsys.readouterr().out)
    assert summ["controller"].startswith("LQG")
    r, p = best["ratios"], best["passive_rms"]
    np.testing.assert_allclose(summ["wk_rms_body_acceleration"] / p["wk_rms_body_acceleration"],
                               r["weighted_body_acceleration"], rtol=1e-9)
    for k in ("suspension_travel", "tire_deflection"):
        np.testing.assert_allclose(summ["rms"][k] / p[k], r[k], rtol=1e-9)


def test_optimize_lqg_interrupt_and_resume_bit_identical(tmp_path, capsys, monkeypatch):
    """An LQG tuning resumes like the LQR's: run.json records --controller lqg and --fitness comfort,
    the resumed run ends as the uninterrupted one, and options contradicting the stored run are one line."""
    cfg = tmp_path / "s.toml"
    cfg.write_text('[road]\nn_harmonics = 200\n')
    argv = ["optimize", "--config", str(cfg), "--controller", "lqg", "--fitness", "comfort", "--force-penalty",
            "0.01", "--particles", "4", "--iterations", "3", "--landscape", "0", "--out"]
    assert cli.main(argv + [str(tmp_path / "ref")]) == 0
    real, calls = tuning.fitness, []

    def flaky(problem, X):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(problem, X)

    monkeypatch.setattr(tuning, "fitness", flaky)
    assert cli.main(argv + [str(tmp_path / "run")]) == 130
    monkeypatch.setattr(tuning, "fitness", real)
    capsys.readouterr()
    for bad, flag in ((["--controller", "lqr"], "--controller"), (["--fitness", "H"], "--fitness")):
        assert cli.main(["optimize", "--resume", str(tmp_path / "run"), *bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{flag}" in err and "contradicts the stored run" in err
    assert cli.main(["optimize", "--resume", str(tmp_path / "run")]) == 0
    a = json.loads((tmp_path / "run" / "best.json").read_text())
    b = json.loads((tmp_path / "ref" / "best.json").read_text())
    a.pop("elapsed_s"), b.pop("elapsed_s")
    assert a == b and a["controller"] == "lqg" and a["force_penalty"] == 0.01
    assert (tmp_path / "run" / "history.csv").read_text() == (tmp_path / "ref" / "history.csv").read_text()


@pytest.mark.parametrize("argv, words", [
    (["--controller", "lqg", "--schedule", "constant"], "--schedule is an LQR option"),
    (["--force-penalty", "0.5"], "--fitness comfort"),
    (["--fitness", "comfort", "--force-penalty", "-1"], "--force-penalty"),
    (["--controller", "skyhook", "--resume", "x"], "--resume"),
])
def test_bad_optimize_combinations_are_one_line(tmp_path, capsys, argv, words):
    if "--resume" not in argv:
        argv = argv + ["--out", str(tmp_path / "o")]
    assert cli.main(["optimize", "--particles", "4", "--iterations", "1", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err
    assert not (tmp_path / "o").exists()


def test_examples_lqg_onboard_and_skyhook_comfort_run(tmp_path, capsys):
    """examples/lqg_onboard.toml (LQG from onboard sensors behind a 100 Hz actuator at 1 kHz, 5 kN) and
    examples/skyhook_comfort.toml (semi-active skyhook, the car's only damper) simulate; the LQG stays
    within its force limit and improves on passive; the semi-active damper's mean power is < 0; and
    optimize tunes what the config's kind names (a tiny swarm)."""
    from pathlib import Path

    ex = Path(__file__).resolve().parents[1] / "examples"
    rms = {}
    for name in ("lqg_onboard", "skyhook_comfort"):
        capsys.readouterr()
        assert cli.main(["simulate", "--config", str(ex / f"{name}.toml"), "--json"]) == 0
        rms[name] = json.loads(capsys.readouterr().out)
    lqg = rms["lqg_onboard"]
    assert lqg["peak"]["actuator_force"] <= 5000.0 * (1 + 1e-12)
    pas = config.with_values(config.load(ex / "lqg_onboard.toml"), {"controller.kind": "passive"})
    plan = config.build_plan(pas, config.build_system(pas))
    p = simulate.simulate(plan, config.build_road(pas, plan), None, store=False).rms()["body_acceleration"][0]
    assert lqg["rms"]["body_acceleration"] < p
    sky = rms["skyhook_comfort"]
    assert sky["mean_abs_actuator_power"] > 0.0 and sky["mean_actuator_power"] < 0.0
    out = tmp_path / "o"
    assert cli.main(["optimize", "--config", str(ex / "skyhook_comfort.toml"), "--fitness", "comfort",
                     "--particles", "4", "--iterations", "2", "--out", str(out)]) == 0
    assert json.loads((out / "best.json").read_text())["controller"] == "skyhook"
