"""A semi-active damper behind a real actuator: the valve (docs/model.md §22, the ``actuator`` constraint on a
``passive`` law).

The valve's lag, sampling and rate and size limits act on the damper's force *demand*
``D_{k+1} = limit(a D_k + (1 - a) u_held)``; the damper then realises the demand under passivity,
``F = -c v`` with ``c = clip(-D / v, c_min, c_max)``. Checked here against closed forms of that model: a valve
that cannot move keeps the softest damper (the passive car with ``c_min``), ``c_min = c_max`` makes the valve
irrelevant, a fast valve converges to the ideal damper at first order in ``dt`` (one step of zero-order hold),
sampling holds the demand between sample instants, and the force always dissipates within its limit.
"""

from __future__ import annotations

import numpy as np
import pytest
from benchmark_code import load_benchmark

bench = load_benchmark("bench_combinations")


def _run(veh: str, ctrl: dict, dt: float = 2e-3, lift: bool = False):
    d = bench.scenario_dict("skyhook", veh, lift, "ideal", "one-span", 1, "C")
    d["simulation"]["dt"] = dt
    d["controller"] = {"kind": "skyhook", "mode": "semi-active", "c_sky": 3000.0, "c_min": 100.0, "c_max": 5000.0,
                       **ctrl}
    status, msg, _, sc, res = bench.run_one(d)
    assert status == "ran", msg
    return sc, res


def _series(res, q):
    return bench._series(res.histories, q)


@pytest.mark.parametrize("veh", ["quarter-car", "half-car"])
def test_a_valve_that_cannot_move_keeps_the_softest_damper(veh):
    """Demand 0 at the start (a car at rest: skyhook asks for nothing) and a rate limit of 1e-9 N/s: the demand
    stays ~0, so the damper stays at c_min: the crossing is the ideal damper held at c_min."""
    _, stuck = _run(veh, {"rate_limit": 1e-9, "bandwidth": 50.0})
    _, soft = _run(veh, {"c_min": 100.0, "c_max": 100.0})
    for q in ("body_acceleration", "actuator_force", "suspension_travel"):
        for a, b in zip(_series(stuck, q), _series(soft, q)):
            assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), q


def test_with_one_damping_the_valve_does_not_matter():
    """With c_min = c_max = c every regime's row is F + c v = 0 whatever the demand, so the valve (lag, rate
    limit, sampling, delay) cannot change the force; 1e-10 of the peak: the crossings differ only in the
    rounding of the regime iteration's solves (the same rows, reached in another order)."""
    _, valve = _run("half-car", {"c_min": 800.0, "c_max": 800.0, "bandwidth": 5.0, "rate_limit": 1e3,
                                 "sample_rate": 50.0, "delay": 1})
    _, ideal = _run("half-car", {"c_min": 800.0, "c_max": 800.0})
    for a, b in zip(_series(valve, "body_acceleration"), _series(ideal, "body_acceleration")):
        assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b))


def test_a_fast_valve_converges_to_the_ideal_damper_at_first_order():
    """A 10 kHz valve sampled every step lags the ideal damper by one step of zero-order hold: the difference
    halves with the step (measured ratio 0.5 +- 0.15)."""
    diffs = []
    for dt in (2e-3, 1e-3):
        _, fast = _run("quarter-car", {"bandwidth": 1e4}, dt=dt)
        _, ideal = _run("quarter-car", {}, dt=dt)
        a, b = _series(fast, "body_acceleration")[0], _series(ideal, "body_acceleration")[0]
        diffs.append(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))
    assert 0.0 < diffs[0] < 0.2  # measured 2.0e-3 (one 2 ms step of hold against the body's 1-10 Hz motion)
    assert 0.35 <= diffs[1] / diffs[0] <= 0.65, diffs  # first order: measured 0.49


def test_sampling_holds_the_demand_between_sample_instants():
    """No lag, 50 Hz sampling (every 10th step at dt = 2 ms): where the damper realises its demand (strictly inside
    its band) the force is the held command, constant from one sample instant to the next."""
    sc, res = _run("quarter-car", {"sample_rate": 50.0}, dt=2e-3)
    F, v = _series(res, "actuator_force")[0], _series(res, "suspension_velocity")[0]
    inside = (np.abs(F) > 100.0 * np.abs(v) * (1 + 1e-9)) & (np.abs(F) < 5000.0 * np.abs(v) * (1 - 1e-9))
    k = np.flatnonzero(inside[1:] & inside[:-1]) + 1  # consecutive demand steps k-1, k
    same = np.isclose(F[k], F[k - 1], rtol=0, atol=1e-9 * np.max(np.abs(F)))
    new_sample = (k - 1) % 10 == 0  # the demand changes one step after a sample instant
    assert inside.sum() > 50  # enough steps inside the band for the check to bite (measured 106 of 361)
    assert np.all(same[~new_sample]) and not np.all(same[new_sample])


@pytest.mark.parametrize("veh", ["quarter-car", "truck-3"])
def test_the_force_dissipates_within_its_limit(veh):
    sc, res = _run(veh, {"bandwidth": 20.0, "rate_limit": 2e5, "force_limit": 400.0, "delay": 1,
                         "sample_rate": 100.0}, lift=True)
    forces, vel = _series(res, "actuator_force"), _series(res, "suspension_velocity")
    assert len(forces) == len(vel) >= 1
    for F, v in zip(forces, vel):
        assert np.max(F * v) <= 1e-9 * np.max(np.abs(F)) * np.max(np.abs(v))
        assert np.max(np.abs(F)) <= 400.0 * (1 + 1e-12)
    assert np.sum(res.saturated) > 0  # the limit bites
