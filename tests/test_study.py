"""Parameter studies (vbikit.study, `vbikit study`): reproducibility across schedules, resumption,
validation before anything runs, common random numbers, and the metrics of each case.

The study used throughout: 2 speeds x 2 controller kinds x 3 road seeds of the
paper's case with 200 harmonics and 0.2 s of free vibration (12 crossings).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from strict_json import strict_load_all

from vbikit import cli, config, metrics, simulate, study
from vbikit.cli import StudyProgress, add_study_parser
from vbikit.report import plot_metric
from vbikit.errors import ConfigError, VbikitError

STUDY_TOML = """
[study]
seeds = 3
seed = 7
[study.axes]
"simulation.speed" = [15, 25]
"controller.kind" = ["passive", "lqr"]
[road]
n_harmonics = 200
[simulation]
t_after = 0.2
[vehicle]
b_s = 300
"""


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def chunk_files(out: Path) -> list[str]:
    d = out / "chunks"
    return sorted(p.name for p in d.glob("*.csv")) if d.is_dir() else []


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    return write(tmp_path_factory.mktemp("def") / "study.toml", STUDY_TOML)


@pytest.fixture(scope="module")
def serial(study_file, tmp_path_factory):
    """The reference: the study run serially, uninterrupted."""
    out = tmp_path_factory.mktemp("serial") / "out"
    st = study.load_study(study_file)
    run = study.run_study(st, out)
    assert run.complete and run.ran == 4 and run.skipped == 0 and run.cases_run == 12
    return st, out


def run_cli(argv):
    """`vbikit ...` (the study command is registered in cli.py)."""
    assert add_study_parser in cli._EXTRA
    return cli.main(argv)


# ---------------------------------------------------------------- definition

def test_study_file_defines_points_in_cartesian_order(study_file):
    st = study.load_study(study_file)
    assert st.keys == ("simulation.speed", "controller.kind")
    assert [dict(p.values) for p in st.points] == [
        {"simulation.speed": 15, "controller.kind": "passive"}, {"simulation.speed": 15, "controller.kind": "lqr"},
        {"simulation.speed": 25, "controller.kind": "passive"}, {"simulation.speed": 25, "controller.kind": "lqr"}]
    for p in st.points:
        s = p.scenario
        assert s.simulation.speed == dict(p.values)["simulation.speed"]
        assert s.controller.kind == dict(p.values)["controller.kind"]
        assert s.vehicle.value("b_s") == 300.0 and s.road.n_harmonics == 200  # the base scenario
    assert st.n_cases == 12 and [c.size for c in st.chunks()] == [3, 3, 3, 3]
    # the copy written into the output folder reads back to the same definition
    assert study.loads_study(st.to_toml()).digest() == st.digest()


def test_road_seeds_are_spawned_from_the_master_seed_and_prefix_stable():
    seeds = study.road_seeds(7, 10)
    children = np.random.SeedSequence(7).spawn(10)
    assert seeds == tuple(int(c.generate_state(1, dtype=np.uint64)[0]) >> 1 for c in children)
    assert study.road_seeds(7, 4) == seeds[:4]  # more seeds extend a study, they do not reshuffle it
    assert len(set(seeds)) == 10 and all(0 <= s < 2**63 for s in seeds)
    assert study.road_seeds(8, 4) != seeds[:4]


def test_chunk_option_splits_a_point_into_seed_blocks():
    st = study.Study(config.Scenario(), axes=(("simulation.speed", [10, 20]),), seeds=5, chunk=2)
    assert [(c.point, c.lo, c.hi) for c in st.chunks()] == [(0, 0, 2), (0, 2, 4), (0, 4, 5),
                                                            (1, 0, 2), (1, 2, 4), (1, 4, 5)]
    # chunk = seeds is the default and the same study
    a = study.Study(config.Scenario(), seeds=3, chunk=3)
    assert a.digest() == study.Study(config.Scenario(), seeds=3).digest()


@pytest.mark.parametrize("axes, key", [
    ('"vehicle.m_z" = [1000, 1200]', "m_z"),
    ('"vehicel.m_s" = [1000]', "vehicel"),
    ('"simulation.sped" = [10]', "sped"),
    ('"bridge.left.k_x" = [1e9]', "k_x"),
    ('"simulation" = [1]', "simulation"),
    ('"road.seed" = [1, 2]', "road.seed"),
    ('"simulation.speed" = [-1, 10]', "simulation.speed"),
    ('"vehicle.m_s" = [1460, 0]', "m_s"),
    ('"road.class" = ["C", "Z"]', "road.class"),
    ('"controller.kind" = ["passive", "pid"]', "controller.kind"),
    ('"simulation.speed" = []', "simulation.speed"),
    ('"simulation.speed" = [10, 10]', "simulation.speed"),
])
def test_bad_axis_fails_before_any_case_runs_naming_the_key(tmp_path, capsys, axes, key):
    f = write(tmp_path / "bad.toml", f"[study]\nseeds = 2\n[study.axes]\n{axes}\n")
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        study.load_study(f)
    out = tmp_path / "out"
    assert run_cli(["study", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vbikit: error:") and key in err[0]
    assert not out.exists()  # nothing written, no chunk ran


def test_bad_study_table_is_rejected(tmp_path):
    with pytest.raises(ConfigError, match="seeds"):
        study.loads_study("[study]\nseeds = 0\n")
    with pytest.raises(ConfigError, match="did you mean 'seeds'"):
        study.loads_study("[study]\nsedes = 3\n")
    with pytest.raises(ConfigError, match=r"no \[study\] table"):
        study.loads_study("[vehicle]\nb_s = 300\n")
    with pytest.raises(ConfigError, match="single deterministic road"):
        study.loads_study("[study]\nseeds = 3\n[road]\nsmooth = true\n")


def test_model_check_fails_before_any_case_runs(tmp_path):
    """A time step too coarse at one point is found by the pre-flight check, not by a chunk."""
    f = write(tmp_path / "dt.toml", """
        [simulation]
        strict_dt = true
        [study]
        [study.axes]
        "simulation.speed" = [15, 25]
        "simulation.dt" = [5e-4, 0.02]
        """)
    st = study.load_study(f)  # every value is valid on its own
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=r"point 1 .*simulation\.dt = 0\.02.* coarser than the accuracy rule"):
        study.run_study(st, out)
    assert not out.exists()


# ---------------------------------------------------------------- reproducibility

def test_workers_give_bit_identical_results(serial, tmp_path):
    pytest.importorskip("distributed", reason="workers > 1 run on Dask: pip install 'vbikit[dask]'")
    st, ref = serial
    out = tmp_path / "w2"
    run = study.run_study(st, out, workers=2)
    assert run.complete and run.ran == 4
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    assert (out / "summary.csv").read_bytes() == (ref / "summary.csv").read_bytes()


def test_interrupted_parallel_run_resumed_serially_is_identical(serial, tmp_path):
    pytest.importorskip("distributed", reason="workers > 1 run on Dask: pip install 'vbikit[dask]'")
    st, ref = serial
    out = tmp_path / "resumed"
    first = study.run_study(st, out, workers=2, max_chunks=2)
    assert not first.complete and first.ran == 2 and len(chunk_files(out)) == 2
    assert not (out / "results.csv").exists()
    kept = {n: (out / "chunks" / n).stat().st_mtime_ns for n in chunk_files(out)}
    states = []
    second = study.run_study(st, out, progress=states.append)
    assert second.complete and second.ran == 2 and second.skipped == 2 and second.cases_run == 6
    assert states[0]["skipped"] == 6 and states[-1]["done"] == 12
    assert {n: (out / "chunks" / n).stat().st_mtime_ns for n in kept} == kept  # finished chunks not rerun
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    # a deleted chunk is the only one recomputed
    victim = out / "chunks" / chunk_files(out)[2]
    victim.unlink()
    third = study.run_study(st, out)
    assert third.ran == 1 and third.skipped == 3 and victim.is_file()
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()


def test_killed_run_loses_only_the_chunk_in_flight(serial, study_file, tmp_path):
    """SIGKILL the CLI while it runs; the rerun completes the same results."""
    st, ref = serial
    out = tmp_path / "killed"
    code = "import sys; from vbikit import cli; sys.exit(cli.main(sys.argv[1:]))"
    argv = [sys.executable, "-c", code, "study", str(study_file), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not chunk_files(out) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = chunk_files(out)
    assert done, "the run was killed before its first chunk"
    run = subprocess.run(argv[:-1], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert f"{12 - 3 * len(done)} computed now" in run.stdout
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    assert not list((out / "chunks").glob(".*.tmp"))


def test_point_results_do_not_depend_on_the_other_points(serial, tmp_path):
    st, ref = serial
    other = study.Study(st.base, axes=(("simulation.speed", [25, 20]), ("controller.kind", ["lqr"])),
                        seeds=st.seeds, seed=st.seed)
    study.run_study(other, tmp_path / "other")
    a, b = study.read_table(ref / "results.csv"), study.read_table(tmp_path / "other" / "results.csv")
    assert a.header == b.header
    metric = slice(a.header.index("road_seed"), None)
    rows_a = [r[metric] for r in a.rows if r[0] == "25" and r[1] == "lqr"]
    rows_b = [r[metric] for r in b.rows if r[0] == "25"]
    assert len(rows_a) == 3 and rows_a == rows_b  # the same strings: bit for bit


def test_common_random_numbers_same_roads_at_every_point(serial):
    st, ref = serial
    t = study.read_table(ref / "results.csv")
    seeds = t.column("road_seed")
    assert seeds == [str(s) for s in st.road_seeds] * 4
    assert t.column("seed_index") == ["0", "1", "2"] * 4


# ---------------------------------------------------------------- folder safety

def test_refuses_a_folder_of_a_different_study(serial, tmp_path):
    st, ref = serial
    out = tmp_path / "mine"
    study.run_study(st, out, max_chunks=1)
    changed = study.Study(config.with_values(st.base, {"vehicle.b_s": 400}), axes=st.axes, seeds=3, seed=7)
    with pytest.raises(study.StudyError, match=r"different study .*vehicle\.b_s"):
        study.run_study(changed, out)
    with pytest.raises(study.StudyError, match="different study"):
        study.run_study(study.Study(st.base, axes=st.axes, seeds=3, seed=8), out)
    assert len(chunk_files(out)) == 1
    # results without a definition cannot be trusted either
    (out / "study.json").unlink()
    with pytest.raises(study.StudyError, match="no study.json"):
        study.run_study(st, out)


# ---------------------------------------------------------------- metrics

def test_case_rows_are_the_crossings_of_their_road_seed(serial):
    """Each row equals an independent single crossing of its point with road.seed = its road seed."""
    st, ref = serial
    t = study.read_table(ref / "results.csv")
    for r in (1, 7):  # (15 m/s, passive, seed 1) and (25 m/s, lqr, seed 1)
        p = st.points[int(t.column("point")[r])]
        s = config.with_values(p.scenario, {"road.seed": int(t.column("road_seed")[r])})
        plan = config.build_plan(s)
        res = simulate.simulate(plan, config.build_road(s, plan), config.build_controller(s).feedback(plan),
                                store=["body_acceleration"])
        one = metrics.summary(res)
        row = {k: float(v) for k, v in zip(t.header, t.rows[r]) if k not in st.keys}
        for k, v in one["rms"].items():
            assert row[f"rms_{k}"] == pytest.approx(v, rel=1e-10, abs=1e-15)
            assert row[f"peak_{k}"] == pytest.approx(one["peak"][k], rel=1e-10, abs=1e-15)
        assert row["wk_rms_body_acceleration"] == pytest.approx(one["wk_rms_body_acceleration"], rel=1e-10)
        assert row["tensile_share"] == pytest.approx(one["contact"]["tensile_share"], abs=1e-12)
        assert row["min_contact_force"] == pytest.approx(one["contact"]["min_contact_force"], rel=1e-10)
        # W_k weighting attenuates a car body's broadband response: weighted < unweighted
        assert 0 < row["wk_rms_body_acceleration"] < row["rms_body_acceleration"]


def test_summary_is_mean_and_sample_std_over_seeds(serial):
    st, ref = serial
    res, summ = study.read_table(ref / "results.csv"), study.read_table(ref / "summary.csv")
    assert summ.column("n_seeds") == ["3"] * 4
    point = np.array(res.values("point"))
    for m in ("wk_rms_body_acceleration", "rms_tire_force", "peak_bridge_midspan_displacement"):
        v = res.values(m)
        for i in range(4):
            assert summ.values(f"{m}_mean")[i] == np.mean(v[point == i])
            assert summ.values(f"{m}_std")[i] == np.std(v[point == i], ddof=1)
    # the LQR controller cuts the body acceleration at both speeds, on identical roads
    wk = summ.values("wk_rms_body_acceleration_mean")
    assert wk[1] < wk[0] and wk[3] < wk[2]


# ---------------------------------------------------------------- dask optional

def test_dask_is_optional(serial, tmp_path, monkeypatch):
    st, _ = serial
    r = subprocess.run([sys.executable, "-c", "import sys, vbikit.study; print('distributed' in sys.modules)"],
                       capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "False"  # imported lazily
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(VbikitError, match=r"pip install 'vbikit\[dask\]'"):
        study.run_study(st, tmp_path / "nodask", workers=2)
    assert not (tmp_path / "nodask").exists()
    with pytest.raises(study.StudyError, match="workers"):
        study.run_study(st, tmp_path / "x", workers=0)


# ---------------------------------------------------------------- CLI and plots

def test_cli_runs_resumes_and_plots(serial, study_file, tmp_path, capsys):
    st, ref = serial
    out = tmp_path / "cli"
    rc = run_cli(["study", str(study_file), "--out", str(out), "--plot", "wk_rms_body_acceleration",
                  "rms_tire_force:controller.kind"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    for name in ("wk_rms_body_acceleration_vs_simulation.speed.png", "rms_tire_force_vs_controller.kind.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # off a terminal stderr has the banner only (the progress line is a terminal's: test_progress.py)
    assert "12 computed now" in cap.out and cap.err.splitlines() == [
        f"study {study_file}: 4 points x 3 seeds = 12 cases in 4 chunks, serially"]
    assert {"study.json", "manifest.json"} <= set(strict_load_all(out))  # strict JSON: no NaN or Infinity
    # the table's forces in kN (summary.csv stays SI)
    head = next(i for i, ln in enumerate(cap.out.splitlines()) if "RMS tire force (kN)" in ln)
    first = cap.out.splitlines()[head + 1]
    tab = study.read_table(out / "summary.csv")
    assert f"{float(tab.column('rms_tire_force_mean')[0]) / 1e3:.4g} +/- " in first
    assert run_cli(["study", str(study_file), "--out", str(out)]) == 0
    assert "0 computed now, 12 found done" in capsys.readouterr().out
    assert run_cli(["study", str(study_file), "--out", str(out), "--plot", "rms_body_accel"]) == 2
    assert "did you mean 'rms_body_acceleration'" in capsys.readouterr().err
    assert run_cli(["study", str(study_file), "--out", str(tmp_path / "n"), "--plot", "rms_tire_force:vehicle.b_s"]) == 2
    assert "not an axis" in capsys.readouterr().err and not (tmp_path / "n").exists()


def test_plot_lines_and_bands_are_the_summary(serial, monkeypatch, tmp_path):
    """x = speed, one line per controller kind; line = mean, band = mean +/- std."""
    import vbikit.report as report

    st, ref = serial
    figs = []
    monkeypatch.setattr(report, "atomic_savefig", lambda fig, path: figs.append(fig))
    summ = study.read_table(ref / "summary.csv")
    plot_metric(st, summ, "wk_rms_body_acceleration", "simulation.speed", tmp_path / "p.png")
    ax = figs[0].axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    mean, std = summ.values("wk_rms_body_acceleration_mean"), summ.values("wk_rms_body_acceleration_std")
    for kind, idx in (("passive", [0, 2]), ("lqr", [1, 3])):
        ln = lines[f"controller.kind = {kind}"]
        assert list(ln.get_xdata()) == [15.0, 25.0]
        assert np.array_equal(ln.get_ydata(), mean[idx])
    bands = [c for c in ax.collections]
    assert len(bands) == 2
    y = bands[0].get_paths()[0].vertices[:, 1]
    assert y.min() == pytest.approx(min(mean[[0, 2]] - std[[0, 2]])) and y.max() == pytest.approx(
        max(mean[[0, 2]] + std[[0, 2]]))


def test_progress_reports_cases_rate_and_time_left(monkeypatch):
    import io

    monkeypatch.setenv("COLUMNS", "200")  # the width of a stream without a terminal size
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    clock = iter([0.0, 2.0, 6.0, 6.0]).__next__  # start, two updates, close
    buf = Terminal()
    p = StudyProgress(stream=buf, after=0.0, clock=clock, tick=0)
    p({"done": 6, "total": 12, "ran": 3, "skipped": 3, "elapsed": 2.0, "rate": 1.5, "remaining": 4.0})
    p({"done": 9, "total": 12, "ran": 6, "skipped": 3, "elapsed": 6.0, "rate": 0.75, "remaining": 4.0})
    p.line.close()
    lines = [s.rstrip() for s in buf.getvalue().split("\r") if s.strip()]
    assert lines[0] == "study  [######......] 6/12 cases  50%  elapsed 2 s, left ?  3 found done  1.5 cases/s"
    # 3 cases in the 4 s since the first update: 3 more take 4 s
    assert lines[1] == "study  [#########...] 9/12 cases  75%  elapsed 6 s, left 4 s  3 found done  0.8 cases/s"
    assert buf.getvalue().endswith("\n")


def test_study_parser_options():
    ap = argparse.ArgumentParser(prog="vbikit")
    add_study_parser(ap.add_subparsers(dest="command"))
    a = ap.parse_args(["study", "s.toml", "--out", "d", "--workers", "2", "--plot", "a", "b:c"])
    assert (a.study, a.out, a.workers, a.scheduler, a.plot) == ("s.toml", "d", 2, None, ["a", "b:c"])
    with pytest.raises(SystemExit):
        ap.parse_args(["study", "s.toml", "--out", "d", "--workers", "2", "--scheduler", "tcp://x:1"])


# ---------------------------------------------------------------- every vehicle model (issue 11 §3)

MOVING_FORCE_STUDY = """
[study]
seeds = 1
[study.axes]
"simulation.speed" = [0.25, 30.0]
[vehicle]
model = "moving-force"
[road]
smooth = true
[bridge]
supports = "simply-supported"
[simulation]
t_after = 0.0
"""


def test_moving_force_speed_sweep_runs_through_the_cli(tmp_path, capsys):
    """The first study a bridge engineer runs: midspan deflection vs speed of a moving force.

    At 0.25 m/s the peak midspan deflection is the static one, P L^3 / (48 EI), to the
    truncation of the 5-mode series (odd modes 1, 3, 5: sum 1/n^4 = 0.99833 of pi^4/96) and the
    dynamic amplification, about the speed parameter alpha = v / (2 f_1 L) = 0.004 (f_1 = 0.67 Hz); the fast
    crossing deflects the span differently. The metrics of a model without a body are there,
    those it cannot have are not."""
    f = write(tmp_path / "mf.toml", MOVING_FORCE_STUDY)
    out = tmp_path / "mf"
    assert run_cli(["study", str(f), "--out", str(out), "--quiet", "--plot", "peak_bridge_midspan_displacement"]) == 0
    summ = study.read_table(out / "summary.csv")
    s = config.loads('[vehicle]\nmodel = "moving-force"\n[bridge]\nsupports = "simply-supported"\n')
    b = s.bridge
    EI = b.youngs_modulus * b.width * b.height**3 / 12
    P = s.vehicle.value("P")
    static = P * b.length**3 / (48 * EI) * (96 / np.pi**4) * (1 + 3.0**-4 + 5.0**-4)
    peak = summ.values("peak_bridge_midspan_displacement_mean")
    assert abs(peak[0]) == pytest.approx(static, rel=5e-3)
    assert abs(abs(peak[1]) / static - 1) > 0.01  # the fast crossing is not quasi-static
    assert "wk_rms_body_acceleration_mean" not in summ.header and "rms_body_acceleration_mean" not in summ.header
    assert (out / "peak_bridge_midspan_displacement_vs_simulation.speed.png").is_file()
    head = capsys.readouterr().out.splitlines()[1]  # the printed table's header
    assert "RMS midspan (m)" in head and "peak midspan (m)" in head and "body acc" not in head


@pytest.mark.parametrize("model", ["quarter-car", "moving-mass", "moving-force"])
def test_metric_names_are_the_columns_run_cases_gives(model):
    """The names `--plot` is checked against before anything runs are exactly the computed ones."""
    s = config.loads(f'[vehicle]\nmodel = "{model}"\n[road]\nsmooth = true\n[simulation]\nt_after = 0.0\n'
                     f'positions = [10.0]\n[controller]\nkind = "{"lqr" if model == "quarter-car" else "passive"}"\n')
    got = study.run_cases(s)
    assert tuple(got) == study.metric_names(s)
    assert ("wk_rms_body_acceleration" in got) == (model != "moving-force")
    assert "daf_bridge_midspan_moment" in got and "daf_bridge_moment_at_10m" in got
    assert all(n.startswith(("rms_", "peak_", "daf_", "wk_rms_", "min_", "mean_")) or n in ("tensile_share", "saturated_steps")
               for n in got)


@pytest.mark.parametrize("spec, fragment", [("wk_rms_body_acceleration", "unknown metric"),
                                            ("rms_bridge_midspan_displacment", "did you mean 'rms_bridge_midspan"),
                                            ("rms_contact_force:vehicle.P", "not an axis")])
def test_bad_plot_metric_fails_before_any_case_runs(tmp_path, capsys, monkeypatch, spec, fragment):
    """A moving force has no body: asking for its comfort is refused before any crossing."""
    f = write(tmp_path / "mf.toml", MOVING_FORCE_STUDY)
    monkeypatch.setattr(study, "run_cases", lambda *a, **k: pytest.fail("a case ran"))
    assert run_cli(["study", str(f), "--out", str(tmp_path / "o"), "--plot", spec]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("axes, message", [
    ('"vehicle.b_s" = [-1.0]', "[study.axes] vehicle.b_s = -1.0 must be >= 0"),
    ('"road.class" = ["Q"]', "[study.axes] road.class = 'Q' is not an ISO 8608 class"),
    ('"bridge.left.k_r" = [-1.0]', "[study.axes] bridge.left.k_r = -1.0 must be >= 0"),
])
def test_bad_axis_value_names_the_key_once(tmp_path, capsys, axes, message):
    f = write(tmp_path / "bad.toml", f"[study]\nseeds = 1\n[study.axes]\n{axes}\n")
    assert run_cli(["study", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    key = message.split()[1]
    assert message in err and err.count(key) == 1, err


def test_daf_of_a_creeping_moving_force_is_one():
    """A moving force at 1 m/s (speed parameter alpha = v / (2 f_1 L) = 0.007) barely amplifies:
    the study's DAF columns of midspan displacement and moment are 1 within 2 % (measured 0.9992, 1.0031)."""
    s = config.loads('[vehicle]\nmodel = "moving-force"\n[road]\nsmooth = true\n'
                     '[simulation]\nspeed = 1.0\nt_after = 0.0\n')
    got = study.run_cases(s)
    for k in ("daf_bridge_midspan_displacement", "daf_bridge_midspan_moment"):
        assert got[k][0] == pytest.approx(1.0, abs=0.02), (k, got[k][0])
