"""LQG on vehicles with several actuators and on general plans (docs/model.md §21, "Several actuators").

The regulator is the multi-input LQR of the vehicle-only design (:func:`multi_design_gains`,
``design="vehicle"``: the vehicle on a rigid deck, the bridge's motion under the wheels part of the road
the car sees), the filter a steady-state Kalman filter on the same model (:func:`multi_design_model`):
the vehicle's states and, road-aware, one road state per contact point, ``r_w' = -a_w r_w + w_w``, each
``w_w`` white of the intensity of the ISO class the filter assumes (independent between the contact
points: the filter does not know the rear wheel follows the front one). Sensors are rows of the plan's
output map: a kind (``"suspension_travel"``) is its row on every axle (``suspension_travel_1``, ...), a
numbered name one axle's; the body is sensed by its vertical and pitch accelerometers
(``body_acceleration``, ``pitch_acceleration``: the outputs of the body's centre). The filter is
discretised by the plant's trapezoidal rule and runs in the general kernel
(a law of the one loop, :mod:`vbikit.simulate.loop`).

On several vehicles (a convoy, ``[[vehicles]]``) each vehicle with actuators carries its own LQG
(:func:`fleet_parts`, :func:`feedback_fleet`): the design the LQG has on that vehicle alone (the bridge
with that vehicle on it), its own filter over its own sensors and its own regulator; the fleet's law is
the block-diagonal stack of the vehicles' laws, each vehicle's sensor noise its own seeded stream
(:class:`FleetEstimatorFeedback`).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError
from ..road import ISO_CLASSES, N_0
from ..system import CoupledSystem, GeneralEstimatorFeedback, OutputMap, output_map, quantity, state_space
from ..vehicle import VehicleMatrices
from .estimation import kalman, lqg
from .multi import _decoupled, multi_design_gains, multi_design_model

__all__ = ["general_sensor_rows", "design_general", "feedback_general", "VehiclePart", "fleet_parts", "fleet_designs",
           "feedback_fleet", "FleetEstimatorFeedback"]


def _rows_of(om: OutputMap, i: int, m: int, nw: int):
    Gn = om.C.shape[0]
    D_a = om.D_a if om.D_a is not None else om.d_a[:, None]
    D_c = om.D_c[:, i] if om.D_c is not None else np.zeros((Gn, nw))
    return om.C[:, i], om.D_r[:, i], D_a[i, :m], D_c, om.d_0[:, i]


def general_sensor_rows(system: CoupledSystem, om: OutputMap, sensors, noise_std=None):
    """Rows ``y = C z + D_r e + D_a F + D_c c + d_0`` of the named sensors on a vehicle with several axles.

    A name of the output map is its row; a kind (``"suspension_travel"``, ``"body_acceleration"``) every
    output of that kind (``suspension_travel_1``, ``suspension_travel_2``, ...); ``"vehicle_states"``
    every vehicle state (idealised); ``"wheel_acceleration"`` the quarter car's (as :func:`sensor_rows`).

    Parameters
    ----------
    system : system.CoupledSystem
        The coupled model.
    om : system.OutputMap
        Its output map at ``G`` positions (``D_c`` may be absent: zero).
    sensors : sequence of str
        Sensor names (``LQG.sensors``).
    noise_std : ndarray (len(sensors),), optional
        Noise of each name, standard deviation per sample; a name's rows share it. Default: each kind's
        (``control.SENSORS``, ``IDEAL_SENSORS``, ``GENERAL_SENSORS``; ``vehicle_states`` 1e-4 on the
        displacements, 1e-3 on the velocities).

    Returns
    -------
    names : tuple of str
        The rows' names.
    noise : ndarray (p,)
    C : ndarray (G, p, nz)
    D_r : ndarray (G, p, 2 n_w)
    D_a : ndarray (p, m)
    D_c : ndarray (G, p, n_w)
    d_0 : ndarray (G, p)
    """
    vm = system.vehicle
    m, nw, nz = vm.actuators.shape[1], vm.n_wheels, system.n_state
    Gn = om.C.shape[0]
    names, noise, rows = [], [], []
    from .lqg_feedback import GENERAL_SENSORS, IDEAL_SENSORS, SENSORS, _sensor_kind

    kinds = {**SENSORS, **IDEAL_SENSORS, **GENERAL_SENSORS}
    default = noise_std is None
    if default:
        noise_std = [kinds.get(_sensor_kind(s), 1e-4) for s in sensors]
    for s, sig in zip(sensors, noise_std):
        if s in om.names:
            names.append(s)
            noise.append(sig)
            rows.append(_rows_of(om, om.index(s), m, nw))
        elif s == "vehicle_states":
            for d in vm.dof_names:
                for vel in (False, True):
                    j = system.state_index(d + ("'" if vel else ""))
                    c = np.zeros((Gn, nz))
                    c[:, j] = 1.0
                    names.append(d + ("'" if vel else ""))
                    noise.append(sig if not default else (1e-3 if vel else 1e-4))
                    rows.append((c, np.zeros((Gn, 2 * nw)), np.zeros(m), np.zeros((Gn, nw)), np.zeros(Gn)))
        elif s == "wheel_acceleration" and nw == 1 and system.single:
            mm = vm.M.sum(axis=0)
            ib, it = om.index("body_acceleration"), om.index("tire_force")
            rb, rt = _rows_of(om, ib, m, nw), _rows_of(om, it, m, nw)
            names.append(s)
            noise.append(sig)
            rows.append(tuple(-(t + mm[0] * b) / mm[1] for t, b in zip(rt, rb)))
        else:
            found = [n_ for n_ in om.names if n_.startswith(s + "_") and n_[len(s) + 1:].isdigit()]
            if not found:
                raise ParameterError(f"sensor {s!r} is not available on this vehicle; its outputs are "
                                     f"{', '.join(om.names)} (and vehicle_states)")
            for n_ in found:
                names.append(n_)
                noise.append(sig)
                rows.append(_rows_of(om, om.index(n_), m, nw))
    if len(set(names)) != len(names):
        raise ParameterError(f"controller.sensors = {list(sensors)!r} names a sensor row twice ({', '.join(names)})")
    C = np.stack([r[0] for r in rows], axis=1)
    D_r = np.stack([r[1] for r in rows], axis=1)
    D_a = np.stack([np.asarray(r[2], dtype=float).reshape(m) for r in rows], axis=0)
    D_c = np.stack([r[3] for r in rows], axis=1)
    d_0 = np.stack([r[4] for r in rows], axis=1)
    return tuple(names), np.asarray(noise, dtype=float), C, D_r, D_a, D_c, d_0


def design_general(law, plan):
    """The LQG's design on a vehicle with several actuators (:meth:`LQG.design_on`): vehicle-only, or coupled
    (the bridge modes in the filter and the regulator, frozen with the front contact point at midspan, as
    the quarter car's coupled LQG; the modes no contact point moves and nothing damps left out).

    Parameters
    ----------
    law : control.LQG
    plan : simulate.Plan

    Returns
    -------
    LQGDesign
        ``B`` (n_f, m), ``D_y`` (p, m), ``G_w`` (n_f, n_w), ``W`` (n_w, n_w), ``K`` (B, m, n_f); ``index``
        ``-(w + 1)`` for the road state of contact point ``w``; ``gains`` a ``MultiDesignGains``.
    """
    from .controllers import _kind_weights
    from .lqg_feedback import LQGDesign, foh, trapezoidal

    system = plan.system
    parts = fleet_parts(system, plan.cache.designs)
    if parts is not None and len(parts) > 1:
        raise ParameterError(f"an LQG on {len(parts)} vehicles is one design per vehicle: "
                             "control.lqg_general.fleet_designs(law, plan)")
    vm = system.vehicle
    m, nw = vm.actuators.shape[1], vm.n_wheels
    if m == 0:
        raise ParameterError("LQG needs a vehicle with suspension actuators (this vehicle has none)")
    coupled = law.design == "coupled"
    x_d = law.design_position(system)
    keep = ~_decoupled(system, np.array([x_d]))[0] if coupled else None  # the modes the regulator's design keeps
    dm = multi_design_model(system, [x_d], law.reading, law.design, law.n_min, keep=keep)
    n = dm.A.shape[1]
    om = output_map(system, dm.x_c)
    names, noise, Cs, Ds, Da, _, _ = general_sensor_rows(system, om, law.sensors, _noise_of(law))
    v = system.wheel_speeds
    a = 2 * math.pi * law.n_min * v
    Ww = 2 * math.pi**2 * N_0**2 * ISO_CLASSES[law.road_class] * v  # per contact point (the slope spectrum)
    p = len(names)
    if law.reading == "road-aware":
        nf = n + nw
        A = np.zeros((nf, nf))
        A[:n, :n] = dm.A[0]
        A[:n, n:] = dm.A_r[0]
        A[n:, n:] = -np.diag(a)
        B = np.vstack([dm.B, np.zeros((nw, m))])
        C_f = np.zeros((p, nf))
        C_f[:, :n] = Cs[0][:, dm.index]
        for w in range(nw):
            C_f[:, n + w] = Ds[0][:, 2 * w] - (a[w] / v[w]) * Ds[0][:, 2 * w + 1]
        G_w = dm.G_w[0]
        D_w = Ds[0][:, 1::2] / v[None, :]
        W = np.diag(Ww)
        index = np.r_[dm.index, -(np.arange(nw) + 1)]
    else:
        nf = n
        A, B = dm.A[0], dm.B
        C_f = Cs[0][:, dm.index]
        G_w = state_space(system, dm.x_c).B_r[0][dm.index][:, 0::2]
        D_w = Ds[0][:, 0::2]
        W = np.diag(Ww / a**2)
        index = np.asarray(dm.index)
    theta = np.atleast_2d(np.asarray(law.weights, dtype=float))
    w, weighting = _kind_weights(theta, system)
    g = multi_design_gains(system, w, [x_d], law.reading, law.design, law.r, law.n_min, weighting,
                           cache=plan.cache.designs)
    K = np.concatenate([g.K[:, 0][:, :, dm.index], g.h[:, 0]], axis=2) if law.reading == "road-aware" else \
        g.K[:, 0][:, :, dm.index]
    V = np.diag(noise**2 * plan.dt) + D_w @ W @ D_w.T
    S = W @ D_w.T
    kf = kalman(A, C_f, G_w, W, V, S=S,
                labels=lambda k: f"LQG filter ({', '.join(names)}; {law.reading}, {law.design})")
    L = kf.L[0]
    comp = lqg(A, B, C_f, K, L, D_y=Da)
    rule = trapezoidal if law.discretisation == "trapezoidal" else foh
    Phi, G0, G1 = rule(A - L @ C_f, np.column_stack([B - L @ Da, L]), plan.dt)
    return LQGDesign(A=A, B=B, C_y=C_f, D_y=Da, G_w=G_w, W=W, V=V, S=S, K=K, filter=kf, compensator=comp,
                     index=index, Phi=Phi, Gamma0=G0, Gamma1=G1, gains=g)


def _noise_of(law):
    """The law's noise per sensor name, or None for the kinds' defaults."""
    return None if law.noise is None else law.noise_std


def feedback_general(law, plan) -> GeneralEstimatorFeedback:
    """The :class:`system.GeneralEstimatorFeedback` of an LQG on a general plan (:meth:`LQG.feedback`).

    Parameters
    ----------
    law : control.LQG
    plan : simulate.Plan
        A general plan (several contact points or actuators, or lift-off); of several vehicles
        (``system.coupled_system(fleet=...)``): one LQG per vehicle (:func:`feedback_fleet`).

    Returns
    -------
    system.GeneralEstimatorFeedback
    """
    if fleet_parts(plan.system, plan.cache.designs) is not None:
        return feedback_fleet(law, plan)
    d = law.design_on(plan)
    rows = general_sensor_rows(plan.system, plan.dense_outputs(), law.sensors, _noise_of(law))
    return _feedback_of(law, d, rows)


def _feedback_of(law, d, rows) -> GeneralEstimatorFeedback:
    """The feedback of a design ``d`` (:class:`LQGDesign`) and the sensor rows ``rows`` (:func:`general_sensor_rows`)."""
    one = d.B.shape[1] == 1 and d.K.ndim == 2  # the one-wheel design (a quarter car)
    names, noise, C, D_r, D_a, D_c, d_0 = rows
    K = d.K[:, None, :] if one else d.K
    return GeneralEstimatorFeedback(Phi=d.Phi, Gamma0=d.Gamma0, Gamma1=d.Gamma1, K=K, C_f=d.C_y, d_f=d.D_y,
                                    index=d.index, sensors=names, C_y=C, D_y=D_r, d_y=D_a, d_0y=d_0, noise_std=noise,
                                    seed=int(law.seed), force_limit=law.force_limit, D_c=D_c)


# --------------------------------------------------------------------------- several vehicles


class VehiclePart(NamedTuple):
    """One vehicle of a fleet's coupled system (:func:`fleet_parts`).

    Attributes
    ----------
    number : int
        Its number in the fleet (from 1, the order of ``system.fleet_matrices``).
    system : system.CoupledSystem
        The bridge with this vehicle alone on it (its own speed; contact offsets from its front one).
    dofs : ndarray of int
        Its degrees of freedom among the fleet's vehicle degrees of freedom.
    wheels : ndarray of int
        Its contact points among the fleet's.
    actuators : ndarray of int
        Its actuator columns among the fleet's.
    """

    number: int
    system: CoupledSystem
    dofs: np.ndarray
    wheels: np.ndarray
    actuators: np.ndarray

    def z_columns(self, fleet: CoupledSystem) -> np.ndarray:
        """The fleet's state column of each state of :attr:`system` (``z = [q, u, q', u']``).

        Parameters
        ----------
        fleet : system.CoupledSystem
            The fleet's coupled system.

        Returns
        -------
        ndarray of int
        """
        N, n = fleet.n_modes, fleet.n_dof
        return np.r_[np.arange(N), N + self.dofs, n + np.arange(N), n + N + self.dofs].astype(np.int64)


class _NotAFleet(Exception):
    """The system's vehicle form is not ``system.fleet_matrices``'s (then it is one vehicle)."""


def _block(mask: np.ndarray) -> np.ndarray:
    """The indices of ``mask``, which must be one contiguous range."""
    idx = np.flatnonzero(mask)
    if idx.size and not np.array_equal(idx, np.arange(idx[0], idx[-1] + 1)):
        raise _NotAFleet
    return idx


def fleet_parts(system: CoupledSystem, cache: dict | None = None):
    """The vehicles of a fleet's coupled system (``system.coupled_system(fleet=...)``), or ``None`` for one vehicle.

    A fleet's vehicle form is block-diagonal (``system.fleet_matrices``: degrees of freedom named
    ``<dof>_<vehicle>``, contact points and actuators in vehicle order); each vehicle with a degree of
    freedom is cut out of it with its contact points (those whose tire is on its degrees of freedom),
    actuators, accelerations and suspensions, as the bridge with that vehicle alone on it. Moving
    forces (no degree of freedom) are not parts. A system with wheel speeds whose vehicle form is not
    that (built by hand) is one vehicle: ``None``.

    Parameters
    ----------
    system : system.CoupledSystem
    cache : dict, optional
        Keeps the parts (a plan's design cache).

    Returns
    -------
    tuple of VehiclePart, or None
    """
    if system.speeds is None:
        return None
    key = ("lqg_general", "fleet_parts")
    if cache is not None and key in cache:
        return cache[key]
    try:
        parts = _cut_fleet(system)
    except _NotAFleet:
        parts = None
    if cache is not None:
        cache[key] = parts
    return parts


def _cut_fleet(system: CoupledSystem) -> tuple:
    """:func:`fleet_parts` (raises :class:`_NotAFleet`)."""
    vm = system.vehicle
    nums = []
    for name in vm.dof_names:
        _, _, num = name.rpartition("_")
        if not num.isdigit():
            raise _NotAFleet
        nums.append(int(num))
    nums = np.asarray(nums, dtype=int)
    wheel_dof = np.array([-1 if w is None else int(w) for w in vm.wheels], dtype=int)
    sus = np.asarray(vm.suspensions, dtype=float)
    parts = []
    for v in dict.fromkeys(nums.tolist()):
        own = nums == v
        dofs = _block(own)
        wheels = _block((wheel_dof >= 0) & own[np.maximum(wheel_dof, 0)])
        acts = _block(np.any(vm.actuators[own] != 0.0, axis=0))
        mats = (vm.M, vm.C, vm.K)
        if (any(np.any(A[own][:, ~own] != 0.0) or np.any(A[~own][:, own] != 0.0) for A in mats)
                or np.any(vm.actuators[~own][:, acts] != 0.0) or wheels.size == 0):
            raise _NotAFleet
        accs = []
        for name, dof in vm.accelerations:
            if isinstance(dof, (int, np.integer)):
                if own[int(dof)]:
                    accs.append((name, int(dof) - int(dofs[0])))
            elif np.any(np.asarray(dof)[own] != 0.0):
                accs.append((name, np.asarray(dof, dtype=float)[dofs]))
        srows = [k for k in range(sus.shape[0]) if np.any(sus[k, own] != 0.0)]
        o = vm.offsets[wheels]
        vmi = VehicleMatrices(
            M=vm.M[np.ix_(dofs, dofs)], C=vm.C[np.ix_(dofs, dofs)], K=vm.K[np.ix_(dofs, dofs)],
            wheels=tuple(int(wheel_dof[w]) - int(dofs[0]) for w in wheels), offsets=o - o[0], k_u=vm.k_u[wheels],
            c_u=vm.c_u[wheels], actuators=vm.actuators[np.ix_(dofs, acts)], loads=vm.loads[wheels],
            accelerations=tuple(accs), suspensions=sus[srows][:, dofs].reshape(len(srows), dofs.size),
            suspension_wheel=tuple(int(vm.suspension_wheel[k]) - int(wheels[0]) for k in srows),
            dof_names=tuple(vm.dof_names[i].rpartition("_")[0] for i in dofs))
        sub = CoupledSystem(modes=system.modes, vehicle=vmi, speed=float(system.wheel_speeds[wheels[0]]),
                            C_b=system.C_b)
        parts.append(VehiclePart(number=int(v), system=sub, dofs=dofs, wheels=wheels, actuators=acts))
    return tuple(parts)


def _vehicle_plan(part: VehiclePart, plan):
    """What an LQG design reads of a plan (system, step, design cache) for one vehicle of a fleet's plan; kept in
    the fleet plan's design cache and shared by identical vehicles (a convoy's copies: their contact offsets,
    made relative to their front one, agree to rounding, 1e-9 m here)."""
    vm = part.system.vehicle
    arrays = (vm.M, vm.C, vm.K, np.round(vm.offsets, 9), vm.k_u, vm.c_u, vm.actuators, vm.loads, vm.suspensions)
    key = ("lqg_general", "vehicle", part.system.speed, tuple(np.asarray(a, dtype=float).tobytes() for a in arrays),
           vm.wheels, vm.suspension_wheel, tuple((n, np.asarray(d, dtype=float).tobytes()) for n, d in vm.accelerations))
    cache = plan.cache.designs
    if key not in cache:
        names = output_map(part.system, [-1.0], X=np.full((1, vm.n_wheels), -1.0), quantities=()).names
        cache[key] = SimpleNamespace(system=part.system, dt=plan.dt, cache=SimpleNamespace(designs={}), names=names)
    return cache[key]


def fleet_designs(law, plan) -> tuple:
    """Each vehicle's LQG design on a fleet's plan: the design the LQG has on that vehicle alone.

    Parameters
    ----------
    law : control.LQG
    plan : simulate.Plan
        A plan of several vehicles (``system.coupled_system(fleet=...)``).

    Returns
    -------
    tuple of (VehiclePart, LQGDesign)
        The vehicles with actuators, in fleet order.
    """
    parts = fleet_parts(plan.system, plan.cache.designs)
    if parts is None:
        raise ParameterError("fleet_designs needs a plan of several vehicles (system.coupled_system(fleet=...))")
    done = {}  # identical vehicles (one shared plan of them): one design
    out = []
    for p in parts:
        if p.actuators.size:
            vp = _vehicle_plan(p, plan)
            if id(vp) not in done:
                with _on_vehicle(p):
                    done[id(vp)] = law.design_on(vp)
            out.append((p, done[id(vp)]))
    out = tuple(out)
    if not out:
        raise ParameterError("LQG needs a vehicle with suspension actuators (no vehicle of this fleet has one)")
    return out


@contextmanager
def _on_vehicle(part: VehiclePart):
    """A refusal of one vehicle's LQG names the vehicle."""
    try:
        yield
    except ParameterError as e:
        raise ParameterError(f"vehicle {part.number} of the fleet ({', '.join(part.system.vehicle.dof_names)}): "
                             f"{e}") from None


