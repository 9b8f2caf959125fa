"""A controller acting through a real actuator (lag, rate limit, sampling): :class:`Actuated` (docs/model.md §20)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..system import Actuator
from .clipped import ClippedOptimal, PassiveFeedback

__all__ = ["Actuated"]


@dataclass(frozen=True, eq=False)
class Actuated:
    """Any linear-feedback controller (``LQR``, an active hook law, ``LQG``) applied through ``actuator``.

    An LQG's regulator command ``-K x_hat`` goes through the actuator and its filter is told the force
    delivered (docs/model.md §21).

    Parameters
    ----------
    controller : object with ``feedback(plan)`` and ``describe()``
        The control law (its force limit stays the size limit).
    actuator : system.Actuator
        Bandwidth (Hz), rate limit (N/s), sample rate (Hz) and delay (samples).
    """

    controller: object
    actuator: Actuator

    def feedback(self, plan):
        """The controller's feedback with the actuator attached.

        Parameters
        ----------
        plan : simulate.Plan
            The crossing.

        Returns
        -------
        system.Feedback or None
            ``None`` for a passive controller.
        """
        fb = self.controller.feedback(plan)
        if fb is None:
            return None
        if isinstance(fb, PassiveFeedback):  # clipped-optimal: the valve of its dampers
            return replace(fb, feedback=replace(fb.feedback, actuator=self.actuator))
        return replace(fb, actuator=self.actuator)  # (a semi-active damper, DamperFeedback: its valve)

    def describe(self) -> str:
        """One line for reports.

        Returns
        -------
        str
        """
        a = self.actuator
        parts = [f"{a.bandwidth:g} Hz lag"] if a.bandwidth else []
        parts += [f"rate <= {a.rate_limit:g} N/s"] if a.rate_limit else []
        parts += [f"sampled at {a.sample_rate:g} Hz"] if a.sample_rate else []
        parts += [f"{a.delay} sample delay"] if a.delay else []
        semi = isinstance(self.controller, ClippedOptimal) or getattr(self.controller, "mode", None) == "semi-active"
        what = "its dampers' valve" if semi else "an actuator"  # (a damper's valve acts on its force demand)
        return f"{self.controller.describe()} through {what} ({', '.join(parts) or 'ideal'})"
