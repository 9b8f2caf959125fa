"""The time loop of output feedback through a state estimator (LQG) on general plans: several actuators,
several contact points, lift-off (docs/model.md §21, "Several actuators").

The general step of :mod:`vbikit.simulate.compressed` with the actuator forces of the new level from the
estimate of a filter that runs in the loop on the sensors. The new level's unknowns are the forces ``F``
(m,) and the corrections ``c_A`` of the airborne contact points, ``z_{k+1} = P + W_a F + W_c,A c_A``; the
sensors there are affine in them,

    y_{k+1} = y0 + Y_F F + Y_c c_A,   y0 = C P + D_r e_{k+1} + d_0 + v_{k+1},   Y_F = C W_a + d_y,   Y_c = C W_c + D_c,

so is the filter step (``u = [F, y]``),

    x_hat_{k+1} = Phi x_hat_k + Gamma_0 u_k + Gamma_1 u_{k+1} = c0 + C_F F + C_c c_A,

and the regulator's rows ``F = -K x_hat_{k+1}`` are the linear rows ``(I + K C_F) F + K C_c c_A = -K c0``,
solved exactly together with the airborne rows of the lift-off corrections and their active-set iteration
(as the one loop's, :mod:`.loop`). A force beyond the limit is clipped (the corrections re-solved, as for the
linear feedback); the filter is told the forces applied. A one-wheel plan gives
:func:`vbikit.simulate.estimator.run_estimator`'s numbers to rounding (tests/test_lqg_general.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .compressed import (_accumulate, _airborne_at_prediction, _apply_new_level, _copy_window, _first_off,
                         _full_columns, _load_level, _new_level_system, _outputs, _predict, _reset, _start_case,
                         _update_active, _write_case)
from .general import _solve_new_level

__all__ = ["GEstimator", "run_estimator_cases"]


def _workspace(nz, nw, m):
    """The new level's work arrays (the one loop's layout)."""
    return (np.zeros((nz, max(m, 1))), np.zeros((nz, max(nw, 1))), np.zeros((max(m, 1), nz + nw)),
            np.zeros((max(m + nw, 1), max(m + nw, 1))), np.zeros(max(m + nw, 1)), np.zeros(max(nw, 1), dtype=np.int64),
            np.zeros(max(nw, 1), dtype=np.bool_), np.zeros(max(nw, 1)))


_workspace_jit = numba.njit(cache=True, nogil=True, inline="always")(_workspace)


def _stats(ny, nw):
    return (np.zeros((2, ny)), np.zeros((2, ny)), np.zeros((2, ny)), np.zeros((2, ny)),
            np.zeros((2, ny), dtype=np.int64), np.zeros((2, 2)), np.zeros((2, max(nw, 1)), dtype=np.int64))


_stats_jit = numba.njit(cache=True, nogil=True, inline="always")(_stats)


class GEstimator(NamedTuple):
    """The filter and the sensors in the general kernel's layout (dense sensor rows).

    Attributes
    ----------
    Phi : ndarray (n_f, n_f)
    G0, G1 : ndarray (n_f, m + p)
        Input columns of ``[F, y]`` at the old and the new time level.
    K : ndarray (B, m, n_f)
        Regulator rows, one set per case.
    C : ndarray (nt, p, nz)
    D_r : ndarray (nt, p, 2 n_w)
    D_a : ndarray (p, m)
    D_c : ndarray (nt, p, n_w)
    d_0 : ndarray (nt, p)
        The sensor rows (``y = C z + D_r e + D_a F + D_c c + d_0 + noise``).
    noise : ndarray (B, nt, p)
        Sensor noise per case.
    index : ndarray (n_f,) of int64
        Column of ``z`` of each filter state; ``-(w + 1)``: the road elevation under contact point ``w``.
    limit : float
        Force limit of every actuator, N (< 0: none).
    """

    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    K: np.ndarray
    C: np.ndarray
    D_r: np.ndarray
    D_a: np.ndarray
    D_c: np.ndarray
    d_0: np.ndarray
    noise: np.ndarray
    index: np.ndarray
    limit: float


@numba.njit(cache=True, nogil=True, inline="always")
def _sense0(es, b, z, E, F, y):  # pragma: no cover - compiled
    """The sensors at step 0 (every wheel on the deck): ``y = C z + D_r e + D_a F + d_0 + noise``."""
    p, nz, ne = y.size, z.size, es.D_r.shape[2]
    for i in range(p):
        acc = es.d_0[0, i] + es.noise[b, 0, i]
        for j in range(nz):
            acc += es.C[0, i, j] * z[j]
        for j in range(ne):
            acc += es.D_r[0, i, j] * E[0, j, b]
        for a in range(F.size):
            acc += es.D_a[i, a] * F[a]
        y[i] = acc


@numba.njit(cache=True, nogil=True, inline="always")
def _estimate_start(es, b, z, E, xh, F, m):  # pragma: no cover - compiled
    """The estimate at the start, the true state of the filter's states (the filter converged; a road state
    the elevation under its contact point), and its forces ``-K x_hat_0``, clipped; returns whether one was."""
    for i in range(xh.size):
        j = es.index[i]
        xh[i] = z[j] if j >= 0 else E[0, 2 * (-j - 1), b]
    clipped = False
    for a in range(m):
        u = 0.0
        for i in range(xh.size):
            u -= es.K[b, a, i] * xh[i]
        if es.limit > 0.0 and abs(u) > es.limit:
            u = es.limit if u > 0.0 else -es.limit
            clipped = True
        F[a] = u
    return clipped


@numba.njit(cache=True, nogil=True, inline="always")
def _sensor_parts(k, b, es, E, P, Waf, Wcf, y0, YF, Yc, m):  # pragma: no cover - compiled
    """The new level's sensors ``y = y0 + Y_F F + Y_c c`` (every contact point's correction column)."""
    p, nz, ne = y0.size, P.size, es.D_r.shape[2]
    nw = Wcf.shape[1]
    kn = k + 1
    for i in range(p):
        acc = es.d_0[kn, i] + es.noise[b, kn, i]
        for j in range(ne):
            acc += es.D_r[kn, i, j] * E[kn, j, b]
        for a in range(m):
            YF[i, a] = es.D_a[i, a]
        for w in range(nw):
            Yc[i, w] = es.D_c[kn, i, w]
        for j in range(nz):
            cij = es.C[kn, i, j]
            if cij != 0.0:
                acc += cij * P[j]
                for a in range(m):
                    YF[i, a] += cij * Waf[j, a]
                for w in range(nw):
                    Yc[i, w] += cij * Wcf[j, w]
        y0[i] = acc


@numba.njit(cache=True, nogil=True, inline="always")
def _filter_parts(b, es, xh, F, yk, y0, YF, Yc, c0, CF, Cc, m):  # pragma: no cover - compiled
    """The new level's estimate ``x_hat = c0 + C_F F + C_c c``."""
    p, nf, nw = y0.size, xh.size, Yc.shape[1]
    for r in range(nf):
        acc = 0.0
        for j in range(nf):
            acc += es.Phi[r, j] * xh[j]
        for a in range(m):
            acc += es.G0[r, a] * F[a]
            CF[r, a] = es.G1[r, a]
        for w in range(nw):
            Cc[r, w] = 0.0
        for i in range(p):
            g1 = es.G1[r, m + i]
            acc += es.G0[r, m + i] * yk[i] + g1 * y0[i]
            for a in range(m):
                CF[r, a] += g1 * YF[i, a]
            for w in range(nw):
                Cc[r, w] += g1 * Yc[i, w]
        c0[r] = acc


