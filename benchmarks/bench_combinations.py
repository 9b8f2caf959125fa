"""Benchmark: the map of controller x vehicle x lift-off x actuator x bridge x fleet combinations (issue 21, item 1).

Every combination of

    controller  passive, LQR (coupled design at one position), LQR (vehicle-only design), LQG, preview (LQR with wheelbase
                preview), skyhook, groundhook, hybrid (semi-active), clipped-optimal, state-space from TOML
    vehicle     quarter car, half car, 3-axle truck, tractor-trailer, generic (a two-wheel GenericVehicle)
    lift-off    off, on
    actuator    ideal, real (first-order lag + force and rate limits)
    bridge      one span, continuous (two spans)
    fleet       one vehicle, a convoy of three

is built as a scenario mapping (``config.from_dict``) and run through the scenario path of ``vbikit
simulate`` (``cli.run_case``'s three steps: ``config.build_controller``, the plan, ``simulate.simulate``;
the plans are shared between the combinations that only differ by controller and actuator, so that the
LQR designs kept in ``plan.cache`` are shared too). The case is short and coarse (a 16 m span or 8 + 8 m,
two or three modes, dt = 2 ms, t_after = 0, a 2 m approach; class C road, so that wheels leave the
deck in about 40 % of the lift-off runs and every force-limited run saturates): the map is about what runs,
not about accuracy.

Each combination is recorded as ``ran``, ``refused`` (a ``VbikitError``: its one-line message) or
``crashed`` (any other exception: a bug; its traceback is printed), with its wall time and the physics
checks that apply:

- every stored history finite, and bounded (|body/pitch acceleration| < 1e3, |displacements| < 1 m);
- a force limit: |F| <= force_limit at every stored step, for every actuator force;
- a rate limit: |F_{k+1} - F_k| / dt <= rate_limit;
- lift-off: every contact force >= 0 (an airborne wheel carries none);
- a semi-active damper (hook laws in semi-active mode, clipped-optimal): F v <= 0 at every step,
  v the suspension velocity along the actuator.

Run: python benchmarks/bench_combinations.py [--out /tmp/combinations.csv] [--only SUBSTRING]
The full matrix is written as CSV (one row per combination); the printout is the table of counts by
controller x vehicle, the distinct refusal messages with how many combinations each refuses, and any
crashes or failed checks.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import re
import sys
import time
import traceback
import warnings
from collections import Counter, defaultdict

import numpy as np

from vbikit import config, simulate
from vbikit.errors import VbikitError

CONTROLLERS = ("passive", "lqr-coupled", "lqr-vehicle", "lqg", "preview", "skyhook", "groundhook", "hybrid",
               "clipped-optimal", "state-space")
VEHICLES = ("quarter-car", "half-car", "truck-3", "tractor-trailer", "generic")
LIFT_OFF = (False, True)
ACTUATORS = ("ideal", "real")
BRIDGES = ("one-span", "continuous")
FLEETS = (1, 3)

DT = 2e-3  # s: coarse (accuracy does not matter here)
SPEED = 25.0  # m/s
FORCE_LIMIT = 3000.0  # N per actuator (the real actuator)
RATE_LIMIT = 2e5  # N/s
BANDWIDTH = 20.0  # Hz
#: the LQR's actuator-force weight: with r = 0 the default weights are refused on the 3-axle truck and the
#: tractor-trailer (a rigid body's bounce and pitch see only 2 of its 3 or 5 axle forces: R is singular)
R_FORCE = 1e-3

#: the two-wheel generic vehicle: the half car's defaults written as matrices (z_b, theta, u_1, u_2)
_HC = dict(m_b=690.0, I_b=1222.0, a=(1.3, -1.5), m_u=(40.0, 45.0), k_s=(18000.0, 22000.0), c_s=(1000.0, 1000.0),
           k_u=(200000.0, 200000.0))


def _generic() -> dict:
    T = np.array([[1.0, _HC["a"][0], -1.0, 0.0], [1.0, _HC["a"][1], 0.0, -1.0]])
    M = np.diag([_HC["m_b"], _HC["I_b"], *_HC["m_u"]])
    K = T.T @ np.diag(_HC["k_s"]) @ T
    C = T.T @ np.diag(_HC["c_s"]) @ T
    return {"model": "generic", "M": M.tolist(), "C": C.tolist(), "K": K.tolist(), "wheels": [2, 3],
            "offsets": [0.0, _HC["a"][1] - _HC["a"][0]], "k_u": list(_HC["k_u"]), "c_u": [0.0, 0.0],
            "gravity": [_HC["m_b"], 0.0, *_HC["m_u"]], "actuators": T.tolist(), "suspensions": T.tolist(),
            "suspension_wheel": [0, 1]}  # accelerations: the default (body_acceleration on dof 0); a [name, dof]
    # pair cannot be given in a scenario (config._param takes numbers only: "[vehicle] accelerations[0][0] =
    # 'body_acceleration' must be a number")


def vehicle_table(name: str) -> tuple[dict, int, float]:
    """The ``[vehicle]`` table, its number of actuators and its length (m, front to rear axle)."""
    if name == "quarter-car":
        return {"model": "quarter-car"}, 1, 0.0
    if name == "half-car":
        return {"model": "half-car"}, 2, 2.8
    if name == "truck-3":
        return {"model": "truck", "axles": [2.5, -1.5, -2.9], "m_u": [900.0, 800.0, 800.0],
                "k_s": [6e6, 6e6, 6e6], "c_s": [1e4, 1e4, 1e4], "b_s": [0.0, 0.0, 0.0],
                "k_u": [1.75e6, 3.5e6, 3.5e6], "c_u": [0.0, 0.0, 0.0]}, 3, 5.4
    if name == "tractor-trailer":
        return {"model": "tractor-trailer"}, 5, 14.8
    if name == "generic":
        return _generic(), 2, 2.8
    raise ValueError(name)


def _names(q: str, n: int) -> list[str]:
    return [q] if n == 1 else [f"{q}_{i + 1}" for i in range(n)]


def controller_table(name: str, actuator: str, n_act: int) -> dict:
    """The ``[controller]`` table of a controller (``n_act``: actuators of the whole fleet)."""
    real = {"bandwidth": BANDWIDTH, "rate_limit": RATE_LIMIT, "force_limit": FORCE_LIMIT} if actuator == "real" else {}
    if name == "passive":
        return {"kind": "passive", **real}
    if name == "lqr-coupled":  # the coupled design at one position (the frozen schedule's grid of designs is the
        # same design at 17 positions, 80 % of the map's time on the tractor-trailer; tests/test_control.py has it)
        return {"kind": "lqr", "design": "coupled", "schedule": "constant", "r": R_FORCE, **real}
    if name == "lqr-vehicle":
        return {"kind": "lqr", "design": "vehicle", "r": R_FORCE, **real}
    if name == "lqg":
        return {"kind": "lqg", "design": "vehicle", "r": R_FORCE, **real}
    if name == "preview":
        return {"kind": "lqr", "design": "vehicle", "reading": "road-aware", "preview": 4, "r": R_FORCE, **real}
    if name in ("skyhook", "groundhook", "hybrid"):
        return {"kind": name, "mode": "semi-active", "c_min": 100.0, "c_max": 5000.0, **real}
    if name == "clipped-optimal":
        return {"kind": "clipped-optimal", "c_min": 100.0, "c_max": 5000.0, "r": R_FORCE, "schedule": "constant",
                **real}
    if name == "state-space":  # a 20 ms first-order filter of each suspension velocity, 2000 N s/m against it
        eye = np.eye(n_act)
        return {"kind": "state-space", "A": (-50.0 * eye).tolist(), "B": (50.0 * eye).tolist(),
                "C": (-2000.0 * eye).tolist(), "D": np.zeros((n_act, n_act)).tolist(),
                "inputs": _names("suspension_velocity", n_act), **real}
    raise ValueError(name)


def scenario_dict(ctrl, veh, lift, act, br, fleet, road="A") -> dict:
    vt, n_act, length = vehicle_table(veh)
    d = {"bridge": {"length": 16.0, "n_modes": 2} if br == "one-span" else {"spans": [8.0, 8.0], "n_modes": 3},
         "road": {"smooth": True} if road == "smooth" else {"class": road, "seed": 0},
         "simulation": {"speed": SPEED, "dt": DT, "t_after": 0.0, "lift_off": lift, "x_start": -2.0}}
    if fleet == 1:
        d["vehicle"] = vt
    else:
        d["vehicles"] = [{**vt, "count": fleet, "headway": length + 4.0}]
    d["controller"] = controller_table(ctrl, act, n_act * fleet)
    return d


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def _series(h: dict, q: str) -> list[np.ndarray]:
    pat = re.compile(rf"{q}(_\d+)?$")
    return [np.asarray(v)[0] for k, v in sorted(h.items(), key=lambda kv: kv[0]) if pat.fullmatch(k)]


def bite(res, sc) -> dict:
    """How much the checks bite: wheel-steps without contact, steps with a saturated force."""
    cf = _series(res.histories, "contact_force")
    return {"zero_contact_steps": sum(int(np.sum(f == 0.0)) for f in cf), "saturated_steps": int(np.sum(res.saturated))}


def checks(res, sc) -> tuple[list[str], list[str]]:
    """(the checks done, the failed ones with their numbers)."""
    h, done, failed = res.histories, [], []
    c = sc.controller
    done.append("finite")
    bad = [k for k, v in h.items() if not np.all(np.isfinite(v))]
    if bad:
        failed.append(f"not finite: {', '.join(bad[:3])}")
    done.append("bounded")
    for q, cap in (("body_acceleration", 1e3), ("pitch_acceleration", 1e3), ("suspension_travel", 1.0),
                   ("bridge_midspan_displacement", 1.0)):
        for v in _series(h, q):
            if np.nanmax(np.abs(v)) > cap:
                failed.append(f"|{q}| {np.nanmax(np.abs(v)):.3g} > {cap:g}")
    forces = _series(h, "actuator_force")
    if c.force_limit is not None and c.kind != "passive" and forces:
        done.append("force_limit")
        top = max(float(np.max(np.abs(f))) for f in forces)
        if top > c.force_limit * (1 + 1e-9):
            failed.append(f"|F| {top:.6g} > force_limit {c.force_limit:g}")
    semi = c.kind == "clipped-optimal" or (c.kind in ("skyhook", "groundhook", "hybrid") and c.mode == "semi-active")
    if c.rate_limit is not None and c.kind != "passive" and not semi and forces:  # (a valve limits a damper's
        done.append("rate_limit")  # demand; its force -c v follows the velocity: docs/model.md §22)
        top = max(float(np.max(np.abs(np.diff(f)))) / res.dt for f in forces)
        if top > c.rate_limit * (1 + 1e-6):
            failed.append(f"|dF/dt| {top:.6g} > rate_limit {c.rate_limit:g}")
    if sc.simulation.lift_off:
        done.append("contact>=0")
        cf = _series(h, "contact_force")
        low = min(float(np.min(f)) for f in cf) if cf else 0.0
        if low < -1e-6:
            failed.append(f"contact force {low:.6g} N < 0 with lift-off")
    if semi and forces:
        vel = _series(h, "suspension_velocity")
        if len(vel) == len(forces):
            done.append("Fv<=0")
            worst = 0.0
            for f, v in zip(forces, vel):
                p = f * v
                scale = max(float(np.max(np.abs(f))) * float(np.max(np.abs(v))), 1e-300)
                worst = max(worst, float(np.max(p)) / scale)
            if worst > 1e-9:
                failed.append(f"F v > 0: max F v = {worst:.3g} of max|F| max|v|")
        else:
            failed.append(f"Fv<=0 not checkable: {len(forces)} actuator forces, {len(vel)} suspension velocities")
    return done, failed


_PLANS: dict = {}


def run_one(d):
    """(status, message, seconds, scenario): one combination through the scenario path."""
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = config.from_dict(d)
            ctl = config.build_controller(sc)
            key = repr({k: d[k] for k in ("bridge", "simulation", "vehicle", "vehicles") if k in d})
            if key not in _PLANS:
                _PLANS.clear()  # one plan at a time: the loop is grouped by plan
                _PLANS[key] = config.build_plan(sc)
            plan = _PLANS[key]
            road = config.build_road(sc, plan)
            with np.errstate(over="ignore", invalid="ignore"):
                res = simulate.simulate(plan, road, ctl.feedback(plan), store=True)
    except VbikitError as e:
        return "refused", _one_line(e), time.perf_counter() - t0, None, None
    except Exception:  # noqa: BLE001 - a crash is what the map looks for
        return "crashed", traceback.format_exc(), time.perf_counter() - t0, None, None
    return "ran", "", time.perf_counter() - t0, sc, res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/combinations.csv", help="the CSV of the full matrix")
    ap.add_argument("--only", default="", help="run only combinations whose id contains this substring")
    ap.add_argument("--road", default="C", help="road class (A..H) or 'smooth' (default C: wheels leave the deck)")
    args = ap.parse_args(argv)
    rows, crashes = [], []
    t_all = time.perf_counter()
    # grouped by plan (vehicle, bridge, fleet, lift-off), controllers and actuators innermost
    for veh, br, fleet, lift in itertools.product(VEHICLES, BRIDGES, FLEETS, LIFT_OFF):
        for ctrl, act in itertools.product(CONTROLLERS, ACTUATORS):
            cid = f"{ctrl}|{veh}|lift={'on' if lift else 'off'}|{act}|{br}|fleet={fleet}"
            if args.only and args.only not in cid:
                continue
            d = scenario_dict(ctrl, veh, lift, act, br, fleet, args.road)
            status, msg, sec, sc, res = run_one(d)
            done, failed, bites = [], [], {"zero_contact_steps": "", "saturated_steps": ""}
            if status == "ran":
                try:
                    bites = bite(res, sc)
                    done, failed = checks(res, sc)
                except Exception:  # noqa: BLE001
                    failed = ["check crashed: " + _one_line(Exception(traceback.format_exc(limit=2)))]
            if status == "crashed":
                crashes.append((cid, msg, d))
            rows.append({"controller": ctrl, "vehicle": veh, "lift_off": lift, "actuator": act, "bridge": br,
                         "fleet": fleet, "status": status, "seconds": round(sec, 4),
                         "steps": res.t.size if res is not None else "",
                         "message": msg.strip().splitlines()[-1] if status == "crashed" else msg,
                         "checks": " ".join(done), "failed": "; ".join(failed), **bites})
            print(f"{status:8s} {sec:7.2f} s  {cid}" + (f"  FAILED {'; '.join(failed)}" if failed else ""),
                  file=sys.stderr, flush=True)
    total = time.perf_counter() - t_all
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    report(rows, crashes, total, args.out)


def report(rows, crashes, total, out):
    st = Counter(r["status"] for r in rows)
    nfail = sum(1 for r in rows if r["failed"])
    print(f"{len(rows)} combinations in {total:.0f} s: {st['ran']} ran, {st['refused']} refused, "
          f"{st['crashed']} crashed, {nfail} failed a physics check (full matrix: {out})")
    print("\nran / total by controller x vehicle (each cell: lift-off x actuator x bridge x fleet = 16)")
    cell = defaultdict(lambda: [0, 0])
    for r in rows:
        cell[r["controller"], r["vehicle"]][1] += 1
        cell[r["controller"], r["vehicle"]][0] += r["status"] == "ran"
    w = 16
    print(f"{'':16s}" + "".join(f"{v:>{w}s}" for v in VEHICLES))
    for c in CONTROLLERS:
        if any((c, v) in cell for v in VEHICLES):
            print(f"{c:16s}" + "".join(f"{cell[c, v][0]}/{cell[c, v][1]}".rjust(w) for v in VEHICLES))
    msgs = Counter(r["message"] for r in rows if r["status"] == "refused")
    if msgs:
        print(f"\n{len(msgs)} distinct refusals (combinations refused, message):")
        for m, n in msgs.most_common():
            print(f"  {n:4d}  {m}")
    if crashes:
        print(f"\n{len(crashes)} crashes:")
        for cid, tb, d in crashes:
            print(f"--- {cid}\n{tb.rstrip()}\n    scenario: {d!r}")
    failed = [r for r in rows if r["failed"]]
    if failed:
        print(f"\n{len(failed)} failed checks:")
        for r in failed:
            print(f"  {r['controller']}|{r['vehicle']}|lift={r['lift_off']}|{r['actuator']}|{r['bridge']}|"
                  f"fleet={r['fleet']}: {r['failed']}")
    ran = [r for r in rows if r["status"] == "ran"]
    air = sum(1 for r in ran if r["lift_off"] and r["zero_contact_steps"])
    sat = sum(1 for r in ran if r["saturated_steps"])
    print(f"\nthe checks bite: {air} of {sum(1 for r in ran if r['lift_off'])} lift-off runs have a wheel off the deck, "
          f"{sat} of {sum(1 for r in ran if 'force_limit' in r['checks'])} force-limited runs saturate")
    times = sorted((r["seconds"], r["controller"], r["vehicle"]) for r in rows)
    print(f"\ntime per combination: median {np.median([t[0] for t in times]):.2f} s, slowest "
          + ", ".join(f"{t:.1f} s ({c}, {v})" for t, c, v in times[-3:]))


if __name__ == "__main__":
    main()
