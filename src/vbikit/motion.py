"""Vehicles that brake, accelerate and stop: the position history of a vehicle's front contact point.

A :class:`SpeedProfile` is a sequence of segments of constant acceleration in time (docs/model.md §23),
so the position is exact at every time (no integration):

    x(t) = x_i + v_i (t - t_i) + a_i (t - t_i)^2 / 2 ,     v(t) = v_i + a_i (t - t_i)      on [t_i, t_i+1)

given either as ``speed`` (m/s at t = 0) and ``acceleration`` (m/s^2 from t = 0, negative brakes) or as
``points`` ``((x, v), ...)``: front-axle positions (m, increasing) and speeds (m/s) with constant
acceleration between two points (``v^2`` linear in ``x``: ``a = (v_1^2 - v_0^2) / (2 (x_1 - x_0))``),
constant speed before the first point and after the last. A vehicle whose speed reaches 0 stands for
``stand_time`` s (default: to the end of the run) and then moves off at ``restart_acceleration``; with
``points`` beyond a stop, it moves off along the profile. Every contact point of a vehicle follows its
front one at its fixed offset (a rigid vehicle).

Imports nothing from vbikit but its errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

__all__ = ["SpeedProfile", "WheelMotion"]


def _num(name: str, value, unit: str, lo: float | None = None, strict: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a number ({unit})") from None
    if not math.isfinite(v) and not (name.endswith("stand_time") and v == math.inf):
        raise ParameterError(f"{name} = {value!r} must be finite ({unit})")
    if lo is not None and (v < lo or (strict and v == lo)):
        raise ParameterError(f"{name} = {value!r} {unit} must be {'>' if strict else '>='} {lo:g}")
    return v


@dataclass(frozen=True)
class SpeedProfile:
    """The speed history of one vehicle (module docstring).

    Parameters
    ----------
    speed : float, optional
        Speed at t = 0, m/s (>= 0; > 0 unless the vehicle starts standing). Not with ``points``.
    acceleration : float
        Constant acceleration from t = 0, m/s^2 (negative brakes). Not with ``points``.
    points : sequence of (x, v), optional
        Front-axle positions (m, strictly increasing) and speeds there (m/s, >= 0).
    stand_time : float
        How long a vehicle whose speed reaches 0 stands, s (> 0; ``inf``: to the end of the run).
    restart_acceleration : float
        Acceleration after standing, m/s^2 (>= 0; used where no profile point follows the stop).
    """

    speed: float | None = None
    acceleration: float = 0.0
    points: tuple | None = None
    stand_time: float = math.inf
    restart_acceleration: float = 0.0

    def __post_init__(self) -> None:
        if self.points is not None:
            if self.speed is not None or self.acceleration != 0.0:
                raise ParameterError("give either speed and acceleration or speed_profile points, not both")
            try:
                P = np.asarray(self.points, dtype=float)
            except (TypeError, ValueError):
                raise ParameterError(f"speed_profile = {self.points!r} must be pairs [x, v] of numbers") from None
            if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 1:
                raise ParameterError(f"speed_profile must be a list of [x, v] pairs (m, m/s); got shape {P.shape}")
            if not np.all(np.isfinite(P)):
                raise ParameterError("speed_profile holds a non-finite number")
            d = np.diff(P[:, 0])
            if np.any(d <= 0):
                i = int(np.flatnonzero(d <= 0)[0])
                raise ParameterError(f"speed_profile positions must increase: x = {P[i + 1, 0]:g} m after "
                                     f"{P[i, 0]:g} m (point {i + 2})")
            if np.any(P[:, 1] < 0):
                i = int(np.flatnonzero(P[:, 1] < 0)[0])
                raise ParameterError(f"speed_profile speed {P[i, 1]:g} m/s at x = {P[i, 0]:g} m must be >= 0")
            object.__setattr__(self, "points", tuple((float(x), float(v)) for x, v in P))
        else:
            if self.speed is None:
                raise ParameterError("a speed profile needs speed (m/s at t = 0) or points")
            object.__setattr__(self, "speed", _num("speed", self.speed, "m/s", 0.0))
            object.__setattr__(self, "acceleration", _num("acceleration", self.acceleration, "m/s^2"))
            if self.speed == 0.0 and self.acceleration <= 0.0:
                raise ParameterError("speed = 0 m/s with acceleration <= 0: the vehicle never moves")
        object.__setattr__(self, "stand_time", _num("stand_time", self.stand_time, "s", 0.0, strict=True))
        object.__setattr__(self, "restart_acceleration",
                           _num("restart_acceleration", self.restart_acceleration, "m/s^2", 0.0))

    @property
    def constant(self) -> bool:
        """The vehicle keeps one speed from t = 0 (the constant-speed crossing)."""
        if self.points is None:
            return self.acceleration == 0.0
        return len({v for _, v in self.points}) == 1

    def start_speed(self, x0: float) -> float:
        """Speed at t = 0 of a vehicle whose front contact point starts at ``x0``.

        Parameters
        ----------
        x0 : float
            Front contact point at t = 0, m.

        Returns
        -------
        float
            m/s (with ``points``: the v^2-linear interpolation at ``x0``).
        """
        if self.points is None:
            return float(self.speed)
        P = self.points
        if x0 <= P[0][0]:
            return P[0][1]
        if x0 >= P[-1][0]:
            return P[-1][1]
        i = max(j for j in range(len(P)) if P[j][0] <= x0)
        (xa, va), (xb, vb) = P[i], P[i + 1]
        return math.sqrt(max(va * va + (vb * vb - va * va) * (x0 - xa) / (xb - xa), 0.0))

    def rest(self, x0: float):
        """Where and when the vehicle comes to stand for good, or None (it keeps moving).

        Parameters
        ----------
        x0 : float
            Front contact point at t = 0, m.

        Returns
        -------
        tuple of float or None
            ``(t, x)``: s and m (front contact point).
        """
        ti, xi, vi, ai = self.segments(x0)[-1]
        return (ti, xi) if vi == 0.0 and ai == 0.0 else None

    def segments(self, x0: float) -> list:
        """Segments ``(t_i, x_i, v_i, a_i)`` of constant acceleration from t = 0 at ``x0`` (m); the last is open.

        Parameters
        ----------
        x0 : float
            Front contact point at t = 0, m.

        Returns
        -------
        list of tuple
        """
        segs = []
        state = [0.0, float(x0), self.start_speed(float(x0))]  # t, x, v at the end of the segments so far
        if self.points is None:
            self._constant_acceleration(segs, state)
        else:
            self._along_points(segs, state)
        return segs

    def _stand(self, segs: list, state: list, a_next: float) -> bool:
        """A stand at ``state``; whether the vehicle moves off again (at ``a_next`` > 0 after ``stand_time``)."""
        segs.append((state[0], state[1], 0.0, 0.0))
        if math.isinf(self.stand_time) or a_next <= 0.0:
            return False
        state[0] += self.stand_time
        return True

    def _constant_acceleration(self, segs: list, state: list) -> None:
        t, x, v = state
        a = self.acceleration
        if a < 0.0 and v > 0.0:
            ts = v / -a
            segs.append((t, x, v, a))
            state[:] = [ts, x + v * ts + 0.5 * a * ts * ts, 0.0]
            if self._stand(segs, state, self.restart_acceleration):
                segs.append((state[0], state[1], 0.0, self.restart_acceleration))
        elif v == 0.0:  # from rest: moves off at once (a toll gate; a <= 0 with speed 0 is refused)
            segs.append((t, x, 0.0, a))
        else:
            segs.append((t, x, v, a))

    def _along_points(self, segs: list, state: list) -> None:
        P = self.points
        i = 0
        while i < len(P) and P[i][0] <= state[1]:
            i += 1
        if i == 0 and state[2] == 0.0:  # at rest before the first point, which it would approach at speed 0
            raise ParameterError(f"speed_profile: speed 0 m/s before the first point x = {P[0][0]:g} m: the "
                                 "vehicle never moves")
        while i < len(P):
            xb, vb = P[i]
            if state[2] == 0.0 and not self._stand(segs, state, 1.0):  # a stop of the profile, then along it
                return
            t, x, v = state
            a = (vb * vb - v * v) / (2.0 * (xb - x))
            dt = (xb - x) / v if a == 0.0 else (vb - v) / a
            segs.append((t, x, v, a))
            state[:] = [t + dt, xb, vb]
            i += 1
        if state[2] == 0.0:
            if self._stand(segs, state, self.restart_acceleration):
                segs.append((state[0], state[1], 0.0, self.restart_acceleration))
        else:
            segs.append((state[0], state[1], state[2], 0.0))


def _evaluate(segs: list, t: np.ndarray):
    """x, v, a of ``segs`` at times ``t`` (s)."""
    x = np.empty(t.shape)
    v = np.empty(t.shape)
    a = np.empty(t.shape)
    starts = np.array([s[0] for s in segs])
    k = np.searchsorted(starts, t, side="right") - 1
    k = np.clip(k, 0, len(segs) - 1)
    for i, (ti, xi, vi, ai) in enumerate(segs):
        m = k == i
        tau = t[m] - ti
        x[m] = xi + vi * tau + 0.5 * ai * tau * tau
        v[m] = vi + ai * tau
        a[m] = ai
    return x, v, a


def _time_at(segs: list, xq: float) -> float:
    """The first time (s) the motion ``segs`` reaches position ``xq`` (m); ``inf`` if never."""
    for i, (ti, xi, vi, ai) in enumerate(segs):
        t_end = segs[i + 1][0] if i + 1 < len(segs) else math.inf
        if xq <= xi:
            return ti
        d = xq - xi
        if ai == 0.0:
            tau = d / vi if vi > 0.0 else math.inf
        else:
            disc = vi * vi + 2.0 * ai * d
            root = math.sqrt(disc) if disc >= 0.0 else -1.0
            tau = 2.0 * d / (vi + root) if disc >= 0.0 and vi + root > 0.0 else math.inf  # no cancellation
        if ti + tau <= t_end:
            return ti + tau
    return math.inf


@dataclass(frozen=True, eq=False)
class WheelMotion:
    """The speed profile of every contact point's vehicle and that vehicle's front offset.

    Parameters
    ----------
    profiles : tuple of SpeedProfile
        One per contact point (the same object for the contact points of one vehicle).
    fronts : ndarray (n_w,)
        Offset of each contact point's vehicle front from the first vehicle's front contact point, m.
    """

    profiles: tuple
    fronts: np.ndarray

    def _groups(self):
        seen = {}
        for j, (p, f) in enumerate(zip(self.profiles, self.fronts)):
            seen.setdefault((id(p), float(f)), (p, float(f), []))[2].append(j)
        return list(seen.values())

    def kinematics(self, t, x_start: float, offsets: np.ndarray):
        """Positions, speeds and accelerations of every contact point at times ``t``.

        Parameters
        ----------
        t : array_like
            Times, s.
        x_start : float
            First vehicle's front contact point at t = 0, m.
        offsets : ndarray (n_w,)
            Contact point offsets from the first vehicle's front contact point, m.

        Returns
        -------
        X, V, A : ndarray (len(t), n_w)
            m, m/s, m/s^2.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        nw = len(self.profiles)
        X, V, A = np.empty((t.size, nw)), np.empty((t.size, nw)), np.empty((t.size, nw))
        for p, f, js in self._groups():
            x, v, a = _evaluate(p.segments(x_start + f), t)
            for j in js:
                X[:, j] = x + (offsets[j] - f)
                V[:, j] = v
                A[:, j] = a
        return X, V, A

    def time_at(self, xq: float, x_start: float, offsets: np.ndarray) -> np.ndarray:
        """When each contact point first reaches a position.

        Parameters
        ----------
        xq : float
            The position, m.
        x_start : float
            First vehicle's front contact point at t = 0, m.
        offsets : ndarray (n_w,)
            Contact point offsets from the first vehicle's front contact point, m.

        Returns
        -------
        ndarray (n_w,)
            Times, s (``inf``: never).
        """
        out = np.empty(len(self.profiles))
        for p, f, js in self._groups():
            segs = p.segments(x_start + f)
            for j in js:
                out[j] = _time_at(segs, xq - (offsets[j] - f))
        return out

    def peak_speed(self) -> float:
        """The highest speed any profile names (its start speed or a point's): the speed of the time step's
        road-content check (an open acceleration runs beyond it).

        Returns
        -------
        float
            m/s.
        """
        return max(max([p.speed or 0.0] + [v for _, v in (p.points or ())]) for p in self.profiles)
