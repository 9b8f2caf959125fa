"""The general time loop with wheelbase preview (docs/model.md §9 "Wheelbase preview", §18).

The step of :func:`vbikit.simulate.compressed.run_cases` (its helpers, unchanged), with the
controller's own states: the filter of the preview design, driven by the road elevation under the
front contact point ``r_1`` and stepped by the plant's trapezoidal rule,

    (I - h/2 A_f) xi_{k+1} = (I + h/2 A_f) xi_k + h/2 b_f (r_1,k + r_1,k+1) ,

solved row by row: ``L xi_{k+1} = N xi_k + gam (r_1,k + r_1,k+1)`` with ``L`` lower triangular
(the chain's ``I - h/2 A_f`` itself, by forward substitution; a filter whose ``A_f`` is not
triangular, the Padé's companion form, comes as ``L = I``, ``N = (I - h/2 A_f)^-1 (I + h/2 A_f)``).
The filter reads only ``r_1``, which is an input of the crossing, so ``xi_{k+1}`` is known before
the new level is solved and the feedback ``F = -(K z + H r + H_f xi)`` stays exact: its filter
term joins the right-hand side of the new level's system, ``(I + K W_a) F + .. = -(K P + H r) - H_f xi``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .compressed import (_accumulate, _airborne_at_prediction, _apply_new_level, _copy_window, _dot, _first_off,
                         _full_columns, _gain_rows, _load_level, _new_level_system, _outputs, _predict,
                         _reset, _start_case, _update_active, _write_case)
from .general import _solve_new_level

__all__ = ["PreviewFilter", "run_preview_cases"]


class PreviewFilter(NamedTuple):
    """The preview filter in the kernel's layout.

    Attributes
    ----------
    L : compressed.Rows
        Strictly lower part of the left-hand matrix, ``n_f`` rows.
    d : ndarray (n_f,)
        Its diagonal.
    N : compressed.Rows
        The right-hand matrix on ``xi_k``, ``n_f`` rows.
    gam : ndarray (n_f,)
        The right-hand column of ``r_1,k + r_1,k+1``.
    S0 : ndarray (n_f, n_w)
        Initial state per metre of road elevation under each contact point.
    H : ndarray (m, n_f, B)
        Gains on the filter states, cases last.
    trace : ndarray (B, n_f, nt)
        Written if it has cases: the filter states at every step.
    """

    L: tuple
    d: np.ndarray
    N: tuple
    gam: np.ndarray
    S0: np.ndarray
    H: np.ndarray
    trace: np.ndarray


@numba.njit(cache=True, nogil=True, inline="always")
def _filter_step(pv, k, E, b, xi, xn):  # pragma: no cover - compiled
    """``xn = xi_{k+1}`` of case ``b`` from ``xi = xi_k`` (forward substitution)."""
    u = E[k, 0, b] + E[k + 1, 0, b]
    for i in range(xi.size):
        s = _dot(pv.N, i, xi) + pv.gam[i] * u
        for p in range(pv.L.start[i], pv.L.end[i]):
            s -= pv.L.val[p] * xn[pv.L.idx[p]]
        xn[i] = s / pv.d[i]


@numba.njit(cache=True, nogil=True, inline="always")
def _filter_force(pv, b, xi, up):  # pragma: no cover - compiled
    """``up = H_f xi`` of case ``b``."""
    for a in range(up.size):
        s = 0.0
        for i in range(xi.size):
            s += pv.H[a, i, b] * xi[i]
        up[a] = s


@numba.njit(cache=True, nogil=True, inline="always")
def _preview_new_level(k, b, st, ct, g, E, P, z, F, c, ws, m, up):  # pragma: no cover - compiled
    """:func:`.compressed._step_new_level` with ``up = H_f xi_{k+1}`` on the feedback rows; returns clipped."""
    Waf, Wcf, Kk, S, rhs, A, isair, fP = ws
    nw = ct.W.size
    na = _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m)
    _full_columns(st, k, Waf, Wcf)
    _gain_rows(g, k + 1, b, Kk)
    clipped = False
    for _it in range(2 * nw + 4):
        _new_level_system(k, b, E, ct, Kk, m, P, Waf, Wcf, A, na, fP, S, rhs)
        for a in range(m):
            rhs[a] -= up[a]
        clipped = _solve_new_level(S, rhs, m, na, A, g.limit, F, c)
        _apply_new_level(P, Waf, Wcf, F, c, A, m, na, z)
        if not ct.on:
            break
        na = _update_active(k, b, E, ct, z, c, isair, A)
        if na < 0:
            break
    for j in range(nw):
        isair[j] = c[j] < 0.0
    return clipped


@numba.njit(cache=True, nogil=True)
def run_preview_cases(st, oy, ct, g, pv, rec, E, acc):  # pragma: no cover - compiled
    """Step every case of ``E`` through all steps under feedback with wheelbase preview.

    Parameters
    ----------
    st : compressed.CSteps
    oy : compressed.COutputs
    ct : compressed.CContact
    g : general.GGains
        Active; its ``table`` holds exactly the cases of ``E``.
    pv : PreviewFilter
        Its ``H`` holds exactly the cases of ``E``.
    rec : general.GRecord
    E : ndarray (nt, 2 n_w, B)
        Road elevation (m) and slope under each contact point; column 0 is the front one.
    acc : general.GAccumulators
        Written.

    Returns
    -------
    None
    """
    nt, ne, B = E.shape
    nw = ne // 2
    nz = st.s0.shape[0]
    m = st.m
    nf = pv.d.size
    x = np.zeros(nz + 2 * ne + m + 1)
    z = x[:nz]
    P = np.zeros(nz)
    y = np.zeros(oy.ny)
    F = np.zeros(max(m, 1))
    c = np.zeros(max(nw, 1))
    xi = np.zeros(nf)
    xn = np.zeros(nf)
    up = np.zeros(m)
    ws = (np.zeros((nz, max(m, 1))), np.zeros((nz, max(nw, 1))), np.zeros((max(m, 1), nz + nw)),
          np.zeros((max(m + nw, 1), max(m + nw, 1))), np.zeros(max(m + nw, 1)), np.zeros(max(nw, 1), dtype=np.int64),
          np.zeros(max(nw, 1), dtype=np.bool_), np.zeros(max(nw, 1)))
    k_off = _first_off(rec.win)
    ny = oy.ny
    q = (np.zeros((2, ny)), np.zeros((2, ny)), np.zeros((2, ny)), np.zeros((2, ny)), np.zeros((2, ny), dtype=np.int64),
         np.zeros((2, 2)), np.zeros((2, max(nw, 1)), dtype=np.int64))
    trace = pv.trace.shape[0] > 0
    for b in range(B):
        c[:] = 0.0
        ws[6][:] = False
        for i in range(nf):
            s = 0.0
            for j in range(nw):
                s += pv.S0[i, j] * E[0, 2 * j, b]
            xi[i] = s
        _start_case(st, g, E, b, x, F, ws[2], m, -1.0)  # F_0 = -(K z_0 + H r_0), unclipped
        _filter_force(pv, b, xi, up)
        clipped = False
        for a in range(m):
            Fa = F[a] - up[a]
            if g.limit > 0.0 and abs(Fa) > g.limit:
                Fa = g.limit if Fa > 0.0 else -g.limit
                clipped = True
            F[a] = Fa
        if clipped:
            acc.sat[b] += 1
        _reset(q)
        for k in range(nt):
            _load_level(k, E, b, F, x, nz, m)
            _outputs(k, oy, x, c, y, rec, acc, ct.W, b)
            _accumulate(k, k_off, y, c, rec, q)
            if trace:
                for i in range(nf):
                    pv.trace[b, i, k] = xi[i]
            if k == nt - 1:
                break
            _predict(k, st, x, c, P)
            _filter_step(pv, k, E, b, xi, xn)
            _filter_force(pv, b, xn, up)
            if _preview_new_level(k, b, st, ct, g, E, P, z, F, c, ws, m, up):
                acc.sat[b] += 1
            xi[:] = xn
        if k_off == nt:
            _copy_window(q)
        _write_case(q, acc, b)

