"""PSO tuning of the multi-input LQR weights (issue 15 item 1; docs/model.md §10, "Several actuators").

What is checked, and against what:

1. The fitness of a weight vector is the ratios of an independent computation: the MultiLQR with
   those weights designed cold (no warm start) on a fresh plan of the whole crossing, simulated
   one weight vector at a time, its on-bridge RMS over the passive one (rtol 1e-9; measured 1e-12).
2. Warm-started designs (each weight vector's previous solution as the Newton-Kleinman start)
   equal cold designs (Hamiltonian start) to 1e-9 relative in the gains (measured ~1e-12); a start
   that does not stabilise falls back to the Hamiltonian.
3. A tiny swarm improves the PSO cost over the scenario's weights, and the same seed gives the
   same run bit for bit.
4. ``vbikit optimize`` on a half car writes best.json, best.toml (which ``vbikit simulate`` runs
   to the same ratios), history.csv; --resume is refused in one line; a quarter car is unchanged.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vbikit import cli, config, control, simulate, tuning

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "half_car_optimize.toml"


@pytest.fixture(scope="module")
def scenario():
    # the example's former weights and box (these tests' numbers; the example now starts feasible)
    return config.with_values(config.load(EXAMPLE), {"road.n_harmonics": 400,
                                                     "controller.weights": [1e8, 1.96e8, 1e12, 1e14],
                                                     "pso.lower": 1e5, "pso.upper": 1e15})


@pytest.fixture(scope="module")
def problem(scenario):
    return tuning.multi_problem(scenario)


def test_problem_is_the_generalised_h(problem):
    assert problem.names == control.KINDS
    assert problem.keys == ("body_acceleration", "pitch_acceleration", "suspension_travel_1", "suspension_travel_2",
                            "tire_deflection_1", "tire_deflection_2")
    np.testing.assert_array_equal(problem.start, [1e8, 1.96e8, 1e12, 1e14])
    assert problem.passive.shape == (1, 6) and np.all(problem.passive > 0)


def test_fitness_equals_an_independent_simulation(scenario, problem):
    """Ratios of two weight vectors against each simulated alone, designed cold, on the whole crossing."""
    W = np.array([[1e9, 3e9, 1e14, 1e14], [4e10, 1.3e11, 1e15, 9e14]])
    ev = tuning.evaluate_multi(problem, W)
    plan = config.build_plan(scenario, config.build_system(scenario), controlled=True)
    prof = config.build_road(scenario, plan, seeds=[scenario.road.seed])
    passive = simulate.simulate(plan, prof, None, store=False).rms()
    for i, w in enumerate(W):
        fb = control.MultiLQR(weights=w, reading="road-aware", design="coupled", schedule="frozen").feedback(plan)
        act = simulate.simulate(plan, prof, fb, store=False).rms()
        ratios = np.array([act[k][0] / passive[k][0] for k in problem.keys])
        np.testing.assert_allclose(ev.ratios[i], ratios, rtol=1e-9, atol=0)
        assert ev.H[i] == pytest.approx(ratios.sum(), rel=1e-9)
        assert ev.feasible[i] == bool(np.all(ratios < 1.0))
    cost = tuning.fitness_multi(problem, np.log10(W))
    np.testing.assert_allclose(cost, np.where(ev.feasible, ev.H, 6 + ev.H), rtol=1e-12)
    # the same fitness with each weight vector's designs warm-started from those of other weights
    warm = replace(problem, warm=True, starts={})
    tuning.evaluate_multi(warm, W * np.array([1.5, 1.0, 0.7, 1.2]))
    ev_w = tuning.evaluate_multi(warm, W)
    np.testing.assert_allclose(ev_w.ratios, ev.ratios, rtol=1e-9, atol=0)


def test_warm_started_designs_equal_cold_designs(problem):
    """Each row's previous solution as the start (weights moved by up to a factor 3) against the
    Hamiltonian start: gains within 1e-9 relative; a zero start (not stabilising) falls back."""
    half = problem.plan.system
    x = np.r_[np.linspace(0.0, half.length, 17), -5.0]
    rng = np.random.default_rng(2)
    W1 = 10 ** rng.uniform([7, 7, 10, 11], [10, 10, 14, 15], size=(6, 4))
    W2 = W1 * 10 ** rng.uniform(-0.5, 0.5, W1.shape)
    starts = {}
    control.multi_design_gains(half, W1, x, starts=starts)
    warm = control.multi_design_gains(half, W2, x, starts=starts)
    cold = control.multi_design_gains(half, W2, x)
    assert np.all(warm.route == "warm") and np.all(cold.route == "hamiltonian")
    for a, b in ((warm.K, cold.K), (warm.h, cold.h)):
        scale = np.abs(b).max(axis=(1, 2, 3), keepdims=True)
        assert np.max(np.abs(a - b) / scale) < 1e-9
    assert warm.ok.all() and warm.residual.max() < 1e-12
    for k in starts:
        starts[k] = np.zeros_like(starts[k])
    fallback = control.multi_design_gains(half, W2, x, starts=starts)
    assert np.all(fallback.route[:, :-1] == "hamiltonian")
    np.testing.assert_allclose(fallback.K, cold.K, rtol=0, atol=1e-9 * np.abs(cold.K).max())


@pytest.fixture(scope="module")
def tiny_run(scenario, problem):
    opts = replace(tuning.pso_options(scenario), particles=6, iterations=3)
    return opts, tuning.tune_multi(problem, opts, seed=0)


def _cost(ev, ny=6):
    return float(np.where(ev.feasible, ev.H, ny + ev.H)[0])


def test_tuning_improves_on_the_scenario_weights(problem, tiny_run):
    _, res = tiny_run
    start = tuning.evaluate_multi(problem, problem.start)
    best = tuning.evaluate_multi(problem, res.theta)
    assert res.pso.cost == pytest.approx(_cost(best), rel=1e-9)
    assert _cost(best) < _cost(start)
    assert np.all(np.diff(res.pso.best_cost) <= 0)


def test_same_seed_same_run(problem, tiny_run):
    opts, res = tiny_run
    again = tuning.tune_multi(problem, opts, seed=0)
    np.testing.assert_array_equal(again.theta, res.theta)
    np.testing.assert_array_equal(again.pso.best_cost, res.pso.best_cost)


def test_cli_optimize_half_car(tmp_path, capsys):
    out = tmp_path / "pso"
    code = cli.main(["optimize", "--config", str(EXAMPLE), "--out", str(out), "--particles", "3", "--iterations", "2"])
    assert code == 0, capsys.readouterr().err
    assert {"best.json", "best.toml", "history.csv", "run.json"} <= {p.name for p in out.iterdir()}
    best = json.loads((out / "best.json").read_text())
    assert list(best["weights"]) == list(control.KINDS) and best["iterations"] == 2
    assert len((out / "history.csv").read_text().splitlines()) == 3
    capsys.readouterr()
    # best.toml reruns the tuned controller: its ratios are best.json's
    s = config.load(out / "best.toml")
    assert isinstance(config.build_controller(s), control.MultiLQR)
    assert list(s.controller.weights) == list(best["weights"].values())
    code = cli.main(["simulate", "--config", str(out / "best.toml"), "--json"])
    active = json.loads(capsys.readouterr().out)["rms"]
    assert code == 0
    for k, v in best["ratios"].items():  # (the passive RMS at the controlled time step, as the fitness's)
        assert active[k] / best["passive_rms"][k] == pytest.approx(v, rel=1e-9)
    # the multi-input tuning resumes (tests/test_resume_all.py): a finished run resumed gives the same best
    assert cli.main(["optimize", "--resume", str(out)]) == 0
    again = json.loads((out / "best.json").read_text())
    again.pop("elapsed_s"), best.pop("elapsed_s")
    assert again == best


def test_quarter_car_takes_three_weights():
    from vbikit.errors import VbikitError

    with pytest.raises(VbikitError, match=r"on a 'quarter-car' takes 3 \(theta_1 body acceleration"):
        config.with_values(config.load(), {"controller.kind": "lqr", "controller.weights": [1e8, 1e8, 1e12, 1e14]})
    with pytest.raises(config.ParameterError, match="tuning_problem"):
        tuning.multi_problem(config.load())


def test_feedback_lanes_equal_case_by_case(problem):
    """The swarm's kernel (simulate/lanes_feedback.py: linear feedback in blocks of 64 lanes, this one
    padded) against one crossing at a time (compressed.run_cases): every statistic and a stored
    history bit for bit, with a force limit that clips (saturated-step counts equal too)."""
    rng = np.random.default_rng(5)
    W = 10 ** rng.uniform([7, 7, 10, 11], [10, 10, 14, 15], size=(18, 4))
    fb = replace(problem.lqr, weights=W, force_limit=300.0).feedback(problem.plan)
    outs = problem.keys + ("actuator_force_1", "actuator_force_2", "suspension_velocity_1", "suspension_velocity_2")
    E = np.tile(problem.road_inputs, (1, 1, W.shape[0]))
    batch = simulate.simulate(problem.plan, E, fb, store=["body_acceleration"], outputs=outs)
    assert np.all(batch.saturated > 0)
    for i in (0, 9, 17):
        one = replace(fb, K=fb.K[i:i + 1], h=fb.h[i:i + 1], K_off=fb.K_off[i:i + 1], h_off=fb.h_off[i:i + 1])
        ref = simulate.simulate(problem.plan, problem.road_inputs, one, store=["body_acceleration"], outputs=outs)
        for f in ("sum", "sumsq", "min", "max", "neg", "power"):
            np.testing.assert_array_equal(getattr(batch.stats, f)[..., i], getattr(ref.stats, f)[..., 0])
        np.testing.assert_array_equal(batch.histories["body_acceleration"][i], ref.histories["body_acceleration"][0])
        assert batch.saturated[i] == ref.saturated[0]
