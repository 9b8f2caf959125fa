"""The ``vbikit`` command.

Every error caused by the input (bad value, unknown key, missing file,
unsolvable Riccati equation) is printed as one line on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .errors import ConfigError, VbikitError

__all__ = ["main"]


def _err(msg: str) -> None:
    print(f"vbikit: error: {msg}", file=sys.stderr)


def _scenario(args):
    from . import config

    s = config.load(getattr(args, "config", None))
    over = {}
    for attr, key in [("speed", "simulation.speed"), ("dt", "simulation.dt"), ("seed", "road.seed"),
                      ("road_class", "road.class"), ("road_file", "road.file"), ("modes", "bridge.n_modes"),
                      ("method", "bridge.method"), ("controller", "controller.kind"),
                      ("weights", "controller.weights"), ("reading", "controller.reading"),
                      ("design", "controller.design"), ("schedule", "controller.schedule"),
                      ("force_limit", "controller.force_limit"), ("r", "controller.r")]:
        v = getattr(args, attr, None)
        if v is not None:
            over[key] = list(v) if isinstance(v, (list, tuple)) else v
    if over.get("road.file") is not None:
        over["road.file"] = str(Path(over["road.file"]).resolve())
    return config.with_values(s, over) if over else s


# ------------------------------------------------------------------ modes

def cmd_modes(args) -> int:
    from . import bridge
    from .report import plot_modes

    s = _scenario(args)
    md = bridge.modes(s.bridge.beam(), s.bridge.n_modes, method=s.bridge.method)
    if args.plot:
        plot_modes([md], args.plot, labels=[f"{s.bridge.supports} supports ({md.method})"])
    if args.json:
        print(json.dumps({"method": md.method, "frequencies_hz": [float(f) for f in md.freq_hz],
                          "omega_rad_s": [float(w) for w in md.omega], "rigid": [bool(r) for r in md.rigid]}))
        return 0
    print(f"Bridge modes ({md.method} method, supports '{s.bridge.supports}', L = {s.bridge.length:g} m)")
    print(f"{'mode':>4}  {'f (Hz)':>12}  {'omega (rad/s)':>14}")
    for i, (f, w, rg) in enumerate(zip(md.freq_hz, md.omega, md.rigid)):
        print(f"{i + 1:>4}  {f:12.5f}  {w:14.5f}{'  rigid-body' if rg else ''}")
    if args.plot:
        print(f"plot written to {args.plot}")
    return 0


# ------------------------------------------------------------------ road

def cmd_road(args) -> int:
    from scipy import signal

    from . import road as road_mod
    from .report import plot_road

    s = _scenario(args)
    length = args.length if args.length is not None else s.bridge.length
    if not (length > 0):
        raise VbikitError(f"--length = {length!r} must be > 0 m")
    dx = 0.05
    m = int(round(length / dx)) + 1
    prof = s.road.profile(base=Path(s.base_dir) if s.base_dir else None)
    if prof is None:
        raise VbikitError("road.smooth = true: there is no profile to show")
    x0 = 0.0 if s.road.file is None else prof.x_min
    if s.road.file is not None:
        m = min(m, int((prof.x_max - x0) / dx) + 1)
    r, _ = prof.on_grid(x0, dx, m)
    r = r[0]
    x = x0 + dx * np.arange(m)
    rms = float(np.sqrt(np.mean(r**2)))
    if args.out:
        road_mod.write_profile_csv(args.out, x, r)
    if args.plot:
        n, p = signal.welch(r, fs=1.0 / dx, nperseg=min(m, 1024))
        n_iso = np.geomspace(s.road.n_min, s.road.n_max, 50)
        plot_road(x, r, n, p, n_iso, road_mod.iso_psd(n_iso, s.road.road_class), args.plot,
                  title=f"ISO 8608 class {s.road.road_class}, seed {s.road.seed}" if s.road.file is None else s.road.file)
    if args.json:
        print(json.dumps({"class": s.road.road_class, "seed": s.road.seed, "length_m": float(x[-1] - x[0]),
                          "rms_m": rms, "n_samples": m}))
        return 0
    src = f"measured profile {s.road.file}" if s.road.file else f"ISO 8608 class {s.road.road_class}, seed {s.road.seed}"
    print(f"Road: {src}; {x[-1] - x[0]:g} m sampled every {dx:g} m; RMS elevation {rms * 1e3:.3f} mm")
    for what, p in (("profile", args.out), ("plot", args.plot)):
        if p:
            print(f"{what} written to {p}")
    return 0


# ------------------------------------------------------------------ simulate

def run_case(s, store=True):
    """Simulate one scenario: returns (plan, results, controller)."""
    from . import config, simulate

    plan = config.build_plan(s)
    road = config.build_road(s, plan)
    ctl = config.build_controller(s)
    res = simulate.simulate(plan, road, ctl.feedback(plan), store=store)
    return plan, res, ctl


def _print_summary(summ: dict, title: str) -> None:
    from .report import LABELS

    print(title)
    print(f"RMS and peak over the {summ['window']} window")
    print(f"  {'output':<36} {'RMS':>13} {'peak':>13}  unit")
    for k in summ["rms"]:
        if k == "suspension_velocity":
            continue
        lab, unit = LABELS.get(k, (k, "m"))
        print(f"  {lab:<36} {summ['rms'][k]:13.5g} {summ['peak'][k]:13.5g}  {unit.replace('$^2$', '^2')}")
    if "weighted_body_acceleration_rms" in summ:
        print(f"  {'ISO 2631-1 W_k body acceleration':<36} {summ['weighted_body_acceleration_rms']:13.5g} {'':>13}  m/s^2")
    if "actuator_power_mean" in summ:
        print(f"  {'mean actuator power (|P|)':<36} {summ['actuator_power_mean']:13.5g} {summ['actuator_power_mean_abs']:13.5g}  W")
    if summ.get("saturated_steps"):
        print(f"  actuator saturated at {summ['saturated_steps']} steps")


def _contact_warning(summ: dict) -> None:
    c = summ.get("contact")
    if c and c["tensile"]:
        print(f"vbikit: warning: the total contact force turns tensile on {100 * c['tensile_share']:.2f}% of the "
              f"crossing (minimum {c['minimum_contact_force']:.4g} N): the wheel would leave the deck, which this "
              "linear model cannot represent; treat these results as physically invalid", file=sys.stderr)


def _write_histories(path: Path, res) -> None:
    from .report import atomic_write_text

    names = [n for n in res.names if n in res.histories]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t_s", "x_c_m", "on_bridge"] + names)
    cols = [res.histories[n][0] for n in names]
    for k in range(res.t.size):
        w.writerow([f"{res.t[k]:.6g}", f"{res.x_c[k]:.6g}", int(res.on_bridge[k])] + [f"{c[k]:.9g}" for c in cols])
    atomic_write_text(path, buf.getvalue())


def cmd_simulate(args) -> int:
    from . import metrics
    from .report import plot_responses, write_json

    s = _scenario(args)
    plan, res, ctl = run_case(s)
    summ = metrics.summary(res)
    summ["record"] = {"rms": metrics.summary(res, window="record")["rms"]}
    summ["controller"] = ctl.describe()
    summ["settings"] = {"speed_m_s": s.simulation.speed, "dt_s": plan.dt, "road_class": s.road.road_class,
                        "road_seed": s.road.seed, "road_file": s.road.file, "n_modes": s.bridge.n_modes,
                        "gravity": s.simulation.gravity}
    _contact_warning(summ)
    if args.out:
        out = Path(args.out)
        write_json(out / "summary.json", summ)
        _write_histories(out / "histories.csv", res)
    if args.plot:
        pdir = Path(args.out) if args.out else Path(".")
        for name in ("tire_force", "body_acceleration", "suspension_travel", "bridge_contact_displacement",
                     "bridge_midspan_displacement"):
            if name in res.histories:
                plot_responses({ctl.describe(): (res.t, res.histories[name][0], res.dt)}, name,
                               pdir / f"{name}.png")
    if args.json:
        print(json.dumps(summ))
        return 0
    _print_summary(summ, f"Crossing at {s.simulation.speed:g} m/s, {ctl.describe()}, dt = {plan.dt:g} s")
    if args.out:
        print(f"summary and time histories written to {args.out}")
    return 0


# ------------------------------------------------------------------ parser

def _common(p, road=False, sim=False, ctrl=False):
    p.add_argument("--config", metavar="FILE", help="TOML scenario (defaults: the paper's case)")
    if road:
        p.add_argument("--class", dest="road_class", metavar="C", help="ISO 8608 road class A..H")
        p.add_argument("--seed", type=int, help="road seed")
    if sim:
        p.add_argument("--speed", type=float, metavar="V", help="vehicle speed, m/s")
        p.add_argument("--road-class", dest="road_class", metavar="C", help="ISO 8608 road class A..H")
        p.add_argument("--road-file", metavar="CSV", help="measured profile (columns x_m, elevation_m)")
        p.add_argument("--seed", type=int, help="road seed")
        p.add_argument("--dt", type=float, help="time step, s")
    if ctrl:
        p.add_argument("--controller", choices=["passive", "lqr"])
        p.add_argument("--weights", type=float, nargs=3, metavar=("T1", "T2", "T3"))
        p.add_argument("--reading", choices=["road-aware", "road-blind"])
        p.add_argument("--design", choices=["coupled", "vehicle"])
        p.add_argument("--schedule", choices=["frozen", "constant"])
        p.add_argument("--force-limit", dest="force_limit", type=float, metavar="N")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vbikit", description="Vehicle-bridge interaction with active ISD suspensions.")
    ap.add_argument("--version", action="version", version=f"vbikit {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("modes", help="bridge natural frequencies and mode shapes")
    _common(p)
    p.add_argument("--modes", type=int, metavar="N", help="number of modes")
    p.add_argument("--method", choices=["exact", "fem"])
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE.png")
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("road", help="ISO 8608 road profile, its RMS and PSD")
    _common(p, road=True)
    p.add_argument("--length", type=float, metavar="M", help="profile length, m (default: span)")
    p.add_argument("--out", metavar="FILE.csv")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE.png")
    p.set_defaults(func=cmd_road)

    p = sub.add_parser("simulate", help="one crossing: RMS and peaks of every output")
    _common(p, sim=True, ctrl=True)
    p.add_argument("--out", metavar="DIR", help="write summary.json and histories.csv")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", action="store_true", help="write time/frequency-domain figures (to --out or .)")
    p.set_defaults(func=cmd_simulate)

    for extra in _EXTRA:
        extra(sub)
    return ap


_EXTRA = []  # sub-command registrars added by later features


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except VbikitError as e:
        _err(str(e))
        return 2
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
