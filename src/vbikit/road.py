"""Road roughness: ISO 8608 PSD, harmonic-superposition profiles, measured profiles.

Implements docs/model.md, §6 "Road"
(paper Eq. 1). The road elevation ``r(x)`` is the deck (or approach-road)
elevation at the longitudinal coordinate ``x``; SI units throughout:
``x`` in m, ``r`` in m, ``r'`` in m/m, spatial frequency ``n`` in cycle/m and
displacement PSD ``G_d`` in m^3 (= m^2 per cycle/m).

Two kinds of profile share one evaluation interface (``batch``,
``elevation(x)``, ``slope(x)``, ``on_grid(x0, dx, m)``):

* :class:`HarmonicProfile` -- a batch of ``B`` synthetic ISO 8608 profiles
  sharing one set of ``K`` spatial frequencies,
  ``r_b(x) = sum_i a_i cos(2 pi n_i x + phi_bi)``;
* :class:`MeasuredProfile` -- one measured profile, interpolated by a C2
  cubic spline so that the slope ``r'`` is defined.

Profiles are defined for any ``x`` (approach road at ``x < 0``, the span
``0 <= x <= L`` and the road beyond it); a measured profile is defined on the
range its samples cover.
"""

from __future__ import annotations

import csv
import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from numbers import Integral
from collections.abc import Sequence

import numpy as np
import scipy.fft

from vbikit.errors import ParameterError, RoadFileError

__all__ = [
    "ISO_CLASSES",
    "N_0",
    "iso_psd",
    "RoadSpec",
    "HarmonicProfile",
    "harmonic_profiles",
    "MeasuredProfile",
    "load_profile_csv",
    "write_profile_csv",
]

#: ISO 8608 reference PSD ``G_d(n_0)`` (geometric mean of each class) in m^3.
ISO_CLASSES: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}

#: ISO 8608 reference spatial frequency ``n_0`` in cycle/m.
N_0 = 0.1

_CLASS_LIST = ", ".join(ISO_CLASSES)

# Working-set budget (bytes) for one chunk of the vectorised evaluations.
_CHUNK_BYTES = 1 << 25


# ---------------------------------------------------------------------------
# ISO 8608 PSD and the [road] specification
# ---------------------------------------------------------------------------


def _road_class_key(road_class: object) -> str:
    """Return the upper-case ISO class letter or raise :class:`ParameterError`."""
    if isinstance(road_class, str) and road_class.strip().upper() in ISO_CLASSES:
        return road_class.strip().upper()
    raise ParameterError(
        f"road_class = {road_class!r} is not an ISO 8608 class; allowed: {_CLASS_LIST} (lower case accepted)"
    )


def iso_psd(n, road_class: str) -> np.ndarray:
    """ISO 8608 one-sided displacement PSD ``G_d(n) = G_d(n_0) (n / n_0)^-2``.

    docs/model.md, §6 "Road".

    Parameters
    ----------
    n : array_like
        Spatial frequency in cycle/m, every value finite and > 0.
    road_class : str
        ISO 8608 class ``"A"`` .. ``"H"`` (lower case accepted).

    Returns
    -------
    numpy.ndarray
        ``G_d(n)`` in m^3, same shape as ``n`` (0-d for a scalar ``n``).

    Raises
    ------
    ParameterError
        Unknown class, or ``n`` not finite and positive.
    """
    g0 = ISO_CLASSES[_road_class_key(road_class)]
    try:
        n_arr = np.asarray(n, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"n = {n!r} is not an array of numbers (spatial frequency, cycle/m)") from None
    if n_arr.size and not (np.all(np.isfinite(n_arr)) and np.all(n_arr > 0.0)):
        bad = float(n_arr[~(np.isfinite(n_arr) & (n_arr > 0.0))].flat[0])
        raise ParameterError(f"n = {bad!r} must be a finite spatial frequency > 0 cycle/m")
    return g0 * (n_arr / N_0) ** -2.0


