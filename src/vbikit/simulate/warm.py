"""Compile the time loops into numba's cache ahead of a first run, in parallel processes.

Every kernel of :mod:`vbikit.simulate` is compiled on its first call and kept in numba's on-disk cache
(``cache=True``: next to the installed sources, or under ``NUMBA_CACHE_DIR``); a later process loads it in a
fraction of a second. A first run on a fresh install pays the compilation, about two minutes of CPU for
every kernel, one kernel after the other on one core. :func:`warm` runs tiny representative crossings of
named groups of kernels in parallel processes instead, so the compilation takes the wall time of the
slowest process (``make test`` calls it before pytest: its two workers would otherwise both compile the
same kernels at the same time). The crossings are ordinary :func:`vbikit.simulate.simulate` calls, so
what they compile is exactly what a run of the same kind loads (numba compiles once per argument types;
the problem sizes do not matter).

Groups (:data:`GROUPS`): ``loop`` the one loop (any law, constraints, lift-off; the most expensive),
``lanes`` the lane kernels of batches of linear general crossings, ``one-wheel`` the quarter car's
kernels (single and batch crossings, the frozen-gain LQR design, the semi-active damper, the real
actuator, the LQG), ``portable`` the portable batch kernel (the fallback of the SIMD-lane kernel).

Run ``python -m vbikit.simulate.warm [GROUP ...] [--jobs N]``; without groups, ``loop``, ``lanes`` and
``one-wheel``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

__all__ = ["GROUPS", "warm"]

#: Kernel groups and the measured CPU seconds of their compilation (2 cores, 2026-12-25), the weights by
#: which :func:`warm` shares them among its processes.
GROUPS = {"loop": 61.0, "lanes": 34.0, "one-wheel": 33.0, "portable": 20.0}


def _quarter_car():
    from .. import bridge, road, system, vehicle
    from .plan import prepare

    qc = system.coupled_system(bridge.paper_beam(), vehicle.QuarterCar(), speed=30.0, n_modes=2)
    plan = prepare(qc, 2e-3)
    return plan, lambda n: road.harmonic_profiles(road.RoadSpec(road_class="C", n_harmonics=64), seeds=list(range(n)))


def _half_car(lift_off: bool = False):
    from .. import bridge, system, vehicle
    from .plan import prepare

    hc = system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(), speed=30.0, n_modes=2)
    return prepare(hc, 2e-3, lift_off=lift_off)


def _run_group(name: str) -> None:
    """Run the crossings of group ``name`` (:data:`GROUPS`), compiling its kernels."""
    from .. import control, system
    from .run import LANE_WIDTHS, simulate

    if name == "loop":
        plan = _half_car(lift_off=True)
        simulate(plan, None, control.MultiLQR(weights=(1e8, 1.96e8, 1e10, 1e12), design="vehicle").feedback(plan),
                 store=False)
    elif name == "lanes":
        _, roads = _quarter_car()
        plan = _half_car()
        fb = control.MultiLQR(weights=(1e8, 1.96e8, 1e10, 1e12), design="vehicle").feedback(plan)
        simulate(plan, roads(8), None, store=False, workers=1)
        for b in (8, 64):  # both widths of the feedback lanes (run.FEEDBACK_LANES)
            simulate(plan, roads(b), fb, store=False, workers=1)
    elif name == "one-wheel":
        plan, roads = _quarter_car()
        lqr = control.LQR().feedback(plan)
        simulate(plan, roads(1), None)
        simulate(plan, roads(1), lqr)
        for w in LANE_WIDTHS:
            simulate(plan, roads(w), lqr, store=False, workers=1)
        sky = control.Skyhook(c_sky=3000.0, c_max=3000.0).feedback(plan)
        simulate(plan, roads(1), sky)
        simulate(plan, roads(16), sky, store=False)  # on the default threads, as a study's chunk runs
        simulate(plan, roads(1), control.Actuated(control.LQR(), system.Actuator(bandwidth=100.0)).feedback(plan))
        simulate(plan, roads(1), control.LQG().feedback(plan))
    elif name == "portable":
        plan, roads = _quarter_car()
        lqr = control.LQR().feedback(plan)
        for b in (16, 41):  # blocks of 16 and 64 lanes
            simulate(plan, roads(b), lqr, store=False, workers=1, kernel="portable")
    else:
        raise ValueError(f"unknown kernel group {name!r}; one of {', '.join(GROUPS)}")


def _share(groups, jobs: int) -> list:
    """``groups`` in ``jobs`` lists of about equal compile time (largest first, each to the lightest list)."""
    out = [[] for _ in range(max(1, min(jobs, len(groups))))]
    load = [0.0] * len(out)
    for g in sorted(groups, key=lambda g: -GROUPS[g]):
        i = load.index(min(load))
        out[i].append(g)
        load[i] += GROUPS[g]
    return out


def warm(groups=("loop", "lanes", "one-wheel"), jobs: int | None = None) -> float:
    """Compile the kernels of ``groups`` into numba's cache in ``jobs`` parallel processes.

    Parameters
    ----------
    groups : sequence of str
        Names of :data:`GROUPS`.
    jobs : int, optional
        Processes (default: the machine's cores, at most the number of groups).

    Returns
    -------
    float
        Wall time, s.
    """
    bad = [g for g in groups if g not in GROUPS]
    if bad:
        raise ValueError(f"unknown kernel group {bad[0]!r}; one of {', '.join(GROUPS)}")
    t0 = time.perf_counter()
    parts = _share(list(groups), jobs or os.cpu_count() or 1)
    code = "import sys; from vbikit.simulate.warm import _run_group; [_run_group(g) for g in sys.argv[1:]]"
    procs = [subprocess.Popen([sys.executable, "-c", code, *part]) for part in parts]
    try:
        codes = [p.wait() for p in procs]
    except BaseException:
        for p in procs:
            p.kill()
        raise
    if any(codes):
        raise RuntimeError(f"compiling the kernel groups failed (exit codes {codes})")
    return time.perf_counter() - t0


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    jobs = None
    if "--jobs" in args:
        i = args.index("--jobs")
        try:
            jobs = int(args[i + 1])
            if jobs < 1:
                raise ValueError
        except (IndexError, ValueError):
            print("error: --jobs needs a whole number of processes >= 1", file=sys.stderr)
            return 2
        del args[i:i + 2]
    groups = tuple(args) or ("loop", "lanes", "one-wheel")
    try:
        t = warm(groups, jobs)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:  # compiling ahead is an optimisation: a run compiles what it needs anyway
        print(f"warning: {e}; the kernels compile on first use instead", file=sys.stderr)
        return 0
    print(f"kernels of {', '.join(groups)} compiled into numba's cache in {t:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
