"""The one time loop (simulate/loop.py, docs/model.md §22): one crossing of each law on the half car, and the
cold compilation of the loop.

CPU time (``time.process_time``, best of 15 after a warm-up): robust to the other jobs of a shared
machine. The half car (Li et al.) with c_s = 300 N s/m on the paper's bridge, 5 modes, 20 m/s, dt = 5e-4 s
(6,781 steps), class C, three outputs, statistics only. ``--cold`` also compiles the loop in a fresh
process with an empty numba cache (``NUMBA_CACHE_DIR``) and reports its CPU time.

Measured 2026-12-25, fourth session (2 cores, load about 1; the session's start from the same script on its
tree, interleaved): LQR 6.1-7.0 ms (21.3-23.0; the former feedback kernel 13.6), LQR + lift-off 6.8-7.6
(22.2-23.3), preview chain of 8 9.2 (24.4), semi-active skyhook 6.9-8.3 (26.4-28.4), clipped-optimal 6.9-8.2
(25.8-28.7), state-space 6.0-7.3 (21.0-23.5), passive + lift-off 4.2-4.6 (6.5-7.4); cold compilation of the
loop 59.0 s CPU (49.0 s at the session's start).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from _timing import best

from vbikit import bridge, control, road, simulate, system, vehicle

W = (1e8, 1.96e8, 1e10, 1e12)
OUTS = ("body_acceleration", "pitch_acceleration", "suspension_travel_1")


def main() -> None:
    half = system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(c_s=300.0), speed=20.0, n_modes=5)
    plan = simulate.prepare(half, 5e-4)
    lift = simulate.prepare(half, 5e-4, lift_off=True)
    prof = road.harmonic_profiles(road.RoadSpec(road_class="C"), seeds=[0])
    lqr = control.MultiLQR(weights=W, design="vehicle")
    cases = {
        "LQR": (plan, lqr.feedback(plan)),
        "LQR + lift-off": (lift, lqr.feedback(lift)),
        "preview (chain of 8)": (plan, control.MultiLQR(weights=W, design="vehicle", preview=8).feedback(plan)),
        "skyhook, semi-active": (plan, control.Skyhook(c_sky=3000.0, c_max=3000.0).feedback(plan)),
        "clipped-optimal": (plan, control.ClippedOptimal(lqr, 100.0, 4000.0).feedback(plan)),
        "state-space, 2 states": (plan, control.StateSpaceLaw(
            A=-50.0 * np.eye(2), B=[[50.0, 65.0], [50.0, -75.0]], C=-3000.0 * np.eye(2), D=np.zeros((2, 2)),
            inputs=["z_b'", "theta'"])),
        "passive + lift-off": (lift, None),
    }
    print(f"one half-car crossing ({plan.nt} steps, {len(OUTS)} outputs, statistics only), CPU time:")
    for name, (p, fb) in cases.items():
        t = best(lambda p=p, fb=fb: simulate.simulate(p, prof, fb, store=False, outputs=OUTS), 15, time.process_time)
        print(f"  {name:24s} {t * 1e3:8.2f} ms  ({t / p.nt * 1e6:.2f} us per step)")
    if "--cold" in sys.argv:
        code = ("import time; from vbikit import bridge, control, simulate, system, vehicle; "
                "s = system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(), 20.0, n_modes=3); "
                "p = simulate.prepare(s, 1e-3); f = control.MultiLQR(weights=(1e8, 1.96e8, 1e10, 1e12), "
                "design='vehicle').feedback(p); t = time.process_time(); simulate.simulate(p, None, f); "
                "print(time.process_time() - t)")
        with tempfile.TemporaryDirectory() as d:
            out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "NUMBA_CACHE_DIR": d},
                                 capture_output=True, text=True, check=True).stdout
        print(f"  cold compilation of the loop (first crossing, empty numba cache): {float(out):.1f} s CPU")


if __name__ == "__main__":
    main()
