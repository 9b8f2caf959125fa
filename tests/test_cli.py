"""The vbikit command: outputs, JSON shapes, and bad input as one line with exit code 2."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from strict_json import strict_load_all

from vbikit import cli, config


def run(argv, capsys):
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_modes_json_and_plot(tmp_path, capsys):
    png = tmp_path / "modes.png"
    code, out, err = run(["modes", "--json", "--plot", str(png)], capsys)
    assert code == 0
    d = json.loads(out)
    assert d["method"] == "exact" and len(d["frequencies_hz"]) == 5
    code, out2, _ = run(["modes", "--json", "--method", "fem"], capsys)
    f = np.array(json.loads(out2)["frequencies_hz"])
    np.testing.assert_allclose(f, d["frequencies_hz"], rtol=1e-6)
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_road_json_csv_plot(tmp_path, capsys):
    csv = tmp_path / "road.csv"
    code, out, err = run(["road", "--class", "B", "--road-seed", "3", "--length", "100", "--out", str(csv), "--json",
                          "--plot", str(tmp_path / "road.png")], capsys)
    assert code == 0
    d = json.loads(out)
    assert d["class"] == "B" and d["seed"] == 3 and d["length_m"] == pytest.approx(100.0)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert np.sqrt(np.mean(data[:, 1] ** 2)) == pytest.approx(d["rms_m"], rel=1e-12)


def test_simulate_json_keys(capsys):
    code, out, err = run(["simulate", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    for key in ("body_acceleration", "suspension_travel", "tire_deflection", "tire_force", "contact_force",
                "bridge_contact_displacement", "bridge_midspan_displacement"):
        assert key in d["rms"] and key in d["peak"]
    assert d["rms"]["body_acceleration"] > 0
    # the class C road at 20 m/s lifts the wheel: the CLI must warn
    assert d["contact"]["tensile"] and "tensile" in err


def test_simulate_out_writes_files(tmp_path, capsys):
    code, out, err = run(["simulate", "--road-class", "A", "--out", str(tmp_path / "o")], capsys)
    assert code == 0
    summ = json.loads((tmp_path / "o" / "summary.json").read_text())
    hist = np.genfromtxt(tmp_path / "o" / "histories.csv", delimiter=",", names=True)
    on = hist["on_bridge"] == 1
    assert np.sqrt(np.mean(hist["body_acceleration"][on] ** 2)) == pytest.approx(summ["rms"]["body_acceleration"], rel=1e-7)
    assert not summ["contact"]["tensile"]  # class A: the wheel stays on the deck
    assert not [p for p in (tmp_path / "o").iterdir() if p.name.startswith(".")]  # no temporary files left


@pytest.mark.parametrize("argv, fragment", [
    (["modes", "--modes", "0"], "n_modes"),
    (["simulate", "--speed", "-3"], "speed"),
    (["simulate", "--speed", "nan"], "speed"),
    (["simulate", "--dt", "0"], "dt"),
    (["simulate", "--road-class", "Q"], "class"),
    (["simulate", "--road-file", "/no/such/road.csv"], "road.csv"),
    (["simulate", "--controller", "lqr", "--weights", "1", "-1", "1"], "weights"),
    (["simulate", "--config", "/no/such.toml"], "does not exist"),
])
def test_bad_input_one_line_exit_2(argv, fragment, capsys):
    code, out, err = run(argv, capsys)
    assert code == 2
    lines = [l for l in err.strip().splitlines() if l]
    assert len(lines) == 1 and lines[0].startswith("vbikit: error:") and fragment in lines[0]
    assert "Traceback" not in err


def test_bad_config_file_key(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text("[bridge]\nlenght = 40\n")
    code, out, err = run(["modes", "--config", str(p)], capsys)
    assert code == 2 and "did you mean 'length'" in err


def test_bad_road_files(tmp_path, capsys):
    cases = {
        "missing_col.csv": "x_m,z\n0,0\n1,0\n2,0\n3,0\n",
        "nonincreasing.csv": "x_m,elevation_m\n0,0\n1,0\n1,0\n3,0\n4,0\n",
        "nan.csv": "x_m,elevation_m\n0,0\n1,nan\n2,0\n3,0\n4,0\n",
    }
    for name, text in cases.items():
        p = tmp_path / name
        p.write_text(text)
        code, out, err = run(["simulate", "--road-file", str(p)], capsys)
        assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, (name, err)
    # a valid file that does not cover the path (x_start..L + v t_after)
    x = np.linspace(0, 30, 301)
    p = tmp_path / "short.csv"
    p.write_text("x_m,elevation_m\n" + "\n".join(f"{a},{0.001 * np.sin(a)}" for a in x) + "\n")
    code, out, err = run(["simulate", "--road-file", str(p)], capsys)
    assert code == 2 and "covers" in err


def test_measured_road_file_runs(tmp_path, capsys):
    x = np.linspace(-5, 80, 1701)
    p = tmp_path / "road.csv"
    p.write_text("x_m,elevation_m\n" + "\n".join(f"{a},{0.002 * np.sin(0.7 * a)}" for a in x) + "\n")
    code, out, err = run(["simulate", "--road-file", str(p), "--json"], capsys)
    assert code == 0
    assert json.loads(out)["rms"]["tire_deflection"] > 0


def test_entry_point_subprocess_exit_code():
    r = subprocess.run([sys.executable, "-m", "vbikit.cli", "simulate", "--speed", "-1"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_optimize_interrupt_and_resume_bit_identical(tmp_path, capsys, monkeypatch):
    """Ctrl-C during a PSO iteration keeps the checkpoint; --resume ends exactly as an uninterrupted run."""
    from vbikit import tuning

    argv = ["optimize", "--particles", "6", "--iterations", "8", "--landscape", "4", "--config"]
    cfg = tmp_path / "s.toml"
    cfg.write_text("[road]\nn_harmonics = 200\n[simulation]\nt_after = 0.2\n")
    assert cli.main(argv + [str(cfg), "--out", str(tmp_path / "ref")]) == 0
    real = tuning.fitness
    calls = {"n": 0}

    def flaky(problem, X):
        calls["n"] += 1
        if calls["n"] == 5:  # the 4th iteration (call 0 is the initial swarm)
            raise KeyboardInterrupt
        return real(problem, X)

    monkeypatch.setattr(tuning, "fitness", flaky)
    assert cli.main(argv + [str(cfg), "--out", str(tmp_path / "run")]) == 130
    assert "--resume" in capsys.readouterr().err
    assert not (tmp_path / "run" / "best.json").exists()
    monkeypatch.setattr(tuning, "fitness", real)
    assert cli.main(["optimize", "--resume", str(tmp_path / "run")]) == 0
    for f in ("best.json", "history.csv", "landscape.csv"):
        a = json.loads((tmp_path / "run" / f).read_text()) if f.endswith("json") else (tmp_path / "run" / f).read_text()
        b = json.loads((tmp_path / "ref" / f).read_text()) if f.endswith("json") else (tmp_path / "ref" / f).read_text()
        if f.endswith("json"):
            a.pop("elapsed_s"), b.pop("elapsed_s")
        assert a == b, f
    for d in ("run", "ref"):  # every JSON file of the run parses strictly (no NaN or Infinity)
        assert {"run.json", "best.json", "manifest.json"} <= set(strict_load_all(tmp_path / d))
    # best.toml is a scenario `vbikit simulate --config` accepts, with the PSO weights
    capsys.readouterr()
    assert cli.main(["simulate", "--config", str(tmp_path / "run" / "best.toml"), "--json"]) == 0
    summ = json.loads(capsys.readouterr().out)
    best = json.loads((tmp_path / "run" / "best.json").read_text())
    assert summ["rms"]["body_acceleration"] / best["passive_rms"]["body_acceleration"] == pytest.approx(
        best["ratios"]["body_acceleration"], rel=1e-12)


def test_simulate_plot_writes_figures(tmp_path, capsys):
    code, out, err = run(["simulate", "--controller", "lqr", "--road-class", "B", "--out", str(tmp_path), "--plot"], capsys)
    assert code == 0
    for name in ("tire_force", "body_acceleration", "suspension_travel", "bridge_contact_displacement",
                 "bridge_midspan_displacement"):
        data = (tmp_path / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


@pytest.mark.parametrize("command", [["simulate"], ["optimize", "--particles", "4", "--iterations", "1"],
                                     ["paper", "--quick"],
                                     ["study", str(Path(__file__).parents[1] / "examples" / "speed_study.toml")]])
def test_out_that_is_a_file_is_one_line_exit_2(tmp_path, command, capsys):
    """``--out`` naming an existing file (a common slip) is refused before any work, in one line."""
    f = tmp_path / "results"
    f.write_text("not a folder")
    code, out, err = run(command + ["--out", str(f)], capsys)
    assert code == 2
    lines = [l for l in err.strip().splitlines() if l]
    assert len(lines) == 1 and "is a file" in lines[0] and "Traceback" not in err
    assert f.read_text() == "not a folder"


def test_coarse_dt_warns_in_one_line_and_strict_refuses(tmp_path, capsys):
    code, out, err = run(["simulate", "--dt", "0.005", "--json"], capsys)
    lines = [l for l in err.strip().splitlines() if "simulation.dt" in l]
    assert code == 0 and len(lines) == 1 and lines[0].startswith("vbikit: warning:") and "phase error" in lines[0]
    cfg = tmp_path / "strict.toml"
    cfg.write_text("[simulation]\ndt = 0.005\nstrict_dt = true\n")
    code, out, err = run(["simulate", "--config", str(cfg)], capsys)
    lines = [l for l in err.strip().splitlines() if l]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("vbikit: error:") and "simulation.dt" in lines[0]


def test_twenty_modes_with_no_dt_runs(tmp_path, capsys):
    cfg = tmp_path / "m20.toml"
    cfg.write_text('[bridge]\nn_modes = 20\nsupports = "simply-supported"\n[road]\nclass = "A"\n')
    code, out, err = run(["simulate", "--config", str(cfg), "--json"], capsys)
    assert code == 0 and "warning" not in err
    assert json.loads(out)["settings"]["simulation"]["dt"] == 2.5e-4  # the dt the crossing used


# ---------------------------------------------------------------- CLI habits (issue 11 §4, issue 16 item 9)

def usage_error(argv, capsys):
    """Run an argv argparse refuses: (exit code, stderr lines). ``main`` returns the code, never raises."""
    code = cli.main(argv)
    return code, capsys.readouterr().err.strip().splitlines()


def test_python_m_vbikit_is_the_cli():
    r = subprocess.run([sys.executable, "-m", "vbikit", "modes", "--modes", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr == "vbikit: error: bridge.n_modes = 0 must be an integer >= 1\n"
    r = subprocess.run([sys.executable, "-m", "vbikit", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("vbikit ")


def test_bare_vbikit_prints_the_help_exit_0(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: vbikit")
    for command in ("modes", "road", "simulate", "optimize", "paper", "study"):
        assert f"\n    {command} " in out


@pytest.mark.parametrize("argv, suggestion", [
    (["simulat"], "did you mean 'simulate'?"),
    (["simulate", "--sped", "3"], "did you mean '--speed'?"),
    (["simulate", "--force-limt=5000"], "did you mean '--force-limit'?"),
    (["simulate", "--controller", "lq"], "did you mean 'lqr'?"),
    (["study", "s.toml", "--out", "o", "--wokers", "2"], "did you mean '--workers'?"),
    (["--verison"], "did you mean '--version'?"),
    (["--config", "s.toml", "simulate"], "a command's options go after it: vbikit COMMAND --help lists them"),
])
def test_mistyped_option_or_command_suggests_the_nearest(argv, suggestion, capsys):
    code, lines = usage_error(argv, capsys)
    assert code == 2
    # the first usage line and the error: nothing else
    assert len(lines) == 2 and lines[0].startswith("usage: vbikit") and "error:" in lines[1]
    assert lines[1].endswith(f"({suggestion})")


def test_usage_errors_print_only_the_first_usage_line(capsys):
    code, lines = usage_error(["simulate", "--speed"], capsys)
    assert code == 2 and len(lines) == 2
    assert lines[0].startswith("usage: vbikit simulate") and lines[0].endswith("...")
    assert lines[1] == "vbikit simulate: error: argument --speed: expected one argument"


def test_out_shows_as_required_where_it_is(capsys):
    parser = cli.build_parser()
    sub = parser._subparsers._group_actions[0].choices
    assert "(--out DIR | --resume DIR)" in " ".join(sub["optimize"].format_usage().split())
    study_usage = " ".join(sub["study"].format_usage().split())
    assert " --out DIR" in study_usage and "[--out DIR]" not in study_usage
    for command in ("simulate", "road", "paper"):  # optional there (paper has a default)
        assert "[--out " in " ".join(sub[command].format_usage().split())
    code, lines = usage_error(["optimize", "--particles", "4"], capsys)
    assert code == 2 and "--out" in lines[-1] and "--resume" in lines[-1]
    code, lines = usage_error(["optimize", "--resume", "a", "--out", "b"], capsys)
    assert code == 2 and lines == ["vbikit: error: give --resume or --out, not both"]  # in the order given


def test_help_and_version_return_0(capsys):
    assert cli.main(["simulate", "--help"]) == 0 and "--speed V" in capsys.readouterr().out
    assert cli.main(["--version"]) == 0 and capsys.readouterr().out.startswith("vbikit ")


@pytest.mark.parametrize("argv, config, key", [
    (["simulate", "--speed", "-3"], None, "simulation.speed"),
    (["simulate", "--road-class", "Q"], None, "road.class"),
    (["road", "--road-seed", "-2"], None, "road.seed"),
    (["modes", "--modes", "0"], None, "bridge.n_modes"),
    (["simulate", "--controller", "lqr", "--weights", "1", "-1", "1"], None, "controller.weights"),
    (["modes"], "[bridge.left]\nk_r = -1\n", "bridge.left.k_r"),
    (["modes"], "[bridge.right]\nk_t = -1\n", "bridge.right.k_t"),
    (["simulate"], '[road]\nclass = "Q"\n', "road.class"),
    (["simulate"], "[road]\nn_max = -1\n", "road.n_max"),
])
def test_error_messages_name_the_key_once(argv, config, key, tmp_path, capsys):
    if config is not None:
        (tmp_path / "s.toml").write_text(config)
        argv = argv + ["--config", str(tmp_path / "s.toml")]
    code, out, err = run(argv, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    last = key.rsplit(".", 1)[-1]
    assert err.startswith(f"vbikit: error: {key} = ") and err.count(key) == 1 and err.count(f"{last} =") == 1, err
    assert f"{key}: " not in err and "Support." not in err and "road_class" not in err


def test_workers_without_dask_names_the_install_command_of_this_checkout(tmp_path, capsys, monkeypatch):
    """Dask stays optional: without it, --workers fails before any work with the command that installs it."""
    f = tmp_path / "s.toml"
    f.write_text('[study]\nseeds = 1\n[study.axes]\n"simulation.speed" = [10.0, 20.0]\n')
    monkeypatch.setitem(sys.modules, "distributed", None)  # "import distributed" raises ImportError
    for flag in (["--workers", "2"], ["--scheduler", "tcp://127.0.0.1:1"]):
        code, out, err = run(["study", str(f), "--out", str(tmp_path / "o")] + flag, capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
        assert cli.dask_install_hint() in err and flag[0] in err
    hint = cli.dask_install_hint()
    root = Path(__file__).resolve().parents[1]
    pip = Path(sys.executable).with_name("pip")
    if pip.is_file():  # a venv (what `make` creates): its own pip, editable install of this checkout
        assert hint.split()[0] in (str(pip), str(pip.relative_to(Path.cwd())) if pip.is_relative_to(Path.cwd()) else "")
    assert hint.endswith("[dask]'") and "-e" in hint.split()
    assert Path(hint.split()[-1].strip("'")[:-len("[dask]")]).resolve() == root


# ---------------------------------------------------------------- what result files record (issue 11 §3)

def test_best_toml_records_the_pso_options_run_and_every_parameter(tmp_path, capsys):
    """best.toml of `optimize --particles 4 --iterations 2` says 4 and 2, holds the whole vehicle,
    both supports and the controller, and rerunning it from another folder gives the same optimum."""
    import tomllib

    cfg = tmp_path / "s.toml"
    cfg.write_text("[road]\nn_harmonics = 200\n[simulation]\nt_after = 0.2\n[vehicle]\nb_s = 250\n"
                   "[bridge.left]\nk_r = 1e11\n")
    assert cli.main(["optimize", "--config", str(cfg), "--particles", "4", "--iterations", "2", "--pso-seed", "3",
                     "--landscape", "0", "--schedule", "constant", "--out", str(tmp_path / "a")]) == 0
    best = tomllib.loads((tmp_path / "a" / "best.toml").read_text())
    assert (best["pso"]["particles"], best["pso"]["iterations"], best["pso"]["seed"]) == (4, 2, 3)
    assert best["vehicle"] == {"model": "quarter-car", "m_s": 1460.0, "m_u": 80.0, "k_s": 2.944e4, "c_s": 8760.0,
                               "b_s": 250.0, "k_u": 2.5e6, "c_u": 700.0}
    assert best["bridge"]["left"] == {"k_t": 4.5e10, "c_t": 1e5, "k_r": 1e11, "c_r": 2.5e8, "M_0": 0.0, "I_0": 0.0}
    assert best["bridge"]["right"]["k_r"] == 8.6e12 and len(best["bridge"]["right"]) == 6
    first = json.loads((tmp_path / "a" / "best.json").read_text())
    assert best["controller"]["kind"] == "lqr" and best["controller"]["schedule"] == "constant"
    assert best["controller"]["weights"] == pytest.approx(first["weights"], rel=1e-15)
    assert best["simulation"]["dt"] > 0
    # a reader elsewhere reruns it with nothing but the file
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "best.toml").write_text((tmp_path / "a" / "best.toml").read_text())
    capsys.readouterr()
    assert cli.main(["optimize", "--config", str(other / "best.toml"), "--landscape", "0", "--out", str(other / "b")]) == 0
    again = json.loads((other / "b" / "best.json").read_text())
    assert again["weights"] == first["weights"] and again["fitness"] == first["fitness"]
    assert (again["particles"], again["iterations_requested"]) == (4, 2)


@pytest.mark.parametrize("extra, road", [
    ([], {"class": "C", "seed": 0}),
    (["--config", "SMOOTH"], {"smooth": True}),
    (["--road-file", "ROAD"], {"file": "ROAD"}),
])
def test_simulate_json_settings_are_the_parameters_used(extra, road, tmp_path, capsys):
    """No road class or seed is claimed for a smooth or measured road; the settings are the full scenario."""
    (tmp_path / "smooth.toml").write_text("[road]\nsmooth = true\n")
    x = np.linspace(-5, 80, 851)
    (tmp_path / "road.csv").write_text("x_m,elevation_m\n" + "\n".join(f"{a},{0.001 * np.sin(a)}" for a in x) + "\n")
    subst = {"SMOOTH": str(tmp_path / "smooth.toml"), "ROAD": str((tmp_path / "road.csv").resolve())}
    extra = [subst.get(a, a) for a in extra]
    road = {k: subst.get(v, v) if isinstance(v, str) else v for k, v in road.items()}
    code, out, err = run(["simulate", "--json", "--road-class", "A"] if not extra else ["simulate", "--json"] + extra,
                         capsys)
    assert code == 0, err
    st = json.loads(out)["settings"]
    if not extra:
        road["class"] = "A"
    for k, v in road.items():
        assert st["road"][k] == v
    assert ("class" in st["road"]) == ("seed" in st["road"]) == (not extra)
    assert set(st["vehicle"]) == {"model", "m_s", "m_u", "k_s", "c_s", "b_s", "k_u", "c_u"}
    assert len(st["bridge"]["left"]) == len(st["bridge"]["right"]) == 6 and st["simulation"]["dt"] > 0


def test_modes_names_the_supports_actually_used(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text("[bridge.left]\nk_t = inf\nk_r = 0.0\n[bridge.right]\nk_t = inf\nk_r = 0.0\nc_t = 0.0\nc_r = 0.0\n")
    code, out, err = run(["modes", "--config", str(p)], capsys)
    assert code == 0 and "'paper'" not in out.splitlines()[0] and "right k_t = inf N/m" in out.splitlines()[0]
    code, out, err = run(["modes", "--config", str(p), "--json"], capsys)
    d = json.loads(out, parse_constant=lambda c: pytest.fail(f"{c} is not strict JSON"))
    assert d["bridge"]["right"] == {"k_t": "inf", "c_t": 0.0, "k_r": 0.0, "c_r": 0.0, "M_0": 0.0, "I_0": 0.0}
    # pinned-pinned with the paper's left dashpots: the first frequency is the simply supported one
    b = config.load(p).bridge
    EI = b.youngs_modulus * b.width * b.height**3 / 12
    f1 = (np.pi / b.length) ** 2 * np.sqrt(EI / (b.density * b.width * b.height)) / (2 * np.pi)
    assert d["frequencies_hz"][0] == pytest.approx(f1, rel=1e-3)


def test_cli_choices_are_the_libraries():
    """The parser keeps its choices literal (importing control costs 1 s at start-up); this keeps them one source."""
    from vbikit import control

    ap = cli.build_parser()
    sub = ap._subparsers._group_actions[0].choices
    for cmd in ("simulate", "optimize"):
        acts = {a.dest: a for a in sub[cmd]._actions}
        assert tuple(acts["reading"].choices) == control.READINGS
        assert tuple(acts["design"].choices) == control.DESIGNS
        assert tuple(acts["schedule"].choices) == control.SCHEDULES
    assert tuple({a.dest: a for a in sub["simulate"]._actions}["controller"].choices) == tuple(control.CONTROLLERS)
