"""The clipped-optimal semi-active damper: an LQR's desired force made passive (docs/model.md §22).

A composition, not code of its own: the LQR's feedback is the law, and the time loop's passivity
constraint (:mod:`vbikit.simulate.loop`) realises it with a damper of range ``c_min .. c_max`` along
each suspension.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..system import Feedback
from .semiactive import hook_rows

__all__ = ["ClippedOptimal", "PassiveFeedback"]


@dataclass(frozen=True, eq=False)
class PassiveFeedback:
    """A linear feedback's force realised by a damper per actuator (the passivity constraint).

    Attributes
    ----------
    feedback : system.Feedback
        The desired force ``F_d = -(K z + h r)`` (its ``force_limit`` stays the size limit).
    s : ndarray (m, nz)
        Each damper's velocity row (the suspension velocity, m/s): ``F = -c v``, ``c`` in ``c_min .. c_max``.
    c_min, c_max : float
        Damping range, N s/m (``0 <= c_min <= c_max``).
    """

    feedback: Feedback
    s: np.ndarray
    c_min: float
    c_max: float

    def __post_init__(self):
        if not (np.isfinite(self.c_min) and np.isfinite(self.c_max) and 0.0 <= self.c_min <= self.c_max):
            raise ParameterError(f"controller.c_min = {self.c_min!r}, c_max = {self.c_max!r} N s/m must satisfy "
                                 "0 <= c_min <= c_max")

    @property
    def batch(self) -> int:
        return self.feedback.batch


@dataclass(frozen=True, eq=False)
class ClippedOptimal:
    """An LQR's desired force through a semi-active damper at each suspension (clipped-optimal control).

    Parameters
    ----------
    lqr : control.LQR or control.MultiLQR
        The desired force's design (any controller whose ``feedback(plan)`` is a linear ``system.Feedback``).
    c_min, c_max : float
        Damping range of each damper, N s/m.
    """

    lqr: object
    c_min: float
    c_max: float

    def __post_init__(self):
        for name in ("c_min", "c_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ParameterError(f"controller.{name} = {v!r} N s/m must be a finite number >= 0")
        if self.c_max < self.c_min:
            raise ParameterError(f"controller.c_max = {self.c_max!r} N s/m must be >= c_min = {self.c_min!r}")

    def feedback(self, plan) -> PassiveFeedback:
        """The LQR's feedback on ``plan`` with the dampers' velocity rows.

        Parameters
        ----------
        plan : simulate.Plan

        Returns
        -------
        PassiveFeedback
        """
        fb = self.lqr.feedback(plan)
        if not isinstance(fb, Feedback):
            raise ParameterError("clipped-optimal control needs a linear state feedback as its desired force (an LQR)")
        _, s = hook_rows(plan.system, 0.0, 0.0)
        return PassiveFeedback(feedback=fb, s=s, c_min=float(self.c_min), c_max=float(self.c_max))

    def describe(self) -> str:
        """One line for reports.

        Returns
        -------
        str
        """
        return (f"clipped-optimal semi-active damper ({self.c_min:g}..{self.c_max:g} N s/m) on "
                f"{self.lqr.describe()}")
