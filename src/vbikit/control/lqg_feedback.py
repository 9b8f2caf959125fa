"""LQG from onboard sensors: the LQR acting on a Kalman filter's estimate (docs/model.md §21).

The filter's model is the LQR's design model (:func:`vbikit.control.design_model`): the vehicle on a
rigid deck (``design="vehicle"``: the bridge unmodelled, its motion under the wheel part of the road
the car sees) or the coupled model frozen at midspan (``design="coupled"``: the bridge modes
modelled and estimated), with the road under the wheel as the filtered white noise of the
road-aware reading, ``r' = -2 pi n_min v r + w``, ``w`` of the intensity of the ISO 8608 class the
filter assumes. The sensors read ``y = C_f x + d_f F + d_w w + v``; ``v`` is white with the
standard deviation ``noise`` per sample of the plan's step, i.e. the intensity ``noise^2 dt``.

The steady-state filter ``x_hat' = (A - L C_f) x_hat + (b - L d_f) F + L y`` (:func:`kalman`) is
discretised for the plan's step by the time loop's own trapezoidal rule (:func:`trapezoidal`; or
exactly for inputs linear over a step, :func:`foh`) and runs in the compiled time loop
(:mod:`vbikit.simulate.estimator`); ``F = -K x_hat`` with the LQR gains ``K`` of the same design model.

With the trapezoidal rule on both, the plant and a correctly modelled filter step the continuous
error dynamics ``e' = (A - L C_f) e + G_w w - L v`` by the same rule: the filter sees no
discretisation error (with every state measured and the noise going to zero the crossing tends to
the full-state LQR's, linearly in the noise). The exact first-order hold is not the plant's step:
its O(dt^2) mismatch (2 % of the force at dt = 2.5e-4 s) acts as a model error. The trapezoidal
rule is not L-stable: filter poles far beyond ``2 / dt`` (ideal sensors with negligible noise)
decay slowly, alternating in sign; ``foh`` damps them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from ..errors import ParameterError
from ..road import ISO_CLASSES, N_0, _road_class_key
from ..system import CoupledSystem, EstimatorFeedback, OutputMap, output_map, state_space
from .controllers import LQR
from .estimation import KalmanFilter, LQGCompensator, kalman, lqg
from .lqr import DesignGains, _check_weights, design_gains
from .model import DEFAULT_N_MIN, DESIGNS, READINGS, decoupled_modes, design_model

__all__ = ["LQG", "LQGDesign", "SENSORS", "IDEAL_SENSORS", "GENERAL_SENSORS", "DISCRETISATIONS", "sensor_rows", "trapezoidal", "foh"]

#: How the filter is discretised for the time loop: the trapezoidal rule of the plant's own step
#: (default), or exactly for inputs linear over each step (first-order hold).
DISCRETISATIONS = ("trapezoidal", "foh")

#: Sensors a car has, and the default noise of each (standard deviation per sample, in its unit):
#: body and wheel accelerometers (m/s^2), a suspension travel sensor (m) and its rate (m/s).
SENSORS = {"body_acceleration": 0.05, "wheel_acceleration": 0.5, "suspension_travel": 1e-4,
           "suspension_velocity": 1e-3}
#: Idealised sensors for studies and tests (no car measures them directly): the tire deflection (m)
#: and the vehicle's states (m, m/s).
IDEAL_SENSORS = {"tire_deflection": 1e-4, "u_s": 1e-4, "u_u": 1e-4, "u_s'": 1e-3, "u_u'": 1e-3}


def sensor_rows(system: CoupledSystem, om: OutputMap, sensors):
    """Rows ``y = C z + D_r [r, r'] + d_a F + d_0`` of the named sensors at the positions of ``om``.

    Output-map names are its rows; ``wheel_acceleration`` is derived from the vertical force
    balance of the quarter car, ``m_s u_s'' + m_u u_u'' = -F_t`` (the suspension's forces are
    internal); a state name (``"u_s"``, ``"u_u'"``) is that column of ``z``.

    Parameters
    ----------
    system : system.CoupledSystem
        A quarter car on the bridge.
    om : system.OutputMap
        The output map at ``G`` positions.
    sensors : sequence of str
        Names from :data:`SENSORS` or :data:`IDEAL_SENSORS`.

    Returns
    -------
    C : ndarray (G, p, nz)
    D_r : ndarray (G, p, 2)
    d_a : ndarray (p,)
    d_0 : ndarray (G, p)
    """
    Gn, _, nz = om.C.shape
    rows = []
    for s in sensors:
        if s in om.names:
            i = om.index(s)
            rows.append((om.C[:, i], om.D_r[:, i], om.d_a[i], om.d_0[:, i]))
        elif s == "wheel_acceleration":
            m = system.vehicle.M.sum(axis=0)  # (m_s, m_u): column sums of the inerter's mass matrix
            ib, it = om.index("body_acceleration"), om.index("tire_force")
            rows.append((-(om.C[:, it] + m[0] * om.C[:, ib]) / m[1], -(om.D_r[:, it] + m[0] * om.D_r[:, ib]) / m[1],
                         float(-(om.d_a[it] + m[0] * om.d_a[ib]) / m[1]),
                         -(om.d_0[:, it] + m[0] * om.d_0[:, ib]) / m[1]))
        else:
            j = system.state_index(s)
            c = np.zeros((Gn, nz))
            c[:, j] = 1.0
            rows.append((c, np.zeros((Gn, 2)), 0.0, np.zeros(Gn)))
    return (np.stack([r[0] for r in rows], axis=1), np.stack([r[1] for r in rows], axis=1),
            np.array([r[2] for r in rows], dtype=float), np.stack([r[3] for r in rows], axis=1))


def trapezoidal(A, B, dt: float):
    """The trapezoidal rule on ``x' = A x + B u``, the time loop's own rule.

    ``(I - dt/2 A) x_{k+1} = (I + dt/2 A) x_k + dt/2 B (u_k + u_{k+1})``, i.e.
    ``Phi = (I - dt/2 A)^-1 (I + dt/2 A)``, ``Gamma_0 = Gamma_1 = (I - dt/2 A)^-1 dt/2 B``.

    Parameters
    ----------
    A : ndarray (n, n)
        1/s.
    B : ndarray (n, q)
    dt : float
        Step, s.

    Returns
    -------
    Phi : ndarray (n, n)
    Gamma0, Gamma1 : ndarray (n, q)

    Examples
    --------
    ``x' = -2 x + u`` over ``dt = 1`` s: ``Phi = (1 - 1) / (1 + 1) = 0``, ``Gamma = 0.5 / 2``.

    >>> from vbikit.control import trapezoidal
    >>> Phi, G0, G1 = trapezoidal([[-2.0]], [[1.0]], 1.0)
    >>> float(Phi[0, 0]), float(G0[0, 0]), float(G1[0, 0])
    (0.0, 0.25, 0.25)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    Mi = np.linalg.inv(np.eye(n) - 0.5 * dt * A)
    G = Mi @ (0.5 * dt * B)
    return Mi @ (np.eye(n) + 0.5 * dt * A), G, G.copy()


def foh(A, B, dt: float):
    """Exact discretisation of ``x' = A x + B u`` for ``u`` linear over each step (first-order hold).

    ``x_{k+1} = Phi x_k + Gamma_0 u_k + Gamma_1 u_{k+1}`` with ``Phi = exp(A dt)``,
    ``Psi_1 = int_0^dt exp(A s) ds B``, ``Psi_2 = int_0^dt exp(A (dt - s)) s ds B``,
    ``Gamma_1 = Psi_2 / dt``, ``Gamma_0 = Psi_1 - Gamma_1`` (one matrix exponential of the
    augmented matrix ``[[A, B, 0], [0, 0, I], [0, 0, 0]] dt``).

    Parameters
    ----------
    A : ndarray (n, n)
        1/s.
    B : ndarray (n, q)
    dt : float
        Step, s.

    Returns
    -------
    Phi : ndarray (n, n)
    Gamma0, Gamma1 : ndarray (n, q)

    Examples
    --------
    ``x' = u`` integrates a ramp exactly: ``x_1 = x_0 + dt (u_0 + u_1) / 2``.

    >>> from vbikit.control import foh
    >>> Phi, G0, G1 = foh([[0.0]], [[1.0]], 0.5)
    >>> float(Phi[0, 0]), float(G0[0, 0]), float(G1[0, 0])
    (1.0, 0.25, 0.25)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, q = B.shape
    M = np.zeros((n + 2 * q, n + 2 * q))
    M[:n, :n] = A * dt
    M[:n, n:n + q] = B * dt
    M[n:n + q, n + q:] = np.eye(q)
    X = sla.expm(M)
    Phi, Psi1, Psi2 = X[:n, :n], X[:n, n:n + q], X[:n, n + q:] * dt
    G1 = Psi2 / dt
    return Phi, Psi1 - G1, G1


class LQGDesign(NamedTuple):
    """The design of an :class:`LQG` on a plan (:meth:`LQG.design_on`): filter model, gains, discretisation.

    Attributes
    ----------
    A : ndarray (m, m)
        Filter model dynamics on its states (vehicle states, bridge modes of a coupled design, then
        the road under the wheel), 1/s.
    B : ndarray (m, 1)
        Actuator input.
    C_y : ndarray (p, m)
        The filter's sensor model.
    D_y : ndarray (p, 1)
        Actuator feedthrough of the sensors.
    G_w : ndarray (m, 1)
        Input of the road noise ``w``.
    W : float
        Road noise intensity, m^2/s (``r' = -a r + w``).
    V : ndarray (p, p)
        Effective sensor noise intensity (the sensors' own plus what they read of ``w``).
    S : ndarray (1, p)
        Cross intensity of ``w`` and the effective sensor noise.
    K : ndarray (Bc, m)
        Regulator gains on the filter states (one row per weight vector).
    filter : KalmanFilter
        The continuous steady-state filter (``L`` (1, m, p)).
    compensator : LQGCompensator
        The compensator of each regulator with the filter, and the closed-loop poles of the model.
    index : ndarray (m,) of int
        Column of ``z`` of each filter state (-1: the road).
    Phi, Gamma0, Gamma1 : ndarray
        The filter discretised for the plan's step (:func:`foh`, input ``[F, y]``).
    gains : DesignGains
        The LQR design with its checks.
    """

    A: np.ndarray
    B: np.ndarray
    C_y: np.ndarray
    D_y: np.ndarray
    G_w: np.ndarray
    W: float
    V: np.ndarray
    S: np.ndarray
    K: np.ndarray
    filter: KalmanFilter
    compensator: LQGCompensator
    index: np.ndarray
    Phi: np.ndarray
    Gamma0: np.ndarray
    Gamma1: np.ndarray
    gains: DesignGains


#: Sensors of vehicles with several axles (general plans, docs/model.md §21 "Several actuators"): the body's
#: pitch accelerometer (rad/s^2) and, idealised, every vehicle state (m or rad, m/s or rad/s; default noise
#: 1e-4 on the displacements, 1e-3 on the velocities).
GENERAL_SENSORS = {"pitch_acceleration": 0.05, "vehicle_states": 1e-4}


def _sensor_kind(name: str) -> str:
    """The kind of a sensor name: the name less a trailing ``_<number>`` (``suspension_travel_2``)."""
    base, _, num = name.rpartition("_")
    return base if num.isdigit() and base else name


def _check_sensors(sensors, noise):
    if isinstance(sensors, str) or not sensors:
        raise ParameterError(f"controller.sensors = {sensors!r} must be a non-empty list of sensor names")
    allowed = {**SENSORS, **IDEAL_SENSORS, **GENERAL_SENSORS}
    for s in sensors:
        if _sensor_kind(s) not in allowed:
            raise ParameterError(f"controller sensor {s!r} is not available; choose from {', '.join(allowed)} "
                                 "(on several axles also numbered, e.g. suspension_travel_2)")
    if len(set(sensors)) != len(sensors):
        raise ParameterError(f"controller.sensors = {list(sensors)!r} names a sensor twice")
    if noise is None:
        return np.array([allowed[_sensor_kind(s)] for s in sensors])
    sig = np.atleast_1d(np.asarray(noise, dtype=float))
    if sig.shape != (len(sensors),) or not np.all(np.isfinite(sig)) or np.any(sig <= 0):
        raise ParameterError(f"controller.noise = {noise!r} must be one finite number > 0 per sensor "
                             f"({len(sensors)}: {', '.join(sensors)}), the standard deviation per sample")
    return sig


@dataclass(frozen=True, eq=False)
class LQG:
    """LQG of the active ISD suspension from onboard sensors (docs/model.md §21).

    Parameters
    ----------
    weights : (3,) or (B, 3) array
        LQR weights ``theta`` as :class:`LQR` (body acceleration, suspension travel, tire deflection).
    sensors : tuple of str
        What the car measures (:data:`SENSORS`; :data:`IDEAL_SENSORS` for studies). On a vehicle with
        several axles a kind is its row on every axle, a numbered name (``suspension_travel_2``) one axle's,
        and :data:`GENERAL_SENSORS` adds the body's pitch accelerometer and ``vehicle_states``
        (:func:`vbikit.control.lqg_general.general_sensor_rows`).
    noise : sequence of float, optional
        Sensor noise, standard deviation per sample (per time step of the plan) in each sensor's
        unit (m/s^2, m, m/s); default :data:`SENSORS`' values. The filter's intensity is
        ``noise^2 dt``.
    seed : int
        Seed of the sensor noise realisation (case ``b`` of a batch draws from ``(seed, b)``).
    reading : {"road-aware", "road-blind"}
        Road-aware: the road under the wheel is a filter state (filtered white noise) and the
        regulator acts on its estimate. Road-blind: no road state; the filter takes the road for
        white noise entering through the tire and the regulator is the road-blind LQR.
    design : {"vehicle", "coupled"}
        The filter and regulator model: the vehicle on a rigid deck (the bridge unmodelled), or the
        coupled model frozen at midspan (the bridge modes estimated).
    road_class : str
        The ISO 8608 class whose roughness the filter assumes (the intensity of ``w``).
    r : float
        Actuator-force penalty of the LQR (as :class:`LQR`).
    force_limit : float, optional
        Actuator saturation, N.
    n_min : float
        Lowest road spatial frequency, cycle/m (the road model ``r' = -2 pi n_min v r + w``).
    discretisation : {"trapezoidal", "foh"}
        The filter's discrete form (:func:`trapezoidal`, the plant's own rule: a correctly modelled
        filter sees no discretisation error; :func:`foh`, exact for inputs linear over a step and
        L-stable, for filters with poles beyond ``2 / dt``).
    """

    weights: object = LQR.weights  # one source: the LQR's default (the paper's baseline)
    sensors: tuple = ("body_acceleration", "suspension_travel")
    noise: object = None
    seed: int = 0
    reading: str = "road-aware"
    design: str = "vehicle"
    road_class: str = "C"
    r: float = 0.0
    force_limit: float | None = None
    n_min: float = DEFAULT_N_MIN
    discretisation: str = "trapezoidal"

    def __post_init__(self):
        _check_weights(self.weights)
        if self.discretisation not in DISCRETISATIONS:
            raise ParameterError(f"controller.discretisation = {self.discretisation!r} must be one of "
                                 f"{', '.join(DISCRETISATIONS)}")
        object.__setattr__(self, "sensors", tuple(self.sensors) if not isinstance(self.sensors, str) else self.sensors)
        _check_sensors(self.sensors, self.noise)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(f"controller.seed = {self.seed!r} must be an integer >= 0")
        if self.reading not in READINGS:
            raise ParameterError(f"controller.reading = {self.reading!r} must be one of {', '.join(READINGS)}")
        if self.design not in DESIGNS:
            raise ParameterError(f"controller.design = {self.design!r} must be one of {', '.join(DESIGNS)}")
        object.__setattr__(self, "road_class", _road_class_key(self.road_class))
        if not (isinstance(self.r, (int, float)) and math.isfinite(self.r) and self.r >= 0):
            raise ParameterError(f"controller.r = {self.r!r} must be a finite number >= 0")
        if self.force_limit is not None and not (math.isfinite(self.force_limit) and self.force_limit > 0):
            raise ParameterError(f"controller.force_limit = {self.force_limit!r} must be a finite number > 0 (N)")
        if not (isinstance(self.n_min, (int, float)) and math.isfinite(self.n_min) and self.n_min > 0):
            raise ParameterError(f"road n_min = {self.n_min!r} must be a finite number > 0 cycle/m")

    def design_position(self, system: CoupledSystem) -> float:
        """Where the regulator and the filter are designed: the front contact point at midspan for the coupled
        design, m; -1 (off the span, the rigid road) for the vehicle-only one.

        Parameters
        ----------
        system : system.CoupledSystem

        Returns
        -------
        float
        """
        return -1.0 if self.design == "vehicle" else 0.5 * system.length

    @property
    def noise_std(self) -> np.ndarray:
        """The sensor noise, standard deviation per sample (each sensor's unit)."""
        return _check_sensors(self.sensors, self.noise)

    def _model(self, system: CoupledSystem, x_d: float):
        """The filter's model at ``x_d``: ``A, b, C_f, d_f, G_w, d_w, index`` and ``W``."""
        keep = None if self.design == "vehicle" else ~decoupled_modes(system, [x_d])[0]
        dm = design_model(system, [x_d], self.reading, self.design, self.n_min, keep=keep)
        xm = -1.0 if self.design == "vehicle" else x_d
        om = output_map(system, [xm])
        Cs, Ds, ds, _ = sensor_rows(system, om, self.sensors)
        idx = dm.index
        zc = idx >= 0
        v = system.speed
        a = 2 * math.pi * self.n_min * v
        W = 2 * math.pi**2 * N_0**2 * ISO_CLASSES[self.road_class] * v  # the ISO slope spectrum, two-sided
        C_f = np.zeros((len(self.sensors), idx.size))
        C_f[:, zc] = Cs[0][:, idx[zc]]
        if self.reading == "road-aware":
            C_f[:, ~zc] = (Ds[0][:, 0] - (a / v) * Ds[0][:, 1])[:, None]
            G_w, d_w = dm.Gw[0], Ds[0][:, 1] / v
        else:  # the road's elevation as white noise through the tire, at the level of its PSD at low frequency
            G_w, d_w = state_space(system, [xm]).B_r[0][idx, 0], Ds[0][:, 0]
            W = W / a**2
        return dm.A[0], dm.b, C_f, ds, G_w, d_w, idx, W

    def design_on(self, plan) -> LQGDesign:
        """Regulator and filter on the plan's system, the filter discretised for its step.

        Parameters
        ----------
        plan : simulate.Plan
            A crossing of a quarter car (its system, step and design cache), or of a vehicle with several
            actuators (:func:`vbikit.control.lqg_general.design_general`: the multi-input vehicle design,
            ``K`` (B, m, n_f)).

        Returns
        -------
        LQGDesign
        """
        system = plan.system
        vm = system.vehicle
        if not system.single or vm.suspension is None or vm.actuators.shape[1] != 1:
            from .lqg_general import design_general  # several actuators (docs/model.md §21, "Several actuators")

            return design_general(self, plan)
        x_d = self.design_position(system)
        A, b, C_f, d_f, G_w, d_w, idx, W = self._model(system, x_d)
        dg = design_gains(system, self.weights, [x_d], self.reading, self.design, self.r, self.n_min,
                          cache=plan.cache.designs)
        zc = idx >= 0
        K = np.zeros((dg.K.shape[0], idx.size))
        K[:, zc] = dg.K[:, 0][:, idx[zc]]
        K[:, ~zc] = dg.h[:, :1]
        V0 = np.diag(self.noise_std**2 * plan.dt)
        V = V0 + W * np.outer(d_w, d_w)
        S = W * d_w[None, :]
        kf = kalman(A, C_f, G_w[:, None], W, V, S=S,
                    labels=lambda k: f"LQG filter ({', '.join(self.sensors)}; {self.reading}, {self.design})")
        L = kf.L[0]
        comp = lqg(A, b[:, None], C_f, K[:, None, :], L, D_y=d_f[:, None])
        rule = trapezoidal if self.discretisation == "trapezoidal" else foh
        Phi, G0, G1 = rule(A - L @ C_f, np.column_stack([b - L @ d_f, L]), plan.dt)
        return LQGDesign(A=A, B=b[:, None], C_y=C_f, D_y=d_f[:, None], G_w=G_w[:, None], W=W, V=V, S=S, K=K,
                         filter=kf, compensator=comp, index=idx, Phi=Phi, Gamma0=G0, Gamma1=G1, gains=dg)

    def feedback(self, plan) -> EstimatorFeedback:
        """The :class:`system.EstimatorFeedback` for a plan (one regulator per weight vector).

        Parameters
        ----------
        plan : simulate.Plan
            The crossing (a general plan gives a ``system.GeneralEstimatorFeedback``).

        Returns
        -------
        system.EstimatorFeedback
        """
        if plan.general is not None:  # several contact points or actuators, or lift-off
            from .lqg_general import feedback_general

            return feedback_general(self, plan)
        d = self.design_on(plan)
        C, D_r, d_a, d_0 = sensor_rows(plan.system, plan.outputs, self.sensors)
        return EstimatorFeedback(Phi=d.Phi, Gamma0=d.Gamma0, Gamma1=d.Gamma1, K=d.K, C_f=d.C_y, d_f=d.D_y[:, 0],
                                 index=d.index, sensors=self.sensors, C_y=C, D_y=D_r, d_y=d_a, d_0y=d_0,
                                 noise_std=self.noise_std, seed=int(self.seed), force_limit=self.force_limit)

    def describe(self) -> str:
        """One line for reports.

        Returns
        -------
        str
        """
        w = np.atleast_2d(np.asarray(self.weights, dtype=float))
        wt = ", ".join(f"{x:.4g}" for x in w[0]) if w.shape[0] == 1 else f"{w.shape[0]} weight vectors"
        return (f"LQG ({wt}; sensors {', '.join(self.sensors)}; {self.reading}, {self.design}, "
                f"road class {self.road_class})")