@numba.njit(cache=True, nogil=True, inline="always")
def _regulator_parts(b, es, c0, CF, Cc, KF, Kc, Kc0, m):  # pragma: no cover - compiled
    """The regulator's ``K C_F``, ``K C_c`` and ``K c0``."""
    nf, nw = c0.size, Cc.shape[1]
    for a in range(m):
        s0 = 0.0
        for r in range(nf):
            s0 += es.K[b, a, r] * c0[r]
        Kc0[a] = s0
        for a2 in range(m):
            s = 0.0
            for r in range(nf):
                s += es.K[b, a, r] * CF[r, a2]
            KF[a, a2] = s
        for w in range(nw):
            s = 0.0
            for r in range(nf):
                s += es.K[b, a, r] * Cc[r, w]
            Kc[a, w] = s


@numba.njit(cache=True, nogil=True, inline="always")
def _estimator_level(k, b, st, ct, es, E, P, z, F, c, ws, ew, xh, yk, m):  # pragma: no cover - compiled
    """The new level under the estimator feedback (forces and airborne set); the estimate and the sensors
    moved to it. Returns whether a force was clipped."""
    Waf, Wcf, Kk, S, rhs, A, isair, fP = ws
    y0, YF, Yc, c0, CF, Cc, KF, Kc, Kc0 = ew
    nw = ct.W.size
    na = _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m)
    _full_columns(st, k, Waf, Wcf)
    _sensor_parts(k, b, es, E, P, Waf, Wcf, y0, YF, Yc, m)
    _filter_parts(b, es, xh, F, yk, y0, YF, Yc, c0, CF, Cc, m)
    _regulator_parts(b, es, c0, CF, Cc, KF, Kc, Kc0, m)
    Kk[:, :] = 0.0
    clipped = False
    for _it in range(2 * nw + 4):
        _new_level_system(k, b, E, ct, Kk, m, P, Waf, Wcf, A, na, fP, S, rhs)  # airborne rows; force rows I F = 0
        for a in range(m):
            rhs[a] = -Kc0[a]
            for a2 in range(m):
                S[a, a2] += KF[a, a2]
            for l2 in range(na):
                S[a, m + l2] = Kc[a, A[l2]]
        clipped = _solve_new_level(S, rhs, m, na, A, es.limit, F, c)
        _apply_new_level(P, Waf, Wcf, F, c, A, m, na, z)
        if not ct.on:
            break
        na2 = _update_active(k, b, E, ct, z, c, isair, A)
        if na2 < 0:
            break
        na = na2
    for j in range(nw):
        isair[j] = c[j] < 0.0
    for r in range(xh.size):
        acc = c0[r]
        for a in range(m):
            acc += CF[r, a] * F[a]
        for w in range(nw):
            acc += Cc[r, w] * c[w]
        xh[r] = acc
    for i in range(yk.size):
        acc = y0[i]
        for a in range(m):
            acc += YF[i, a] * F[a]
        for w in range(nw):
            acc += Yc[i, w] * c[w]
        yk[i] = acc
    return clipped


