"""Controllers of the active ISD suspension (docs/model.md, §9 "Controller").

The controller returns the actuator force ``F_a`` (N, +F_a on ``m_s``, -F_a on
``m_u``) for a whole batch of cases as linear feedback on the coupled state
``z``, the contact position ``x_c`` and the road elevation under the wheel
``r_c``::

    F_a = -(K(x_c) z + h(x_c) r_c)

which is what :class:`vbikit.simulate.Feedback` carries into the time loop.

LQR design (docs/model.md): outputs ``Y = [u_s'', u_s - u_u, delta] = E zeta + f F_a``,
cost ``J = lim 1/T int Y^T Q_0 Y + r F_a^2 dt`` with ``Q_0 = diag(theta)``, so
``Q = E^T Q_0 E``, ``R = f^T Q_0 f + r``, ``N = E^T Q_0 f`` and
``K = R^-1 (b^T P + N^T)`` from the algebraic Riccati equation. Two readings:

- ``road-aware`` (default): ``zeta = [z, r_c]`` with ``r_c' = -2 pi n_min v r_c + noise``;
- ``road-blind``: ``zeta = z`` (the road is an unmodelled disturbance, ``h = 0``).

Two design models: ``coupled`` (the bridge modes at ``x_c`` included) and
``vehicle`` (the vehicle on a rigid deck; zero gain on bridge states). Two
schedules: ``frozen`` (gains designed on a grid of contact positions and
interpolated, the paper's time-freezing) and ``constant`` (one design, at
midspan by default).

Only ``theta_2/theta_1`` and ``theta_3/theta_1`` matter (``R`` scales with
``theta_1``): designs are computed with ``theta / theta_1``, so scaling all
weights together gives bit-identical gains.

Riccati equations: :func:`care` (Hamiltonian eigendecomposition, any single-input
problem) is the general routine and the fallback; the coupled designs of
:func:`design_gains` first go through :func:`care_family` (secular equation of
the return difference and modal pole placement, much faster, each design checked; README "Performance").
Several actuators: :func:`care_batch` (Hamiltonian or warm start, Newton-Kleinman refinement,
each design checked). State estimation: :func:`kalman` (steady-state Kalman filter, the dual
Riccati equation) and :func:`lqg` (the compensator on the measured outputs).

Files: ``riccati.py`` (:func:`care`, :func:`care_batch`), ``family.py`` (:func:`care_family`),
``model.py`` (:func:`design_model`), ``lqr.py`` (:func:`design_gains`), ``multi.py``
(:func:`multi_design_model`, :func:`multi_design_gains`: several actuators), ``preview.py``
(:func:`preview_gains`, :func:`delay_model`, :func:`preview_start`, :func:`preview_crossing`: wheelbase preview;
``MultiLQR(preview=p)`` runs it in the time loop), ``estimation.py``
(:func:`kalman`, :func:`lqg`), ``lqg_feedback.py`` (:class:`LQG`, the filter in the time loop; not ``lqg.py``,
which would shadow :func:`lqg`), ``controllers.py`` (:class:`Passive`, :class:`LQR`, :class:`MultiLQR`,
``CONTROLLERS``).

Several actuators (a half car, a truck, a fleet: one actuator per axle): :class:`MultiLQR`, or
:class:`LQR` on such a plan (:meth:`LQR.multi`); gains ``K`` (B, G, m, nz), ``h`` (B, G, m, n_w).
"""

from __future__ import annotations

from .controllers import DEFAULT_GRID, LQR, SCHEDULES, MultiLQR, Passive, ScheduledGains
from .estimation import KalmanFilter, LQGCompensator, kalman, lqg
from .family import FamilyDesigns, ModalFamily, care_family, modal_family
from .lqr import DesignGains, design_gains
from .multi import KINDS, WEIGHTINGS, MultiDesignGains, MultiDesignModel, cost_outputs, multi_design_gains
from .multi import multi_design_model
from .preview import PREVIEW_METHODS, PreviewGains, delay_model, preview_crossing, preview_gains, preview_start
from .model import DEFAULT_N_MIN, DESIGNS, READINGS, DesignModel, decoupled_modes, design_model
from .riccati import CareBatch, CareSolution, care, care_batch
from .semiactive import HOOK_MODES, Groundhook, Hook, Hybrid, Skyhook, hook_rows
from .actuation import Actuated
from .clipped import ClippedOptimal, PassiveFeedback
from .statespace import StateSpaceLaw
from .lqg_feedback import DISCRETISATIONS, IDEAL_SENSORS, LQG, SENSORS, LQGDesign, foh, sensor_rows, trapezoidal
from .lqg_feedback import GENERAL_SENSORS
from .lqg_general import general_sensor_rows

# Tolerances and the internal design routes, reachable as before (tests, benchmarks)
from .family import FAMILY_RESIDUAL_TOL as FAMILY_RESIDUAL_TOL
from .lqr import _care_pairs as _care_pairs, _family_designs as _family_designs
from .lqr import _hamiltonian_designs as _hamiltonian_designs, _modal_family_of as _modal_family_of
from .riccati import RESIDUAL_TOL as RESIDUAL_TOL

#: The controllers by the name a scenario gives them (``[controller] kind``): a new controller is one
#: class with ``feedback(plan)`` and ``describe()``, added here.
CONTROLLERS = {"passive": Passive, "lqr": LQR, "lqg": LQG, "skyhook": Skyhook, "groundhook": Groundhook,
               "hybrid": Hybrid, "clipped-optimal": ClippedOptimal, "state-space": StateSpaceLaw}

__all__ = [
    "Passive",
    "LQR",
    "Hook",
    "Skyhook",
    "Groundhook",
    "Hybrid",
    "HOOK_MODES",
    "hook_rows",
    "Actuated",
    "ClippedOptimal",
    "PassiveFeedback",
    "StateSpaceLaw",
    "care",
    "CareSolution",
    "design_model",
    "design_gains",
    "decoupled_modes",
    "DesignModel",
    "READINGS",
    "DESIGNS",
    "SCHEDULES",
    "DEFAULT_GRID",
    "DEFAULT_N_MIN",
    "CONTROLLERS",
    "DesignGains",
    "ScheduledGains",
    "FamilyDesigns",
    "care_family",
    "modal_family",
    "ModalFamily",
    "care_batch",
    "CareBatch",
    "kalman",
    "KalmanFilter",
    "lqg",
    "LQGCompensator",
    "MultiLQR",
    "multi_design_gains",
    "multi_design_model",
    "MultiDesignGains",
    "MultiDesignModel",
    "cost_outputs",
    "KINDS",
    "WEIGHTINGS",
    "preview_gains",
    "PreviewGains",
    "delay_model",
    "preview_crossing",
    "preview_start",
    "PREVIEW_METHODS",
    "LQG",
    "LQGDesign",
    "SENSORS",
    "IDEAL_SENSORS",
    "GENERAL_SENSORS",
    "general_sensor_rows",
    "sensor_rows",
    "foh",
    "trapezoidal",
    "DISCRETISATIONS",
]

# The public names are documented (and their docstrings tested) as vbikit.control's, where users
# import them from: the package's files are its implementation.
for _name in __all__:
    _obj = globals()[_name]
    if callable(_obj) and getattr(_obj, "__module__", "").startswith(__name__ + "."):
        _obj.__module__ = __name__
del _name, _obj
