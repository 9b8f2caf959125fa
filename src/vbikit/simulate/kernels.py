"""The compiled time loops of :func:`vbikit.simulate.simulate`, over named bundles of arrays.

The portable kernels here use numba's public API only (``numba.njit`` over
plain arrays). The batch kernel :func:`run_blocks` steps the cases in blocks
of ``W = len(lanes)`` (``lanes`` is a tuple of float zeros, so ``W`` is a
compile-time constant): every loop over the cases of a block is innermost and
of constant length, which numba's loop vectoriser turns into SIMD
instructions, and each case sees the operations of :func:`run_cases` in the
same order, so a case's numbers do not depend on its batch or its block.
Each block runs through all steps in turn, so that its state and statistics
stay in the L1 cache while the step matrices stream once per block. The last
block of a batch is padded: its cases are copied into a block of ``W`` with
zero cases after them, which are dropped.

The kernels take named bundles (``typing.NamedTuple`` of arrays, which numba
types as tuples): :class:`Steps` (the plan's step matrices), :class:`OutputRows`
(the output map of the selected outputs), :class:`Gains` (the feedback gain
table and its interpolation stencil), :class:`Record` (what is recorded) and
:class:`Accumulators` (what the kernel writes).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numba
import numpy as np

__all__ = ["KERNELS", "Steps", "OutputRows", "Columns", "columns", "Gains", "Record", "Accumulators", "KernelCheck",
           "simd_status", "batch_kernel", "run_blocks", "run_cases", "window_stats"]

#: The ``kernel`` choices of :func:`vbikit.simulate.simulate`: ``"auto"`` (the SIMD-lane kernel where it
#: compiles and passes its self-check, else the portable one), ``"simd"`` (the same, but an error if it
#: cannot run), ``"portable"`` (public numba API only).
KERNELS = ("auto", "simd", "portable")


class Steps(NamedTuple):
    """Velocity rows of the distinct trapezoidal step matrices of a plan (``Plan.steps``).

    Attributes
    ----------
    T : ndarray (m, n, nz)
        State rows of the velocity half of ``T_k``.
    Gr : ndarray (m, n, 4)
        Road input columns (coefficients of ``r_k, r'_k, r_{k+1}, r'_{k+1}``).
    Fs : ndarray (m, n)
        Static-load contribution.
    w : ndarray (m, n)
        Actuator column ``(I - h/2 A_{k+1})^-1 h/2 b``.
    row : ndarray (nt - 1,) of int64
        Which distinct step serves step ``k``.
    h2 : float
        Half the time step, s.
    s0 : ndarray (nz,)
        Initial state per metre of road elevation under the wheel.
    """

    T: np.ndarray
    Gr: np.ndarray
    Fs: np.ndarray
    w: np.ndarray
    row: np.ndarray
    h2: float
    s0: np.ndarray


class OutputRows(NamedTuple):
    """Output map ``y = C z + D_r e + d_a F_a + d_0`` of the selected outputs (``Plan.output_arrays``).

    Attributes
    ----------
    C : ndarray (nt, ny, nz)
    D_r : ndarray (nt, ny, 2)
    d_a : ndarray (ny,)
    d_0 : ndarray (nt, ny)
    """

    C: np.ndarray
    D_r: np.ndarray
    d_a: np.ndarray
    d_0: np.ndarray


class Gains(NamedTuple):
    """Feedback ``F_a = -(g(x_c) . z + h(x_c) r_c)`` in the kernels' layout.

    Attributes
    ----------
    table : ndarray (G + 1, nz + 1, B)
        Gain rows (the last column ``h``) of every case, cases last.
    idx, wts : ndarray (nt, 4)
        Rows and weights of the 4-point interpolation stencil at each step.
    active : bool
        False for a passive batch (``table`` is then a dummy).
    limit : float
        Actuator force limit, N (< 0: none).
    """

    table: np.ndarray
    idx: np.ndarray
    wts: np.ndarray
    active: bool
    limit: float


class Record(NamedTuple):
    """What the batch kernel records.

    Attributes
    ----------
    win : ndarray (nt,) of bool
        The on-bridge window (window 0); window 1 is the whole record.
    store : ndarray (ny,) of int64
        Row of each output in the histories, -1 if not stored.
    i_act, i_vel : int
        Rows of the actuator force and the suspension velocity (-1: absent), for the power.
    """

    win: np.ndarray
    store: np.ndarray
    i_act: int
    i_vel: int


class Accumulators(NamedTuple):
    """What the kernels write, for the cases of one chunk.

    Attributes
    ----------
    hist : ndarray (ns, B, nt)
        Stored histories.
    s_sum, s_sq, s_min, s_max : ndarray (2, ny, B)
        Window sums, sums of squares, minima and maxima.
    s_neg : ndarray (2, ny, B) of int64
        Negative samples per window.
    s_pow : ndarray (2, 2, B)
        Sums of ``F_a (u_s' - u_u')`` and of its absolute value.
    sat : ndarray (B,) of int64
        Clipped steps.
    road_ok : ndarray (B,)
        0 if every road input of the case is finite, NaN if not.
    """

    hist: np.ndarray
    s_sum: np.ndarray
    s_sq: np.ndarray
    s_min: np.ndarray
    s_max: np.ndarray
    s_neg: np.ndarray
    s_pow: np.ndarray
    sat: np.ndarray
    road_ok: np.ndarray


# --------------------------------------------------------------------------- batch kernel, blocks of W cases


@numba.njit(cache=True, nogil=True, inline="always")
def _first_off(win):  # pragma: no cover - compiled
    """The first step off the bridge (``nt`` if none): window 1 equals window 0 up to it."""
    for k in range(win.size):
        if not win[k]:
            return k
    return win.size


@numba.njit(cache=True, nogil=True, inline="always")
def _initial_force(g, s0, E, Kb, eo, ko, b):  # pragma: no cover - compiled
    """``F_0 = -(g(x_0) . s0 + h(x_0)) r_0`` of case ``b`` of a block, unclipped."""
    nz = s0.size
    hb = 0.0
    for m in range(4):
        gs = Kb[g.idx[0, m], nz, ko + b]
        for j in range(nz):
            if s0[j] != 0.0:
                gs += Kb[g.idx[0, m], j, ko + b] * s0[j]
        hb += g.wts[0, m] * gs
    return -hb * E[0, 0, eo + b]


@numba.njit(cache=True, nogil=True, inline="always")
def _start(st, g, E, Kb, eo, ko, nc, z, F, sat, c0, lanes):  # pragma: no cover - compiled
    """Initial state ``z_0 = s0 r_0`` (static equilibrium on the road under the wheel) and force of a block."""
    W = len(lanes)
    nz = z.shape[0]
    z[:] = 0.0
    F[:] = 0.0
    for j in range(nz):
        if st.s0[j] != 0.0:
            s = st.s0[j]
            for b in range(W):
                z[j, b] = s * E[0, 0, eo + b]
    if g.active:
        for b in range(min(W, nc)):
            Fb = _initial_force(g, st.s0, E, Kb, eo, ko, b)
            if g.limit > 0.0:
                if Fb > g.limit:
                    Fb = g.limit
                    sat[c0 + b] += 1
                elif Fb < -g.limit:
                    Fb = -g.limit
                    sat[c0 + b] += 1
            F[b] = Fb


@numba.njit(cache=True, nogil=True, inline="always")
def _outputs(k, oy, E, eo, F, z, y, lanes):  # pragma: no cover - compiled
    """``y = d_0 + D_r e_k + d_a F_k + C_k z`` of a block at step ``k``."""
    W = len(lanes)
    C, D_r, d_a, d_0 = oy
    ny, nz = C.shape[1], C.shape[2]
    for i in range(ny):
        a = d_0[k, i]
        r0 = D_r[k, i, 0]
        r1 = D_r[k, i, 1]
        fa = d_a[i]
        for b in range(W):
            y[i, b] = a + r0 * E[k, 0, eo + b] + r1 * E[k, 1, eo + b] + fa * F[b]
        for j in range(nz):
            c = C[k, i, j]
            if c != 0.0:
                for b in range(W):
                    y[i, b] += c * z[j, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _accumulate(y, w_lo, w_hi, q_sum, q_sq, q_min, q_max, q_neg, lanes):  # pragma: no cover - compiled
    """Add the outputs of a block to the statistics of windows ``w_lo .. w_hi``."""
    W = len(lanes)
    for i in range(y.shape[0]):
        for wdw in range(w_lo, w_hi + 1):
            for b in range(W):
                yb = y[i, b]
                q_sum[wdw, i, b] += yb
                q_sq[wdw, i, b] += yb * yb
                mn = q_min[wdw, i, b]
                q_min[wdw, i, b] = yb if yb < mn else mn
                mx = q_max[wdw, i, b]
                q_max[wdw, i, b] = yb if mx < yb else mx
                q_neg[wdw, i, b] += 1.0 if yb < 0.0 else 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def _record(k, rec, y, w_lo, w_hi, acc, c0, nc, W):  # pragma: no cover - compiled
    """Stored histories and actuator power of the real cases of a block at step ``k``."""
    for i in range(y.shape[0]):
        si = rec.store[i]
        if si >= 0:
            for b in range(min(W, nc)):
                acc.hist[si, c0 + b, k] = y[i, b]
    if rec.i_act >= 0 and rec.i_vel >= 0:
        for b in range(min(W, nc)):
            p = y[rec.i_act, b] * y[rec.i_vel, b]
            for wdw in range(w_lo, w_hi + 1):
                acc.s_pow[wdw, 0, c0 + b] += p
                acc.s_pow[wdw, 1, c0 + b] += abs(p)


@numba.njit(cache=True, nogil=True, inline="always")
def _predict(k, st, E, eo, F, z, P, wf, lanes):  # pragma: no cover - compiled
    """``P = T_k z_k + Gr_k [e_k; e_{k+1}] + Fs_k + w_k F_k``: velocity rows from the stored matrices,
    position rows as the trapezoid of the velocities; ``wf`` the full actuator column of the step."""
    W = len(lanes)
    T, Gr, Fs, w, row, h2, _ = st
    n, nz = T.shape[1], T.shape[2]
    r = row[k]
    for i in range(n):
        wf[i] = h2 * w[r, i]
        wf[n + i] = w[r, i]
    for i in range(n):
        fs = Fs[r, i]
        wi = w[r, i]
        g0 = Gr[r, i, 0]
        g1 = Gr[r, i, 1]
        g2 = Gr[r, i, 2]
        g3 = Gr[r, i, 3]
        for b in range(W):
            P[n + i, b] = (fs + wi * F[b] + g0 * E[k, 0, eo + b] + g1 * E[k, 1, eo + b]
                           + g2 * E[k + 1, 0, eo + b] + g3 * E[k + 1, 1, eo + b])
        for j in range(nz):
            tij = T[r, i, j]
            if tij != 0.0:
                for b in range(W):
                    P[n + i, b] += tij * z[j, b]
    for i in range(n):
        for b in range(W):
            P[i, b] = z[i, b] + h2 * (z[n + i, b] + P[n + i, b])


@numba.njit(cache=True, nogil=True, inline="always")
def _feedback(k, g, E, eo, Kb, ko, P, wf, F, num, den, q_sat, lanes):  # pragma: no cover - compiled
    """``F_{k+1} = -(g . P + h r_{k+1}) / (1 + g . w_k)`` (gains on the 4-point stencil), clipped and counted."""
    W = len(lanes)
    nz = P.shape[0]
    idx, wts = g.idx, g.wts
    for b in range(W):
        num[b] = 0.0
        den[b] = 1.0
    for m in range(4):
        am = wts[k + 1, m]
        if am == 0.0:
            continue
        im = idx[k + 1, m]
        for j in range(nz):
            wj = wf[j]
            for b in range(W):
                gj = am * Kb[im, j, ko + b]
                num[b] += gj * P[j, b]
                den[b] += gj * wj
        for b in range(W):
            num[b] += am * Kb[im, nz, ko + b] * E[k + 1, 0, eo + b]
    flim = g.limit
    for b in range(W):
        Fb = -num[b] / den[b]
        if flim > 0.0:
            q_sat[b] += (1.0 if flim < Fb else 0.0) + (1.0 if Fb < -flim else 0.0)
            Fb = flim if flim < Fb else (-flim if Fb < -flim else Fb)
        F[b] = Fb


@numba.njit(cache=True, nogil=True)
def _pad(a, lo, nc, W):  # pragma: no cover - compiled
    """Cases ``lo .. lo + nc - 1`` of ``a`` (cases last) followed by zero cases up to ``W``."""
    out = np.zeros(a.shape[:-1] + (W,))
    out[..., :nc] = a[..., lo:lo + nc]
    return out


@numba.njit(cache=True, nogil=True, fastmath=False)
def run_blocks(st, oy, g, rec, E, lo, acc, lanes):  # pragma: no cover - compiled
    """Step the cases ``lo .. lo + B - 1`` of ``E`` and ``g.table`` (B = ``acc.sat.size``) through all steps.

    Parameters
    ----------
    st : Steps
    oy : OutputRows
    g : Gains
    rec : Record
    E : ndarray (nt, 2, B_all)
        Road elevation (m) and slope under the wheel of every case.
    lo : int
        First case of this chunk in ``E`` and ``g.table``.
    acc : Accumulators
        Written (statistics of both windows, histories, saturation, road check).
    lanes : tuple of float
        Zeros; their number is the block width ``W``.

    Returns
    -------
    None
    """
    nt = E.shape[0]
    B = acc.sat.shape[0]
    nz = st.T.shape[2]
    ny = oy.C.shape[1]
    W = len(lanes)
    k_off = _first_off(rec.win)
    z = np.zeros((nz, W))
    P = np.zeros((nz, W))
    F = np.zeros(W)
    y = np.zeros((ny, W))
    wf = np.zeros(nz)
    num = np.zeros(W)
    den = np.zeros(W)
    q_sum = np.zeros((2, ny, W))
    q_sq = np.zeros((2, ny, W))
    q_min = np.zeros((2, ny, W))
    q_max = np.zeros((2, ny, W))
    q_neg = np.zeros((2, ny, W))  # counts, exact in float64
    q_sat = np.zeros(W)
    fin = np.zeros(W)
    for c0 in range(0, B, W):
        nc = B - c0  # cases in this block (>= W: all lanes)
        if nc >= W:  # read in place
            Eb, eo = E, lo + c0
            Kb, ko = g.table, lo + c0
        else:  # the last block, padded with zero cases
            Eb, eo = _pad(E, lo + c0, nc, W), 0
            Kb, ko = (_pad(g.table, lo + c0, nc, W), 0) if g.active else (g.table, 0)
        q_sum[:] = 0.0
        q_sq[:] = 0.0
        q_min[:] = np.inf
        q_max[:] = -np.inf
        q_neg[:] = 0.0
        q_sat[:] = 0.0
        fin[:] = 0.0
        _start(st, g, Eb, Kb, eo, ko, nc, z, F, acc.sat, c0, lanes)
        for k in range(nt):
            for b in range(W):  # stays 0 while e_k is finite (x * 0 is NaN for x = inf or NaN)
                fin[b] += Eb[k, 0, eo + b] * 0.0 + Eb[k, 1, eo + b] * 0.0
            if k == k_off:
                q_sum[1], q_sq[1], q_min[1], q_max[1], q_neg[1] = q_sum[0], q_sq[0], q_min[0], q_max[0], q_neg[0]
                acc.s_pow[1, :, c0:c0 + W] = acc.s_pow[0, :, c0:c0 + W]
            w_lo = 0 if rec.win[k] else 1  # the windows step k counts in: w_lo .. w_hi
            w_hi = 1 if k >= k_off else 0
            _outputs(k, oy, Eb, eo, F, z, y, lanes)
            _accumulate(y, w_lo, w_hi, q_sum, q_sq, q_min, q_max, q_neg, lanes)
            _record(k, rec, y, w_lo, w_hi, acc, c0, nc, W)
            if k == nt - 1:
                break
            _predict(k, st, Eb, eo, F, z, P, wf, lanes)
            if g.active:
                _feedback(k, g, Eb, eo, Kb, ko, P, wf, F, num, den, q_sat, lanes)
            else:
                F[:] = 0.0
            for i in range(nz):
                wi = wf[i]
                for b in range(W):
                    z[i, b] = P[i, b] + wi * F[b]
        if k_off == nt:
            q_sum[1], q_sq[1], q_min[1], q_max[1], q_neg[1] = q_sum[0], q_sq[0], q_min[0], q_max[0], q_neg[0]
            acc.s_pow[1, :, c0:c0 + W] = acc.s_pow[0, :, c0:c0 + W]
        for b in range(min(W, nc)):
            acc.road_ok[c0 + b] = fin[b]
            for wdw in range(2):
                for i in range(ny):
                    acc.s_sum[wdw, i, c0 + b] = q_sum[wdw, i, b]
                    acc.s_sq[wdw, i, c0 + b] = q_sq[wdw, i, b]
                    acc.s_min[wdw, i, c0 + b] = q_min[wdw, i, b]
                    acc.s_max[wdw, i, c0 + b] = q_max[wdw, i, b]
                    acc.s_neg[wdw, i, c0 + b] = int(q_neg[wdw, i, b])
            acc.sat[c0 + b] += int(q_sat[b])


# --------------------------------------------------------------------------- case by case


@numba.njit(cache=True, nogil=True, inline="always")
def _case_start(st, g, E, b, z):  # pragma: no cover - compiled
    """Initial state and unclipped force of case ``b`` (as :func:`_start`)."""
    case_state0(st.s0, E, b, z)
    if not g.active:
        return 0.0
    return _initial_force(g, st.s0, E, g.table, 0, 0, b)


@numba.njit(cache=True, nogil=True, fastmath=False)
def run_cases(st, oy, g, E, hist, sat, zF, k0, k1):  # pragma: no cover - compiled
    """The same step as :func:`run_blocks`, one case after the other (faster for a single case), over the time
    points ``k0 <= k < k1``: a crossing run span by span (each span on the step rows of its own steps, one
    case) has the numbers of one run over ``0 .. nt``, bit for bit (one crossing without rows,
    ``Plan.lazy_outputs``).

    Parameters
    ----------
    st : Steps
        ``row[k]`` for ``k0 <= k < min(k1, nt - 1)`` is the row of ``T``, ``Gr``, ``Fs``, ``w`` serving step
        ``k`` (the other entries are not read).
    oy : OutputRows
    g : Gains
        Its ``table`` holds exactly the cases of ``E``.
    E : ndarray (nt, 2, B)
        Road elevation (m) and slope under the wheel.
    hist : ndarray (ny, B, nt)
        Written at ``k0 <= k < k1``: every output's history (:func:`window_stats` makes the statistics).
    sat : ndarray (B,) of int64
        Clipped steps, added to.
    zF : ndarray (nz + 1,)
        One case (``B = 1``) continued from ``k0 > 0``: its state ``z`` and force ``F`` (N) at ``k0``; written
        with those at ``k1`` (``k1 < nt``). Not read for ``k0 = 0`` (each case starts in equilibrium).
    k0, k1 : int
        The time points (``0, nt``: the whole crossing).

    Returns
    -------
    None
    """
    T, Gr, Fs, w, row, h2, _ = st
    C, D_r, d_a, d_0 = oy
    table, idx, wts = g.table, g.idx, g.wts
    nt = E.shape[0]
    B = E.shape[2]
    n = T.shape[1]
    nz = T.shape[2]
    ny = C.shape[1]
    z = np.zeros(nz)
    P = np.zeros(nz)
    wf = np.zeros(nz)
    flim = g.limit
    for b in range(B):
        if k0 == 0:
            F = _case_start(st, g, E, b, z)
            if flim > 0.0 and abs(F) > flim:
                F = flim if F > 0.0 else -flim
                sat[b] += 1
        else:  # one case, continued
            z[:] = zF[:nz]
            F = zF[nz]
        for k in range(k0, k1):
            e0 = E[k, 0, b]
            e1 = E[k, 1, b]
            for i in range(ny):
                yb = d_0[k, i] + D_r[k, i, 0] * e0 + D_r[k, i, 1] * e1 + d_a[i] * F
                for j in range(nz):
                    yb += C[k, i, j] * z[j]
                hist[i, b, k] = yb
            if k == nt - 1:
                break
            n0 = E[k + 1, 0, b]
            n1 = E[k + 1, 1, b]
            r = row[k]
            for i in range(n):  # velocity rows, then the position rows as their trapezoid
                acc = (Fs[r, i] + w[r, i] * F + Gr[r, i, 0] * e0 + Gr[r, i, 1] * e1
                       + Gr[r, i, 2] * n0 + Gr[r, i, 3] * n1)
                for j in range(nz):
                    acc += T[r, i, j] * z[j]
                P[n + i] = acc
            for i in range(n):
                P[i] = z[i] + h2 * (z[n + i] + P[n + i])
                wf[i] = h2 * w[r, i]
                wf[n + i] = w[r, i]
            Fn = 0.0
            if g.active:
                num = 0.0
                den = 1.0
                for m in range(4):
                    am = wts[k + 1, m]
                    if am == 0.0:
                        continue
                    im = idx[k + 1, m]
                    for j in range(nz):
                        gj = am * table[im, j, b]
                        num += gj * P[j]
                        den += gj * wf[j]
                    num += am * table[im, nz, b] * n0
                Fn = -num / den
                if flim > 0.0 and abs(Fn) > flim:
                    Fn = flim if Fn > 0.0 else -flim
                    sat[b] += 1
            F = Fn
            for i in range(nz):
                z[i] = P[i] + wf[i] * F
    zF[:nz] = z
    zF[nz] = F


@numba.njit(cache=True, nogil=True)
def window_stats(Y, rec, acc):  # pragma: no cover - compiled
    """Window statistics of full histories ``Y`` (ny, B, nt), as :func:`run_blocks` accumulates them.

    Parameters
    ----------
    Y : ndarray (ny, B, nt)
        Output histories.
    rec : Record
        Windows and the power's rows (``store`` is not read).
    acc : Accumulators
        Its statistics are added to (``hist``, ``sat`` and ``road_ok`` are not touched).

    Returns
    -------
    None
    """
    ny, B, nt = Y.shape
    for b in range(B):
        for k in range(nt):
            for wdw in range(2):
                if wdw == 0 and not rec.win[k]:
                    continue
                for i in range(ny):
                    yb = Y[i, b, k]
                    acc.s_sum[wdw, i, b] += yb
                    acc.s_sq[wdw, i, b] += yb * yb
                    if yb < acc.s_min[wdw, i, b]:
                        acc.s_min[wdw, i, b] = yb
                    if yb > acc.s_max[wdw, i, b]:
                        acc.s_max[wdw, i, b] = yb
                    if yb < 0.0:
                        acc.s_neg[wdw, i, b] += 1
                if rec.i_act >= 0 and rec.i_vel >= 0:
                    pw = Y[rec.i_act, b, k] * Y[rec.i_vel, b, k]
                    acc.s_pow[wdw, 0, b] += pw
                    acc.s_pow[wdw, 1, b] += abs(pw)


# --------------------------------------------------------------------------- pieces of the case-by-case step
# (shared by the nonlinear one-wheel kernels: simulate/semiactive.py, simulate/actuator.py)


@numba.njit(cache=True, nogil=True, inline="always")
def case_state0(s0, E, b, z):  # pragma: no cover - compiled
    """``z_0 = s0 r_0`` of case ``b``: the static equilibrium on the road under the wheel at the start."""
    for i in range(z.size):
        z[i] = s0[i] * E[0, 0, b] if s0[i] != 0.0 else 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def case_outputs(oy, k, b, e0, e1, F, z, hist):  # pragma: no cover - compiled
    """``y = d_0 + D_r e_k + d_a F_k + C_k z`` of case ``b`` at step ``k``, written to ``hist[:, b, k]``."""
    C, D_r, d_a, d_0 = oy
    for i in range(C.shape[1]):
        yb = d_0[k, i] + D_r[k, i, 0] * e0 + D_r[k, i, 1] * e1 + d_a[i] * F
        for j in range(C.shape[2]):
            yb += C[k, i, j] * z[j]
        hist[i, b, k] = yb


@numba.njit(cache=True, nogil=True, inline="always")
def case_predict(st, k, e0, e1, n0, n1, F, z, P, wf):  # pragma: no cover - compiled
    """``P = T_k z + Gr_k [e_k; e_{k+1}] + Fs_k + w_k F_k`` of one case (velocity rows, then positions as their
    trapezoid) and the full actuator column ``wf`` of the step, as :func:`run_cases` computes them."""
    T, Gr, Fs, w, row, h2 = st.T, st.Gr, st.Fs, st.w, st.row, st.h2
    n, nz = T.shape[1], T.shape[2]
    r = row[k]
    for i in range(n):
        acc = (Fs[r, i] + w[r, i] * F + Gr[r, i, 0] * e0 + Gr[r, i, 1] * e1
               + Gr[r, i, 2] * n0 + Gr[r, i, 3] * n1)
        for j in range(nz):
            acc += T[r, i, j] * z[j]
        P[n + i] = acc
    for i in range(n):
        P[i] = z[i] + h2 * (z[n + i] + P[n + i])
        wf[i] = h2 * w[r, i]
        wf[n + i] = w[r, i]


class Columns(NamedTuple):
    """The columns of a map of rows ``C`` (nt, ny, nz) that are non-zero at some step (:func:`columns`):
    the case kernels' dot products run over these only (a zero term changes no sum).

    Attributes
    ----------
    idx : ndarray (ny, nz) of int64
        Row ``i``'s columns in ascending order, in ``idx[i, :n[i]]``.
    n : ndarray (ny,) of int64
    gidx : ndarray (ny // 4, nz) of int64
        The columns of rows ``4 g .. 4 g + 3`` together (the union, ascending), in ``gidx[g, :gn[g]]``:
        :func:`case_y` sums four rows at once (four independent sums, each in its own order).
    gn : ndarray (ny // 4,) of int64
    """

    idx: np.ndarray
    n: np.ndarray
    gidx: np.ndarray
    gn: np.ndarray


def columns(C: np.ndarray) -> Columns:
    """The :class:`Columns` of ``C`` (nt, ny, nz).

    Parameters
    ----------
    C : ndarray (nt, ny, nz)

    Returns
    -------
    Columns
    """
    nz_ = np.any(C != 0.0, axis=0)
    ny, nz = nz_.shape

    def packed(masks):
        idx = np.zeros((len(masks), nz), dtype=np.int64)
        n = np.zeros(len(masks), dtype=np.int64)
        for i, m in enumerate(masks):
            c = np.flatnonzero(m)
            idx[i, :c.size] = c
            n[i] = c.size
        return idx, n

    idx, n = packed(list(nz_))
    gidx, gn = packed([np.any(nz_[4 * g:4 * g + 4], axis=0) for g in range(ny // 4)])
    return Columns(idx=idx, n=n, gidx=gidx, gn=gn)


@numba.njit(cache=True, nogil=True, inline="always")
def case_y(oy, cy, k, e0, e1, F, z, Y):  # pragma: no cover - compiled
    """``Y[:, k] = d_0 + D_r e_k + d_a F_k + C_k z`` of one case at step ``k`` (as :func:`case_outputs`, the
    terms of the columns ``cy`` only; four rows at a time, each summed in the same order)."""
    C, D_r, d_a, d_0 = oy
    ny = C.shape[1]
    for g in range(cy.gn.size):
        i = 4 * g
        a0 = d_0[k, i] + D_r[k, i, 0] * e0 + D_r[k, i, 1] * e1 + d_a[i] * F
        a1 = d_0[k, i + 1] + D_r[k, i + 1, 0] * e0 + D_r[k, i + 1, 1] * e1 + d_a[i + 1] * F
        a2 = d_0[k, i + 2] + D_r[k, i + 2, 0] * e0 + D_r[k, i + 2, 1] * e1 + d_a[i + 2] * F
        a3 = d_0[k, i + 3] + D_r[k, i + 3, 0] * e0 + D_r[k, i + 3, 1] * e1 + d_a[i + 3] * F
        for jj in range(cy.gn[g]):
            j = cy.gidx[g, jj]
            zj = z[j]
            a0 += C[k, i, j] * zj
            a1 += C[k, i + 1, j] * zj
            a2 += C[k, i + 2, j] * zj
            a3 += C[k, i + 3, j] * zj
        Y[i, k] = a0
        Y[i + 1, k] = a1
        Y[i + 2, k] = a2
        Y[i + 3, k] = a3
    for i in range(4 * cy.gn.size, ny):
        yb = d_0[k, i] + D_r[k, i, 0] * e0 + D_r[k, i, 1] * e1 + d_a[i] * F
        for jj in range(cy.n[i]):
            j = cy.idx[i, jj]
            yb += C[k, i, j] * z[j]
        Y[i, k] = yb


@numba.njit(cache=True, nogil=True, inline="always")
def _add_sample(yb, s, sq, mn, mx, ng):  # pragma: no cover - compiled
    return s + yb, sq + yb * yb, (yb if yb < mn else mn), (yb if mx < yb else mx), ng + (1 if yb < 0.0 else 0)


@numba.njit(cache=True, nogil=True)
def case_finish(Y, rec, acc, b):  # pragma: no cover - compiled
    """The statistics of one case's outputs ``Y`` (ny, nt) into case ``b`` of ``acc`` (assigned), its stored
    histories and its actuator power.

    In step order, as :func:`run_blocks` accumulates them (and :func:`window_stats`): up to the first step
    off window 0 both windows hold the same sums, so window 1 starts from window 0's there.
    """
    ny, nt = Y.shape
    win = rec.win
    k_off = _first_off(win)
    for i in range(ny):
        Yi = Y[i]
        s = sq = 0.0
        mn = np.inf
        mx = -np.inf
        ng = 0
        for k in range(k_off):
            s, sq, mn, mx, ng = _add_sample(Yi[k], s, sq, mn, mx, ng)
        s1, sq1, mn1, mx1, ng1 = s, sq, mn, mx, ng
        for k in range(k_off, nt):
            yb = Yi[k]
            s1, sq1, mn1, mx1, ng1 = _add_sample(yb, s1, sq1, mn1, mx1, ng1)
            if win[k]:
                s, sq, mn, mx, ng = _add_sample(yb, s, sq, mn, mx, ng)
        acc.s_sum[0, i, b], acc.s_sq[0, i, b], acc.s_min[0, i, b], acc.s_max[0, i, b] = s, sq, mn, mx
        acc.s_sum[1, i, b], acc.s_sq[1, i, b], acc.s_min[1, i, b], acc.s_max[1, i, b] = s1, sq1, mn1, mx1
        acc.s_neg[0, i, b] = ng
        acc.s_neg[1, i, b] = ng1
        si = rec.store[i]
        if si >= 0:
            acc.hist[si, b, :] = Yi
    if rec.i_act >= 0 and rec.i_vel >= 0:
        ya, yv = Y[rec.i_act], Y[rec.i_vel]
        p0 = p1 = 0.0
        for k in range(k_off):
            pw = ya[k] * yv[k]
            p0 += pw
            p1 += abs(pw)
        q0, q1 = p0, p1
        for k in range(k_off, nt):
            pw = ya[k] * yv[k]
            q0 += pw
            q1 += abs(pw)
            if win[k]:
                p0 += pw
                p1 += abs(pw)
        acc.s_pow[0, 0, b], acc.s_pow[0, 1, b], acc.s_pow[1, 0, b], acc.s_pow[1, 1, b] = p0, p1, q0, q1


# --------------------------------------------------------------------------- choice of the batch kernel


class KernelCheck(NamedTuple):
    """Outcome of the SIMD kernel's self-check (:func:`simd_status`).

    Attributes
    ----------
    ok : bool
        The SIMD kernel compiled and reproduced the portable kernel bit for bit.
    reason : str
        Why not (empty when ``ok``).
    """

    ok: bool
    reason: str


def _check_problem(W: int, seed: int = 12):
    """A small random crossing (4 states, 3 outputs, ``W + 3`` cases with saturating feedback, a road
    record that leaves the bridge) in the kernels' types, for the self-check."""
    rng = np.random.default_rng(seed)
    nt, n, nz, ny, G, B = 40, 2, 4, 3, 3, W + 3
    T = 0.3 * rng.standard_normal((2, n, nz))
    T[0, 0, 1] = 0.0  # a zero coefficient (skipped)
    st = Steps(T=T, Gr=rng.standard_normal((2, n, 4)), Fs=rng.standard_normal((2, n)),
               w=0.1 * rng.standard_normal((2, n)), row=(np.arange(nt - 1) % 2).astype(np.int64), h2=0.01,
               s0=np.array([0.0, 1.0, 0.0, 0.0]))
    oy = OutputRows(C=rng.standard_normal((nt, ny, nz)), D_r=rng.standard_normal((nt, ny, 2)),
                    d_a=rng.standard_normal(ny), d_0=rng.standard_normal((nt, ny)))
    idx = rng.integers(0, G + 1, (nt, 4)).astype(np.int64)
    wts = rng.standard_normal((nt, 4))
    wts[3, 1] = 0.0
    g = Gains(table=0.2 * rng.standard_normal((G + 1, nz + 1, B + 2)), idx=idx, wts=wts, active=True, limit=0.5)
    win = np.ones(nt, dtype=np.bool_)
    win[30:] = False
    rec = Record(win=win, store=np.array([0, -1, 1], dtype=np.int64), i_act=0, i_vel=2)
    E = rng.standard_normal((nt, 2, B + 2))  # the chunk is cases 1 .. B of a batch of B + 2
    return st, oy, g, rec, E, B


def _accumulators(B: int, ny: int, ns: int, nt: int) -> Accumulators:
    return Accumulators(hist=np.zeros((ns, B, nt)), s_sum=np.zeros((2, ny, B)), s_sq=np.zeros((2, ny, B)),
                        s_min=np.full((2, ny, B), np.inf), s_max=np.full((2, ny, B), -np.inf),
                        s_neg=np.zeros((2, ny, B), dtype=np.int64), s_pow=np.zeros((2, 2, B)),
                        sat=np.zeros(B, dtype=np.int64), road_ok=np.zeros(B))


@functools.cache
def simd_status(width: int) -> KernelCheck:
    """Whether the SIMD-lane kernel (:mod:`vbikit.simulate._simd`) runs here for blocks of ``width``.

    It is imported, compiled and run once on a small random crossing
    (:func:`_check_problem`, with a padded last block, feedback and
    saturation), and must reproduce the portable kernels bit for bit
    (:func:`run_cases` and :func:`window_stats`, which :func:`run_blocks` matches). The
    answer is a fact about the installed numba and llvmlite, so it is
    computed once per width and process (``functools.cache``).

    Parameters
    ----------
    width : int
        Block width (cases per block).

    Returns
    -------
    KernelCheck
    """
    try:
        from . import _simd
    except Exception as e:  # an incompatible numba or llvmlite: any failure means "use the portable kernel"
        return KernelCheck(False, f"the SIMD kernel cannot be imported: {type(e).__name__}: {e}")
    st, oy, g, rec, E, B = _check_problem(width)
    ny, nt = oy.C.shape[1], E.shape[0]
    lanes = (0.0,) * width
    ref, got = _accumulators(B, ny, 2, nt), _accumulators(B, ny, 2, nt)
    # the reference is the case-by-case kernel (compiled anyway for single crossings), which the
    # portable batch kernel matches bit for bit: the check compiles nothing the run does not need
    Y = np.zeros((ny, B, nt))
    run_cases(st, oy, g._replace(table=np.ascontiguousarray(g.table[:, :, 1:1 + B])),
              np.ascontiguousarray(E[:, :, 1:1 + B]), Y, ref.sat, np.zeros(st.T.shape[2] + 1), 0, nt)
    window_stats(Y, rec, ref)
    for i, j in enumerate(rec.store):
        if j >= 0:
            ref.hist[j] = Y[i]
    try:
        _simd.run_blocks(st, oy, g, rec, E, 1, got, lanes)
    except Exception as e:  # compilation or run-time failure inside numba
        return KernelCheck(False, f"the SIMD kernel fails to compile or run: {type(e).__name__}: {e}")
    bad = [name for name, a, b in zip(Accumulators._fields, ref, got) if not np.array_equal(a, b)]
    if bad:
        return KernelCheck(False, f"the SIMD kernel differs from the portable kernels in {', '.join(bad)}")
    return KernelCheck(True, "")


def batch_kernel(kernel: str, width: int):
    """The batch kernel function for ``kernel`` (one of :data:`KERNELS`) and blocks of ``width`` cases.

    Parameters
    ----------
    kernel : {"auto", "simd", "portable"}
    width : int
        Block width.

    Returns
    -------
    callable
        ``run_blocks(st, oy, g, rec, E, lo, acc, lanes)`` of :mod:`vbikit.simulate._simd` or of this module.
    """
    if kernel == "portable":
        return run_blocks
    status = simd_status(width)
    if status.ok:
        from . import _simd
        return _simd.run_blocks
    if kernel == "simd":
        from ..errors import ParameterError
        raise ParameterError(f"simulation kernel 'simd' cannot run here ({status.reason}); use 'auto' or 'portable'")
    return run_blocks
