"""Optimiser overhead of vbikit.pso alone: the paper's 100 particles x 100
iterations in 3 dimensions with a trivial objective, so the time measured is
the swarm update, bookkeeping and (optionally) checkpoint writing.

Run:  .venv/bin/python benchmarks/bench_pso.py [--repeat N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from vbikit.pso import PSOOptions, minimize


def trivial(x: np.ndarray) -> np.ndarray:
    return x[:, 0]


def best_of(repeat: int, run) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="repetitions; the best time is reported")
    args = parser.parse_args()

    lo, hi = [1e5] * 3, [1e15] * 3  # the paper's search box (its size does not matter here)
    paper = PSOOptions()
    cases = {
        "paper settings (w=0.8, clip, elite 1)": (paper, {}),
        "elite 0 (canonical)": (PSOOptions(elite=0), {}),
        "w 0.9->0.4, reflect": (PSOOptions(w_start=0.9, w_end=0.4, bounds_mode="reflect"), {}),
        "keep_positions": (PSOOptions(keep_positions=True), {}),
        "with callback": (paper, {"callback": lambda i, s: None}),
    }
    print(f"vbikit.pso overhead, {paper.particles} particles x {paper.iterations} iterations, 3 dims, "
          f"best of {args.repeat}")
    for name, (opts, kw) in cases.items():
        t = best_of(args.repeat, lambda: minimize(trivial, lo, hi, opts, seed=0, **kw))
        print(f"  {name:40s} {t * 1e3:8.2f} ms total  {t / opts.iterations * 1e6:8.1f} us/iteration")
    with tempfile.TemporaryDirectory() as tmp:
        ck = Path(tmp) / "bench.ckpt"
        t = best_of(max(1, args.repeat // 4), lambda: minimize(trivial, lo, hi, paper, seed=0, checkpoint=ck))
        print(f"  {'checkpoint every iteration (fsync)':40s} {t * 1e3:8.2f} ms total  "
              f"{t / paper.iterations * 1e6:8.1f} us/iteration")
    big = PSOOptions(particles=10_000, iterations=100)
    t = best_of(max(1, args.repeat // 10), lambda: minimize(trivial, lo, hi, big, seed=0))
    print(f"  {'10000 particles x 100 iterations':40s} {t * 1e3:8.2f} ms total  "
          f"{t / big.iterations * 1e6:8.1f} us/iteration")


if __name__ == "__main__":
    main()
