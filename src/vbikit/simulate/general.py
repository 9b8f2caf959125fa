"""The general step's bundles and its new-level solve, shared by the compiled kernels of general plans.

The one loop (:mod:`vbikit.simulate.loop`) and the lane kernels (:mod:`vbikit.simulate.compressed`,
:mod:`vbikit.simulate.lanes_feedback`) take the gains, the record and the accumulators defined here
(:class:`GGains`, :class:`GRecord`, :class:`GAccumulators`), and the loop solves its new level with
:func:`_solve_new_level` (:func:`_solve_small`). There is no time loop here: the former dense kernel of
this step, their reference, is the tests' (tests/dense_reference.py, on the expanded maps).

The step is the trapezoidal rule of :mod:`vbikit.simulate.kernels` (the module
docstring of :mod:`vbikit.simulate`), on the general coupled model of
``system.second_order``: the road input is ``e = [r_1, r_1', ..., r_nw, r_nw']``
(the road under each contact point), the actuator forces ``F`` (m) and the
lift-off corrections ``c`` (n_w) enter the step as inputs at both time levels::

    z_{k+1} = P_k + W_a F_{k+1} + W_c,k+1 c_{k+1}
    P_k     = T_k z_k + G_k [e_k; e_{k+1}] + f_k + W_a F_k + W_c,k c_k

The unknowns of the new time level are found together, exactly (docs/model.md §18):
a linear state feedback ``F = -(K z + H r)`` (one gain row per actuator) and,
with lift-off, for each airborne wheel ``a`` the correction that holds its tire
force at the static load, ``c_a = W_a - F_t,a(z_{k+1})`` (``F_t,a`` the linear
tire force), found by an active-set iteration: a wheel leaves the set when its
correction would turn positive (the tire would pull), and joins it when its
linear tire force exceeds its load (the contact force would turn tensile).
Without airborne wheels and without feedback the step is the linear one.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

__all__ = ["GGains", "GRecord", "GAccumulators"]


class GGains(NamedTuple):
    """Feedback ``F = -(K(x_c) z + H(x_c) r)`` of every case.

    Attributes
    ----------
    table : ndarray (G + 1, m, nz + n_w, B)
        Gain rows per actuator (the last ``n_w`` columns on the road elevations), cases last.
    idx, wts : ndarray (nt, 4)
        Interpolation stencil (as :class:`vbikit.simulate.kernels.Gains`).
    active : bool
    limit : float
        Force limit of every actuator, N (< 0: none).
    """

    table: np.ndarray
    idx: np.ndarray
    wts: np.ndarray
    active: bool
    limit: float


class GRecord(NamedTuple):
    """What is recorded.

    Attributes
    ----------
    win : ndarray (nt,) of bool
        Window 0 (on the bridge); window 1 is the whole record.
    store : ndarray (ny,) of int64
        Row of each output in the histories, -1 if not stored.
    p_act, p_vel : ndarray (np,) of int64
        Output rows of actuator forces and their suspension velocities (power ``sum F v``).
    n_row, t_row : ndarray (n_w,) of int64
        Output rows of each contact point's contact and tire force (-1: not computed): while
        the wheel flies they are exactly 0 and ``W_w`` (not the rounding of ``W - F_lin - c``).
    """

    win: np.ndarray
    store: np.ndarray
    p_act: np.ndarray
    p_vel: np.ndarray
    n_row: np.ndarray
    t_row: np.ndarray


class GAccumulators(NamedTuple):
    """What the general kernel writes (cases of one chunk).

    Attributes
    ----------
    hist : ndarray (ns, B, nt)
    s_sum, s_sq, s_min, s_max : ndarray (2, ny, B)
    s_neg : ndarray (2, ny, B) of int64
    s_pow : ndarray (2, 2, B)
    sat : ndarray (B,) of int64
        Steps at which an actuator force was clipped.
    air : ndarray (2, n_w, B) of int64
        Samples at which each contact point is airborne, per window.
    """

    hist: np.ndarray
    s_sum: np.ndarray
    s_sq: np.ndarray
    s_min: np.ndarray
    s_max: np.ndarray
    s_neg: np.ndarray
    s_pow: np.ndarray
    sat: np.ndarray
    air: np.ndarray


@numba.njit(cache=True, nogil=True)
def _solve_small(S, rhs, n):  # pragma: no cover - compiled
    """Solve the leading ``n x n`` block of ``S`` against ``rhs`` in place (partial pivoting)."""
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


@numba.njit(cache=True, nogil=True, inline="always")
def _solve_new_level(S, rhs, m, na, A, flim, F, c, S2, r2):  # pragma: no cover - compiled
    """Solve for ``F`` (clipped to the limit; the corrections re-solved with clipped forces) and ``c_A``
    (``S2``, ``r2``: scratch of the shapes of ``S`` and ``rhs``, so that a step allocates nothing)."""
    nu = m + na
    clipped = False
    c[:] = 0.0
    if nu == 0:
        return clipped
    for i in range(nu):
        r2[i] = rhs[i]
        for j in range(nu):
            S2[i, j] = S[i, j]
    _solve_small(S2, r2, nu)
    for a in range(m):
        Fa = r2[a]
        if flim > 0.0 and abs(Fa) > flim:
            Fa = flim if Fa > 0.0 else -flim
            clipped = True
        F[a] = Fa
    if clipped and na > 0:  # forces held at their limits: the corrections alone
        S3 = S[m:nu, m:nu].copy()
        r3 = rhs[m:nu].copy()
        for l1 in range(na):
            for a in range(m):
                r3[l1] -= S[m + l1, a] * F[a]
        _solve_small(S3, r3, na)
        for l1 in range(na):
            r2[m + l1] = r3[l1]
    for l1 in range(na):
        c[A[l1]] = r2[m + l1]
    return clipped
