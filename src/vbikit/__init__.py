"""vbikit: vehicle-bridge interaction with active ISD suspensions.

The front door (:mod:`vbikit.api`)::

    import vbikit
    s = vbikit.load("examples/truck.toml")          # or a mapping, or nothing: the paper's case
    run = vbikit.simulate(s, speed=25.0)             # one crossing, the numbers of `vbikit simulate`
    run.summary(); run.to_dataframe(); run.to_xarray()
    vbikit.optimize(s), vbikit.study(s, axes={"simulation.speed": [10, 20]}, seeds=4), vbikit.modes(s)

``vbikit.simulate`` and ``vbikit.study`` are also the modules of the same name (``from
vbikit.simulate import prepare``); called, they are the front door's functions. The modules
below the front door (``bridge``, ``road``, ``vehicle``, ``system``, ``control``, ``simulate``,
``metrics``, ``config``, ``tuning``, ``study``, ``report``) are public and documented; modules
and names with a leading underscore, and ``simulate``'s kernel modules (``kernels``,
``compressed``, ``general*``, ``_simd``, ``estimator``, ``actuator``, ``semiactive``,
``preview``, ``lanes_feedback``), are internal. Nothing heavy is imported until it is used.
"""
__version__ = "0.1.0"

from .files import configure_runtime_dirs as _configure_runtime_dirs  # noqa: E402

_configure_runtime_dirs()  # writable numba cache / matplotlib config for read-only installs (files.py)

__all__ = ["load", "simulate", "optimize", "study", "modes", "Scenario", "Results", "Crossing", "Optimum",
           "VbikitError", "__version__"]

#: Where each lazily imported name of the front door lives.
_LAZY = {"load": "api", "optimize": "api", "modes": "api", "Crossing": "api", "Optimum": "api",
         "Scenario": "config", "VbikitError": "errors"}


def __getattr__(name: str):
    """The front door's names, imported on first use (``import vbikit`` stays cheap: no numba, no pandas)."""
    import importlib

    if name in ("simulate", "study"):  # the callable modules (vbikit._frontdoor)
        return importlib.import_module(f".{name}", __name__)
    if name == "Results":
        return importlib.import_module(".simulate", __name__).Results
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'vbikit' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
