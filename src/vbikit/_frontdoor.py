"""Modules that are also a function of the front door (``vbikit.simulate``, ``vbikit.study``).

``vbikit.simulate`` is the package of the time integration (``from vbikit.simulate import
prepare``) and, called, the front door ``vbikit.simulate(scenario, **overrides)``
(:func:`vbikit.api.simulate`); ``vbikit.study`` likewise (:func:`vbikit.api.study`). Python
binds a submodule to its package's attribute of the same name when it is imported, so a
function of that name in ``vbikit/__init__.py`` would be replaced by the module the first
time anything imports it; instead the module itself is made callable. It imports nothing
from vbikit: the call looks the function up in :mod:`vbikit.api` when it is made.
"""

from __future__ import annotations

import importlib
import sys
import types

__all__ = ["make_callable"]


class FrontDoorModule(types.ModuleType):
    """A module whose call is the function ``vbikit.api.<__front_door__>``."""

    def __call__(self, *args, **kwargs):
        """Run ``vbikit.api.<__front_door__>(*args, **kwargs)`` (``vbikit.simulate(...)``: ``api.simulate``)."""
        api = importlib.import_module("vbikit.api")
        return getattr(api, self.__front_door__)(*args, **kwargs)


def make_callable(module_name: str, function: str) -> None:
    """Make the module ``module_name`` callable as ``vbikit.api.<function>``.

    Parameters
    ----------
    module_name : str
        The module's ``__name__`` (``"vbikit.simulate"``).
    function : str
        The function of :mod:`vbikit.api` a call runs (``"simulate"``).
    """
    mod = sys.modules[module_name]
    mod.__front_door__ = function
    mod.__class__ = FrontDoorModule
