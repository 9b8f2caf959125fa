"""Shared timing helper of the benchmark scripts."""

import time


def best(f, n=5, clock=time.perf_counter):
    """Minimum time (s, wall clock by default; ``time.process_time``: CPU time, robust to other jobs) of ``n``
    calls of ``f`` after one warm-up call."""
    f()
    ts = []
    for _ in range(n):
        t0 = clock()
        f()
        ts.append(clock() - t0)
    return min(ts)
