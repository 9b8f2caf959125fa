"""The front door (vbikit.api): the command line's numbers, DataFrames and Datasets with names and units."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import vbikit
from vbikit import cli, config
from vbikit.errors import ConfigError, ParameterError

ROOT = Path(__file__).resolve().parents[1]


def cli_json(argv, capsys) -> dict:
    capsys.readouterr()
    assert cli.main(argv) == 0
    return json.loads(capsys.readouterr().out)


def assert_same(a, b, path="", rtol=1e-12):
    """Equal nested dicts; floats to ``rtol`` (relative, absolute below 1)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys differ: {set(a) ^ set(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k}", rtol)
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]", rtol)
    elif isinstance(a, float) and not isinstance(b, bool):
        assert isinstance(b, (int, float)) and abs(a - b) <= rtol * max(1.0, abs(a)), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


# ---------------------------------------------------------------- the face

def test_import_is_cheap_and_the_face_is_small():
    """``import vbikit`` loads neither numba nor pandas nor the simulation; the five functions are there."""
    code = ("import sys, vbikit; heavy = [m for m in ('numba', 'pandas', 'xarray', 'scipy', 'vbikit.simulate') "
            "if m in sys.modules]; print(heavy); print(sorted(vbikit.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"}).stdout.splitlines()
    assert out[0] == "[]"
    for name in ("load", "simulate", "optimize", "study", "modes", "Results", "Scenario"):
        assert name in vbikit.__all__ and getattr(vbikit, name) is not None
    assert callable(vbikit.simulate) and callable(vbikit.study)
    # the modules of the same names keep working as modules (tests and README import from them)
    from vbikit.simulate import Results, prepare  # noqa: F401
    from vbikit.study import Study  # noqa: F401

    assert vbikit.Results is Results and issubclass(vbikit.Crossing, Results)
    assert vbikit.load is vbikit.api.load and vbikit.Scenario is config.Scenario
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        vbikit.simulat  # noqa: B018


