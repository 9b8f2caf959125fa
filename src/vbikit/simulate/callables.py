"""A controller given as a Python function on a general plan: the plant's step of the one loop, in numpy.

A Python function ``F = fn(z, x_c, r)`` cannot run inside the compiled loop, so its crossings take this
loop over time (numpy over the batch of cases, much slower than a law given as data). The step is the
loop's (docs/model.md §18): the compressed velocity rows of step ``k`` over the extended vector
``x = [z | e_k | F_k | 1 | e_{k+1}]`` predict ``P``, and the new level is ``z_{k+1} = P + W_a F_{k+1}``
with ``W_a`` the actuator columns. The force at the new level, implicit in the trapezoidal rule, is
found as in the one-wheel Python loop (:func:`vbikit.simulate._simulate_callable`): one predictor
(``F_{k+1} = F_k``) and one corrector evaluation of ``fn``, so a linear law agrees with its exact
implicit treatment (a ``system.Feedback``) to O(dt^2). No lift-off: its unilateral tires need the
loop's implicit solve.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .compressed import COutputs, CSteps, Rows
from .plan import _entries

__all__ = ["run_python_law"]


def _dense(rows: Rows, q: np.ndarray, ncols: int) -> np.ndarray:
    """Rows ``q`` of compressed ``rows`` as a dense (q.size, ncols) matrix."""
    ptr, idx, val = _entries(rows, q)
    out = np.zeros((q.size, ncols))
    out[np.repeat(np.arange(q.size), np.diff(ptr)), idx] = val
    return out


def run_python_law(st: CSteps, oy: COutputs, E: np.ndarray, x_c: np.ndarray, fn) -> np.ndarray:
    """The crossings of the batch ``E`` under the Python controller ``fn``; returns the outputs.

    Parameters
    ----------
    st : compressed.CSteps
        The plan's distinct steps (no lift-off).
    oy : compressed.COutputs
        The rows of the outputs computed.
    E : ndarray (nt, 2 n_w, B)
        Road elevation (m) and slope under each contact point.
    x_c : ndarray (nt,)
        Position of the first contact point at every step, m.
    fn : callable
        ``F = fn(z, x_c, r)``: ``z`` (B, nz) the coupled states, ``x_c`` (float) m, ``r`` the road elevation
        under each contact point, m ((B,) for one contact point, else (B, n_w)); returns the actuator forces,
        N ((B,) for one actuator, else (B, m)).

    Returns
    -------
    ndarray (ny, B, nt)
        The outputs at every step.
    """
    nt, ne, B = E.shape
    nw = ne // 2
    nz, n, m = st.s0.shape[0], st.n, st.m
    nx = nz + 2 * ne + m + 1
    ny = oy.ny

    def force(z, k):
        r = E[k, 0::2, :].T
        F = np.asarray(fn(z.T, float(x_c[k]), r[:, 0] if nw == 1 else r), dtype=float)
        want = (B,) if m == 1 else (B, m)
        if m == 1 and F.shape == (B, 1):
            F = F[:, 0]
        if F.shape != want or not np.all(np.isfinite(F)):
            raise ParameterError(f"the controller must return {B} x {m} finite actuator forces (N), shape "
                                 f"{want}; got shape {F.shape}{'' if np.all(np.isfinite(F)) else ' with NaN or inf'}")
        return F.reshape(B, m).T  # (m, B)

    vel = np.arange(n)
    acts = np.arange(m)
    outs = np.arange(ny)
    z = st.s0 @ E[0, 0::2, :]  # static equilibrium on the road under every contact point
    F = force(z, 0)
    x = np.zeros((nx, B))
    x[nz + ne + m] = 1.0
    Y = np.empty((ny, B, nt))
    for k in range(nt):
        x[:nz] = z
        x[nz:nz + ne] = E[k]
        x[nz + ne:nz + ne + m] = F
        x[nz + ne + m + 1:] = E[k + 1] if k + 1 < nt else 0.0
        Y[:, :, k] = _dense(oy.rows, k * ny + outs, nx) @ x
        if k == nt - 1:
            break
        r = st.row[k]
        Pv = _dense(st.rows, r * n + vel, nx) @ x
        P = np.concatenate([z[:n] + st.h2 * (z[n:] + Pv), Pv])
        Wv = _dense(st.wa, r * m + acts, n).T  # (n, m): the velocity rows each actuator touches
        W = np.concatenate([st.h2 * Wv, Wv])
        Fn = force(P + W @ F, k + 1)
        Fn = force(P + W @ Fn, k + 1)
        z = P + W @ Fn
        F = Fn
    return Y
