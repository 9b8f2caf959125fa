"""Benchmark: passive crossings of the paper's case, and the tuning swarm's simulation (simulation issue).

One crossing after warm-up, a batch of 1,000 road seeds, and how the cost
grows with the number of modes (5, 10, 20, 40) and the batch size
(1, 10, 100, 1,000). Then the PSO's evaluation, 100 LQR weight vectors on
the tuning plan (9001 steps, 14 states, gain table), and the 1,000 passive
crossings once more, each with the batch kernel before the SIMD lanes (a
copy below, ``_old_kernel``) and with the current one, in the same run:
timings on this 2-core machine are noisy, so compare within one run.
Run: python benchmarks/bench_simulate.py
"""

import contextlib
import time
from dataclasses import replace

import numba
import numpy as np
from _timing import best

from vbikit import config, simulate, tuning


def main():
    s = config.load()
    t0 = time.perf_counter()
    system = config.build_system(s)
    t_sys = time.perf_counter() - t0
    plan = config.build_plan(s, system)
    t_prep = best(lambda: config.build_plan(s, system))
    prof1 = config.build_road(s, plan)
    road1 = prof1.on_grid(plan.x_c[0], s.simulation.speed * plan.dt, plan.nt)
    print(f"paper case: {plan.nt} steps of {plan.dt:g} s, {system.n_state} states")
    print(f"  modes + coupled system: {t_sys * 1e3:.1f} ms; prepare (discretise the crossing): {t_prep * 1e3:.1f} ms")
    print(f"  one crossing, all outputs stored: {best(lambda: simulate.simulate(plan, road1)) * 1e3:.2f} ms")
    print(f"  one crossing, statistics only:    {best(lambda: simulate.simulate(plan, road1, store=False)) * 1e3:.2f} ms")
    seeds = list(range(1000))
    prof = config.build_road(s, plan, seeds=seeds)
    t_all = best(lambda: simulate.simulate(plan, prof, store=False), n=3)
    r = prof.on_grid(plan.x_c[0], s.simulation.speed * plan.dt, plan.nt, workers=2)
    t_sim = best(lambda: simulate.simulate(plan, r, store=False), n=3)
    print(f"  1,000 crossings (1,000 road seeds): {t_all:.3f} s with road synthesis, simulation alone {t_sim:.3f} s "
          f"({t_sim / (1000 * plan.nt) * 1e9:.1f} ns per case and step)")
    print("  batch size scaling (statistics only):")
    for B in (1, 10, 100, 1000):
        t = best(lambda: simulate.simulate(plan, (r[0][:B], r[1][:B]), store=False), n=3)
        print(f"    B = {B:5d}: {t * 1e3:8.2f} ms  ({t / (B * plan.nt) * 1e9:7.1f} ns per case and step)")
    print("  number of modes (batch of 100, statistics only):")
    for N in (5, 10, 20, 40):
        sN = config.with_values(s, {"bridge.n_modes": N})
        sysN = config.build_system(sN)
        dtN = min(plan.dt, 1.0 / (simulate.MIN_STEPS_PER_PERIOD * simulate.highest_frequency(sysN, s.road.n_max)))
        dtN = plan.dt / 2 ** int(np.ceil(np.log2(plan.dt / dtN)))  # keep the grid nested (dt / 2^k)
        t0 = time.perf_counter()
        pN = simulate.prepare(sysN, dtN)
        tp = time.perf_counter() - t0
        rN = prof.on_grid(pN.x_c[0], s.simulation.speed * pN.dt, pN.nt)
        t = best(lambda: simulate.simulate(pN, (rN[0][:100], rN[1][:100]), store=False), n=2)
        print(f"    N = {N:2d} ({pN.system.n_state:3d} states, dt {pN.dt:g}): prepare {tp:.2f} s, simulate {t * 1e3:.1f} ms")
    kernels(s, plan, r)