#: Time points of one block of a vehicle's sensor rows along a fleet's crossing.
_ROWS_BLOCK = 2048


def _sensor_rows_along(part: VehiclePart, X: np.ndarray, sensors, noise_std):
    """:func:`general_sensor_rows` of one vehicle alone on the bridge at its contact positions ``X`` (nt, n_w of
    the vehicle), block by block of time points; the steps with every contact point off the span share the rows
    of one (the rigid road: no mode shape under the vehicle)."""
    L = part.system.length
    on = np.flatnonzero(np.any((X >= 0.0) & (X <= L), axis=1))
    off = np.flatnonzero(~np.any((X >= 0.0) & (X <= L), axis=1))
    at = np.r_[on, off[:1]]  # the steps whose rows are made
    blocks = []
    for a in range(0, at.size, _ROWS_BLOCK):
        Xb = X[at[a:a + _ROWS_BLOCK]]
        om = output_map(part.system, Xb[:, 0], X=Xb, quantities=())
        blocks.append(general_sensor_rows(part.system, om, sensors, noise_std))
    names, noise, _, _, D_a, _, _ = blocks[0]
    src = np.full(X.shape[0], on.size, dtype=np.int64)  # each step's row among the made ones
    src[on] = np.arange(on.size)
    C, D_r, D_c, d_0 = (np.concatenate([b[k] for b in blocks])[src] for k in (2, 3, 5, 6))
    return names, noise, C, D_r, D_a, D_c, d_0


