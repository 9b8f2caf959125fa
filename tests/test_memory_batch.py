"""The memory of a batch of crossings (a study's chunk, a Monte Carlo batch): the guard's per-crossing bytes
follow the measured slope, and the chunks ``vbikit study`` sizes stay within their memory budget."""

import tracemalloc
import warnings

import pytest

from vbikit import config, study
from vbikit import simulate as sim

from test_memory import TRUCK3  # the same truck as the single crossings' tests

VEHICLES = {
    "quarter car": ("", {}),
    "quarter car, LQR": ("", {"controller.kind": "lqr"}),
    "half car": ('[vehicle]\nmodel = "half-car"\n', {}),
    "truck": (TRUCK3, {}),
}


def _scenario(name, over=None):
    text, o = VEHICLES[name]
    return config.with_values(config.loads(text), {"bridge.length": 30.0, **o, **(over or {})})


def _peak(fn) -> int:
    """Peak bytes ``tracemalloc`` measures while ``fn()`` runs (allocated during it)."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _batch_peak(s, plan, fb, B: int, store, workers=None) -> int:
    """The peak of ``B`` crossings on the prepared ``plan``: their road profiles synthesised and the batch
    run on ``workers`` threads (the road's too), the largest of two runs (on two threads the road's
    temporaries are made at once or one after the other: the guard is for the first)."""
    one_wheel = plan.general is None

    def run():
        road = config.build_road(s, plan if one_wheel else None, seeds=list(range(B)))
        sim.simulate(plan, road, fb, store=store, workers=workers)

    run()  # the kernels of this batch width compiled or loaded (compiling allocates)
    return max(_peak(run) for _ in range(2))


@pytest.mark.parametrize("name", list(VEHICLES))
def test_the_per_crossing_bytes_of_a_batch_follow_the_measured_slope(name):
    """The batch model's slope in ``B`` (``study._batch_bytes``, what ``crossing_memory`` adds for a batch)
    within [0.9, 1.3] of the measured one: the ``tracemalloc`` peak of the batch's roads and ``simulate`` on
    a prepared plan, 16 and 64 crossings, with all histories (``store=True``, h = the plan's outputs: the
    loop's phase, 16 h per step, the batch's histories and its chunk's) and without (``store=False``: a
    general plan's loop, 32 n_w per step; one contact point's road synthesis, on one thread, at 40 and 64
    crossings, where it is the largest phase of the estimate too: below, the padded block of the lane
    kernel that the estimate counts on each of two threads). Measured (30 m bridge): 0.99 to 1.06 with
    histories, 0.97 to 1.16 without; before, 8 (2 + 2 n_w + h) per step: 0.53 to 0.60 with histories,
    0.35 to 0.73 without (the road under each contact point once, the histories once)."""
    s = _scenario(name)
    system = config.build_system(s)
    plan = config.build_plan(s, system)
    fb = config.build_controller(s).feedback(plan)
    ny, nt = len(plan.outputs.names), plan.nt
    general = plan.general is not None
    n_w = plan.X.shape[1] if general else 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for store, (a, b), h, workers in ((True, (16, 64), ny, None),
                                          (False, (16, 64) if general else (40, 64), 0, None if general else 1)):
            meas = (_batch_peak(s, plan, fb, b, store, workers) - _batch_peak(s, plan, fb, a, store, workers)) / (b - a)
            est = (study._batch_bytes(s, nt, n_w, b, h, general) - study._batch_bytes(s, nt, n_w, a, h, general)) / (b - a)
            assert 0.9 <= est / meas <= 1.3, (name, store, est / nt, meas / nt)


@pytest.mark.parametrize("name", list(VEHICLES))
def test_the_estimate_of_a_studys_chunk_is_not_below_its_measured_peak(name):
    """``study.crossing_memory(s, B, 1)`` (a study's chunk: one history per crossing) against the
    ``tracemalloc`` peak of ``study.run_cases`` of ``B`` seeds (its plan built, its roads synthesised, its
    crossings run), 64 and 256 crossings: not below 0.9 of it, and at most 1.3 times it on a general plan
    (whose batch is beside the maps it keeps, not beside its peak), 1.6 times on one contact point (the
    plan's fixed temporaries, 24 MiB, counted as a process's resident memory sees them). Measured: half
    car and truck 1.04 and 1.05 at both sizes, the quarter car 1.51 and 1.24, with LQR 1.47 and 1.18 (up to
    1.70 with the tests on two pytest-xdist workers: the road synthesis's two threads' temporaries then
    coincide less often, so the one-wheel bound is 2.0);
    before, 1.29 and 1.06, 1.26 and 0.94 (a general plan's peak and its batch added, each road phase
    counted once, falling below as the batch grows), 1.05 and 0.92, 1.20 and 0.98."""
    s = _scenario(name)
    general = config.build_plan(s, config.build_system(s)).general is not None
    cache = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study.run_cases(s, list(range(2)), modes_cache=cache)  # the kernels compiled or loaded first
        for B in (64, 256):
            peak = max(_peak(lambda: study.run_cases(s, list(range(B)), modes_cache=cache)) for _ in range(2))
            r = study.crossing_memory(s, B, 1).bytes / peak
            assert 0.9 <= r <= (1.3 if general else 2.0), (name, B, r)


@pytest.mark.parametrize("name, mib", [("quarter car", 56), ("truck", 232)])
def test_a_studys_default_chunk_stays_within_its_memory_budget(name, mib, monkeypatch):
    """Without ``[study] chunk`` a point's seeds are split into chunks the guard sizes to fit
    ``study.CHUNK_BYTES``: the ``tracemalloc`` peak of such a chunk through ``study.run_cases`` (its plan
    built, its roads synthesised, its crossings run) is within the budget, and not far below it (at
    least half). Measured: the quarter car's chunk of 43 seeds 34 MiB in a budget of 56 MiB, the truck's
    (its plan's peak alone about 110 MiB) of 251 seeds 222 MiB in 232 MiB; before, sized by the
    underestimated per-crossing bytes, 110 seeds 64.7 MiB and 302 seeds 261.8 MiB."""
    budget = mib * 2**20
    monkeypatch.setattr(study, "CHUNK_BYTES", budget)
    s = _scenario(name)
    st = study.Study(base=s, axes=(), seeds=2000)
    n = st.chunk_seeds
    assert 1 < n < st.seeds
    cache = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        study.run_cases(s, st.road_seeds[:2], modes_cache=cache)  # the kernels compiled or loaded first
        peak = max(_peak(lambda: study.run_cases(s, st.road_seeds[:n], modes_cache=cache)) for _ in range(2))
    # the road synthesis's two threads may hold their temporaries at the same moment or not (a few MiB):
    # within 10 % of the budget, which the guard's process margin (PROCESS_BYTES) covers
    assert 0.5 * budget < peak <= 1.1 * budget, (name, n, peak / 2**20)