def kernels(s, plan, road):
    """Old against current batch kernel: the swarm's evaluation and 1,000 passive crossings."""
    prob = tuning.tuning_problem(s)
    X = 10 ** np.random.default_rng(1).uniform(5, 15, (100, 3))
    fb = replace(prob.lqr, weights=X).feedback(prob.plan, on_failure="flag")
    E = np.ascontiguousarray(np.tile(prob.road_inputs, (1, 1, 100)))
    E_pass = simulate.road_inputs(plan, road)  # the kernels' layout, built once: the comparison is of the kernels
    cases = [
        (f"swarm evaluation (100 LQR weight vectors, {prob.plan.nt} steps)", 100 * prob.plan.nt,
         lambda nw: simulate.simulate(prob.plan, E, fb, store=False, outputs=tuning.RATIO_KEYS, workers=nw)),
        (f"1,000 passive crossings ({plan.nt} steps, statistics only)", 1000 * plan.nt,
         lambda nw: simulate.simulate(plan, E_pass, store=False, workers=nw)),
    ]
    print("batch kernel before (old) and now (new); thread time = wall x workers, minimum of 7 calls:")
    for title, case_steps, run in cases:
        print(f"  {title}:")
        for nw in (1, 2):
            for name, ctx in (("old", old_kernel), ("new", contextlib.nullcontext)):
                with ctx():
                    t = best(lambda: run(nw), n=7)
                print(f"    {name}, {nw} worker{'s' if nw > 1 else ' '}: {t * 1e3:7.2f} ms wall, "
                      f"{t * nw / case_steps * 1e9:5.1f} ns thread time per case and step")


@contextlib.contextmanager
def old_kernel():
    """Run ``simulate`` on ``_old_kernel`` as the code before the SIMD lanes called it: the road
    inputs checked up front, each chunk's road inputs and gains copied out, the gain stencil
    recomputed on every call."""
    new = simulate._kernel
    gain_table = simulate._gain_table
    road_inputs = simulate._road_inputs

    def shim(T, Gr, Fs, w, srow, h2, Cy, Dr, da, d0, E, Kg, lo, kidx, kw, has_fb, flim, win,
             store, hist, s_sum, s_sq, s_min, s_max, s_neg, i_act, i_vel, s_pow, sat, road_ok, lanes):
        hi = lo + sat.size
        Ec = E if (lo, hi) == (0, E.shape[2]) else np.ascontiguousarray(E[:, :, lo:hi])
        Kc = np.ascontiguousarray(Kg[:, :, lo:hi]) if has_fb else Kg
        _old_kernel(T, Gr, Fs, w, srow, h2, Cy, Dr, da, d0, Ec, Kc, kidx, kw, has_fb, flim, win,
                    store, hist, s_sum, s_sq, s_min, s_max, s_neg, i_act, i_vel, s_pow, sat)

    def uncached_gain_table(plan, fb, B):
        plan._cache.pop("stencil", None)
        return gain_table(plan, fb, B)

    def checked_road_inputs(plan, road, workers=1, check=True):
        return road_inputs(plan, road, workers)

    simulate._kernel, simulate._gain_table, simulate._road_inputs = shim, uncached_gain_table, checked_road_inputs
    try:
        yield
    finally:
        simulate._kernel, simulate._gain_table, simulate._road_inputs = new, gain_table, road_inputs


