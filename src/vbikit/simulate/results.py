"""What a batch of crossings gives: window statistics accumulated in the time loop and the output histories."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import AccuracyWarning, ParameterError
from ..system import quantity

__all__ = ["Results", "Statistics"]


@dataclass(frozen=True, eq=False)
class Statistics:
    """Window statistics of a batch of crossings, accumulated in the time loop.

    Window 0 is the on-bridge part (``0 <= x_c <= L``), window 1 the whole record.
    Fields can also be read by name, ``stats["sumsq"]``.

    Attributes
    ----------
    sum, sumsq, min, max : ndarray (2, ny, B)
        Sums, sums of squares, minima and maxima of every output (its unit; squared for ``sumsq``).
    neg : ndarray (2, ny, B) of int
        Number of negative samples.
    count : ndarray (2,)
        Samples per window.
    power : ndarray (2, 2, B)
        Sum of ``F_a (u_s' - u_u')`` and of its absolute value, W.
    """

    sum: np.ndarray
    sumsq: np.ndarray
    min: np.ndarray
    max: np.ndarray
    neg: np.ndarray
    count: np.ndarray
    power: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        """The statistic called ``name`` (a field name).

        Parameters
        ----------
        name : str
            One of ``keys()``.

        Returns
        -------
        ndarray
        """
        if name not in self.keys():
            raise KeyError(name)
        return getattr(self, name)

    def keys(self) -> tuple[str, ...]:
        """The statistics' names.

        Returns
        -------
        tuple of str
        """
        return ("sum", "sumsq", "min", "max", "neg", "count", "power")


@dataclass(frozen=True, eq=False)
class Results:
    """Outcome of a batch of crossings.

    Attributes
    ----------
    t, x_c, on_bridge : ndarray (nt,)
    names : tuple of str
        Output names (``system.OUTPUTS``), units in ``units``.
    histories : dict name -> ndarray (B, nt)
        Time histories of the stored outputs.
    stats : Statistics
        Window statistics (readable by name, ``stats["sumsq"]``).
    saturated : ndarray (B,) of int
        Steps at which the actuator force was clipped.
    """

    t: np.ndarray
    x_c: np.ndarray
    on_bridge: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    histories: dict
    stats: Statistics
    saturated: np.ndarray
    dt: float
    airborne: np.ndarray | None = None
    wheel_names: tuple[str, ...] = ()

    @property
    def batch(self) -> int:
        return self.stats["sumsq"].shape[2]

    def rms(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """RMS of every output, shape (B,) each (the output's unit).

        Parameters
        ----------
        window : {"bridge", "record"}
            On the bridge (0 <= x_c <= L) or the whole record.

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        n = self.stats["count"][wi]
        return {k: np.sqrt(self.stats["sumsq"][wi, i] / n) for i, k in enumerate(self.names)}

    def peak(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Peak absolute value of every output over the window, shape (B,) each.

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        return {
            k: np.maximum(np.abs(self.stats["max"][wi, i]), np.abs(self.stats["min"][wi, i]))
            for i, k in enumerate(self.names)
        }

    def mean(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Mean of every output over the window, shape (B,) each.

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        n = self.stats["count"][wi]
        return {k: self.stats["sum"][wi, i] / n for i, k in enumerate(self.names)}

    def minimum(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Minimum of every output over the window, shape (B,) each.

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
        """
        wi = _window(window)
        return {k: self.stats["min"][wi, i] for i, k in enumerate(self.names)}

    def negative_share(self, name: str, window: str = "bridge") -> np.ndarray:
        """Share of samples in the window where output ``name`` is negative.

        Parameters
        ----------
        name : str
            Output name (``names``).
        window : {"bridge", "record"}

        Returns
        -------
        ndarray (B,)
            Share, 0..1.
        """
        wi = _window(window)
        return self.stats["neg"][wi, self.names.index(name)] / self.stats["count"][wi]

    def airborne_share(self, window: str = "bridge") -> dict[str, np.ndarray]:
        """Share of the window's samples in which each tired contact point is off the deck (lift-off), (B,) each.

        Empty unless the crossing ran with ``lift_off``. Names ``airborne_share``
        (one wheel) or ``airborne_share_<w>`` (wheels numbered over the scenario).

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        dict of str -> ndarray (B,)
            Share, 0..1.
        """
        if self.airborne is None:
            return {}
        wi = _window(window)
        n = self.stats["count"][wi]
        return {name: self.airborne[wi, j] / n for j, name in enumerate(self.wheel_names) if name}

    def actuator_power(self, window: str = "bridge") -> tuple[np.ndarray, np.ndarray]:
        """Mean actuator power ``F_a (u_s' - u_u')`` (W) and mean absolute power, each (B,).

        Parameters
        ----------
        window : {"bridge", "record"}

        Returns
        -------
        mean, mean_abs : ndarray (B,)
            W.
        """
        wi = _window(window)
        n = self.stats["count"][wi]
        return self.stats["power"][wi, 0] / n, self.stats["power"][wi, 1] / n

    def to_dataframe(self, case: int | None = None):
        """The time histories as a pandas DataFrame (:func:`.frames.to_dataframe`).

        Parameters
        ----------
        case : int, optional
            One case of the batch (default: the only one, or every case).

        Returns
        -------
        pandas.DataFrame
            Index ``time`` (s), or ``(case, time)`` for several cases; columns ``x_c``, ``on_bridge``
            and the stored outputs by name; units in ``df.attrs["units"]``.
        """
        from .frames import to_dataframe

        return to_dataframe(self, case)

    def to_xarray(self, positions=None):
        """Histories and window statistics as an xarray Dataset (:func:`.frames.to_xarray`).

        Parameters
        ----------
        positions : sequence of float, optional
            The requested deck positions (m), for exact ``x`` coordinates.

        Returns
        -------
        xarray.Dataset
            Coordinates ``case``, ``time`` (s), ``x`` (m), ``window``; ``units`` on every variable.
        """
        from .frames import to_xarray

        return to_xarray(self, positions)


#: Peaks no vehicle on a road reaches: beyond them a response is taken as diverging (m/s^2, m).
IMPLAUSIBLE_PEAKS = {"body_acceleration": 1e3, "suspension_travel": 10.0, "tire_deflection": 10.0}


_FLOAT_MAX = float(np.finfo(float).max)


def _warn_if_diverging(names, s_min, s_max) -> None:
    """Warn (``AccuracyWarning``) when a response is not finite or beyond :data:`IMPLAUSIBLE_PEAKS`:
    an unstable closed loop (a feedback of the wrong sign) grows without bound."""
    peaks = np.maximum(np.abs(s_min[1]), np.abs(s_max[1]))  # (ny, B)
    lims = np.array([IMPLAUSIBLE_PEAKS.get(quantity(k), _FLOAT_MAX) for k in names])
    if peaks.size == 0 or np.all(peaks <= lims.reshape((-1,) + (1,) * (peaks.ndim - 1))):
        return  # every peak finite (inf and NaN fail <=) and within its limit: one test for the whole batch
    bad = []
    for i, k in enumerate(names):
        k = quantity(k)  # a numbered output (tire_deflection_2) has its quantity's limit
        peak = peaks[i]
        if not np.all(np.isfinite(peak)) or (k in IMPLAUSIBLE_PEAKS and np.any(peak > IMPLAUSIBLE_PEAKS[k])):
            bad.append(f"{k} (peak {np.max(peak):.3g} in {int(np.sum(~(peak <= IMPLAUSIBLE_PEAKS.get(k, np.inf))))} "
                       f"of {peak.size} cases)")
    if bad:
        warnings.warn("the response diverges or is not physical: " + ", ".join(bad)
                      + "; is the closed loop unstable (the sign of the feedback: F_a acts +1 on m_s, -1 on m_u)?",
                      AccuracyWarning, stacklevel=3)


def _window(window: str) -> int:
    if window in ("bridge", "on-bridge"):
        return 0
    if window in ("record", "whole"):
        return 1
    raise ParameterError(f"window = {window!r} must be 'bridge' or 'record'")
