"""The time loop of output feedback through a state estimator (LQG) on a one-wheel vehicle (docs/model.md §21).

The trapezoidal step of :mod:`vbikit.simulate.kernels` with the force from the estimate of a filter
that runs in the loop on the sensor signals. With ``z_{k+1} = P + w F_{k+1}`` the sensors at the
new time level are affine in the new force, ``y_{k+1} = y0 + y1 F_{k+1}``; the filter step (the
trapezoidal rule or a first-order hold on ``u = [F, y]``)

    x_hat_{k+1} = Phi x_hat_k + Gamma_0 u_k + Gamma_1 u_{k+1} = c0 + c1 F_{k+1}

is affine in it too, so ``F_{k+1} = -K x_hat_{k+1} = -K c0 / (1 + K c1)`` is exact (no lag of
the sampled controller), then clipped to the force limit; the filter is told the force applied.
:func:`run_estimator_actuated` is the one kernel: a real actuator (lag, rate limit, sampled command with
zero-order hold and delay, :mod:`vbikit.simulate.actuator`) between the command ``-K x_hat`` and the force,
the filter told the force delivered; the ideal actuator is its :func:`ideal` case (no lag, no rate limit,
the command read at every step without delay), which gives the formula above bit for bit (the former
kernel of the ideal actuator, removed 2026-12-25, and this one agreed bit for bit at the same speed).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .actuator import Act, _limit
from .kernels import case_finish, case_state0, case_y

__all__ = ["Estimator", "ideal", "run_estimator_actuated"]


class Estimator(NamedTuple):
    """The filter and the sensors in the kernel's layout.

    Attributes
    ----------
    Phi : ndarray (m, m)
    G0, G1 : ndarray (m, 1 + p)
        Input columns of ``[F, y]`` at the old and the new time level.
    K : ndarray (B, m)
        Regulator rows, one per case.
    sensors : kernels.OutputRows
        Sensor rows ``C`` (nt, p, nz), ``D_r`` (nt, p, 2), ``d_a`` (p,), ``d_0`` (nt, p).
    scols : kernels.Columns
        The non-zero columns of the sensor rows.
    noise : ndarray (B, nt, p)
        Sensor noise per case.
    index : ndarray (m,) of int64
        Column of ``z`` of each filter state (-1: the road under the wheel).
    C_f : ndarray (p, m)
    d_f : ndarray (p,)
        The filter's sensor model (the innovations of the trace).
    limit : float
        Force limit, N (< 0: none).
    trace : ndarray (B, m + p, nt)
        Written if it has cases: the estimate and the innovations ``y - C_f x_hat - d_f F``.
    """

    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    K: np.ndarray
    sensors: tuple
    scols: tuple
    noise: np.ndarray
    index: np.ndarray
    C_f: np.ndarray
    d_f: np.ndarray
    limit: float
    trace: np.ndarray



def ideal(nt: int):
    """The ideal actuator as :func:`run_estimator_actuated`'s ``act``: the force is the command, read at every
    step (no lag, no rate limit, no delay).

    Parameters
    ----------
    nt : int
        Time points of the crossing.

    Returns
    -------
    actuator.Act
    """
    return Act(a=0.0, rate=-1.0, sample=np.ones(nt, dtype=np.bool_), delay=0)

@numba.njit(cache=True, nogil=True, inline="always")
def _sense(sy, k, x, e0, e1, F, noise, b, y):  # pragma: no cover - compiled
    """``y = C[k] x + D_r[k] [e0, e1] + d_a F + d_0[k] + noise[b, k]``."""
    C, D_r, d_a, d_0 = sy
    for i in range(y.size):
        acc = d_0[k, i] + D_r[k, i, 0] * e0 + D_r[k, i, 1] * e1 + d_a[i] * F + noise[b, k, i]
        for j in range(x.size):
            acc += C[k, i, j] * x[j]
        y[i] = acc


@numba.njit(cache=True, nogil=True, inline="always")
def _sense_new(sy, sc, k, P, wf, e0, e1, noise, b, y0, y1):  # pragma: no cover - compiled
    """The sensors at the new time level, ``y = y0 + y1 F``: ``y0 = C[k] P + D_r[k] e + d_0[k] + noise``,
    ``y1 = C[k] w + d_a`` (the terms of the non-zero columns ``sc``)."""
    C, D_r, d_a, d_0 = sy
    for i in range(y0.size):
        acc = d_0[k, i] + D_r[k, i, 0] * e0 + D_r[k, i, 1] * e1 + noise[b, k, i]
        acc1 = d_a[i]
        for jj in range(sc.n[i]):
            j = sc.idx[i, jj]
            c = C[k, i, j]
            acc += c * P[j]
            acc1 += c * wf[j]
        y0[i] = acc
        y1[i] = acc1


@numba.njit(cache=True, nogil=True, inline="always")
def _filter_affine(es, xh, F, yk, y0, y1, c0, c1):  # pragma: no cover - compiled
    """``c0, c1`` of ``x_hat_{k+1} = c0 + c1 F_{k+1}``."""
    m, p = xh.size, yk.size
    for i in range(m):
        acc = es.G0[i, 0] * F
        for j in range(m):
            acc += es.Phi[i, j] * xh[j]
        acc1 = es.G1[i, 0]
        for j in range(p):
            acc += es.G0[i, 1 + j] * yk[j] + es.G1[i, 1 + j] * y0[j]
            acc1 += es.G1[i, 1 + j] * y1[j]
        c0[i] = acc
        c1[i] = acc1


@numba.njit(cache=True, nogil=True, inline="always")
def _estimate0(es, b, z, r0, xh):  # pragma: no cover - compiled
    """The estimate at the start, the true state of the filter's states (the filter has converged), and its
    unclipped command ``-K x_hat_0``."""
    for i in range(xh.size):
        j = es.index[i]
        xh[i] = r0 if j < 0 else z[j]
    F = 0.0
    for i in range(xh.size):
        F -= es.K[b, i] * xh[i]
    return F


@numba.njit(cache=True, nogil=True, inline="always")
def _trace(es, b, k, xh, yk, F):  # pragma: no cover - compiled
    m, p = xh.size, yk.size
    for i in range(m):
        es.trace[b, i, k] = xh[i]
    for i in range(p):
        acc = yk[i] - es.d_f[i] * F
        for j in range(m):
            acc -= es.C_f[i, j] * xh[j]
        es.trace[b, m + i, k] = acc


@numba.njit(cache=True, nogil=True, inline="always")
def _predict(st, k, z, F, e0, e1, n0, n1, P, wf):  # pragma: no cover - compiled
    """``P`` and ``w`` of the trapezoidal step ``z_{k+1} = P + w F_{k+1}``."""
    T, Gr, Fs, w, row, h2, _ = st
    n = T.shape[1]
    r = row[k]
    for i in range(n):
        acc = (Fs[r, i] + w[r, i] * F + Gr[r, i, 0] * e0 + Gr[r, i, 1] * e1
               + Gr[r, i, 2] * n0 + Gr[r, i, 3] * n1)
        for j in range(z.size):
            acc += T[r, i, j] * z[j]
        P[n + i] = acc
    for i in range(n):
        P[i] = z[i] + h2 * (z[n + i] + P[n + i])
        wf[i] = h2 * w[r, i]
        wf[n + i] = w[r, i]


@numba.njit(cache=True, nogil=True, inline="always")
def _lagged(K, b, a, c0, c1, F, held, now):  # pragma: no cover - compiled
    """The unlimited force of the new step through the actuator (lag factor ``a``), and the command held from
    then on: the lag from the held command, or, at a sample instant without delay (``now``), from the
    command of the new estimate ``u = -K (c0 + c1 F_{k+1})`` itself (exact, as
    :func:`vbikit.simulate.actuator._new_force`). (Plain arguments, not the bundles: passing those to this
    function made the loop 1.7x slower.)"""
    if now:
        uP = 0.0
        Kw = 0.0
        for i in range(c0.size):
            uP -= K[b, i] * c0[i]
            Kw += K[b, i] * c1[i]
        Fn = (a * F + (1.0 - a) * uP) / (1.0 + (1.0 - a) * Kw)
        return Fn, (Fn if a == 0.0 else uP - Kw * Fn)
    return a * F + (1.0 - a) * held, held


@numba.njit(cache=True, nogil=True)
def run_estimator_actuated(st, oy, cy, es, act, rec, E, acc):  # pragma: no cover - compiled
    """Step every case of ``E`` under its estimator feedback with the regulator's command ``u = -K x_hat``
    through the actuator ``act`` (:func:`ideal`: the force is the command; one case after the other,
    statistics in the loop).

    The command is read at the sample instants and held (zero-order hold), applied at once or one sample
    later, and the force follows it through the lag ``F_{k+1} = a F_k + (1 - a) u``, then the rate and force
    limits (:mod:`vbikit.simulate.actuator`). The filter is told the force delivered, ``F_{k+1}``: with
    ``x_hat_{k+1} = c0 + c1 F_{k+1}``, at a sample instant without delay
    ``F_{k+1} = (a F_k - (1 - a) K c0) / (1 + (1 - a) K c1)`` is exact.

    Parameters
    ----------
    st : kernels.Steps
    oy : kernels.OutputRows
    cy : kernels.Columns
        The non-zero columns of ``oy.C``.
    es : Estimator
        Its ``K`` and ``noise`` hold exactly the cases of ``E``; its ``limit`` is the force limit.
    act : actuator.Act
    rec : kernels.Record
    E : ndarray (nt, 2, B)
        Road elevation (m) and slope under the wheel.
    acc : kernels.Accumulators
        Written (statistics of both windows, stored histories; ``sat``, the steps at which the force
        was rate- or size-limited, added to).

    Returns
    -------
    None
    """
    nt, _, B = E.shape
    nz = st.T.shape[2]
    m, p = es.Phi.shape[0], es.G0.shape[1] - 1
    z, P, wf = np.zeros(nz), np.zeros(nz), np.zeros(nz)
    xh, c0, c1 = np.zeros(m), np.zeros(m), np.zeros(m)
    yk, y0, y1 = np.zeros(p), np.zeros(p), np.zeros(p)
    Y = np.empty((oy.C.shape[1], nt))
    tr = es.trace.shape[0] > 0
    for b in range(B):
        case_state0(st.s0, E, b, z)
        # the crossing starts in equilibrium with the controller already running (the filter converged):
        # command, held command and force all u_0 = -K x_hat_0
        u0 = _estimate0(es, b, z, E[0, 0, b], xh)
        held = u0
        pending = u0
        F, clipped = _limit(u0, u0, act.rate, es.limit)
        if clipped:
            acc.sat[b] += 1
        _sense(es.sensors, 0, z, E[0, 0, b], E[0, 1, b], F, es.noise, b, yk)
        for k in range(nt):
            e0, e1 = E[k, 0, b], E[k, 1, b]
            case_y(oy, cy, k, e0, e1, F, z, Y)
            if tr:
                _trace(es, b, k, xh, yk, F)
            if k == nt - 1:
                break
            n0, n1 = E[k + 1, 0, b], E[k + 1, 1, b]
            _predict(st, k, z, F, e0, e1, n0, n1, P, wf)
            _sense_new(es.sensors, es.scols, k + 1, P, wf, n0, n1, es.noise, b, y0, y1)
            _filter_affine(es, xh, F, yk, y0, y1, c0, c1)
            if act.sample[k + 1] and act.delay == 1:
                held = pending
            Fu, held = _lagged(es.K, b, act.a, c0, c1, F, held, act.sample[k + 1] and act.delay == 0)
            F, clipped = _limit(Fu, F, act.rate, es.limit)
            if clipped:
                acc.sat[b] += 1
            for i in range(m):
                xh[i] = c0[i] + c1[i] * F
            for i in range(p):
                yk[i] = y0[i] + y1[i] * F
            for i in range(nz):
                z[i] = P[i] + wf[i] * F
            if act.sample[k + 1] and act.delay == 1:  # the command read now is applied at the next sample
                u = 0.0
                for i in range(m):
                    u -= es.K[b, i] * xh[i]
                pending = u
        case_finish(Y, rec, acc, b)
