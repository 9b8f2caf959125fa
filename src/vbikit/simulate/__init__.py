"""Batched fixed-step time integration of the coupled vehicle-bridge system.

Called, this module is the front door: ``vbikit.simulate(scenario, **overrides)`` runs one
crossing of a scenario as ``vbikit simulate`` does (:func:`vbikit.api.simulate`). Its public
names are ``__all__``; the kernel modules below it are internal.

Method
------
The trapezoidal rule (Crank-Nicolson) on the first-order system of
``system.state_space``::

    (I - h/2 A_{k+1}) z_{k+1} = (I + h/2 A_k) z_k
                                + h/2 (B_k e_k + B_{k+1} e_{k+1} + f_k + f_{k+1} + b (F_k + F_{k+1}))

with ``e = [r, r']`` the road under the wheel and ``F`` the actuator force. It
is A-stable, second order, and adds no numerical damping, which matters for
bridge modes whose damping ratios are 1e-7..1e-6 (docs/model.md). Everything that
does not depend on the case (``T_k = (I - h/2 A_{k+1})^{-1} (I + h/2 A_k)`` and
the input columns) is computed once per time step in :func:`prepare`, in one
batched solve (for one crossing without output rows, span by span of its time
loop instead); the per-case work is a matrix-vector product.

Feedback ``F = -(g(x_c) . z + h(x_c) r_c)`` is implicit: with
``P = T_k z_k + ... + w_k F_k`` and ``w_k = (I - h/2 A_{k+1})^{-1} h/2 b`` the
new state is ``z_{k+1} = P + w_k F_{k+1}`` and
``F_{k+1} = -(g . P + h r_{k+1}) / (1 + g . w_k)`` (Sherman-Morrison of the
rank-one feedback term), then clipped to the force limit if there is one.

The default steps were chosen by measurement against ``scipy.integrate.solve_ivp``
(DOP853, rtol 1e-10 when measured, 1e-9 in the tests; ``tests/reference.py``, ``tests/test_simulate.py``, README
"Accuracy"): ``DEFAULT_DT = 5e-4`` s keeps every on-bridge RMS output of a
passive crossing within 2e-4 of the reference; high-gain LQR loops are faster
than the passive system, and the PSO optimum of the paper's case needs
``DEFAULT_DT_CONTROLLED = 2.5e-4`` s to stay within 1e-3 (the error falls as
dt^2: 1.7e-3 at 5e-4, 4e-4 at 2.5e-4).
"""

from __future__ import annotations

import math
import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ..errors import AccuracyWarning, ParameterError, check_finite, check_nonnegative, check_positive
from ..system import (CoupledSystem, DamperFeedback, EstimatorFeedback, Feedback, OutputMap, StateSpace, numbered,
                      output_map, quantity, state_space)
from ..system import PreviewFeedback
from ..system import GeneralEstimatorFeedback
from . import callables, compressed
from .compressed import CContact, COutputs, CSteps
from .general import GAccumulators, GGains, GRecord
from .lanes_feedback import run_lanes_feedback
from .actuator import Act, run_actuated
from .estimator import Estimator, ideal as _ideal_actuator, run_estimator_actuated
from ..control.clipped import PassiveFeedback
from ..control.statespace import StateSpaceLaw
from . import laws
from .loop import LawData, run_cases as run_law_cases
from .semiactive import Damper, run_damper, run_damper_blocks
from .kernels import (KERNELS, Accumulators, Gains, OutputRows, Record, Steps, batch_kernel, columns, run_blocks,
                      run_cases, window_stats)

__all__ = ["DEFAULT_DT", "DEFAULT_DT_CONTROLLED", "KERNELS", "check_dt", "default_dt", "highest_frequency", "phase_error",
           "time_grid", "crossing_window", "road_inputs", "sample_instants", "Plan", "PlanCache", "prepare", "Feedback",
           "Results", "Statistics", "simulate", "steps_per_period", "estimator_trace", "EstimatorTrace",
           "preview_trace", "PreviewTrace"]

#: Default time step of passive crossings, s (see module docstring).
DEFAULT_DT = 5e-4
#: Default time step when a controller acts, s (see module docstring).
DEFAULT_DT_CONTROLLED = 2.5e-4

#: Below this many cases per chunk the case-by-case kernel is used (the measured crossover:
#: benchmarks/bench_simulate.py, README "Performance").
SMALL_BATCH = 2

#: Block widths of the SIMD-lane batch kernel (a chunk runs in blocks of the narrowest that holds it,
#: else of the widest). Wider blocks have more independent sums to hide the latency of an addition.
LANE_WIDTHS = (8, 16, 32)
#: Block widths of the portable batch kernel: its loops over a block's cases are vectorised by numba's
#: loop vectoriser, which pays for its set-up (alias checks) per loop, so wider blocks are faster
#: (measured per width: docs/readme-parts/kernel.md).
PORTABLE_WIDTHS = (8, 16, 32, 64, 128, 256)

#: Time points per block of :func:`prepare` (bounds its memory to about 3 x PREPARE_BLOCK x nz^2 doubles).
PREPARE_BLOCK = 2048
#: Bytes of one block's state matrices in :func:`prepare` (fewer time points per block for large models).
PREPARE_BYTES = 4 * 2**20
#: Bytes of one block of output rows made from a plan without them (``Plan.lazy_outputs``).
OUTPUT_BLOCK_BYTES = 8 * 2**20


