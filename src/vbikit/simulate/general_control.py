"""Real actuators on general plans (several actuators, lift-off; docs/model.md §20).

The general step of :mod:`vbikit.simulate.compressed` (the compressed rows, the new-level system of
the actuator forces and the lift-off corrections, its active-set iteration), with the actuator
forces of the new level given by

- linear feedback through a real actuator per actuator (:func:`run_actuated_cases`): commands
  ``u = -(K z + H r)`` sampled with zero-order hold and an optional one-sample delay, a
  first-order lag ``F_{k+1} = a F_k + (1 - a) u`` per actuator, then rate and size limits. At a
  sample instant without delay the commands of the new state enter the new-level system:
  ``(I + (1 - a) K W_a) F + (1 - a) K W_c,A c_A = a F_k - (1 - a)(K P + H r)``; otherwise the
  forces are known and only the corrections are solved for. A force beyond its rate or size limit
  is held at the limit and the others (and the corrections) re-solved, until no further force is
  beyond its limit (at most ``m`` rounds).

A one-wheel plan gives the numbers of :mod:`vbikit.simulate.actuator` to rounding
(tests/test_general_control.py). The semi-active dampers of general plans run in the one loop
(:mod:`vbikit.simulate.loop`, the passivity constraint).
"""

from __future__ import annotations


import numba
import numpy as np

from .compressed import (_accumulate, _airborne_at_prediction, _apply_new_level, _copy_window, _first_off,
                         _full_columns, _gain_rows, _load_level, _new_level_system, _outputs, _predict, _reset,
                         _start_case, _update_active, _write_case)
from .general import _solve_new_level

__all__ = ["run_actuated_cases"]


def _workspace(nz, nw, m):
    """The new level's work arrays (as :func:`.compressed.run_cases`'s)."""
    return (np.zeros((nz, max(m, 1))), np.zeros((nz, max(nw, 1))), np.zeros((max(m, 1), nz + nw)),
            np.zeros((max(m + nw, 1), max(m + nw, 1))), np.zeros(max(m + nw, 1)), np.zeros(max(nw, 1), dtype=np.int64),
            np.zeros(max(nw, 1), dtype=np.bool_), np.zeros(max(nw, 1)))


_workspace_jit = numba.njit(cache=True, nogil=True, inline="always")(_workspace)


def _stats(ny, nw):
    return (np.zeros((2, ny)), np.zeros((2, ny)), np.zeros((2, ny)), np.zeros((2, ny)),
            np.zeros((2, ny), dtype=np.int64), np.zeros((2, 2)), np.zeros((2, max(nw, 1)), dtype=np.int64))


_stats_jit = numba.njit(cache=True, nogil=True, inline="always")(_stats)


# --------------------------------------------------------------------------- real actuators


@numba.njit(cache=True, nogil=True, inline="always")
def _limit_rate(Fn, F, rate, flim):  # pragma: no cover - compiled
    """Rate (``|Fn - F| <= rate``) and size limits; returns the force and whether it was limited."""
    clipped = False
    if rate > 0.0:
        if Fn > F + rate:
            Fn = F + rate
            clipped = True
        elif Fn < F - rate:
            Fn = F - rate
            clipped = True
    if flim > 0.0 and abs(Fn) > flim:
        Fn = flim if Fn > 0.0 else -flim
        clipped = True
    return Fn, clipped


@numba.njit(cache=True, nogil=True, inline="always")
def _commands(Ku, k, b, E, z, u):  # pragma: no cover - compiled
    """``u = -(K z + H r_k)`` with the gain rows ``Ku`` (m, nz + n_w)."""
    nz = z.size
    nw = Ku.shape[1] - nz
    for a in range(u.size):
        s = 0.0
        for j in range(nz):
            s += Ku[a, j] * z[j]
        for j in range(nw):
            s += Ku[a, nz + j] * E[k, 2 * j, b]
        u[a] = -s


@numba.njit(cache=True, nogil=True, inline="always")
def _solve_with(k, b, E, ct, Kk, off, m, P, Waf, Wcf, A, na, fP, S, rhs, F, c, z, isair, nit):  # pragma: no cover
    """The new level with feedback rows ``Kk`` and the offsets ``off`` added to their right-hand sides
    (``Kk = 0``: the forces are ``off``), the airborne set by the active-set iteration; returns ``na``."""
    for _it in range(nit):
        _new_level_system(k, b, E, ct, Kk, m, P, Waf, Wcf, A, na, fP, S, rhs)
        for a in range(m):
            rhs[a] += off[a]
        _solve_new_level(S, rhs, m, na, A, -1.0, F, c)
        _apply_new_level(P, Waf, Wcf, F, c, A, m, na, z)
        if not ct.on:
            break
        na2 = _update_active(k, b, E, ct, z, c, isair, A)
        if na2 < 0:
            break
        na = na2
    return na


@numba.njit(cache=True, nogil=True, inline="always")
def _actuator_rows(k, b, g, act, law, Kk, aw, m):  # pragma: no cover - compiled
    """The new level's force rows: at a sample instant without delay the commands of the new state,
    ``(I + (1 - a) K W) F = a F_k - (1 - a)(K P + H r)``; otherwise the held commands through the lag
    (known forces: zero rows and the forces)."""
    Ku, held, Fold, off, fixed = aw
    a_ = act.a
    if law:
        _gain_rows(g, k + 1, b, Ku)
        for a in range(m):
            for j in range(Ku.shape[1]):
                Kk[a, j] = (1.0 - a_) * Ku[a, j]
            off[a] = a_ * Fold[a]
    else:
        Kk[:, :] = 0.0
        for a in range(m):
            off[a] = a_ * Fold[a] + (1.0 - a_) * held[a]
    for a in range(m):
        fixed[a] = False


