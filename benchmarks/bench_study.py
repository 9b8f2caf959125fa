"""Parameter-study throughput: 1,000 passive crossings (10 speeds x 100 road seeds)
of the paper's case (5 modes, 1000 harmonics, dt = 5e-4 s, t_after = 1 s),
serially and on 2 Dask worker processes; checks the results are identical.

Times are wall-clock for the whole ``run_study`` call: model set-up, the
crossings, W_k filtering and writing the CSV files. "2 workers" starts its own
LocalCluster (start-up included); "2 workers, warm" runs on a cluster started
beforehand (``study.local_cluster``, passed by ``scheduler=`` address) after one
warm-up study, which is the throughput a long study sees.

Run:  .venv/bin/python benchmarks/bench_study.py [--seeds N] [--speeds N]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from vbikit import config, study


def timed(label: str, fn):
    t0 = time.perf_counter()
    run = fn()
    t = time.perf_counter() - t0
    print(f"  {label:28s} {t:8.2f} s   {run.cases_run / t:8.1f} crossings/s", flush=True)
    return t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--speeds", type=int, default=10)
    args = ap.parse_args()

    speeds = [float(v) for v in np.linspace(10.0, 30.0, args.speeds)]
    st = study.Study(base=config.Scenario(), axes=(("simulation.speed", speeds),), seeds=args.seeds, seed=0)
    print(f"vbikit study: {st.n_cases} passive crossings ({args.speeds} speeds {speeds[0]:g}..{speeds[-1]:g} m/s "
          f"x {args.seeds} seeds), {os.cpu_count()} CPUs")
    study.run_cases(config.with_values(st.base, {"road.n_harmonics": 10, "simulation.t_after": 0.0}), [1])  # JIT warm-up
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t1 = timed("serial", lambda: study.run_study(st, tmp / "serial"))
        t2 = timed("2 workers (cold cluster)", lambda: study.run_study(st, tmp / "w2", workers=2))
        with study.local_cluster(2) as cluster:
            addr = cluster.scheduler_address
            study.run_study(st, tmp / "warm-up", scheduler=addr)  # workers import vbikit, touch their memory
            t3 = timed("2 workers (warm cluster)", lambda: study.run_study(st, tmp / "w2warm", scheduler=addr))
        same = all((tmp / d / "results.csv").read_bytes() == (tmp / "serial" / "results.csv").read_bytes()
                   for d in ("w2", "w2warm"))
        print(f"  speed-up with 2 workers: {t1 / t2:.2f}x (cold), {t1 / t3:.2f}x (warm); "
              f"results.csv identical: {same}")
        t0 = time.perf_counter()
        study.run_study(st, tmp / "serial")
        print(f"  {'re-run of the finished study':28s} {time.perf_counter() - t0:8.2f} s   (all chunks skipped)")
        if not same:
            raise SystemExit("results differ between serial and parallel runs")


if __name__ == "__main__":
    main()