@numba.njit(nogil=True, fastmath=False)
def _old_kernel(T, Gr, Fs, w, srow, h2, Cy, Dr, da, d0, E, Kg, kidx, kw, has_fb, flim, win,
            store, hist, s_sum, s_sq, s_min, s_max, s_neg, i_act, i_vel, s_pow, sat):
    """The batch kernel before the SIMD lanes (vbikit fee2890), for the comparison only."""
    nt = E.shape[0]
    B = E.shape[2]
    n = T.shape[1]
    nz = T.shape[2]
    ny = Cy.shape[1]
    z = np.zeros((nz, B))
    P = np.zeros((nz, B))
    F = np.zeros(B)
    y = np.zeros(B)
    ya = np.zeros(B)
    yv = np.zeros(B)
    num = np.zeros(B)
    den = np.zeros(B)
    # initial actuator force at z = 0: F_0 = -h(x_0) r_0
    if has_fb:
        for b in range(B):
            hb = 0.0
            for m in range(4):
                hb += kw[0, m] * Kg[kidx[0, m], nz, b]
            F[b] = -hb * E[0, 0, b]
            if flim > 0.0:
                if F[b] > flim:
                    F[b] = flim
                    sat[b] += 1
                elif F[b] < -flim:
                    F[b] = -flim
                    sat[b] += 1
    for k in range(nt):
        # outputs at step k
        for i in range(ny):
            for b in range(B):
                y[b] = d0[k, i] + Dr[k, i, 0] * E[k, 0, b] + Dr[k, i, 1] * E[k, 1, b] + da[i] * F[b]
            for j in range(nz):
                c = Cy[k, i, j]
                if c != 0.0:
                    for b in range(B):
                        y[b] += c * z[j, b]
            for wdw in range(2):
                if wdw == 0 and not win[k]:
                    continue
                for b in range(B):
                    yb = y[b]
                    s_sum[wdw, i, b] += yb
                    s_sq[wdw, i, b] += yb * yb
                    s_min[wdw, i, b] = min(s_min[wdw, i, b], yb)
                    s_max[wdw, i, b] = max(s_max[wdw, i, b], yb)
                    s_neg[wdw, i, b] += yb < 0.0
            si = store[i]
            if si >= 0:
                for b in range(B):
                    hist[si, b, k] = y[b]
            if i == i_act:
                for b in range(B):
                    ya[b] = y[b]
            if i == i_vel:
                for b in range(B):
                    yv[b] = y[b]
        if i_act >= 0 and i_vel >= 0:
            for b in range(B):
                p = ya[b] * yv[b]
                for wdw in range(2):
                    if wdw == 0 and not win[k]:
                        continue
                    s_pow[wdw, 0, b] += p
                    s_pow[wdw, 1, b] += abs(p)
        if k == nt - 1:
            break
        # P = T_k z_k + Gr_k [e_k; e_{k+1}] + Fs_k + w_k F_k   (row r of the step matrices serves step k):
        # velocity rows from the stored matrices, position rows as the trapezoid of the velocities
        r = srow[k]
        for i in range(n):
            g0 = Gr[r, i, 0]
            g1 = Gr[r, i, 1]
            g2 = Gr[r, i, 2]
            g3 = Gr[r, i, 3]
            fs = Fs[r, i]
            wi = w[r, i]
            iv = n + i
            for b in range(B):
                P[iv, b] = (fs + wi * F[b] + g0 * E[k, 0, b] + g1 * E[k, 1, b]
                            + g2 * E[k + 1, 0, b] + g3 * E[k + 1, 1, b])
            for j in range(nz):
                tij = T[r, i, j]
                if tij != 0.0:
                    for b in range(B):
                        P[iv, b] += tij * z[j, b]
        for i in range(n):
            for b in range(B):
                P[i, b] = z[i, b] + h2 * (z[n + i, b] + P[n + i, b])
        if has_fb:
            for b in range(B):
                num[b] = 0.0
                den[b] = 1.0
            for m in range(4):
                am = kw[k + 1, m]
                if am == 0.0:
                    continue
                im = kidx[k + 1, m]
                for j in range(nz):
                    wj = h2 * w[r, j] if j < n else w[r, j - n]
                    for b in range(B):
                        gj = am * Kg[im, j, b]
                        num[b] += gj * P[j, b]
                        den[b] += gj * wj
                for b in range(B):
                    num[b] += am * Kg[im, nz, b] * E[k + 1, 0, b]
            for b in range(B):
                Fb = -num[b] / den[b]
                if flim > 0.0:
                    if Fb > flim:
                        Fb = flim
                        sat[b] += 1
                    elif Fb < -flim:
                        Fb = -flim
                        sat[b] += 1
                F[b] = Fb
        for i in range(nz):
            wi = h2 * w[r, i] if i < n else w[r, i - n]
            for b in range(B):
                z[i, b] = P[i, b] + wi * F[b]


if __name__ == "__main__":
    main()
