"""Robust tuning over several road seeds evaluates each weight vector on each road exactly as a tuning on that road
alone does (the off-span gains included: a start on the approach road runs them)."""

from __future__ import annotations

import numpy as np

from vbikit import config, tuning


def test_each_seed_of_a_robust_tuning_is_that_seeds_own_evaluation():
    s = config.loads("[simulation]\nx_start = -8.0\ndt = 1e-3\n[bridge]\nn_modes = 3\n[pso]\nroad_seeds = [1, 2]\n")
    theta = np.array([[1e8, 1e12, 1e14], [1e9, 1e11, 1e13]])
    both = tuning.evaluate(tuning.tuning_problem(s), theta)
    for i, seed in enumerate((1, 2)):
        alone = tuning.evaluate(tuning.tuning_problem(s, road_seeds=[seed]), theta)
        # bit for bit (the off-span gains were dropped for several seeds: 2e-10..7e-10 apart)
        np.testing.assert_array_equal(both.per_seed[:, i], alone.per_seed[:, 0])