def _fleet_sensor_names(plan, part: VehiclePart, names) -> list:
    """The fleet's names of a vehicle's sensor rows: its outputs' fleet names (``suspension_travel_3``), its states
    the fleet's state names (``z_b_2'``), a derived sensor its name and the vehicle's number."""
    fleet, sub = plan.system, part.system
    key = ("lqg_general", "fleet outputs off the span")
    if key not in plan.cache.designs:
        plan.cache.designs[key] = output_map(fleet, [-1.0], X=np.full((1, fleet.vehicle.n_wheels), -1.0),
                                             quantities=())
    off = plan.cache.designs[key]
    zc = part.z_columns(fleet)
    ecols = np.ravel(np.c_[2 * part.wheels, 2 * part.wheels + 1])
    D_a = off.D_a if off.D_a is not None else np.zeros((len(off.names), 0))
    mine = (np.any(off.C[0][:, zc[sub.n_modes:sub.n_dof]] != 0.0, axis=1)
            | np.any(off.C[0][:, zc[sub.n_dof + sub.n_modes:]] != 0.0, axis=1)
            | np.any(off.D_r[0][:, ecols] != 0.0, axis=1) | np.any(D_a[:, part.actuators] != 0.0, axis=1))
    local = _vehicle_plan(part, plan).names
    to_fleet = {}
    for q in dict.fromkeys(quantity(n) for n in local):
        ours = [n for n, k in zip(off.names, mine) if k and quantity(n) == q]
        theirs = [n for n in local if quantity(n) == q]
        to_fleet.update(zip(theirs, ours))
    states = {}
    for i, d in enumerate(sub.vehicle.dof_names):
        states[d] = fleet.vehicle.dof_names[part.dofs[i]]
        states[d + "'"] = states[d] + "'"
    return [to_fleet.get(n) or states.get(n) or f"{n}_{part.number}" for n in names]