@numba.njit(cache=True, nogil=True, inline="always")
def _hold_limited(F, act, flim, Kk, aw, m):  # pragma: no cover - compiled
    """Forces newly beyond their rate or size limit held there (zero rows, the limited force); returns
    whether there was one."""
    Ku, held, Fold, off, fixed = aw
    new = False
    for a in range(m):
        if not fixed[a]:
            Fa, ca = _limit_rate(F[a], Fold[a], act.rate, flim)
            if ca:
                fixed[a] = True
                new = True
                off[a] = Fa
                for j in range(Kk.shape[1]):
                    Kk[a, j] = 0.0
    return new


@numba.njit(cache=True, nogil=True, inline="always")
def _actuated_level(k, b, st, ct, g, act, E, P, z, F, c, ws, aw, m):  # pragma: no cover - compiled
    """The new level through the actuators (``aw``: unscaled gains, held commands, old forces, offsets, held
    forces); returns whether a force was rate- or size-limited."""
    Waf, Wcf, Kk, S, rhs, A, isair, fP = ws
    Ku, held, Fold, off, fixed = aw
    nw = ct.W.size
    nit = 2 * nw + 4
    for a in range(m):
        Fold[a] = F[a]
    na = _airborne_at_prediction(k, b, E, ct, P, isair, A, fP, m)
    _full_columns(st, k, Waf, Wcf)
    law = act.sample[k + 1] and act.delay == 0
    _actuator_rows(k, b, g, act, law, Kk, aw, m)
    clipped = False
    for rnd in range(m + 1):  # limited forces are held (their rows fixed) and the others re-solved
        na = _solve_with(k, b, E, ct, Kk, off, m, P, Waf, Wcf, A, na, fP, S, rhs, F, c, z, isair, nit)
        if law and rnd == 0:  # the command the new state asks for, held from now on
            if act.a == 0.0:
                for a in range(m):
                    held[a] = F[a]
            else:
                _commands(Ku, k + 1, b, E, z, held)
        if not _hold_limited(F, act, g.limit, Kk, aw, m):
            break
        clipped = True
    for j in range(nw):
        isair[j] = c[j] < 0.0
    return clipped


@numba.njit(cache=True, nogil=True)
def run_actuated_cases(st, oy, ct, g, act, rec, E, acc):  # pragma: no cover - compiled
    """Step every case of ``E`` under its feedback through one actuator per input (lift-off allowed).

    Parameters
    ----------
    st : compressed.CSteps
    oy : compressed.COutputs
    ct : compressed.CContact
    g : general.GGains
        Active; its ``table`` holds exactly the cases of ``E``.
    act : actuator.Act
        Lag factor, rate limit per step, sample instants and delay (the same for every actuator).
    rec : general.GRecord
    E : ndarray (nt, 2 n_w, B)
    acc : general.GAccumulators
        Written (``sat``: steps at which a force was rate- or size-limited).

    Returns
    -------
    None
    """
    nt, ne, B = E.shape
    nw = ne // 2
    nz = st.s0.shape[0]
    m = st.m
    x = np.zeros(nz + 2 * ne + m + 1)
    z = x[:nz]
    P = np.zeros(nz)
    y = np.zeros(oy.ny)
    F = np.zeros(max(m, 1))
    c = np.zeros(max(nw, 1))
    ws = _workspace_jit(nz, nw, m)
    aw = (np.zeros((max(m, 1), nz + nw)), np.zeros(max(m, 1)), np.zeros(max(m, 1)), np.zeros(max(m, 1)),
          np.zeros(max(m, 1), dtype=np.bool_))
    pending = np.zeros(max(m, 1))
    k_off = _first_off(rec.win)
    q = _stats_jit(oy.ny, nw)
    for b in range(B):
        c[:] = 0.0
        ws[6][:] = False
        # the crossing starts in equilibrium with the controller running: commands, held commands and
        # forces all u_0
        _start_case(st, g, E, b, x, F, ws[2], m, -1.0)
        held = aw[1]
        lim0 = False
        for a in range(m):
            held[a] = F[a]
            pending[a] = F[a]
            Fa, ca = _limit_rate(F[a], F[a], act.rate, g.limit)
            F[a] = Fa
            lim0 = lim0 or ca
        if lim0:
            acc.sat[b] += 1
        _reset(q)
        for k in range(nt):
            _load_level(k, E, b, F, x, nz, m)
            _outputs(k, oy, x, c, y, rec, acc, ct.W, b)
            _accumulate(k, k_off, y, c, rec, q)
            if k == nt - 1:
                break
            _predict(k, st, x, c, P)
            delayed = act.sample[k + 1] and act.delay == 1
            if delayed:
                for a in range(m):
                    held[a] = pending[a]
            if _actuated_level(k, b, st, ct, g, act, E, P, z, F, c, ws, aw, m):
                acc.sat[b] += 1
            if delayed:  # the commands read now are applied at the next sample
                _gain_rows(g, k + 1, b, aw[0])
                _commands(aw[0], k + 1, b, E, z, pending)
        if k_off == nt:
            _copy_window(q)
        _write_case(q, acc, b)
