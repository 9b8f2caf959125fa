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
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..road import ISO_CLASSES, N_0
from ..system import CoupledSystem, GeneralEstimatorFeedback, OutputMap, output_map, state_space
from .estimation import kalman, lqg
from .multi import multi_design_gains, multi_design_model

__all__ = ["general_sensor_rows", "design_general", "feedback_general"]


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
    """The LQG's design on a vehicle with several actuators (:meth:`LQG.design_on`), vehicle-only.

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
    vm = system.vehicle
    m, nw = vm.actuators.shape[1], vm.n_wheels
    if m == 0:
        raise ParameterError("LQG needs a vehicle with suspension actuators (this vehicle has none)")
    if law.design != "vehicle":
        raise ParameterError("an LQG on a vehicle with several actuators has the vehicle-only design (for now): "
                             "controller.design = 'vehicle'")
    dm = multi_design_model(system, [-1.0], law.reading, "vehicle", law.n_min)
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
    g = multi_design_gains(system, _kind_weights(theta, vm), [-1.0], law.reading, "vehicle", law.r, law.n_min,
                           cache=plan.cache.designs)
    K = np.concatenate([g.K[:, 0][:, :, dm.index], g.h[:, 0]], axis=2) if law.reading == "road-aware" else \
        g.K[:, 0][:, :, dm.index]
    V = np.diag(noise**2 * plan.dt) + D_w @ W @ D_w.T
    S = W @ D_w.T
    kf = kalman(A, C_f, G_w, W, V, S=S,
                labels=lambda k: f"LQG filter ({', '.join(names)}; {law.reading}, vehicle)")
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
        A general plan (several contact points or actuators, or lift-off).

    Returns
    -------
    system.GeneralEstimatorFeedback
    """
    d = law.design_on(plan)
    one = d.B.shape[1] == 1 and d.K.ndim == 2  # the one-wheel design (a quarter car)
    names, noise, C, D_r, D_a, D_c, d_0 = general_sensor_rows(plan.system, plan.dense_outputs(), law.sensors,
                                                              _noise_of(law))
    K = d.K[:, None, :] if one else d.K
    return GeneralEstimatorFeedback(Phi=d.Phi, Gamma0=d.Gamma0, Gamma1=d.Gamma1, K=K, C_f=d.C_y, d_f=d.D_y,
                                    index=d.index, sensors=names, C_y=C, D_y=D_r, d_y=D_a, d_0y=d_0, noise_std=noise,
                                    seed=int(law.seed), force_limit=law.force_limit, D_c=D_c)
