"""The batch kernels of vbikit.simulate: the portable kernel (public numba API only) and the SIMD-lane
kernel (``simulate/_simd.py``, numba internals) give the same numbers bit for bit, the SIMD kernel is
used only after its self-check, and a failed check falls back to the portable kernel.

Measured on numba 0.68.1 / llvmlite 0.50.0: every history, statistic and saturation count of the
portable kernel equals the SIMD kernel's exactly (100 LQR cases with saturation, three plans, block
widths 8, 16 and 32, padded last blocks; the SIMD kernel runs 16 lanes since 2026-12-25).
"""

from __future__ import annotations

import ast
import pathlib
from dataclasses import replace

import numpy as np
import pytest

from vbikit import bridge, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError
from vbikit.simulate import _simd, kernels

SRC = pathlib.Path(simulate.__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cases():
    """A plan that starts on the approach road and ends past the span, 41 LQR cases (half of them
    saturating) on 41 roads, and the same roads passive."""
    sysm = system.coupled_system(bridge.paper_beam(), vehicle.QuarterCar(), speed=20.0, n_modes=5)
    p = simulate.prepare(sysm, dt=simulate.DEFAULT_DT, x_start=-2.0, t_after=0.3)
    W = 10 ** np.random.default_rng(3).uniform(6, 14, (41, 3))
    fb = control.LQR(weights=W, schedule="constant", force_limit=2.5e5).feedback(p)
    r = road.harmonic_profiles(road.RoadSpec(road_class="C", n_harmonics=100), seeds=range(41))
    return p, fb, simulate.road_inputs(p, r)


def _same(a: simulate.Results, b: simulate.Results):
    assert a.names == b.names
    np.testing.assert_array_equal(a.saturated, b.saturated)
    for name in a.histories:
        np.testing.assert_array_equal(a.histories[name], b.histories[name], err_msg=name)
    for key in a.stats.keys():
        np.testing.assert_array_equal(a.stats[key], b.stats[key], err_msg=key)


@pytest.mark.parametrize("B, chunk", [(9, 256), (16, 256), (41, 256), (41, 13), (2, 256)])
def test_portable_kernel_is_bit_identical_to_simd(cases, B, chunk):
    """Forced portable kernel against the SIMD kernel (16 lanes): portable blocks of 16 and 64 lanes, full and padded."""
    p, fb, E = cases
    assert kernels.simd_status(16).ok, kernels.simd_status(16).reason
    fbB = replace(fb, K=fb.K[:B], h=fb.h[:B], K_off=fb.K_off[:B], h_off=fb.h_off[:B])
    for feedback in (None, fbB):
        simd = simulate.simulate(p, E[:, :, :B], feedback, chunk=chunk, workers=1, kernel="simd")
        port = simulate.simulate(p, E[:, :, :B], feedback, chunk=chunk, workers=1, kernel="portable")
        _same(simd, port)
        if feedback is not None:
            assert 0 < np.count_nonzero(port.saturated) < B or B < 9  # the clipping branch runs, not everywhere
    _same(simulate.simulate(p, E[:, :, :B], fbB, chunk=chunk, workers=2), simd)  # "auto", two threads


def test_self_check_exercises_feedback_saturation_and_padding():
    """The self-check problem runs every branch the SIMD kernel has: feedback, clipping, a padded last
    block, stored and unstored outputs, both windows; and a one-ulp change of one result fails it."""
    st, oy, g, rec, E, B = kernels._check_problem(16)
    assert B % 8 != 0 and g.active and g.limit > 0
    acc = kernels._accumulators(B, oy.C.shape[1], 2, E.shape[0])
    kernels.run_blocks(st, oy, g, rec, E, 1, acc, (0.0,) * 16)
    assert 0 < np.count_nonzero(acc.sat) and np.all(np.isfinite(acc.s_sq))
    assert not np.array_equal(acc.s_sum[0], acc.s_sum[1])  # the record leaves the bridge window
    assert np.all(acc.hist[:, :, -1] != 0.0)
    # the SIMD kernel matches the case-by-case reference of the check, and so does the portable one
    assert kernels.simd_status(16).ok
    ref = kernels._accumulators(B, oy.C.shape[1], 2, E.shape[0])
    Y = np.zeros((oy.C.shape[1], B, E.shape[0]))
    kernels.run_cases(st, oy, g._replace(table=np.ascontiguousarray(g.table[:, :, 1:1 + B])),
                      np.ascontiguousarray(E[:, :, 1:1 + B]), Y, ref.sat, np.zeros(st.T.shape[2] + 1), 0, E.shape[0])
    kernels.window_stats(Y, rec, ref)
    for name in ("s_sum", "s_sq", "s_min", "s_max", "s_neg", "s_pow", "sat"):
        np.testing.assert_array_equal(getattr(acc, name), getattr(ref, name), err_msg=name)
    np.testing.assert_array_equal(acc.hist, Y[[0, 2]])


def test_failed_self_check_falls_back_to_portable(cases, monkeypatch):
    """A SIMD kernel that differs in one bit is detected at first use: "auto" runs the portable kernel
    (same numbers as before), "simd" is a one-line error."""
    p, fb, E = cases
    ref = simulate.simulate(p, E[:, :, :41], None, kernel="portable", workers=1)
    good = _simd.run_blocks

    def off_by_one_ulp(st, oy, g, rec, E, lo, acc, lanes):
        good(st, oy, g, rec, E, lo, acc, lanes)
        acc.s_sq[0, 0, 0] = np.nextafter(acc.s_sq[0, 0, 0], np.inf)

    monkeypatch.setattr(_simd, "run_blocks", off_by_one_ulp)
    kernels.simd_status.cache_clear()
    try:
        status = kernels.simd_status(16)
        assert not status.ok and "s_sq" in status.reason
        _same(simulate.simulate(p, E[:, :, :41], None, kernel="auto", workers=1), ref)
        with pytest.raises(ParameterError, match="kernel 'simd' cannot run"):
            simulate.simulate(p, E[:, :, :41], None, kernel="simd", workers=1)
    finally:
        monkeypatch.undo()
        kernels.simd_status.cache_clear()
    assert kernels.simd_status(16).ok


def test_bad_kernel_name(cases):
    p, _, E = cases
    with pytest.raises(ParameterError, match="kernel = 'fast' must be one of auto, simd, portable"):
        simulate.simulate(p, E[:, :, :2], kernel="fast")


def test_numba_internals_only_in_the_simd_module():
    """Nothing but simulate/_simd.py imports numba.core or llvmlite, or names an LLVM intrinsic."""
    offenders = []
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        mods = set()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                mods |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                mods.add(node.module)
        internal = any(m.startswith(("numba.core", "llvmlite")) for m in mods)
        if path.name != "_simd.py" and (internal or "llvm." in text):
            offenders.append(str(path.relative_to(SRC)))
        if path.name == "_simd.py":
            assert "llvm." not in text.replace("llvm_ir.", "")  # no hand-written intrinsic names
            assert "overload(" not in text and "import overload" not in text  # no global operator overloads
    assert offenders == []
