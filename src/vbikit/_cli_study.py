"""The ``vbikit study`` command (folded into ``cli.py`` through ``add_study_parser``).

    vbikit study STUDY.toml --out DIR [--workers N | --scheduler ADDRESS] [--plot METRIC[:AXIS] ...]

Runs (or resumes) a parameter study (see :mod:`vbikit.study` for the file
format) and writes ``results.csv``, ``summary.csv`` and one PNG per
``--plot``: the metric's mean over the seeds against an axis, one line per
combination of the other axes' values, with a band of +/- one standard
deviation over the seeds.
"""

from __future__ import annotations

import difflib
import math
import sys
import time
from pathlib import Path

import numpy as np

from .errors import VbikitError

__all__ = ["add_study_parser", "cmd_study", "plot_metric", "StudyProgress"]


class StudyProgress:
    """Progress bar on a terminal (cases done, rate, time left), plain lines otherwise."""

    def __init__(self, stream=None, every_s: float = 10.0):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s = every_s
        self._last = -math.inf
        self._first = True

    def __call__(self, st: dict) -> None:
        done, total = st["done"], st["total"]
        rate = st["rate"]
        msg = f"{done}/{total} cases"
        if st["skipped"] and self._first:
            msg += f" ({st['skipped']} already done, skipped)"
        if rate:
            msg += f"  {rate:.1f} cases/s  elapsed {_hms(st['elapsed'])}  left {_hms(st['remaining'])}"
        self._first = False
        if self.tty:
            w = 24
            fill = int(w * done / total) if total else w
            print(f"\r[{'#' * fill}{'.' * (w - fill)}] {msg}\033[K", end="", file=self.stream, flush=True)
            if done == total:
                print(file=self.stream, flush=True)
            return
        now = time.monotonic()
        if done == total or now - self._last >= self.every_s:
            self._last = now
            print(msg, file=self.stream, flush=True)


def _hms(s) -> str:
    if s is None or not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


# ------------------------------------------------------------------ plots

def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _metric_label(metric: str) -> str:
    from .report import LABELS

    for prefix, what in (("rms_", "RMS"), ("peak_", "peak")):
        if metric.startswith(prefix) and metric[len(prefix):] in LABELS:
            lab, unit = LABELS[metric[len(prefix):]]
            return f"{what} {lab[0].lower()}{lab[1:]} ({unit})"
    return {
        "wk_body_acceleration_rms": "ISO 2631-1 $W_k$ body acceleration RMS (m/s$^2$)",
        "tensile_share": "share of the crossing with tensile contact force",
        "min_contact_force": "minimum contact force (N)",
        "actuator_power_mean_abs": "mean |actuator power| (W)",
        "saturated_steps": "actuator saturated steps",
    }.get(metric, metric)


def resolve_plot(spec: str, study, metrics) -> tuple[str, str | None]:
    """``METRIC[:AXIS]`` -> (metric, axis); errors name the valid choices."""
    metric, _, axis = spec.partition(":")
    if metric not in metrics:
        near = difflib.get_close_matches(metric, list(metrics), n=1, cutoff=0.0)
        raise VbikitError(f"--plot {spec}: unknown metric {metric!r}{f' (did you mean {near[0]!r}?)' if near else ''}; "
                          f"metrics: {', '.join(metrics)}")
    if axis:
        if axis not in study.keys:
            raise VbikitError(f"--plot {spec}: {axis!r} is not an axis of the study; axes: "
                              f"{', '.join(study.keys) or '(none)'}")
        return metric, axis
    if not study.keys:
        return metric, None
    numeric = [k for k, v in study.axes if all(_is_number(x) for x in v)]
    return metric, (numeric[0] if numeric else study.keys[0])


def plot_metric(study, summary, metric: str, axis: str | None, path) -> None:
    """Mean over seeds of ``metric`` against ``axis`` (+/- one std band), one line per other-axes combination.

    ``summary`` is the :class:`study.Table` of ``summary.csv``. A numeric axis
    is plotted on a linear scale, any other axis as categories.
    """
    from .report import atomic_savefig, plt

    mean = summary.values(f"{metric}_mean")
    std = summary.values(f"{metric}_std")
    pidx = [int(p) for p in summary.column("point")]
    pts = [study.points[i] for i in pidx]
    fig, ax = plt.subplots(figsize=(6.8, 4.2))
    if axis is None:
        ax.errorbar([0], mean, yerr=np.nan_to_num(std), fmt="o", capsize=4)
        ax.set_xticks([0], ["base scenario"])
    else:
        xs = dict(study.axes)[axis]
        numeric = all(_is_number(x) for x in xs)
        others = [k for k in study.keys if k != axis]
        groups: dict = {}
        for j, p in enumerate(pts):
            vals = dict(p.values)
            g = tuple((k, vals[k]) for k in others)
            groups.setdefault(g, []).append((xs.index(vals[axis]), j))
        ng = len(groups)
        for gi, (g, members) in enumerate(groups.items()):
            members.sort()
            m = mean[[j for _, j in members]]
            s = std[[j for _, j in members]]
            label = ", ".join(f"{k} = {v}" for k, v in g) or None
            if numeric:  # a line and a +/- std band
                pos = np.array([float(xs[i]) for i, _ in members])
                line, = ax.plot(pos, m, marker="o", ms=4, lw=1.5, label=label)
                if np.any(np.isfinite(s)):
                    ax.fill_between(pos, m - s, m + s, color=line.get_color(), alpha=0.2, lw=0)
            else:  # categories: markers with +/- std bars, groups side by side
                pos = np.array([float(i) for i, _ in members]) + (gi - (ng - 1) / 2) * min(0.6 / ng, 0.15)
                ax.errorbar(pos, m, yerr=np.nan_to_num(s), fmt="o", ms=5, capsize=4, label=label)
        if not numeric:
            ax.set_xticks(range(len(xs)), [str(x) for x in xs])
            ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_xlabel(axis)
        if others:
            ax.legend(fontsize=8)
    ax.set_ylabel(_metric_label(metric))
    ax.grid(True, alpha=0.3)
    ax.set_title(f"mean and +/- 1 std over {study.seeds} road seed{'s' if study.seeds != 1 else ''}", fontsize=9)
    fig.tight_layout()
    atomic_savefig(fig, path)


