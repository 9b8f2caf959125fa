"""The one time loop of general plans: the plant's trapezoidal step, any linear law given as data, constraints.

Each case runs the step of :mod:`vbikit.simulate.compressed` (the compressed step and output rows,
the new-level system of the actuator forces and the lift-off corrections; docs/model.md §18) with
the actuator forces given by a **law**: linear dynamics over measured outputs (docs/model.md §22),

    L xi_{k+1} = N xi_k + B_0 y_k + B_1 y_{k+1} ,        u_k = C xi_k + D(x_k) y_k ,

``L`` lower triangular (stored as its strict lower rows and its diagonal: a chain of lags stays
sparse), ``y`` the measured outputs (any rows over the extended vector ``x = [z | e_k | F_k | 1]``:
states, road under the wheels, the plan's outputs) and ``D`` scheduled over the position as a gain
table (4-point stencil, as :class:`~.general.GGains`). ``D`` in the bundle is the *effective*
feedthrough ``D + C L^-1 B_1`` (folded in by :mod:`.laws`), so at the new level

    u_{k+1} = C xi_p + D_eff y_{k+1},    xi_p = L^-1 (N xi_k + B_0 y_k) ,

and ``y_{k+1} = y_p + G_F u_{k+1} + G_c c_{k+1}`` is linear in the unknowns of the new level: the law
rows join the lift-off rows (:func:`.compressed._airborne_rows`) in one small exact solve. After
it, ``xi_{k+1} = L^-1 (N xi_k + B_0 y_k + B_1 y_{k+1})``.

The nonlinear parts are a fixed set of constraints, applied in the new-level solve:

- ``limit`` (> 0): force saturation ``|u_a| <= limit`` (the forces clipped, the corrections re-solved
  with them: :func:`.general._solve_new_level`);
- ``passive``: a semi-active damper per actuator, ``u_a`` the law's desired force ``F_d,a`` made
  passive against the damper velocity ``v_a = y[pvel[a]]``: ``F_a = -c v_a`` with
  ``c = clip(-F_d,a / v_a, c_min, c_max)``, in each regime a linear row (desired force; softest;
  hardest; held at ``+-limit``), the regimes found by an active-set iteration together with the
  airborne set (as the former damper kernel did);
- the unilateral tire (``ct.on``): the airborne set's corrections (:mod:`.compressed`);
- ``actuator``: a real actuator between the law's command and the force (docs/model.md §20): the
  command sampled at ``sample`` (zero-order hold, optionally one sample late), a first-order lag
  ``F_{k+1} = a F_k + (1 - a) u`` and rate and size limits (a force beyond them held there, the
  others re-solved). At a sample instant without delay the command of the new level is implicit:
  ``[I - (1 - a)(I - LS)] F + (1 - a) LSc c = a F_k + (1 - a) lr``; the held command is the law's at
  the first solution of the level (before the limits), as the former actuator kernel did;
- ``actuator`` with ``passive``: the dampers' valve. The demand ``D_{k+1} = limit(a D_k + (1 - a) u_held)``
  (rate and size limits, the command held since the last sample instant) is known before the level; the
  dampers realise it as their desired force (the ``passive`` rows with ``F_d = D``), and at a sample instant
  the law's desired force of the new level becomes the held (or, with ``delay = 1``, the pending) command.

An LQR is a ``D`` only (the measured outputs the state and the road under each wheel); wheelbase
preview adds the filter states driven by the front road elevation; a state-space law from the user
is its matrices over named outputs; a clipped-optimal damper is an LQR's ``D`` with ``passive`` on.
Without a law (``m = 0``) the step is the passive one, with lift-off if the contact asks for it.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .actuator import _limit
from .compressed import (
    _accumulate,
    _airborne_at_prediction,
    _airborne_rows,
    _apply_new_level,
    _copy_window,
    _dot,
    _first_off,
    _full_columns,
    _holds,
    _load_level,
    _outputs,
    _predict,
    _reset,
    _update_active,
    _write_case,
)
from .general import _solve_new_level, _solve_small
from .views import borrow

__all__ = ["LawData", "run_cases"]


class LawData(NamedTuple):
    """A linear law and its constraints in the loop's layout (module docstring).

    Attributes
    ----------
    m : int
        Actuators the law drives (0: no law, a passive crossing).
    meas : compressed.Rows
        Measurement rows over ``x = [z | e_k | F_k | 1]``: ``ny`` per step (``mstride = 1``) or ``ny`` for
        every step (``mstride = 0``).
    mdc : compressed.Rows
        Columns of the lift-off corrections in the measurements, ``n_w`` per step (or for every step).
    mstride : int
        1: measurement rows per step; 0: the same rows at every step.
    ny : int
        Measurements.
    nd : int
        The first ``nd`` measurements are the coupled state and then the road elevation under each contact
        point, read directly (``nd = nz + n_w``, or 0); ``meas`` and ``mdc`` hold the other ``ny - nd``.
    Ll : compressed.Rows
        Strictly lower part of ``L``, ``n_c`` rows over ``xi``.
    d : ndarray (n_c,)
        Diagonal of ``L``.
    N, B0, B1 : compressed.Rows
        ``n_c`` rows each, over ``xi``, ``y_k`` and ``y_{k+1}``.
    C : ndarray (m, n_c, B)
        Output matrix of the law's states, cases last.
    x0 : ndarray (n_c,)
        Initial law state on a level road.
    S0 : ndarray (n_c, n_w)
        Initial law state per metre of road elevation under each contact point (``xi_0 = x0 + S0 r``).
    D : ndarray (G, m, ny, B)
        Effective feedthrough ``D + C L^-1 B_1`` at the gain positions, cases last.
    CLB : ndarray (m, ny, B)
        ``C L^-1 B_1``: the start ``u_0 = C xi_0 + D y_0`` takes ``D = D_eff - CLB``.
    idx, wts : ndarray (nt, 4)
        Its interpolation stencil at every step.
    limit : float
        Force limit, N (<= 0: none).
    passive : bool
        Semi-active dampers (constraint ``passive``).
    pvel : ndarray (m,) of int64
        Measurement holding each damper's velocity, m/s.
    c_min, c_max : ndarray (m, B)
        Damping range of each damper, N s/m.
    trace : ndarray (B, n_c, nt)
        Written if it has cases: the law's states at every step.
    noise : ndarray (nt, ny, B)
        Additive noise of the measurements (an LQG's sensors), or empty (0, 0, 0): none.
    act_on : bool
        A real actuator between the law and the force (constraint ``actuator``); with ``passive`` the
        dampers' valve: its lag, sampling and limits act on the force demand the dampers realise.
    act_a : float
        Its lag factor per step ``exp(-dt / tau)`` (0: no lag).
    act_rate : float
        Its largest force change per step, N (<= 0: none).
    sample : ndarray (nt,) of bool
        The steps at which the law's command is sampled (zero-order hold between).
    delay : int
        0, or 1: the command read at a sample instant is applied at the next one.
    """

    m: int
    meas: tuple
    mdc: tuple
    mstride: int
    ny: int
    nd: int
    Ll: tuple
    d: np.ndarray
    N: tuple
    B0: tuple
    B1: tuple
    C: np.ndarray
    x0: np.ndarray
    S0: np.ndarray
    D: np.ndarray
    CLB: np.ndarray
    idx: np.ndarray
    wts: np.ndarray
    limit: float
    passive: bool
    pvel: np.ndarray
    c_min: np.ndarray
    c_max: np.ndarray
    trace: np.ndarray
    noise: np.ndarray
    act_on: bool
    act_a: float
    act_rate: float
    sample: np.ndarray
    delay: int


# --------------------------------------------------------------------------- the law's pieces


@numba.njit(cache=True, nogil=True, inline="always")
def _correction_columns(law, k, nz, Wcf, Dk, Gc, LSc):  # pragma: no cover - compiled
    """The measurements' coefficients of the corrections ``Gc`` (ny, n_w) and the law rows' ``LSc = -D Gc``
    (needed only while a wheel flies)."""
    nw = Wcf.shape[1]
    Gc[:, :] = 0.0
    nd = law.nd
    for i in range(min(nd, nz)):
        for w in range(nw):
            Gc[i, w] = Wcf[i, w]
    q0 = k * law.mstride * (law.ny - nd)
    for i in range(nd, law.ny):
        q = q0 + i - nd
        for p in range(law.meas.start[q], law.meas.end[q]):
            j = law.meas.idx[p]
            if j < nz:
                v = law.meas.val[p]
                for w in range(nw):
                    Gc[i, w] += v * Wcf[j, w]
    q0 = k * law.mstride * nw
    for w in range(nw):
        q = q0 + w
        for p in range(law.mdc.start[q], law.mdc.end[q]):
            Gc[nd + law.mdc.idx[p], w] += law.mdc.val[p]
    for a in range(law.m):
        for w in range(nw):
            s = 0.0
            for i in range(law.ny):
                s -= Dk[a, i] * Gc[i, w]
            LSc[a, w] = s


@numba.njit(cache=True, nogil=True, inline="always")
def _substitute(law, rx, xi):  # pragma: no cover - compiled
    """``xi = L^-1 rx`` (forward substitution)."""
    for i in range(xi.size):
        s = rx[i]
        for p in range(law.Ll.start[i], law.Ll.end[i]):
            s -= law.Ll.val[p] * xi[law.Ll.idx[p]]
        xi[i] = s / law.d[i]


@numba.njit(cache=True, nogil=True, inline="always")
def _state_rhs(law, xi, ym, rx):  # pragma: no cover - compiled
    """``rx = N xi_k + B_0 y_k``."""
    for i in range(rx.size):
        rx[i] = _dot(law.N, i, xi) + _dot(law.B0, i, ym)


@numba.njit(cache=True, nogil=True, inline="always")
def _law_rows(C, b, m, ny, Dk, xi, yp, Gm, LS, lr):  # pragma: no cover - compiled
    """The law's rows of the new level: ``LS u + LSc c = lr`` with ``LS = I - D Gm``, ``lr = C xi_p + D y_p``
    (``LSc``: :func:`_correction_columns`)."""
    nc = xi.size
    for a in range(m):
        t = 0.0
        for l1 in range(nc):
            t += C[a, l1, b] * xi[l1]
        for i in range(ny):
            t += Dk[a, i] * yp[i]
        lr[a] = t
        for a2 in range(m):
            t = 1.0 if a == a2 else 0.0
            for i in range(ny):
                t -= Dk[a, i] * Gm[i, a2]
            LS[a, a2] = t


@numba.njit(cache=True, nogil=True, inline="always")
def _prelude(D, idx, wts, mst, men, mix, mva, C, k1, q0, b, m, ny, nd, nz, ne, xn, Waf, xi, Dk, yp, Gm, LS,  # noqa: C901
             lr, noise):  # pragma: no cover - compiled
    """The law at the new level ``k1`` on plain arrays (a bundle's fields passed to an inlined helper keep
    the compiler from hoisting their loads): the feedthrough ``Dk`` interpolated on the stencil, the predicted
    measurements ``y_p`` (the state and road read directly for the first ``nd``), their force columns ``Gm``
    and the law rows ``LS u = lr`` (:func:`_law_rows`)."""
    for i in range(m):
        for j in range(ny):
            Dk[i, j] = 0.0
    for s in range(4):
        a = wts[k1, s]
        if a == 0.0:
            continue
        im = idx[k1, s]
        for i in range(m):
            for j in range(ny):
                Dk[i, j] += a * D[im, i, j, b]
    for i in range(nd):  # the state and the road under each wheel, directly
        if i < nz:
            yp[i] = xn[i]
            for a in range(m):
                Gm[i, a] = Waf[i, a]
        else:
            yp[i] = xn[nz + 2 * (i - nz)]
            for a in range(m):
                Gm[i, a] = 0.0
    for i in range(nd, ny):
        q = q0 + i - nd
        t = 0.0
        for a in range(m):
            Gm[i, a] = 0.0
        for p in range(mst[q], men[q]):
            j = mix[p]
            v = mva[p]
            t += v * xn[j]
            if j < nz:
                for a in range(m):
                    Gm[i, a] += v * Waf[j, a]
            elif j >= nz + ne and j < nz + ne + m:
                Gm[i, j - nz - ne] += v
        yp[i] = t
    if noise.shape[0] > 0:  # the sensors' noise at this step
        for i in range(ny):
            yp[i] += noise[k1, i, b]
    _law_rows(C, b, m, ny, Dk, xi, yp, Gm, LS, lr)


@numba.njit(cache=True, nogil=True, inline="always")
def _regime(Fd, v, cmin, cmax, lim):  # pragma: no cover - compiled
    """The regime of the passive law ``F = clip(phi(F_d, v), -lim, lim)``: 0 the desired force, 1 the
    softest damper, 2 the hardest, 3 / 4 held at ``+lim`` / ``-lim``."""
    if Fd * v >= 0.0:
        r = 1
    else:
        c = -Fd / v
        r = 1 if c < cmin else (2 if c > cmax else 0)
    if lim > 0.0:
        F = Fd if r == 0 else -(cmin if r == 1 else cmax) * v
        if F > lim:
            return 3
        if F < -lim:
            return 4
    return r


@numba.njit(cache=True, nogil=True, inline="always")
def _system(law, b, k, ct, m, na, A, fP, Waf, Wcf, yp, Gm, Gc, LS, LSc, lr, reg, dem, S, rhs):  # pragma: no cover
    """The new level's system ``[u (m); c_A (na)]``: each actuator's row by its regime, the airborne rows
    (behind a valve, ``law.act_on``, the desired force is the valve's demand ``dem``, known)."""
    for a in range(m):
        r = reg[a]
        if r == 0 and law.act_on:  # the damper realises the valve's demand
            rhs[a] = dem[a]
            for a2 in range(m):
                S[a, a2] = 1.0 if a == a2 else 0.0
            for l2 in range(na):
                S[a, m + l2] = 0.0
        elif r == 0:
            rhs[a] = lr[a]
            for a2 in range(m):
                S[a, a2] = LS[a, a2]
            for l2 in range(na):
                S[a, m + l2] = LSc[a, A[l2]]
        elif r <= 2:  # F_a + c v_a = 0
            cc = law.c_min[a, b] if r == 1 else law.c_max[a, b]
            i = law.pvel[a]
            rhs[a] = -cc * yp[i]
            for a2 in range(m):
                S[a, a2] = (1.0 if a == a2 else 0.0) + cc * Gm[i, a2]
            for l2 in range(na):
                S[a, m + l2] = cc * Gc[i, A[l2]]
        else:  # held at the limit
            rhs[a] = law.limit if r == 3 else -law.limit
            for a2 in range(m):
                S[a, a2] = 1.0 if a == a2 else 0.0
            for l2 in range(na):
                S[a, m + l2] = 0.0
    _airborne_rows(k, ct, m, na, A, fP, Waf, Wcf, S, rhs)


@numba.njit(cache=True, nogil=True, inline="always")
def _new_measure(yp, Gm, Gc, F, c, m, yn):  # pragma: no cover - compiled
    """``yn = y_p + Gm F + Gc c``."""
    for i in range(yp.size):
        s = yp[i]
        for a in range(m):
            s += Gm[i, a] * F[a]
        for w in range(Gc.shape[1]):
            if c[w] != 0.0:
                s += Gc[i, w] * c[w]
        yn[i] = s


@numba.njit(cache=True, nogil=True, inline="always")
def _update_regimes(law, b, LS, LSc, lr, F, c, na, A, yn, reg, dem, m):  # pragma: no cover - compiled
    """Each damper's regime from its desired force (:func:`_command_of`; behind a valve its demand ``dem``) and
    velocity at the new level; returns whether one changed."""
    changed = False
    for a in range(m):
        Fd = dem[a] if law.act_on else _command_of(a, m, LS, LSc, lr, F, c, na, A)
        r = _regime(Fd, yn[law.pvel[a]], law.c_min[a, b], law.c_max[a, b], law.limit)
        if r != reg[a]:
            reg[a] = r
            changed = True
    return changed


@numba.njit(cache=True, nogil=True, inline="always")
def _level(k, b, st, ct, law, E, P, z, F, c, ws, lw, xi):  # noqa: C901 # pragma: no cover - compiled
    """The new time level: ``z``, ``F``, ``c`` (and the measurements ``yn``) at ``k + 1``; returns whether a
    force was clipped or held at its limit. Semi-active dampers behind a valve (``law.passive`` and
    ``law.act_on``) realise the valve's demand ``dem`` (given); at a sample instant ``dem`` is then overwritten
    by the law's desired force at the new level (the valve's next command)."""
    Waf, Wcf, S, rhs, A, isair, fP, xn, S2, r2 = ws
    Dk, yp, yn, Gm, Gc, LS, LSc, lr, reg, dem = lw
    m = law.m
    nz = P.size
    nw = ct.W.size
    ne = 2 * nw
    na = _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m)
    if na < 0:  # passive, every wheel on the deck and none pulling: the linear step
        z[:] = P
        return False
    _full_columns(st, k, Waf, Wcf)
    if m > 0:  # the law at the new level (written out here and in _actuated_level: the same lines as a helper
        # taking the law bundle made every controlled crossing 15 % slower, bench_loop.py)
        xn[:nz] = P
        for cc in range(ne):
            xn[nz + cc] = E[k + 1, cc, b]
        xn[nz + ne:nz + ne + m] = 0.0
        xn[nz + ne + m] = 1.0
        mr = law.meas
        _prelude(law.D, law.idx, law.wts, mr.start, mr.end, mr.idx, mr.val, law.C, k + 1,
                 (k + 1) * law.mstride * (law.ny - law.nd), b, m, law.ny, law.nd, nz, ne, xn, Waf, xi, Dk, yp, Gm, LS,
                 lr, law.noise)
    cols = False  # Gc, LSc computed at this step (read only for airborne wheels)
    lim = -1.0 if law.passive else law.limit
    clipped = False
    for _it in range(2 * nw + 4 * m + 4):
        if na > 0 and m > 0 and not cols:
            _correction_columns(law, k + 1, nz, Wcf, Dk, Gc, LSc)
            cols = True
        _system(law, b, k, ct, m, na, A, fP, Waf, Wcf, yp, Gm, Gc, LS, LSc, lr, reg, dem, S, rhs)
        clipped = _solve_new_level(S, rhs, m, na, A, lim, F, c, S2, r2)
        _apply_new_level(P, Waf, Wcf, F, c, A, m, na, z)
        changed = False
        if law.passive:
            _new_measure(yp, Gm, Gc, F, c, m, yn)
            changed = _update_regimes(law, b, LS, LSc, lr, F, c, na, A, yn, reg, dem, m)
        if ct.on:
            na2 = _update_active(k, b, E, ct, z, c, isair, A)
            if na2 >= 0:
                na = na2
                changed = True
        if not changed:
            break
    for j in range(nw):
        isair[j] = c[j] < 0.0
    if m > 0 and xi.size > 0 and not law.passive:  # the new level's measurements, for the law's next step
        _new_measure(yp, Gm, Gc, F, c, m, yn)  # (a passive law's last iteration formed them already)
    if law.passive:
        for a in range(m):
            if reg[a] >= 3:
                clipped = True
        if law.act_on and law.sample[k + 1]:  # the valve's next command: the law's force at the new level
            if not cols and na > 0:
                _correction_columns(law, k + 1, nz, Wcf, Dk, Gc, LSc)
            _command(m, LS, LSc, lr, F, c, na, A, dem)
    return clipped


@numba.njit(cache=True, nogil=True, inline="always")
def _command_of(a, m, LS, LSc, lr, F, c, na, A):  # pragma: no cover - compiled
    """The law's force (command) of actuator ``a`` at the new level for the forces ``F`` and the airborne
    corrections ``c``: ``u = C xi_p + D_eff y_{k+1} = lr + (I - LS) F - LSc c``."""
    s = lr[a]
    for a2 in range(m):
        s += ((1.0 if a == a2 else 0.0) - LS[a, a2]) * F[a2]
    for l1 in range(na):
        s -= LSc[a, A[l1]] * c[A[l1]]
    return s


@numba.njit(cache=True, nogil=True, inline="always")
def _command(m, LS, LSc, lr, F, c, na, A, u):  # pragma: no cover - compiled
    """Every actuator's command at the new level into ``u`` (:func:`_command_of`)."""
    for a in range(m):
        u[a] = _command_of(a, m, LS, LSc, lr, F, c, na, A)


@numba.njit(cache=True, nogil=True)
def _actuated_level(k, b, st, ct, law, E, P, z, F, c, ws, lw, xi, aw):  # noqa: C901 # pragma: no cover
    """The new time level through the real actuator (``aw``: held and pending commands, the old forces, the
    held values and which forces are held); returns whether a force was rate- or size-limited."""
    Waf, Wcf, S, rhs, A, isair, fP, xn, S2, r2 = ws
    Dk, yp, yn, Gm, Gc, LS, LSc, lr, reg, _ = lw
    held, pending, Fold, fixv, fixed = aw
    m = law.m
    nz = P.size
    nw = ct.W.size
    ne = 2 * nw
    for a in range(m):
        Fold[a] = F[a]
        fixed[a] = False
    na = _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m)
    _full_columns(st, k, Waf, Wcf)
    xn[:nz] = P  # the law at the new level (as in _level)
    for cc in range(ne):
        xn[nz + cc] = E[k + 1, cc, b]
    xn[nz + ne:nz + ne + m] = 0.0
    xn[nz + ne + m] = 1.0
    mr = law.meas
    _prelude(law.D, law.idx, law.wts, mr.start, mr.end, mr.idx, mr.val, law.C, k + 1,
             (k + 1) * law.mstride * (law.ny - law.nd), b, m, law.ny, law.nd, nz, ne, xn, Waf, xi, Dk, yp, Gm, LS, lr,
             law.noise)
    aa = law.act_a
    sampled = law.sample[k + 1] and law.delay == 0
    cols = False
    clipped = False
    for rnd in range(m + 1):  # forces beyond a limit are held there and the others re-solved
        for _it in range(2 * nw + 4):
            if na > 0 and not cols:
                _correction_columns(law, k + 1, nz, Wcf, Dk, Gc, LSc)
                cols = True
            for a in range(m):
                if fixed[a] or not sampled:
                    rhs[a] = fixv[a] if fixed[a] else aa * Fold[a] + (1.0 - aa) * held[a]
                    for a2 in range(m):
                        S[a, a2] = 1.0 if a == a2 else 0.0
                    for l2 in range(na):
                        S[a, m + l2] = 0.0
                else:
                    rhs[a] = aa * Fold[a] + (1.0 - aa) * lr[a]
                    for a2 in range(m):
                        d = 1.0 if a == a2 else 0.0
                        S[a, a2] = d - (1.0 - aa) * (d - LS[a, a2])
                    for l2 in range(na):
                        S[a, m + l2] = (1.0 - aa) * LSc[a, A[l2]]
            _airborne_rows(k, ct, m, na, A, fP, Waf, Wcf, S, rhs)
            _solve_new_level(S, rhs, m, na, A, -1.0, F, c, S2, r2)
            _apply_new_level(P, Waf, Wcf, F, c, A, m, na, z)
            if not ct.on:
                break
            na2 = _update_active(k, b, E, ct, z, c, isair, A)
            if na2 < 0:
                break
            na = na2
        if sampled and rnd == 0:  # the command the new state asks for, held from now on
            if aa == 0.0:  # without a lag the force is the command (exactly: no rounding of a recomputation)
                for a in range(m):
                    held[a] = F[a]
            else:
                _command(m, LS, LSc, lr, F, c, na, A, held)
        new = False
        for a in range(m):
            if not fixed[a]:
                Fa, ca = _limit(F[a], Fold[a], law.act_rate, law.limit)
                if ca:
                    fixed[a] = True
                    fixv[a] = Fa
                    new = True
        if not new:
            break
        clipped = True
    for j in range(nw):
        isair[j] = c[j] < 0.0
    if xi.size > 0 or law.delay == 1:
        _new_measure(yp, Gm, Gc, F, c, m, yn)
    if law.sample[k + 1] and law.delay == 1:  # the command read now, applied at the next sample
        _command(m, LS, LSc, lr, F, c, na, A, pending)
    return clipped


