"""Controllers of the active ISD suspension (MODEL.md, "Controller: LQR on the coupled state").

The controller returns the actuator force ``F_a`` (N, +F_a on ``m_s``, -F_a on
``m_u``) for a whole batch of cases as linear feedback on the coupled state
``z``, the contact position ``x_c`` and the road elevation under the wheel
``r_c``::

    F_a = -(K(x_c) z + h(x_c) r_c)

which is what :class:`vbikit.simulate.Feedback` carries into the time loop.

LQR design (MODEL.md): outputs ``Y = [u_s'', u_s - u_u, delta] = E zeta + f F_a``,
cost ``J = lim 1/T int Y^T Q_0 Y + r F_a^2 dt`` with ``Q_0 = diag(theta)``, so
``Q = E^T Q_0 E``, ``R = f^T Q_0 f + r``, ``N = E^T Q_0 f`` and
``K = R^-1 (b^T P + N^T)`` from the algebraic Riccati equation. Two readings:

- ``road-aware`` (default): ``zeta = [z, r_c]`` with ``r_c' = -2 pi n_min v r_c + noise``;
- ``road-blind``: ``zeta = z`` (the road is an unmodelled disturbance, ``h = 0``).

Two design models: ``coupled`` (the bridge modes at ``x_c`` included) and
``vehicle`` (the vehicle on a rigid deck; zero gain on bridge states). Two
schedules: ``frozen`` (gains designed on a grid of contact positions and
interpolated, the paper's time-freezing) and ``constant`` (one design, at
midspan by default).

Only ``theta_2/theta_1`` and ``theta_3/theta_1`` matter (``R`` scales with
``theta_1``): designs are computed with ``theta / theta_1``, so scaling all
weights together gives bit-identical gains.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .errors import ParameterError, RiccatiError
from .system import CoupledSystem, Feedback, output_map, state_space

__all__ = [
    "Passive",
    "LQR",
    "care",
    "CareSolution",
    "design_model",
    "design_gains",
    "decoupled_modes",
    "DesignModel",
    "READINGS",
    "DESIGNS",
    "SCHEDULES",
    "DEFAULT_GRID",
]

READINGS = ("road-aware", "road-blind")
DESIGNS = ("coupled", "vehicle")
SCHEDULES = ("frozen", "constant")
#: Default number of on-span grid positions of the frozen schedule. Measured on the paper's case
#: (class C, 20 m/s) against a design at every 4th time step, worst RMS output, with the gains
#: interpolated by piecewise-cubic Lagrange: G = 9: 1.8e-3, 13: 7.9e-4, 17: 2.9e-4, 33: 2.1e-5
#: (paper weights, road-aware: the hardest of four cases); the constant schedule differs by up to 6.5e-2.
DEFAULT_GRID = 17
#: Tolerance on the relative Riccati residual.
RESIDUAL_TOL = 1e-8
_COST_OUTPUTS = ("body_acceleration", "suspension_travel", "tire_deflection")


# ---------------------------------------------------------------------------- Riccati

@dataclass(frozen=True, eq=False)
class CareSolution:
    """Solution of a batch of continuous algebraic Riccati equations.

    Attributes
    ----------
    P : ndarray (B, n, n)
        Stabilising solutions.
    K : ndarray (B, n)
        Optimal gains ``K = R^-1 (b^T P + N^T)`` (single input).
    residual : ndarray (B,)
        Relative residual ``||A^T P + P A - (P b + N) R^-1 (b^T P + N^T) + Q|| / scale``.
    max_real : ndarray (B,)
        Largest real part of the closed-loop eigenvalues ``eig(A - b K)``, 1/s (< 0).
    """

    P: np.ndarray
    K: np.ndarray
    residual: np.ndarray
    max_real: np.ndarray
    ok: np.ndarray | None = None


def _residual(A, b, Q, R, N, P):
    S = P @ b[..., None] + N[..., None]  # (B, n, 1)
    T1 = np.swapaxes(A, -1, -2) @ P
    Res = T1 + np.swapaxes(T1, -1, -2) - (S @ np.swapaxes(S, -1, -2)) / R[:, None, None] + Q
    scale = (np.linalg.norm(Q, axis=(1, 2)) + 2 * np.linalg.norm(T1, axis=(1, 2))
             + np.linalg.norm(S[..., 0], axis=1) ** 2 / R)
    return np.linalg.norm(Res, axis=(1, 2)) / np.where(scale > 0, scale, 1.0)


def _symplectic_scaling(H, sweeps: int = 8) -> np.ndarray:
    """Diagonal scaling ``D`` (B, n) with ``diag(D, 1/D)`` balancing each Hamiltonian ``H`` (B, 2n, 2n).

    A batched, per-element version of LAPACK's balancing (``dgebal`` without
    permutations: powers of two equalising the 1-norms of each row and column,
    Jacobi sweeps), then made symplectic as ``scipy.linalg.solve_continuous_are``
    does: ``D_i = 2^round((s_i - s_{n+i}) / 2)``. Each element's scaling depends
    on that element only.
    """
    Bn, m = H.shape[0], H.shape[1]
    n = m // 2
    Ha = np.abs(H)
    idx = np.arange(m)
    Ha[:, idx, idx] = 0.0
    logs = np.zeros((Bn, m))
    HaT = np.swapaxes(Ha, 1, 2)
    for _ in range(sweeps):
        sc = np.exp2(logs)
        # 1-norms of the columns and rows of S^-1 |H| S, S = diag(sc), as matrix-vector products
        c = sc * np.einsum("bij,bj->bi", HaT, 1.0 / sc)
        r = np.einsum("bij,bj->bi", Ha, sc) / sc
        ok = (c > 0) & (r > 0)
        step = np.where(ok, np.round(0.5 * np.log2(np.where(ok, r, 1.0) / np.where(ok, c, 1.0))), 0.0)
        if not np.any(step):
            break
        logs += step
    # balanced = S^-1 H S with S = diag(2^logs) ~ diag(D, 1/D) up to a scalar: D_i^2 = S_i / S_{n+i}
    return np.exp2(np.round((logs[:, :n] - logs[:, n:]) / 2))


def care(A, b, Q, R, N=None, labels=None, workers: int = 2, on_failure: str = "raise") -> CareSolution:
    """Solve ``A^T P + P A - (P b + N) R^-1 (b^T P + N^T) + Q = 0`` for a batch, single input.

    The one Riccati routine of vbikit. The cross term is removed
    (``A_bar = A - b R^-1 N^T``, ``Q_bar = Q - N R^-1 N^T``), the Hamiltonian
    ``[[A_bar, -b b^T / R], [-Q_bar, -A_bar^T]]`` is balanced by a symplectic
    diagonal scaling (one per batch, from ``scipy.linalg.matrix_balance``), and
    the stable invariant subspace is taken from a batched eigendecomposition
    (numpy, threads over the batch). Each solution is symmetrised, its relative
    residual checked against ``RESIDUAL_TOL`` and the closed loop checked for
    stability; an element that fails is re-solved with
    ``scipy.linalg.solve_continuous_are``, and if that fails too a
    :class:`RiccatiError` names it (``labels[i]`` describes element ``i``).

    Parameters
    ----------
    A : ndarray (B, n, n) or (n, n)
    b : ndarray (B, n) or (n,)
        Input vector (one actuator).
    Q : ndarray (B, n, n) or (n, n)
        State weight, symmetric positive semi-definite.
    R : ndarray (B,) or float
        Input weight, > 0.
    N : ndarray (B, n) or (n,), optional
        Cross weight.
    labels : sequence of str or callable, optional
        What each batch element is (weights, position), for error messages
        (``labels[i]`` or ``labels(i)``).
    on_failure : {"raise", "flag"}
        ``"flag"`` returns failed elements with ``ok[i] = False`` and zero gain
        instead of raising (a swarm of candidate weights needs this).

    Returns
    -------
    CareSolution
    """
    A = np.asarray(A, dtype=float)
    if A.ndim == 2:
        A = A[None]
    Bn, n = A.shape[0], A.shape[1]
    b = np.broadcast_to(np.asarray(b, dtype=float), (Bn, n))
    Q = np.broadcast_to(np.asarray(Q, dtype=float), (Bn, n, n))
    Q = 0.5 * (Q + np.swapaxes(Q, -1, -2))
    R = np.broadcast_to(np.asarray(R, dtype=float), (Bn,))
    N = np.zeros((Bn, n)) if N is None else np.broadcast_to(np.asarray(N, dtype=float), (Bn, n))
    if on_failure not in ("raise", "flag"):
        raise ParameterError(f"on_failure = {on_failure!r} must be 'raise' or 'flag'")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(Q)) and np.all(np.isfinite(R)) and np.all(np.isfinite(N))):
        raise RiccatiError("Riccati data contain NaN or infinite values")
    if np.any(R <= 0):
        raise RiccatiError("Riccati input weight R must be > 0")
    Ab = A - b[:, :, None] * (N / R[:, None])[:, None, :]
    Qb = Q - N[:, :, None] * N[:, None, :] / R[:, None, None]
    Qb = 0.5 * (Qb + np.swapaxes(Qb, -1, -2))
    G = b[:, :, None] * b[:, None, :] / R[:, None, None]
    H = np.empty((Bn, 2 * n, 2 * n))
    H[:, :n, :n] = Ab
    H[:, :n, n:] = -G
    H[:, n:, :n] = -Qb
    H[:, n:, n:] = -np.swapaxes(Ab, -1, -2)
    # symplectic scaling diag(D, 1/D) of each element (as scipy's solve_continuous_are does), so
    # an element's solution does not depend on the rest of the batch
    D = _symplectic_scaling(H)
    Di = 1.0 / D
    Ht = np.empty_like(H)
    Ht[:, :n, :n] = Ab * Di[:, :, None] * D[:, None, :]
    Ht[:, :n, n:] = -G * Di[:, :, None] * Di[:, None, :]
    Ht[:, n:, :n] = -Qb * D[:, :, None] * D[:, None, :]
    Ht[:, n:, n:] = -np.swapaxes(Ab, -1, -2) * D[:, :, None] * Di[:, None, :]

    def solve_chunk(sl):
        lam, V = np.linalg.eig(Ht[sl])
        order = np.argsort(lam.real, axis=1)[:, :n]
        lam_s = np.take_along_axis(lam, order, axis=1)
        U = np.take_along_axis(V, order[:, None, :], axis=2)
        U1 = U[:, :n, :]
        U2 = U[:, n:, :]
        with np.errstate(all="ignore"):
            try:
                Pt = np.linalg.solve(np.swapaxes(U1, -1, -2), np.swapaxes(U2, -1, -2))
            except np.linalg.LinAlgError:  # some element singular: solve one by one, NaN where singular
                Pt = np.full(U2.shape, np.nan, dtype=U2.dtype)
                for j in range(U1.shape[0]):
                    try:
                        Pt[j] = np.linalg.solve(U1[j].T, U2[j].T)
                    except np.linalg.LinAlgError:
                        pass
        Pt = np.swapaxes(Pt, -1, -2).real
        nneg = np.sum(lam.real < 0, axis=1)
        return Pt, lam_s, nneg

    step = max(1, math.ceil(Bn / max(1, workers)))
    chunks = [slice(i, min(i + step, Bn)) for i in range(0, Bn, step)]
    if len(chunks) > 1 and workers > 1:
        with ThreadPoolExecutor(max_workers=workers) as ex:
            parts = list(ex.map(solve_chunk, chunks))
    else:
        parts = [solve_chunk(c) for c in chunks]
    Pt = np.concatenate([p[0] for p in parts])
    lam_cl = np.concatenate([p[1] for p in parts])
    nneg = np.concatenate([p[2] for p in parts])
    P = Pt * (Di[:, :, None] * Di[:, None, :])  # back from the scaled coordinates
    P = 0.5 * (P + np.swapaxes(P, -1, -2))
    K = (np.einsum("bij,bi->bj", P, b) + N) / R[:, None]
    res = _residual(A, b, Q, R, N, P)
    # the stable eigenvalues of the Hamiltonian are those of A - b K once the residual is small
    max_real = lam_cl.real.max(axis=1)
    with np.errstate(all="ignore"):
        bad = ~((res < RESIDUAL_TOL) & (max_real < 0) & (nneg == n) & np.all(np.isfinite(P), axis=(1, 2)))
    ok = np.ones(Bn, dtype=bool)
    for i in np.flatnonzero(bad):
        what = (labels(i) if callable(labels) else labels[i]) if labels is not None else f"batch element {i}"
        try:
            Pi = sla.solve_continuous_are(A[i], b[i][:, None], Q[i], np.array([[R[i]]]), s=N[i][:, None])
            Pi = 0.5 * (Pi + Pi.T)
            Ki = (Pi @ b[i] + N[i]) / R[i]
            ri = _residual(A[i:i + 1], b[i:i + 1], Q[i:i + 1], R[i:i + 1], N[i:i + 1], Pi[None])[0]
            mi = np.linalg.eigvals(A[i] - np.outer(b[i], Ki)).real.max()
            msg = (f"Riccati equation for {what} has no acceptable stabilising solution "
                   f"(relative residual {ri:.1e}, largest closed-loop real part {mi:.3g} 1/s)")
            good = bool(ri < RESIDUAL_TOL and mi < 0)
        except (np.linalg.LinAlgError, ValueError) as e:
            msg, good = f"no stabilising Riccati solution for {what}: {e}", False
        if not good:
            if on_failure == "raise":
                raise RiccatiError(msg)
            ok[i] = False
            P[i], K[i] = 0.0, 0.0
            continue
        P[i], K[i], res[i], max_real[i] = Pi, Ki, ri, mi
    return CareSolution(P=P, K=K, residual=res, max_real=max_real, ok=ok)


# ---------------------------------------------------------------------------- design model

@dataclass(frozen=True, eq=False)
class DesignModel:
    """LQR design data at ``G`` positions: ``zeta' = A zeta + b F_a``, ``Y = E zeta + f F_a``.

    ``zeta`` is the coupled state ``z`` (``design="coupled"``) or the vehicle
    states only (``design="vehicle"``), followed by ``r_c`` for the road-aware
    reading. ``index`` maps design states to positions in ``z`` (``-1`` for ``r_c``).
    ``Gw`` is the input of the road noise (road-aware reading), for expected-cost analysis.
    """

    A: np.ndarray   # (G, m, m)
    b: np.ndarray   # (m,)
    E: np.ndarray   # (G, 3, m)
    f: np.ndarray   # (3,)
    Gw: np.ndarray  # (G, m)
    index: np.ndarray
    x_c: np.ndarray


def decoupled_modes(system: CoupledSystem, x_c) -> np.ndarray:
    """Bridge modes the vehicle cannot act on at ``x_c`` and that nothing damps, (G, N) bool.

    With ``phi_i(x_c) = 0`` (a support of an ideal bridge, or a node of the mode)
    every coupling of mode ``i`` to the vehicle vanishes; if the mode has no
    damping (zero row of ``C^b``) it is an undamped uncontrollable mode, for
    which the Riccati equation has no stabilising solution. The design drops
    such modes at such positions (zero gain on them): the wheel sees a rigid
    deck as far as they are concerned.
    """
    from .system import mode_shapes_at

    x_c = np.atleast_1d(np.asarray(x_c, dtype=float))
    L = system.length
    phi, _ = mode_shapes_at(system, x_c)
    scale = np.abs(system.modes.phi(np.linspace(0.0, L, 401))).max(axis=1)  # (N,)
    undamped = ~np.any(system.C_b != 0.0, axis=1)
    return (np.abs(phi) <= 1e-10 * scale[None, :]) & undamped[None, :]


def design_model(system: CoupledSystem, x_c, reading: str = "road-aware", design: str = "coupled",
                 n_min: float = 0.011, keep=None) -> DesignModel:
    """The LQR design model at contact positions ``x_c`` (m) (MODEL.md controller section).

    ``keep`` (N,) bool selects the bridge modes of a coupled design (default
    all); the vehicle design keeps none.
    """
    if reading not in READINGS:
        raise ParameterError(f"controller.reading = {reading!r} must be one of {', '.join(READINGS)}")
    if design not in DESIGNS:
        raise ParameterError(f"controller.design = {design!r} must be one of {', '.join(DESIGNS)}")
    if system.vehicle.suspension is None or not np.any(system.vehicle.actuator):
        raise ParameterError("LQR needs a vehicle with a suspension actuator (vehicle.model = 'quarter-car')")
    x_c = np.atleast_1d(np.asarray(x_c, dtype=float))
    if design == "vehicle":
        x_c = np.full(x_c.shape, -1.0)  # the rigid road: the bridge does not couple
    ss = state_space(system, x_c)
    om = output_map(system, x_c, ss=ss)
    rows = [om.index(k) for k in _COST_OUTPUTS]
    N, n = system.n_modes, system.n_dof
    if design == "vehicle":
        keep = np.zeros(N, dtype=bool)
    keep = np.ones(N, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    q = np.r_[np.flatnonzero(keep), np.arange(N, n)]
    idx = np.r_[q, n + q]
    A = ss.A[:, idx][:, :, idx]
    E = om.C[:, rows][:, :, idx]
    b = ss.b[idx]
    f = om.d_a[rows]
    Gn, m = A.shape[0], A.shape[1]
    if reading == "road-aware":
        v = system.speed
        a = 2 * math.pi * n_min * v
        Aa = np.zeros((Gn, m + 1, m + 1))
        Aa[:, :m, :m] = A
        Aa[:, :m, m] = ss.B_r[:, idx, 0] - (a / v) * ss.B_r[:, idx, 1]
        Aa[:, m, m] = -a
        Ea = np.zeros((Gn, 3, m + 1))
        Ea[:, :, :m] = E
        Ea[:, :, m] = om.D_r[:, rows, 0] - (a / v) * om.D_r[:, rows, 1]
        Gw = np.zeros((Gn, m + 1))
        Gw[:, :m] = ss.B_r[:, idx, 1] / v
        Gw[:, m] = 1.0
        return DesignModel(A=Aa, b=np.r_[b, 0.0], E=Ea, f=f, Gw=Gw, index=np.r_[idx, -1], x_c=x_c)
    return DesignModel(A=A, b=b, E=E, f=f, Gw=np.zeros((Gn, m)), index=idx, x_c=x_c)


def _check_weights(weights) -> np.ndarray:
    W = np.atleast_2d(np.asarray(weights, dtype=float))
    if W.ndim != 2 or W.shape[1] != 3:
        raise ParameterError(f"controller.weights must be three numbers (or a (B, 3) array); got shape {W.shape}")
    if not np.all(np.isfinite(W)) or np.any(W <= 0):
        raise ParameterError(f"controller.weights = {W.tolist()!r} must all be finite and > 0")
    return W


def design_gains(system: CoupledSystem, weights, x_c, reading="road-aware", design="coupled", r=0.0,
                 n_min=0.011, workers=2, on_failure="raise"):
    """LQR gains for a batch of weight vectors at contact positions ``x_c``.

    Parameters
    ----------
    weights : array (B, 3) or (3,)
        ``theta_1..3`` (body acceleration, suspension travel, tire deflection).
    x_c : array (G,)
        Design positions, m (off the span the wheel is on the rigid road).
    r : float
        Actuator-force penalty added to ``R`` (1/N^2 in units of ``theta_1``-scaled cost).

    Returns
    -------
    K : ndarray (B, G, nz)   gains on the coupled state ``z``
    h : ndarray (B, G)       gain on ``r_c`` (zero for road-blind)
    info : dict              ``residual``, ``max_real`` (B, G) and ``ok`` (B,): False where a
                             design failed (only with ``on_failure="flag"``; its gains are zero)
    """
    W = _check_weights(weights)
    if not (math.isfinite(r) and r >= 0):
        raise ParameterError(f"controller.r = {r!r} must be a finite number >= 0")
    x_c = np.atleast_1d(np.asarray(x_c, dtype=float))
    L = system.length
    off = (x_c < 0) | (x_c > L)
    Bn, Gn = W.shape[0], x_c.size
    nz = system.n_state
    K = np.zeros((Bn, Gn, nz))
    h = np.zeros((Bn, Gn))
    residual = np.zeros((Bn, Gn))
    max_real = np.zeros((Bn, Gn))
    ok = np.ones(Bn, dtype=bool)
    Wn = W / W[:, :1]  # only the ratios matter; exact scale invariance
    rn = r / W[:, 0]
    # Off the span the bridge is uncoupled: one rigid-road (vehicle) design serves every such
    # position; the vehicle design is position-independent, so it serves every position.
    if design == "vehicle":
        off = np.ones_like(off)
    jobs = []  # (columns of x_c, design model, kept bridge modes, whether one design serves all of them)
    if np.any(~off):
        on = np.flatnonzero(~off)
        drop = decoupled_modes(system, x_c[on])
        for pattern in np.unique(drop, axis=0):  # positions sharing the same set of kept modes
            sel = on[np.all(drop == pattern, axis=1)]
            if pattern.all():  # nothing of the bridge couples here: the rigid-road design
                jobs.append((sel, "vehicle", None, True))
            else:
                jobs.append((sel, design, ~pattern, False))
    if np.any(off):
        jobs.append((np.flatnonzero(off), "vehicle", None, True))
    for cols, dsg, keep, shared in jobs:
        dm = design_model(system, x_c[cols[:1]] if shared else x_c[cols], reading, dsg, n_min, keep=keep)
        Gg, m = dm.A.shape[0], dm.A.shape[1]
        # Q = E^T Q0 E, N = E^T Q0 f, R = f^T Q0 f + r for every (weight vector, position) pair
        EQ = dm.E[None, :, :, :] * Wn[:, None, :, None]  # (B, Gg, 3, m)
        Q = np.einsum("gkm,bgkn->bgmn", dm.E, EQ)
        Nc = np.einsum("bgkm,k->bgm", EQ, dm.f)
        R = np.broadcast_to(np.einsum("bk,k->b", Wn, dm.f**2)[:, None] + rn[:, None], (Bn, Gg))

        def labels(k, dm=dm, Gg=Gg, dsg=dsg):
            i, j = divmod(k, Gg)
            return f"weights {tuple(float(x) for x in W[i])} at x_c = {dm.x_c[j]:g} m ({reading}, {dsg})"

        # The road state r_c of the road-aware reading is exogenous (no input, no feedback into it):
        # the z-block of P solves the Riccati equation of z alone, and the r_c column follows from
        # the linear equation (A_cl^T - a I) p_zr = -(P_zz a_r + q_zr - K_z n_r), A_cl = A_z - b_z K_z.
        mz = m - 1 if reading == "road-aware" else m
        Az = np.broadcast_to(dm.A[None, :, :mz, :mz], (Bn, Gg, mz, mz)).reshape(-1, mz, mz)
        sol = care(Az, dm.b[:mz], Q[:, :, :mz, :mz].reshape(-1, mz, mz), R.reshape(-1),
                   Nc[:, :, :mz].reshape(-1, mz), labels=labels, workers=workers, on_failure=on_failure)
        ok &= sol.ok.reshape(Bn, Gg).all(axis=1)
        Kfull = sol.K
        if mz < m:
            a_r = np.broadcast_to(dm.A[None, :, :mz, mz], (Bn, Gg, mz)).reshape(-1, mz)
            a = -dm.A[0, mz, mz]
            q_zr = Q[:, :, :mz, mz].reshape(-1, mz)
            n_r = Nc[:, :, mz].reshape(-1)
            Kz = sol.K
            Acl = Az - dm.b[None, :mz, None] * Kz[:, None, :]
            # (stacked matmul: one BLAS call per element, so an element does not depend on its batch)
            rhs = -((sol.P @ a_r[:, :, None])[:, :, 0] + q_zr - Kz * n_r[:, None])
            with np.errstate(all="ignore"):
                p_zr = np.linalg.solve(np.swapaxes(Acl, 1, 2) - a * np.eye(mz), rhs[:, :, None])[:, :, 0]
            h_r = ((p_zr[:, None, :] @ dm.b[:mz, None])[:, 0, 0] + n_r) / R.reshape(-1)
            Kfull = np.concatenate([Kz, h_r[:, None]], axis=1)
        src = np.zeros(cols.size, dtype=int) if shared else np.arange(cols.size)  # design serving each column
        Kd = Kfull.reshape(Bn, Gg, m)[:, src]
        zi = dm.index >= 0
        K[np.ix_(np.arange(Bn), cols, dm.index[zi])] = Kd[:, :, zi]
        if reading == "road-aware":
            h[:, cols] = Kd[:, :, -1]
        residual[:, cols] = sol.residual.reshape(Bn, Gg)[:, src]
        max_real[:, cols] = sol.max_real.reshape(Bn, Gg)[:, src]
    K[~ok] = 0.0
    h[~ok] = 0.0
    return K, h, {"residual": residual, "max_real": max_real, "ok": ok}


# ---------------------------------------------------------------------------- controllers

@dataclass(frozen=True)
class Passive:
    """No actuator force (``F_a = 0``): the passive ISD suspension."""

    def feedback(self, plan) -> None:
        return None

    def describe(self) -> str:
        return "passive"


@dataclass(frozen=True, eq=False)
class LQR:
    """LQR of the active ISD suspension on the coupled vehicle-bridge state (MODEL.md).

    Parameters
    ----------
    weights : (3,) or (B, 3) array
        ``theta = (theta_1, theta_2, theta_3)`` on body acceleration (m/s^2),
        suspension travel (m) and tire deflection (m); a 2-D array designs a
        batch of controllers (one per row) simulated in one go.
    reading : {"road-aware", "road-blind"}
    design : {"coupled", "vehicle"}
    schedule : {"frozen", "constant"}
    r : float
        Actuator-force penalty (cost units of ``theta_1 (m/s^2)^2`` per N^2).
    force_limit : float, optional
        Actuator saturation, N.
    grid : int
        Number of on-span design positions of the frozen schedule.
    position : float, optional
        Design position of the constant schedule, m (default midspan).
    n_min : float
        Lowest road spatial frequency, cycle/m (the road-aware noise model).
    """

    weights: object = (1e8, 1e12, 1e14)
    reading: str = "road-aware"
    design: str = "coupled"
    schedule: str = "frozen"
    r: float = 0.0
    force_limit: float | None = None
    grid: int = DEFAULT_GRID
    position: float | None = None
    n_min: float = 0.011

    def __post_init__(self):
        _check_weights(self.weights)
        if self.reading not in READINGS:
            raise ParameterError(f"controller.reading = {self.reading!r} must be one of {', '.join(READINGS)}")
        if self.design not in DESIGNS:
            raise ParameterError(f"controller.design = {self.design!r} must be one of {', '.join(DESIGNS)}")
        if self.schedule not in SCHEDULES:
            raise ParameterError(f"controller.schedule = {self.schedule!r} must be one of {', '.join(SCHEDULES)}")
        if not (isinstance(self.r, (int, float)) and math.isfinite(self.r) and self.r >= 0):
            raise ParameterError(f"controller.r = {self.r!r} must be a finite number >= 0")
        if self.force_limit is not None and not (math.isfinite(self.force_limit) and self.force_limit > 0):
            raise ParameterError(f"controller.force_limit = {self.force_limit!r} must be a finite number > 0 (N)")
        if isinstance(self.grid, bool) or not isinstance(self.grid, (int, np.integer)) or self.grid < 2:
            raise ParameterError(f"controller grid = {self.grid!r} must be an integer >= 2 (positions on the span)")
        if not (isinstance(self.n_min, (int, float)) and math.isfinite(self.n_min) and self.n_min > 0):
            raise ParameterError(f"road n_min = {self.n_min!r} must be a finite number > 0 cycle/m (the road-aware noise model)")
        if self.position is not None and not (isinstance(self.position, (int, float)) and math.isfinite(self.position)):
            raise ParameterError(f"controller position = {self.position!r} must be a finite number (m)")

    def positions(self, plan) -> np.ndarray:
        """Design positions on the span (m): the frozen grid, the constant design point, or none (vehicle)."""
        L = plan.system.length
        if self.design == "vehicle":
            return np.array([L / 2])
        if self.schedule == "constant":
            return np.array([L / 2 if self.position is None else float(self.position)])
        return np.linspace(0.0, L, int(self.grid))

    def gains(self, plan, on_failure="raise"):
        """``(K, h, grid, info)``: gains at the span positions, then one row for the rigid road off the span.

        ``K`` is (B, G + 1, nz) and ``h`` (B, G + 1); row ``G`` is the design
        with the wheel off the span (the vehicle design: the bridge does not
        couple there). See :func:`design_gains`.
        """
        x = self.positions(plan)
        L = plan.system.length
        if self.position is not None and not (0.0 <= self.position <= L):
            raise ParameterError(f"controller position = {self.position!r} m must be on the span [0, {L:g}] m")
        K, h, info = design_gains(plan.system, self.weights, np.r_[x, -1.0], self.reading, self.design, self.r,
                                  self.n_min, on_failure=on_failure)
        return K, h, x, info

    def feedback(self, plan, on_failure="raise") -> Feedback:
        """The :class:`system.Feedback` for a plan (batch of one per weight vector)."""
        return self.feedback_with_info(plan, on_failure)[0]

    def feedback_with_info(self, plan, on_failure="raise"):
        K, h, x, info = self.gains(plan, on_failure)
        G = x.size
        fb = Feedback(K=K[:, :G], h=h[:, :G], grid=x, force_limit=self.force_limit, K_off=K[:, G], h_off=h[:, G])
        return fb, info

    def describe(self) -> str:
        w = np.atleast_2d(np.asarray(self.weights, dtype=float))
        wt = ", ".join(f"{x:.4g}" for x in w[0]) if w.shape[0] == 1 else f"{w.shape[0]} weight vectors"
        return f"LQR ({wt}; {self.reading}, {self.design}, {self.schedule})"