# ------------------------------------------------------------------ command

def cmd_study(args) -> int:
    from . import study as st_mod

    st = st_mod.load_study(args.study)
    out = Path(args.out)
    if args.workers is not None and args.workers < 1:
        raise VbikitError(f"--workers {args.workers}: must be >= 1 (leave it out to run serially)")
    mode = (f"{args.workers} Dask workers" if args.workers else
            f"the Dask cluster at {args.scheduler}" if args.scheduler else "serially")
    print(f"study {args.study}: {len(st.points)} point{'s' if len(st.points) != 1 else ''} x {st.seeds} "
          f"seed{'s' if st.seeds != 1 else ''} = {st.n_cases} cases, {len(st.chunks())} chunks, {mode}",
          file=sys.stderr, flush=True)
    for spec in args.plot or []:  # the axis part can be checked before anything runs
        axis = spec.partition(":")[2]
        if axis and axis not in st.keys:
            raise VbikitError(f"--plot {spec}: {axis!r} is not an axis of the study; axes: "
                              f"{', '.join(st.keys) or '(none)'}")
    try:
        run = st_mod.run_study(st, out, workers=args.workers, scheduler=args.scheduler,
                               progress=None if args.quiet else StudyProgress())
    except KeyboardInterrupt:
        print(f"\nvbikit: interrupted; finished chunks are kept in {out / 'chunks'}. "
              f"Re-run the same command to continue.", file=sys.stderr)
        return 130
    if not run.complete:  # pragma: no cover - only with max_chunks
        print(f"study incomplete: {run.ran} chunks run; re-run to continue", file=sys.stderr)
        return 1
    summary = st_mod.read_table(run.summary_path)
    lead = len(st.keys) + 2
    metrics = [c[:-5] for c in summary.header[lead:] if c.endswith("_mean")]
    plots = []
    for spec in args.plot or []:
        metric, axis = resolve_plot(spec, st, metrics)
        name = f"{metric}_vs_{axis}.png" if axis else f"{metric}.png"
        plot_metric(st, summary, metric, axis, out / name)
        plots.append(out / name)
    _print_table(st, summary)
    print(f"{st.n_cases} cases ({run.cases_run} computed now, {st.n_cases - run.cases_run} found done) in "
          f"{run.elapsed:.1f} s; results in {run.results_path} and {run.summary_path}")
    for p in plots:
        print(f"plot written to {p}")
    return 0


_HEADLINE = ("wk_body_acceleration_rms", "rms_body_acceleration", "rms_tire_force", "rms_bridge_midspan_displacement")


def _print_table(st, summary, max_rows: int = 40) -> None:
    if len(summary.rows) > max_rows:
        return
    cols = [m for m in _HEADLINE if f"{m}_mean" in summary.header]
    short = {"wk_body_acceleration_rms": "W_k body acc (m/s^2)", "rms_body_acceleration": "RMS body acc (m/s^2)",
             "rms_tire_force": "RMS tire force (N)", "rms_bridge_midspan_displacement": "RMS midspan (m)"}
    keys = list(st.keys)
    widths = [max(len(k), max((len(v) for v in summary.column(k)), default=0)) for k in keys]
    head = "  ".join(f"{k:>{w}}" for k, w in zip(keys, widths))
    print(f"mean +/- std over {st.seeds} seed{'s' if st.seeds != 1 else ''} (on-bridge window)")
    print(("  " + head + "  " if keys else "  ") + "  ".join(f"{short[c]:>24}" for c in cols))
    for r in range(len(summary.rows)):
        left = "  ".join(f"{summary.rows[r][summary.header.index(k)]:>{w}}" for k, w in zip(keys, widths))
        cells = []
        for c in cols:
            m = float(summary.rows[r][summary.header.index(f"{c}_mean")])
            s = float(summary.rows[r][summary.header.index(f"{c}_std")])
            cells.append(f"{m:.4g} +/- {s:.2g}" if math.isfinite(s) else f"{m:.4g}")
        print(("  " + left + "  " if keys else "  ") + "  ".join(f"{c:>24}" for c in cells))


def add_study_parser(sub) -> None:
    """Register ``vbikit study`` on the CLI's sub-parsers."""
    p = sub.add_parser(
        "study", help="parameter sweep x Monte Carlo road seeds, serial or on Dask; resumable",
        description="Run a parameter study: a scenario file with a [study] table (seeds, seed, chunk, and "
                    "[study.axes] \"dotted.key\" = [values], a cartesian product). Finished chunks are kept in "
                    "DIR/chunks; re-running the same command resumes. Writes DIR/results.csv (one row per case) "
                    "and DIR/summary.csv (mean and std over seeds per point).")
    p.add_argument("study", metavar="STUDY.toml", help="study file")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (resumes a study already there)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N", help="run on N local Dask worker processes "
                   "(needs: pip install 'vbikit[dask]')")
    g.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--plot", nargs="+", metavar="METRIC[:AXIS]",
                   help="plot a metric (a results.csv column, e.g. wk_body_acceleration_rms) against an axis "
                        "(default: the first numeric one), one line per value of the other axes, band = +/- std")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_study)