@dataclass(frozen=True, eq=False)
class FleetEstimatorFeedback(GeneralEstimatorFeedback):
    """The LQG of several vehicles: each vehicle's own filter and regulator, stacked block-diagonally
    (:func:`feedback_fleet`).

    As :class:`system.GeneralEstimatorFeedback`; the sensor rows are the vehicles' in fleet order and each
    vehicle's noise is its own stream: vehicle ``v``'s rows draw from ``(seed, b)`` for the fleet's first
    vehicle (the numbers it draws alone), from ``(seed, b, v)`` for the others.

    Attributes
    ----------
    vehicles : tuple of (int, int)
        ``(vehicle number, sensor rows)`` of each vehicle's block of the sensor rows, in row order.
    """

    vehicles: tuple = ()

    def __post_init__(self):
        super().__post_init__()
        v = tuple((int(a), int(b)) for a, b in self.vehicles)
        if sum(b for _, b in v) != len(self.sensors) or any(a < 1 or b < 0 for a, b in v):
            raise ParameterError(f"fleet estimator vehicles {self.vehicles!r} must give (vehicle number >= 1, sensor "
                                 f"rows) whose rows add up to the {len(self.sensors)} sensors")
        object.__setattr__(self, "vehicles", v)

    def noise(self, cases, nt: int) -> np.ndarray:
        """The sensor noise of the given cases, each vehicle's block from its own seeded stream.

        Parameters
        ----------
        cases : sequence of int
            Case numbers in the batch.
        nt : int
            Time steps.

        Returns
        -------
        ndarray (len(cases), nt, p)
        """
        out = np.empty((len(cases), nt, self.noise_std.size))
        for j, b in enumerate(cases):
            c, o = self.noise_case(b), 0
            for v, p in self.vehicles:
                key = (int(self.seed), c) if v == 1 else (int(self.seed), c, v)  # v >= 2: no trailing zero
                out[j, :, o:o + p] = np.random.default_rng(key).standard_normal((nt, p))
                o += p
        out *= self.noise_std
        return out


