"""Shared timing helper of the benchmark scripts."""

import time


def best(f, n=5):
    """Minimum wall time (s) of ``n`` calls of ``f`` after one warm-up call."""
    f()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return min(ts)