@numba.njit(cache=True, nogil=True)
def run_estimator_cases(st, oy, ct, es, g0, rec, E, acc):  # pragma: no cover - compiled
    """Step every case of ``E`` under its estimator feedback, one after the other (lift-off allowed).

    Parameters
    ----------
    st : compressed.CSteps
    oy : compressed.COutputs
    ct : compressed.CContact
    es : GEstimator
        Its ``K`` and ``noise`` hold exactly the cases of ``E``.
    g0 : general.GGains
        Inactive gains (the initial state's layout).
    rec : general.GRecord
    E : ndarray (nt, 2 n_w, B)
        Road elevation (m) and slope under each contact point.
    acc : general.GAccumulators
        Written (``sat``: steps at which a force was clipped).

    Returns
    -------
    None
    """
    nt, ne, B = E.shape
    nw = ne // 2
    nz = st.s0.shape[0]
    m = st.m
    nf, p = es.Phi.shape[0], es.G0.shape[1] - m
    x = np.zeros(nz + 2 * ne + m + 1)
    z = x[:nz]
    P = np.zeros(nz)
    y = np.zeros(oy.ny)
    F = np.zeros(max(m, 1))
    c = np.zeros(max(nw, 1))
    ws = _workspace_jit(nz, nw, m)
    ew = (np.zeros(p), np.zeros((p, m)), np.zeros((p, nw)), np.zeros(nf), np.zeros((nf, m)), np.zeros((nf, nw)),
          np.zeros((m, m)), np.zeros((m, nw)), np.zeros(m))
    xh, yk = np.zeros(nf), np.zeros(p)
    k_off = _first_off(rec.win)
    q = _stats_jit(oy.ny, nw)
    for b in range(B):
        c[:] = 0.0
        ws[6][:] = False
        _start_case(st, g0, E, b, x, F, ws[2], 0, -1.0)
        if _estimate_start(es, b, z, E, xh, F, m):
            acc.sat[b] += 1
        _sense0(es, b, z, E, F[:m], yk)
        _reset(q)
        for k in range(nt):
            _load_level(k, E, b, F, x, nz, m)
            _outputs(k, oy, x, c, y, rec, acc, ct.W, b)
            _accumulate(k, k_off, y, c, rec, q)
            if k == nt - 1:
                break
            _predict(k, st, x, c, P)
            if _estimator_level(k, b, st, ct, es, E, P, z, F, c, ws, ew, xh, yk, m):
                acc.sat[b] += 1
        if k_off == nt:
            _copy_window(q)
        _write_case(q, acc, b)
