"""Skyhook, groundhook and hybrid control, active or with a semi-active damper (docs/model.md §19).

The desired force (the actuator's sign: ``+F`` on ``m_s``, ``-F`` on ``m_u``)

    F_d = -c_sky u_s' + c_ground u_u'

is the force of a damper to the sky on the body (skyhook) and of one to the
ground on the wheel (groundhook; a hybrid has both). ``mode = "active"`` asks
the actuator for ``F_d`` (linear feedback: the fast kernels);
``mode = "semi-active"`` realises it with a controllable damper in parallel
with the passive suspension, which only dissipates: ``F = -c (u_s' - u_u')``
with ``c`` in ``[c_min, c_max]`` (:class:`vbikit.system.DamperFeedback`).
Measured: the body velocity ``u_s'`` (skyhook) and the wheel velocity
``u_u'`` (groundhook), e.g. integrated accelerometers, and for the
semi-active damper the suspension velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError, check_nonnegative
from ..system import DamperFeedback, Feedback

__all__ = ["HOOK_MODES", "Hook", "Skyhook", "Groundhook", "Hybrid", "hook_rows"]

#: How a hook law acts: an ideal actuator, or a controllable damper.
HOOK_MODES = ("semi-active", "active")


def hook_rows(system, c_sky: float, c_ground: float):
    """The hook law of every suspension of a vehicle set with one actuator along each (docs/model.md §19).

    Suspension ``a`` with travel row ``D_a = T_a . u`` (body point minus axle) and axle degree of
    freedom ``j_a`` (the wheel of its contact point): the body velocity at its attachment point is
    ``v_b,a = T_a^b . u'`` with ``T_a^b`` the row ``T_a`` without its axle entry (for a pitching
    body ``z_b' + a_i theta'``), the wheel velocity ``u_j_a'``, and the desired force of actuator
    ``a`` is ``F_d,a = -c_sky v_b,a + c_ground u_j_a' = -g_a . z``; the suspension velocity is
    ``v_a = T_a . u' = s_a . z``.

    Parameters
    ----------
    system : system.CoupledSystem
        Its vehicle's actuator columns must be its suspension rows (``B_a = T^T``).
    c_sky, c_ground : float
        Skyhook and groundhook damping, N s/m.

    Returns
    -------
    g : ndarray (m, nz)
        Desired-force gains, one row per actuator.
    s : ndarray (m, nz)
        Suspension velocity rows.
    """
    vm = system.vehicle
    T, Ba = np.asarray(vm.suspensions, dtype=float), np.asarray(vm.actuators, dtype=float)
    if T.shape[0] == 0 or Ba.shape[1] != T.shape[0] or not np.allclose(Ba, T.T, rtol=0.0, atol=1e-12):
        raise ParameterError("skyhook/groundhook need one actuator along each suspension (a quarter car, a half "
                             f"car, a truck ...); this vehicle has {T.shape[0]} suspensions and {Ba.shape[1]} "
                             "actuators that are not along them")
    nz, off = system.n_state, system.n_dof + system.n_modes  # the vehicle velocities in z
    m = T.shape[0]
    g, s = np.zeros((m, nz)), np.zeros((m, nz))
    for a in range(m):
        j = vm.wheels[vm.suspension_wheel[a]]
        if j is None or T[a, j] >= 0.0:
            raise ParameterError(f"suspension {a + 1} has no axle degree of freedom under it: no hook law there")
        body = T[a].copy()
        body[j] = 0.0
        g[a, off:] = c_sky * body
        g[a, off + j] -= c_ground
        s[a, off:] = T[a]
    return g, s


@dataclass(frozen=True)
class Hook:
    """Skyhook/groundhook/hybrid law on a one-wheel vehicle with a suspension (the quarter car).

    Parameters
    ----------
    c_sky : float
        Skyhook damping on the body velocity, N s/m (>= 0).
    c_ground : float
        Groundhook damping on the wheel velocity, N s/m (>= 0).
    mode : {"semi-active", "active"}
        A controllable damper (only dissipates) or an ideal actuator.
    c_min, c_max : float
        Damping range of the semi-active damper, N s/m (``0 <= c_min <= c_max``; not used when active).
    force_limit : float or None
        ``|F| <= force_limit`` (N).
    """

    c_sky: float = 2500.0
    c_ground: float = 0.0
    mode: str = "semi-active"
    c_min: float = 0.0
    c_max: float = 5000.0
    force_limit: float | None = None

    def __post_init__(self):
        for name in ("c_sky", "c_ground", "c_min", "c_max"):
            check_nonnegative(f"controller.{name}", getattr(self, name), "N s/m")
        if self.mode not in HOOK_MODES:
            raise ParameterError(f"controller.mode = {self.mode!r} must be one of {', '.join(HOOK_MODES)}")
        if self.c_max < self.c_min:
            raise ParameterError(f"controller.c_max = {self.c_max!r} N s/m must be >= c_min = {self.c_min!r}")

    def _rows(self, system):
        vm = system.vehicle
        if vm.single:
            if vm.suspension is None or vm.actuators.shape[1] != 1:
                raise ParameterError("skyhook/groundhook need a one-wheel vehicle with a suspension actuator "
                                     "(vehicle.model = 'quarter-car') or one actuator along each suspension")
            g = np.zeros(system.n_state)
            g[system.state_index("u_s'")] = self.c_sky
            g[system.state_index("u_u'")] = -self.c_ground
            s = np.zeros(system.n_state)
            s[system.n_dof + system.n_modes:] = vm.suspension
            return g, s
        return hook_rows(system, self.c_sky, self.c_ground)

    def feedback(self, plan):
        """The law on ``plan``'s system: a ``Feedback`` (active) or a ``DamperFeedback`` (semi-active).

        Parameters
        ----------
        plan : simulate.Plan
            The crossing.

        Returns
        -------
        system.Feedback or system.DamperFeedback
        """
        g, s = self._rows(plan.system)
        if g.ndim == 2:  # several actuators (docs/model.md §19, "Several dampers"): one law per suspension
            m, nw = g.shape[0], plan.system.vehicle.n_wheels
            if self.mode == "active":
                return Feedback(K=g[None, None], h=np.zeros((1, 1, m, nw)), grid=np.array([0.0]),
                                force_limit=self.force_limit)
            return DamperFeedback(g=g[None], s=s, c_min=self.c_min, c_max=self.c_max, force_limit=self.force_limit)
        if self.mode == "active":
            return Feedback(K=g[None, None, :], h=np.zeros((1, 1)), grid=np.array([0.0]),
                            force_limit=self.force_limit)
        return DamperFeedback(g=g[None, :], s=s, c_min=self.c_min, c_max=self.c_max, force_limit=self.force_limit)

    def describe(self) -> str:
        """One line for reports.

        Returns
        -------
        str
        """
        parts = [f"c_sky = {self.c_sky:g}"] if self.c_sky else []
        parts += [f"c_ground = {self.c_ground:g}"] if self.c_ground else []
        rng = f", damper {self.c_min:g}..{self.c_max:g} N s/m" if self.mode == "semi-active" else ""
        return f"{type(self).__name__.lower()} ({self.mode}, {', '.join(parts) or 'no gain'} N s/m{rng})"


@dataclass(frozen=True)
class Skyhook(Hook):
    """Skyhook: ``F_d = -c_sky u_s'`` (see :class:`Hook`)."""

    c_ground: float = 0.0


@dataclass(frozen=True)
class Groundhook(Hook):
    """Groundhook: ``F_d = c_ground u_u'`` (see :class:`Hook`)."""

    c_sky: float = 0.0
    c_ground: float = 2500.0


@dataclass(frozen=True)
class Hybrid(Hook):
    """Hybrid skyhook-groundhook: ``F_d = -c_sky u_s' + c_ground u_u'`` (see :class:`Hook`)."""

    c_sky: float = 2000.0
    c_ground: float = 1000.0