@numba.njit(cache=True, nogil=True, inline="always")
def _start(st, law, E, b, x, F, xi, lw, ws):  # pragma: no cover - compiled
    """Initial state ``z_0 = s0 r(x_w(0))``, law state ``xi_0 = x0 + S0 r(x_w(0))``, forces and measurements
    of case ``b``; returns whether a force was clipped."""
    nz, nw = st.s0.shape
    for i in range(nz):
        a0 = 0.0
        for j in range(nw):
            a0 += st.s0[i, j] * E[0, 2 * j, b]
        x[i] = a0
    for i in range(xi.size):
        s = law.x0[i]
        for j in range(nw):
            s += law.S0[i, j] * E[0, 2 * j, b]
        xi[i] = s
    F[:] = 0.0
    if law.m == 0:
        return False
    return _start_forces(st, law, E, b, x, F, xi, lw, ws)


@numba.njit(cache=True, nogil=True)
def _start_forces(st, law, E, b, x, F, xi, lw, ws):  # pragma: no cover - compiled
    """``u_0 = C xi_0 + D y_0`` (the forces' own feedthrough solved), constrained; the measurements ``y_0``."""
    Dk, yp, yn, Gm, Gc, LS, LSc, lr, reg, _ = lw
    S, rhs = ws[2], ws[3]
    nz, nw = st.s0.shape
    ne = 2 * nw
    m = law.m
    for cc in range(ne):
        x[nz + cc] = E[0, cc, b]
    x[nz + ne:nz + ne + m] = 0.0
    x[nz + ne + m] = 1.0
    mr = law.meas
    Wz = np.zeros((nz, m))  # the initial state is given: only the forces' own columns
    _prelude(law.D, law.idx, law.wts, mr.start, mr.end, mr.idx, mr.val, law.C, 0, 0, b, m, law.ny, law.nd, nz, ne,
             x, Wz, xi, Dk, yp, Gm, LS, lr, law.noise)
    if xi.size > 0:  # D = D_eff - C L^-1 B_1 at the start (xi_0 is the whole state)
        for a in range(m):
            for i in range(law.ny):
                Dk[a, i] -= law.CLB[a, i, b]
        _law_rows(law.C, b, m, law.ny, Dk, xi, yp, Gm, LS, lr)
    Gc[:, :] = 0.0
    for a in range(m):
        rhs[a] = lr[a]
        for a2 in range(m):
            S[a, a2] = LS[a, a2]
    _solve_small(S, rhs, m)
    clipped = False
    for a in range(m):
        Fa = rhs[a]
        if law.passive:
            r, Fa = _start_regime(law, b, a, Fa, yp, Gm, rhs, m)
            reg[a] = r
            clipped = clipped or r >= 3
        elif law.limit > 0.0 and abs(Fa) > law.limit and not law.act_on:
            Fa = law.limit if Fa > 0.0 else -law.limit
            clipped = True
        F[a] = Fa
    _new_measure(yp, Gm, Gc, F, np.zeros(Gc.shape[1]), m, yn)
    return clipped


