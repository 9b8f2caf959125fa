"""Vehicles that brake, accelerate and stop from a scenario file (issue 24, items 1, 4 and 5): the TOML keys
([vehicle] and [[vehicles]] acceleration, speed_profile, stand_time, restart_acceleration; [simulation] t_end)
build the plan the API builds, round-trip, and reach `vbikit simulate --acceleration/--t-end`, a study axis and
`vbikit optimize`; bad input is one line and exit code 2."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from strict_json import strict_load_all

import vbikit
from vbikit import bridge, cli, config, motion, simulate, study, system, tuning, vehicle
from vbikit.errors import ConfigError

#: A short, coarse case: 20 m span (the paper's section), 2 modes, dt = 2 ms, a smooth or light road.
BASE = """
[bridge]
length = 20
n_modes = 2
[road]
{road}
[simulation]
speed = 15
dt = 2e-3
x_start = -2
{sim}
"""


def _scenario(vehicle_text: str, road: str = "smooth = true", sim: str = "") -> str:
    return BASE.format(road=road, sim=sim) + vehicle_text


def run(argv, capsys):
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_braking_vehicle_from_toml_is_the_api_plan():
    """[vehicle] acceleration: the plan of config.build_plan is simulate.prepare's of the same SpeedProfile, and
    its positions are the closed form x0 + v0 t + a t^2 / 2 until the stop; t_end ends the record of a stand."""
    s = config.loads(_scenario("[vehicle]\nacceleration = -6.0\nstand_time = 1.5\nrestart_acceleration = 2.0\n",
                               sim="t_end = 7.0"))
    p = s.fleet[0]
    assert p.motion == motion.SpeedProfile(speed=15.0, acceleration=-6.0, stand_time=1.5, restart_acceleration=2.0)
    plan = config.build_plan(s)
    beam = s.bridge.beam()
    ref_sys = system.coupled_system(beam, vehicle.QuarterCar(), n_modes=2, motion=p.motion)
    ref = simulate.prepare(ref_sys, 2e-3, x_start=-2.0, t_after=1.0, t_end=7.0)
    np.testing.assert_array_equal(plan.t, ref.t)
    np.testing.assert_array_equal(plan.X, ref.X)
    np.testing.assert_array_equal(plan.x_c, ref.x_c)
    t = plan.t
    stop = 15.0 / 6.0  # stands at x = -2 + 15^2 / 12 = 16.75 m from t = 2.5 s to 4 s, then 2 m/s^2
    x_stop = -2.0 + 15.0**2 / 12.0
    tb = np.minimum(t, stop)
    x = np.where(t <= stop + 1.5, -2.0 + 15.0 * tb - 3.0 * tb**2, x_stop + np.maximum(t - stop - 1.5, 0) ** 2)
    np.testing.assert_allclose(plan.x_c, x, rtol=0, atol=1e-9)
    # it leaves the 20 m span at x_stop + (t - 4)^2 = 20 m, then t_after = 1 s (t_end = 7 s is later)
    assert plan.t[-1] == pytest.approx(4.0 + math.sqrt(20.0 - x_stop) + 1.0, abs=2e-3)


def test_a_convoy_with_a_speed_profile_copies_it_to_every_copy():
    """[[vehicles]] count = 2 with a speed_profile: each copy follows the profile's x-v law from its own start
    (the same plan as system.Placed(motion=...) in the API); the car behind at constant speed keeps it."""
    prof = "speed_profile = [[0.0, 20.0], [15.0, 10.0]]\n"
    text = _scenario(f"[[vehicles]]\nmodel = \"half-car\"\nx_start = -1.0\ncount = 2\nheadway = 12.0\n{prof}"
                     "[[vehicles]]\nmodel = \"quarter-car\"\nx_start = -40.0\nspeed = 12.0\n", sim="t_end = 20")
    s = config.loads(text)
    sp = motion.SpeedProfile(points=((0.0, 20.0), (15.0, 10.0)))
    fleet = s.fleet
    assert [p.motion for p in fleet] == [sp, sp, None]
    assert [p.x_start for p in fleet] == [-1.0, -13.0, -40.0]
    assert fleet[0].speed == 20.0 and fleet[2].speed == 12.0
    plan = config.build_plan(s)
    ref_sys = system.coupled_system(s.bridge.beam(), n_modes=2, fleet=[
        system.Placed(vehicle.HalfCar(), -1.0, 20.0, motion=sp), system.Placed(vehicle.HalfCar(), -13.0, 20.0, motion=sp),
        system.Placed(vehicle.QuarterCar(), -40.0, 12.0)])
    ref = simulate.prepare(ref_sys, 2e-3, x_start=-1.0, t_after=1.0, t_end=20.0)
    np.testing.assert_array_equal(plan.X, ref.X)
    # v^2 linear in x over [0, 15] m for the front axle of each half car (columns 0 and 2), constant after
    V = plan.V
    for j in (0, 2):
        on = (plan.X[:, j] > 0.0) & (plan.X[:, j] < 15.0)
        assert on.sum() > 100
        np.testing.assert_allclose(V[on, j] ** 2, 400.0 - 20.0 * plan.X[on, j], rtol=1e-9)
        np.testing.assert_allclose(V[plan.X[:, j] > 15.0, j], 10.0, rtol=1e-12)
    np.testing.assert_allclose(plan.X[:, 4], -40.0 + 12.0 * plan.t, atol=1e-9)


def test_acceleration_zero_builds_what_a_constant_speed_scenario_builds():
    """acceleration = 0 (given) and no profile: the same objects (no motion, the one-wheel system) and the same
    plan, bit for bit; the key is not written back."""
    a = config.loads(_scenario("[vehicle]\n"))
    b = config.loads(_scenario("[vehicle]\nacceleration = 0.0\n"))
    assert a == b and b.fleet == a.fleet and b.fleet[0].motion is None
    sa, sb = config.build_system(a), config.build_system(b)
    assert sb.single and sb.motion is None
    pa, pb = config.build_plan(a, sa), config.build_plan(b, sb)
    np.testing.assert_array_equal(pa.x_c, pb.x_c)
    np.testing.assert_array_equal(pa.outputs.C, pb.outputs.C)
    assert "acceleration" not in config.to_dict(b)["vehicle"]
    assert "acceleration" not in config.to_dict(b, full=True)["vehicle"]


@pytest.mark.parametrize("text", [
    _scenario("[vehicle]\nacceleration = -2.5\nstand_time = 3.0\nrestart_acceleration = 1.0\n", sim="t_end = 9.5"),
    _scenario("[vehicle]\nspeed_profile = [[0.0, 15.0], [10.0, 0.0], [12.0, 5.0]]\nstand_time = 2.0\n"),
    _scenario("[[vehicles]]\nmodel = \"half-car\"\nx_start = -1.0\ncount = 2\nheadway = 12.0\n"
              "speed_profile = [[0.0, 20.0], [15.0, 10.0]]\n[[vehicles]]\nx_start = -40.0\nspeed = 12.0\n"
              "acceleration = 0.5\n"),
])
def test_the_motion_keys_round_trip(text):
    """to_toml / to_dict write the keys that are set (and only those) and read back to an equal scenario that
    builds the same plan; full = True too; get_value and with_values read and set them by their dotted keys."""
    s = config.loads(text)
    for full in (False, True):
        back = config.loads(config.to_toml(s, full=full))
        assert back.fleet == s.fleet
        np.testing.assert_array_equal(config.build_plan(back).X, config.build_plan(s).X)
    assert config.loads(config.to_toml(s)) == s
    assert config.from_dict(config.to_dict(s)) == s
    d = config.to_dict(s)
    tables = d["vehicles"] if s.vehicles else [d["vehicle"]]
    for t in tables:
        assert "stand_time" not in t or math.isfinite(t["stand_time"])  # the default (inf) is not written
        for k, default in (("acceleration", 0.0), ("restart_acceleration", 0.0)):
            assert t.get(k, None) != default
    key = "vehicles.2.acceleration" if s.vehicles else "vehicle.acceleration"
    got = config.get_value(s, key)
    assert got == (0.5 if s.vehicles else s.vehicle.acceleration)
    if not (s.vehicle.speed_profile is not None):
        s2 = config.with_values(s, {key: -1.0})
        assert config.get_value(s2, key) == -1.0
        assert next(p for p in s2.fleet[::-1] if p.motion is not None).motion.acceleration == -1.0


def test_simulate_acceleration_and_t_end_flags(tmp_path, capsys):
    """`vbikit simulate --acceleration A --t-end T`: the vehicle of a constant-speed scenario brakes to a stand on
    the span, the record ends at T, the summary says so and histories.csv's position column follows x(t); the
    numbers are the API's with the same overrides and the scenario file's with the same keys."""
    cfg = tmp_path / "s.toml"
    cfg.write_text(_scenario("[vehicle]\n", road="class = \"A\"\nn_harmonics = 50"))
    out = tmp_path / "o"
    code, text, err = run(["simulate", "--config", str(cfg), "--acceleration", "-9", "--t-end", "4", "--out",
                           str(out)], capsys)
    assert code == 0, err
    assert "Crossing at 15 m/s at t = 0, braking at -9 m/s^2" in text
    summ = strict_load_all(out)["summary.json"]
    hist = np.genfromtxt(out / "histories.csv", delimiter=",", names=True)
    t, x = hist["t_s"], hist["x_c_m"]
    stop = 15.0 / 9.0
    tb = np.minimum(t, stop)
    np.testing.assert_allclose(x, -2.0 + 15.0 * tb - 4.5 * tb**2, rtol=0, atol=6e-5)  # (6 digits written)
    assert t[-1] == pytest.approx(4.0) and x[-1] == pytest.approx(-2.0 + 12.5, abs=1e-5)  # stands at 10.5 m
    assert hist["on_bridge"][-1] == 1
    api = vbikit.simulate(str(cfg), acceleration=-9.0, t_end=4.0).summary()
    settings = summ.pop("settings")  # (the file also records every setting of the run)
    assert settings["vehicle"]["acceleration"] == -9.0 and settings["simulation"]["t_end"] == 4.0
    assert json.loads(json.dumps(api)) == summ
    cfg2 = tmp_path / "s2.toml"
    cfg2.write_text(_scenario("[vehicle]\nacceleration = -9.0\n", road="class = \"A\"\nn_harmonics = 50",
                              sim="t_end = 4.0"))
    code, text2, _ = run(["simulate", "--config", str(cfg2), "--json"], capsys)
    assert code == 0 and json.loads(text2)["rms"] == summ["rms"]


def test_acceleration_flag_on_a_fleet_sets_the_tables_without_their_own(tmp_path, capsys):
    """--acceleration on [[vehicles]]: as --speed sets simulation.speed for the tables without a speed, it sets the
    acceleration of the tables without their own acceleration or speed_profile; none left: refused."""
    text = _scenario("[[vehicles]]\nx_start = -1.0\n[[vehicles]]\nx_start = -20.0\nacceleration = 1.0\n"
                     "[[vehicles]]\nx_start = -35.0\nspeed_profile = [[0.0, 15.0], [10.0, 10.0]]\n")
    s = config.loads(text)
    over = config.acceleration_values(s, -2.0, "--acceleration")
    assert over == {"vehicles.1.acceleration": -2.0}
    s2 = config.with_values(s, over)
    assert [p.motion.acceleration if p.motion.points is None else None for p in s2.fleet] == [-2.0, 1.0, None]
    cfg = tmp_path / "f.toml"
    cfg.write_text(text.replace("[[vehicles]]\nx_start = -1.0\n", "[[vehicles]]\nx_start = -1.0\nacceleration = 0.5\n"))
    code, out, err = run(["simulate", "--config", str(cfg), "--acceleration", "-2"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "gives its own acceleration or speed_profile" in err


def test_a_study_over_acceleration_runs_each_point_as_simulate_does():
    """vehicle.acceleration as a study axis: each point's metrics are the crossing's of `vbikit simulate` with that
    acceleration (the same numbers), acceleration 0 the constant-speed crossing's; braking keeps the load on the
    span longer, so the midspan RMS grows."""
    text = _scenario("[vehicle]\n", road="class = \"A\"\nn_harmonics = 50")
    s = config.loads(text)
    df = vbikit.study(s, axes={"vehicle.acceleration": [0.0, -2.0, -4.0]})
    assert list(df["vehicle.acceleration"]) == [0.0, -2.0, -4.0]
    for a, row in zip((0.0, -2.0, -4.0), df.itertuples()):
        seed = {"road.seed": int(row.road_seed)}
        run_ = vbikit.simulate(s, acceleration=a, values=seed) if a else vbikit.simulate(s, values=seed)
        assert row.rms_body_acceleration == pytest.approx(float(run_.rms()["body_acceleration"][0]), rel=1e-12)
    mid = df["rms_bridge_midspan_displacement"].to_numpy()
    assert mid[0] < mid[1] < mid[2]
    # a fleet's vehicles by their table: vehicles.<i>.acceleration
    f = config.loads(_scenario("[[vehicles]]\nx_start = -1.0\n[[vehicles]]\nx_start = -25.0\n"))
    st = study.Study(base=f, axes={"vehicles.2.acceleration": [-1.0, 1.0]})
    assert [p.scenario.fleet[1].motion.acceleration for p in st.points] == [-1.0, 1.0]
    assert all(p.scenario.fleet[0].motion is None for p in st.points)


def test_optimize_tunes_the_lqr_of_a_braking_car():
    """`vbikit optimize` on a braking scenario: the tuning's crossing is the braking one and the swarm finds
    finite, feasible weights; the best scenario keeps the acceleration."""
    s = config.loads(_scenario("[vehicle]\nacceleration = -2.0\n", road="class = \"C\"\nn_harmonics = 50"))
    opt = vbikit.optimize(s, particles=2, iterations=1)
    assert math.isfinite(opt.fitness) and opt.fitness < 3.0  # H = 3 is the passive car's
    assert opt.scenario.vehicle.acceleration == -2.0
    prob = tuning.tuning_problem(s)
    assert prob.plan.system.motion is not None and not prob.plan.system.single


BAD = [
    ("[vehicle]\nspeed_profile = [[0.0, 15.0], [0.0, 10.0]]\n", "", "vehicle.speed_profile positions must increase"),
    ("[vehicle]\nspeed_profile = [[0.0, 15.0], [10.0, -1.0]]\n", "", "vehicle.speed_profile speed -1 m/s"),
    ("[[vehicles]]\nx_start = -1\nspeed_profile = [[5.0, 15.0], [4.0, 10.0]]\n", "", "vehicles.1.speed_profile"),
    ("[vehicle]\nacceleration = -60.0\n", "", "before it reaches the span"),
    ("[[vehicles]]\nx_start = -1.0\n[[vehicles]]\nx_start = -30.0\nacceleration = -5.0\n", "",
     "vehicles.2.acceleration = -5.0 m/s^2 stops vehicle 2"),
    ("[vehicle]\nacceleration = -1.0\nspeed_profile = [[0.0, 15.0], [10.0, 10.0]]\n", "", "not both"),
    ("[[vehicles]]\nspeed = 10.0\nspeed_profile = [[0.0, 15.0], [10.0, 10.0]]\n", "", "vehicles.1.speed = 10.0"),
    ("[vehicle]\nacceleration = -1.0\nstand_time = -2.0\n", "", "vehicle.stand_time = -2.0 s must be > 0"),
    ("[[vehicles]]\nstand_time = 0.0\n", "", "vehicles.1.stand_time = 0.0 s must be > 0"),
    ("[vehicle]\nrestart_acceleration = -1.0\n", "", "vehicle.restart_acceleration = -1.0"),
    ("[vehicle]\nspeed_profile = 3\n", "", "speed_profile = 3 must be a list of [x, v] pairs"),
    ("[vehicle]\nspeed_profile = [[5.0, 0.0], [10.0, 5.0]]\n", "", "vehicle.speed_profile: speed 0 m/s before"),
    ("[vehicle]\n", "t_end = -1.0", "simulation.t_end = -1.0"),
]


@pytest.mark.parametrize("vehicle_text, sim, fragment", BAD)
def test_bad_motion_input_is_one_line_and_exit_2(tmp_path, capsys, vehicle_text, sim, fragment):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(_scenario(vehicle_text, sim=sim))
    code, out, err = run(["simulate", "--config", str(cfg)], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1, err
    assert lines[0].startswith("vbikit: error:") and fragment in lines[0], lines[0]
    with pytest.raises(ConfigError, match="speed_profile|acceleration|stand_time|t_end|speed"):
        config.loads(_scenario(vehicle_text, sim=sim))


@pytest.mark.parametrize("argv, fragment", [
    (["--acceleration", "-60"], "vehicle.acceleration = -60.0 m/s^2 stops the vehicle at x = -0.125 m"),
    (["--t-end", "0"], "simulation.t_end = 0.0"),
])
def test_bad_motion_flags_are_one_line_and_exit_2(tmp_path, capsys, argv, fragment):
    cfg = tmp_path / "s.toml"
    cfg.write_text(_scenario("[vehicle]\n"))
    code, out, err = run(["simulate", "--config", str(cfg), *argv], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and fragment in lines[0], err


def test_speed_or_acceleration_flags_over_a_profile_are_refused(tmp_path, capsys):
    cfg = tmp_path / "p.toml"
    cfg.write_text(_scenario("[vehicle]\nspeed_profile = [[0.0, 15.0], [10.0, 10.0]]\n"))
    for flag in (["--speed", "12"], ["--acceleration", "-1"]):
        code, out, err = run(["simulate", "--config", str(cfg), *flag], capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1 and "speed_profile" in err, err


def test_prepare_refuses_a_vehicle_that_never_crosses_the_api_way():
    """The API's own check (simulate.prepare) says the same as the scenario's."""
    beam = bridge.Beam.rectangular(20.0, 9.8, 1.8, 2500.0, 7e9, *bridge.support_preset("paper"))
    s = system.coupled_system(beam, vehicle.QuarterCar(), n_modes=2,
                              motion=motion.SpeedProfile(speed=15.0, acceleration=-60.0))
    with pytest.raises(Exception, match="before it reaches the span.*never crosses"):
        simulate.prepare(s, 2e-3, x_start=-2.0)


def test_the_braking_truck_example_stops_on_the_deck_and_settles_at_the_static_deflection():
    """examples/braking_truck.toml keeps its header's promise: the axles follow x0 + v0 t + a t^2 / 2 to the stop
    (front axle at 30 m after 5 s), the record runs to t_end = 15 s, and the midspan deflection over its last 5 s
    is on average the static one under the standing truck (bridge.static_influence; measured 2.3e-4 apart, 5
    modes; the truck rocks on its suspension after the stop, lightly damped, so the last sample is within 1 %)."""
    from pathlib import Path

    run_ = vbikit.simulate(Path(__file__).resolve().parents[1] / "examples" / "braking_truck.toml")
    plan, s = run_.plan, run_.scenario
    t = plan.t
    tb = np.minimum(t, 5.0)
    wheelbase = -float(np.min(s.fleet[0].vehicle.matrices().offsets))
    np.testing.assert_allclose(plan.X[:, 0], -20.0 + 20.0 * tb - 2.0 * tb**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(plan.X[:, 1], plan.X[:, 0] - wheelbase, rtol=0, atol=1e-9)
    assert t[-1] == pytest.approx(15.0) and plan.X[-1, 0] == pytest.approx(30.0)
    loads = s.fleet[0].vehicle.matrices().loads
    w_static = float((bridge.static_influence(s.bridge.beam(), "displacement", [s.bridge.length / 2], plan.X[-1])
                      @ loads)[0])
    w = run_.histories["bridge_midspan_displacement"][0]
    assert float(np.mean(w[-int(5.0 / plan.dt):])) == pytest.approx(w_static, rel=2e-3)
    assert w[-1] == pytest.approx(w_static, rel=1e-2)
    assert abs(w.min()) > abs(w_static)  # the braking truck's dynamic overshoot before it settles


def test_the_memory_guard_counts_the_record_of_a_vehicle_that_stands():
    """study.crossing_memory (the guard of simulate and study): a vehicle that stands on the span is recorded to
    t_end (or its stop plus 5 s), not for the constant-speed crossing's time, and the message names t_end."""
    s = config.loads(_scenario("[vehicle]\nacceleration = -9.0\n", sim="t_end = 100.0"))
    m = study.crossing_memory(s, 1, 10, False)
    assert m.steps == pytest.approx(100.0 / 2e-3 + 1.0)
    assert "simulation.t_end = 100.0 s" in m.driver
    s2 = config.loads(_scenario("[vehicle]\nacceleration = -9.0\n"))
    plan = config.build_plan(s2)
    m2 = study.crossing_memory(s2, 1, 10, False)
    assert m2.steps == pytest.approx(plan.nt, abs=1.0)  # stop (15 / 9 s) + 5 s, as simulate.prepare ends it
    const = config.loads(_scenario("[vehicle]\n"))
    assert study.crossing_memory(const, 1, 10, False).steps == pytest.approx(22.0 / 15.0 / 2e-3 + 1.0 + 1.0 / 2e-3)


