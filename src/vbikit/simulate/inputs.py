"""What a crossing reads at every step besides its state: the road under every contact point, the gain
tables of a feedback and their interpolation stencil, the sample instants of a real actuator."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..system import Feedback
from .general import GGains
from .plan import Plan

__all__ = ["road_inputs", "sample_instants"]


def road_inputs(plan: Plan, road, workers: int = 1) -> np.ndarray:
    """The road under the wheel in the time loop's layout, (nt, 2, B): elevation ``r`` (m) and slope ``r'``.

    ``simulate`` accepts this array as ``road``; building it once saves the
    copy when the same roads are simulated many times (tuning). On a plan with
    several contact points (or lift-off) the layout is (nt, 2 n_w, B): ``r_w``
    and ``r_w'`` in columns ``2w, 2w + 1``.

    Parameters
    ----------
    plan : Plan
        The crossing (its time grid and contact positions).
    road : road profile, tuple (r, r') of arrays (B, nt), array (nt, 2, B) or None
        As :func:`simulate` takes it.
    workers : int
        Threads of the profile synthesis.

    Returns
    -------
    ndarray (nt, 2, B), or (nt, 2 n_w, B)
    """
    if plan.general is not None:
        return _road_inputs_general(plan, road, workers)
    return _road_inputs(plan, road, workers)


def _check_road(E):
    if not np.all(np.isfinite(E)):
        raise ParameterError("road elevation or slope has NaN or infinite values on the path")


def _road_inputs(plan: Plan, road, workers: int = 1, check: bool = True) -> np.ndarray:
    """Road elevation and slope under the wheel, layout (nt, 2, B).

    ``check=False`` leaves the finiteness check of an array already in this
    layout to the caller (``simulate``'s batch kernel checks what it reads).
    """
    if isinstance(road, np.ndarray) and road.ndim == 3:  # already in the kernel's layout (road_inputs)
        if road.shape[:2] != (plan.nt, 2):
            raise ParameterError(f"road inputs must have shape ({plan.nt}, 2, B); got {road.shape}")
        if check:
            _check_road(road)
        return np.ascontiguousarray(road, dtype=float)
    if isinstance(road, np.ndarray) or isinstance(road, tuple):
        r, dr = road
        r = np.atleast_2d(np.asarray(r, dtype=float))
        dr = np.atleast_2d(np.asarray(dr, dtype=float))
        if r.shape[-1] != plan.nt or dr.shape != r.shape:
            raise ParameterError(f"road arrays must have shape (B, {plan.nt}); got {r.shape} and {dr.shape}")
    elif road is None:
        r = np.zeros((1, plan.nt))
        dr = np.zeros((1, plan.nt))
    else:
        r, dr = road.on_grid(plan.x_c[0], plan.system.speed * plan.dt, plan.nt, workers=workers)
    _check_road(r)
    _check_road(dr)
    E = np.empty((r.shape[1], 2, r.shape[0]))  # written in place: half the time of a stack and a transposed copy
    E[:, 0] = r.T
    E[:, 1] = dr.T
    return E


def interpolation_stencil(grid, x, L):
    """Indices (nt, 4) and weights (nt, 4) of the gain interpolation at positions ``x`` (m).

    On the span: piecewise-cubic Lagrange interpolation over the four grid points
    around ``x`` (fewer when the grid is shorter), held constant beyond the
    grid's ends; off the span (``x < 0`` or ``x > L``): index ``G`` (the
    off-span row) with weight 1.
    """
    grid = np.asarray(grid, dtype=float)
    x = np.asarray(x, dtype=float)
    Gn = grid.size
    nt = x.size
    idx = np.zeros((nt, 4), dtype=np.int64)
    wts = np.zeros((nt, 4))
    on = (x >= 0.0) & (x <= L * (1 + 1e-12))
    xs = np.clip(x[on], grid[0], grid[-1])
    m = min(4, Gn)
    if m == 1:
        idx[on, 0] = 0
        wts[on, 0] = 1.0
    else:
        i = np.clip(np.searchsorted(grid, xs, side="right") - 1, 0, Gn - 2)
        start = np.clip(i - (1 if m > 2 else 0), 0, Gn - m)  # nodes i-1..i+2 for the cubic
        nodes = start[:, None] + np.arange(m)[None, :]
        gx = grid[nodes]
        w = np.ones((xs.size, m))
        for a in range(m):
            for c in range(m):
                if c != a:
                    w[:, a] *= (xs - gx[:, c]) / (gx[:, a] - gx[:, c])
        idx[on, :m] = nodes
        wts[on, :m] = w
    idx[~on, 0] = Gn
    wts[~on, 0] = 1.0
    return idx, wts


def _stencil(plan: Plan, grid: np.ndarray, hold: bool):
    """The gain interpolation stencil of ``grid`` at the plan's positions (:func:`interpolation_stencil`; ``hold``:
    beyond the span the nearest end of the grid, else the off-span row), kept in ``plan.cache``: it depends on
    the plan and the grid only, so a swarm's evaluations share it."""
    key = (grid.tobytes(), hold)
    cached = plan.cache.stencil
    if cached is not None and cached[0] == key:
        return cached[1]
    idx, wts = interpolation_stencil(grid, plan.x_c, plan.system.length)
    if hold:
        idx[plan.x_c > plan.system.length, 0] = grid.size - 1
    plan.cache.stencil = (key, (idx, wts))
    return idx, wts


