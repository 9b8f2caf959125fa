"""The dense reference kernel of general plans: the reference of the package's compressed kernels.

``vbikit.simulate`` runs general plans (several contact points or actuators, lift-off) on compressed
step and output rows (:mod:`vbikit.simulate.loop`, :mod:`vbikit.simulate.compressed`,
:mod:`vbikit.simulate.lanes_feedback`). This module integrates the same step on the dense maps
(:func:`dense_steps`, ``Plan.dense_outputs``) by the former package kernel ``run_general``, kept
here, outside the package, as their reference (tests/test_general_compressed.py): the step of
:mod:`vbikit.simulate.general` (its module docstring), the new level solved by the package's
``_solve_new_level``. :func:`simulate_dense` runs it on a plan as ``simulate`` would (the same record,
accumulators and results; linear state feedback or none).

Each case runs through all steps on one thread (``nogil``); the statistics of
both windows are accumulated in the loop, histories kept only for the stored
outputs.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from vbikit import simulate
from vbikit.simulate.general import _solve_new_level
from vbikit.system import Feedback


class GSteps(NamedTuple):
    """Velocity rows of the distinct step matrices of a general plan.

    Attributes
    ----------
    T : ndarray (ms, n, nz)
    Gr : ndarray (ms, n, 4 n_w)
        Coefficients of ``e_k`` (first ``2 n_w`` columns) and ``e_{k+1}``.
    Fs : ndarray (ms, n)
    Wa : ndarray (ms, n, m)
        Actuator columns (``F_k + F_{k+1}``: the actuator columns are constant).
    Wc0, Wc1 : ndarray (ms, n, n_w)
        Lift-off correction columns at the old and the new time level.
    row : ndarray (nt - 1,) of int64
    h2 : float
    s0 : ndarray (nz, n_w)
        Initial state per metre of road elevation under each contact point.
    """

    T: np.ndarray
    Gr: np.ndarray
    Fs: np.ndarray
    Wa: np.ndarray
    Wc0: np.ndarray
    Wc1: np.ndarray
    row: np.ndarray
    h2: float
    s0: np.ndarray


class GOutputs(NamedTuple):
    """``y = d_0 + D_r e + D_a F + D_c c + C z`` of the selected outputs.

    Attributes
    ----------
    C : ndarray (nt, ny, nz)
    D_r : ndarray (nt, ny, 2 n_w)
    D_a : ndarray (ny, m)
    D_c : ndarray (nt, ny, n_w)
    d_0 : ndarray (nt, ny)
    """

    C: np.ndarray
    D_r: np.ndarray
    D_a: np.ndarray
    D_c: np.ndarray
    d_0: np.ndarray


class Contact(NamedTuple):
    """The unilateral tire law.

    Attributes
    ----------
    on : bool
        Lift-off allowed (``False``: bilateral, linear tires).
    TFz : ndarray (nt, n_w, nz)
        Linear tire force ``F_t,w`` per unit state.
    TFe : ndarray (nt, n_w, 2)
        Its coefficients of the wheel's own road elevation and slope.
    W : ndarray (n_w,)
        Static wheel loads, N.
    tire : ndarray (n_w,) of bool
        Contact points with a tire (a moving force has none).
    """

    on: bool
    TFz: np.ndarray
    TFe: np.ndarray
    W: np.ndarray
    tire: np.ndarray


@numba.njit(cache=True, nogil=True, inline="always")
def _gain_rows(g, k, b, Kk):  # pragma: no cover - compiled
    """Interpolated gain rows of case ``b`` at step ``k`` into ``Kk`` (m, nz + n_w)."""
    Kk[:, :] = 0.0
    for s in range(4):
        a = g.wts[k, s]
        if a == 0.0:
            continue
        im = g.idx[k, s]
        for i in range(Kk.shape[0]):
            for j in range(Kk.shape[1]):
                Kk[i, j] += a * g.table[im, i, j, b]


@numba.njit(cache=True, nogil=True, inline="always")
def _tire_force(ct, k, j, z, E, b):  # pragma: no cover - compiled
    """Linear tire force of contact point ``j`` at step ``k`` for state ``z``, N."""
    f = ct.TFe[k, j, 0] * E[k, 2 * j, b] + ct.TFe[k, j, 1] * E[k, 2 * j + 1, b]
    for i in range(z.size):
        f += ct.TFz[k, j, i] * z[i]
    return f


@numba.njit(cache=True, nogil=True, inline="always")
def _start_case(st, g, E, b, z, F, Kk, m, flim):  # pragma: no cover - compiled
    """Initial state ``z_0 = s0 r(x_w(0))`` and force of case ``b``; returns whether a force was clipped."""
    nz, nw = st.s0.shape
    for i in range(nz):
        a0 = 0.0
        for j in range(nw):
            a0 += st.s0[i, j] * E[0, 2 * j, b]
        z[i] = a0
    F[:] = 0.0
    clipped = False
    if m > 0:
        _gain_rows(g, 0, b, Kk)
        for a in range(m):
            u = 0.0
            for j in range(nz):
                u += Kk[a, j] * z[j]
            for j in range(nw):
                u += Kk[a, nz + j] * E[0, 2 * j, b]
            Fa = -u
            if flim > 0.0 and abs(Fa) > flim:
                Fa = flim if Fa > 0.0 else -flim
                clipped = True
            F[a] = Fa
    return clipped


@numba.njit(cache=True, nogil=True, inline="always")
def _outputs(k, oy, E, b, F, c, z, y, rec, acc, W):  # pragma: no cover - compiled
    """Outputs of case ``b`` at step ``k`` into ``y``; stored histories written."""
    C, D_r, D_a, D_c, d_0 = oy
    ny, nz = C.shape[1], C.shape[2]
    ne, ma, nw = D_r.shape[2], D_a.shape[1], D_c.shape[2]
    for i in range(ny):
        yb = d_0[k, i]
        for cc in range(ne):
            yb += D_r[k, i, cc] * E[k, cc, b]
        for a in range(ma):
            yb += D_a[i, a] * F[a]
        for j in range(nw):
            if c[j] != 0.0:
                yb += D_c[k, i, j] * c[j]
        for j in range(nz):
            yb += C[k, i, j] * z[j]
        y[i] = yb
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
def _accumulate(k, y, c, b, rec, acc):  # pragma: no cover - compiled
    """Window statistics, power and airborne counts of case ``b`` at step ``k``."""
    for wdw in range(2):
        if wdw == 0 and not rec.win[k]:
            continue
        for i in range(y.size):
            yb = y[i]
            acc.s_sum[wdw, i, b] += yb
            acc.s_sq[wdw, i, b] += yb * yb
            if yb < acc.s_min[wdw, i, b]:
                acc.s_min[wdw, i, b] = yb
            if yb > acc.s_max[wdw, i, b]:
                acc.s_max[wdw, i, b] = yb
            if yb < 0.0:
                acc.s_neg[wdw, i, b] += 1
        pw = 0.0
        for p in range(rec.p_act.size):
            pw += y[rec.p_act[p]] * y[rec.p_vel[p]]
        acc.s_pow[wdw, 0, b] += pw
        acc.s_pow[wdw, 1, b] += abs(pw)
        for j in range(acc.air.shape[1]):
            if c[j] < 0.0:
                acc.air[wdw, j, b] += 1


@numba.njit(cache=True, nogil=True, inline="always")
def _predict(k, st, E, b, F, c, z, P):  # pragma: no cover - compiled
    """``P = T_k z_k + G_k [e_k; e_{k+1}] + f_k + W_a F_k + W_c,k c_k`` (velocity rows, then positions)."""
    T, Gr, Fs, Wa, Wc0 = st.T, st.Gr, st.Fs, st.Wa, st.Wc0
    n, nz = T.shape[1], T.shape[2]
    ne, ma, nw = E.shape[1], Wa.shape[2], Wc0.shape[2]
    r = st.row[k]
    for i in range(n):
        a1 = Fs[r, i]
        for a in range(ma):
            a1 += Wa[r, i, a] * F[a]
        for j in range(nw):
            if c[j] != 0.0:
                a1 += Wc0[r, i, j] * c[j]
        for cc in range(ne):
            a1 += Gr[r, i, cc] * E[k, cc, b] + Gr[r, i, ne + cc] * E[k + 1, cc, b]
        for j in range(nz):
            a1 += T[r, i, j] * z[j]
        P[n + i] = a1
    for i in range(n):
        P[i] = z[i] + st.h2 * (z[n + i] + P[n + i])


@numba.njit(cache=True, nogil=True, inline="always")
def _new_level_system(k, b, E, ct, Kk, m, P, Waf, Wcf, A, na, fP, S, rhs):  # pragma: no cover - compiled
    """The linear system of the new level's unknowns ``[F (m); c_A (na)]`` into ``S``, ``rhs``.

    Feedback rows ``(I + K W_a) F + K W_c,A c_A = -(K P + H r)``; airborne rows
    ``t_a W_a F + (I + t_a W_c,A) c_A = W_a - F_t,a(P)``.
    """
    nz = P.size
    nw = ct.W.size
    for a in range(m):
        u = 0.0
        for j in range(nz):
            u += Kk[a, j] * P[j]
        for j in range(nw):
            u += Kk[a, nz + j] * E[k + 1, 2 * j, b]
        rhs[a] = -u
        for a2 in range(m):
            s = 1.0 if a == a2 else 0.0
            for j in range(nz):
                s += Kk[a, j] * Waf[j, a2]
            S[a, a2] = s
        for l2 in range(na):
            s = 0.0
            for j in range(nz):
                s += Kk[a, j] * Wcf[j, A[l2]]
            S[a, m + l2] = s
    for l1 in range(na):
        w1 = A[l1]
        rhs[m + l1] = ct.W[w1] - fP[w1]
        for a2 in range(m):
            s = 0.0
            for j in range(nz):
                s += ct.TFz[k + 1, w1, j] * Waf[j, a2]
            S[m + l1, a2] = s
        for l2 in range(na):
            s = 1.0 if l1 == l2 else 0.0
            for j in range(nz):
                s += ct.TFz[k + 1, w1, j] * Wcf[j, A[l2]]
            S[m + l1, m + l2] = s


@numba.njit(cache=True, nogil=True, inline="always")
def _update_active(k, b, E, ct, z, c, isair, A):  # pragma: no cover - compiled
    """Active-set update: a correction that would pull lands the wheel; a tensile contact lifts it.
    Returns the new number of airborne wheels, or -1 if the set did not change."""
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
def _full_columns(st, k, Waf, Wcf):  # pragma: no cover - compiled
    """Full-state actuator and new-level correction columns of step ``k`` (positions: ``h/2`` times velocities)."""
    n = st.T.shape[1]
    r = st.row[k]
    for i in range(n):
        for a in range(st.Wa.shape[2]):
            Waf[i, a] = st.h2 * st.Wa[r, i, a]
            Waf[n + i, a] = st.Wa[r, i, a]
        for j in range(st.Wc1.shape[2]):
            Wcf[i, j] = st.h2 * st.Wc1[r, i, j]
            Wcf[n + i, j] = st.Wc1[r, i, j]


@numba.njit(cache=True, nogil=True, inline="always")
def _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m):  # pragma: no cover - compiled
    """The airborne set to start the new level from (into ``A``), and the predicted tire forces ``fP``.

    A passive step with every wheel on the deck keeps the linear prediction unless
    a contact turns tensile there: returns -1 when the prediction stands."""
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
            if m == 0 and na == 0 and fP[j] > ct.W[j]:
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
def _step_new_level(k, b, st, ct, g, E, P, z, F, c, Waf, Wcf, Kk, S, rhs, A, isair, fP, m):  # pragma: no cover
    """The new time level with feedback and/or lift-off: ``z``, ``F``, ``c`` at ``k + 1``; returns clipped."""
    nz = st.T.shape[2]
    nw = st.Wc1.shape[2]
    na = _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m)
    if na < 0:  # passive, every wheel on the deck and none pulling: the linear step
        z[:] = P
        return False
    _full_columns(st, k, Waf, Wcf)
    if m > 0:
        _gain_rows(g, k + 1, b, Kk)
    clipped = False
    for _it in range(2 * nw + 4):
        _new_level_system(k, b, E, ct, Kk, m, P, Waf, Wcf, A, na, fP, S, rhs)
        clipped = _solve_new_level(S, rhs, m, na, A, g.limit, F, c, np.empty_like(S), np.empty_like(rhs))
        for i in range(nz):
            zi = P[i]
            for a in range(m):
                zi += Waf[i, a] * F[a]
            for l1 in range(na):
                zi += Wcf[i, A[l1]] * c[A[l1]]
            z[i] = zi
        if not ct.on:
            break
        na = _update_active(k, b, E, ct, z, c, isair, A)
        if na < 0:
            break
    for j in range(nw):
        isair[j] = c[j] < 0.0
    return clipped


@numba.njit(cache=True, nogil=True)
def run_general(st, oy, ct, g, rec, E, acc):  # pragma: no cover - compiled
    """Step every case of ``E`` through all steps (general vehicle set, optional lift-off and feedback).

    Parameters
    ----------
    st : GSteps
    oy : GOutputs
    ct : Contact
    g : GGains
        Its ``table`` holds exactly the cases of ``E``.
    rec : GRecord
    E : ndarray (nt, 2 n_w, B)
        Road elevation (m) and slope under each contact point.
    acc : GAccumulators
        Written.

    Returns
    -------
    None
    """
    nt, ne, B = E.shape
    nw = ne // 2
    nz = st.T.shape[2]
    ny = oy.C.shape[1]
    ma = st.Wa.shape[2]
    m = ma if g.active else 0
    z = np.zeros(nz)
    P = np.zeros(nz)
    y = np.zeros(ny)
    F = np.zeros(max(ma, 1))
    c = np.zeros(max(nw, 1))
    Waf = np.zeros((nz, max(ma, 1)))
    Wcf = np.zeros((nz, max(nw, 1)))
    Kk = np.zeros((max(m, 1), nz + nw))
    S = np.zeros((max(m + nw, 1), max(m + nw, 1)))
    rhs = np.zeros(max(m + nw, 1))
    A = np.zeros(max(nw, 1), dtype=np.int64)  # airborne contact points, the first na entries
    isair = np.zeros(max(nw, 1), dtype=np.bool_)
    fP = np.zeros(max(nw, 1))
    for b in range(B):
        c[:] = 0.0
        isair[:] = False
        if _start_case(st, g, E, b, z, F, Kk, m, g.limit):
            acc.sat[b] += 1
        acc.s_min[:, :, b] = np.inf
        acc.s_max[:, :, b] = -np.inf
        for k in range(nt):
            _outputs(k, oy, E, b, F, c, z, y, rec, acc, ct.W)
            _accumulate(k, y, c, b, rec, acc)
            if k == nt - 1:
                break
            _predict(k, st, E, b, F, c, z, P)
            if m == 0 and not ct.on:
                z[:] = P
            elif _step_new_level(k, b, st, ct, g, E, P, z, F, c, Waf, Wcf, Kk, S, rhs, A, isair, fP, m):
                acc.sat[b] += 1


def dense_steps(plan):
    """The distinct steps of a general plan, dense: ``T, Gr, Fs, Wa, Wc0, Wc1`` (R2 layout, velocity rows)."""
    st = plan.general
    n, ma = st.n, st.m
    nz, nw = st.s0.shape
    ne = 2 * nw
    ms = st.rows.start.size // n
    M = simulate._expand(st.rows, (ms, n, nz + 2 * ne + ma + 1))
    o = nz + ne + ma

    def cols(r, c):
        return simulate._expand(r, (ms, c, n)).transpose(0, 2, 1)

    return (M[:, :, :nz], np.concatenate([M[:, :, nz:nz + ne], M[:, :, o + 1:]], axis=2), M[:, :, o].copy(),
            cols(st.wa, ma), cols(st.wc0, nw), cols(st.wc1, nw))


def dense_bundles(plan, sel):
    """The dense step, output and contact bundles of :func:`run_general` for the output rows ``sel``."""
    out, vm = plan.dense_outputs(), plan.system.vehicle
    nt, nwh, nz = plan.nt, vm.n_wheels, plan.system.n_state
    T, Gr, Fs, Wa, Wc0, Wc1 = dense_steps(plan)
    st = GSteps(T=T, Gr=Gr, Fs=Fs, Wa=Wa, Wc0=Wc0, Wc1=Wc1, row=plan.step_row, h2=0.5 * plan.dt, s0=plan.general.s0)
    idx = np.array(sel)
    D_a = out.D_a if out.D_a is not None else out.d_a[:, None]
    oy = GOutputs(C=np.ascontiguousarray(out.C[:, idx]), D_r=np.ascontiguousarray(out.D_r[:, idx]),
                  D_a=np.ascontiguousarray(D_a[idx]), D_c=np.ascontiguousarray(out.D_c[:, idx]),
                  d_0=np.ascontiguousarray(out.d_0[:, idx]))
    cc = simulate._compressed_contact(plan)
    ct = Contact(on=cc.on, TFz=simulate._expand(cc.tf, (nt, nwh, nz)), TFe=cc.TFe, W=cc.W, tire=cc.tire)
    return st, oy, ct


def simulate_dense(plan, road, feedback=None, store=True, outputs=None):
    """``simulate.simulate(plan, road, feedback)`` of a general plan by the dense reference kernel.

    The same road inputs, gain tables, record, accumulators and results as the package's general path
    (``simulate._simulate_general``); only the kernel differs. ``feedback``: a ``system.Feedback`` with
    the ideal actuator, or None.
    """
    if not (feedback is None or (type(feedback) is Feedback
                                 and (feedback.actuator is None or feedback.actuator.ideal))):
        raise ValueError("the dense reference kernel runs linear state feedback only")
    E = simulate._road_inputs_general(plan, road, 1)
    Bc = 1 if feedback is None else feedback.batch
    B = max(E.shape[2], Bc)
    E = np.ascontiguousarray(np.broadcast_to(E, E.shape[:2] + (B,)))
    g = simulate._general_gains(plan, feedback, B)
    sel, names, units, stored, store_idx, _, _ = simulate._outputs_of_run(plan.outputs, outputs, store)
    rec = simulate._general_record(plan, names, store_idx)
    acc = simulate._general_accumulators(len(stored), len(names), plan.system.vehicle.n_wheels, B, plan.nt)
    run_general(*dense_bundles(plan, sel), g, rec, E, acc)
    return simulate._general_results(plan, names, units, stored, acc)