def test_load_takes_a_path_a_mapping_a_scenario_or_nothing(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[road]\nclass = "B"\n[simulation]\nspeed = 25\n')
    from_file, from_dict = vbikit.load(f), vbikit.load({"road": {"class": "B"}, "simulation": {"speed": 25}})
    assert config.to_dict(from_file) == config.to_dict(from_dict)
    assert from_file.road.road_class == "B" and from_file.simulation.speed == 25.0
    assert vbikit.load(from_file) is from_file
    assert config.to_dict(vbikit.load()) == config.to_dict(config.Scenario())
    with pytest.raises(ConfigError, match="does not exist"):
        vbikit.load(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="must be a TOML file's path"):
        vbikit.load(3.0)
    with pytest.raises(ConfigError, match="spead"):
        vbikit.load({"simulation": {"spead": 25}})


def test_a_tensile_contact_warns_as_the_cli_does():
    from vbikit.errors import AccuracyWarning

    with pytest.warns(AccuracyWarning, match="turns tensile on .*lift_off=True"):
        run = vbikit.simulate(n_modes=2)  # the paper's car on class C at 20 m/s leaves the deck
    assert run.summary()["contact"]["tensile"]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", AccuracyWarning)
        lifted = vbikit.simulate(n_modes=2, lift_off=True)  # a tire that cannot pull: nothing to warn about
    assert lifted.minimum()["contact_force"][0] >= 0.0


def test_overrides_are_checked_before_any_work():
    with pytest.raises(ConfigError, match="did you mean 'speed'"):
        vbikit.simulate(sped=25.0)
    with pytest.raises(ConfigError, match="speed"):
        vbikit.simulate(speed=-3.0)
    with pytest.raises(ConfigError, match="class"):
        vbikit.simulate(road_class="Q")
    with pytest.raises(ParameterError, match="envelope"):
        vbikit.simulate(envelope=2.5)


# ---------------------------------------------------------------- the command line's numbers

@pytest.mark.parametrize("argv, call", [
    ([], {}),
    (["--speed", "25", "--road-class", "B", "--seed", "3", "--controller", "lqr"],
     {"speed": 25.0, "road_class": "B", "seed": 3, "controller": "lqr"}),
    (["--config", str(ROOT / "examples" / "continuous_bridge.toml")], {"scenario": ROOT / "examples" / "continuous_bridge.toml"}),
    (["--config", str(ROOT / "examples" / "truck.toml"), "--envelope", "5"], {"scenario": ROOT / "examples" / "truck.toml", "envelope": 5}),
    (["--road-file", str(ROOT / "examples" / "class_b_profile.csv"), "--dt", "1e-3"],
     {"road_file": ROOT / "examples" / "class_b_profile.csv", "dt": 1e-3}),
], ids=["default", "overrides-lqr", "continuous_bridge", "truck-envelope", "measured-road"])
@pytest.mark.filterwarnings("ignore::vbikit.errors.AccuracyWarning")  # the paper's car on class C lifts off
def test_simulate_gives_the_cli_numbers(argv, call, capsys):
    """vbikit.load + vbikit.simulate: every number of ``vbikit simulate --json`` (but its settings) to 1e-12."""
    d = cli_json(["simulate", "--json"] + argv, capsys)
    call = dict(call)
    run = vbikit.simulate(vbikit.load(call.pop("scenario", None)), **call)
    summ = run.summary()
    # every number summary() gives is the CLI's (a block the CLI adds later must be added to summary() too:
    # the keys of today's --json are all required)
    assert {"window", "rms", "peak", "record", "contact", "controller", "saturated_steps"} <= set(summ) <= set(d)
    assert {"daf", "wk_rms_body_acceleration"} <= set(summ) and ("envelope" in summ) == ("--envelope" in argv)
    assert_same({k: d[k] for k in summ}, summ)
    assert d["settings"]["simulation"]["dt"] == run.plan.dt and run.batch == 1
    assert isinstance(run, vbikit.Results) and run.scenario.simulation.speed == d["settings"]["simulation"]["speed"]


# ---------------------------------------------------------------- DataFrame and Dataset

@pytest.fixture(scope="module")
def bridge_run():
    """The paper's car over the three-span example: outputs at five positions, interior reactions."""
    return vbikit.simulate(ROOT / "examples" / "continuous_bridge.toml", values={"road.class": "A"})


def test_to_dataframe_names_and_units(bridge_run):
    run = bridge_run
    df = run.to_dataframe()
    assert df.shape == (run.t.size, 2 + len(run.names)) and df.index.name == "time"
    assert list(df.columns) == ["x_c", "on_bridge"] + list(run.names)
    np.testing.assert_array_equal(df.index.to_numpy(), run.t)
    np.testing.assert_array_equal(df["bridge_moment_at_30m"].to_numpy(), run.histories["bridge_moment_at_30m"][0])
    units = df.attrs["units"]
    assert (units["time"], units["x_c"], units["tire_force"], units["bridge_moment_at_30m"],
            units["body_acceleration"]) == ("s", "m", "N", "N m", "m/s^2")
    # the on-bridge RMS from the table is the kernel's accumulated one
    rms = float(np.sqrt(np.mean(df[df.on_bridge]["body_acceleration"].to_numpy() ** 2)))
    assert rms == pytest.approx(run.rms()["body_acceleration"][0], rel=1e-12)
    with pytest.raises(ParameterError, match="not a case of this batch of 1"):
        run.to_dataframe(case=1)


def test_to_dataframe_of_a_batch_and_without_histories():
    from vbikit import bridge, road, simulate, system, vehicle

    plan = simulate.prepare(system.coupled_system(bridge.paper_beam(), vehicle.QuarterCar(), 20.0, n_modes=2), 1e-3)
    res = simulate.simulate(plan, road.harmonic_profiles(road.RoadSpec("B"), seeds=[1, 2]), store=["tire_force"])
    df = res.to_dataframe()
    assert df.index.names == ["case", "time"] and df.shape == (2 * plan.nt, 3)
    np.testing.assert_array_equal(df.loc[1]["tire_force"].to_numpy(), res.histories["tire_force"][1])
    ds = res.to_xarray()
    assert ds.tire_force.dims == ("case", "time") and ds.tire_force.shape == (2, plan.nt)
    assert "body_acceleration" not in ds and ds.rms_body_acceleration.shape == (2, 2)  # statistics of every output
    np.testing.assert_array_equal(ds.rms_body_acceleration.sel(window="bridge").values, res.rms()["body_acceleration"])
    one = res.to_dataframe(case=-1)
    assert one.index.name == "time" and np.array_equal(one["tire_force"].to_numpy(), res.histories["tire_force"][1])
    none = simulate.simulate(plan, road.harmonic_profiles(road.RoadSpec("B"), seeds=[1]), store=False)
    with pytest.raises(ParameterError, match="store=False"):
        none.to_dataframe()
    ds = none.to_xarray()  # the statistics need no history
    assert "tire_force" not in ds and ds["rms_tire_force"].sel(window="bridge").values[0] == none.rms()["tire_force"][0]


def test_to_xarray_coordinates_units_statistics(bridge_run):
    run = bridge_run
    ds = run.to_xarray()
    nt = run.t.size
    assert dict(ds.sizes) == {"case": 1, "time": nt, "window": 2, "x": 5}
    assert ds.x.values.tolist() == [15.0, 30.0, 50.0, 70.0, 85.0] and ds.x.attrs["units"] == "m"
    assert ds.time.attrs["units"] == "s" and ds.x_c.dims == ("time",) and ds.on_bridge.dtype == bool
    assert ds.window.values.tolist() == ["bridge", "record"]
    assert ds.bridge_moment.dims == ("case", "time", "x") and ds.bridge_moment.attrs["units"] == "N m"
    assert ds.body_acceleration.dims == ("case", "time") and ds.body_acceleration.attrs["units"] == "m/s^2"
    for name in ("bridge_midspan_moment", "bridge_reaction_1", "bridge_reaction_2", "tire_force"):
        assert name in ds and f"rms_{name}" in ds
    # every variable has its unit; the histories and statistics are the results' own
    assert all("units" in ds[v].attrs for v in ds.data_vars)
    np.testing.assert_array_equal(ds.bridge_moment.sel(x=70.0).values[0], run.histories["bridge_moment_at_70m"][0])
    for stat, get in (("rms", run.rms), ("peak", run.peak), ("mean", run.mean), ("min", run.minimum)):
        for window in ("bridge", "record"):
            ref = get(window)
            assert ds[f"{stat}_tire_force"].sel(window=window).values[0] == ref["tire_force"][0]
            assert ds[f"{stat}_bridge_shear"].sel(window=window, x=50.0).values[0] == ref["bridge_shear_at_50m"][0]
    # the envelope over the positions: max of the moment history at each section
    np.testing.assert_array_equal(ds.max_bridge_moment.sel(window="record").values[0],
                                  ds.bridge_moment.max("time").values[0])
    assert ds.attrs["dt"] == run.dt and ds.attrs["controller"] == "passive"
    assert config.to_dict(config.loads(ds.attrs["scenario"]), full=True) == config.to_dict(run.scenario, full=True)


def test_to_xarray_netcdf_round_trip(bridge_run, tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    ds = bridge_run.to_xarray()
    path = tmp_path / "crossing.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    with xr.open_dataset(path, engine="h5netcdf") as f:
        back = f.load()
    xr.testing.assert_identical(back, ds)  # values, dtypes, coordinates and every attribute
    assert back.on_bridge.dtype == bool and back.bridge_moment.attrs["units"] == "N m"


def test_positions_read_from_names_when_not_given():
    from vbikit.simulate.frames import position_outputs

    got = position_outputs(["bridge_moment_at_33.3333m", "bridge_midspan_moment", "tire_force_2"])
    assert got == {"bridge_moment_at_33.3333m": ("bridge_moment", 33.3333)}
    exact = position_outputs(["bridge_moment_at_33.3333m"], positions=[100 / 3])
    assert exact["bridge_moment_at_33.3333m"][1] == 100 / 3


# ---------------------------------------------------------------- modes, study, optimize

def test_modes_equal_the_cli(capsys):
    d = cli_json(["modes", "--json", "--modes", "4"], capsys)
    md = vbikit.modes(n_modes=4)
    assert md.freq_hz.tolist() == d["frequencies_hz"]
    ss = vbikit.modes(n_modes=3, method="fem", values={"bridge.supports": "simply-supported"})
    assert ss.freq_hz / ss.freq_hz[0] == pytest.approx([1.0, 4.0, 9.0], rel=1e-5)  # n^2, FEM to 1e-5


def test_study_in_memory_equals_the_study_folder(tmp_path):
    """vbikit.study: one row per case, the numbers of results.csv (written by run_study) exactly."""
    table = vbikit.study({"road": {"class": "A"}, "bridge": {"n_modes": 2}},
                         axes={"simulation.speed": [15.0, 25.0]}, seeds=2, seed=4)
    assert table.shape[0] == 4 and list(table.columns[:4]) == ["simulation.speed", "point", "seed_index", "road_seed"]
    assert table["simulation.speed"].tolist() == [15.0, 15.0, 25.0, 25.0]
    from vbikit import study as st

    ref = st.Study(base=vbikit.load({"road": {"class": "A"}, "bridge": {"n_modes": 2}}),
                   axes={"simulation.speed": [15.0, 25.0]}, seeds=2, seed=4)
    assert table["road_seed"].tolist() == list(ref.road_seeds) * 2
    on_disk = vbikit.study(ref, out=tmp_path / "study")
    assert list(on_disk.columns) == list(table.columns)
    for c in table.columns:
        np.testing.assert_array_equal(on_disk[c].to_numpy(dtype=float), table[c].to_numpy(dtype=float), err_msg=c)
    with pytest.raises(ConfigError, match="give them in the study's"):
        vbikit.study(ref, seeds=3)


def test_optimize_equals_the_cli(tmp_path, capsys):
    """vbikit.optimize runs the PSO of ``vbikit optimize``: the same best weights and fitness."""
    out = tmp_path / "opt"
    capsys.readouterr()
    assert cli.main(["optimize", "--out", str(out), "--particles", "4", "--iterations", "2", "--landscape", "0",
                     "--road-class", "B"]) == 0
    best = json.loads((out / "best.json").read_text())
    opt = vbikit.optimize(particles=4, iterations=2, road_class="B")
    assert opt.controller == "lqr" and list(opt.parameters) == ["theta_1", "theta_2", "theta_3"]
    np.testing.assert_allclose(list(opt.parameters.values()), best["weights"], rtol=1e-12)
    assert opt.fitness == pytest.approx(best["fitness"], rel=1e-12) and opt.feasible == best["feasible"]
    assert_same(best["ratios"], opt.ratios)
    # the tuned scenario runs the tuned controller
    assert opt.scenario.controller.kind == "lqr"
    np.testing.assert_allclose(opt.scenario.controller.weights, best["weights"], rtol=1e-12)
    assert math.isfinite(opt.result.elapsed)
    with pytest.raises(ConfigError, match="pso_seed= .* or road_seed="):
        vbikit.optimize(seed=3)


@pytest.mark.parametrize("example, controller, names", [
    ("skyhook_comfort.toml", "skyhook", ["c_sky"]),
    ("half_car_optimize.toml", None, ["body_acceleration", "pitch_acceleration", "suspension_travel", "tire_deflection"]),
], ids=["hook-law", "multi-input-lqr"])
def test_optimize_hook_and_multi_input_equal_the_cli(example, controller, names, tmp_path, capsys):
    """The hook laws' damping and the multi-input LQR's weights: the PSO of ``vbikit optimize``, the same best."""
    out, path = tmp_path / "opt", ROOT / "examples" / example
    argv = ["optimize", "--out", str(out), "--particles", "3", "--iterations", "2", "--config", str(path)]
    assert cli.main(argv + (["--controller", controller] if controller else [])) == 0
    capsys.readouterr()
    best = json.loads((out / "best.json").read_text())
    opt = vbikit.optimize(path, controller=controller, particles=3, iterations=2)
    assert list(opt.parameters) == names
    assert_same(best.get("parameters", best.get("weights")), opt.parameters)
    assert_same(best["ratios"], opt.ratios)
    assert opt.fitness == pytest.approx(best["fitness"], rel=1e-12) and opt.feasible == best["feasible"]
    tuned = opt.scenario.controller
    if controller:
        assert tuned.kind == controller and tuned.c_sky == opt.parameters["c_sky"]
    else:
        assert tuned.kind == "lqr" and list(tuned.weights) == list(opt.parameters.values())


def test_front_door_docstring_examples():
    import doctest

    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in doctest.DocTestFinder().find(vbikit.api, "vbikit.api") if t.examples]
    for t in tests:
        runner.run(t)
    res = runner.summarize(verbose=False)
    assert res.failed == 0 and res.attempted >= 6
