"""The general time loop on compressed rows: only the structural nonzeros of the step and output maps.

The same step as :mod:`vbikit.simulate.general` (its module docstring; docs/model.md §18), with the
matrices stored as compressed rows (:class:`Rows`: for row ``q`` the nonzero columns
``idx[ptr[q]:ptr[q + 1]]`` and their values). The maps of a fleet are mostly zero: a vehicle's
outputs read its own states, a vehicle off the span is decoupled from the bridge and from the other
vehicles, and each output reads the road under one or two wheels, so the loops run over nonzeros only.

Every row acts on one extended vector of the current time level,

    x = [z (nz) | e_k (2 n_w) | F_k (m) | 1 | e_{k+1} (2 n_w)] ,

so a velocity row of the step, ``T_k z_k + G_k [e_k; e_{k+1}] + W_a F_k + f_k``, and an output,
``C_k z_k + D_r,k e_k + D_a F_k + d_0,k``, are each one sparse dot product. The columns that act
only while a wheel flies or at the new time level (``W_a`` for ``F_{k+1}``, ``W_c`` at both levels,
``D_c``) are compressed by column (the rows they touch), and the linear tire force by wheel.

:func:`vbikit.simulate.loop.run_cases` (the one loop) runs any case (any law, lift-off) one after the
other on these rows and the step helpers here; :func:`run_lanes` runs passive linear cases in blocks of
``W = len(lanes)`` with every loop over a block's cases innermost (as
:func:`vbikit.simulate.kernels.run_blocks`), each case through the same operations in the same order as
the loop, so a case's numbers do not depend on its batch.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

__all__ = ["Rows", "CSteps", "COutputs", "CContact", "compress_parts", "join_rows", "share_equal_rows", "run_lanes"]

class Rows(NamedTuple):
    """Compressed rows (or columns) of a stack of matrices, flattened: row ``q`` of matrix ``p`` is ``p R + q``.

    Attributes
    ----------
    start, end : ndarray (P R,) of int64
        Row ``q`` holds entries ``start[q] .. end[q] - 1``; equal rows may share their entries
        (:func:`share_equal_rows`: a vehicle off the span has the same rows at every step).
    idx : ndarray (nnz,) of int32
        Their columns.
    val : ndarray (nnz,)
        Their values.
    """

    start: np.ndarray
    end: np.ndarray
    idx: np.ndarray
    val: np.ndarray


class CSteps(NamedTuple):
    """The distinct steps of a general plan, compressed.

    Attributes
    ----------
    rows : Rows
        Velocity rows (``ms n`` of them) over the extended vector ``x`` (module docstring).
    wa : Rows
        Actuator columns, ``ms m`` of them: the velocity rows each touches.
    wc0, wc1 : Rows
        Lift-off correction columns at the old and the new level, ``ms n_w`` each.
    row : ndarray (nt - 1,) of int64
        Distinct step serving step ``k``.
    h2 : float
        Half the time step, s.
    s0 : ndarray (nz, n_w)
        Initial state per metre of road elevation under each contact point.
    n, m : int
        Velocity rows per step; actuators.
    """

    rows: Rows
    wa: Rows
    wc0: Rows
    wc1: Rows
    row: np.ndarray
    h2: float
    s0: np.ndarray
    n: int
    m: int


class COutputs(NamedTuple):
    """The selected outputs, compressed: ``y = rows . x + D_c c``.

    Attributes
    ----------
    rows : Rows
        ``nt ny`` rows over ``[z | e_k | F_k | 1]``.
    dc : Rows
        ``nt n_w`` columns of ``D_c``: the outputs each correction touches.
    ny : int
    """

    rows: Rows
    dc: Rows
    ny: int


class CContact(NamedTuple):
    """The unilateral tire law, the linear tire force compressed (the dense reference kernel's ``Contact``, tests).

    Attributes
    ----------
    on : bool
        Lift-off allowed.
    tf : Rows
        ``nt n_w`` rows: the linear tire force's coefficients of the state.
    TFe : ndarray (nt, n_w, 2)
        Its coefficients of the wheel's own road elevation and slope.
    W : ndarray (n_w,)
        Static wheel loads, N.
    tire : ndarray (n_w,) of bool
    """

    on: bool
    tf: Rows
    TFe: np.ndarray
    W: np.ndarray
    tire: np.ndarray


@numba.njit(cache=True, nogil=True)
def _count(A, cnt):  # pragma: no cover - compiled
    """Add the nonzeros of every row of ``A`` (P, R, Q) to ``cnt`` (P R,)."""
    P, R, Q = A.shape
    for p in range(P):
        for r in range(R):
            c = 0
            for q in range(Q):
                if A[p, r, q] != 0.0:
                    c += 1
            cnt[p * R + r] += c


@numba.njit(cache=True, nogil=True)
def _fill(A, off, cur, idx, val):  # pragma: no cover - compiled
    """Append the nonzeros of every row of ``A`` (columns shifted by ``off``) at the cursors ``cur``."""
    P, R, Q = A.shape
    for p in range(P):
        for r in range(R):
            k = cur[p * R + r]
            for q in range(Q):
                a = A[p, r, q]
                if a != 0.0:
                    idx[k] = off + q
                    val[k] = a
                    k += 1
            cur[p * R + r] = k


def compress_parts(parts) -> Rows:
    """Compressed rows of matrices given as column blocks side by side, without joining them.

    Parameters
    ----------
    parts : sequence of (ndarray (P, R, Q_i), int)
        Each block and its first column; the same ``P, R`` for all, columns increasing.

    Returns
    -------
    Rows
        The nonzeros of the joined matrices, row by row, in increasing column order (exact zeros dropped).
    """
    P, R = parts[0][0].shape[:2]
    cnt = np.zeros(P * R, dtype=np.int64)
    for A, _ in parts:
        _count(A, cnt)
    ptr = np.zeros(P * R + 1, dtype=np.int64)
    np.cumsum(cnt, out=ptr[1:])
    idx = np.empty(ptr[-1], dtype=np.int32)
    val = np.empty(ptr[-1])
    cur = ptr[:-1].copy()
    for A, off in parts:
        _fill(A, off, cur, idx, val)
    return Rows(start=ptr[:-1], end=ptr[1:], idx=idx, val=val)


@numba.njit(cache=True, nogil=True)
def _row_hashes(start, end, idx, val):  # pragma: no cover - compiled
    """A 64-bit hash (FNV-1a over the columns and the bits of the values) of every row."""
    h = np.empty(start.size, dtype=np.uint64)
    bits = val.view(np.uint64)
    for q in range(start.size):
        a = np.uint64(14695981039346656037)
        for p in range(start[q], end[q]):
            a = (a ^ np.uint64(idx[p] + 1)) * np.uint64(1099511628211)
            a = (a ^ bits[p]) * np.uint64(1099511628211)
        h[q] = a
    return h


@numba.njit(cache=True, nogil=True)
def _point_to_first(start, end, idx, val, first):  # pragma: no cover - compiled
    """Rows equal (bit for bit) to the row ``first[q]`` take its entries; returns how many did."""
    n = 0
    for q in range(start.size):
        f = first[q]
        if f == q:
            continue
        a0, b0 = start[f], start[q]
        m = end[q] - b0
        if end[f] - a0 != m:
            continue
        same = True
        for t in range(m):
            if idx[a0 + t] != idx[b0 + t] or val[a0 + t] != val[b0 + t]:
                same = False
                break
        if same:
            start[q] = a0
            end[q] = a0 + m
            n += 1
    return n


def join_rows(parts) -> Rows:
    """One :class:`Rows` of consecutive compressed parts (the rows of part 2 after those of part 1, ...).

    Parameters
    ----------
    parts : sequence of Rows

    Returns
    -------
    Rows
    """
    off = np.cumsum([0] + [r.idx.size for r in parts])
    cat = lambda f, dt: np.concatenate([getattr(r, f) for r in parts] or [np.zeros(0, dt)])  # noqa: E731
    return Rows(start=np.concatenate([r.start + o for r, o in zip(parts, off)] or [np.zeros(0, np.int64)]),
                end=np.concatenate([r.end + o for r, o in zip(parts, off)] or [np.zeros(0, np.int64)]),
                idx=cat("idx", np.int32), val=cat("val", float))


def share_equal_rows(rows: Rows) -> Rows:
    """The same rows, equal rows reading one copy of their entries, which are then stored once.

    Parameters
    ----------
    rows : Rows

    Returns
    -------
    Rows
        Bit for bit the same rows; entries no row reads are dropped.
    """
    start, end = rows.start.copy(), rows.end.copy()
    h = _row_hashes(start, end, rows.idx, rows.val)
    _, first, inv = np.unique(h, return_index=True, return_inverse=True)
    _point_to_first(start, end, rows.idx, rows.val, first[inv.reshape(-1)].astype(np.int64))
    # keep only the entries some row reads, in order
    used = np.zeros(rows.idx.size + 1, dtype=np.int64)
    np.add.at(used, start, 1)
    np.add.at(used, end, -1)
    keep = np.cumsum(used[:-1]) > 0
    new_pos = np.zeros(keep.size + 1, dtype=np.int64)
    np.cumsum(keep, out=new_pos[1:])
    s_new = new_pos[start]
    return Rows(start=s_new, end=s_new + (end - start), idx=rows.idx[keep], val=rows.val[keep])


# --------------------------------------------------------------------------- compiled helpers


@numba.njit(cache=True, nogil=True, inline="always")
def _dot(rows, q, x):  # pragma: no cover - compiled
    """Row ``q`` of ``rows`` times ``x``."""
    s = 0.0
    for p in range(rows.start[q], rows.end[q]):
        s += rows.val[p] * x[rows.idx[p]]
    return s


@numba.njit(cache=True, nogil=True, inline="always")
def _load_level(k, E, b, F, x, nz, m):  # pragma: no cover - compiled
    """``x = [z | e_k | F_k | 1 | e_{k+1}]`` of case ``b`` (``z`` already in place; ``e_{k+1}`` if ``k + 1 < nt``)."""
    nt, ne = E.shape[0], E.shape[1]
    for c in range(ne):
        x[nz + c] = E[k, c, b]
    for a in range(m):
        x[nz + ne + a] = F[a]
    x[nz + ne + m] = 1.0
    if k + 1 < nt:
        o = nz + ne + m + 1
        for c in range(ne):
            x[o + c] = E[k + 1, c, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _tire_force(ct, k, j, s, E, b):  # pragma: no cover - compiled
    """Linear tire force of contact point ``j`` at step ``k`` for state ``s``, N."""
    f = ct.TFe[k, j, 0] * E[k, 2 * j, b] + ct.TFe[k, j, 1] * E[k, 2 * j + 1, b]
    return f + _dot(ct.tf, k * ct.W.size + j, s)


@numba.njit(cache=True, nogil=True, inline="always")
def _outputs(k, oy, x, c, y, rec, acc, W, b):  # pragma: no cover - compiled
    """Outputs of case ``b`` at step ``k`` into ``y``; stored histories written."""
    ny = oy.ny
    nw = W.size
    for i in range(ny):
        y[i] = _dot(oy.rows, k * ny + i, x)
    for j in range(nw):
        cj = c[j]
        if cj != 0.0:
            q = k * nw + j
            for p in range(oy.dc.start[q], oy.dc.end[q]):
                y[oy.dc.idx[p]] += oy.dc.val[p] * cj
    for j in range(nw):
        if c[j] < 0.0:
            if rec.n_row[j] >= 0:
                y[rec.n_row[j]] = 0.0
            if rec.t_row[j] >= 0:
                y[rec.t_row[j]] = W[j]
    for i in range(ny):
        si = rec.store[i]
        if si >= 0:
            acc.hist[si, b, k] = y[i]


@numba.njit(cache=True, nogil=True, inline="always")
def _first_off(win):  # pragma: no cover - compiled
    """The first step outside window 0 (``nt`` if none): window 1 equals window 0 up to it."""
    for k in range(win.size):
        if not win[k]:
            return k
    return win.size


@numba.njit(cache=True, nogil=True, inline="always")
def _accumulate(k, k_off, y, c, rec, q):  # pragma: no cover - compiled
    """Window statistics, power and airborne counts of step ``k`` into the case's ``q``
    (sum, sq, min, max, neg, pow, air; window 1 is copied from window 0 at ``k_off``, then both run)."""
    q_sum, q_sq, q_min, q_max, q_neg, q_pow, q_air = q
    if k == k_off:
        _copy_window(q)
    w_lo = 0 if rec.win[k] else 1
    w_hi = 1 if k >= k_off else 0
    pw = 0.0
    for p in range(rec.p_act.size):
        pw += y[rec.p_act[p]] * y[rec.p_vel[p]]
    for wdw in range(w_lo, w_hi + 1):
        for i in range(y.size):
            yb = y[i]
            q_sum[wdw, i] += yb
            q_sq[wdw, i] += yb * yb
            mn = q_min[wdw, i]
            q_min[wdw, i] = yb if yb < mn else mn
            mx = q_max[wdw, i]
            q_max[wdw, i] = yb if mx < yb else mx
            q_neg[wdw, i] += 1 if yb < 0.0 else 0
        q_pow[wdw, 0] += pw
        q_pow[wdw, 1] += abs(pw)
        for j in range(q_air.shape[1]):
            if c[j] < 0.0:
                q_air[wdw, j] += 1


@numba.njit(cache=True, nogil=True, inline="always")
def _copy_window(q):  # pragma: no cover - compiled
    """Window 1 := window 0 (every statistic)."""
    q[0][1] = q[0][0]
    q[1][1] = q[1][0]
    q[2][1] = q[2][0]
    q[3][1] = q[3][0]
    q[4][1] = q[4][0]
    q[5][1] = q[5][0]
    q[6][1] = q[6][0]


@numba.njit(cache=True, nogil=True, inline="always")
def _reset(q):  # pragma: no cover - compiled
    """Empty statistics."""
    q[0][:] = 0.0
    q[1][:] = 0.0
    q[2][:] = np.inf
    q[3][:] = -np.inf
    q[4][:] = 0
    q[5][:] = 0.0
    q[6][:] = 0


@numba.njit(cache=True, nogil=True, inline="always")
def _write_case(q, acc, b):  # pragma: no cover - compiled
    """The case's statistics into the accumulators."""
    q_sum, q_sq, q_min, q_max, q_neg, q_pow, q_air = q
    for wdw in range(2):
        for i in range(q_sum.shape[1]):
            acc.s_sum[wdw, i, b] = q_sum[wdw, i]
            acc.s_sq[wdw, i, b] = q_sq[wdw, i]
            acc.s_min[wdw, i, b] = q_min[wdw, i]
            acc.s_max[wdw, i, b] = q_max[wdw, i]
            acc.s_neg[wdw, i, b] = q_neg[wdw, i]
        acc.s_pow[wdw, 0, b] = q_pow[wdw, 0]
        acc.s_pow[wdw, 1, b] = q_pow[wdw, 1]
        for j in range(acc.air.shape[1]):
            acc.air[wdw, j, b] = q_air[wdw, j]


@numba.njit(cache=True, nogil=True, inline="always")
def _add_column(cols, q, v, P, n):  # pragma: no cover - compiled
    """``P += v`` times compressed column ``q`` (velocity rows)."""
    for p in range(cols.start[q], cols.end[q]):
        P[n + cols.idx[p]] += cols.val[p] * v


@numba.njit(cache=True, nogil=True, inline="always")
def _predict(k, st, x, c, P):  # pragma: no cover - compiled
    """``P = T_k z_k + G_k [e_k; e_{k+1}] + f_k + W_a F_k + W_c,k c_k`` (velocity rows, then positions)."""
    n = st.n
    nw = st.s0.shape[1]
    r = st.row[k]
    for i in range(n):
        P[n + i] = _dot(st.rows, r * n + i, x)
    for j in range(nw):
        if c[j] != 0.0:
            _add_column(st.wc0, r * nw + j, c[j], P, n)
    for i in range(n):
        P[i] = x[i] + st.h2 * (x[n + i] + P[n + i])


@numba.njit(cache=True, nogil=True, inline="always")
def _full_columns(st, k, Waf, Wcf):  # pragma: no cover - compiled
    """Full-state actuator and new-level correction columns of step ``k`` (positions: ``h/2`` times velocities)."""
    n, m = st.n, st.m
    nw = st.s0.shape[1]
    r = st.row[k]
    Waf[:, :] = 0.0
    Wcf[:, :] = 0.0
    for a in range(m):
        q = r * m + a
        for p in range(st.wa.start[q], st.wa.end[q]):
            i = st.wa.idx[p]
            Waf[i, a] = st.h2 * st.wa.val[p]
            Waf[n + i, a] = st.wa.val[p]
    for j in range(nw):
        q = r * nw + j
        for p in range(st.wc1.start[q], st.wc1.end[q]):
            i = st.wc1.idx[p]
            Wcf[i, j] = st.h2 * st.wc1.val[p]
            Wcf[n + i, j] = st.wc1.val[p]


@numba.njit(cache=True, nogil=True, inline="always")
def _tire_dot(ct, q, M, col):  # pragma: no cover - compiled
    """Tire-force row ``q`` times column ``col`` of ``M``."""
    s = 0.0
    for p in range(ct.tf.start[q], ct.tf.end[q]):
        s += ct.tf.val[p] * M[ct.tf.idx[p], col]
    return s


@numba.njit(cache=True, nogil=True, inline="always")
def _airborne_rows(k, ct, m, na, A, fP, Waf, Wcf, S, rhs):  # pragma: no cover - compiled
    """The airborne rows of the new level's system ``[F (m); c_A (na)]`` into ``S``, ``rhs``:
    ``t_a W_a F + (I + t_a W_c,A) c_A = W_a - F_t,a(P)`` (``fP``: the predicted tire forces)."""
    nw = ct.W.size
    for l1 in range(na):
        w1 = A[l1]
        q = (k + 1) * nw + w1
        rhs[m + l1] = ct.W[w1] - fP[w1]
        for a2 in range(m):
            S[m + l1, a2] = _tire_dot(ct, q, Waf, a2)
        for l2 in range(na):
            S[m + l1, m + l2] = (1.0 if l1 == l2 else 0.0) + _tire_dot(ct, q, Wcf, A[l2])


@numba.njit(cache=True, nogil=True, inline="always")
def _update_active(k, b, E, ct, z, c, isair, A):  # pragma: no cover - compiled
    """Active-set update (as the dense reference kernel's, tests/dense_reference.py) with the compressed tire force."""
    nw = ct.W.size
    changed = False
    for j in range(nw):
        if isair[j] and c[j] > 0.0:
            isair[j] = False
            changed = True
        elif ct.tire[j] and not isair[j] and _tire_force(ct, k + 1, j, z, E, b) > ct.W[j]:
            isair[j] = True
            changed = True
    if not changed:
        return -1
    na = 0
    for j in range(nw):
        if isair[j]:
            A[na] = j
            na += 1
        else:
            c[j] = 0.0
    return na


@numba.njit(cache=True, nogil=True, inline="always")
def _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m):  # pragma: no cover - compiled
    """The airborne set to start the new level from (into ``A``) and the predicted tire forces ``fP``;
    -1 when a passive step with every wheel on the deck keeps the linear prediction."""
    nw = ct.W.size
    na = 0
    for j in range(nw):
        if isair[j]:
            A[na] = j
            na += 1
    if not ct.on:
        return na
    lifts = False
    for j in range(nw):
        if ct.tire[j]:
            fP[j] = _tire_force(ct, k + 1, j, P, E, b)
            if fP[j] > ct.W[j]:
                lifts = True
    if m == 0 and na == 0:
        if not lifts:
            return -1
        for j in range(nw):
            if ct.tire[j] and fP[j] > ct.W[j]:
                isair[j] = True
                A[na] = j
                na += 1
    return na