@numba.njit(cache=True, nogil=True, inline="always")
def _start_regime(law, b, a, Fd, yp, Gm, u, m):  # pragma: no cover - compiled
    """Damper ``a``'s regime and force at the start for the desired force ``Fd`` (``u``: the desired forces)."""
    i = law.pvel[a]
    v = yp[i]
    for a2 in range(m):
        v += Gm[i, a2] * u[a2]
    r = _regime(Fd, v, law.c_min[a, b], law.c_max[a, b], law.limit)
    if r == 1 or r == 2:
        return r, -(law.c_min[a, b] if r == 1 else law.c_max[a, b]) * v
    if r >= 3:
        return r, law.limit if r == 3 else -law.limit
    return r, Fd


@numba.njit(cache=True, nogil=True)
def _keep(own):  # pragma: no cover - compiled
    """A last use of ``own``: its arrays live until here."""
    return len(own)


@numba.njit(cache=True, nogil=True)
def run_cases(st, oy, ct, law, rec, E, acc):  # noqa: C901 # pragma: no cover - compiled
    """Step every case of ``E`` through all steps under its law, one after the other.

    Parameters
    ----------
    st : compressed.CSteps
    oy : compressed.COutputs
    ct : compressed.CContact
    law : LawData
        Its case arrays (``C``, ``D``, ``c_min``, ``c_max``) hold exactly the cases of ``E``.
    rec : general.GRecord
    E : ndarray (nt, 2 n_w, B)
        Road elevation (m) and slope under each contact point.
    acc : general.GAccumulators
        Written (``sat``: steps at which a force was clipped or held at its limit).

    Returns
    -------
    None
    """
    st, oy, ct, law, rec, E, acc = borrow((st, oy, ct, law, rec, E, acc))
    nt, ne, B = E.shape
    nw = ne // 2
    nz = st.s0.shape[0]
    ma = st.m
    m = law.m
    ny = law.ny
    nc = law.d.size
    nx = nz + 2 * ne + ma + 1
    x = np.zeros(nx)
    z = x[:nz]
    P = np.zeros(nz)
    y = np.zeros(oy.ny)
    F = np.zeros(max(ma, 1))
    c = np.zeros(max(nw, 1))
    xi = np.zeros(nc)
    rx = np.zeros(nc)
    nu = max(m + nw, 1)
    ws = (np.zeros((nz, max(ma, 1))), np.zeros((nz, max(nw, 1))), np.zeros((nu, nu)), np.zeros(nu),
          np.zeros(max(nw, 1), dtype=np.int64), np.zeros(max(nw, 1), dtype=np.bool_), np.zeros(max(nw, 1)),
          np.zeros(nx), np.zeros((nu, nu)), np.zeros(nu))
    lw = (np.zeros((max(m, 1), max(ny, 1))), np.zeros(max(ny, 1)), np.zeros(max(ny, 1)),
          np.zeros((max(ny, 1), max(m, 1))), np.zeros((max(ny, 1), max(nw, 1))), np.zeros((max(m, 1), max(m, 1))),
          np.zeros((max(m, 1), max(nw, 1))), np.zeros(max(m, 1)), np.zeros(max(m, 1), dtype=np.int64),
          np.zeros(max(m, 1)))
    yn = lw[2]
    dem = lw[9]
    mm = max(m, 1)
    aw = (np.zeros(mm), np.zeros(mm), np.zeros(mm), np.zeros(mm), np.zeros(mm, dtype=np.bool_))
    k_off = _first_off(rec.win)
    q = (np.zeros((2, oy.ny)), np.zeros((2, oy.ny)), np.zeros((2, oy.ny)), np.zeros((2, oy.ny)),
         np.zeros((2, oy.ny), dtype=np.int64), np.zeros((2, 2)), np.zeros((2, max(nw, 1)), dtype=np.int64))
    own = (x, P, y, F, c, xi, rx, ws, lw, aw, q)  # the workspaces' owner, kept to the end (views.borrow)
    x, P, y, F, c, xi, rx, ws, lw, aw, q = borrow(own)
    z = x[:nz]
    yn = lw[2]
    dem = lw[9]
    trace = law.trace.shape[0] > 0
    linear = m == 0 and not ct.on
    for b in range(B):
        c[:] = 0.0
        ws[5][:] = False
        lw[8][:] = 0
        if _start(st, law, E, b, x, F, xi, lw, ws):
            acc.sat[b] += 1
        valve = law.act_on and law.passive
        if valve:  # the valve's demand, held and pending commands start at the law's desired force u_0
            lim0 = False
            for a in range(m):
                Fa, ca = _limit(ws[3][a], ws[3][a], law.act_rate, law.limit)
                aw[0][a] = Fa
                aw[1][a] = Fa
                aw[2][a] = Fa
                lim0 = lim0 or ca
            if lim0:
                acc.sat[b] += 1
        elif law.act_on:  # in equilibrium with the controller running: commands, held commands and forces all u_0
            lim0 = False
            for a in range(m):
                aw[0][a] = F[a]
                aw[1][a] = F[a]
                Fa, ca = _limit(F[a], F[a], law.act_rate, law.limit)
                F[a] = Fa
                lim0 = lim0 or ca
            if lim0:
                acc.sat[b] += 1
            if nc > 0:  # the measurements of the start with the forces applied
                _new_measure(lw[1], lw[3], lw[4], F, np.zeros(lw[4].shape[1]), m, yn)
        _reset(q)
        for k in range(nt):
            _load_level(k, E, b, F, x, nz, ma)
            _outputs(k, oy, x, c, y, rec, acc, ct.W, b)
            _accumulate(k, k_off, y, c, rec, q)
            if trace:
                for i in range(nc):
                    law.trace[b, i, k] = xi[i]
            if k == nt - 1:
                break
            _predict(k, st, x, c, P)
            if linear or (m == 0 and _holds(k, b, E, ct, P, ws[5])):
                z[:] = P
                continue
            if nc > 0:
                _state_rhs(law, xi, yn, rx)
                _substitute(law, rx, xi)  # xi_p; rx stays the right-hand side of xi_{k+1} but for B_1 y_{k+1}
            lim0 = False
            if valve:  # the demand through the valve's lag and limits from the command held over the step
                for a in range(m):
                    Fa, ca = _limit(law.act_a * aw[2][a] + (1.0 - law.act_a) * aw[0][a], aw[2][a], law.act_rate,
                                    law.limit)
                    aw[2][a] = Fa
                    dem[a] = Fa
                    lim0 = lim0 or ca
            elif law.act_on and law.sample[k + 1] and law.delay == 1:
                for a in range(m):
                    aw[0][a] = aw[1][a]
            if law.act_on and not valve:
                lim0 = _actuated_level(k, b, st, ct, law, E, P, z, F, c, ws, lw, xi, aw)
            elif _level(k, b, st, ct, law, E, P, z, F, c, ws, lw, xi):  # the one call site (inlined)
                lim0 = True
            if lim0:
                acc.sat[b] += 1
            if valve and law.sample[k + 1]:  # dem: the law's force at the new level, read now
                for a in range(m):
                    if law.delay == 1:
                        aw[0][a] = aw[1][a]
                        aw[1][a] = dem[a]
                    else:
                        aw[0][a] = dem[a]
            if nc > 0:
                for i in range(nc):
                    rx[i] += _dot(law.B1, i, yn)
                _substitute(law, rx, xi)
        if k_off == nt:
            _copy_window(q)
        _write_case(q, acc, b)
    _keep(own)