def _gain_table(plan: Plan, fb: Feedback | None, B: int):
    nz = plan.system.n_state
    if fb is None:
        return (np.zeros((1, nz + 1, 1)), np.zeros((plan.nt, 4), dtype=np.int64), np.zeros((plan.nt, 4)), False, -1.0)
    K = np.asarray(fb.K, dtype=float)
    h = np.asarray(fb.h, dtype=float)
    grid = np.atleast_1d(np.asarray(fb.grid, dtype=float))
    L = plan.system.length
    if K.ndim != 3 or K.shape[2] != nz or h.shape != K.shape[:2] or grid.shape != (K.shape[1],):
        raise ParameterError(
            f"feedback gains must have shapes K (B, G, {nz}), h (B, G), grid (G,); "
            f"got {K.shape}, {h.shape}, {grid.shape}"
        )
    if grid.size > 1 and (np.any(np.diff(grid) <= 0) or grid[0] < 0 or grid[-1] > L * (1 + 1e-12)):
        raise ParameterError(f"feedback grid must be increasing positions on the span [0, {L:g}] m")
    if fb.K_off is not None:
        K_off = np.asarray(fb.K_off, dtype=float).reshape(K.shape[0], nz)
        h_off = np.asarray(fb.h_off, dtype=float).reshape(K.shape[0])
    else:  # hold the nearest span gain (end points) off the span: handled by two extra rows
        K_off = h_off = None
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(h))):
        raise ParameterError("feedback gains contain NaN or infinite values")
    tab = np.concatenate([K, h[:, :, None]], axis=2)  # (Bc, G, nz+1)
    if tab.shape[0] not in (1, B):
        raise ParameterError(f"controller batch {tab.shape[0]} does not match road batch {B}")
    if K_off is not None:
        off = np.concatenate([K_off, h_off[:, None]], axis=1)[:, None, :]
    else:
        off = tab[:, :1, :]
    tab = np.concatenate([tab, off], axis=1)
    tab = np.broadcast_to(tab, (B,) + tab.shape[1:])
    idx, wts = _stencil(plan, grid, K_off is None)
    flim = -1.0 if fb.force_limit is None else float(fb.force_limit)
    return np.ascontiguousarray(tab.transpose(1, 2, 0)), idx, wts, True, flim


def _road_inputs_general(plan: Plan, road, workers: int = 1) -> np.ndarray:
    """The road under every contact point, layout (nt, 2 n_w, B): ``r_w`` (m) and ``r_w'`` in columns ``2w, 2w+1``.

    The same profile read at each contact point's own position (a rear axle sees
    what the front one saw, later). ``road`` as :func:`simulate` takes it; arrays
    ``(r, r')`` may have shape (B, n_w, nt), or (B, nt) for one contact point.
    """
    nt, nwh = plan.nt, plan.X.shape[1]
    if isinstance(road, np.ndarray) and road.ndim == 3:
        if road.shape[:2] != (nt, 2 * nwh):
            raise ParameterError(f"road inputs must have shape ({nt}, {2 * nwh}, B); got {road.shape}")
        _check_road(road)
        return np.ascontiguousarray(road, dtype=float)
    if road is None:
        return np.zeros((nt, 2 * nwh, 1))
    if isinstance(road, tuple):
        r, dr = (np.asarray(a, dtype=float) for a in road)
        if r.ndim == 2 and nwh == 1:
            r, dr = r[:, None, :], dr[:, None, :]
        if r.ndim != 3 or r.shape[1:] != (nwh, nt) or dr.shape != r.shape:
            raise ParameterError(f"road arrays must have shape (B, {nwh}, {nt}); got {r.shape} and {dr.shape}")
    elif plan.system.motion is not None:  # vehicles that change speed: the road at each contact point's x(t)
        r = np.stack([np.asarray(road.elevation(plan.X[:, j]), float).reshape(-1, nt) for j in range(nwh)], axis=1)
        dr = np.stack([np.asarray(road.slope(plan.X[:, j]), float).reshape(-1, nt) for j in range(nwh)], axis=1)
    else:
        v = plan.system.wheel_speeds
        parts = [road.on_grid(plan.X[0, j], v[j] * plan.dt, nt, workers=workers) for j in range(nwh)]
        r = np.stack([p[0] for p in parts], axis=1)
        dr = np.stack([p[1] for p in parts], axis=1)
    _check_road(r)
    _check_road(dr)
    E = np.empty((nt, 2 * nwh, r.shape[0]))
    E[:, 0::2] = r.transpose(2, 1, 0)
    E[:, 1::2] = dr.transpose(2, 1, 0)
    return E


