"""A controller of your own as linear dynamics over named outputs: :class:`StateSpaceLaw` (docs/model.md §22).

The law is data for the one time loop (:mod:`vbikit.simulate.loop`): no compiled code of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["StateSpaceLaw"]


def _matrix(name: str, a, shape=None) -> np.ndarray:
    """A finite 2-D float matrix named ``controller.<name>``."""
    try:
        A = np.atleast_2d(np.asarray(a, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(f"controller.{name} must be a matrix of numbers (a list of rows)") from None
    if A.ndim != 2:
        raise ParameterError(f"controller.{name} must be a matrix (a list of rows); got {A.ndim} dimensions")
    if not np.all(np.isfinite(A)):
        raise ParameterError(f"controller.{name} contains NaN or infinite values")
    if shape is not None and A.shape != shape:
        raise ParameterError(f"controller.{name} has shape {A.shape[0]} x {A.shape[1]}; this law needs "
                             f"{shape[0]} x {shape[1]}")
    return A


@dataclass(frozen=True, eq=False)
class StateSpaceLaw:
    """Linear dynamics from measured outputs ``y`` to the actuator forces ``u`` (N).

    Continuous (``dt = None``)::

        xi' = A xi + B y ,   u = C xi + D y

    stepped with the plant by its trapezoidal rule (exactly at the new time level); discrete
    (``dt`` equal to the simulation step)::

        xi[k+1] = A xi[k] + B y[k] ,   u[k] = C xi[k] + D y[k] .

    Parameters
    ----------
    A : array (n_c, n_c)
        Law dynamics (1/s continuous; the transition matrix discrete). ``n_c = 0``: a static gain
        ``u = D y`` (then ``A``, ``B``, ``C`` may be empty).
    B : array (n_c, n_y)
    C : array (m, n_c)
    D : array (m, n_y)
        Feedthrough, N per unit of each input.
    inputs : sequence of str
        The measured outputs ``y``, in order: any output name of the crossing (``vbikit simulate
        --list-outputs``; e.g. ``body_acceleration``, ``suspension_velocity_1``), a coupled-state name
        (``"u_s'"``, ``"q_1"``: ``system.CoupledSystem.state_index``) or ``road_1`` ... for the road
        elevation under contact point 1 ... (m).
    dt : float or None
        ``None``: a continuous law; else the law's sample time, s (equal to the simulation step).
    force_limit : float or None
        Saturation ``|u_a| <= force_limit``, N.
    x0 : array (n_c,), optional
        Initial law state (default zero).
    actuator : system.Actuator, optional
        A real actuator between the law's command and the force (lag, rate limit, sampling, delay;
        docs/model.md §20); None: the ideal actuator.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple
    dt: float | None = None
    force_limit: float | None = None
    x0: np.ndarray | None = None
    actuator: object = None

    def __post_init__(self):
        inputs = (self.inputs,) if isinstance(self.inputs, str) else tuple(self.inputs)
        if not inputs or not all(isinstance(s, str) and s for s in inputs):
            raise ParameterError("controller.inputs must be a non-empty list of output names")
        if len(set(inputs)) != len(inputs):
            raise ParameterError(f"controller.inputs names an output twice: {list(inputs)}")
        D = _matrix("D", self.D)
        m, ny = D.shape
        if ny != len(inputs):
            raise ParameterError(f"controller.D has {ny} columns; controller.inputs names {len(inputs)} outputs")
        A = np.asarray(self.A, dtype=float)
        nc = 0 if A.size == 0 else _matrix("A", A).shape[0]
        A = np.zeros((0, 0)) if nc == 0 else _matrix("A", A, (nc, nc))
        B = np.zeros((0, ny)) if nc == 0 else _matrix("B", self.B, (nc, ny))
        C = np.zeros((m, 0)) if nc == 0 else _matrix("C", self.C, (m, nc))
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ParameterError(f"controller.dt = {self.dt!r} s must be > 0 (or absent: a continuous law)")
        if self.force_limit is not None and not (np.isfinite(self.force_limit) and self.force_limit > 0):
            raise ParameterError(f"controller.force_limit = {self.force_limit!r} N must be > 0")
        x0 = np.zeros(nc) if self.x0 is None else np.asarray(self.x0, dtype=float).reshape(-1)
        if x0.shape != (nc,) or not np.all(np.isfinite(x0)):
            raise ParameterError(f"controller.x0 must be {nc} finite numbers (one per law state)")
        for name, val in (("A", A), ("B", B), ("C", C), ("D", D), ("inputs", inputs), ("x0", x0)):
            object.__setattr__(self, name, val)

    @classmethod
    def from_system(cls, sys, inputs, force_limit: float | None = None) -> StateSpaceLaw:
        """The law of a python-control ``StateSpace`` (or anything with ``A``, ``B``, ``C``, ``D``, ``dt``).

        Parameters
        ----------
        sys : control.StateSpace
            ``dt = 0`` (or None): continuous; ``dt > 0``: discrete with that sample time.
        inputs : sequence of str
            The measured outputs, one per input of ``sys`` (:class:`StateSpaceLaw`).
        force_limit : float or None
            N.

        Returns
        -------
        StateSpaceLaw
        """
        dt = getattr(sys, "dt", None)
        if dt is True:
            raise ParameterError("a discrete python-control system needs its sample time (dt = True has none)")
        dt = None if not dt else float(dt)
        return cls(A=np.asarray(sys.A), B=np.asarray(sys.B), C=np.asarray(sys.C), D=np.asarray(sys.D),
                   inputs=tuple(inputs), dt=dt, force_limit=force_limit)

    @property
    def batch(self) -> int:
        return 1

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def feedback(self, plan):
        """The law itself: it is already data for the time loop (``simulate`` resolves its inputs on ``plan``).

        Parameters
        ----------
        plan : simulate.Plan

        Returns
        -------
        StateSpaceLaw
        """
        m = plan.system.vehicle.actuators.shape[1]
        if self.D.shape[0] != m:
            raise ParameterError(f"controller.D has {self.D.shape[0]} rows; this vehicle set has {m} actuators "
                                 "(one row per actuator)")
        return self

    def describe(self) -> str:
        """One line for reports.

        Returns
        -------
        str
        """
        kind = "continuous" if self.dt is None else f"discrete, dt = {self.dt:g} s"
        lim = "" if self.force_limit is None else f", |F| <= {self.force_limit / 1e3:g} kN"
        return (f"state-space law ({kind}, {self.n_states} states, {self.D.shape[0]} actuators) on "
                f"{', '.join(self.inputs)}{lim}")
