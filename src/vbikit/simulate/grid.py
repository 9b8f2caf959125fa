"""The time grid of a crossing and the choice of its step (docs/model.md §6: the trapezoidal rule's phase error, the
default steps)."""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import AccuracyWarning, ParameterError
from ..system import CoupledSystem, state_space

__all__ = ["DEFAULT_DT", "DEFAULT_DT_CONTROLLED", "check_dt", "crossing_window", "default_dt", "highest_frequency",
           "phase_error", "steps_per_period", "time_grid"]

#: Default time step of passive crossings, s (see module docstring).
DEFAULT_DT = 5e-4


#: Default time step when a controller acts, s (see module docstring).
DEFAULT_DT_CONTROLLED = 2.5e-4


#: Minimum number of steps per period of the highest frequency in the model.
MIN_STEPS_PER_PERIOD = 8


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
    v = float(np.max(system.wheel_speeds, initial=system.speed))
    if system.motion is not None:
        v = max(v, system.motion.peak_speed())
    return max(f_sys, v * n_max_road)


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
    """Time (s) at which the last contact point leaves the span (``x_w = L``; ``inf`` if one stands before)."""
    if system.motion is not None:
        return float(np.max(system.motion.time_at(system.length, x_start, system.vehicle.offsets)))
    x0 = system.wheel_positions([0.0], x_start)[0]
    return float(np.max((system.length - x0) / system.wheel_speeds))


#: Time a record runs on after the last vehicle comes to stand for good, at least, s (``prepare(t_end=...)``).
STAND_RECORD = 5.0


def _record_end(leave, rest, t_after: float, t_end: float | None) -> float:
    """End of the record, s, from each vehicle's (or contact point's) time of leaving the span (``inf``: it stands
    for good on it) and of coming to stand for good (``nan``: never): ``t_after`` after the last one leaves, or,
    when one stands on the span, ``t_end`` (default: the last of those stops plus ``max(t_after, STAND_RECORD)``);
    ``t_end`` may shorten a crossing. The one rule of :func:`_end_time` and of the memory guard
    (``study.crossing_memory``)."""
    leave, rest = np.asarray(leave, dtype=float), np.asarray(rest, dtype=float)
    stands = ~np.isfinite(leave)
    if not stands.any():
        end = float(np.max(leave)) + t_after
        return end if t_end is None else min(end, float(t_end))
    if t_end is not None:
        return float(t_end)
    return float(np.max(rest[stands])) + max(t_after, STAND_RECORD)


def _end_time(system: CoupledSystem, x_start: float, t_after: float, t_end: float | None) -> float:
    """End of the record, s (:func:`_record_end`). A vehicle that stands for good before the span never crosses:
    refused."""
    if system.motion is None:
        end = _leave_time(system, x_start) + t_after
        return end if t_end is None else min(end, float(t_end))
    m, off = system.motion, system.vehicle.offsets
    enter = m.time_at(0.0, x_start, off)
    rests = [p.rest(x_start + f) for p, f in zip(m.profiles, m.fronts)]
    if np.any(np.isinf(enter)):
        j = int(np.flatnonzero(np.isinf(enter))[0])
        x_rest = rests[j][1] + off[j] - m.fronts[j]
        raise ParameterError(f"contact point {j + 1} stops at x = {x_rest:.6g} m before it reaches the span "
                             "and stands there: that vehicle never crosses (less deceleration, a later stop "
                             "point, or a finite stand_time with a restart_acceleration)")
    return _record_end(m.time_at(system.length, x_start, off), [np.nan if r is None else r[0] for r in rests],
                       t_after, t_end)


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
    L = system.length
    if system.motion is not None:
        t_in = float(np.min(system.motion.time_at(0.0, x_start, system.vehicle.offsets)))
        t_out = float(np.max(system.motion.time_at(L, x_start, system.vehicle.offsets)))
        return (t >= t_in - 1e-12) & (t <= t_out + 1e-12)
    x0 = system.wheel_positions([0.0], x_start)[0]
    v = system.wheel_speeds
    t_in = float(np.min(-x0 / v))
    t_out = float(np.max((L - x0) / v))
    tol = 1e-9 * L / float(np.max(v))
    return (t >= t_in - tol) & (t <= t_out + tol)
