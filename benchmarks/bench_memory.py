"""Peak memory of whole processes beside the memory guard's estimate (issue 22, item 2).

Each case runs as its own process (``python -m vbikit ...``); its peak resident memory is that
process's ``VmHWM`` (``/proc/self/status``), so it counts everything: the interpreter, numpy,
scipy, numba and the compiled kernels (``study.PROCESS_BYTES``) and the arrays. The estimate is what
``study.check_memory`` compares with the memory available: the arrays of ``cli.simulate_memory`` (one
crossing) or of ``study.crossing_memory`` for a study's chunk, plus ``PROCESS_BYTES``.

Cases: one crossing of a 100 m bridge with 20 modes, default outputs (target <= 300 MB), with
``--envelope 41`` and ``--envelope 101`` (target <= 500 MB), ``vbikit modes`` of that bridge, and a
study of 1,000 crossings (1,000 road seeds of the paper's case, serial). The estimate should be
within +-30 % of the peak. MB = 10^6 bytes.

Run:  .venv/bin/python benchmarks/bench_memory.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vbikit import config, metrics, study
from vbikit.cli import _with_sections, simulate_memory

BRIDGE = "[bridge]\nlength = 100.0\nn_modes = 20\n"


#: ``python -m vbikit ...`` writing its own peak resident memory (``VmHWM``, kB) to the file named by its
#: first argument (a child's ``ru_maxrss`` starts from this process's resident memory at the fork).
CHILD = """
import runpy, sys
out = sys.argv.pop(1)
try:
    runpy.run_module("vbikit", run_name="__main__", alter_sys=True)
finally:
    with open("/proc/self/status") as f, open(out, "w") as o:
        o.write(next(line for line in f if line.startswith("VmHWM")).split()[1])
"""


def peak_rss(argv) -> tuple[float, float]:
    """Peak RSS (bytes) and wall time (s) of ``python -m vbikit argv`` in a process of its own."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "peak.txt"
        r = subprocess.run([sys.executable, "-c", CHILD, str(out)] + [str(a) for a in argv],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if r.returncode != 0:
            raise SystemExit(f"vbikit {' '.join(map(str, argv))} failed")
        return float(out.read_text()) * 1024.0, time.perf_counter() - t0


def row(label: str, peak: float, wall: float, est: float | None, target: float | None) -> None:
    e = f"{est / 1e6:8.0f} MB {100 * (est / peak - 1):+5.0f} %" if est is not None else f"{'-':>19s}"
    t = f"<= {target:.0f} MB {'met' if peak <= target * 1e6 else 'NOT met'}" if target else ""
    print(f"  {label:56s} {peak / 1e6:8.0f} MB {e}   {wall:6.1f} s   {t}", flush=True)


def main() -> None:
    print(f"peak RSS of whole processes beside the memory guard's estimate ({os.cpu_count()} CPUs)")
    print(f"  {'case':56s} {'peak RSS':>11s} {'estimate, vs peak':>19s}   {'wall':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cfg = tmp / "bridge.toml"
        cfg.write_text(BRIDGE)
        peak_rss(["simulate", "--config", cfg, "--json", "--envelope", "3"])  # kernels compiled, if not yet
        s = config.load(cfg)
        for n, target in ((0, 300.0), (41, None), (101, 500.0)):
            sk = _with_sections(s, metrics.envelope_sections(s.bridge.length, n), n) if n else s
            est = simulate_memory(sk).bytes + study.PROCESS_BYTES
            peak, wall = peak_rss(["simulate", "--config", cfg, "--json"] + (["--envelope", n] if n else []))
            row(f"simulate, 100 m, 20 modes{f', --envelope {n}' if n else ''}", peak, wall, est, target)
        peak, wall = peak_rss(["modes", "--config", cfg])
        row("modes, 100 m, 20 modes", peak, wall, None, None)
        for label, text in (("study, 1000 crossings, paper's case", "[study]\nseeds = 1000\n"),
                            ("study, 1000 crossings, 100 m, 20 modes", "[study]\nseeds = 1000\n" + BRIDGE)):
            f = tmp / "study.toml"
            f.write_text(text)
            st = study.loads_study(text)
            est = study.crossing_memory(st.points[0].scenario, st.chunk_seeds, 1).bytes + study.PROCESS_BYTES
            peak, wall = peak_rss(["study", f, "--out", tmp / f"o{len(text)}", "--quiet"])
            row(f"{label} (chunks of {st.chunk_seeds})", peak, wall, est, None)


if __name__ == "__main__":
    main()
