"""Batched fixed-step time integration of the coupled vehicle-bridge system.

Called, this module is the front door: ``vbikit.simulate(scenario, **overrides)`` runs one
crossing of a scenario as ``vbikit simulate`` does (:func:`vbikit.api.simulate`). Its public
names are ``__all__``; the kernel modules below it are internal.

Method
------
The trapezoidal rule (Crank-Nicolson) on the first-order system of
``system.state_space``::

    (I - h/2 A_{k+1}) z_{k+1} = (I + h/2 A_k) z_k
                                + h/2 (B_k e_k + B_{k+1} e_{k+1} + f_k + f_{k+1} + b (F_k + F_{k+1}))

with ``e = [r, r']`` the road under the wheel and ``F`` the actuator force. It
is A-stable, second order, and adds no numerical damping, which matters for
bridge modes whose damping ratios are 1e-7..1e-6 (docs/model.md). Everything that
does not depend on the case (``T_k = (I - h/2 A_{k+1})^{-1} (I + h/2 A_k)`` and
the input columns) is computed once per time step in :func:`prepare`, in one
batched solve (for one crossing without output rows, span by span of its time
loop instead); the per-case work is a matrix-vector product.

Feedback ``F = -(g(x_c) . z + h(x_c) r_c)`` is implicit: with
``P = T_k z_k + ... + w_k F_k`` and ``w_k = (I - h/2 A_{k+1})^{-1} h/2 b`` the
new state is ``z_{k+1} = P + w_k F_{k+1}`` and
``F_{k+1} = -(g . P + h r_{k+1}) / (1 + g . w_k)`` (Sherman-Morrison of the
rank-one feedback term), then clipped to the force limit if there is one.

The default steps were chosen by measurement against ``scipy.integrate.solve_ivp``
(DOP853, rtol 1e-10 when measured, 1e-9 in the tests; ``tests/reference.py``, ``tests/test_simulate.py``, README
"Accuracy"): ``DEFAULT_DT = 5e-4`` s keeps every on-bridge RMS output of a
passive crossing within 2e-4 of the reference; high-gain LQR loops are faster
than the passive system, and the PSO optimum of the paper's case needs
``DEFAULT_DT_CONTROLLED = 2.5e-4`` s to stay within 1e-3 (the error falls as
dt^2: 1.7e-3 at 5e-4, 4e-4 at 2.5e-4).
"""

from __future__ import annotations

from ..system import Feedback  # noqa: F401
from .grid import (  # noqa: F401
    DEFAULT_DT,
    DEFAULT_DT_CONTROLLED,
    MIN_STEPS_PER_PERIOD,
    _leave_time,
    check_dt,
    crossing_window,
    default_dt,
    highest_frequency,
    phase_error,
    steps_per_period,
    time_grid,
)
from .inputs import (  # noqa: F401
    _check_road,
    _gain_table,
    _general_gains,
    _road_inputs,
    _road_inputs_general,
    _stencil,
    _writable,
    interpolation_stencil,
    road_inputs,
    sample_instants,
)
from .kernels import KERNELS  # noqa: F401
from .plan import (  # noqa: F401
    NOISE_CACHE_CASES,
    OUTPUT_BLOCK_BYTES,
    PREPARE_BLOCK,
    PREPARE_BYTES,
    GeneralOutputs,
    Plan,
    PlanCache,
    _compress_outputs,
    _compress_steps,
    _compressed_contact,
    _compressed_outputs,
    _compressed_steps,
    _distinct_steps,
    _entries,
    _expand,
    _points,
    _prepare_block,
    _prepare_general,
    _rows_of,
    _select,
    _step_blocks,
    _step_rows,
    _step_rows_general,
    _step_rows_reduced,
    _StepLayout,
    _vehicle_blocks,
    general_plan,
    prepare,
)
from .results import _FLOAT_MAX, IMPLAUSIBLE_PEAKS, Results, Statistics, _warn_if_diverging, _window  # noqa: F401
from .run import (  # noqa: F401
    _CPUS,
    _LOOP_ONLY,
    FEEDBACK_LANES,
    GENERAL_LANES,
    LANE_WIDTHS,
    PORTABLE_WIDTHS,
    SMALL_BATCH,
    _act,
    _batch,
    _batch_kernel,
    _case_results,
    _chunks,
    _damper_blocks,
    _estimator_bundle,
    _general_accumulators,
    _general_record,
    _general_results,
    _is_law,
    _lanes,
    _law_cases,
    _law_context,
    _outputs_of_run,
    _run_case_kernel,
    _run_chunks,
    _Selection,
    _sensor_noise,
    _simulate_actuated,
    _simulate_callable,
    _simulate_callable_general,
    _simulate_damper,
    _simulate_estimator,
    _simulate_general,
    _simulate_states,
    _state_rows,
    simulate,
)
from .traces import EstimatorTrace, PreviewTrace, _general_estimator_trace, estimator_trace, preview_trace  # noqa: F401

__all__ = ["DEFAULT_DT", "DEFAULT_DT_CONTROLLED", "KERNELS", "check_dt", "default_dt", "highest_frequency", "phase_error",
           "time_grid", "crossing_window", "road_inputs", "sample_instants", "Plan", "PlanCache", "prepare", "Feedback",
           "Results", "Statistics", "simulate", "steps_per_period", "estimator_trace", "EstimatorTrace",
           "preview_trace", "PreviewTrace"]

# ``vbikit.simulate(scenario, **overrides)`` is the front door (vbikit.api.simulate); the module stays a module
from .._frontdoor import make_callable as _make_callable  # noqa: E402

_make_callable(__name__, "simulate")
