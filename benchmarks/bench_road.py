"""Timing of road profile evaluation on a uniform grid (HarmonicProfile.on_grid).

The case is one crossing at the paper's defaults: K = 1000 harmonics,
m = 6500 points (e.g. 20 m/s, dt = 1 ms, 130 m of approach + span), for a
single profile (B = 1) and for a Monte Carlo batch (B = 1000). The direct
O(B K m) sum (HarmonicProfile.elevation + slope, the reference) is timed
for both batch sizes for comparison.

Run: ``python benchmarks/bench_road.py``
"""

from __future__ import annotations

import time

import numpy as np

from vbikit.road import RoadSpec, harmonic_profiles

K = 1000
M = 6500
X0 = -40.0  # m, approach road before the bridge
DX = 0.02  # m (v dt = 20 m/s * 1 ms)


def best_of(fn, repeat: int) -> float:
    """Best wall time in s of ``repeat`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    spec = RoadSpec(road_class="C", n_harmonics=K)
    x = X0 + DX * np.arange(M)
    print(f"road on_grid: K = {K} harmonics, m = {M} points")
    for b in (1, 1000):
        prof = harmonic_profiles(spec, seeds=range(b))
        t = best_of(lambda: prof.on_grid(X0, DX, M), repeat=20 if b == 1 else 3)
        print(f"  chirp-z  B = {b:5d}: {t * 1e3:9.2f} ms  ({t / b * 1e6:8.1f} us per profile)")
    for b in (1, 1000):
        prof = harmonic_profiles(spec, seeds=range(b))
        t = best_of(lambda: (prof.elevation(x), prof.slope(x)), repeat=3 if b == 1 else 1)
        print(f"  direct   B = {b:5d}: {t * 1e3:9.2f} ms  ({t / b * 1e6:8.1f} us per profile)")
    prof = harmonic_profiles(spec, seeds=range(4))
    r, rp = prof.on_grid(X0, DX, M)
    err_r = np.max(np.abs(r - prof.elevation(x))) / np.std(r)
    err_s = np.max(np.abs(rp - prof.slope(x))) / np.std(rp)
    print(f"  max |chirp-z - direct| / RMS: elevation {err_r:.1e}, slope {err_s:.1e}")


if __name__ == "__main__":
    main()