def _prepare_block(nz: int) -> int:
    """Time points per block of :func:`prepare` for ``nz`` states: at most :data:`PREPARE_BLOCK`, and
    :data:`PREPARE_BYTES` of state matrices (the numbers do not depend on the block)."""
    return int(min(PREPARE_BLOCK, max(256, PREPARE_BYTES // (8 * nz * nz))))

#: Minimum number of steps per period of the highest frequency in the model.
MIN_STEPS_PER_PERIOD = 8

_CPUS = os.cpu_count() or 1  # asked once: the call costs tens of microseconds

#: Cases of a batch whose LQG sensor noise a plan keeps (``PlanCache.noise``).
NOISE_CACHE_CASES = 64


def _rows_of(om: OutputMap, idx) -> OutputMap:
    """The output rows ``idx`` of ``om`` (None: ``om`` itself)."""
    if idx is None:
        return om
    return replace(om, names=tuple(om.names[i] for i in idx), units=tuple(om.units[i] for i in idx),
                   C=om.C[:, idx], D_r=om.D_r[:, idx], d_0=om.d_0[:, idx], d_a=om.d_a[idx],
                   D_a=None if om.D_a is None else om.D_a[idx], D_c=None if om.D_c is None else om.D_c[:, idx])


def _points(ss: StateSpace, a: int, e: int) -> StateSpace:
    """The state space ``ss`` at its points ``a <= i < e``."""
    return replace(ss, A=ss.A[a:e], B_r=ss.B_r[a:e], f=ss.f[a:e], B_c=None if ss.B_c is None else ss.B_c[a:e])


@dataclass(eq=False)
class PlanCache:
    """What a :class:`Plan` derives from its own data once and keeps: owned by the plan, filled on demand.

    Attributes
    ----------
    outputs : dict
        Output selection (tuple of row indices) -> its contiguous ``kernels.OutputRows``.
    full_rows : tuple or None
        The full step matrices of the distinct steps (:meth:`Plan._full_rows`).
    steps : tuple or None
        ``(T, Gr, Fs, w)`` of the distinct steps of a plan prepared without them (``lazy_outputs``), solved
        when first asked (:meth:`Plan._step_arrays`).
    per_step : dict
        Which full-row array (0..3) -> that array for every step.
    stencil : tuple or None
        ``(key, (idx, wts))``: the gain interpolation stencil of the last feedback grid.
    designs : dict
        The weight-independent data of ``control.design_gains`` (design models, eigenbases) for
        this plan's system, which ``control.LQR`` keeps between the evaluations of a swarm.
    columns : dict
        Output selection -> the ``kernels.Columns`` of its rows (the case kernels skip the zero columns).
    noise : dict
        ``(seed, case, noise levels)`` -> the sensor noise (nt, p) of an LQG's crossing of that case
        (``system.EstimatorFeedback.noise``), for the first :data:`NOISE_CACHE_CASES` cases: the
        evaluations of a swarm draw the same noise once.
    """

    outputs: dict = field(default_factory=dict)
    full_rows: tuple | None = None
    steps: tuple | None = None
    per_step: dict = field(default_factory=dict)
    stencil: tuple | None = None
    designs: dict = field(default_factory=dict)
    noise: dict = field(default_factory=dict)
    columns: dict = field(default_factory=dict)
    general: Plan | None = None


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything a crossing shares across cases: time grid and discretised matrices.

    Attributes
    ----------
    system : system.CoupledSystem
    dt : float
        Time step, s.
    t, x_c : ndarray (nt,)
        Time (s) and contact position (m); ``x_c = x_start + v t``.
    on_bridge : ndarray (nt,) of bool
        ``0 <= x_c <= L``: the window the default metrics use.
    outputs : system.OutputMap
        Output matrices at every step. A general plan (several contact points or actuators,
        lift-off) keeps its maps compressed (``general``, ``general_outputs``): its ``outputs``
        carries the names, units and ``D_a``, and :meth:`dense_outputs` the matrices; its
        ``T_unique`` ... ``w_unique`` are empty (``general`` holds the compressed steps). A plan
        prepared with ``lazy_outputs`` (one crossing: ``vbikit simulate``, ``vbikit.simulate``)
        keeps no rows either: its ``outputs`` has ``C``, ``D_r``, ``d_0``, ``D_c`` None, and
        :meth:`dense_outputs`, :meth:`output_arrays` and :meth:`output_blocks` make them; nor does it keep
        the step matrices (``T_unique`` ... ``w_unique`` are None): its crossing solves them span by span
        (:meth:`_step_spans`), and :attr:`steps` solves them all when asked.
    z0_road : ndarray (nz,)
        Initial state per metre of road elevation under the wheel at ``x_start``:
        every crossing starts at ``z_0 = z0_road r(x_start)``, the static
        equilibrium of the vehicle on the road under its wheel (displaced with
        the road, zero vertical velocity) with the bridge at rest
        (``vehicle.VehicleMatrices.static_road_map``; docs/model.md, "Initial state").
    """

    system: CoupledSystem
    dt: float
    t: np.ndarray
    x_c: np.ndarray
    on_bridge: np.ndarray
    outputs: OutputMap
    # velocity rows of the distinct step matrices (the position rows follow: see _full_rows); None: lazy_outputs
    T_unique: np.ndarray | None = field(repr=False)   # (m, n, nz)
    Gr_unique: np.ndarray | None = field(repr=False)  # (m, n, 4)
    Fs_unique: np.ndarray | None = field(repr=False)  # (m, n)
    w_unique: np.ndarray | None = field(repr=False)   # (m, n)
    step_row: np.ndarray = field(repr=False)   # (nt - 1,) which distinct step serves step k
    z0_road: np.ndarray = field(repr=False)    # (nz,) initial state per metre of road elevation under the wheel
    x_start: float = 0.0
    t_after: float = 1.0
    cache: PlanCache = field(default_factory=PlanCache, repr=False, compare=False)
    X: np.ndarray | None = field(default=None, repr=False)    # (nt, n_w) contact point positions (general plans)
    general: CSteps | None = field(default=None, repr=False)  # the compressed steps of a general plan (prepare)
    lift_off: bool = False
    general_outputs: GeneralOutputs | None = field(default=None, repr=False)  # its compressed outputs
    positions: tuple = ()                    # the extra deck positions of prepare (m)
    position_quantities: tuple | None = None  # and their quantities
    lazy_outputs: bool = False  # no output rows kept: made block by block when read (prepare)

    def output_blocks(self, sel=None, size: int | None = None):
        """The output rows ``sel`` (default all) of a one-wheel plan, block by block of time points.

        Parameters
        ----------
        sel : sequence of int, optional
            Output rows.
        size : int, optional
            Time points per block (default: :data:`OUTPUT_BLOCK_BYTES` of rows).

        Yields
        ------
        a, e : int
            The block's time points ``a <= k < e``.
        rows : system.OutputMap
            Its rows (``C`` (e - a, ny, nz), ``D_r``, ``d_0``, ``D_c``), the same numbers as the plan's.
        """
        ny = len(self.outputs.names)
        idx = None if sel is None or list(sel) == list(range(ny)) else list(sel)
        if size is None:
            size = self._output_block_size()
        for a in range(0, self.nt, size):
            e = min(a + size, self.nt)
            if not self.lazy_outputs:
                o = self.outputs
                yield a, e, _rows_of(replace(o, C=o.C[a:e], D_r=o.D_r[a:e], d_0=o.d_0[a:e], D_c=None), idx)
            else:
                yield a, e, self._lazy_block(a, e, idx)

    def _output_block_size(self) -> int:
        """Time points per block of output rows made from a plan without them (:data:`OUTPUT_BLOCK_BYTES`)."""
        nz, ny = self.system.n_state, len(self.outputs.names)
        return max(1, min(_prepare_block(nz), OUTPUT_BLOCK_BYTES // (8 * ny * (nz + 4))))

    def _lazy_block(self, a: int, e: int, idx, ss: StateSpace | None = None) -> OutputMap:
        """The output rows ``idx`` (None: all) at the time points ``a <= k < e`` of a plan without them, from
        the state space ``ss`` at those points if it is at hand (the crossing's own: not computed twice)."""
        return _rows_of(output_map(self.system, self.x_c[a:e], self.positions, ss=ss,
                                   quantities=self.position_quantities), idx)

    def _lazy_rows(self, sel) -> OutputMap:
        """The dense rows ``sel`` of every step of a plan without rows (``lazy_outputs``)."""
        out = None
        for a, e, om in self.output_blocks(sel):
            if out is None:
                out = replace(om, **{f: np.empty((self.nt,) + getattr(om, f).shape[1:])
                                     for f in ("C", "D_r", "d_0", "D_c")})
            for f in ("C", "D_r", "d_0", "D_c"):
                getattr(out, f)[a:e] = getattr(om, f)
        return out

    def output_arrays(self, sel: tuple) -> OutputRows:
        """Contiguous output matrices of the outputs ``sel`` (computed once per selection).

        Parameters
        ----------
        sel : tuple of int
            Output rows.

        Returns
        -------
        kernels.OutputRows
            ``C`` (nt, ny, nz), ``D_r`` (nt, ny, 2), ``d_a`` (ny,), ``d_0`` (nt, ny).
        """
        if sel not in self.cache.outputs:
            out = self.outputs
            idx = list(sel)
            if self.lazy_outputs:  # made for this selection only, block by block
                om = self._lazy_rows(idx)
                self.cache.outputs[sel] = OutputRows(om.C, om.D_r, np.ascontiguousarray(om.d_a), om.d_0)
            elif idx == list(range(len(out.names))):  # every row, in order: the plan's own arrays, not a copy
                self.cache.outputs[sel] = OutputRows(*(np.ascontiguousarray(a) for a in (out.C, out.D_r, out.d_a,
                                                                                          out.d_0)))
            else:
                self.cache.outputs[sel] = OutputRows(*(np.ascontiguousarray(a[..., idx, :] if a.ndim == 3
                                                                            else a[..., idx])
                                                       for a in (out.C, out.D_r, out.d_a, out.d_0)))
        return self.cache.outputs[sel]

    def dense_outputs(self) -> OutputMap:
        """The output map with its matrices at every step, dense (a general plan keeps them compressed).

        Returns
        -------
        system.OutputMap
            ``C`` (nt, ny, nz), ``D_r`` (nt, ny, 2 n_w), ``D_a``, ``d_0`` (nt, ny), ``D_c`` (nt, ny, n_w).
        """
        out = self.outputs
        if out.C is not None:
            return out
        if self.lazy_outputs:
            return self._lazy_rows(None)
        go = self.general_outputs
        nt, ny, nz = self.nt, len(out.names), self.system.n_state
        ne = 2 * self.system.vehicle.n_wheels
        n0 = go.rows.start.size // ny  # the rows of the whole crossing (a head keeps them)
        M = _expand(go.rows, (n0, ny, nz + ne + out.D_a.shape[1] + 1))[:nt]
        D_c = _expand(go.dc, (n0, ne // 2, ny)).transpose(0, 2, 1)[:nt]
        return replace(out, C=M[:, :, :nz], D_r=M[:, :, nz:nz + ne], d_0=M[:, :, -1], D_c=np.ascontiguousarray(D_c))

    @property
    def steps(self) -> Steps:
        """The kernels' :class:`~vbikit.simulate.kernels.Steps`: velocity rows of the distinct step
        matrices, the row serving each step, ``h/2`` and the initial state per metre of road."""
        T, Gr, Fs, w = self._step_arrays()
        return Steps(T=T, Gr=Gr, Fs=Fs, w=w, row=self.step_row, h2=0.5 * self.dt, s0=self.z0_road)

    def _step_arrays(self):
        """``(T, Gr, Fs, w)`` of the distinct steps: the plan's own or, for a one-wheel plan prepared with
        ``lazy_outputs`` (which keeps none), all of them solved once when first asked (``cache.steps``), the
        numbers :func:`prepare` would have kept, bit for bit."""
        if self.T_unique is not None:
            return self.T_unique, self.Gr_unique, self.Fs_unique, self.w_unique
        if self.cache.steps is None:
            nz = self.system.n_state
            n = nz // 2
            steps, _, _ = _distinct_steps(self.on_bridge)
            T, Gr, Fs, w = np.empty((steps.size, n, nz)), np.empty((steps.size, n, 4)), np.empty((steps.size, n)), \
                np.empty((steps.size, n))
            for _a, _e, _ss, sel, X2 in _step_blocks(self.system, self.x_c, steps, 0.5 * self.dt):
                if X2 is not None:
                    T[sel], Gr[sel], Fs[sel], w[sel] = X2[:, :, :nz], X2[:, :, nz:nz + 4], X2[:, :, nz + 4], \
                        X2[:, :, nz + 5]
                del _ss, X2
            self.cache.steps = (T, Gr, Fs, w)
        return self.cache.steps

    def _step_spans(self):
        """The crossing span by span for :func:`~vbikit.simulate.kernels.run_cases` from ``k0`` to ``k1``: ``(a, e, steps)``, the time
        points ``a <= k < e`` and the :class:`~vbikit.simulate.kernels.Steps` of their steps alone (``row[k]``
        into them), so that a plan without its step matrices (``lazy_outputs``) holds one block of them at a
        time (the rows of every step of a 100 m crossing with 20 modes are 84 MiB); one span of
        :attr:`steps` if the plan has them.

        Yields
        ------
        a, e : int
        steps : kernels.Steps
        ss : system.StateSpace or None
            The state space at the points ``a .. e`` (``e`` included where there is one), or None for a plan
            with its step matrices.
        """
        if self.T_unique is not None or self.cache.steps is not None:
            yield 0, self.nt, self.steps, None
            return
        nt, nz, h2 = self.nt, self.system.n_state, 0.5 * self.dt
        steps, rows, shared = _distinct_steps(self.on_bridge)
        m = steps.size
        loc = np.zeros(nt - 1, dtype=np.int64)  # the row serving step k, into its span's rows
        kept = None  # the one step shared by the steps with both ends off the span, once solved (its block)
        for a, e, ss, sel, X2 in _step_blocks(self.system, self.x_c, steps, h2):
            ks = min(e, nt - 1)
            need = rows[a:ks]
            M = X2 if X2 is not None else np.zeros((0, nz // 2, nz + 6))
            if shared and sel.size and sel[-1] == m - 1:
                kept = X2[-1:].copy()
            elif shared and kept is not None and np.any(need == m - 1):
                M = np.concatenate([M, kept])  # after the block's own: where searchsorted puts it
            loc[a:ks] = np.searchsorted(sel, need)
            yield a, e, Steps(T=np.ascontiguousarray(M[:, :, :nz]), Gr=np.ascontiguousarray(M[:, :, nz:nz + 4]),
                              Fs=np.ascontiguousarray(M[:, :, nz + 4]), w=np.ascontiguousarray(M[:, :, nz + 5]),
                              row=loc, h2=h2, s0=self.z0_road), ss
            del M, X2, ss

    def _full_rows(self):
        """Full step matrices of the distinct steps: the position rows are the trapezoid of the velocities,
        ``x_{k+1} = x_k + h/2 (v_k + v_{k+1})``, so they follow from the velocity rows."""
        if self.cache.full_rows is not None:
            return self.cache.full_rows
        h2 = 0.5 * self.dt
        T2, Gr, Fs, w = self._step_arrays()
        n = T2.shape[1]
        top = h2 * T2
        top[:, :, :n] += np.eye(n)
        top[:, :, n:] += h2 * np.eye(n)
        full = (np.concatenate([top, T2], axis=1),
                np.concatenate([h2 * Gr, Gr], axis=1),
                np.concatenate([h2 * Fs, Fs], axis=1),
                np.concatenate([h2 * w, w], axis=1))
        self.cache.full_rows = full
        return full

    def _per_step(self, i: int) -> np.ndarray:
        if i not in self.cache.per_step:
            self.cache.per_step[i] = self._full_rows()[i][self.step_row]
        return self.cache.per_step[i]

    @property
    def T(self) -> np.ndarray:
        """Step matrices ``T_k = (I - h/2 A_{k+1})^-1 (I + h/2 A_k)``, (nt - 1, nz, nz)."""
        return self._per_step(0)

    @property
    def Gr(self) -> np.ndarray:
        """Road input columns of each step (coefficients of r_k, r'_k, r_{k+1}, r'_{k+1}), (nt - 1, nz, 4)."""
        return self._per_step(1)

    @property
    def Fs(self) -> np.ndarray:
        """Static-load (W or P) contribution of each step, (nt - 1, nz)."""
        return self._per_step(2)

    @property
    def w(self) -> np.ndarray:
        """Actuator column of each step, ``(I - h/2 A_{k+1})^-1 h/2 b``, (nt - 1, nz)."""
        return self._per_step(3)

    @property
    def nt(self) -> int:
        return self.t.size

    def head(self, nt: int) -> Plan:
        """The first ``nt`` time points of this crossing (same matrices; nothing is recomputed).

        The steps kept are the same arithmetic as in the whole plan, so every
        result on those points is bit-identical. Tuning uses it to stop at the
        end of the on-bridge window, the only part its fitness reads.

        Parameters
        ----------
        nt : int
            Time points kept (2 .. ``self.nt``).

        Returns
        -------
        Plan
        """
        nt = int(nt)
        if not 2 <= nt <= self.nt:
            raise ParameterError(f"a plan head needs 2..{self.nt} time points; got {nt}")
        out = self.outputs
        outputs = out if out.C is None else replace(out, C=out.C[:nt], D_r=out.D_r[:nt], d_0=out.d_0[:nt],
                                                    D_c=None if out.D_c is None else out.D_c[:nt])
        t_on = _leave_time(self.system, self.x_start)
        T, Gr, Fs, w = self._step_arrays()  # a plan without them: solved on the whole crossing's grid
        return replace(self, t=self.t[:nt], x_c=self.x_c[:nt], on_bridge=self.on_bridge[:nt], outputs=outputs,
                       T_unique=T, Gr_unique=Gr, Fs_unique=Fs, w_unique=w,
                       step_row=self.step_row[:nt - 1], t_after=max(0.0, float(self.t[nt - 1]) - t_on), cache=PlanCache(),
                       X=None if self.X is None else self.X[:nt])

    @property
    def names(self) -> tuple[str, ...]:
        return self.outputs.names


def highest_frequency(system: CoupledSystem, n_max_road: float = 0.0) -> float:
    """Highest oscillatory frequency in the model, Hz.

    The largest damped natural frequency ``|Im lambda| / (2 pi)`` of the
    system with the wheel off the span and at midspan, or the road content
    ``v n_max_road`` if higher. Overdamped (real) poles do not count: the
    trapezoidal rule is A-stable, so a fast decaying pole needs no small step
    (a stiff support dashpot gives one).

    Parameters
    ----------
    system : system.CoupledSystem
    n_max_road : float
        Highest road spatial frequency, cycle/m (0 for a smooth or measured road).

    Returns
    -------
    float
        Frequency, Hz.
    """
    L = system.length
    off = system.vehicle.offsets
    X = np.stack([np.full(off.size, -1.0), L / 2 + off])  # every wheel off the span; the front one at midspan
    A = state_space(system, np.array([-1.0, L / 2]), X).A
    f_sys = max(float(np.max(np.abs(np.linalg.eigvals(a).imag), initial=0.0)) for a in A) / (2 * math.pi)
    return max(f_sys, float(np.max(system.wheel_speeds, initial=system.speed)) * n_max_road)


def steps_per_period(system: CoupledSystem, dt: float, n_max_road: float = 0.0) -> float:
    """How many steps of ``dt`` (s) fit in the period of the model's highest oscillatory frequency.

    Parameters
    ----------
    system : system.CoupledSystem
    dt : float
        Time step, s.
    n_max_road : float
        Highest road spatial frequency, cycle/m.

    Returns
    -------
    float
    """
    return 1.0 / (dt * highest_frequency(system, n_max_road))


def phase_error(f: float, dt: float) -> float:
    """Relative frequency (phase) error of the trapezoidal rule at frequency ``f`` (Hz) and step ``dt`` (s).

    The rule maps ``omega`` to ``(2 / dt) arctan(omega dt / 2)``, so a
    component at ``f`` runs slow by ``1 - arctan(x) / x`` with
    ``x = pi f dt``, about ``(2 pi f dt)^2 / 12``.

    Examples
    --------
    >>> round(phase_error(10.0, 2.5e-4), 8)  # 10 Hz at the controlled default step
    2.056e-05
    >>> phase_error(0.0, 1e-3)
    0.0

    Parameters
    ----------
    f : float
        Frequency, Hz.
    dt : float
        Time step, s.

    Returns
    -------
    float
        Relative error (dimensionless, >= 0).
    """
    x = math.pi * f * dt
    return 0.0 if x == 0.0 else 1.0 - math.atan(x) / x


def default_dt(system: CoupledSystem, n_max_road: float = 0.0, controlled: bool = False) -> float:
    """The default time step of a crossing: the largest ``base / 2^k`` that passes :func:`check_dt`.

    ``base`` is ``DEFAULT_DT`` for passive crossings and ``DEFAULT_DT_CONTROLLED``
    under feedback (module docstring); halving continues until the model's
    highest oscillatory frequency (road content included) has
    ``MIN_STEPS_PER_PERIOD`` steps per period.

    Parameters
    ----------
    system : system.CoupledSystem
    n_max_road : float
        Highest road spatial frequency, cycle/m.
    controlled : bool
        Whether a controller acts.

    Returns
    -------
    float
        Time step, s.
    """
    f_max = highest_frequency(system, n_max_road)
    dt = DEFAULT_DT_CONTROLLED if controlled else DEFAULT_DT
    while dt * f_max * MIN_STEPS_PER_PERIOD > 1.0:
        dt *= 0.5
    return dt


def check_dt(system: CoupledSystem, dt: float, n_max_road: float = 0.0, strict: bool = False) -> None:
    """Check that ``dt`` (s) resolves the model's highest oscillatory frequency with ``MIN_STEPS_PER_PERIOD`` steps.

    A coarser step is still stable (the rule is A-stable), only less accurate:
    it gives an :class:`~vbikit.errors.AccuracyWarning` with the estimated
    phase error and the step that passes, or with ``strict`` a
    :class:`~vbikit.errors.ParameterError`.

    Parameters
    ----------
    system : system.CoupledSystem
    dt : float
        Time step, s.
    n_max_road : float
        Highest road spatial frequency, cycle/m (road content ``v n_max_road`` counts).
    strict : bool
        Raise instead of warning.

    Returns
    -------
    None
    """
    f_max = highest_frequency(system, n_max_road)
    if dt * f_max * MIN_STEPS_PER_PERIOD > 1.0:
        msg = (f"simulation.dt = {dt!r} s is coarser than the accuracy rule for the highest frequency in the model "
               f"({f_max:.1f} Hz, {1.0 / (dt * f_max):.1f} steps per period, phase error about "
               f"{100 * phase_error(f_max, dt):.2g} % there): use dt <= {1.0 / (MIN_STEPS_PER_PERIOD * f_max):.3g} s")
        if strict:
            raise ParameterError(msg)
        warnings.warn(msg, AccuracyWarning, stacklevel=3)


def time_grid(length: float, speed: float, dt: float, x_start: float = 0.0, t_after: float = 1.0):
    """Time grid ``t`` (s) and contact positions ``x_c = x_start + v t`` (m) of a crossing.

    From ``x_start`` to the end of the span ``length`` and ``t_after`` seconds more, step ``dt``.

    Parameters
    ----------
    length : float
        Span length L, m.
    speed : float
        Vehicle speed v, m/s.
    dt : float
        Time step, s.
    x_start : float
        Initial contact position, m.
    t_after : float
        Time after the wheel leaves the span, s.

    Returns
    -------
    t, x_c : ndarray (nt,)
        Time, s, and contact position, m.

    Examples
    --------
    >>> t, x_c = time_grid(length=10.0, speed=20.0, dt=0.1, t_after=0.2)
    >>> t.size, round(float(x_c[-1]), 12)
    (8, 14.0)
    """
    nt = int(math.floor(((length - x_start) / speed + t_after) / dt + 1e-9)) + 1
    t = np.arange(nt) * dt
    return t, x_start + speed * t


def _leave_time(system: CoupledSystem, x_start: float) -> float:
    """Time (s) at which the last contact point leaves the span (``x_w = L``)."""
    x0 = system.wheel_positions([0.0], x_start)[0]
    return float(np.max((system.length - x0) / system.wheel_speeds))


def crossing_window(system: CoupledSystem, t, x_start: float = 0.0) -> np.ndarray:
    """The on-bridge window: from the moment the first contact point enters the span to the moment the last leaves it.

    Parameters
    ----------
    system : system.CoupledSystem
    t : ndarray (nt,)
        Times, s.
    x_start : float
        Position of the front contact point at ``t = 0``, m.

    Returns
    -------
    ndarray (nt,) of bool
    """
    x0 = system.wheel_positions([0.0], x_start)[0]
    v = system.wheel_speeds
    L = system.length
    t_in = float(np.min(-x0 / v))
    t_out = float(np.max((L - x0) / v))
    tol = 1e-9 * L / float(np.max(v))
    return (t >= t_in - tol) & (t <= t_out + tol)


def _step_rows(ss: StateSpace, k, h2: float) -> np.ndarray:
    """Velocity rows ``(len(k), n, nz + 6)`` of the trapezoidal step matrices from point ``k`` to ``k + 1``.

    With A = [[0, I], [A21, A22]] and input columns [0; .], the step matrix
    (I - h/2 A_{k+1})^-1 [I + h/2 A_k | h/2 B_k | h/2 B_{k+1} | h/2 (f_k + f_{k+1}) | h/2 b]
    follows from one solve of size n = nz / 2 per step: eliminating the velocity block,
    S X = R  <=>  Seff X2 = R2 + h/2 A21 R1,  X1 = R1 + h/2 X2,  Seff = I - h/2 A22 - h^2/4 A21.
    (The position rows X1 = R1 + h/2 X2 are not stored: the kernels apply them as the trapezoid
    of the velocities.)
    """
    nz = ss.A.shape[1]
    n = nz // 2
    A21k, A22k = ss.A[k, n:, :n], ss.A[k, n:, n:]
    A21n, A22n = ss.A[k + 1, n:, :n], ss.A[k + 1, n:, n:]
    eye_n = np.eye(n)
    Seff = eye_n - h2 * A22n - h2 * h2 * A21n
    R2 = np.empty((k.size, n, nz + 6))
    R2[:, :, :n] = h2 * (A21k + A21n)                      # R1 = [I, h/2 I | 0]: h/2 A21_{k+1} R1 added
    R2[:, :, n:nz] = eye_n + h2 * A22k + h2 * h2 * A21n
    R2[:, :, nz:nz + 2] = h2 * ss.B_r[k, n:]
    R2[:, :, nz + 2:nz + 4] = h2 * ss.B_r[k + 1, n:]
    R2[:, :, nz + 4] = h2 * (ss.f[k, n:] + ss.f[k + 1, n:])
    R2[:, :, nz + 5] = h2 * ss.b[n:]
    return np.linalg.solve(Seff, R2)


def _distinct_steps(on_bridge: np.ndarray):
    """The distinct steps of a one-wheel crossing: ``steps`` (m,), the time point each is solved at, ``rows``
    (nt - 1,) of int64, which of them serves step ``k``, and ``shared``, whether the last one serves every step
    with both ends off the span (the wheel on the rigid road: one matrix, solved once, at the first of them)."""
    off = ~on_bridge
    same = off[:-1] & off[1:]
    steps = np.flatnonzero(~same)
    shared = bool(same.any())
    if shared:
        steps = np.r_[steps, np.flatnonzero(same)[0]]
    m = steps.size
    rows = np.where(same, m - 1, np.cumsum(~same) - 1) if shared else np.arange(on_bridge.size - 1)
    return steps, rows.astype(np.int64), shared


def _step_blocks(system: CoupledSystem, x_c: np.ndarray, steps: np.ndarray, h2: float):
    """A one-wheel crossing's time points block by block (:func:`_prepare_block`): ``(a, e, ss, sel, X2)``, the
    points ``a <= k < e``, the state space at points ``a .. e`` (step ``e - 1`` needs point ``e``) and the
    velocity rows ``X2`` (:func:`_step_rows`; None if none) of the distinct steps ``steps[sel]`` solved at the
    block's points. The same blocks whoever asks (:func:`prepare`, :meth:`Plan._step_arrays`,
    :meth:`Plan._step_spans`): the same numbers, bit for bit."""
    nt = x_c.size
    block = _prepare_block(system.n_state)
    for a in range(0, nt, block):
        e = min(a + block, nt)
        ss = state_space(system, x_c[a:min(e + 1, nt)])
        sel = np.flatnonzero((steps >= a) & (steps < e))
        X2 = _step_rows(ss, steps[sel] - a, h2) if sel.size else None
        yield a, e, ss, sel, X2
        del ss, X2


def _step_rows_general(ss: StateSpace, k, h2: float) -> np.ndarray:  # the full solve: reference of the reduced one
    """As :func:`_step_rows` for the general model: columns ``[state | B_r,k | B_r,k+1 | f | B | B_c,k | B_c,k+1]``."""
    nz = ss.A.shape[1]
    n = nz // 2
    ne = ss.B_r.shape[2]
    ma = ss.B.shape[1]
    nw = ss.B_c.shape[2]
    A21k, A22k = ss.A[k, n:, :n], ss.A[k, n:, n:]
    A21n, A22n = ss.A[k + 1, n:, :n], ss.A[k + 1, n:, n:]
    eye_n = np.eye(n)
    Seff = eye_n - h2 * A22n - h2 * h2 * A21n
    cols = nz + 2 * ne + 1 + ma + 2 * nw
    R2 = np.empty((k.size, n, cols))
    R2[:, :, :n] = h2 * (A21k + A21n)
    R2[:, :, n:nz] = eye_n + h2 * A22k + h2 * h2 * A21n
    o = nz
    R2[:, :, o:o + ne] = h2 * ss.B_r[k, n:]
    R2[:, :, o + ne:o + 2 * ne] = h2 * ss.B_r[k + 1, n:]
    o += 2 * ne
    R2[:, :, o] = h2 * (ss.f[k, n:] + ss.f[k + 1, n:])
    R2[:, :, o + 1:o + 1 + ma] = h2 * ss.B[n:]
    o += 1 + ma
    R2[:, :, o:o + nw] = h2 * ss.B_c[k, n:]
    R2[:, :, o + nw:o + 2 * nw] = h2 * ss.B_c[k + 1, n:]
    return np.linalg.solve(Seff, R2)


def _vehicle_blocks(vm):
    """Degrees of freedom of each independent vehicle body (the connected components of its ``M``, ``C``,
    ``K``), each of shape (n_b,), and the block of every contact point (-1: a moving force, no DOF)."""
    from scipy.sparse.csgraph import connected_components

    if vm.n_dof == 0:
        return [], np.full(vm.n_wheels, -1)
    nb, lab = connected_components((vm.M != 0) | (vm.C != 0) | (vm.K != 0), directed=False)
    return [np.flatnonzero(lab == i) for i in range(nb)], np.array([-1 if w is None else lab[w] for w in vm.wheels])


def _step_rows_reduced(ss: StateSpace, k, h2: float, J) -> np.ndarray:
    """The velocity rows ``J`` (degrees of freedom, sorted) of :func:`_step_rows_general`, (len(k), |J|, cols),
    for steps at which ``J`` is decoupled from the other degrees of freedom at both ends (docs/model.md §18:
    a vehicle with no wheel on the span touches only its own states): one solve of size |J|."""
    nz = ss.A.shape[1]
    n = nz // 2
    ne, ma, nw = ss.B_r.shape[2], ss.B.shape[1], ss.B_c.shape[2]
    vr = n + J
    Ak = ss.A[k[:, None], vr[None, :]]
    An = ss.A[(k + 1)[:, None], vr[None, :]]
    A21k, A22k, A21n, A22n = Ak[..., :n], Ak[..., n:], An[..., :n], An[..., n:]
    eye_J = np.eye(n)[J]
    Seff = eye_J[:, J] - h2 * A22n[..., J] - h2 * h2 * A21n[..., J]
    R2 = np.empty((k.size, J.size, nz + 2 * ne + 1 + ma + 2 * nw))
    R2[:, :, :n] = h2 * (A21k + A21n)
    R2[:, :, n:nz] = eye_J + h2 * A22k + h2 * h2 * A21n
    o = nz
    R2[:, :, o:o + ne] = h2 * ss.B_r[k[:, None], vr[None, :]]
    R2[:, :, o + ne:o + 2 * ne] = h2 * ss.B_r[(k + 1)[:, None], vr[None, :]]
    o += 2 * ne
    R2[:, :, o] = h2 * (ss.f[k[:, None], vr[None, :]] + ss.f[(k + 1)[:, None], vr[None, :]])
    R2[:, :, o + 1:o + 1 + ma] = h2 * ss.B[vr]
    o += 1 + ma
    R2[:, :, o:o + nw] = h2 * ss.B_c[k[:, None], vr[None, :]]
    R2[:, :, o + nw:o + 2 * nw] = h2 * ss.B_c[(k + 1)[:, None], vr[None, :]]
    return np.linalg.solve(Seff, R2)


class _StepLayout:
    """Which degrees of freedom each distinct step couples, and the constant rows of decoupled vehicles.

    A vehicle is coupled at step k when one of its wheels is on the span at k or k + 1; the bridge and
    the coupled vehicles are solved together (:func:`_step_rows_reduced`), every other vehicle's rows are
    its own constant step, solved once (with every wheel off the span)."""

    def __init__(self, system, X, steps, h2):
        L = system.length
        N = self.N = system.n_modes
        self.blocks, wb = _vehicle_blocks(system.vehicle)
        on = (X >= 0.0) & (X <= L)
        on_step = on[steps] | on[np.minimum(steps + 1, X.shape[0] - 1)]  # (m, n_w)
        coupled = np.zeros((steps.size, len(self.blocks)), dtype=bool)
        for j in range(X.shape[1]):
            if wb[j] >= 0:
                coupled[:, wb[j]] |= on_step[:, j]
        self.patterns, self.pattern = np.unique(coupled, axis=0, return_inverse=True)
        self.pattern = self.pattern.reshape(-1)
        self.dofs = [np.concatenate([np.arange(N)] + [N + self.blocks[i] for i in np.flatnonzero(p)]).astype(np.int64)
                     for p in self.patterns]
        X_off = np.full((2, X.shape[1]), -1.0)
        ss_off = state_space(system, np.array([-1.0, -1.0]), X_off)
        self.own = [_step_rows_reduced(ss_off, np.array([0]), h2, (N + d).astype(np.int64))[0] for d in self.blocks]

    def fill(self, ss, ks, sel, h2, out):
        """Step rows (R2 layout of :func:`_step_rows_general`) of the distinct steps ``sel`` at points ``ks``
        (indices into ``ss``) into ``out`` (len(sel), n, cols), zeros elsewhere."""
        pat = self.pattern[sel]
        out[:] = 0.0
        for p in np.unique(pat):
            rows = np.flatnonzero(pat == p)
            J = self.dofs[p]
            out[rows[:, None], J[None, :]] = _step_rows_reduced(ss, ks[rows], h2, J)
            for i in np.flatnonzero(~self.patterns[p]):
                d = self.N + self.blocks[i]
                out[rows[:, None], d[None, :]] = self.own[i][None]
        return out


def _compress_steps(X2, nz, ne, ma, nw):
    """Velocity rows of a block of distinct steps (R2 layout) in the kernels' layouts: the rows over
    ``x = [z | e_k | F_k | 1 | e_{k+1}]`` and the columns of ``W_a``, ``W_c,k``, ``W_c,k+1``."""
    o = nz + 2 * ne
    oc = o + 1 + ma
    rows = compressed.compress_parts([(X2[:, :, :nz + ne], 0), (X2[:, :, o + 1:oc], nz + ne),
                                      (X2[:, :, o:o + 1], nz + ne + ma), (X2[:, :, nz + ne:o], nz + ne + ma + 1)])
    cols = [compressed.compress_parts([(X2[:, :, c0:c0 + c].transpose(0, 2, 1), 0)])
            for c0, c in ((o + 1, ma), (oc, nw), (oc + nw, nw))]
    return [rows] + cols


class GeneralOutputs(NamedTuple):
    """Every output of a general plan, compressed (:mod:`.compressed`).

    Attributes
    ----------
    rows : compressed.Rows
        ``nt ny`` rows over ``[z | e_k | F_k | 1]`` (``C``, ``D_r``, ``D_a``, ``d_0``).
    dc : compressed.Rows
        ``nt n_w`` columns of ``D_c`` (the outputs each correction touches).
    tf : compressed.Rows
        ``nt n_w`` rows: each contact point's linear tire force on the state (empty without a tire).
    TFe : ndarray (nt, n_w, 2)
        Its coefficients of the wheel's road elevation and slope.
    """

    rows: compressed.Rows
    dc: compressed.Rows
    tf: compressed.Rows
    TFe: np.ndarray


def _compress_outputs(om: OutputMap, tires, tf_rows):
    """One block of an output map in the compressed layouts of :class:`GeneralOutputs`."""
    G, ny, nz = om.C.shape
    D_a = om.D_a if om.D_a is not None else om.d_a[:, None]
    ne = om.D_r.shape[2]
    rows = compressed.compress_parts([(om.C, 0), (om.D_r, nz), (np.broadcast_to(D_a, (G,) + D_a.shape), nz + ne),
                                      (om.d_0[:, :, None], nz + ne + D_a.shape[1])])
    nw = om.D_c.shape[2]
    tf = np.zeros((G, nw, nz))
    TFe = np.zeros((G, nw, 2))
    for j in tires:
        tf[:, j] = om.C[:, tf_rows[j]]
        TFe[:, j] = om.D_r[:, tf_rows[j], 2 * j:2 * j + 2]
    return (rows, compressed.compress_parts([(om.D_c.transpose(0, 2, 1), 0)]), compressed.compress_parts([(tf, 0)]),
            TFe)


def _prepare_general(system, dt, x_start, t_after, positions, lift_off, quantities=None) -> Plan:
    """:func:`prepare` for any vehicle set (several contact points, speeds or actuators) or with lift-off.

    The step and output maps are kept compressed (:mod:`.compressed`), built block by block of time
    points; the plan's ``outputs`` carries the names and units (its matrices: :meth:`Plan.dense_outputs`)."""
    L = system.length
    x0 = system.wheel_positions([0.0], x_start)[0]
    if np.max(x0) >= L:
        raise ParameterError(f"a contact point starts at x = {np.max(x0):g} m, at or beyond the end of the span "
                             f"({L:g} m): that vehicle never reaches the span")
    t_end = _leave_time(system, x_start) + t_after
    nt = int(math.floor(t_end / dt + 1e-9)) + 1
    t = np.arange(nt) * dt
    x_c = x_start + system.speed * t
    X = system.wheel_positions(t, x_start)
    on_bridge = crossing_window(system, t, x_start)
    nz = system.n_state
    n = nz // 2
    h2 = 0.5 * dt
    vm = system.vehicle
    nw, ma = vm.n_wheels, vm.actuators.shape[1]
    ne = 2 * nw
    on_any = np.any((X >= 0.0) & (X <= L), axis=1)
    same = ~on_any[:-1] & ~on_any[1:]
    steps = np.flatnonzero(~same)
    if same.any():
        steps = np.r_[steps, np.flatnonzero(same)[0]]
    m = steps.size
    layout = _StepLayout(system, X, steps, h2)
    tires = [j for j in range(nw) if vm.wheels[j] is not None]
    cols = nz + 2 * ne + 1 + ma + 2 * nw
    sparts = ([], [], [], [])
    oparts = ([], [], [], [])
    names = units = D_a = d_a = tf_rows = None
    main = steps[:-1] if same.any() else steps  # increasing; the shared off-span step (last) after them

    def add_steps(ss, ks, sel):
        X2 = layout.fill(ss, ks, sel, h2, np.empty((sel.size, n, cols)))
        for q, r in enumerate(_compress_steps(X2, nz, ne, ma, nw)):
            sparts[q].append(r)

    for a in range(0, nt, PREPARE_BLOCK):
        e = min(a + PREPARE_BLOCK, nt)
        e1 = min(e + 1, nt)
        ss = state_space(system, x_c[a:e1], X[a:e1])
        k = e - a
        om = output_map(system, x_c[a:e], positions, X=X[a:e], quantities=quantities,
                        ss=StateSpace(A=ss.A[:k], B_r=ss.B_r[:k], f=ss.f[:k], b=ss.b, B=ss.B, B_c=ss.B_c[:k]))
        if names is None:
            names, units, d_a, D_a = om.names, om.units, om.d_a, om.D_a
            tf_rows = {j: om.names.index(numbered("tire_force", j + 1, len(tires))) for j in tires}
        for q, r in enumerate(_compress_outputs(om, tires, tf_rows)):
            oparts[q].append(r)
        sel = np.flatnonzero((main >= a) & (main < e))
        if sel.size:
            add_steps(ss, main[sel] - a, sel)
    if same.any():
        k0 = int(steps[-1])
        add_steps(state_space(system, x_c[k0:k0 + 2], X[k0:k0 + 2]), np.array([0]), np.array([m - 1]))
    rows = np.where(same, m - 1, np.cumsum(~same) - 1) if same.any() else np.arange(nt - 1)
    s0 = np.zeros((nz, nw))
    s0[system.n_modes:n] = vm.static_road_map().reshape(vm.n_dof, nw)
    share = compressed.share_equal_rows
    st = CSteps(rows=share(compressed.join_rows(sparts[0])), wa=compressed.join_rows(sparts[1]), wc0=compressed.join_rows(sparts[2]), wc1=compressed.join_rows(sparts[3]),
                row=rows.astype(np.int64), h2=h2, s0=s0, n=n, m=ma)
    outs = GeneralOutputs(rows=share(compressed.join_rows(oparts[0])), dc=compressed.join_rows(oparts[1]), tf=compressed.join_rows(oparts[2]),
                          TFe=np.concatenate(oparts[3]))
    out = OutputMap(names=names, C=None, D_r=None, d_a=d_a, d_0=None, units=units, D_a=D_a, D_c=None)
    return Plan(system=system, dt=dt, t=t, x_c=x_c, on_bridge=on_bridge, outputs=out, T_unique=np.zeros((0, n, nz)),
                Gr_unique=np.zeros((0, n, 2 * ne)), Fs_unique=np.zeros((0, n)), w_unique=np.zeros((0, n)),
                step_row=rows.astype(np.int64), z0_road=s0[:, 0].copy() if nw else np.zeros(nz), x_start=x_start,
                t_after=t_after, X=X, general=st, lift_off=lift_off, general_outputs=outs, positions=tuple(positions),
                position_quantities=None if quantities is None else tuple(quantities))


def prepare(
    system: CoupledSystem,
    dt: float | None = None,
    x_start: float | None = None,
    t_after: float = 1.0,
    positions=(),
    n_max_road: float = 0.0,
    strict: bool = False,
    lift_off: bool = False,
    position_quantities=None,
    lazy_outputs: bool = False,
) -> Plan:
    """Discretise a crossing once; the plan serves any number of cases.

    The wheel starts at ``x_start`` (m; the span is ``[0, L]``, a negative value
    starts on the approach road), leaves the span at ``x = L`` and the record
    continues for ``t_after`` seconds of free bridge vibration while the vehicle
    rolls on over the rigid road.

    Parameters
    ----------
    system : system.CoupledSystem
    dt : float, optional
        Time step, s. Default: :func:`default_dt` (passive base), which
        resolves the model's highest oscillatory frequency with
        ``MIN_STEPS_PER_PERIOD`` steps (road content ``v n_max_road`` included);
        a coarser explicit step warns (:func:`check_dt`).
    x_start : float, optional
        Initial contact position, m (<= 0 or on the span); default the system's
        (the first vehicle's of a fleet), else 0.
    t_after : float
        Free vibration time after the (last) wheel leaves, s (>= 0).
    positions : sequence of float
        Extra positions (m) where bridge displacement, moment, shear and deck acceleration are recorded.
    n_max_road : float
        Highest road spatial frequency, cycle/m (for the ``dt`` check).
    strict : bool
        A ``dt`` coarser than the accuracy rule is an error, not a warning.
    lift_off : bool
        Unilateral tires: a wheel whose contact force would turn tensile leaves
        the deck (docs/model.md §18). Plans of vehicles with several contact
        points or actuators, or with lift-off, run the general kernels
        (:mod:`vbikit.simulate.loop`); the record then runs until the last
        contact point leaves the span, and ``x_start`` is the position of the
        front contact point (of the first vehicle) at ``t = 0``.
    position_quantities : sequence of str, optional
        Which bridge quantities (``system.POSITION_QUANTITIES``) to record at
        ``positions`` (default all four): each output costs time in every step.
    lazy_outputs : bool
        Keep no output rows (``Plan.lazy_outputs``): a one-wheel plan then makes them block by block
        when they are read, and one crossing (:func:`simulate` with a batch of one) computes every
        output from the crossing's states after its time loop, with the same numbers; the rows of
        every step of a crossing with many ``positions`` would take gigabytes. Nor does it keep the
        step matrices: that crossing solves them span by span of its time loop (``Plan._step_spans``;
        84 MiB for every step of a 100 m crossing with 20 modes), and :attr:`Plan.steps` solves them
        all when another run asks. Plans of several contact points or lift-off keep their rows
        compressed anyway (the flag is ignored).

    Returns
    -------
    Plan
    """
    explicit = dt is not None
    dt = check_positive("simulation.dt", dt, "s") if explicit else default_dt(system, n_max_road)
    if x_start is None:
        x_start = 0.0 if system.x_start is None else system.x_start
    x_start = check_finite("simulation.x_start", x_start)
    t_after = check_nonnegative("simulation.t_after", t_after, "s")
    L, v = system.length, system.speed
    if x_start >= L:
        raise ParameterError(f"simulation.x_start = {x_start!r} m must be < the span length {L:g} m")
    if explicit:  # the default passes by construction (default_dt already solved the eigenvalues)
        check_dt(system, dt, n_max_road, strict=strict)
    if lift_off or not system.single:
        return _prepare_general(system, dt, x_start, t_after, positions, bool(lift_off), position_quantities)
    pq = None if position_quantities is None else tuple(position_quantities)
    t, x_c = time_grid(L, v, dt, x_start, t_after)
    nt = t.size
    on_bridge = (x_c >= 0.0) & (x_c <= L + 1e-9 * L)
    nz = system.n_state
    n = nz // 2
    h2 = 0.5 * dt
    steps, rows, _ = _distinct_steps(on_bridge)
    m = steps.size
    T = Gr = Fs = w = out = None
    if not lazy_outputs:
        T = np.empty((m, n, nz))
        Gr = np.empty((m, n, 4))
        Fs = np.empty((m, n))
        w = np.empty((m, n))
        # in blocks of time points: the state matrices of the whole crossing would be nt x nz x nz
        # (gigabytes for 40 modes at a fine step); block by block the same numbers, bit for bit
        for a, e, ss, sel, X2 in _step_blocks(system, x_c, steps, h2):
            k = e - a  # the output rows of every step, written into the whole crossing's arrays
            om = output_map(system, x_c[a:e], positions, quantities=position_quantities,
                            ss=StateSpace(A=ss.A[:k], B_r=ss.B_r[:k], f=ss.f[:k], b=ss.b))
            if out is None:
                out = replace(om, C=np.empty((nt,) + om.C.shape[1:]), D_r=np.empty((nt,) + om.D_r.shape[1:]),
                              d_0=np.empty((nt,) + om.d_0.shape[1:]))
            out.C[a:e], out.D_r[a:e], out.d_0[a:e] = om.C, om.D_r, om.d_0
            del om
            if X2 is not None:
                T[sel], Gr[sel], Fs[sel], w[sel] = X2[:, :, :nz], X2[:, :, nz:nz + 4], X2[:, :, nz + 4], \
                    X2[:, :, nz + 5]
            del ss, X2
    else:  # the names, units and actuator columns; the output rows are made block by block when read, and
        # the step rows by the crossing, span by span (Plan._step_spans)
        out = replace(output_map(system, x_c[:1], positions, quantities=position_quantities), C=None, D_r=None,
                      d_0=None, D_c=None)
    z0_road = np.zeros(nz)
    nb = system.n_modes
    z0_road[nb:n] = system.vehicle.static_road_map()
    return Plan(
        system=system, dt=dt, t=t, x_c=x_c, on_bridge=on_bridge, outputs=out,
        T_unique=T, Gr_unique=Gr, Fs_unique=Fs, w_unique=w, step_row=rows, z0_road=z0_road,
        x_start=x_start, t_after=t_after, positions=tuple(positions), position_quantities=pq,
        lazy_outputs=bool(lazy_outputs),
    )


def general_plan(plan: Plan) -> Plan:
    """The same crossing as a general plan (compressed maps, the one loop): ``plan`` itself if it is one.

    A one-wheel linear plan runs its fast kernels; a law that only the one loop runs (a state-space law,
    a clipped-optimal damper) runs on this twin, with the same time grid, outputs and numbers.

    Parameters
    ----------
    plan : Plan

    Returns
    -------
    Plan
        Kept in ``plan.cache`` (built once).
    """
    if plan.general is not None:
        return plan
    if plan.cache.general is None:
        plan.cache.general = _prepare_general(plan.system, plan.dt, plan.x_start, plan.t_after, plan.positions,
                                              False, plan.position_quantities)
    return plan.cache.general


@dataclass(frozen=True, eq=False)
class Statistics:
    """Window statistics of a batch of crossings, accumulated in the time loop.

    Window 0 is the on-bridge part (``0 <= x_c <= L``), window 1 the whole record.
    Fields can also be read by name, ``stats["sumsq"]``.

    Attributes
    ----------
    sum, sumsq, min, max : ndarray (2, ny, B)
        Sums, sums of squares, minima and maxima of every output (its unit; squared for ``sumsq``).
    neg : ndarray (2, ny, B) of int
        Number of negative samples.
    count : ndarray (2,)
        Samples per window.
    power : ndarray (2, 2, B)
        Sum of ``F_a (u_s' - u_u')`` and of its absolute value, W.
    """

    sum: np.ndarray
    sumsq: np.ndarray
    min: np.ndarray
    max: np.ndarray
    neg: np.ndarray
    count: np.ndarray
    power: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        """The statistic called ``name`` (a field name).

        Parameters
        ----------
        name : str
            One of ``keys()``.

        Returns
        -------
        ndarray
        """
        if name not in self.keys():
            raise KeyError(name)
        return getattr(self, name)

    def keys(self) -> tuple[str, ...]:
        """The statistics' names.

        Returns
        -------
        tuple of str
        """
        return ("sum", "sumsq", "min", "max", "neg", "count", "power")


@dataclass(frozen=True, eq=False)
class Results:
    """Outcome of a batch of crossings.

    Attributes
    ----------
    t, x_c, on_bridge : ndarray (nt,)
    names : tuple of str
        Output names (``system.OUTPUTS``), units in ``units``.
    histories : dict name -> ndarray (B, nt)
        Time histories of the stored outputs.
    stats : Statistics
        Window statistics (readable by name, ``stats["sumsq"]``).
    saturated : ndarray (B,) of int
        Steps at which the actuator force was clipped.
    """

    t: np.ndarray
    x_c: np.ndarray
    on_bridge: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    histories: dict
    stats: Statistics
    saturated: np.ndarray
    dt: float
    airborne: np.ndarray | None = None
    wheel_names: tuple[str, ...] = ()

    @property
    def batch(self) -> int:
        return self.stats["sumsq"].shape[2]

    def rms(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """RMS of every output, shape (B,) each (the output's unit).

        Parameters
        ----------
        window : {"bridge", "record"}
            On the bridge (0 <= x_c <= L) or the whole record.

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        n = self.stats["count"][wi]
        return {k: np.sqrt(self.stats["sumsq"][wi, i] / n) for i, k in enumerate(self.names)}

    def peak(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Peak absolute value of every output over the window, shape (B,) each.

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        return {
            k: np.maximum(np.abs(self.stats["max"][wi, i]), np.abs(self.stats["min"][wi, i]))
            for i, k in enumerate(self.names)
        }

    def mean(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Mean of every output over the window, shape (B,) each.

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        n = self.stats["count"][wi]
        return {k: self.stats["sum"][wi, i] / n for i, k in enumerate(self.names)}

    def minimum(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Minimum of every output over the window, shape (B,) each.

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        return {k: self.stats["min"][wi, i] for i, k in enumerate(self.names)}

    def negative_share(self, name: str, window: str = "bridge") -> np.ndarray:
        """Share of samples in the window where output ``name`` is negative.

        Parameters
        ----------
        name : str
            Output name (``names``).
        window : {"bridge", "record"}

        Returns
        -------
        ndarray (B,)
            Share, 0..1.
        """
        wi = _window(window)
        return self.stats["neg"][wi, self.names.index(name)] / self.stats["count"][wi]

    def airborne_share(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Share of the window's samples in which each tired contact point is off the deck (lift-off), (B,) each.

        Empty unless the crossing ran with ``lift_off``. Names ``airborne_share``
        (one wheel) or ``airborne_share_<w>`` (wheels numbered over the scenario).

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
            Share, 0..1.
        """
        if self.airborne is None:
            return {}
        wi = _window(window)
        n = self.stats["count"][wi]
        return {name: self.airborne[wi, j] / n for j, name in enumerate(self.wheel_names) if name}

    def actuator_power(self, window: str = "bridge") -> tuple[np.ndarray, np.ndarray]:
        """Mean actuator power ``F_a (u_s' - u_u')`` (W) and mean absolute power, each (B,).

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        mean, mean_abs : ndarray (B,)
            W.
        """
        wi = _window(window)
        n = self.stats["count"][wi]
        return self.stats["power"][wi, 0] / n, self.stats["power"][wi, 1] / n

    def to_dataframe(self, case: int | None = None):
        """The time histories as a pandas DataFrame (:func:`.frames.to_dataframe`).

        Parameters
        ----------
        case : int, optional
            One case of the batch (default: the only one, or every case).

        Returns
        -------
        pandas.DataFrame
            Index ``time`` (s), or ``(case, time)`` for several cases; columns ``x_c``, ``on_bridge``
            and the stored outputs by name; units in ``df.attrs["units"]``.
        """
        from .frames import to_dataframe

        return to_dataframe(self, case)

    def to_xarray(self, positions=None):
        """Histories and window statistics as an xarray Dataset (:func:`.frames.to_xarray`).

        Parameters
        ----------
        positions : sequence of float, optional
            The requested deck positions (m), for exact ``x`` coordinates.

        Returns
        -------
        xarray.Dataset
            Coordinates ``case``, ``time`` (s), ``x`` (m), ``window``; ``units`` on every variable.
        """
        from .frames import to_xarray

        return to_xarray(self, positions)


#: Peaks no vehicle on a road reaches: beyond them a response is taken as diverging (m/s^2, m).
IMPLAUSIBLE_PEAKS = {"body_acceleration": 1e3, "suspension_travel": 10.0, "tire_deflection": 10.0}
_FLOAT_MAX = float(np.finfo(float).max)


def _warn_if_diverging(names, s_min, s_max) -> None:
    """Warn (``AccuracyWarning``) when a response is not finite or beyond :data:`IMPLAUSIBLE_PEAKS`:
    an unstable closed loop (a feedback of the wrong sign) grows without bound."""
    peaks = np.maximum(np.abs(s_min[1]), np.abs(s_max[1]))  # (ny, B)
    lims = np.array([IMPLAUSIBLE_PEAKS.get(quantity(k), _FLOAT_MAX) for k in names])
    if peaks.size == 0 or np.all(peaks <= lims.reshape((-1,) + (1,) * (peaks.ndim - 1))):
        return  # every peak finite (inf and NaN fail <=) and within its limit: one test for the whole batch
    bad = []
    for i, k in enumerate(names):
        k = quantity(k)  # a numbered output (tire_deflection_2) has its quantity's limit
        peak = peaks[i]
        if not np.all(np.isfinite(peak)) or (k in IMPLAUSIBLE_PEAKS and np.any(peak > IMPLAUSIBLE_PEAKS[k])):
            bad.append(f"{k} (peak {np.max(peak):.3g} in {int(np.sum(~(peak <= IMPLAUSIBLE_PEAKS.get(k, np.inf))))} "
                       f"of {peak.size} cases)")
    if bad:
        warnings.warn("the response diverges or is not physical: " + ", ".join(bad)
                      + "; is the closed loop unstable (the sign of the feedback: F_a acts +1 on m_s, -1 on m_u)?",
                      AccuracyWarning, stacklevel=3)


def _window(window: str) -> int:
    if window in ("bridge", "on-bridge"):
        return 0
    if window in ("record", "whole"):
        return 1
    raise ParameterError(f"window = {window!r} must be 'bridge' or 'record'")


class _Selection(NamedTuple):
    """The outputs a run computes and stores (:func:`_outputs_of_run`)."""

    sel: list          # rows of the plan's output map
    names: tuple
    units: tuple
    stored: list       # names of the stored histories, in order
    store_idx: np.ndarray  # (ny,) row of each output in the histories, -1 if not stored
    i_act: int         # row of actuator_force (-1: absent), for the power
    i_vel: int         # row of suspension_velocity (-1: absent)


def _outputs_of_run(out: OutputMap, outputs, store) -> _Selection:
    """Which outputs of ``out`` a run computes (``outputs``: names, default all) and which histories it keeps
    (``store``: True for all, False/None for none, or names among the computed ones)."""
    sel = list(range(len(out.names))) if outputs is None else [out.index(o) for o in outputs]
    names = tuple(out.names[i] for i in sel)
    stored = list(names) if store is True else ([] if not store else list(store))
    for s_ in stored:
        if s_ not in names:
            raise ParameterError(f"stored output {s_!r} is not among the computed outputs {', '.join(names)}")
    store_idx = np.full(len(names), -1, dtype=np.int64)
    for j, s_ in enumerate(stored):
        store_idx[names.index(s_)] = j
    return _Selection(sel=sel, names=names, units=tuple(out.units[i] for i in sel), stored=stored,
                      store_idx=store_idx,
                      i_act=names.index("actuator_force") if "actuator_force" in names else -1,
                      i_vel=names.index("suspension_velocity") if "suspension_velocity" in names else -1)


def _simulate_callable(plan: Plan, E: np.ndarray, fn, store, outputs) -> Results:
    """Time loop for an arbitrary controller ``F_a = fn(z, x_c, r_c)`` (numpy, over the whole batch).

    The same trapezoidal step as the compiled kernel; the force at the new
    time level, implicit in the scheme, is found by one predictor
    (``F_{k+1} = F_k``) and one corrector evaluation of ``fn``. For a linear
    law this agrees with the exact implicit solution of :class:`Feedback` to
    O(dt^2); for linear controllers use :class:`Feedback`.
    """
    sel, names, units, stored, _, i_act, i_vel = _outputs_of_run(plan.outputs, outputs, store)  # checked before the loop
    Cy, Dr, da, d0 = plan.output_arrays(tuple(sel))
    nt, B = plan.nt, E.shape[2]

    def force(z, k):
        F = np.asarray(fn(z.T, float(plan.x_c[k]), E[k, 0]), dtype=float)
        if F.shape != (B,) or not np.all(np.isfinite(F)):
            raise ParameterError(f"the controller must return {B} finite actuator forces (N); got shape "
                                 f"{F.shape}{'' if np.all(np.isfinite(F)) else ' with NaN or inf'}")
        return F

    Tfull, Grfull, Fsfull, wfull = plan._full_rows()
    Y = np.zeros((len(names), B, nt))
    z = plan.z0_road[:, None] * E[0, 0][None, :]  # static equilibrium on the road under the wheel
    F = force(z, 0)
    for k in range(nt):
        Y[:, :, k] = Cy[k] @ z + Dr[k] @ E[k] + da[:, None] * F + d0[k][:, None]
        if k == nt - 1:
            break
        r = plan.step_row[k]
        wk = wfull[r][:, None]
        P = Tfull[r] @ z + Grfull[r] @ np.concatenate([E[k], E[k + 1]]) + Fsfull[r][:, None]
        P += wk * F
        Fn = force(P + wk * F, k + 1)
        Fn = force(P + wk * Fn, k + 1)
        z = P + wk * Fn
        F = Fn
    ny = len(names)
    s_sum, s_sq = np.zeros((2, ny, B)), np.zeros((2, ny, B))
    s_min, s_max = np.full((2, ny, B), np.inf), np.full((2, ny, B), -np.inf)
    s_neg, s_pow = np.zeros((2, ny, B), dtype=np.int64), np.zeros((2, 2, B))
    window_stats(Y, Record(win=plan.on_bridge.astype(np.bool_), store=np.full(ny, -1, dtype=np.int64), i_act=i_act,
                           i_vel=i_vel),
                 Accumulators(hist=np.zeros((0, B, nt)), s_sum=s_sum, s_sq=s_sq, s_min=s_min, s_max=s_max, s_neg=s_neg,
                              s_pow=s_pow, sat=np.zeros(B, dtype=np.int64), road_ok=np.zeros(B)))
    stats = Statistics(sum=s_sum, sumsq=s_sq, min=s_min, max=s_max, neg=s_neg,
                       count=np.array([plan.on_bridge.sum(), nt], dtype=float), power=s_pow)
    _warn_if_diverging(names, s_min, s_max)
    return Results(t=plan.t, x_c=plan.x_c, on_bridge=plan.on_bridge, names=names, units=units,
                   histories={s_: Y[names.index(s_)].copy() for s_ in stored}, stats=stats,
                   saturated=np.zeros(B, dtype=np.int64), dt=plan.dt)


def _lanes(b: int, widths: tuple = LANE_WIDTHS) -> tuple:
    """The batch kernel's ``lanes`` for a chunk of ``b`` cases: the narrowest of ``widths``
    that holds the chunk, else the widest."""
    return (0.0,) * next((w for w in widths if w >= b), widths[-1])


def _batch_kernel(kernel: str, b: int):
    """The batch kernel function and its ``lanes`` for a chunk of ``b`` cases (kernels.batch_kernel)."""
    if kernel != "portable":
        lanes = _lanes(b)
        fn = batch_kernel(kernel, len(lanes))
        if fn is not run_blocks:
            return fn, lanes
    return run_blocks, _lanes(b, PORTABLE_WIDTHS)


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


def simulate(
    plan: Plan,
    road=None,
    feedback: Feedback | None = None,
    store=True,
    chunk: int = 256,
    workers: int | None = None,
    outputs=None,
    kernel: str = "auto",
) -> Results:
    """Run a batch of crossings on a prepared plan.

    Parameters
    ----------
    plan : Plan
        From :func:`prepare`.
    road : road profile, tuple (r, r') of arrays (B, nt), or None
        Anything with ``on_grid(x0, dx, m) -> (r, r')`` (``road.HarmonicProfile``,
        ``road.MeasuredProfile``); ``None`` is a smooth road.
    feedback : Feedback, DamperFeedback, EstimatorFeedback, callable or None
        Linear actuator feedback for the batch (``control`` builds it; exact
        implicit treatment in the compiled loop; a ``system.PreviewFeedback``
        runs the controller's wheelbase-preview filter in the loop too, on
        plans of several contact points), a semi-active damper
        (:mod:`.semiactive`; one per actuator on general plans, in the one loop :mod:`.loop`, as a real
        actuator is), output feedback through a state estimator
        (LQG, :mod:`.estimator`; on general plans a law of the one loop, :mod:`.loop`), or any callable
        ``F_a = f(z, x_c, r_c)`` taking the states ``z`` (B, nz), the contact
        position (m) and the road elevation under the wheel ``r_c`` (B,) and
        returning ``F_a`` (B,) in N (a Python time loop, much
        slower; see :func:`_simulate_callable`); on a general plan without lift-off
        ``r`` is (B, n_w) with several contact points and ``F_a`` (B, m) with several
        actuators (:mod:`.callables`); ``None`` is passive.
        A Feedback's batch must be 1 or equal the road batch.
    store : bool or sequence of str
        Which output time histories to keep (``True``: all; ``False``: none,
        statistics only, as optimisation and studies need).
    chunk : int
        Cases per kernel call (bounds memory).
    workers : int, optional
        Threads running chunks in parallel (default: ``min(2, os.cpu_count())``).
    outputs : sequence of str, optional
        Compute only these outputs (default: all of ``plan.outputs``); fewer
        outputs make the time loop cheaper (tuning needs three).
    kernel : {"auto", "simd", "portable"}
        The batch kernel (:data:`~vbikit.simulate.kernels.KERNELS`): ``"auto"`` runs the
        SIMD-lane kernel where it compiles and passes its bit-for-bit self-check
        against the portable one, else the portable one; both give the same numbers.

    Returns
    -------
    Results
    """
    if kernel not in KERNELS:
        raise ParameterError(f"simulation kernel = {kernel!r} must be one of {', '.join(KERNELS)}")
    nw = min(2, _CPUS) if workers is None else workers
    if plan.general is not None:
        if isinstance(feedback, EstimatorFeedback) and not isinstance(feedback, GeneralEstimatorFeedback):
            raise ParameterError("this estimator (LQG) feedback was built for a one-wheel plan without lift-off; "
                                 "build it on the plan it runs on (control.LQG(...).feedback(plan))")
        return _simulate_general(plan, road, feedback, store, chunk, nw, outputs)
    if isinstance(feedback, PreviewFeedback):
        raise ParameterError("wheelbase preview needs a vehicle with two or more contact points (a general plan)")
    valve = isinstance(feedback, DamperFeedback) and feedback.actuator is not None and not feedback.actuator.ideal
    if isinstance(feedback, _LOOP_ONLY) or valve:  # laws the one-wheel kernels do not run: the same crossing, general
        return _simulate_general(general_plan(plan), road, feedback, store, chunk, nw, outputs)
    E_all = _road_inputs(plan, road, nw, check=False)  # checked below, by the batch kernel as it reads it
    if isinstance(feedback, DamperFeedback):
        _check_road(E_all)
        return _simulate_damper(plan, E_all, feedback, store, outputs, nw)
    if isinstance(feedback, EstimatorFeedback):
        _check_road(E_all)
        return _simulate_estimator(plan, E_all, feedback, store, outputs, nw)
    if isinstance(feedback, Feedback) and feedback.actuator is not None and not feedback.actuator.ideal:
        _check_road(E_all)
        return _simulate_actuated(plan, E_all, feedback, store, outputs, nw)
    if feedback is not None and not isinstance(feedback, Feedback):
        if not callable(feedback):
            raise ParameterError("feedback must be a system.Feedback, a callable F_a = f(z, x_c, r_c), or None")
        _check_road(E_all)
        return _simulate_callable(plan, E_all, feedback, store, outputs)
    Bc = 1 if feedback is None else feedback.batch
    Br = E_all.shape[2]
    if Br != Bc and 1 not in (Br, Bc):
        raise ParameterError(f"road batch ({Br}) and controller batch ({Bc}) must match or be 1")
    B = max(Br, Bc)
    if Br == 1 and B > 1:
        E_all = np.ascontiguousarray(np.broadcast_to(E_all, (plan.nt, 2, B)))
    Kg, kidx, kw, has_fb, flim = _gain_table(plan, feedback, B)
    sel, names, units, stored, store_idx, i_act, i_vel = _outputs_of_run(plan.outputs, outputs, store)
    ny = len(names)
    nt = plan.nt
    win = plan.on_bridge.astype(np.bool_)

    hist = [None]  # the histories (len(stored), B, nt): one chunk's own array, or filled chunk by chunk
    s_sum = np.zeros((2, ny, B))
    s_sq = np.zeros((2, ny, B))
    s_min = np.full((2, ny, B), np.inf)
    s_max = np.full((2, ny, B), -np.inf)
    s_neg = np.zeros((2, ny, B), dtype=np.int64)
    s_pow = np.zeros((2, 2, B))
    sat = np.zeros(B, dtype=np.int64)
    road_ok = np.zeros(B)

    g = _writable(Gains(table=Kg, idx=kidx, wts=kw, active=has_fb, limit=flim))
    rec = Record(win=win, store=store_idx, i_act=i_act, i_vel=i_vel)
    if plan.lazy_outputs and B == 1:  # one crossing of a plan without output rows: outputs from its states
        return _simulate_states(plan, E_all, g, sel, names, units, stored, rec)
    st = plan.steps
    oy = plan.output_arrays(tuple(sel))

    every = stored == list(names)  # all outputs stored, in order: the case kernel writes the histories in place

    def run(lo, hi):
        sl = slice(lo, hi)
        whole = (lo, hi) == (0, B)
        res = [a if whole else np.ascontiguousarray(a[..., sl]) for a in (s_sum, s_sq, s_min, s_max, s_neg, s_pow)]
        acc = Accumulators(np.empty((len(stored), hi - lo, nt)), *res, np.zeros(hi - lo, dtype=np.int64),
                           np.zeros(hi - lo))  # the kernels write every history value
        if hi - lo < SMALL_BATCH:
            gc = g._replace(table=np.ascontiguousarray(g.table[:, :, sl])) if has_fb else g
            Ec = np.ascontiguousarray(E_all[:, :, sl])
            _check_road(Ec)
            Y = acc.hist if every else np.empty((ny, hi - lo, nt))
            run_cases(st, oy, gc, Ec, Y, acc.sat, np.zeros(st.T.shape[2] + 1), 0, nt)
            window_stats(Y, rec, acc)
            if not every:
                for j, s_ in enumerate(stored):
                    acc.hist[j] = Y[names.index(s_)]
        else:  # reads its cases of E_all and Kg in place
            fn, lanes = batch[hi - lo]
            fn(st, oy, g, rec, E_all, lo, acc, lanes)
        if whole:
            hist[0] = acc.hist
        else:
            for a, r in zip((s_sum, s_sq, s_min, s_max, s_neg, s_pow), res):
                a[..., sl] = r
            hist[0][:, sl, :] = acc.hist
        sat[sl] = acc.sat
        road_ok[sl] = acc.road_ok

    bounds = _chunks(B, chunk, nw)
    # the batch kernel of each block width, chosen (and self-checked) before any thread starts
    batch = {hi - lo: _batch_kernel(kernel, hi - lo) for lo, hi in bounds if hi - lo >= SMALL_BATCH}
    if len(bounds) > 1:
        hist[0] = np.empty((len(stored), B, nt))
    _run_chunks(run, bounds, nw)
    _check_road(road_ok)

    count = np.array([win.sum(), nt], dtype=float)
    stats = Statistics(sum=s_sum, sumsq=s_sq, min=s_min, max=s_max, neg=s_neg, count=count, power=s_pow)
    _warn_if_diverging(names, s_min, s_max)
    return Results(
        t=plan.t, x_c=plan.x_c, on_bridge=plan.on_bridge, names=names, units=units,
        histories={s: hist[0][j] for j, s in enumerate(stored)}, stats=stats, saturated=sat, dt=plan.dt,
    )


def _state_rows(nt: int, nz: int) -> OutputRows:
    """Output rows that are the state itself and the actuator force, ``y = [z; F_a]``, at every one of ``nt``
    steps: one matrix seen through a zero stride (no memory per step)."""
    from numpy.lib.stride_tricks import as_strided

    R = np.zeros((nz + 1, nz))
    R[:nz] = np.eye(nz)
    d_a = np.zeros(nz + 1)
    d_a[nz] = 1.0
    Z3, Z2 = np.zeros((1, nz + 1, 2)), np.zeros((1, nz + 1))
    return OutputRows(C=as_strided(R, (nt, nz + 1, nz), (0,) + R.strides),
                      D_r=as_strided(Z3, (nt, nz + 1, 2), (0,) + Z3.strides[1:]), d_a=d_a,
                      d_0=as_strided(Z2, (nt, nz + 1), (0, Z2.strides[1])))


def _simulate_states(plan: Plan, E: np.ndarray, g: Gains, sel, names, units, stored, rec: Record) -> Results:
    """One crossing of a plan without output rows (``Plan.lazy_outputs``): the case kernel records the
    states and the actuator force, span by span of time points on the step rows of each span alone
    (:func:`~vbikit.simulate.kernels.run_cases` from ``k0`` to ``k1``, bit for bit one run), then every output is made from
    them block by block of time points.

    Each output is the kernel's own sum in the kernel's order,
    ``((d_0 + D_r,0 e_0) + D_r,1 e_1) + d_a F_a``, then ``+ C_j z_j`` for ``j = 0 .. nz - 1``, so the
    numbers are those of the plan with its rows, bit for bit; the memory is the states and the
    histories (nz + 1 + ny values per step), not the rows of every step (ny nz values per step) nor
    the step rows of every step (n (nz + 6) values per step on the span).
    """
    nt, nz = plan.nt, plan.system.n_state
    _check_road(E)
    Ec = np.ascontiguousarray(E[:, :, :1])
    Z = np.empty((nz + 1, 1, nt))
    sat = np.zeros(1, dtype=np.int64)
    oz, zF = _state_rows(nt, nz), np.zeros(nz + 1)
    ny = len(names)
    Y = np.empty((ny, 1, nt))
    idx = None if list(sel) == list(range(len(plan.outputs.names))) else list(sel)
    size = plan._output_block_size()

    def outputs_at(a, e, om, Z):
        e0, e1, F = Ec[a:e, 0, 0][:, None], Ec[a:e, 1, 0][:, None], Z[nz, 0, a:e][:, None]
        y = om.d_0 + om.D_r[:, :, 0] * e0
        y += om.D_r[:, :, 1] * e1
        y += om.d_a[None, :] * F
        for j in range(nz):
            y += om.C[:, :, j] * Z[j, 0, a:e][:, None]
        Y[:, 0, a:e] = y.T

    for a, e, st, ss in plan._step_spans():  # the step rows of one span at a time (none kept: Plan.lazy_outputs)
        run_cases(st, oz, g, Ec, Z, sat, zF, a, e)
        if ss is None:  # a plan with its step matrices: one span, the output rows block by block
            for a2, e2, om in plan.output_blocks(sel):
                outputs_at(a2, e2, om, Z)
            continue
        for a2 in range(a, e, size):  # the span's outputs from the span's own state space
            e2 = min(a2 + size, e)
            outputs_at(a2, e2, plan._lazy_block(a2, e2, idx, _points(ss, a2 - a, e2 - a)), Z)
        del ss
    del Z
    acc = Accumulators(hist=np.zeros((0, 1, nt)), s_sum=np.zeros((2, ny, 1)), s_sq=np.zeros((2, ny, 1)),
                       s_min=np.full((2, ny, 1), np.inf), s_max=np.full((2, ny, 1), -np.inf),
                       s_neg=np.zeros((2, ny, 1), dtype=np.int64), s_pow=np.zeros((2, 2, 1)), sat=sat,
                       road_ok=np.zeros(1))
    window_stats(Y, rec, acc)
    stats = Statistics(sum=acc.s_sum, sumsq=acc.s_sq, min=acc.s_min, max=acc.s_max, neg=acc.s_neg,
                       count=np.array([plan.on_bridge.sum(), nt], dtype=float), power=acc.s_pow)
    _warn_if_diverging(names, acc.s_min, acc.s_max)
    every = list(stored) == list(names)  # (1, nt) each, as the case kernel's histories
    histories = {s_: Y[j] for j, s_ in enumerate(stored)} if every else {s_: Y[names.index(s_)].copy()
                                                                         for s_ in stored}
    return Results(t=plan.t, x_c=plan.x_c, on_bridge=plan.on_bridge, names=names, units=units,
                   histories=histories, stats=stats, saturated=sat, dt=plan.dt)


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


#: Block width of the lane kernel of passive linear general crossings (:func:`.compressed.run_lanes`).
GENERAL_LANES = 64
#: Block widths of the lane kernel of linear feedback general crossings (:func:`.lanes_feedback.run_lanes_feedback`):
#: the wider for chunks of at least half its width (a 100-particle swarm: 2.4x faster than 16 lanes, measured).
FEEDBACK_LANES = (16, 64)


def _entries(rows, q):
    """Rows ``q`` of compressed ``rows`` as one contiguous set of entries: (ptr, idx, val)."""
    lo, cnt = rows.start[q], rows.end[q] - rows.start[q]
    ptr = np.zeros(q.size + 1, dtype=np.int64)
    np.cumsum(cnt, out=ptr[1:])
    take = np.arange(ptr[-1]) - np.repeat(ptr[:-1] - lo, cnt)
    return ptr, rows.idx[take], rows.val[take]


def _expand(rows, shape) -> np.ndarray:
    """The dense stack of matrices ``shape`` (P, R, Q) of compressed rows."""
    q = np.arange(rows.start.size)
    ptr, idx, val = _entries(rows, q)
    dense = np.zeros((int(np.prod(shape[:-1])), shape[-1]))
    dense[np.repeat(q, np.diff(ptr)), idx] = val
    return dense.reshape(shape)


def _select(rows, R: int, sel, pos=None):
    """Rows ``sel`` of every matrix (``R`` rows each) of compressed ``rows``; with ``pos`` (column -> new
    column, -1: dropped) the columns are renumbered and filtered too."""
    P = rows.start.size // R
    q = (np.arange(P)[:, None] * R + np.asarray(sel, dtype=np.int64)[None, :]).reshape(-1)
    ptr, idx, val = _entries(rows, q)
    if pos is not None:
        new = pos[idx]
        keep = new >= 0
        kept = np.zeros(q.size + 1, dtype=np.int64)
        np.cumsum(np.bincount(np.repeat(np.arange(q.size), np.diff(ptr))[keep], minlength=q.size), out=kept[1:])
        ptr, idx, val = kept, new[keep].astype(np.int32), val[keep]
    return compressed.Rows(start=ptr[:-1], end=ptr[1:], idx=idx, val=val)


def _compressed_steps(plan: Plan) -> CSteps:
    """The distinct steps of a general plan (compressed in :func:`prepare`)."""
    return plan.general


def _compressed_outputs(plan: Plan, sel: list) -> COutputs:
    """The outputs ``sel`` of a general plan, compressed (selected once, kept in the plan's cache)."""
    key = ("compressed-outputs", tuple(sel))
    if key not in plan.cache.outputs:
        go = plan.general_outputs
        ny = len(plan.outputs.names)
        nw = plan.system.vehicle.n_wheels
        if list(sel) == list(range(ny)):
            oy = COutputs(rows=go.rows, dc=go.dc, ny=ny)
        else:
            pos = np.full(ny, -1, dtype=np.int64)
            pos[np.asarray(sel, dtype=np.int64)] = np.arange(len(sel))
            oy = COutputs(rows=compressed.share_equal_rows(_select(go.rows, ny, sel)), dc=_select(go.dc, nw, np.arange(nw), pos),
                          ny=len(sel))
        plan.cache.outputs[key] = oy
    return plan.cache.outputs[key]


def _compressed_contact(plan: Plan) -> CContact:
    """The linear tire force of every contact point, compressed."""
    vm = plan.system.vehicle
    go = plan.general_outputs
    return CContact(on=bool(plan.lift_off), tf=go.tf, TFe=go.TFe, W=vm.loads.astype(float),
                    tire=np.array([w is not None for w in vm.wheels], dtype=np.bool_))


def _simulate_general(plan: Plan, road, feedback, store, chunk: int, workers: int, outputs,
                      trace: np.ndarray | None = None) -> Results:
    """:func:`simulate` on a general plan (:func:`_prepare_general`): the one loop (:mod:`.loop`, any law as data)
    or the lane kernels of batches of linear crossings (their dense reference kernel is the tests':
    tests/dense_reference.py)."""
    if feedback is not None and callable(feedback) and not _is_law(feedback):
        return _simulate_callable_general(plan, road, feedback, store, outputs, workers)
    E_all = _road_inputs_general(plan, road, workers)
    Bc = 1 if feedback is None else feedback.batch
    Br = E_all.shape[2]
    if Br != Bc and 1 not in (Br, Bc):
        raise ParameterError(f"road batch ({Br}) and controller batch ({Bc}) must match or be 1")
    B = max(Br, Bc)
    if Br == 1 and B > 1:
        E_all = np.ascontiguousarray(np.broadcast_to(E_all, E_all.shape[:2] + (B,)))
    plain = (type(feedback) is Feedback  # a linear state feedback, ideal actuator: the lane kernel serves its batches
             and (feedback.actuator is None or feedback.actuator.ideal))
    g = _general_gains(plan, feedback if plain else None, B)
    law = laws.law_data(plan, feedback, B, _law_context(plan))
    sel, names, units, stored, store_idx, _, _ = _outputs_of_run(plan.outputs, outputs, store)
    nt = plan.nt
    rec = _general_record(plan, names, store_idx)
    st, oy, ct = _compressed_steps(plan), _compressed_outputs(plan, sel), _compressed_contact(plan)
    lanes = (feedback is None and not plan.lift_off)
    fb_lanes = (plain and not plan.lift_off)  # linear feedback: the tuning swarm
    accs = _general_accumulators(len(stored), len(names), plan.system.vehicle.n_wheels, B, nt)

    def run(lo, hi):
        sl = slice(lo, hi)
        part = GAccumulators(*(np.zeros(a.shape[:-1] + (hi - lo,), dtype=a.dtype) if i != 0 else
                               np.zeros((a.shape[0], hi - lo, nt)) for i, a in enumerate(accs)))
        gc = g._replace(table=np.ascontiguousarray(g.table[..., sl])) if g.active else g
        Ec = np.ascontiguousarray(E_all[:, :, sl])
        if lanes and hi - lo >= SMALL_BATCH:
            compressed.run_lanes(st, oy, rec, Ec, part, (0.0,) * GENERAL_LANES)
        elif fb_lanes and hi - lo >= SMALL_BATCH:
            width = FEEDBACK_LANES[1] if hi - lo >= FEEDBACK_LANES[1] // 2 else FEEDBACK_LANES[0]
            run_lanes_feedback(st, oy, gc, rec, Ec, part, (0.0,) * width)
        else:
            tr = np.zeros((0, 0, 0)) if trace is None else np.zeros((hi - lo,) + trace.shape[1:])
            run_law_cases(st, oy, ct, _law_cases(law, lo, hi, tr), rec, Ec, part)
            if trace is not None:
                trace[sl] = tr
        accs.hist[:, sl] = part.hist
        for a, p in zip(accs[1:], part[1:]):
            a[..., sl] = p

    _run_chunks(run, _chunks(B, chunk, workers), workers)
    return _general_results(plan, names, units, stored, accs)


def _simulate_callable_general(plan: Plan, road, fn, store, outputs, workers: int) -> Results:
    """:func:`simulate` of a general plan under a controller given as a Python function (:mod:`.callables`:
    the loop's step in numpy, the new level's force by predictor and corrector)."""
    if plan.lift_off:
        raise ParameterError("a controller given as a Python function runs without lift-off (the unilateral "
                             "tires need the loop's implicit solve): prepare the plan with lift_off=False, or give "
                             "the law as data (control.StateSpaceLaw)")
    if plan.system.vehicle.actuators.shape[1] == 0:
        raise ParameterError("feedback needs a vehicle with actuators; this one has none")
    sel, names, units, stored, store_idx, _, _ = _outputs_of_run(plan.outputs, outputs, store)
    E = _road_inputs_general(plan, road, workers)
    Y = callables.run_python_law(_compressed_steps(plan), _compressed_outputs(plan, sel), E, plan.x_c, fn)
    ny, B, nt = Y.shape
    acc = Accumulators(hist=np.zeros((0, B, nt)), s_sum=np.zeros((2, ny, B)), s_sq=np.zeros((2, ny, B)),
                       s_min=np.full((2, ny, B), np.inf), s_max=np.full((2, ny, B), -np.inf),
                       s_neg=np.zeros((2, ny, B), dtype=np.int64), s_pow=np.zeros((2, 2, B)),
                       sat=np.zeros(B, dtype=np.int64), road_ok=np.zeros(B))
    window_stats(Y, Record(win=plan.on_bridge.astype(np.bool_), store=np.full(ny, -1, dtype=np.int64), i_act=-1,
                           i_vel=-1), acc)
    rec = _general_record(plan, names, store_idx)
    pw = sum((Y[a] * Y[v] for a, v in zip(rec.p_act, rec.p_vel)), np.zeros((B, nt)))  # actuator power, W
    for w, steps in enumerate((rec.win, np.ones(nt, dtype=bool))):
        acc.s_pow[w, 0] = pw[:, steps].sum(axis=1)
        acc.s_pow[w, 1] = np.abs(pw[:, steps]).sum(axis=1)
    stats = Statistics(sum=acc.s_sum, sumsq=acc.s_sq, min=acc.s_min, max=acc.s_max, neg=acc.s_neg,
                       count=np.array([plan.on_bridge.sum(), nt], dtype=float), power=acc.s_pow)
    _warn_if_diverging(names, acc.s_min, acc.s_max)
    vm = plan.system.vehicle
    tires = [j for j in range(vm.n_wheels) if vm.wheels[j] is not None]
    wheel_names = tuple(numbered("airborne_share", j + 1, len(tires)) if vm.wheels[j] is not None else ""
                        for j in range(vm.n_wheels))
    return Results(t=plan.t, x_c=plan.x_c, on_bridge=plan.on_bridge, names=names, units=units,
                   histories={s_: Y[names.index(s_)].copy() for s_ in stored}, stats=stats, saturated=acc.sat,
                   dt=plan.dt, wheel_names=wheel_names)


def _general_accumulators(ns: int, ny: int, nw: int, B: int, nt: int) -> GAccumulators:
    """Zeroed accumulators of ``B`` cases: ``ns`` stored of ``ny`` outputs, ``nw`` contact points, ``nt`` steps."""
    return GAccumulators(hist=np.zeros((ns, B, nt)), s_sum=np.zeros((2, ny, B)), s_sq=np.zeros((2, ny, B)),
                         s_min=np.zeros((2, ny, B)), s_max=np.zeros((2, ny, B)),
                         s_neg=np.zeros((2, ny, B), dtype=np.int64), s_pow=np.zeros((2, 2, B)),
                         sat=np.zeros(B, dtype=np.int64), air=np.zeros((2, nw, B), dtype=np.int64))


def _general_record(plan: Plan, names: tuple, store_idx: np.ndarray) -> GRecord:
    """What a general crossing records of the outputs ``names``: the window, the stored rows, the actuator
    power pairs (actuator a with the suspension velocity of the same number) and the contact and tire force
    rows of each contact point."""
    vm = plan.system.vehicle
    nwh = vm.n_wheels
    acts = [i for i, k in enumerate(names) if k.startswith("actuator_force")]
    vels = [i for i, k in enumerate(names) if k.startswith("suspension_velocity")]
    pairs = list(zip(acts, vels)) if len(acts) == len(vels) else []
    tires = [j for j in range(nwh) if vm.wheels[j] is not None]
    tf_names = [numbered("tire_force", j + 1, len(tires)) for j in range(nwh)]
    cf_names = [numbered("contact_force", j + 1, nwh) for j in range(nwh)]
    return GRecord(win=plan.on_bridge.astype(np.bool_), store=store_idx,
                   p_act=np.array([a for a, _ in pairs], dtype=np.int64),
                   p_vel=np.array([v for _, v in pairs], dtype=np.int64),
                   n_row=np.array([names.index(k) if k in names else -1 for k in cf_names], dtype=np.int64),
                   t_row=np.array([names.index(tf_names[j]) if j in tires and tf_names[j] in names else -1
                                   for j in range(nwh)], dtype=np.int64))


def _general_results(plan: Plan, names: tuple, units: tuple, stored: list, accs: GAccumulators) -> Results:
    """The :class:`Results` of a general crossing from its accumulators (a warning if an output diverged)."""
    vm = plan.system.vehicle
    nwh = vm.n_wheels
    tires = [j for j in range(nwh) if vm.wheels[j] is not None]
    count = np.array([plan.on_bridge.sum(), plan.nt], dtype=float)
    stats = Statistics(sum=accs.s_sum, sumsq=accs.s_sq, min=accs.s_min, max=accs.s_max, neg=accs.s_neg, count=count,
                       power=accs.s_pow)
    _warn_if_diverging(names, accs.s_min, accs.s_max)
    wheel_names = tuple(numbered("airborne_share", j + 1, len(tires)) if vm.wheels[j] is not None else ""
                        for j in range(nwh))
    return Results(t=plan.t, x_c=plan.x_c, on_bridge=plan.on_bridge, names=names, units=units,
                   histories={s_: accs.hist[j] for j, s_ in enumerate(stored)}, stats=stats, saturated=accs.sat,
                   dt=plan.dt, airborne=accs.air if plan.lift_off else None, wheel_names=wheel_names)


def _law_cases(law: LawData, lo: int, hi: int, trace: np.ndarray) -> LawData:
    """The law's case arrays of the cases ``lo:hi`` (contiguous), its trace buffer set."""
    def cut(a):
        return np.ascontiguousarray(a[..., lo:hi])

    return law._replace(C=cut(law.C), D=cut(law.D), CLB=cut(law.CLB), c_min=cut(law.c_min), c_max=cut(law.c_max),
                        trace=trace, noise=cut(law.noise) if law.noise.shape[0] else law.noise)


#: Laws that only the one loop runs (on a one-wheel plan, through :func:`general_plan`).
_LOOP_ONLY = (StateSpaceLaw, PassiveFeedback)


def _is_law(feedback) -> bool:
    """``feedback`` is data the one loop runs (a registered law type)."""
    return any(k in laws.LAWS for k in type(feedback).__mro__)


def _law_context(plan: Plan) -> laws.LawContext:
    """What the law builders read of ``plan``: its gain tables and compressed output rows."""
    return laws.LawContext(gains=lambda fb, B: _general_gains(plan, fb, B),
                           outputs=lambda sel: _compressed_outputs(plan, sel), writable=_writable,
                           noise=lambda fb, B: _sensor_noise(plan, fb, 0, B))


class PreviewTrace(NamedTuple):
    """The preview filter's states along a crossing (:func:`preview_trace`).

    Attributes
    ----------
    xi : ndarray (B, n_f, nt)
        The filter states at every step, m (a chain's states approximate the road between the axles).
    results : Results
        The crossing's results.
    """

    xi: np.ndarray
    results: Results


def preview_trace(plan: Plan, road, feedback: PreviewFeedback, store=True, outputs=None,
                  workers: int | None = None) -> PreviewTrace:
    """Run a crossing with wheelbase preview as :func:`simulate` does and keep the filter's states.

    Parameters
    ----------
    plan : Plan
        A general plan (a vehicle with two or more contact points).
    road : as for :func:`simulate`
    feedback : system.PreviewFeedback
    store, outputs, workers : as for :func:`simulate`

    Returns
    -------
    PreviewTrace
    """
    if plan.general is None or not isinstance(feedback, PreviewFeedback):
        raise ParameterError("preview_trace needs a general plan and a system.PreviewFeedback "
                             "(control.MultiLQR(preview=p, ...).feedback(plan))")
    nw = min(2, os.cpu_count() or 1) if workers is None else workers
    E = _road_inputs_general(plan, road, nw)
    B = max(E.shape[2], feedback.batch)
    tr = np.zeros((B, feedback.A_f.shape[0], plan.nt))
    res = _simulate_general(plan, E, feedback, store, 256, nw, outputs, trace=tr)
    return PreviewTrace(xi=tr, results=res)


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


def _run_case_kernel(plan: Plan, E: np.ndarray, B: int, store, outputs, workers: int, kernel) -> Results:
    """Run ``kernel(st, oy, cy, rec, lo, hi, E_chunk, acc)`` over chunks of cases (statistics in the kernel's loop)."""
    sel, names, units, stored, store_idx, i_act, i_vel = _outputs_of_run(plan.outputs, outputs, store)
    if E.shape[2] != B:
        E = np.ascontiguousarray(np.broadcast_to(E, (plan.nt, 2, B)))
    oy = plan.output_arrays(tuple(sel))
    cy = plan.cache.columns.get(tuple(sel))
    if cy is None:
        cy = plan.cache.columns[tuple(sel)] = columns(oy.C)
    st = plan.steps
    ny, nt = len(names), plan.nt
    acc = Accumulators(hist=np.empty((len(stored), B, nt)), s_sum=np.zeros((2, ny, B)), s_sq=np.zeros((2, ny, B)),
                       s_min=np.zeros((2, ny, B)), s_max=np.zeros((2, ny, B)),
                       s_neg=np.zeros((2, ny, B), dtype=np.int64), s_pow=np.zeros((2, 2, B)),
                       sat=np.zeros(B, dtype=np.int64), road_ok=np.zeros(B))
    rec = Record(win=np.ascontiguousarray(plan.on_bridge, dtype=np.bool_), store=store_idx, i_act=i_act, i_vel=i_vel)

    def run(lo, hi):
        if (lo, hi) == (0, B):
            kernel(st, oy, cy, rec, lo, hi, E, acc)
            return
        sl = slice(lo, hi)
        part = Accumulators(*(np.ascontiguousarray(a[..., sl]) if i else np.empty((len(stored), hi - lo, nt))
                              for i, a in enumerate(acc)))
        kernel(st, oy, cy, rec, lo, hi, np.ascontiguousarray(E[:, :, sl]), part)
        for i, (a, p) in enumerate(zip(acc, part)):
            if i:
                a[..., sl] = p
            else:
                a[:, sl] = p

    _run_chunks(run, _chunks(B, 64, workers), workers)
    return _case_results(plan, names, units, stored, acc)


def _chunks(B: int, cap: int, workers: int) -> list[tuple[int, int]]:
    """``(lo, hi)`` of the chunks of a batch of ``B`` cases: one per worker, at most ``cap`` cases each."""
    chunk = max(1, min(cap, -(-B // max(workers, 1))))
    return [(lo, min(lo + chunk, B)) for lo in range(0, B, chunk)]


def _run_chunks(run, bounds, workers: int) -> None:
    """``run(lo, hi)`` of every chunk: in turn, or on ``workers`` threads (the kernels release the GIL)."""
    if len(bounds) == 1 or workers <= 1:
        for lo, hi in bounds:
            run(lo, hi)
    else:
        with ThreadPoolExecutor(max_workers=workers) as ex:
            list(ex.map(lambda b: run(*b), bounds))


def _case_results(plan: Plan, names, units, stored, acc: Accumulators) -> Results:
    """The :class:`Results` of a case kernel's accumulators (statistics over both windows, stored histories)."""
    stats = Statistics(sum=acc.s_sum, sumsq=acc.s_sq, min=acc.s_min, max=acc.s_max, neg=acc.s_neg,
                       count=np.array([plan.on_bridge.sum(), plan.nt], dtype=float), power=acc.s_pow)
    _warn_if_diverging(names, acc.s_min, acc.s_max)
    return Results(t=plan.t, x_c=plan.x_c, on_bridge=plan.on_bridge, names=names,
                   units=units, histories={s_: acc.hist[j] for j, s_ in enumerate(stored)},
                   stats=stats, saturated=acc.sat, dt=plan.dt)


def _writable(bundle):
    """``bundle`` (a kernel's NamedTuple) with every read-only array replaced by a writable copy: numba
    compiles a kernel once per argument type, and a read-only view (``np.broadcast_to``) is another type."""
    new = {k: np.array(v) for k, v in bundle._asdict().items() if isinstance(v, np.ndarray) and not v.flags.writeable}
    return bundle._replace(**new) if new else bundle


def _batch(E: np.ndarray, Bc: int) -> int:
    Br = E.shape[2]
    if Br != Bc and 1 not in (Br, Bc):
        raise ParameterError(f"road batch ({Br}) and controller batch ({Bc}) must match or be 1")
    return max(Br, Bc)


def _simulate_damper(plan: Plan, E: np.ndarray, fb: DamperFeedback, store, outputs, workers: int) -> Results:
    """:func:`simulate` under a semi-active damper (:mod:`.semiactive`)."""
    nz = plan.system.n_state
    if fb.g.shape[1] != nz or fb.s.shape != (nz,):
        raise ParameterError(f"damper gains must have shape (B, {nz}) and the velocity row ({nz},); "
                             f"got {fb.g.shape} and {fb.s.shape}")
    B = _batch(E, fb.batch)
    # writable copies: a read-only view would compile the kernels a second time (one signature each)
    g = np.array(np.broadcast_to(fb.g, (B, nz)), dtype=float, order="C")
    cmin = np.array(np.broadcast_to(fb.c_min, (B,)), dtype=float)
    cmax = np.array(np.broadcast_to(fb.c_max, (B,)), dtype=float)
    sv = np.array(fb.s, dtype=float)
    lim = -1.0 if fb.force_limit is None else float(fb.force_limit)
    cols = np.flatnonzero(np.any(g != 0.0, axis=0) | (fb.s != 0.0)).astype(np.int64)

    if B < SMALL_BATCH:
        def kernel(st, oy, cy, rec, lo, hi, Ec, acc):
            run_damper(st, oy, cy, Damper(g=g[lo:hi], s=sv, c_min=cmin[lo:hi], c_max=cmax[lo:hi], limit=lim,
                                          cols=cols), rec, Ec, acc)

        return _run_case_kernel(plan, E, B, store, outputs, workers, kernel)
    return _damper_blocks(plan, np.ascontiguousarray(np.broadcast_to(E, (plan.nt, 2, B))),
                          Damper(g=g, s=sv, c_min=cmin, c_max=cmax, limit=lim, cols=cols), store, outputs, workers)


def _damper_blocks(plan: Plan, E: np.ndarray, dm: Damper, store, outputs, workers: int) -> Results:
    """A batch of damper crossings in blocks of cases (:func:`.semiactive.run_damper_blocks`), chunks on threads."""
    sel, names, units, stored, store_idx, i_act, i_vel = _outputs_of_run(plan.outputs, outputs, store)
    ny, nt, B = len(names), plan.nt, E.shape[2]
    rec = Record(win=plan.on_bridge.astype(np.bool_), store=store_idx, i_act=i_act, i_vel=i_vel)
    oy = plan.output_arrays(tuple(sel))
    st = plan.steps
    acc = Accumulators(hist=np.empty((len(stored), B, nt)), s_sum=np.zeros((2, ny, B)), s_sq=np.zeros((2, ny, B)),
                       s_min=np.zeros((2, ny, B)), s_max=np.zeros((2, ny, B)), s_neg=np.zeros((2, ny, B), dtype=np.int64),
                       s_pow=np.zeros((2, 2, B)), sat=np.zeros(B, dtype=np.int64), road_ok=np.zeros(B))
    lanes = _lanes(-(-B // max(workers, 1)), PORTABLE_WIDTHS)

    def run(lo, hi):
        sl = slice(lo, hi)
        part = Accumulators(*(np.ascontiguousarray(a[..., sl]) if i else np.empty((len(stored), hi - lo, nt))
                              for i, a in enumerate(acc)))
        run_damper_blocks(st, oy, dm._replace(g=dm.g[sl], c_min=dm.c_min[sl], c_max=dm.c_max[sl]), rec,
                          np.ascontiguousarray(E[:, :, sl]), part, lanes)
        for a, p in zip(acc, part):
            if a.ndim == 3 and a.shape[1] == B and a is acc.hist:
                a[:, sl] = p
            else:
                a[..., sl] = p

    _run_chunks(run, _chunks(B, B, workers), workers)
    return _case_results(plan, names, units, stored, acc)


def _act(plan: Plan, ac) -> Act:
    """The kernels' :class:`~.actuator.Act` of a ``system.Actuator`` on the plan's step."""
    a = 0.0 if ac.bandwidth is None else math.exp(-plan.dt * 2.0 * math.pi * ac.bandwidth)
    return Act(a=a, rate=-1.0 if ac.rate_limit is None else ac.rate_limit * plan.dt,
               sample=sample_instants(plan, ac.sample_rate), delay=int(ac.delay))


def _simulate_actuated(plan: Plan, E: np.ndarray, fb: Feedback, store, outputs, workers: int) -> Results:
    """:func:`simulate` of linear feedback through a real actuator (:mod:`.actuator`)."""
    B = _batch(E, fb.batch)
    Kg, kidx, kw, _, flim = _gain_table(plan, fb, B)
    act = _act(plan, fb.actuator)

    def kernel(st, oy, cy, rec, lo, hi, Ec, acc):
        g = _writable(Gains(table=np.ascontiguousarray(Kg[:, :, lo:hi]), idx=kidx, wts=kw, active=True, limit=flim))
        run_actuated(st, oy, cy, g, act, rec, Ec, acc)

    return _run_case_kernel(plan, E, B, store, outputs, workers, kernel)


def _estimator_bundle(plan: Plan, fb: EstimatorFeedback, B: int) -> tuple:
    """The parts of the kernel's :class:`~.estimator.Estimator` shared by every chunk, checked against the plan."""
    nz = plan.system.n_state
    if fb.C_y.shape[0] != plan.nt or fb.C_y.shape[2] != nz:
        raise ParameterError(f"estimator feedback sensor rows have shape {fb.C_y.shape}; this plan needs "
                             f"({plan.nt}, p, {nz}): build the feedback on the plan it runs on")
    K = np.ascontiguousarray(np.broadcast_to(fb.K, (B, fb.K.shape[1])))
    sensors = OutputRows(C=fb.C_y, D_r=fb.D_y, d_a=fb.d_y, d_0=fb.d_0y)
    cached = plan.cache.columns.get("sensors")  # (rows, their columns): the last feedback's
    if cached is None or cached[0] is not fb.C_y:
        cached = plan.cache.columns["sensors"] = (fb.C_y, columns(fb.C_y))
    lim = -1.0 if fb.force_limit is None else float(fb.force_limit)
    return K, sensors, cached[1], lim


def _sensor_noise(plan: Plan, fb: EstimatorFeedback, lo: int, hi: int) -> np.ndarray:
    """``fb.noise(range(lo, hi), plan.nt)``, the same numbers; the noise of the first :data:`NOISE_CACHE_CASES`
    cases is kept in the plan's cache (shared by the crossings of a swarm; the kernels only read it)."""
    std = fb.noise_std
    parts = []
    for b in range(lo, hi):
        c = fb.noise_case(b)
        key = (type(fb).__name__, int(fb.seed), c, std.tobytes())  # (a convoy's feedback draws per vehicle)
        v = plan.cache.noise.get(key)
        if v is None:
            v = fb.noise([b], plan.nt)[0]  # the feedback's own draw (one source of the noise)
            if c < NOISE_CACHE_CASES:
                if len(plan.cache.noise) >= 4 * NOISE_CACHE_CASES:  # noise levels change (a study): keep it bounded
                    plan.cache.noise.clear()
                plan.cache.noise[key] = v
        parts.append(v)
    return parts[0][None] if len(parts) == 1 else np.stack(parts)


def _simulate_estimator(plan: Plan, E: np.ndarray, fb: EstimatorFeedback, store, outputs, workers: int,
                        trace: np.ndarray | None = None) -> Results:
    """:func:`simulate` under output feedback through a state estimator (:mod:`.estimator`), through a real
    actuator if it has one."""
    B = _batch(E, fb.batch)
    K, sensors, scols, lim = _estimator_bundle(plan, fb, B)
    act = _ideal_actuator(plan.nt) if fb.actuator is None or fb.actuator.ideal else _act(plan, fb.actuator)

    def kernel(st, oy, cy, rec, lo, hi, Ec, acc):
        tr = np.zeros((0, 0, 0)) if trace is None else np.zeros((hi - lo, trace.shape[1], plan.nt))
        es = _writable(Estimator(Phi=fb.Phi, G0=fb.Gamma0, G1=fb.Gamma1, K=K[lo:hi], sensors=sensors, scols=scols,
                                 noise=_sensor_noise(plan, fb, lo, hi), index=fb.index, C_f=fb.C_f, d_f=fb.d_f,
                                 limit=lim, trace=tr))
        run_estimator_actuated(st, oy, cy, es, act, rec, Ec, acc)
        if trace is not None:
            trace[lo:hi] = tr

    return _run_case_kernel(plan, E, B, store, outputs, workers, kernel)


class EstimatorTrace(NamedTuple):
    """What the filter of an LQG crossing saw and estimated (:func:`estimator_trace`).

    Attributes
    ----------
    x_hat : ndarray (B, m, nt)
        The estimate of each filter state (``EstimatorFeedback.index``: its column of ``z``, -1 the road).
    innovation : ndarray (B, p, nt)
        ``y_k - C_f x_hat_k - d_f F_k``, in each sensor's unit.
    results : Results
        The crossing's results.
    """

    x_hat: np.ndarray
    innovation: np.ndarray
    results: Results


def estimator_trace(plan: Plan, road, feedback: EstimatorFeedback, store=True, outputs=None,
                    workers: int | None = None) -> EstimatorTrace:
    """Run an LQG crossing as :func:`simulate` does and keep the filter's estimate and innovations.

    Parameters
    ----------
    plan : Plan
        Any plan: a one-wheel one (the estimator kernel) or a general one (the one loop: several axles,
        vehicles, lift-off; ``feedback`` a ``system.GeneralEstimatorFeedback``, whose estimate is the law's
        states and whose innovations are formed from the crossing's sensor outputs, their noise and the
        applied forces).
    road : as for :func:`simulate`
    feedback : system.EstimatorFeedback
    store, outputs, workers : as for :func:`simulate`

    Returns
    -------
    EstimatorTrace
    """
    if plan.general is not None:
        return _general_estimator_trace(plan, road, feedback, store, outputs, workers)
    if not isinstance(feedback, EstimatorFeedback):
        raise ParameterError("estimator_trace needs a system.EstimatorFeedback (control.LQG(...).feedback(plan))")
    nw = min(2, _CPUS) if workers is None else workers
    E = _road_inputs(plan, road, nw)
    B = _batch(E, feedback.batch)
    m, p = feedback.Phi.shape[0], len(feedback.sensors)
    tr = np.zeros((B, m + p, plan.nt))
    res = _simulate_estimator(plan, E, feedback, store, outputs, nw, trace=tr)
    return EstimatorTrace(x_hat=tr[:, :m], innovation=tr[:, m:], results=res)


def _general_estimator_trace(plan: Plan, road, feedback, store, outputs, workers) -> EstimatorTrace:
    """:func:`estimator_trace` on a general plan: the loop's trace of the law's states is the estimate
    ``x_hat_k``; the innovation ``y_k - C_f x_hat_k - d_f F_k`` from the sensors' outputs plus their noise (the
    law's measurements) and the actuator forces of the crossing."""
    if not isinstance(feedback, GeneralEstimatorFeedback):
        raise ParameterError("estimator_trace on this plan (several contact points, vehicles or lift-off) needs the "
                             "LQG's feedback built on it: control.LQG(...).feedback(plan)")
    nw = min(2, _CPUS) if workers is None else workers
    E = _road_inputs_general(plan, road, nw)
    B = max(E.shape[2], feedback.batch)
    m = plan.system.vehicle.actuators.shape[1]
    forces = [numbered("actuator_force", a + 1, m) for a in range(m)]
    sensors = list(feedback.sensors)
    asked = None if outputs is None else list(dict.fromkeys(list(outputs) + sensors + forces))
    tr = np.zeros((B, np.asarray(feedback.Phi).shape[0], plan.nt))
    keep = True if store is True else list(dict.fromkeys([*(store or ()), *sensors, *forces]))  # what is needed
    res = _simulate_general(plan, E, feedback, keep, 256, nw, asked, trace=tr)
    y = np.stack([np.broadcast_to(res.histories[s], (B, plan.nt)) for s in sensors], axis=1)  # (B, p, nt)
    y = y + np.asarray(_sensor_noise(plan, feedback, 0, B)).transpose(0, 2, 1)
    F = np.stack([np.broadcast_to(res.histories[f], (B, plan.nt)) for f in forces], axis=1)  # (B, m, nt)
    C_f, d_f = np.asarray(feedback.C_f, dtype=float), np.asarray(feedback.d_f, dtype=float).reshape(len(sensors), m)
    innovation = y - np.einsum("pf,bft->bpt", C_f, tr) - np.einsum("pa,bat->bpt", d_f, F)
    if store is not True:  # the histories the caller asked to keep (the innovations needed the sensors' and forces')
        keep = set() if store is False else set(store)
        res = replace(res, histories={k: v for k, v in res.histories.items() if k in keep})
    return EstimatorTrace(x_hat=tr, innovation=innovation, results=res)


# ``vbikit.simulate(scenario, **overrides)`` is the front door (vbikit.api.simulate); the module stays a module
from .._frontdoor import make_callable as _make_callable  # noqa: E402

_make_callable(__name__, "simulate")