@numba.njit(cache=True, nogil=True, inline="always")
def _holds(k, b, E, ct, P, isair):  # pragma: no cover - compiled
    """A passive step with every wheel on the deck keeps the linear prediction unless a tire pulls there."""
    for j in range(ct.W.size):
        if isair[j] or (ct.tire[j] and _tire_force(ct, k + 1, j, P, E, b) > ct.W[j]):
            return False
    return True


@numba.njit(cache=True, nogil=True, inline="always")
def _apply_new_level(P, Waf, Wcf, F, c, A, m, na, z):  # pragma: no cover - compiled
    """``z = P + W_a F + W_c,A c_A``."""
    for i in range(P.size):
        zi = P[i]
        for a in range(m):
            zi += Waf[i, a] * F[a]
        for l1 in range(na):
            zi += Wcf[i, A[l1]] * c[A[l1]]
        z[i] = zi


# --------------------------------------------------------------------------- passive linear, in lanes


@numba.njit(cache=True, nogil=True, inline="always")
def _lanes_level(k, E, lo, x, nz, ne, m, W):  # pragma: no cover - compiled
    """``x`` rows of the road and the constant for cases ``lo .. lo + W - 1`` (forces 0: passive)."""
    nt = E.shape[0]
    for cc in range(ne):
        for b in range(W):
            x[nz + cc, b] = E[k, cc, lo + b]
    for a in range(m):
        for b in range(W):
            x[nz + ne + a, b] = 0.0
    for b in range(W):
        x[nz + ne + m, b] = 1.0
    if k + 1 < nt:
        o = nz + ne + m + 1
        for cc in range(ne):
            for b in range(W):
                x[o + cc, b] = E[k + 1, cc, lo + b]


