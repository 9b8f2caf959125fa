"""Results as the tables users analyse with: a pandas DataFrame and an xarray Dataset.

:meth:`Results.to_dataframe` gives the time histories, one column per output (SI units, in
``DataFrame.attrs["units"]``); :meth:`Results.to_xarray` gives the histories and the window
statistics with their coordinates: ``case`` (the batch), ``time`` (s), ``x`` (the deck
positions of the ``bridge_<quantity>_at_<x>m`` outputs, m) and ``window`` (``"bridge"``:
``0 <= x_c <= L``; ``"record"``: the whole record), every variable with its ``units``. pandas
and xarray are imported only here, when a conversion is asked for.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import ParameterError
from ..system import POSITION_QUANTITIES, position_name, quantity

__all__ = ["to_dataframe", "to_xarray", "STATISTICS", "position_outputs"]

#: The window statistics :func:`to_xarray` gives per output, as ``<stat>_<output>`` variables
#: (``peak``: the largest absolute value).
STATISTICS = ("rms", "peak", "max", "min", "mean")
_WINDOWS = ("bridge", "record")
_POSITION = re.compile(r"bridge_(" + "|".join(POSITION_QUANTITIES) + r")_at_(.+)m")


def position_outputs(names, positions=None) -> dict[str, tuple[str, float]]:
    """The outputs among ``names`` that are a bridge quantity at a deck position.

    Parameters
    ----------
    names : sequence of str
        Output names.
    positions : sequence of float, optional
        The requested positions (m), to give their exact values; otherwise the position is read
        from the name (``:g``, six significant digits).

    Returns
    -------
    dict name -> (quantity, x)
        ``"bridge_moment_at_25m"`` -> ``("bridge_moment", 25.0)``.
    """
    exact = {position_name(q, float(x)): (f"bridge_{q}", float(x)) for q in POSITION_QUANTITIES
             for x in (positions or ())}
    out = {}
    for n in names:
        if n in exact:
            out[n] = exact[n]
        else:
            m = _POSITION.fullmatch(n)
            if m:
                out[n] = (f"bridge_{m.group(1)}", float(m.group(2)))
    return out


def _stored(res) -> list[str]:
    return [n for n in res.names if n in res.histories]


def to_dataframe(res, case: int | None = None):
    """The time histories of a batch of crossings as a pandas DataFrame.

    Parameters
    ----------
    res : Results
        The crossings (their histories must have been stored: ``simulate(..., store=True)``).
    case : int, optional
        One case of the batch. Default: the only one of a batch of one, else every case.

    Returns
    -------
    pandas.DataFrame
        Index ``time`` (s) for one case, ``(case, time)`` for several; columns ``x_c`` (m, the front
        contact point), ``on_bridge`` (bool) and every stored output by its name; the units
        (SI) of every column in ``df.attrs["units"]``.
    """
    import pandas as pd

    names = _stored(res)
    if not names:
        raise ParameterError("these results keep no time histories (simulate(..., store=False)); run with "
                             "store=True, or a list of the outputs to keep, to tabulate them")
    B = res.batch
    if case is not None and not (isinstance(case, (int, np.integer)) and -B <= case < B):
        raise ParameterError(f"case = {case!r} is not a case of this batch of {B} (0..{B - 1})")
    cases = [int(case) % B] if case is not None else list(range(B))
    nt = res.t.size
    units = dict(zip(res.names, res.units))
    cols = {"x_c": np.tile(res.x_c, len(cases)), "on_bridge": np.tile(np.asarray(res.on_bridge, bool), len(cases))}
    for n in names:
        cols[n] = np.asarray(res.histories[n])[cases].reshape(-1)
    if len(cases) == 1:
        index = pd.Index(res.t.copy(), name="time")
    else:
        index = pd.MultiIndex.from_arrays([np.repeat(cases, nt), np.tile(res.t, len(cases))], names=["case", "time"])
    df = pd.DataFrame(cols, index=index)
    df.attrs["units"] = {"time": "s", "x_c": "m", "on_bridge": "", **{n: units[n] for n in names}}
    return df


def _grouped(res, positions):
    """Outputs in order, those at deck positions gathered per quantity: [(variable, [(name, x or None)], unit)]."""
    at = position_outputs(res.names, positions)
    units = dict(zip(res.names, res.units))
    groups: dict[str, list] = {}
    order = []
    for n in res.names:
        var, x = at.get(n, (n, None))
        if var not in groups:
            groups[var] = []
            order.append(var)
        groups[var].append((n, x))
    return [(v, groups[v], units[groups[v][0][0]]) for v in order]


def _counts(res, n) -> dict:
    """Saturated steps, actuator power and airborne shares as Dataset variables (``n``: samples per window)."""
    st = res.stats
    data = {"saturated_steps": (("case",), np.asarray(res.saturated, np.int64).copy(),
                                {"units": "1", "long_name": "time steps at the actuator's force or rate limit"})}
    with np.errstate(invalid="ignore", divide="ignore"):
        if any(quantity(k) == "actuator_force" for k in res.names):
            data["mean_actuator_power"] = (("window", "case"), st["power"][:, 0] / n,
                                           {"units": "W", "long_name": "mean actuator power"})
            data["mean_abs_actuator_power"] = (("window", "case"), st["power"][:, 1] / n,
                                               {"units": "W", "long_name": "mean absolute actuator power"})
        for j, name in enumerate(res.wheel_names if res.airborne is not None else ()):
            if name:
                data[name] = (("window", "case"), res.airborne[:, j] / n,
                              {"units": "1", "long_name": "share of the window the wheel is off the deck"})
    return data


def to_xarray(res, positions=None, attrs: dict | None = None):
    """A batch of crossings as an xarray Dataset: histories, window statistics, coordinates, units.

    Parameters
    ----------
    res : Results
        The crossings.
    positions : sequence of float, optional
        The requested deck positions (m), for their exact values on the ``x`` coordinate
        (default: read from the output names, six significant digits).
    attrs : dict, optional
        More attributes of the Dataset (strings or numbers, as NetCDF allows).

    Returns
    -------
    xarray.Dataset
        Coordinates ``case``, ``time`` (s), ``x_c`` (m, on ``time``), ``on_bridge`` (on ``time``),
        ``window`` (``"bridge"``, ``"record"``) and ``x`` (m) when there are position outputs.
        Variables: each stored history by its output's name, dims ``(case, time)``; the outputs at
        deck positions gathered per quantity (``bridge_moment``, dims ``(case, time, x)``); for
        every output the statistics ``<stat>_<output>`` of :data:`STATISTICS`, dims ``(window,
        case)`` (``(window, case, x)`` at positions); ``saturated_steps`` (case); with an
        actuator ``mean_actuator_power`` and ``mean_abs_actuator_power`` (window, case), W;
        with lift-off ``airborne_share[_<w>]`` (window, case). Every variable has ``units`` and
        ``long_name``; the Dataset ``dt`` (s) and ``batch``.
    """
    import xarray as xr

    B = res.batch
    groups = _grouped(res, positions)
    xs = list(dict.fromkeys(x for _, members, _ in groups for _, x in members if x is not None))
    coords = {"case": ("case", np.arange(B)), "time": ("time", res.t.copy(), {"units": "s", "long_name": "time"}),
              "x_c": ("time", res.x_c.copy(), {"units": "m", "long_name": "position of the front contact point"}),
              "on_bridge": ("time", np.asarray(res.on_bridge, bool).copy(),
                            {"long_name": "front contact point on the span (0 <= x_c <= L)"}),
              "window": ("window", np.array(_WINDOWS), {"long_name": "bridge: 0 <= x_c <= L; record: whole record"})}
    if xs:
        coords["x"] = ("x", np.array(xs, float), {"units": "m", "long_name": "position on the deck"})
    st = res.stats
    with np.errstate(invalid="ignore", divide="ignore"):
        count = np.asarray(st["count"], float)[:, None, None]  # (2, 1, 1) over (window, output, case)
        stat = {"rms": np.sqrt(st["sumsq"] / count), "peak": np.maximum(np.abs(st["max"]), np.abs(st["min"])),
                "max": np.asarray(st["max"], float), "min": np.asarray(st["min"], float), "mean": st["sum"] / count}
    index = {n: i for i, n in enumerate(res.names)}
    data, stats = {}, {}  # the histories first, then the statistics
    for var, members, unit in groups:
        long = var.replace("_", " ")
        a = {"units": unit, "long_name": long}
        if members[0][1] is None:  # one output
            n = members[0][0]
            if n in res.histories:
                data[var] = (("case", "time"), np.asarray(res.histories[n], float).copy(), a)
            for s in STATISTICS:
                stats[f"{s}_{var}"] = (("window", "case"), stat[s][:, index[n], :].copy(),
                                      {**a, "long_name": f"{s} of {long}"})
            continue
        col = {x: n for n, x in members}
        if all(n in res.histories for n, _ in members):
            h = np.full((B, res.t.size, len(xs)), np.nan)
            for j, x in enumerate(xs):
                if x in col:
                    h[:, :, j] = res.histories[col[x]]
            data[var] = (("case", "time", "x"), h, a)
        for s in STATISTICS:
            v = np.full((2, B, len(xs)), np.nan)
            for j, x in enumerate(xs):
                if x in col:
                    v[:, :, j] = stat[s][:, index[col[x]], :]
            stats[f"{s}_{var}"] = (("window", "case", "x"), v, {**a, "long_name": f"{s} of {long}"})
    data.update(stats)
    data.update(_counts(res, count[:, 0]))
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update({"dt": float(res.dt), "batch": int(B), "units": "SI",
                     "source": "vbikit: vehicle-bridge interaction crossings"})
    ds.attrs.update(attrs or {})
    return ds
