"""The time loop of linear feedback through a real actuator on a one-wheel vehicle (docs/model.md §20).

The trapezoidal step of :mod:`vbikit.simulate.kernels`, with the force no
longer the law's command itself: the command ``u = -(K z + h r)`` is taken at
the sample instants and held (zero-order hold), applied at once (``delay = 0``)
or one sample later (``delay = 1``), followed by the force through a
first-order lag sampled exactly over each step,
``F_{k+1} = a F_k + (1 - a) u`` with ``a = exp(-dt / tau)`` (``a = 0`` without
lag), then limited in rate (``|F_{k+1} - F_k| <= R dt``) and size. At a
sample instant without delay the command depends on the new state, which
depends on the force: ``F_{k+1} = (a F_k - (1 - a)(K P + h r)) / (1 + (1 - a) K w)``,
exact (with no lag and a sample at every step this is the ideal actuator of
:func:`vbikit.simulate.kernels.run_cases`, to rounding).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .kernels import case_finish, case_predict, case_state0, case_y

__all__ = ["Act", "run_actuated"]


class Act(NamedTuple):
    """The actuator in the kernel's layout.

    Attributes
    ----------
    a : float
        Lag factor per step ``exp(-dt / tau)`` (0: no lag).
    rate : float
        Largest force change per step, N (< 0: none).
    sample : ndarray (nt,) of bool
        The sample instants.
    delay : int
        0 or 1 sample.
    """

    a: float
    rate: float
    sample: np.ndarray
    delay: int


@numba.njit(cache=True, nogil=True, inline="always")
def _command(g, k, b, z, r):  # pragma: no cover - compiled
    """``-(K(x_k) z + h(x_k) r)`` of case ``b`` (gains on the 4-point stencil) and ``K(x_k) . w``-ready rows."""
    nz = z.size
    u = 0.0
    for m in range(4):
        am = g.wts[k, m]
        if am == 0.0:
            continue
        im = g.idx[k, m]
        acc = g.table[im, nz, b] * r
        for j in range(nz):
            acc += g.table[im, j, b] * z[j]
        u += am * acc
    return -u


@numba.njit(cache=True, nogil=True, inline="always")
def _limit(Fn, F, rate, flim):  # pragma: no cover - compiled
    """Rate (``|Fn - F| <= rate``, N per step; <= 0: none) and force limits; returns the force and whether it was
    clipped (every actuator model's: the one-wheel kernels and the one loop's)."""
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
def _new_force(g, a, now, k, b, P, wf, r, F, held):  # pragma: no cover - compiled
    """The unlimited force of step ``k + 1`` (lag factor ``a``) and the command held from then on: through the
    lag from the held command, or, at a sample instant without delay (``now``), from the command of the new
    state itself (exact with the column ``w``)."""
    if now:
        uP = _command(g, k + 1, b, P, r)
        Kw = -_command(g, k + 1, b, wf, 0.0)
        Fn = (a * F + (1.0 - a) * uP) / (1.0 + (1.0 - a) * Kw)
        return Fn, (Fn if a == 0.0 else uP - Kw * Fn)  # the force and the command it follows
    return a * F + (1.0 - a) * held, held


@numba.njit(cache=True, nogil=True)
def run_actuated(st, oy, cy, g, act, rec, E, acc):  # pragma: no cover - compiled
    """Step every case of ``E`` under its feedback through the actuator ``act`` (statistics in the loop).

    Parameters
    ----------
    st : kernels.Steps
    oy : kernels.OutputRows
    cy : kernels.Columns
        The non-zero columns of ``oy.C``.
    g : kernels.Gains
        Its ``table`` holds exactly the cases of ``E``.
    act : Act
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
    s0 = st.s0
    nt, _, B = E.shape
    nz = st.T.shape[2]
    z = np.zeros(nz)
    P = np.zeros(nz)
    wf = np.zeros(nz)
    Y = np.empty((oy.C.shape[1], nt))
    for b in range(B):
        case_state0(s0, E, b, z)
        # the crossing starts in equilibrium with the controller already running: command, held command
        # and force all u_0
        u0 = _command(g, 0, b, z, E[0, 0, b])
        held = u0     # the command being applied
        pending = u0  # the command read at the last sample (delay 1)
        F, c0 = _limit(u0, u0, act.rate, g.limit)
        if c0:
            acc.sat[b] += 1
        for k in range(nt):
            e0, e1 = E[k, 0, b], E[k, 1, b]
            case_y(oy, cy, k, e0, e1, F, z, Y)
            if k == nt - 1:
                break
            n0, n1 = E[k + 1, 0, b], E[k + 1, 1, b]
            case_predict(st, k, e0, e1, n0, n1, F, z, P, wf)
            if act.sample[k + 1] and act.delay == 1:
                held = pending
            Fu, held = _new_force(g, act.a, act.sample[k + 1] and act.delay == 0, k, b, P, wf, n0, F, held)
            Fn, clipped = _limit(Fu, F, act.rate, g.limit)
            if clipped:
                acc.sat[b] += 1
            F = Fn
            for i in range(nz):
                z[i] = P[i] + wf[i] * F
            if act.sample[k + 1] and act.delay == 1:  # the command read now is applied at the next sample
                pending = _command(g, k + 1, b, z, n0)
        case_finish(Y, rec, acc, b)