def test_the_paper_case_study_refuses_a_braking_car(tmp_path, capsys):
    """`vbikit paper` is the constant-speed case study (its roads are sampled at simulation.speed): refused."""
    cfg = tmp_path / "p.toml"
    cfg.write_text("[vehicle]\nacceleration = -1.0\n")
    code, out, err = run(["paper", "--config", str(cfg), "--quick", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "vehicle.acceleration: vbikit paper" in err, err
    assert not (tmp_path / "r").exists()


def test_optimize_command_on_a_braking_scenario_writes_a_best_scenario_that_brakes(tmp_path, capsys):
    """`vbikit optimize` (a tiny swarm, no landscape) on a braking car: exit 0, strict JSON, and best.toml is the
    braking scenario with the tuned weights (it reruns with `vbikit simulate`)."""
    cfg = tmp_path / "o.toml"
    cfg.write_text(_scenario("[vehicle]\nacceleration = -2.0\n", road="class = \"C\"\nn_harmonics = 50"))
    out = tmp_path / "opt"
    code, text, err = run(["optimize", "--config", str(cfg), "--out", str(out), "--particles", "2", "--iterations",
                           "1", "--landscape", "0", "--quiet"], capsys)
    assert code == 0, err
    files = strict_load_all(out)
    assert math.isfinite(files["best.json"]["fitness"]) and files["best.json"]["feasible"] in (True, False)
    best = config.load(out / "best.toml")
    assert best.vehicle.acceleration == -2.0 and best.controller.kind == "lqr"
    code, text, err = run(["simulate", "--config", str(out / "best.toml"), "--json"], capsys)
    assert code == 0, err


def test_speed_profile_points_as_a_study_axis():
    """vehicle.speed_profile as an axis (each value a list of [x, v] points): each point is the crossing of that
    profile (the same numbers as `vbikit simulate` with it), and the profile changes the result."""
    s = config.loads(_scenario("[vehicle]\n", road="class = \"A\"\nn_harmonics = 50"))
    profiles = [[[0.0, 15.0], [20.0, 10.0]], [[0.0, 15.0], [20.0, 5.0]]]
    df = vbikit.study(s, axes={"vehicle.speed_profile": profiles})
    mid = df["rms_bridge_midspan_displacement"].to_numpy()
    assert abs(mid[0] / mid[1] - 1.0) > 1e-2  # (measured 2.4 %)
    for row, prof in zip(df.itertuples(), profiles):
        one = vbikit.simulate(s, values={"vehicle.speed_profile": prof, "road.seed": int(row.road_seed)})
        assert row.rms_bridge_midspan_displacement == pytest.approx(
            float(one.rms()["bridge_midspan_displacement"][0]), rel=1e-12)


def test_one_vehicles_table_that_brakes_is_the_vehicle_table_that_brakes():
    """A single [[vehicles]] table with an acceleration builds the plan of [vehicle] with it (config.one_vehicle
    writes it so), positions and speeds bit for bit."""
    a = config.loads(_scenario("[[vehicles]]\nx_start = -3.0\nspeed = 12.0\nacceleration = -1.5\n"))
    b = config.one_vehicle(a)
    assert not b.vehicles and b.vehicle.acceleration == -1.5 and b.simulation.speed == 12.0
    pa, pb = config.build_plan(a), config.build_plan(b)
    np.testing.assert_array_equal(pa.X, pb.X)
    np.testing.assert_array_equal(pa.V, pb.V)
    np.testing.assert_allclose(pa.V[:, 0], np.maximum(12.0 - 1.5 * pa.t, 0.0), rtol=0, atol=1e-12)