def _show(value: object) -> str:
    """``repr`` of a value for messages, numpy scalars shown as Python numbers."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value)


def _check_int(name: str, value: object, lo: int) -> int:
    """Return ``int(value)`` if it is an integer (not bool) ``>= lo``, else raise."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ParameterError(f"{name} = {_show(value)} must be an integer >= {lo}")
    if int(value) < lo:
        raise ParameterError(f"{name} = {_show(value)} must be an integer >= {lo}")
    return int(value)


def _check_float(name: str, value: object) -> float:
    """Return ``float(value)`` if it is a finite real number, else raise."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {_show(value)} is not a number")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {_show(value)} is not a number") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {_show(value)} must be a finite number")
    return v


@dataclass(frozen=True)
class RoadSpec:
    """Parameters of a synthetic ISO 8608 road (the config's ``[road]`` section).

    docs/model.md, §6 "Road".

    Parameters
    ----------
    road_class : str
        ISO 8608 class ``"A"`` .. ``"H"``; lower case is accepted and stored
        upper case.
    seed : int
        Seed (>= 0) of the random phases of the default profile.
    n_min, n_max : float
        Spatial frequency band in cycle/m, ``0 < n_min < n_max`` (ISO:
        0.011 .. 2.83 cycle/m).
    n_harmonics : int
        Number ``K >= 1`` of harmonics (equal bands of width
        ``dn = (n_max - n_min) / K``).
    """

    road_class: str = "C"
    seed: int = 0
    n_min: float = 0.011
    n_max: float = 2.83
    n_harmonics: int = 1000

    def __post_init__(self) -> None:
        object.__setattr__(self, "road_class", _road_class_key(self.road_class))
        object.__setattr__(self, "seed", _check_int("seed", self.seed, 0))
        n_min = _check_float("n_min", self.n_min)
        n_max = _check_float("n_max", self.n_max)
        if n_min <= 0.0:
            raise ParameterError(f"n_min = {_show(self.n_min)} must be > 0 cycle/m")
        if n_max <= n_min:
            raise ParameterError(f"n_max = {_show(self.n_max)} must be > n_min = {n_min!r} cycle/m")
        object.__setattr__(self, "n_min", n_min)
        object.__setattr__(self, "n_max", n_max)
        object.__setattr__(self, "n_harmonics", _check_int("n_harmonics", self.n_harmonics, 1))


# ---------------------------------------------------------------------------
# Helpers for evaluation
# ---------------------------------------------------------------------------


def _as_points(x, what: str = "x") -> np.ndarray:
    """``x`` as a finite float array, or :class:`ParameterError`."""
    try:
        xa = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {x!r} is not an array of numbers (position, m)") from None
    if xa.size and not np.all(np.isfinite(xa)):
        bad = float(xa[~np.isfinite(xa)].flat[0])
        raise ParameterError(f"{what} contains {bad!r}; positions must be finite (m)")
    return xa


def _grid_args(x0: float, dx: float, m: int) -> tuple[float, float, int]:
    """Validate the arguments of ``on_grid``."""
    x0 = _check_float("x0", x0)
    dx = _check_float("dx", dx)
    if dx <= 0.0:
        raise ParameterError(f"dx = {dx!r} must be > 0 m")
    m = _check_int("m", m, 1)
    return x0, dx, m


def _frac_product(u: float, t: np.ndarray) -> np.ndarray:
    """``(u * t) mod 1`` for integer-valued float ``t`` (0 <= t < 2^53), nearly exactly.

    The naive product loses ``eps * u * t`` cycles, which for a chirp phase
    ``u j^2`` with ``j ~ 10^4`` would be ~1e-12 rad.  Splitting ``u`` into a
    24-bit head and a tail and ``t`` into 26-bit pieces makes every head
    product exact, so the fractional part is correct to ~1 ulp.
    """
    if u == 0.0:
        return np.zeros_like(t)
    mant, expo = math.frexp(u)
    u_hi = math.ldexp(math.floor(mant * (1 << 24)), expo - 24)
    u_lo = u - u_hi
    t_hi = np.floor(t * 2.0**-26) * 2.0**26
    t_lo = t - t_hi
    # u_hi * 2^26 is exact; times floor(t / 2^26) (< 2^27) it stays exact;
    # u_hi * t_lo (24 + 26 bits) is exact.
    f = np.mod(np.mod(u_hi * t_hi, 1.0) + np.mod(u_hi * t_lo, 1.0), 1.0)
    return np.mod(f + u_lo * t, 1.0)


def _cis(cycles: np.ndarray) -> np.ndarray:
    """``exp(2 pi i cycles)``."""
    ang = 2.0 * np.pi * cycles
    return np.cos(ang) + 1j * np.sin(ang)


# ---------------------------------------------------------------------------
# Harmonic-superposition profiles
# ---------------------------------------------------------------------------


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class HarmonicProfile:
    """A batch of ``B`` ISO 8608 profiles sharing ``K`` spatial frequencies.

    ``r_b(x) = sum_i a_i cos(2 pi n_i x + phi_bi)``, docs/model.md §6 "Road" (paper Eq. 1). Build it with
    :func:`harmonic_profiles`.

    Parameters
    ----------
    n : numpy.ndarray, shape (K,)
        Spatial frequencies in cycle/m, positive and uniformly spaced
        (``n_i = n_min + (i + 1/2) dn``); the uniform spacing is what lets
        :meth:`on_grid` use the chirp-z transform.
    amplitude : numpy.ndarray, shape (K,)
        Harmonic amplitudes ``a_i = sqrt(2 G_d(n_i) dn)`` in m.
    phase : numpy.ndarray, shape (B, K)
        Phases ``phi_bi`` in rad (a 1-D array is taken as ``B = 1``).
    """

    n: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        n = _readonly(np.asarray(self.n, dtype=float))
        amp = _readonly(np.asarray(self.amplitude, dtype=float))
        phase = np.asarray(self.phase, dtype=float)
        if phase.ndim == 1:
            phase = phase[None, :]
        phase = _readonly(phase)
        if n.ndim != 1 or n.size < 1:
            raise ParameterError(f"n has shape {n.shape}; expected (K,) with K >= 1 spatial frequencies")
        k = n.size
        if amp.shape != (k,):
            raise ParameterError(f"amplitude has shape {amp.shape}; expected ({k},) like n")
        if phase.ndim != 2 or phase.shape[1] != k or phase.shape[0] < 1:
            raise ParameterError(f"phase has shape {phase.shape}; expected (B, {k}) with B >= 1")
        for name, arr in (("n", n), ("amplitude", amp), ("phase", phase)):
            if not np.all(np.isfinite(arr)):
                raise ParameterError(f"{name} contains NaN or inf; all values must be finite")
        if np.any(n <= 0.0):
            raise ParameterError(f"n = {float(n.min())!r} must be > 0 cycle/m")
        if k > 1:
            dn = (n[-1] - n[0]) / (k - 1)
            dev = np.max(np.abs(n - (n[0] + dn * np.arange(k))))
            if dn <= 0.0 or dev > 1e-9 * n[-1]:
                raise ParameterError(
                    "n must be increasing and uniformly spaced (chirp-z evaluation needs it); "
                    f"max deviation from uniform spacing is {dev:.3g} cycle/m"
                )
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "amplitude", amp)
        object.__setattr__(self, "phase", phase)

    @property
    def batch(self) -> int:
        """Number ``B`` of profiles in the batch."""
        return int(self.phase.shape[0])

    # -- direct sum (the reference) ------------------------------------------

    def _direct(self, x, derivative: bool) -> np.ndarray:
        xa = _as_points(x)
        xf = xa.ravel()
        b, k = self.phase.shape
        # r = sum_i a_i [cos(th) cos(phi) - sin(th) sin(phi)], th = 2 pi n_i x
        pc = self.amplitude * np.cos(self.phase)  # (B, K)
        ps = self.amplitude * np.sin(self.phase)
        if derivative:
            w = 2.0 * np.pi * self.n
            pc, ps = pc * w, ps * w
        out = np.empty((b, xf.size))
        step = max(1, _CHUNK_BYTES // (8 * 4 * k))
        for s in range(0, xf.size, step):
            xs = xf[s : s + step]
            cyc = np.outer(xs, self.n)
            cyc -= np.round(cyc)
            c = np.cos(2.0 * np.pi * cyc)  # (X, K)
            sn = np.sin(2.0 * np.pi * cyc)
            if derivative:
                # r' = -sum_i 2 pi n_i a_i [sin(th) cos(phi) + cos(th) sin(phi)]
                out[:, s : s + step] = -(pc @ sn.T + ps @ c.T)
            else:
                out[:, s : s + step] = pc @ c.T - ps @ sn.T
        return out.reshape((b,) + xa.shape)

    def elevation(self, x) -> np.ndarray:
        """Road elevation ``r(x)`` in m by the direct sum (the reference method).

        Parameters
        ----------
        x : array_like
            Positions in m (any shape, any sign).

        Returns
        -------
        numpy.ndarray, shape (B, *x.shape)
        """
        return self._direct(x, derivative=False)

    def slope(self, x) -> np.ndarray:
        """Road slope ``r'(x) = dr/dx`` in m/m by the direct sum.

        Parameters
        ----------
        x : array_like
            Positions in m (any shape, any sign).

        Returns
        -------
        numpy.ndarray, shape (B, *x.shape)
        """
        return self._direct(x, derivative=True)

    # -- fast uniform grid (chirp-z transform) --------------------------------

    def on_grid(self, x0: float, dx: float, m: int, workers: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Elevation and slope on the grid ``x_k = x0 + k dx``, ``k = 0..m-1``.

        With uniformly spaced ``n_l = n[0] + l dn`` the sum is a chirp-z
        transform, ``r(x_k) = Re[ e^{2 pi i n[0] k dx} sum_l c_l e^{2 pi i u l k} ]``
        with ``u = dn dx`` and ``c_l = a_l e^{i (phi_l + 2 pi n_l x0)}``,
        evaluated by Bluestein's algorithm (``l k = (l^2 + k^2 - (k - l)^2) / 2``)
        with FFTs of length ~ ``K + m``: cost ``O(B (K + m) log(K + m))``
        instead of ``O(B K m)``. The slope uses the weights ``2 pi i n_l c_l``.
        Chirp phases are reduced modulo one cycle in extended precision and
        the grid is processed in blocks of ~4K points, each started from its
        own ``x0``; the result equals :meth:`elevation` / :meth:`slope` to
        ~1e-13 (elevation) and ~1e-12 (slope) of the RMS on grids up to ~1 km
        long, the accuracy of the double-precision direct sum itself.

        Parameters
        ----------
        x0 : float
            First grid point in m.
        dx : float
            Grid spacing in m (> 0), e.g. ``v dt``.
        m : int
            Number of grid points (>= 1).
        workers : int, optional
            Threads over blocks of profiles (default one); a profile's values
            do not depend on it, nor on the other profiles of the batch.

        Returns
        -------
        r, r_prime : numpy.ndarray, each shape (B, m)
            Elevation in m and slope in m/m.
        """
        x0, dx, m = _grid_args(x0, dx, m)
        b, k = self.phase.shape
        n = self.n
        n_first = float(n[0])
        dn = float((n[-1] - n[0]) / (k - 1)) if k > 1 else 0.0
        half_u = 0.5 * dn * dx  # chirp: e^{i pi u j^2} = e^{2 pi i (u/2) j^2}

        # The grid is cut into blocks of mb points, each a chirp-z transform
        # from its own start x0 + ks dx (phases n_i x0_s use the exact n_i):
        # this bounds the drift from the rounding of n_i ~ n_0 + i dn by the
        # block length instead of the whole grid, at no extra cost
        # (FFT length ~ K + mb either way).
        mb = min(m, max(4 * k, 4096))
        nfft = scipy.fft.next_fast_len(k + mb - 1)
        mb = min(m, nfft - k + 1)

        i = np.arange(k, dtype=float)
        kl = np.arange(mb, dtype=float)
        j = np.arange(-(k - 1), mb, dtype=float)
        chirp_in = _cis(_frac_product(half_u, i * i))  # e^{2 pi i u l^2 / 2}
        # per-point factor e^{2 pi i (n_0 dx k + u k^2 / 2)}, k local to the block
        post = _cis(np.mod(_frac_product(n_first * dx, kl) + _frac_product(half_u, kl * kl), 1.0))
        # convolution kernel e^{-2 pi i u j^2 / 2}, j = -(K-1) .. mb-1, wrapped
        kern = np.zeros(nfft, dtype=complex)
        hj = _cis(-_frac_product(half_u, j * j))
        kern[:mb] = hj[k - 1 :]
        if k > 1:
            kern[nfft - (k - 1) :] = hj[: k - 1]
        kern_f = scipy.fft.fft(kern)

        base_w = self.amplitude * chirp_in  # (K,)
        deriv = 2j * np.pi * n  # d/dx of e^{2 pi i n x}
        r = np.empty((b, m))
        rp = np.empty((b, m))
        step = max(1, _CHUNK_BYTES // (2 * 16 * 3 * nfft))
        nw = 1 if workers is None else max(1, int(workers))
        if nw > 1:
            step = max(1, min(step, -(-b // nw)))

        def rows(s):
            e = slice(s, min(b, s + step))
            base = base_w * np.exp(1j * self.phase[e])  # (Bc, K)
            nb = base.shape[0]
            for ks in range(0, m, mb):
                cyc = n * (x0 + ks * dx)
                shift = _cis(cyc - np.round(cyc))  # e^{2 pi i n_l x0_s}, block start x0_s
                stacked = np.empty((2 * nb, k), dtype=complex)
                np.multiply(base, shift, out=stacked[:nb])
                np.multiply(stacked[:nb], deriv, out=stacked[nb:])
                ke = min(m, ks + mb)
                fk = scipy.fft.fft(stacked, nfft, axis=-1)
                fk *= kern_f
                y = scipy.fft.ifft(fk, axis=-1, overwrite_x=True)[:, : ke - ks]
                y *= post[: ke - ks]
                r[e, ks:ke] = y[:nb].real
                rp[e, ks:ke] = y[nb:].real

        # blocks of rows, on threads when asked: a row's result does not depend on its block
        starts = range(0, b, step)
        if nw > 1 and len(starts) > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=nw) as ex:
                list(ex.map(rows, starts))
        else:
            for s0 in starts:
                rows(s0)
        return r, rp


def harmonic_profiles(spec: RoadSpec, seeds: Sequence[int] | None = None) -> HarmonicProfile:
    """Build a batch of ISO 8608 harmonic-superposition profiles.

    docs/model.md §6 "Road" (paper Eq. 1):
    ``dn = (n_max - n_min) / K``, ``n_i = n_min + (i + 1/2) dn``,
    ``a_i = sqrt(2 G_d(n_i) dn)`` (m), ``phi_i ~ U[0, 2 pi)``.

    Parameters
    ----------
    spec : RoadSpec
        Class, band (cycle/m) and number of harmonics.
    seeds : sequence of int, optional
        One profile per seed, in this order; default ``[spec.seed]``. The
        phases of seed ``s`` are ``numpy.random.default_rng(s).uniform(0,
        2 pi, K)``, so profile ``s`` is bit-identical whatever else is in the
        batch.

    Returns
    -------
    HarmonicProfile
    """
    if not isinstance(spec, RoadSpec):
        raise ParameterError(f"spec = {spec!r} must be a RoadSpec")
    if seeds is None:
        seed_list = [spec.seed]
    else:
        if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
            raise ParameterError(f"seeds = {seeds!r} must be a sequence of integers >= 0")
        seed_list = [_check_int("seeds[]", s, 0) for s in seeds]
        if not seed_list:
            raise ParameterError("seeds = [] must hold at least one seed")
    k = spec.n_harmonics
    dn = (spec.n_max - spec.n_min) / k
    n = spec.n_min + (np.arange(k) + 0.5) * dn
    amplitude = np.sqrt(2.0 * iso_psd(n, spec.road_class) * dn)
    phase = np.stack([np.random.default_rng(s).uniform(0.0, 2.0 * np.pi, k) for s in seed_list])
    return HarmonicProfile(n=n, amplitude=amplitude, phase=phase)


# ---------------------------------------------------------------------------
# Measured profiles
# ---------------------------------------------------------------------------


def _not_increasing(x: np.ndarray, i: int) -> str:
    """Message for ``x[i] <= x[i - 1]``."""
    return (
        f"x[{i}] = {float(x[i])!r} is not greater than x[{i - 1}] = {float(x[i - 1])!r}; "
        "x must be strictly increasing"
    )


@dataclass(frozen=True, eq=False)
class MeasuredProfile:
    """One measured road profile, interpolated by a C2 cubic spline.

    The spline (``scipy.interpolate.CubicSpline``, not-a-knot ends) makes the
    slope ``r'`` continuous, as the tire-deflection rate in docs/model.md needs.
    Queries outside ``[x_min, x_max]`` raise :class:`RoadFileError`.

    Parameters
    ----------
    x : numpy.ndarray, shape (N,)
        Sample positions in m, strictly increasing, ``N >= 4``.
    elevation_m : numpy.ndarray, shape (N,)
        Elevation samples in m.
    """

    x: np.ndarray
    elevation_m: np.ndarray
    _spline: object = field(init=False, repr=False)  # a scipy.interpolate.CubicSpline
    _dspline: object = field(init=False, repr=False)

    def __post_init__(self) -> None:
        x = np.asarray(self.x, dtype=float)
        r = np.asarray(self.elevation_m, dtype=float)
        if x.ndim != 1 or x.size < 4:
            raise ParameterError(f"x has shape {x.shape}; expected (N,) with N >= 4 samples")
        if r.shape != x.shape:
            raise ParameterError(f"elevation_m has shape {r.shape}; expected {x.shape} like x")
        for name, arr in (("x", x), ("elevation_m", r)):
            if not np.all(np.isfinite(arr)):
                raise ParameterError(f"{name} contains NaN or inf; all samples must be finite")
        bad = np.flatnonzero(np.diff(x) <= 0.0)
        if bad.size:
            i = int(bad[0]) + 1
            raise ParameterError(_not_increasing(x, i))
        from scipy.interpolate import CubicSpline  # imported where used (a measured road only)

        spline = CubicSpline(x, r)
        object.__setattr__(self, "x", _readonly(x))
        object.__setattr__(self, "elevation_m", _readonly(r))
        object.__setattr__(self, "_spline", spline)
        object.__setattr__(self, "_dspline", spline.derivative(1))

    @property
    def batch(self) -> int:
        """Number of profiles: always 1."""
        return 1

    @property
    def x_min(self) -> float:
        """First sample position in m."""
        return float(self.x[0])

    @property
    def x_max(self) -> float:
        """Last sample position in m."""
        return float(self.x[-1])

    def _tol(self) -> float:
        # grid end points computed as x0 + k dx may overshoot by rounding
        return 1e-12 * max(self.x_max - self.x_min, abs(self.x_min), abs(self.x_max))

    def covers(self, x_start: float, x_end: float) -> bool:
        """Whether ``[x_start, x_end]`` (m, either order) lies inside ``[x_min, x_max]``.

        Parameters
        ----------
        x_start, x_end : float
            Ends of the path, m.

        Returns
        -------
        bool
        """
        lo, hi = sorted((_check_float("x_start", x_start), _check_float("x_end", x_end)))
        tol = self._tol()
        return self.x_min - tol <= lo and hi <= self.x_max + tol

    def _points(self, x) -> np.ndarray:
        xa = _as_points(x)
        if xa.size:
            lo, hi = float(xa.min()), float(xa.max())
            if not self.covers(lo, hi):
                raise RoadFileError(
                    f"measured road profile covers x in [{self.x_min:g}, {self.x_max:g}] m "
                    f"but x in [{lo:g}, {hi:g}] m was requested; extend the profile file or shorten the path"
                )
        return np.clip(xa, self.x_min, self.x_max)

    def elevation(self, x) -> np.ndarray:
        """Elevation ``r(x)`` in m, shape ``(1, *x.shape)``; ``x`` in m inside the coverage.

        Parameters
        ----------
        x : array_like
            Positions, m.

        Returns
        -------
        numpy.ndarray
        """
        xa = self._points(x)
        return np.asarray(self._spline(xa))[None, ...]

    def slope(self, x) -> np.ndarray:
        """Slope ``r'(x)`` in m/m, shape ``(1, *x.shape)``; ``x`` in m inside the coverage.

        Parameters
        ----------
        x : array_like
            Positions, m.

        Returns
        -------
        numpy.ndarray
        """
        xa = self._points(x)
        return np.asarray(self._dspline(xa))[None, ...]

    def on_grid(self, x0: float, dx: float, m: int, workers: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Elevation (m) and slope (m/m) at ``x_k = x0 + k dx``, each shape ``(1, m)``.

        Parameters
        ----------
        x0 : float
            First grid point, m.
        dx : float
            Spacing, m (> 0).
        m : int
            Number of points.
        workers : int, optional
            Unused (the interpolation is one call).

        Returns
        -------
        r, r_prime : numpy.ndarray, each (1, m)
        """
        x0, dx, m = _grid_args(x0, dx, m)
        xk = self._points(x0 + dx * np.arange(m))
        return np.asarray(self._spline(xk))[None, :], np.asarray(self._dspline(xk))[None, :]


_REQUIRED = ("x_m", "elevation_m")


def load_profile_csv(path) -> MeasuredProfile:
    """Read a measured profile from a comma-separated file.

    The first row is a header naming the columns; ``x_m`` (position, m) and
    ``elevation_m`` (elevation, m) are required, in any order, other columns
    are ignored, blank lines are skipped. At least 4 data rows, all values
    finite, ``x_m`` strictly increasing.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    MeasuredProfile

    Raises
    ------
    RoadFileError
        One line naming the problem: missing/unreadable file, missing or
        numeric header, missing column, short row, non-numeric or non-finite
        cell (with its file line number), too few rows, or ``x_m`` not
        strictly increasing (with its line number).
    """
    where = f"road profile {os.fspath(path)!r}"
    if not os.path.exists(path):
        raise RoadFileError(f"{where} does not exist")
    if os.path.isdir(path):
        raise RoadFileError(f"{where} is a directory, not a CSV file")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = None
            for row in reader:
                if any(c.strip() for c in row):
                    header = [c.strip() for c in row]
                    break
            if header is None:
                raise RoadFileError(f"{where} is empty; expected a header row with columns x_m, elevation_m")
            if all(_is_number(c) for c in header if c):
                raise RoadFileError(
                    f"{where} line {reader.line_num} has no header (it is numeric); "
                    "the first row must name the columns, e.g. x_m,elevation_m"
                )
            for name in _REQUIRED:
                if name not in header:
                    raise RoadFileError(
                        f"{where} has no column '{name}' (header: {_header_shown(header, reader.line_num)}); "
                        "required columns: x_m, elevation_m"
                    )
                if header.count(name) > 1:
                    raise RoadFileError(f"{where} has column '{name}' more than once in its header")
            cols = [header.index(name) for name in _REQUIRED]
            need = max(cols) + 1
            xs: list[float] = []
            rs: list[float] = []
            lines: list[int] = []
            for row in reader:
                if not any(c.strip() for c in row):
                    continue
                line = reader.line_num
                if len(row) < need:
                    raise RoadFileError(
                        f"{where} line {line} has {len(row)} cells; the header has {len(header)} columns"
                    )
                vals = []
                for name, c in zip(_REQUIRED, cols):
                    cell = row[c].strip()
                    try:
                        v = float(cell)
                    except ValueError:
                        raise RoadFileError(f"{where} line {line}, column '{name}': {cell!r} is not a number") from None
                    if not math.isfinite(v):
                        raise RoadFileError(f"{where} line {line}, column '{name}': {cell!r} is not a finite number")
                    vals.append(v)
                if xs and vals[0] <= xs[-1]:
                    raise RoadFileError(
                        f"{where} line {line}: x_m = {vals[0]!r} is not greater than x_m = {xs[-1]!r} "
                        f"on line {lines[-1]}; x_m must be strictly increasing"
                    )
                xs.append(vals[0])
                rs.append(vals[1])
                lines.append(line)
    except OSError as exc:
        raise RoadFileError(f"{where} cannot be read: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise RoadFileError(f"{where} is not a readable text CSV file: {exc}") from None
    if len(xs) < 4:
        raise RoadFileError(f"{where} has {len(xs)} data rows; at least 4 are needed for the cubic spline")
    return MeasuredProfile(x=np.array(xs), elevation_m=np.array(rs))


_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_ .()/\[\]-]{0,39}")


def _header_shown(header: list, line: int) -> str:
    """The header cells for a message, only if every one looks like a column name: a file that is
    not a profile (``/etc/shadow``) must not have its first line echoed."""
    if header and all(_COLUMN_NAME.fullmatch(c) for c in header if c) and len(header) <= 20:
        return ", ".join(header)
    n = len(header)
    return (f"line {line} has {n} cell{'s' if n != 1 else ''} that do{'es' if n == 1 else ''} not look like "
            f"{'a column name' if n == 1 else 'column names'}, not shown")


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _new_file_mode(target: str) -> int:
    """Permission bits for the output: the existing file's, else 0o666 less the umask."""
    try:
        return os.stat(target).st_mode & 0o777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def write_profile_csv(path, x, r) -> None:
    """Write a profile as CSV (header ``x_m,elevation_m``) atomically.

    The data go to a temporary file in the same directory, which is then
    renamed over ``path`` (``os.replace``), so ``path`` is never half-written.
    Values are written with 17 significant digits, so
    :func:`load_profile_csv` reads back the same floats.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file.
    x : array_like, shape (N,)
        Positions in m, finite and strictly increasing.
    r : array_like, shape (N,)
        Elevations in m, finite.

    Raises
    ------
    ParameterError
        Bad arrays.
    RoadFileError
        The file cannot be written.

    Returns
    -------
    None
    """
    xa = _as_points(x, "x")
    ra = _as_points(r, "r")
    if xa.ndim != 1:
        raise ParameterError(f"x has shape {xa.shape}; expected a 1-D array of positions (m)")
    if ra.shape != xa.shape:
        raise ParameterError(f"r has shape {ra.shape}; expected {xa.shape} like x")
    if xa.size > 1 and np.any(np.diff(xa) <= 0.0):
        i = int(np.flatnonzero(np.diff(xa) <= 0.0)[0]) + 1
        raise ParameterError(_not_increasing(xa, i))
    target = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(target))
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".csv", dir=directory)
        os.chmod(tmp, _new_file_mode(target))
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write("x_m,elevation_m\n")
            np.savetxt(fh, np.column_stack([xa, ra]), fmt="%.17g", delimiter=",")
        os.replace(tmp, target)
        tmp = None
    except OSError as exc:
        raise RoadFileError(f"cannot write road profile {target!r}: {exc.strerror or exc}") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.remove(tmp)
