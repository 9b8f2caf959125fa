"""The compressed general kernels (simulate/compressed.py, loop.py) against the dense reference kernel
(tests/dense_reference.py).

Both integrate the same step; the compressed ones skip the structural zeros and sum in another
order, so every output agrees to rounding: within 1e-12 of its peak, for histories and statistics.
"""

import numpy as np
import pytest

from dense_reference import dense_steps, simulate_dense
from vbikit import bridge, simulate, system, vehicle
from vbikit.road import RoadSpec, harmonic_profiles

DT = 5e-4


@pytest.fixture(scope="module")
def paper():
    beam = bridge.paper_beam()
    return beam, bridge.modes(beam, 5)


@pytest.fixture(scope="module")
def rough():
    return harmonic_profiles(RoadSpec(road_class="C"), seeds=[4, 5, 6])


def fleet(paper, parts):
    beam, modes = paper
    return system.coupled_system(beam, modes=modes, fleet=[system.Placed(v, x, sp) for v, x, sp in parts])


def agree(plan, road, feedback=None, tol=1e-12):
    """Compressed and dense kernels agree on every output history and statistic (relative to its peak)."""
    new = simulate.simulate(plan, road, feedback)
    ref = simulate_dense(plan, road, feedback)
    assert new.names == ref.names
    for i, k in enumerate(ref.names):
        peak = max(float(np.max(np.abs(ref.histories[k]))), 1e-300)
        assert np.max(np.abs(new.histories[k] - ref.histories[k])) <= tol * peak, k
        for f in ("min", "max"):
            assert np.max(np.abs(new.stats[f][:, i] - ref.stats[f][:, i])) <= tol * peak, (k, f)
        n = ref.stats["count"][:, None]
        for f, scale in (("sum", peak), ("sumsq", peak * peak)):
            assert np.max(np.abs(new.stats[f][:, i] - ref.stats[f][:, i]) / n) <= tol * scale, (k, f)
    assert np.max(np.abs(new.stats["neg"] - ref.stats["neg"])) <= 2  # samples within rounding of zero
    assert np.array_equal(new.saturated, ref.saturated)
    if ref.airborne is not None:
        assert np.max(np.abs(new.airborne - ref.airborne)) <= 1
    return new


def test_half_car(paper, rough):
    beam, modes = paper
    plan = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(), 20.0, modes=modes), DT)
    agree(plan, rough)


def test_fleet_of_a_quarter_and_a_half_car_at_different_speeds(paper, rough):
    plan = simulate.prepare(fleet(paper, [(vehicle.QuarterCar(), 0.0, 22.0), (vehicle.HalfCar(), -15.0, 17.0)]), DT)
    r = agree(plan, rough)
    assert r.batch == 3


def test_lift_off_on_class_c(paper, rough):
    q = vehicle.QuarterCar()
    plan = simulate.prepare(fleet(paper, [(q, 0.0, 20.0), (vehicle.HalfCar(), -12.0, 20.0)]), DT, lift_off=True)
    r = agree(plan, rough)
    assert np.all(r.airborne[0, 0] > 0)  # the quarter car flies in every case: the lift-off path runs


def test_rank_two_feedback(paper, rough):
    q = vehicle.QuarterCar()
    s2 = fleet(paper, [(q, 0.0, 20.0), (q, -8.0, 20.0)])
    K = np.zeros((1, 2, 2, s2.n_state))
    K[0, :, 0, s2.state_index("u_s_1'")] = 3000.0
    K[0, :, 0, s2.state_index("u_u_1")] = -2e4
    K[0, :, 1, s2.state_index("u_s_2'")] = 1000.0
    K[0, 1, 1, s2.state_index("q_1")] = 5e3
    h = np.zeros((1, 2, 2, 2))
    h[0, :, 0, 0] = 1e3
    fb = system.Feedback(K=K, h=h, grid=np.array([0.0, beam_length(paper)]), force_limit=150.0)
    r = agree(simulate.prepare(s2, DT, lift_off=True), rough, fb)
    assert np.all(r.saturated > 0)


def beam_length(paper):
    return paper[0].length


