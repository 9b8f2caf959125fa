"""The paper's weight-tuning problem: batched fitness, constraint ranking, the PSO beats the printed weights."""

from dataclasses import replace

import numpy as np
import pytest

from vbikit import config, tuning


@pytest.fixture(scope="module")
def problem():
    s = config.with_values(config.load(), {"road.n_harmonics": 400})
    return tuning.tuning_problem(s)


def test_batched_swarm_equals_particle_by_particle(problem):
    X = 10 ** np.random.default_rng(3).uniform(5, 15, (12, 3))
    ev = tuning.evaluate(problem, X)
    for i in range(X.shape[0]):
        one = tuning.evaluate(problem, X[i])
        np.testing.assert_allclose(one["ratios"][0], ev["ratios"][i], rtol=1e-10, atol=0)
        assert one["feasible"][0] == ev["feasible"][i]


def test_fitness_ranks_feasible_before_infeasible(problem):
    X = np.random.default_rng(4).uniform(5, 15, (40, 3))
    cost = tuning.fitness(problem, X)
    ev = tuning.evaluate(problem, 10.0**X)
    assert ev["feasible"].any() and (~ev["feasible"]).any()
    assert cost[ev["feasible"]].max() < 3.0 <= cost[~ev["feasible"]].min()
    np.testing.assert_allclose(cost[ev["feasible"]], ev["H"][ev["feasible"]], rtol=0, atol=0)
    # the ratios are RMS(active) / RMS(passive) on the same road
    np.testing.assert_allclose(ev["M"][:, 0, :] / problem.passive[0], ev["ratios"], rtol=1e-15)


def test_only_weight_ratios_matter(problem):
    th = np.array([[3e8, 2e12, 5e13]])
    a = tuning.evaluate(problem, th)["ratios"]
    b = tuning.evaluate(problem, th * 1e3)["ratios"]
    np.testing.assert_array_equal(a, b)


def test_robust_tuning_averages_seeds():
    s = config.with_values(config.load(), {"road.n_harmonics": 300})
    th = np.array([[1e8, 1e14, 3e14], [1e8, 1e12, 1e14]])
    both = tuning.evaluate(tuning.tuning_problem(s, road_seeds=(0, 5)), th)
    r0 = tuning.evaluate(tuning.tuning_problem(s, road_seeds=(0,)), th)["ratios"]
    r5 = tuning.evaluate(tuning.tuning_problem(s, road_seeds=(5,)), th)["ratios"]
    np.testing.assert_allclose(both["ratios"], (r0 + r5) / 2, rtol=1e-12)


def test_pso_beats_paper_weights_and_baseline(problem):
    """A reduced run (30 x 15) already finds a feasible optimum better than the printed and baseline weights."""
    opts = replace(tuning.pso_options(config.load()), particles=30, iterations=15)
    res = tuning.tune(problem, opts, seed=0)
    assert res.feasible and np.all(res.ratios < 1.0)
    paper = tuning.evaluate(problem, config.PAPER_WEIGHTS)
    base = tuning.evaluate(problem, config.BASELINE_WEIGHTS)
    cost = lambda ev: ev["H"][0] if ev["feasible"][0] else 3 + ev["H"][0]
    assert res.H < cost(paper) and res.H < cost(base)
    # measured with this reduced swarm: H = 1.53; the full 100 x 100 run reaches 1.357
    # (body acceleration 0.45, suspension travel 0.55, tire deflection 0.36 of passive)
    assert res.H < 1.6
    # same seed, same result
    again = tuning.tune(problem, opts, seed=0)
    np.testing.assert_array_equal(res.theta, again.theta)


def test_landscape_over_ratios(problem):
    a, b, cost = tuning.landscape(problem, n=5)
    assert cost.shape == (5, 5) and a[0] == -10 and b[-1] == 10
    assert np.isfinite(cost).all() and (cost < 3).any()
