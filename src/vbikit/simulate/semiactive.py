"""The time loop of a controllable (semi-active) damper on a one-wheel vehicle (docs/model.md §19).

The trapezoidal step of :mod:`vbikit.simulate.kernels` with the damper force at
the new time level solved exactly: with ``z_{k+1} = P + w F`` both the desired
force ``F_d = -g . z_{k+1}`` and the suspension velocity ``v = s . z_{k+1}``
are affine in ``F``, and the damper law ``F = -c v``,
``c = clip(-F_d / v, c_min, c_max)`` (``c_min`` when ``F_d v > 0``) is
piecewise linear, so each of its three regimes (the desired force, the
softest, the hardest damper) has a closed-form solution; the one consistent
with its regime is taken (the first of the three when none is, which at the
sub-step scale of ``w`` does not happen in practice). ``F v <= 0`` at every
step: the damper never adds energy.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .kernels import (
    _accumulate,
    _first_off,
    _outputs,
    _pad,
    _predict,
    _record,
    case_finish,
    case_predict,
    case_state0,
    case_y,
)

__all__ = ["Damper", "run_damper", "run_damper_blocks"]


class Damper(NamedTuple):
    """The damper law in the kernel's layout.

    Attributes
    ----------
    g : ndarray (B, nz)
        Desired-force gains (``F_d = -g . z``).
    s : ndarray (nz,)
        Suspension velocity row.
    c_min, c_max : ndarray (B,)
        Damping range, N s/m.
    limit : float
        Force limit, N (< 0: none).
    cols : ndarray of int64
        The states any ``g`` or ``s`` reads (ascending): the dot products run over these only.
    """

    g: np.ndarray
    s: np.ndarray
    c_min: np.ndarray
    c_max: np.ndarray
    limit: float
    cols: np.ndarray


@numba.njit(cache=True, nogil=True, inline="always")
def _dot(a, b, cols):  # pragma: no cover - compiled
    acc = 0.0
    for i in cols:
        acc += a[i] * b[i]
    return acc


@numba.njit(cache=True, nogil=True, inline="always")
def _damper_force(a0, a1, b0, b1, cmin, cmax):  # pragma: no cover - compiled
    """The damper force ``F`` with ``F_d = a0 + a1 F``, ``v = b0 + b1 F``: the consistent regime of the law."""
    # regime 1: the desired force itself, valid when it dissipates within the range
    F = a0 / (1.0 - a1) if a1 != 1.0 else 0.0
    v = b0 + b1 * F
    if F * v <= 0.0 and cmin * abs(v) <= abs(F) <= cmax * abs(v):
        return F
    # regime 2: the softest damper, valid when the desired force pushes or asks for less
    F = -cmin * b0 / (1.0 + cmin * b1)
    v = b0 + b1 * F
    Fd = a0 + a1 * F
    if Fd * v >= 0.0 or abs(Fd) <= cmin * abs(v):
        return F
    # regime 3: the hardest damper
    return -cmax * b0 / (1.0 + cmax * b1)


@numba.njit(cache=True, nogil=True)
def run_damper(st, oy, cy, dm, rec, E, acc):  # pragma: no cover - compiled
    """Step every case of ``E`` under its damper law (one case after the other, statistics in the loop).

    Parameters
    ----------
    st : kernels.Steps
        The plan's step matrices (one contact point, one actuator).
    oy : kernels.OutputRows
    cy : kernels.Columns
        The non-zero columns of ``oy.C``.
    dm : Damper
        One law per case (its ``g``, ``c_min``, ``c_max`` hold exactly the cases of ``E``).
    rec : kernels.Record
    E : ndarray (nt, 2, B)
        Road elevation (m) and slope under the wheel.
    acc : kernels.Accumulators
        Written (statistics of both windows, stored histories; ``sat``, the steps at which the force
        was clipped to the limit, added to), as :func:`run_damper_blocks` writes them.

    Returns
    -------
    None
    """
    s0 = st.s0
    nt, _, B = E.shape
    nz = st.T.shape[2]
    z = np.zeros(nz)
    P = np.zeros(nz)
    wf = np.zeros(nz)
    Y = np.empty((oy.C.shape[1], nt))
    for b in range(B):
        case_state0(s0, E, b, z)
        g = dm.g[b]
        cmin, cmax = dm.c_min[b], dm.c_max[b]
        F = _damper_force(-_dot(g, z, dm.cols), 0.0, _dot(dm.s, z, dm.cols), 0.0, cmin, cmax)
        for k in range(nt):
            e0, e1 = E[k, 0, b], E[k, 1, b]
            case_y(oy, cy, k, e0, e1, F, z, Y)
            if k == nt - 1:
                break
            n0, n1 = E[k + 1, 0, b], E[k + 1, 1, b]
            case_predict(st, k, e0, e1, n0, n1, F, z, P, wf)
            Fn = _damper_force(-_dot(g, P, dm.cols), -_dot(g, wf, dm.cols), _dot(dm.s, P, dm.cols),
                               _dot(dm.s, wf, dm.cols), cmin, cmax)
            if dm.limit > 0.0 and abs(Fn) > dm.limit:
                Fn = dm.limit if Fn > 0.0 else -dm.limit
                acc.sat[b] += 1
            F = Fn
            for i in range(nz):
                z[i] = P[i] + wf[i] * F
        case_finish(Y, rec, acc, b)


@numba.njit(cache=True, nogil=True, inline="always")
def _damper_block(dm, c0, nc, P, wf, F, q_sat, lanes):  # pragma: no cover - compiled
    """The damper forces of a block's lanes at the new level (lanes beyond the chunk's ``nc`` cases: zero)."""
    W = len(lanes)
    for b in range(W):
        if b >= nc:
            F[b] = 0.0
            continue
        cb = c0 + b
        a0 = a1 = b0 = b1 = 0.0
        for j in dm.cols:
            gj = dm.g[cb, j]
            sj = dm.s[j]
            a0 -= gj * P[j, b]
            a1 -= gj * wf[j]
            b0 += sj * P[j, b]
            b1 += sj * wf[j]
        Fb = _damper_force(a0, a1, b0, b1, dm.c_min[cb], dm.c_max[cb])
        if dm.limit > 0.0 and abs(Fb) > dm.limit:
            Fb = dm.limit if Fb > 0.0 else -dm.limit
            q_sat[b] += 1.0
        F[b] = Fb


@numba.njit(cache=True, nogil=True, fastmath=False)
def run_damper_blocks(st, oy, dm, rec, E, acc, lanes):  # pragma: no cover - compiled
    """The damper crossings of ``E`` in blocks of ``W = len(lanes)`` cases (statistics in the loop).

    The structure of :func:`vbikit.simulate.kernels.run_blocks` (its prediction, outputs and statistics),
    the damper law of :func:`run_damper` in place of the linear feedback; each case sees the same
    operations as in :func:`run_damper`'s step.

    Parameters
    ----------
    st : kernels.Steps
    oy : kernels.OutputRows
    dm : Damper
        One law per case of ``E``.
    rec : kernels.Record
    E : ndarray (nt, 2, B)
    acc : kernels.Accumulators
        Written (statistics, stored histories, saturation).
    lanes : tuple of float
        Zeros; their number is the block width.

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
    q_sum = np.zeros((2, ny, W))
    q_sq = np.zeros((2, ny, W))
    q_min = np.zeros((2, ny, W))
    q_max = np.zeros((2, ny, W))
    q_neg = np.zeros((2, ny, W))
    q_sat = np.zeros(W)
    for c0 in range(0, B, W):
        nc = B - c0
        Eb, eo = (E, c0) if nc >= W else (_pad(E, c0, nc, W), 0)
        q_sum[:] = 0.0
        q_sq[:] = 0.0
        q_min[:] = np.inf
        q_max[:] = -np.inf
        q_neg[:] = 0.0
        q_sat[:] = 0.0
        for j in range(nz):
            for b in range(W):
                z[j, b] = st.s0[j] * Eb[0, 0, eo + b] if st.s0[j] != 0.0 else 0.0
        wf[:] = 0.0  # the initial force: the law on the initial state (no new-level column)
        _damper_block(dm, c0, nc, z, wf, F, q_sat, lanes)
        q_sat[:] = 0.0
        for k in range(nt):
            if k == k_off:
                q_sum[1], q_sq[1], q_min[1], q_max[1], q_neg[1] = q_sum[0], q_sq[0], q_min[0], q_max[0], q_neg[0]
                acc.s_pow[1, :, c0:c0 + W] = acc.s_pow[0, :, c0:c0 + W]
            w_lo = 0 if rec.win[k] else 1
            w_hi = 1 if k >= k_off else 0
            _outputs(k, oy, Eb, eo, F, z, y, lanes)
            _accumulate(y, w_lo, w_hi, q_sum, q_sq, q_min, q_max, q_neg, lanes)
            _record(k, rec, y, w_lo, w_hi, acc, c0, nc, W)
            if k == nt - 1:
                break
            _predict(k, st, Eb, eo, F, z, P, wf, lanes)
            _damper_block(dm, c0, nc, P, wf, F, q_sat, lanes)
            for i in range(nz):
                wi = wf[i]
                for b in range(W):
                    z[i, b] = P[i, b] + wi * F[b]
        if k_off == nt:
            q_sum[1], q_sq[1], q_min[1], q_max[1], q_neg[1] = q_sum[0], q_sq[0], q_min[0], q_max[0], q_neg[0]
            acc.s_pow[1, :, c0:c0 + W] = acc.s_pow[0, :, c0:c0 + W]
        for b in range(min(W, nc)):
            for wdw in range(2):
                for i in range(ny):
                    acc.s_sum[wdw, i, c0 + b] = q_sum[wdw, i, b]
                    acc.s_sq[wdw, i, c0 + b] = q_sq[wdw, i, b]
                    acc.s_min[wdw, i, c0 + b] = q_min[wdw, i, b]
                    acc.s_max[wdw, i, c0 + b] = q_max[wdw, i, b]
                    acc.s_neg[wdw, i, c0 + b] = int(q_neg[wdw, i, b])
            acc.sat[c0 + b] += int(q_sat[b])