def test_lanes_equal_cases_bit_for_bit(paper, rough):
    """The lane kernel (passive linear batches) and the case kernel give the same bits."""
    beam, modes = paper
    plan = simulate.prepare(system.coupled_system(beam, vehicle.HalfCar(), 20.0, modes=modes), DT)
    many = simulate.simulate(plan, rough, workers=1)
    for b in range(3):
        E = simulate._road_inputs_general(plan, rough)[:, :, b:b + 1]
        one = simulate.simulate(plan, E, workers=1)
        for k in plan.names:
            assert np.array_equal(one.histories[k][0], many.histories[k][b]), k
        for f in ("sum", "sumsq", "min", "max", "neg"):
            assert np.array_equal(one.stats[f][..., 0], many.stats[f][..., b]), f


def test_reduced_step_solves_equal_the_full_solve(paper):
    """prepare solves each step only for the bridge and the vehicles with a wheel on the span (the others'
    rows are their own constant step): the same step matrices as one solve of the whole system."""
    q, h = vehicle.QuarterCar(), vehicle.HalfCar()
    s3 = fleet(paper, [(q, 0.0, 22.0), (h, -20.0, 17.0), (vehicle.MovingForce(P=5e4), -35.0, 20.0)])
    plan = simulate.prepare(s3, DT, lift_off=True)
    T, Gr, Fs, Wa, Wc0, Wc1 = dense_steps(plan)
    steps = np.array([int(np.flatnonzero(plan.step_row == r)[0]) for r in range(T.shape[0])])
    ss = system.state_space(s3, plan.x_c, plan.X)
    full = simulate._step_rows_general(ss, steps, 0.5 * DT)
    nz, ne, nw = s3.n_state, 2 * s3.vehicle.n_wheels, s3.vehicle.n_wheels
    mine = np.concatenate([T, Gr, Fs[:, :, None], Wa, Wc0, Wc1], axis=2)
    scale = np.max(np.abs(full), axis=(0, 1))
    assert np.max(np.abs(mine - full) / np.maximum(scale, 1e-300)) < 1e-12
    assert full.shape[2] == nz + 2 * ne + 1 + Wa.shape[2] + 2 * nw
    # the decoupled blocks are exact zeros, not rounding
    off = plan.X[steps] < 0.0
    k = int(np.flatnonzero(off[:, 2] & off[:, 3] & ~off[:, 0])[0])  # the half car before the span
    N = s3.n_modes
    assert np.all(T[k, :N, N + 2:N + 6] == 0.0) and np.all(T[k, N + 2:N + 6, :N] == 0.0)


def test_an_output_selection_is_a_subset_of_all_outputs(paper, rough):
    plan = simulate.prepare(fleet(paper, [(vehicle.QuarterCar(), 0.0, 20.0), (vehicle.HalfCar(), -12.0, 20.0)]), DT,
                            lift_off=True)
    every = simulate.simulate(plan, rough)
    some = ("contact_force_1", "bridge_midspan_moment", "tire_force_3")
    part = simulate.simulate(plan, rough, outputs=some)
    for k in some:
        assert np.array_equal(part.histories[k], every.histories[k]), k


def test_equal_rows_share_their_entries():
    """share_equal_rows keeps every row bit for bit and stores repeated rows once."""
    from vbikit.simulate import compressed
    rng = np.random.default_rng(3)
    base = rng.standard_normal((4, 6)) * (rng.random((4, 6)) < 0.5)
    base[2] = 0.0  # an empty row
    A = base[rng.integers(0, 4, size=40)].reshape(10, 4, 6)
    A[3, 1, 2] = 7.0  # one row differs
    rows = compressed.compress_parts([(A, 0)])
    shared = compressed.share_equal_rows(rows)
    assert np.array_equal(simulate._expand(shared, A.shape), A)
    assert shared.idx.size < rows.idx.size


def test_dense_outputs_of_a_plan_head_are_the_first_rows():
    """Plan.head on a general plan keeps the whole crossing's compressed output rows; its dense output map
    is the first nt rows of the whole plan's, bit for bit (it used to fail on the length)."""
    from vbikit import bridge, simulate, system, vehicle

    s = system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(), 20.0, n_modes=3)
    p = simulate.prepare(s, 1e-3)
    a, b = p.dense_outputs(), p.head(500).dense_outputs()
    assert b.C.shape[0] == 500
    for k in ("C", "D_r", "d_0", "D_c"):
        assert np.array_equal(getattr(a, k)[:500], getattr(b, k)), k
