"""Linear feedback crossings of a general plan in lanes: blocks of cases stepped together (the tuning swarm).

The step of :func:`vbikit.simulate.loop.run_cases` for linear state feedback without lift-off
(docs/model.md §18): predict ``P`` from the current level, then the actuator forces of the new level
from ``(I + K W_a) F = -(K P + H r_{k+1})`` (partial pivoting, forces clipped to the limit) and
``z_{k+1} = P + W_a F``. The cases of a block of ``W = len(lanes)`` run with every loop over the
block's cases innermost (as :func:`vbikit.simulate.compressed.run_lanes` for passive cases), each case
through the same operations in the same order as :func:`~vbikit.simulate.loop.run_cases`, so a
case's numbers do not depend on its batch (tests/test_tune_multi.py checks them bit for bit).
"""

from __future__ import annotations

import numba
import numpy as np

from .compressed import _first_off, _lanes_dot, _lanes_start, _lanes_store

__all__ = ["run_lanes_feedback"]


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_level(k, E, x, F, nz, ne, m, W):  # pragma: no cover - compiled
    """``x`` rows of the road, the forces and the constant of the block at step ``k``."""
    nt = E.shape[0]
    for cc in range(ne):
        for b in range(W):
            x[nz + cc, b] = E[k, cc, b]
    for a in range(m):
        for b in range(W):
            x[nz + ne + a, b] = F[a, b]
    for b in range(W):
        x[nz + ne + m, b] = 1.0
    if k + 1 < nt:
        o = nz + ne + m + 1
        for cc in range(ne):
            for b in range(W):
                x[o + cc, b] = E[k + 1, cc, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_gains(tab, idx, wts, k, Kk, W):  # pragma: no cover - compiled
    """Interpolated gain rows of the block (its gain table ``tab``, the stencil ``idx``, ``wts``) at step ``k`` into
    ``Kk`` (m, nz + n_w, W)."""
    Kk[:, :, :] = 0.0
    for s in range(4):
        a = wts[k, s]
        if a == 0.0:
            continue
        im = idx[k, s]
        for i in range(Kk.shape[0]):
            for j in range(Kk.shape[1]):
                for b in range(W):
                    Kk[i, j, b] += a * tab[im, i, j, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_clip(Fa, flim):  # pragma: no cover - compiled
    if flim > 0.0 and abs(Fa) > flim:
        return (flim if Fa > 0.0 else -flim), True
    return Fa, False


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_start(s0, tab, idx, wts, flim, E, x, F, Kk, m, sat, W):  # pragma: no cover - compiled
    """Initial states and forces of the block (``compressed._start_case``)."""
    nz, nw = s0.shape
    _lanes_start(s0, E, 0, x, W)
    _fb_gains(tab, idx, wts, 0, Kk, W)
    for b in range(W):
        clipped = False
        for a in range(m):
            u = 0.0
            for j in range(nz):
                u += Kk[a, j, b] * x[j, b]
            for j in range(nw):
                u += Kk[a, nz + j, b] * E[0, 2 * j, b]
            Fa, c = _fb_clip(-u, flim)
            F[a, b] = Fa
            clipped = clipped or c
        if clipped:
            sat[b] += 1


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_accumulate(k, k_off, rows, win, p_act, p_vel, x, y, q, W):  # pragma: no cover - compiled
    """Outputs of the block at step ``k`` (``rows``: the outputs' compressed rows) and their window statistics
    (as ``compressed._accumulate``; ``win``, ``p_act``, ``p_vel``: the record's)."""
    q_sum, q_sq, q_min, q_max, q_neg, q_pow = q
    ny = y.shape[0]
    for i in range(ny):
        _lanes_dot(rows, k * ny + i, x, y[i], W)
    if k == k_off:
        for a in q:
            a[1] = a[0]
    w_lo = 0 if win[k] else 1
    w_hi = 1 if k >= k_off else 0
    for b in range(W):
        pw = 0.0
        for p in range(p_act.size):
            pw += y[p_act[p], b] * y[p_vel[p], b]
        for wdw in range(w_lo, w_hi + 1):
            for i in range(ny):
                yb = y[i, b]
                q_sum[wdw, i, b] += yb
                q_sq[wdw, i, b] += yb * yb
                mn = q_min[wdw, i, b]
                q_min[wdw, i, b] = yb if yb < mn else mn
                mx = q_max[wdw, i, b]
                q_max[wdw, i, b] = yb if mx < yb else mx
                q_neg[wdw, i, b] += 1.0 if yb < 0.0 else 0.0
            q_pow[wdw, 0, b] += pw
            q_pow[wdw, 1, b] += abs(pw)


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_predict(k, row, rows, wa, h2, n, m, x, P, Waf, W):  # pragma: no cover - compiled
    """The prediction ``P`` of the block and the full actuator columns ``Waf`` of step ``k`` (``row``, ``rows``,
    ``wa``, ``h2``, ``n``, ``m``: the :class:`~.compressed.CSteps` fields)."""
    r = row[k]
    for i in range(n):
        _lanes_dot(rows, r * n + i, x, P[n + i], W)
    for i in range(n):
        for b in range(W):
            P[i, b] = x[i, b] + h2 * (x[n + i, b] + P[n + i, b])
    Waf[:, :] = 0.0
    for a in range(m):
        q = r * m + a
        for p in range(wa.start[q], wa.end[q]):
            i = wa.idx[p]
            Waf[i, a] = h2 * wa.val[p]
            Waf[n + i, a] = wa.val[p]


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_rows(k, E, P, Waf, Kk, U, SS, W):  # pragma: no cover - compiled
    """The feedback rows of every lane, ``U = K P + H r_{k+1}`` and ``SS = I + K W_a`` (each sum in the
    order of ``compressed._feedback_rows``)."""
    m, nz = Waf.shape[1], Waf.shape[0]
    nw = Kk.shape[1] - nz
    for a in range(m):
        for b in range(W):
            U[a, b] = 0.0
        for j in range(nz):
            for b in range(W):
                U[a, b] += Kk[a, j, b] * P[j, b]
        for j in range(nw):
            for b in range(W):
                U[a, b] += Kk[a, nz + j, b] * E[k + 1, 2 * j, b]
        for a2 in range(m):
            d = 1.0 if a == a2 else 0.0
            for b in range(W):
                SS[a, a2, b] = d
            for j in range(nz):
                w = Waf[j, a2]
                for b in range(W):
                    SS[a, a2, b] += Kk[a, j, b] * w


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_forces(U, SS, S, r2, F, flim, sat, W):  # pragma: no cover - compiled
    """The new level's forces of every lane (``general._solve_new_level`` without airborne wheels)."""
    m = U.shape[0]
    for b in range(W):
        for a in range(m):
            r2[a] = -U[a, b]
            for a2 in range(m):
                S[a, a2] = SS[a, a2, b]
        _solve_lanes_small(S, r2, m)
        clipped = False
        for a in range(m):
            Fa, c = _fb_clip(r2[a], flim)
            F[a, b] = Fa
            clipped = clipped or c
        if clipped:
            sat[b] += 1


@numba.njit(cache=True, nogil=True, inline="always")
def _fb_step(k, row, rows, wa, h2, n, m, tab, idx, wts, flim, E, x, P, Waf, Kk, U, SS, S, r2, F, sat,
             W):  # pragma: no cover - compiled
    """Step ``k -> k + 1`` of the block: prediction, the new level's forces, ``z_{k+1} = P + W_a F`` into ``x``."""
    _fb_predict(k, row, rows, wa, h2, n, m, x, P, Waf, W)
    _fb_gains(tab, idx, wts, k + 1, Kk, W)
    _fb_rows(k, E, P, Waf, Kk, U, SS, W)
    _fb_forces(U, SS, S, r2, F, flim, sat, W)
    for i in range(P.shape[0]):
        for b in range(W):
            x[i, b] = P[i, b]
        for a in range(m):
            w = Waf[i, a]
            for b in range(W):
                x[i, b] += w * F[a, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _solve_lanes_small(S, rhs, n):  # pragma: no cover - compiled
    """``general._solve_small``: the leading ``n x n`` block of ``S`` against ``rhs`` in place."""
    for c in range(n):
        p = c
        big = abs(S[c, c])
        for r in range(c + 1, n):
            if abs(S[r, c]) > big:
                big = abs(S[r, c])
                p = r
        if p != c:
            for j in range(n):
                t = S[c, j]
                S[c, j] = S[p, j]
                S[p, j] = t
            t = rhs[c]
            rhs[c] = rhs[p]
            rhs[p] = t
        d = S[c, c]
        for r in range(c + 1, n):
            f = S[r, c] / d
            if f != 0.0:
                for j in range(c, n):
                    S[r, j] -= f * S[c, j]
                rhs[r] -= f * rhs[c]
    for c in range(n - 1, -1, -1):
        acc = rhs[c]
        for j in range(c + 1, n):
            acc -= S[c, j] * rhs[j]
        rhs[c] = acc / S[c, c]


@numba.njit(cache=True, nogil=True)
def run_lanes_feedback(st, oy, g, rec, E, acc, lanes):  # pragma: no cover - compiled
    """Linear feedback cases (no lift-off) of a general plan in blocks of ``W = len(lanes)``.

    Parameters
    ----------
    st : compressed.CSteps
    oy : compressed.COutputs
    g : general.GGains
        Active; its ``table`` holds exactly the cases of ``E``.
    rec : general.GRecord
    E : ndarray (nt, 2 n_w, B)
        Road elevation (m) and slope under each contact point of every case.
    acc : general.GAccumulators
        Written (``air`` stays zero).
    lanes : tuple of float
        Zeros; their number is the block width ``W``.

    Returns
    -------
    None
    """
    nt, ne, B = E.shape
    nz = st.s0.shape[0]
    nw = st.s0.shape[1]
    m = st.m
    W = len(lanes)
    ny = oy.ny
    x = np.zeros((nz + 2 * ne + m + 1, W))
    P = np.zeros((nz, W))
    y = np.zeros((ny, W))
    F = np.zeros((m, W))
    Kk = np.zeros((m, nz + nw, W))
    Waf = np.zeros((nz, m))
    S = np.zeros((m, m))
    r2 = np.zeros(m)
    U = np.zeros((m, W))
    SS = np.zeros((m, m, W))
    sat = np.zeros(W, dtype=np.int64)
    q = (np.zeros((2, ny, W)), np.zeros((2, ny, W)), np.zeros((2, ny, W)), np.zeros((2, ny, W)),
         np.zeros((2, ny, W)), np.zeros((2, 2, W)))
    k_off = _first_off(rec.win)
    store = np.any(rec.store >= 0)
    G1 = g.table.shape[0]
    # the arrays the step reads bound once (the bundles handed to the inlined helpers copied every array
    # reference they hold into the compiled code at each call)
    row, rows, wa, h2, n, s0 = st.row, st.rows, st.wa, st.h2, st.n, st.s0
    idx, wts, flim, orows = g.idx, g.wts, g.limit, oy.rows
    win, p_act, p_vel = rec.win, rec.p_act, rec.p_vel
    for c0 in range(0, B, W):
        nc = min(W, B - c0)
        Eb = np.zeros((nt, ne, W))
        Eb[:, :, :nc] = E[:, :, c0:c0 + nc]
        tab = np.zeros((G1, m, nz + nw, W))
        tab[..., :nc] = g.table[..., c0:c0 + nc]
        for a in q:
            a[:] = 0.0
        q[2][:] = np.inf
        q[3][:] = -np.inf
        sat[:] = 0
        _fb_start(s0, tab, idx, wts, flim, Eb, x, F, Kk, m, sat, W)
        for k in range(nt):
            _fb_level(k, Eb, x, F, nz, ne, m, W)
            _fb_accumulate(k, k_off, orows, win, p_act, p_vel, x, y, q, W)
            if store:
                _lanes_store(k, rec, y, acc, c0, nc)
            if k == nt - 1:
                break
            _fb_step(k, row, rows, wa, h2, n, m, tab, idx, wts, flim, Eb, x, P, Waf, Kk, U, SS, S, r2, F, sat, W)
        if k_off == nt:
            for a in q:
                a[1] = a[0]
        q_sum, q_sq, q_min, q_max, q_neg, q_pow = q
        for b in range(nc):
            for wdw in range(2):
                for i in range(ny):
                    acc.s_sum[wdw, i, c0 + b] = q_sum[wdw, i, b]
                    acc.s_sq[wdw, i, c0 + b] = q_sq[wdw, i, b]
                    acc.s_min[wdw, i, c0 + b] = q_min[wdw, i, b]
                    acc.s_max[wdw, i, c0 + b] = q_max[wdw, i, b]
                    acc.s_neg[wdw, i, c0 + b] = int(q_neg[wdw, i, b])
                acc.s_pow[wdw, 0, c0 + b] = q_pow[wdw, 0, b]
                acc.s_pow[wdw, 1, c0 + b] = q_pow[wdw, 1, b]
            acc.sat[c0 + b] += sat[b]
