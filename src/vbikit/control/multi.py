"""LQR for vehicles with several actuators (one per axle: half car, truck, fleets) on the general
coupled model (docs/model.md §9, "Several actuators").

The paper's cost generalised: ``J = int Y^T diag(w) Y + F_a^T R_a F_a dt`` with ``Y`` every body
acceleration, pitch acceleration, suspension travel and tire deflection of the vehicle
(:data:`KINDS`), ``F_a`` (m,) the actuator forces. Design states: the coupled state (kept modes
and the vehicle, ``design="coupled"``) or the vehicle's alone (``"vehicle"``), followed in the
road-aware reading by one road state per contact point, ``r_w' = -2 pi n_min v_w r_w + noise_w``.
The vehicle block is solved by :func:`care_batch` (the road states are exogenous: their gains
follow from one linear solve per contact point), from the Hamiltonian or warm-started along the
schedule from the neighbouring position; every design is checked on the full (road-augmented)
equation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, RiccatiError
from ..system import CoupledSystem, output_map, state_space, wheel_shapes
from .model import DEFAULT_N_MIN, DESIGNS, READINGS
from .riccati import RESIDUAL_TOL, _multi_residual, care_batch

__all__ = ["KINDS", "WEIGHTINGS", "MultiDesignModel", "MultiDesignGains", "cost_outputs",
           "multi_design_model", "multi_design_gains"]

#: The quantity kinds of the cost, in the order of the per-kind weights.
KINDS = ("body_acceleration", "pitch_acceleration", "suspension_travel", "tire_deflection")
#: How a weight vector is read: one weight per kind (applied to every axle), or one per cost output.
WEIGHTINGS = ("kind", "output")
#: Positions of a frozen schedule solved from the Hamiltonian: every ``COLD_STRIDE``-th (and the
#: last); the others start from the neighbouring position's solution (Newton-Kleinman).
COLD_STRIDE = 4


def _kind_of(name: str) -> int | None:
    for k, kind in enumerate(KINDS):
        if name == kind or (name.startswith(kind + "_") and name[len(kind) + 1:].isdigit()):
            return k
    return None


def cost_outputs(system: CoupledSystem) -> tuple[tuple[str, ...], np.ndarray]:
    """The outputs of the multi-input cost and the kind of each.

    Parameters
    ----------
    system : system.CoupledSystem
        The coupled model.

    Returns
    -------
    names : tuple of str
        Output names (``system.output_map``), kind by kind (:data:`KINDS`), each kind in output order.
    kinds : ndarray (ny,) of int
        Index into :data:`KINDS` of each.
    """
    names = output_map(system, [-1.0], X=np.full((1, system.vehicle.n_wheels), -1.0)).names  # off the span
    found = [(k, i, n) for i, n in enumerate(names) if (k := _kind_of(n)) is not None]
    found.sort()
    return tuple(n for _, _, n in found), np.array([k for k, _, _ in found], dtype=int)


@dataclass(frozen=True, eq=False)
class MultiDesignModel:
    """Multi-input design data at ``G`` positions (docs/model.md §9, "Several actuators").

    ``zeta' = A zeta + B F_a + A_r r``, ``Y = E zeta + E_r r + F F_a``, ``r`` the road state of each
    contact point (road-aware reading; ``r' = -a r + noise``). ``index`` maps ``zeta`` to ``z``.

    Attributes
    ----------
    A : ndarray (G, n, n)
    B : ndarray (n, m)
    A_r : ndarray (G, n, n_w)
    a : ndarray (n_w,)
        Road-state poles ``2 pi n_min v_w``, 1/s (zeros for road-blind, ``A_r`` zero).
    E : ndarray (G, ny, n)
    E_r : ndarray (G, ny, n_w)
    F : ndarray (ny, m)
    G_w : ndarray (G, n + n_w, n_w)
        Input of the road noises into ``[zeta, r]`` (road-aware), for expected-cost analysis.
    index : ndarray (n,) of int
    x_c : ndarray (G,)
    """

    A: np.ndarray
    B: np.ndarray
    A_r: np.ndarray
    a: np.ndarray
    E: np.ndarray
    E_r: np.ndarray
    F: np.ndarray
    G_w: np.ndarray
    index: np.ndarray
    x_c: np.ndarray


def _decoupled(system: CoupledSystem, x_c) -> np.ndarray:
    """Modes no contact point acts on at ``x_c`` and that nothing damps, (G, N) bool (as
    :func:`decoupled_modes` for one wheel)."""
    vm = system.vehicle
    X = x_c[:, None] + vm.offsets[None, :]
    phi, _ = wheel_shapes(system, X)  # (G, n_w, N)
    tire = np.array([w is not None for w in vm.wheels])
    phi = phi * tire[None, :, None]
    scale = np.abs(system.modes.phi(np.linspace(0.0, system.length, 401))).max(axis=1)
    undamped = ~np.any(system.C_b != 0.0, axis=1)
    return np.all(np.abs(phi) <= 1e-10 * scale[None, None, :], axis=1) & undamped[None, :]


def multi_design_model(system: CoupledSystem, x_c, reading: str = "road-aware", design: str = "coupled",
                       n_min: float = DEFAULT_N_MIN, keep=None) -> MultiDesignModel:
    """The multi-input LQR design model at front-contact positions ``x_c`` (m).

    Parameters
    ----------
    system : system.CoupledSystem
        The coupled model; its vehicle must have actuators.
    x_c : array (G,)
        Positions of the front contact point, m (the others at ``x_c + offsets``).
    reading : {"road-aware", "road-blind"}
    design : {"coupled", "vehicle"}
        ``"vehicle"``: the vehicle on the rigid road (every contact point off the span).
    n_min : float
        Lowest road spatial frequency, cycle/m (road-aware noise model).
    keep : ndarray (N,) of bool, optional
        Bridge modes kept in a coupled design (default all).

    Returns
    -------
    MultiDesignModel
    """
    if reading not in READINGS:
        raise ParameterError(f"controller.reading = {reading!r} must be one of {', '.join(READINGS)}")
    if design not in DESIGNS:
        raise ParameterError(f"controller.design = {design!r} must be one of {', '.join(DESIGNS)}")
    vm = system.vehicle
    if vm.actuators.shape[1] == 0:
        raise ParameterError("LQR needs a vehicle with suspension actuators (this vehicle has none)")
    x_c = np.atleast_1d(np.asarray(x_c, dtype=float))
    X = None
    if design == "vehicle":  # every contact point on the rigid road (whatever the vehicles' speeds)
        x_c = np.full(x_c.shape, -1.0 - max(0.0, float(vm.offsets.max())))
        X = np.full((x_c.size, vm.n_wheels), -1.0)
    elif not system.rigid_train:
        raise ParameterError("controller.design = 'coupled' places every vehicle on the bridge at once, which "
                             "vehicles at different speeds are not: use controller.design = 'vehicle'")
    ss = state_space(system, x_c, X)
    om = output_map(system, x_c, ss=ss, X=X)
    names, _ = cost_outputs(system)
    rows = [om.index(k) for k in names]
    N, n = system.n_modes, system.n_dof
    keep = np.zeros(N, dtype=bool) if design == "vehicle" else (
        np.ones(N, dtype=bool) if keep is None else np.asarray(keep, dtype=bool))
    q = np.r_[np.flatnonzero(keep), np.arange(N, n)]
    idx = np.r_[q, n + q]
    A = ss.A[:, idx][:, :, idx]
    B = ss.B[idx]
    E = om.C[:, rows][:, :, idx]
    F = om.D_a[rows]
    Gn, nd, nw = A.shape[0], idx.size, vm.n_wheels
    A_r = np.zeros((Gn, nd, nw))
    E_r = np.zeros((Gn, len(rows), nw))
    a = np.zeros(nw)
    G_w = np.zeros((Gn, nd + nw, nw))
    if reading == "road-aware":
        v = system.wheel_speeds
        a = 2 * math.pi * n_min * v
        for w in range(nw):
            A_r[:, :, w] = ss.B_r[:, idx, 2 * w] - (a[w] / v[w]) * ss.B_r[:, idx, 2 * w + 1]
            E_r[:, :, w] = om.D_r[:, rows, 2 * w] - (a[w] / v[w]) * om.D_r[:, rows, 2 * w + 1]
            G_w[:, :nd, w] = ss.B_r[:, idx, 2 * w + 1] / v[w]
            G_w[:, nd + w, w] = 1.0
    return MultiDesignModel(A=A, B=B, A_r=A_r, a=a, E=E, E_r=E_r, F=F, G_w=G_w, index=idx, x_c=x_c)


def _check_multi_weights(weights, kinds: np.ndarray, weighting: str) -> np.ndarray:
    """Weights as one row per design (B, ny) on the cost outputs."""
    if weighting not in WEIGHTINGS:
        raise ParameterError(f"controller.weighting = {weighting!r} must be one of {', '.join(WEIGHTINGS)}")
    W = np.atleast_2d(np.asarray(weights, dtype=float))
    ny = kinds.size
    has_pitch = bool(np.any(kinds == 1))
    if weighting == "kind":
        if W.ndim == 2 and W.shape[1] == 3 and not has_pitch:  # (body, travel, tire): no pitch to weigh
            W = np.insert(W, 1, 1.0, axis=1)
        if W.ndim != 2 or W.shape[1] != 4:
            raise ParameterError("controller.weights must be four numbers per design (body acceleration, pitch "
                                 "acceleration, suspension travel, tire deflection; three without a pitch "
                                 f"output), or a (B, 4) array; got shape {W.shape}")
    elif W.ndim != 2 or W.shape[1] != ny:
        raise ParameterError(f"controller.weights (weighting 'output') must have one entry per cost output "
                             f"({ny}: {', '.join(KINDS)} of each axle) per design; got shape {W.shape}")
    if not np.all(np.isfinite(W)) or np.any(W < 0):
        raise ParameterError(f"controller.weights = {W.tolist()!r} must all be finite and >= 0")
    Wy = W[:, kinds] if weighting == "kind" else W
    if np.any(Wy[:, 0] <= 0):
        raise ParameterError(f"controller.weights = {W.tolist()!r}: the (first) body-acceleration weight must be > 0")
    return Wy


def _check_actuator_weight(r, m: int) -> np.ndarray:
    """The actuator-force weight as an (m, m) symmetric positive semi-definite matrix."""
    R = np.asarray(r, dtype=float)
    if R.ndim == 0:
        R = R * np.eye(m)
    elif R.ndim == 1 and R.size == m:
        R = np.diag(R)
    if R.shape != (m, m) or not np.all(np.isfinite(R)):
        raise ParameterError(f"controller.r = {np.asarray(r).tolist()!r} must be a finite number, {m} numbers "
                             f"or an ({m}, {m}) matrix (the actuator-force weight)")
    if not np.allclose(R, R.T, rtol=1e-12, atol=0.0) or np.linalg.eigvalsh(0.5 * (R + R.T)).min() < 0:
        raise ParameterError(f"controller.r = {R.tolist()!r} must be symmetric positive semi-definite")
    return 0.5 * (R + R.T)


class MultiDesignGains(NamedTuple):
    """Multi-input LQR gains at design positions (:func:`multi_design_gains`), with their checks.

    Attributes
    ----------
    K : ndarray (B, G, m, nz)
        Gains of each actuator on the coupled state ``z``.
    h : ndarray (B, G, m, n_w)
        Gains on the road elevation under each contact point, N/m (zero for road-blind).
    residual : ndarray (B, G)
        Relative residual of the full (road-augmented) Riccati equation of each design.
    max_real : ndarray (B, G)
        Largest real part of each design's closed-loop poles (road states included), 1/s (< 0).
    ok : ndarray (B,) of bool
        False where a design of that weight vector failed (``on_failure="flag"``; gains zero).
    iterations : ndarray (B, G) of int
        Newton-Kleinman steps of each design.
    route : ndarray (B, G) of str
        How each design started: ``"warm"`` (the neighbouring position), ``"hamiltonian"``, ``"scipy"``.
    """

    K: np.ndarray
    h: np.ndarray
    residual: np.ndarray
    max_real: np.ndarray
    ok: np.ndarray
    iterations: np.ndarray
    route: np.ndarray


def _solve_model(dm: MultiDesignModel, Wy, Rn, labels, workers, on_failure, warm: bool, X0=None):
    """Designs of every (weight vector, position) pair of ``dm``; flattened as ``b * G + g``.

    ``X0`` (Bn, G, n, n): a start for every design (the same weight vector's previous solution);
    returns the solutions ``X`` too, last."""
    Bn, Gg, n, m = Wy.shape[0], dm.A.shape[0], dm.A.shape[1], dm.B.shape[1]
    nw = dm.a.size
    EW = dm.E[None] * Wy[:, None, :, None]  # (Bn, G, ny, n)
    Q = np.einsum("gyi,bgyj->bgij", dm.E, EW)
    Nz = np.einsum("bgyi,ym->bgim", EW, dm.F)
    R = np.einsum("ym,by,yk->bmk", dm.F, Wy, dm.F) + Rn  # (Bn, m, m)
    ev = np.linalg.eigvalsh(R)
    weak = ev[:, 0] <= 1e-12 * np.maximum(ev[:, -1], 1e-300)
    if np.any(weak):
        b = int(np.flatnonzero(weak)[0])
        rank = int(np.linalg.matrix_rank(dm.F * np.sqrt(Wy[b])[:, None]))
        raise ParameterError(f"{labels(b * Gg)}: the cost does not weigh every combination of the {m} actuator "
                             f"forces (R = F^T diag(w) F + r is singular: the weighted accelerations see {rank} of "
                             f"them): give an actuator-force weight r > 0 (or the pitch acceleration a weight > 0)")
    A = np.broadcast_to(dm.A[None], (Bn, Gg, n, n))
    Rg = np.broadcast_to(R[:, None], (Bn, Gg, m, m))
    X = np.zeros((Bn, Gg, n, n))
    K = np.zeros((Bn, Gg, m, n))
    res = np.zeros((Bn, Gg))
    mr = np.zeros((Bn, Gg))
    okz = np.ones((Bn, Gg), dtype=bool)
    iters = np.zeros((Bn, Gg), dtype=np.int64)
    route = np.full((Bn, Gg), "hamiltonian", dtype=object)
    if X0 is not None:
        waves = [np.arange(Gg)]
    elif warm and Gg > 2:
        cold = sorted(set(range(0, Gg, COLD_STRIDE)) | {Gg - 1})
        waves = [np.array(cold)] + [np.array([c + j for c in cold if c + j < Gg and c + j not in cold])
                                    for j in range(1, COLD_STRIDE)]
    else:
        waves = [np.arange(Gg)]
    for k, g in enumerate(waves):
        if g.size == 0:
            continue
        if X0 is not None:
            Xs = X0.reshape(-1, n, n)
        else:
            Xs = None if k == 0 else X[:, g - 1].reshape(-1, n, n)
        sol = care_batch(A[:, g].reshape(-1, n, n), dm.B, Q[:, g].reshape(-1, n, n), Rg[:, g].reshape(-1, m, m),
                         Nz[:, g].reshape(-1, n, m), X0=Xs, labels=lambda i, g=g: labels(i // g.size * Gg + g[i % g.size]),
                         workers=workers, on_failure=on_failure)
        X[:, g] = sol.X.reshape(Bn, g.size, n, n)
        K[:, g] = sol.K.reshape(Bn, g.size, m, n)
        res[:, g] = sol.residual.reshape(Bn, g.size)
        mr[:, g] = sol.max_real.reshape(Bn, g.size)
        okz[:, g] = sol.ok.reshape(Bn, g.size)
        iters[:, g] = sol.iterations.reshape(Bn, g.size)
        route[:, g] = sol.route.reshape(Bn, g.size)
    H = np.zeros((Bn, Gg, m, nw))
    if np.any(dm.a > 0):
        # The road states are exogenous: with Kz from the vehicle block, the (z, r) block S of the
        # solution solves (A - B Kz)^T s_w - a_w s_w = -(X A_r,w + Q_zr,w - Kz^T N_r,w), one column
        # per contact point, and the road gains are H = R^-1 (B^T S + N_r^T).
        Qzr = np.einsum("bgyi,gyw->bgiw", EW, dm.E_r)
        Nr = np.einsum("gyw,by,ym->bgwm", dm.E_r, Wy, dm.F)
        Qrr = np.einsum("gyv,by,gyw->bgvw", dm.E_r, Wy, dm.E_r)
        Acl = A - dm.B[None, None] @ K
        rhs = -(X @ dm.A_r[None] + Qzr - np.swapaxes(K, -1, -2) @ np.swapaxes(Nr, -1, -2))  # (Bn, G, n, n_w)
        S = np.zeros((Bn, Gg, n, nw))
        AclT = np.swapaxes(Acl, -1, -2)
        with np.errstate(all="ignore"):
            for w in range(nw):
                S[..., w] = np.linalg.solve(AclT - dm.a[w] * np.eye(n), rhs[..., w:w + 1])[..., 0]
            H = np.linalg.solve(Rg, dm.B.T[None, None] @ S + np.swapaxes(Nr, -1, -2))
        # the (r, r) block (a Lyapunov equation of the diagonal road dynamics), for the full check
        HRH = np.swapaxes(H, -1, -2) @ Rg @ H
        ArS = np.swapaxes(dm.A_r, -1, -2)[None] @ S
        T = (Qrr + ArS + np.swapaxes(ArS, -1, -2) - HRH) / (dm.a[:, None] + dm.a[None, :])
        Af = np.zeros((Bn, Gg, n + nw, n + nw))
        Af[..., :n, :n] = A
        Af[..., :n, n:] = dm.A_r[None]
        Af[..., n:, n:] = -np.diag(dm.a)
        Bf = np.concatenate([dm.B, np.zeros((nw, m))])
        Qf = np.zeros_like(Af)
        Qf[..., :n, :n] = Q
        Qf[..., :n, n:] = Qzr
        Qf[..., n:, :n] = np.swapaxes(Qzr, -1, -2)
        Qf[..., n:, n:] = Qrr
        Nf = np.concatenate([Nz, Nr], axis=2)
        Xf = np.zeros_like(Af)
        Xf[..., :n, :n] = X
        Xf[..., :n, n:] = S
        Xf[..., n:, :n] = np.swapaxes(S, -1, -2)
        Xf[..., n:, n:] = 0.5 * (T + np.swapaxes(T, -1, -2))
        P = Bn * Gg
        with np.errstate(all="ignore"):
            rf = _multi_residual(Af.reshape(P, n + nw, n + nw), np.broadcast_to(Bf, (P, n + nw, m)),
                                 Qf.reshape(P, n + nw, n + nw), Rg.reshape(P, m, m), Nf.reshape(P, n + nw, m),
                                 Xf.reshape(P, n + nw, n + nw)).reshape(Bn, Gg)
        rf = np.where(np.isfinite(rf) & np.all(np.isfinite(H), axis=(2, 3)), rf, np.inf)
        res = np.maximum(res, rf)
        mr = np.maximum(mr, -dm.a.min())
        bad = okz & ~(rf < RESIDUAL_TOL)
        for b, g in zip(*np.nonzero(bad)):
            if on_failure == "raise":
                raise RiccatiError(f"road-state gains for {labels(b * Gg + g)} fail the Riccati check "
                                   f"(relative residual {rf[b, g]:.1e})")
        okz &= ~bad
    return K, H, res, mr, okz, iters, route, X


def multi_design_gains(system: CoupledSystem, weights, x_c, reading="road-aware", design="coupled", r=0.0,
                       n_min=DEFAULT_N_MIN, weighting="kind", workers=2, on_failure="raise", warm=False,
                       cache: dict | None = None, starts: dict | None = None) -> MultiDesignGains:
    """Multi-input LQR gains for a batch of weight vectors at front-contact positions ``x_c``.

    Cost ``J = int Y^T diag(w) Y + F_a^T r F_a dt`` (docs/model.md §9, "Several actuators"), ``Y``
    the outputs of :func:`cost_outputs`; the weights are normalised by the (first) body-acceleration
    weight, so scaling the weights and ``r`` together gives bit-identical gains.

    Parameters
    ----------
    system : system.CoupledSystem
        The coupled model (any vehicle with actuators: half car, truck, a fleet).
    weights : array (4,) or (B, 4); (ny,) or (B, ny) with ``weighting="output"``
        Per kind: ``(w_body, w_pitch, w_travel, w_tire)`` on body acceleration (m/s^2)^-2, pitch
        acceleration (rad/s^2)^-2, suspension travel m^-2 and tire deflection m^-2, each applied to
        every body / axle / tire (three numbers without a pitch output). Per output: one weight per
        output of :func:`cost_outputs`, in its order.
    x_c : array (G,)
        Design positions of the front contact point, m; positions with every contact point off
        the span share one rigid-road design.
    reading : {"road-aware", "road-blind"}
    design : {"coupled", "vehicle"}
    r : float, (m,) or (m, m)
        Actuator-force weight, (cost units of the weights) per N^2; number: times the identity.
    n_min : float
        Lowest road spatial frequency, cycle/m (road-aware noise model).
    weighting : {"kind", "output"}
    workers : int
        Threads of the batched Riccati solves.
    on_failure : {"raise", "flag"}
    warm : bool
        Start the designs of a schedule from the neighbouring position's solution (every
        ``COLD_STRIDE``-th position from the Hamiltonian). Default False, every design from the
        Hamiltonian: on the paper's bridge the warm starts are slower (measured, half car, 100 weight
        vectors x 18 positions: 1.69 s warm, 1.55 s cold; 3.6 Newton steps against 1.0, and half the
        warm starts do not stabilise the nearly undamped bridge modes and restart cold).
    cache : dict, optional
        Keeps the weight-independent design models between calls for the same ``system``.
    starts : dict, optional
        Warm starts between calls for the same ``system``, positions and batch size (the PSO:
        each particle's previous design). A call starts every design from the Riccati solution
        the previous call stored here for the same batch row and position (Newton-Kleinman;
        an element whose start does not stabilise starts from its Hamiltonian), then stores
        its own solutions. Every design is checked as without it.

    Returns
    -------
    MultiDesignGains
        ``K`` (B, G, m, nz), ``h`` (B, G, m, n_w), ``residual``, ``max_real``, ``iterations``,
        ``route`` (B, G), ``ok`` (B,).
    """
    if on_failure not in ("raise", "flag"):
        raise ParameterError(f"on_failure = {on_failure!r} must be 'raise' or 'flag'")
    if reading not in READINGS:
        raise ParameterError(f"controller.reading = {reading!r} must be one of {', '.join(READINGS)}")
    if design not in DESIGNS:
        raise ParameterError(f"controller.design = {design!r} must be one of {', '.join(DESIGNS)}")
    if not (isinstance(n_min, (int, float)) and math.isfinite(n_min) and n_min > 0):
        raise ParameterError(f"road n_min = {n_min!r} must be a finite number > 0 cycle/m (the road-aware noise model)")
    vm = system.vehicle
    m = vm.actuators.shape[1]
    if m == 0:
        raise ParameterError("LQR needs a vehicle with suspension actuators (this vehicle has none)")
    cache = {} if cache is None else cache
    ck = ("multi_design_gains", "outputs")
    if ck not in cache:
        cache[ck] = cost_outputs(system)
    _, kinds = cache[ck]
    Wy = _check_multi_weights(weights, kinds, weighting)
    Ra = _check_actuator_weight(r, m)
    Wraw = np.atleast_2d(np.asarray(weights, dtype=float))
    Wn = Wy / Wy[:, :1]
    Rn = Ra[None] / Wy[:, 0, None, None]
    x_c = np.atleast_1d(np.asarray(x_c, dtype=float))
    if not np.all(np.isfinite(x_c)):
        raise ParameterError("design positions x_c must be finite (m)")
    L = system.length
    X = x_c[:, None] + vm.offsets[None, :]
    off = np.all((X < 0) | (X > L), axis=1)
    if design == "vehicle":
        off = np.ones_like(off)
    Bn, Gn, nz, nw = Wn.shape[0], x_c.size, system.n_state, vm.n_wheels
    K = np.zeros((Bn, Gn, m, nz))
    h = np.zeros((Bn, Gn, m, nw))
    residual = np.zeros((Bn, Gn))
    max_real = np.zeros((Bn, Gn))
    iterations = np.zeros((Bn, Gn), dtype=np.int64)
    route = np.full((Bn, Gn), "", dtype=object)
    ok = np.ones(Bn, dtype=bool)
    jobs = []  # (columns of x_c, design model kind, kept modes, one design for all of them)
    if np.any(~off):
        on = np.flatnonzero(~off)
        drop = _decoupled(system, x_c[on])
        for pattern in np.unique(drop, axis=0):
            sel = on[np.all(drop == pattern, axis=1)]
            jobs.append((sel, "vehicle", None, True) if pattern.all() else (sel, design, ~pattern, False))
    if np.any(off):
        jobs.append((np.flatnonzero(off), "vehicle", None, True))
    for cols, dsg, keep, shared in jobs:
        xs = x_c[cols[:1]] if shared else x_c[cols]
        key = ("multi_design_gains", "model", reading, n_min, dsg, xs.tobytes(),
               None if keep is None else keep.tobytes())
        if key not in cache:
            cache[key] = multi_design_model(system, xs, reading, dsg, n_min, keep=keep)
        dm = cache[key]
        Gg = dm.A.shape[0]

        def labels(k, dm=dm, Gg=Gg, dsg=dsg):
            i, j = divmod(k, Gg)
            return f"weights {tuple(float(x) for x in Wraw[min(i, Wraw.shape[0] - 1)])} at x_c = {dm.x_c[j]:g} m ({reading}, {dsg})"

        X0 = None
        if starts is not None:
            X0 = starts.get(key)
            if X0 is not None and X0.shape[:2] != (Wn.shape[0], dm.A.shape[0]):
                X0 = None
        Kd, Hd, res, mr, okd, it, rt, Xd = _solve_model(dm, Wn, Rn, labels, workers, on_failure, warm, X0)
        if starts is not None:
            starts[key] = Xd
        ok &= okd.all(axis=1)
        src = np.zeros(cols.size, dtype=int) if shared else np.arange(cols.size)
        for i_, zi in enumerate(dm.index):
            K[:, cols, :, zi] = Kd[:, src, :, i_]
        h[:, cols] = Hd[:, src]
        residual[:, cols] = res[:, src]
        max_real[:, cols] = mr[:, src]
        iterations[:, cols] = it[:, src]
        route[:, cols] = rt[:, src]
    K[~ok] = 0.0
    h[~ok] = 0.0
    return MultiDesignGains(K=K, h=h, residual=residual, max_real=max_real, ok=ok, iterations=iterations,
                            route=route.astype(str))