def _general_gains(plan: Plan, fb, B: int):
    """The feedback gain table of a general plan, (G + 1, m, nz + n_w, B), and its stencil."""
    vm = plan.system.vehicle
    nz, nwh, m = plan.system.n_state, vm.n_wheels, vm.actuators.shape[1]
    if fb is None:
        return GGains(table=np.zeros((1, max(m, 1), nz + nwh, 1)), idx=np.zeros((plan.nt, 4), dtype=np.int64),
                      wts=np.zeros((plan.nt, 4)), active=False, limit=-1.0)
    if m == 0:
        raise ParameterError("feedback needs a vehicle with actuators; this one has none")
    K = np.asarray(fb.K, dtype=float)
    h = np.asarray(fb.h, dtype=float)
    grid = np.atleast_1d(np.asarray(fb.grid, dtype=float))
    if K.ndim == 3:  # one actuator: K (B, G, nz), h (B, G) on the road under the (only) wheel
        K = K[:, :, None, :]
        h = h[:, :, None, None] * (np.arange(nwh) == 0)[None, None, None, :]
    if K.ndim != 4 or K.shape[2:] != (m, nz) or h.shape != K.shape[:3] + (nwh,) or grid.shape != (K.shape[1],):
        raise ParameterError(f"feedback gains must have shapes K (B, G, {m}, {nz}), h (B, G, {m}, {nwh}), grid (G,); "
                             f"got {K.shape}, {h.shape}, {grid.shape}")
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(h))):
        raise ParameterError("feedback gains contain NaN or infinite values")
    L = plan.system.length
    if grid.size > 1 and (np.any(np.diff(grid) <= 0) or grid[0] < 0 or grid[-1] > L * (1 + 1e-12)):
        raise ParameterError(f"feedback grid must be increasing positions on the span [0, {L:g}] m")
    tab = np.concatenate([K, h], axis=3)  # (Bc, G, m, nz + nw)
    if fb.K_off is not None:
        Ko = np.asarray(fb.K_off, dtype=float).reshape(K.shape[0], m, nz)
        ho = np.asarray(fb.h_off, dtype=float).reshape(K.shape[0], m, -1)
        ho = np.concatenate([ho, np.zeros((K.shape[0], m, nwh - ho.shape[2]))], axis=2)
        off = np.concatenate([Ko, ho], axis=2)[:, None]
    else:
        off = tab[:, :1]
    tab = np.concatenate([tab, off], axis=1)
    if tab.shape[0] not in (1, B):
        raise ParameterError(f"controller batch {tab.shape[0]} does not match road batch {B}")
    tab = np.broadcast_to(tab, (B,) + tab.shape[1:])
    idx, wts = _stencil(plan, grid, fb.K_off is None)
    flim = -1.0 if fb.force_limit is None else float(fb.force_limit)
    return _writable(GGains(table=np.ascontiguousarray(tab.transpose(1, 2, 3, 0)), idx=idx, wts=wts, active=True,
                            limit=flim))


def sample_instants(plan: Plan, sample_rate: float | None) -> np.ndarray:
    """The time steps at which a controller sampled at ``sample_rate`` (Hz) reads the state.

    Every step if ``sample_rate`` is None; else the first step at or after each
    multiple of ``1 / sample_rate`` (so the period is exact on average and, when
    it is a multiple of ``dt``, exactly that multiple).

    Parameters
    ----------
    plan : Plan
    sample_rate : float or None
        Hz; at most ``1 / dt``.

    Returns
    -------
    ndarray (nt,) of bool
    """
    if sample_rate is None:
        return np.ones(plan.nt, dtype=np.bool_)
    if sample_rate * plan.dt > 1.0 + 1e-9:
        raise ParameterError(f"controller.sample_rate = {sample_rate!r} Hz is faster than the time step "
                             f"(1/dt = {1.0 / plan.dt:g} Hz): sample at most once per step")
    n = np.floor(plan.t * sample_rate + 1e-9)
    out = np.ones(plan.nt, dtype=np.bool_)
    out[1:] = n[1:] > n[:-1]
    return out


def _writable(bundle):
    """``bundle`` (a kernel's NamedTuple) with every read-only array replaced by a writable copy: numba
    compiles a kernel once per argument type, and a read-only view (``np.broadcast_to``) is another type."""
    new = {k: np.array(v) for k, v in bundle._asdict().items() if isinstance(v, np.ndarray) and not v.flags.writeable}
    return bundle._replace(**new) if new else bundle
