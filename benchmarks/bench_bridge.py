"""Timings and the FEM round-off study of ``vbikit.bridge``.

Run with ``python benchmarks/bench_bridge.py`` (a plain script, not a pytest
file).  Prints

1. the wall time of ``modes(paper_beam(), n)`` for the exact and FEM methods
   (targets: < 50 ms each for the paper's n = 5), and of shape evaluation at
   10,000 points;
2. the relative error of the first FEM frequency of the paper's bridge
   (supports k_t = 4.5e10 N/m, k_r = 8.6e12 N m/rad) against the exact method,
   as the mesh is refined, for a plain generalized eigensolve
   ``scipy.linalg.eigh(K, M)``, for shift-invert Lanczos alone, and for
   vbikit's FEM (shift-invert Lanczos + Rayleigh-Ritz with the stiffness
   formed from element curvatures).  The plain solve loses accuracy as the
   mesh is refined; vbikit's FEM error keeps falling like h^4 until it
   reaches machine precision.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import scipy.linalg
import scipy.sparse.linalg

from vbikit.bridge import _fem_matrices, modes, paper_beam


def _time(fn, repeat: int = 30) -> tuple[float, float]:
    fn()  # warm-up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e3, min(ts) * 1e3


def timings() -> None:
    beam = paper_beam()
    print("== timings (median / min over 30 runs) ==")
    for method in ("exact", "fem"):
        for n in (5, 10, 20):
            med, best = _time(lambda: modes(beam, n, method))
            extra = f" (n_elements = {modes(beam, n, method).n_elements})" if method == "fem" else ""
            print(f"modes(paper_beam(), n={n:2d}, {method!r:7s}): {med:7.2f} ms  (min {best:6.2f}){extra}")
    x = np.linspace(0.0, beam.length, 10_000)
    for method in ("exact", "fem"):
        m = modes(beam, 5, method)
        med, best = _time(lambda: m.shapes(x))
        print(f"Modes.shapes at 10,000 points, n=5, {method!r:7s}: {med:6.2f} ms  (min {best:5.2f})")


def roundoff_study() -> None:
    beam = paper_beam()
    ref = modes(beam, 5).omega[0]
    EI, m, L = beam.bending_stiffness, beam.mass_per_length, beam.length
    shift = EI / (m * L**4)
    print("\n== FEM first-mode relative error vs exact, paper's bridge ==")
    print(f"exact omega_1 = {ref:.12f} rad/s")
    print(f"{'n_elements':>10s} {'plain eigh(K,M)':>16s} {'shift-invert':>13s} {'vbikit fem':>11s}")
    for ne in (40, 80, 160, 320, 640, 1280):
        K, M, _ = _fem_matrices(beam, ne)
        Kd, Md = K.toarray(), M.toarray()
        w2_plain = scipy.linalg.eigh(Kd, Md, eigvals_only=True, subset_by_index=[0, 0])[0]
        v0 = np.cos(np.arange(K.shape[0]) * 0.7)
        w2_si = scipy.sparse.linalg.eigsh(K, k=5, M=M, sigma=-shift, which="LM", v0=v0, tol=0.0,
                                          return_eigenvectors=False).min()
        w_fem = modes(beam, 5, "fem", n_elements=ne).omega[0]
        e = [abs(np.sqrt(w2_plain) / ref - 1), abs(np.sqrt(w2_si) / ref - 1), abs(w_fem / ref - 1)]
        print(f"{ne:10d} {e[0]:16.2e} {e[1]:13.2e} {e[2]:11.2e}")


if __name__ == "__main__":
    timings()
    roundoff_study()