@numba.njit(cache=True, nogil=True, inline="always")
def _lanes_dot(rows, q, x, out, W):  # pragma: no cover - compiled
    """``out[b] = row q . x[:, b]`` for every lane."""
    for b in range(W):
        out[b] = 0.0
    for p in range(rows.start[q], rows.end[q]):
        v = rows.val[p]
        j = rows.idx[p]
        for b in range(W):
            out[b] += v * x[j, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _lanes_accumulate(k, k_off, oy, x, y, rec, q, W):  # pragma: no cover - compiled
    """Outputs of the block at step ``k`` and their window statistics (``q``: sum, sq, min, max, neg, pow;
    window 1 copied from window 0 at ``k_off``, as :func:`_accumulate`)."""
    q_sum, q_sq, q_min, q_max, q_neg, q_pow = q
    ny = oy.ny
    for i in range(ny):
        _lanes_dot(oy.rows, k * ny + i, x, y[i], W)
    if k == k_off:
        for a in q:
            a[1] = a[0]
    w_lo = 0 if rec.win[k] else 1
    w_hi = 1 if k >= k_off else 0
    for wdw in range(w_lo, w_hi + 1):
        for i in range(ny):
            for b in range(W):
                yb = y[i, b]
                q_sum[wdw, i, b] += yb
                q_sq[wdw, i, b] += yb * yb
                mn = q_min[wdw, i, b]
                q_min[wdw, i, b] = yb if yb < mn else mn
                mx = q_max[wdw, i, b]
                q_max[wdw, i, b] = yb if mx < yb else mx
                q_neg[wdw, i, b] += 1.0 if yb < 0.0 else 0.0
        for p in range(rec.p_act.size):
            for b in range(W):
                pw = y[rec.p_act[p], b] * y[rec.p_vel[p], b]
                q_pow[wdw, 0, b] += pw
                q_pow[wdw, 1, b] += abs(pw)


@numba.njit(cache=True, nogil=True, inline="always")
def _lanes_predict(k, st, x, P, W):  # pragma: no cover - compiled
    """The linear step of the block: ``x[:nz] = P`` (velocity rows, then positions)."""
    n = st.n
    r = st.row[k]
    for i in range(n):
        _lanes_dot(st.rows, r * n + i, x, P[n + i], W)
    for i in range(n):
        for b in range(W):
            P[i, b] = x[i, b] + st.h2 * (x[n + i, b] + P[n + i, b])
    for i in range(2 * n):
        for b in range(W):
            x[i, b] = P[i, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _lanes_start(s0, E, lo, x, W):  # pragma: no cover - compiled
    """Initial states of the block (the one loop's start, :func:`.loop._start`; ``s0``: :class:`CSteps`'s)."""
    nz, nw = s0.shape
    for i in range(nz):
        for b in range(W):
            x[i, b] = 0.0
        for j in range(nw):
            s = s0[i, j]
            for b in range(W):
                x[i, b] += s * E[0, 2 * j, lo + b]


@numba.njit(cache=True, nogil=True, inline="always")
def _lanes_store(k, rec, y, acc, c0, nc):  # pragma: no cover - compiled
    """Stored histories of the real cases of the block."""
    for i in range(y.shape[0]):
        si = rec.store[i]
        if si >= 0:
            for b in range(nc):
                acc.hist[si, c0 + b, k] = y[i, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _lanes_write(q, acc, c0, nc):  # pragma: no cover - compiled
    """The block's statistics into the accumulators (real cases only)."""
    q_sum, q_sq, q_min, q_max, q_neg, q_pow = q
    for b in range(nc):
        for wdw in range(2):
            for i in range(q_sum.shape[1]):
                acc.s_sum[wdw, i, c0 + b] = q_sum[wdw, i, b]
                acc.s_sq[wdw, i, c0 + b] = q_sq[wdw, i, b]
                acc.s_min[wdw, i, c0 + b] = q_min[wdw, i, b]
                acc.s_max[wdw, i, c0 + b] = q_max[wdw, i, b]
                acc.s_neg[wdw, i, c0 + b] = int(q_neg[wdw, i, b])
            acc.s_pow[wdw, 0, c0 + b] = q_pow[wdw, 0, b]
            acc.s_pow[wdw, 1, c0 + b] = q_pow[wdw, 1, b]


@numba.njit(cache=True, nogil=True)
def run_lanes(st, oy, rec, E, acc, lanes):  # pragma: no cover - compiled
    """Passive linear cases (no feedback, no lift-off) in blocks of ``W = len(lanes)``.

    Parameters
    ----------
    st : CSteps
    oy : COutputs
    rec : general.GRecord
    E : ndarray (nt, 2 n_w, B)
        Road elevation (m) and slope under each contact point of every case.
    acc : general.GAccumulators
        Written (``sat`` and ``air`` stay zero).
    lanes : tuple of float
        Zeros; their number is the block width ``W``.

    Returns
    -------
    None
    """
    nt, ne, B = E.shape
    nz = st.s0.shape[0]
    m = st.m
    W = len(lanes)
    ny = oy.ny
    x = np.zeros((nz + 2 * ne + m + 1, W))
    P = np.zeros((nz, W))
    y = np.zeros((ny, W))
    q = (np.zeros((2, ny, W)), np.zeros((2, ny, W)), np.zeros((2, ny, W)), np.zeros((2, ny, W)),
         np.zeros((2, ny, W)), np.zeros((2, 2, W)))
    k_off = _first_off(rec.win)
    store = np.any(rec.store >= 0)
    for c0 in range(0, B, W):
        nc = min(W, B - c0)
        if nc == W:
            Eb, lo = E, c0
        else:  # the last block, padded with zero cases
            Eb = np.zeros((nt, ne, W))
            Eb[:, :, :nc] = E[:, :, c0:]
            lo = 0
        for a in q:
            a[:] = 0.0
        q[2][:] = np.inf
        q[3][:] = -np.inf
        _lanes_start(st.s0, Eb, lo, x, W)
        for k in range(nt):
            _lanes_level(k, Eb, lo, x, nz, ne, m, W)
            _lanes_accumulate(k, k_off, oy, x, y, rec, q, W)
            if store:
                _lanes_store(k, rec, y, acc, c0, nc)
            if k == nt - 1:
                break
            _lanes_predict(k, st, x, P, W)
        if k_off == nt:
            for a in q:
                a[1] = a[0]
        _lanes_write(q, acc, c0, nc)