def feedback_fleet(law, plan) -> FleetEstimatorFeedback:
    """The LQG of several vehicles: each vehicle with actuators its own (docs/model.md §21, "Several vehicles").

    Each vehicle's filter and regulator are the design the LQG has on that vehicle alone
    (:func:`fleet_designs`), over its own sensors (:func:`general_sensor_rows` of the vehicle alone on the
    bridge, at its contact positions along the crossing); the fleet's law stacks them: block-diagonal
    ``Phi``, ``C_f``, ``K``, the filters' input columns ``u = [F, y]`` placed on the fleet's actuators and the
    vehicles' sensor blocks, the sensor rows on the fleet's state, road and actuator columns.

    Parameters
    ----------
    law : control.LQG
    plan : simulate.Plan
        A general plan of several vehicles.

    Returns
    -------
    FleetEstimatorFeedback
    """
    fleet = plan.system
    nz, nw, m = fleet.n_state, fleet.vehicle.n_wheels, fleet.vehicle.actuators.shape[1]
    nt = plan.nt
    X = np.asarray(plan.X, dtype=float)
    blocks = []
    for part, d in fleet_designs(law, plan):
        with _on_vehicle(part):
            rows = _sensor_rows_along(part, X[:, part.wheels], law.sensors, _noise_of(law))
        fb = _feedback_of(law, d, rows)
        blocks.append((part, fb, _fleet_sensor_names(plan, part, fb.sensors)))
    nf = sum(fb.Phi.shape[0] for _, fb, _ in blocks)
    p = sum(len(fb.sensors) for _, fb, _ in blocks)
    Bk = max(fb.K.shape[0] for _, fb, _ in blocks)
    Phi, G0, G1 = np.zeros((nf, nf)), np.zeros((nf, m + p)), np.zeros((nf, m + p))
    K, C_f, d_f = np.zeros((Bk, m, nf)), np.zeros((p, nf)), np.zeros((p, m))
    C_y, D_y, d_y = np.zeros((nt, p, nz)), np.zeros((nt, p, 2 * nw)), np.zeros((p, m))
    d_0y, D_c, noise = np.zeros((nt, p)), np.zeros((nt, p, nw)), np.zeros(p)
    index = np.zeros(nf, dtype=np.int64)
    names, vehicles = [], []
    f0 = y0 = 0
    for part, fb, fnames in blocks:
        fi, yi = slice(f0, f0 + fb.Phi.shape[0]), slice(y0, y0 + len(fb.sensors))
        a = part.actuators
        zc = part.z_columns(fleet)
        ec = np.ravel(np.c_[2 * part.wheels, 2 * part.wheels + 1])
        ucols = np.r_[a, m + np.arange(yi.start, yi.stop)]  # u = [F, y] of the vehicle in the fleet's
        Phi[fi, fi] = fb.Phi
        G0[fi, ucols], G1[fi, ucols] = fb.Gamma0, fb.Gamma1
        K[:, a, fi] = fb.K  # (a batch of one broadcast)
        C_f[yi, fi], d_f[yi, a] = fb.C_f, fb.d_f
        C_y[:, yi, zc], D_y[:, yi, ec], d_y[yi, a] = fb.C_y, fb.D_y, fb.d_y
        d_0y[:, yi], D_c[:, yi, part.wheels], noise[yi] = fb.d_0y, fb.D_c, fb.noise_std
        j = np.asarray(fb.index, dtype=np.int64)
        index[fi] = np.where(j >= 0, zc[np.maximum(j, 0)], -(part.wheels[np.maximum(-j - 1, 0)] + 1))
        names += fnames
        vehicles.append((part.number, len(fb.sensors)))
        f0, y0 = fi.stop, yi.stop
    return FleetEstimatorFeedback(Phi=Phi, Gamma0=G0, Gamma1=G1, K=K, C_f=C_f, d_f=d_f, index=index,
                                  sensors=tuple(names), C_y=C_y, D_y=D_y, d_y=d_y, d_0y=d_0y, noise_std=noise,
                                  seed=int(law.seed), force_limit=law.force_limit, D_c=D_c, vehicles=tuple(vehicles))
