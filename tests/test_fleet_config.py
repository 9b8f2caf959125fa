"""Several vehicles in a scenario: [[vehicles]], the convoy shorthand, lift_off; through config, CLI and study.

Bad input is one line on stderr and exit code 2, before any work (no output folder written).
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from vbikit import cli, config, simulate, study, vehicle
from vbikit.errors import ConfigError, ParameterError

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: A short, cheap base: 3 modes, no free vibration after the crossing.
FAST = "[bridge]\nn_modes = 3\n[simulation]\nt_after = 0.0\n"


def fast(sim=""):
    """The cheap base with more ``[simulation]`` lines."""
    return FAST + sim


TWO_VEHICLES = """
[[vehicles]]
model = "quarter-car"
b_s = 300
[[vehicles]]
model = "moving-force"
P = 2e4
x_start = -20
speed = 25
"""
TWO = FAST + TWO_VEHICLES


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@dataclass(frozen=True)
class AxleForces:
    """A test vehicle with list-valued parameters: constant forces ``P`` (N) at ``axles`` (m from the front)."""

    axles: tuple = (0.0, -3.0)
    P: tuple = (1e4, 2e4)

    def __post_init__(self):
        if len(self.P) != len(self.axles):
            raise ParameterError(f"vehicle.P must have one value per axle ({len(self.axles)}); got {len(self.P)}")
        if any(b >= a for a, b in zip(self.axles, self.axles[1:])):
            raise ParameterError(f"vehicle.axles = {list(self.axles)!r} must be ordered front to rear (decreasing)")

    def matrices(self, gravity=True, g=vehicle.G):
        z = np.zeros((0, 0))
        n = len(self.axles)
        return vehicle.VehicleMatrices(M=z, C=z, K=z, wheels=(None,) * n,
                                       offsets=np.asarray(self.axles, float) - self.axles[0], k_u=np.zeros(n),
                                       c_u=np.zeros(n), actuators=z, loads=np.asarray(self.P, float),
                                       accelerations=(), suspensions=z, suspension_wheel=(), dof_names=())


@pytest.fixture
def axle_forces(monkeypatch):
    monkeypatch.setitem(vehicle.VEHICLE_MODELS, "axle-forces", AxleForces)


# ---------------------------------------------------------------- the schema


def test_vehicles_defaults_and_convoy_positions():
    s = config.loads("""
[simulation]
speed = 18
x_start = -2
[[vehicles]]
model = "quarter-car"
[[vehicles]]
model = "moving-force"
P = 1e4
x_start = -20
speed = 25
count = 3
headway = 12.5
""")
    fleet = s.fleet
    assert [type(p.vehicle).__name__ for p in fleet] == ["QuarterCar"] + ["MovingForce"] * 3
    # the first starts at simulation.x_start and runs at simulation.speed; copy k is k * headway behind
    assert [p.x_start for p in fleet] == [-2.0, -20.0, -32.5, -45.0]
    assert [p.speed for p in fleet] == [18.0, 25.0, 25.0, 25.0]
    assert s.simulation.lift_off is False  # the linear model (the paper's) unless asked
    sy = config.build_system(s)
    assert sy.vehicle.n_wheels == 4 and list(sy.wheel_speeds) == [18.0, 25.0, 25.0, 25.0]
    np.testing.assert_array_equal(sy.vehicle.offsets, [0.0, -18.0, -30.5, -43.0])
    plan = config.build_plan(s, sy)
    assert plan.x_start == -2.0 and plan.lift_off is False
    # the record runs until the last force leaves the span (t_after = 1 s default)
    assert plan.t[-1] == pytest.approx((45.0 + 45.0) / 25.0 + 1.0, abs=plan.dt)


def test_round_trip_through_toml_and_settings():
    s = config.loads(TWO)
    assert config.loads(config.to_toml(s)) == s
    d = config.to_dict(s)
    assert "vehicle" not in d and [t["model"] for t in d["vehicles"]] == ["quarter-car", "moving-force"]
    full = config.to_dict(s, full=True)
    assert full["vehicles"][0] == {"model": "quarter-car", "m_s": 1460.0, "m_u": 80.0, "k_s": 2.944e4, "c_s": 8760.0,
                                   "b_s": 300.0, "k_u": 2.5e6, "c_u": 700.0, "x_start": 0.0, "speed": 20.0,
                                   "count": 1}
    again = config.loads(config.to_toml(s, full=True))
    assert again.fleet == s.fleet and config.from_dict(json.loads(json.dumps(full))).fleet == s.fleet


def test_lift_off_round_trips_and_reaches_the_plan():
    s = config.with_values(config.loads(TWO), {"simulation.lift_off": True})
    assert config.loads(config.to_toml(s)).simulation.lift_off is True
    assert config.build_plan(s).lift_off is True
    with pytest.raises(ConfigError, match=r"lift_off = 1 must be true or false"):
        config.loads("[simulation]\nlift_off = 1\n")


def test_get_and_with_values_per_vehicle():
    s = config.loads(TWO)
    assert config.get_value(s, "vehicles.2.speed") == 25.0
    assert config.get_value(s, "vehicles.1.speed") == 20.0  # simulation.speed
    assert config.get_value(s, "vehicles.1.b_s") == 300.0 and config.get_value(s, "vehicles.1.k_s") == 2.944e4
    assert config.get_value(s, "vehicles.2.count") == 1
    s2 = config.with_values(s, {"vehicles.2.speed": 30, "vehicles.1.c_s": 5000, "simulation.speed": 22})
    assert [p.speed for p in s2.fleet] == [22.0, 30.0] and s2.fleet[0].vehicle.c_s == 5000.0
    one = config.loads("[[vehicles]]\nmodel = 'moving-mass'\nspeed = 15\n")
    assert config.with_values(one, {"vehicle.m": 900}).fleet[0].vehicle.m == 900.0  # the only vehicle
    with pytest.raises(ConfigError, match=r"'vehicles.7.speed': vehicle 7 does not exist; this scenario has 2"):
        config.with_values(s, {"vehicles.7.speed": 10})
    with pytest.raises(ConfigError, match=r"name one, e.g. 'vehicles.1.b_s'"):
        config.with_values(s, {"vehicle.b_s": 10})
    with pytest.raises(ConfigError, match=r"one \[vehicle\] table, not \[\[vehicles\]\]"):
        config.with_values(config.load(), {"vehicles.1.speed": 10})


def test_one_vehicles_table_is_the_vehicle_section():
    """One [[vehicles]] quarter car with its own start and speed runs exactly as [vehicle] with those settings."""
    a = config.loads(FAST + "[road]\nclass = 'B'\n[[vehicles]]\nb_s = 200\nspeed = 25\nx_start = -5\n")
    b = config.loads("[bridge]\nn_modes = 3\n[road]\nclass = 'B'\n[vehicle]\nb_s = 200\n"
                     "[simulation]\nt_after = 0.0\nspeed = 25\nx_start = -5\n")
    ra, rb = (simulate.simulate(config.build_plan(s), config.build_road(s)) for s in (a, b))
    assert ra.names == rb.names and "tire_force" in ra.names
    for k in ra.names:
        np.testing.assert_array_equal(ra.rms()[k], rb.rms()[k])


def test_moving_forces_superpose():
    """Deck response of two moving forces at different speeds = the sum of each alone (linear, exact)."""
    base = fast("dt = 0.002\n") + "[road]\nsmooth = true\n"
    both = config.loads(base + "[[vehicles]]\nmodel='moving-force'\nP=1e4\nspeed=20\n"
                               "[[vehicles]]\nmodel='moving-force'\nP=3e4\nspeed=27\nx_start=-15\n")
    alone = [config.loads(base + "[[vehicles]]\nmodel='moving-force'\nP=1e4\nspeed=20\n"),
             config.loads(base + "[[vehicles]]\nmodel='moving-force'\nP=3e4\nspeed=27\nx_start=-15\n")]
    key = "bridge_midspan_displacement"
    h = simulate.simulate(config.build_plan(both), None, store=[key]).histories[key][0]
    parts = [simulate.simulate(config.build_plan(s), None, store=[key]).histories[key][0] for s in alone]
    n = min(p.size for p in parts)  # each alone stops when it leaves; compare while both records run
    assert n > 100 and abs(h[:n]).max() > 1e-5
    np.testing.assert_allclose(h[:n], parts[0][:n] + parts[1][:n], rtol=0, atol=1e-9 * abs(h).max())


# ---------------------------------------------------------------- bad input, through the CLI


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD = [
    # (the scenario, what the one error line must say)
    (FAST + "[vehicle]\n[[vehicles]]\n", "give [vehicle] (one vehicle) or [[vehicles]] (several), not both"),
    (FAST + "[[vehicles]]\n[[vehicles]]\nmodel='moving-force'\n", "vehicles.2.x_start is missing"),
    (FAST + "[[vehicles]]\n[[vehicles]]\nx_start = 50\n",
     "vehicles.2.x_start = 50.0 m is at or beyond the end of the span (L = 45 m): vehicle 2 never reaches the bridge"),
    (FAST + "[[vehicles]]\nx_start = -3\n[[vehicles]]\nmodel='moving-force'\nx_start = -3\n",
     "vehicles.1 and vehicles.2 overlap at the start"),
    (FAST + "[[vehicles]]\nx_start = -10\n[[vehicles]]\nx_start = 0\ncount = 3\nheadway = 5\n",
     "vehicles.1 and vehicles.2 (copy 3 of 3) overlap at the start"),
    (FAST + "[[vehicles]]\ncount = 0\n", "vehicles.1.count = 0 must be an integer >= 1"),
    (FAST + "[[vehicles]]\ncount = 2.5\nheadway = 10\n", "vehicles.1.count = 2.5 must be an integer >= 1"),
    (FAST + "[[vehicles]]\ncount = 2\n", "vehicles.1.count = 2 needs vehicles.1.headway"),
    (FAST + "[[vehicles]]\ncount = 2\nheadway = -4\n", "vehicles.1.headway = -4.0 must be > 0 m"),
    (FAST + "[[vehicles]]\nspeed = 0\n", "vehicles.1.speed = 0.0 must be > 0 m/s"),
    (FAST + "[[vehicles]]\nmodel = 'quater-car'\n",
     "vehicles.1.model = 'quater-car' is unknown (did you mean 'quarter-car'?)"),
    (FAST + "[vehicle]\nmodel = 'truk'\n", "vehicle.model = 'truk' is unknown"),
    (FAST + "[[vehicles]]\nk_ss = 1\n", "unknown key 'vehicles.1.k_ss' (did you mean 'k_s'?)"),
    (FAST + "[[vehicles]]\nm_s = -1\n", "vehicles.1.m_s = -1.0 must be > 0 kg"),
    (FAST + "[vehicles]\nmodel = 'quarter-car'\n", "[vehicles] must be an array of tables"),
    (FAST + "[[vehicles]]\n[[vehicles]]\nx_start = -20\nspeed = 30\n[controller]\nkind = 'lqr'\n",
     "controller.design = 'coupled' places every vehicle on the bridge at once"),
    (FAST + "[vehicle]\nmodel = 'moving-mass'\n[controller]\nkind = 'lqr'\n",
     "controller.kind = 'lqr' needs a vehicle with actuators; vehicle.model = 'moving-mass'"),
    (FAST + "[[vehicles]]\nmodel = 'moving-force'\n[controller]\nkind = 'lqr'\n",
     "controller.kind = 'lqr' needs a vehicle with actuators; vehicles.1.model = 'moving-force'"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_fleet_input_is_one_line_and_exit_2(tmp_path, capsys, text, message):
    cfg = _write(tmp_path, text)
    out = tmp_path / "out"
    code, stdout, err = run(["simulate", "--config", cfg, "--out", out], capsys)
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and err.startswith("vbikit: error: ")
    assert message in err
    assert not out.exists()  # checked before any work


def test_list_parameters_pass_through_and_name_the_table(tmp_path, capsys, axle_forces):
    """List-valued model parameters (a multi-axle model's axles, per-axle values) reach the model as given;
    its errors name the key as the file does (vehicles.<i>.<key> or vehicle.<key>)."""
    s = config.loads(FAST + "[[vehicles]]\nmodel = 'axle-forces'\naxles = [1.0, -2.0, -4.0]\nP = [1e4, 2e4, 5e3]\n"
                            "[[vehicles]]\nmodel='moving-force'\nx_start = -12\n")
    assert s.fleet[0].vehicle.axles == (1.0, -2.0, -4.0)
    assert config.loads(config.to_toml(s)) == s and config.loads(config.to_toml(s, full=True)).fleet == s.fleet
    assert config.build_system(s).vehicle.n_wheels == 4
    for text, message in [
        ("[[vehicles]]\nmodel = 'axle-forces'\nP = [1e4, 2e4, 3e4]\n",
         "vehicles.1.P must have one value per axle (2); got 3"),
        ("[[vehicles]]\nmodel = 'moving-force'\n[[vehicles]]\nmodel = 'axle-forces'\nx_start = -9\naxles = [0, 2]\n",
         "vehicles.2.axles = [0.0, 2.0] must be ordered front to rear"),
        ("[vehicle]\nmodel = 'axle-forces'\naxles = [0, 2]\n", "vehicle.axles = [0.0, 2.0] must be ordered front"),
        ("[[vehicles]]\nmodel = 'axle-forces'\naxles = [0, 'a']\n", "vehicles.1.axles[1] = 'a' must be a number"),
        # a convoy whose headway is shorter than the vehicle (3 m front to rear axle)
        ("[[vehicles]]\nmodel = 'axle-forces'\ncount = 2\nheadway = 2\n",
         "vehicles.1.headway = 2.0 m must exceed the vehicle's length (3 m front to rear axle)"),
        # the rear axle of vehicle 1 (x = -3 m) is where vehicle 2 starts
        ("[[vehicles]]\nmodel = 'axle-forces'\n[[vehicles]]\nmodel = 'moving-force'\nx_start = -3\n",
         "vehicles.1 and vehicles.2 overlap at the start (axles over [-3, 0] m and [-3, -3] m)"),
    ]:
        code, stdout, err = run(["simulate", "--json", "--config", _write(tmp_path, FAST + text)], capsys)
        assert (code, stdout) == (2, "") and err.count("\n") == 1 and message in err, err


def test_lqr_of_several_vehicles_and_pso_quarter_car_only(tmp_path, capsys):
    """The LQR of several vehicles at different speeds is the vehicle-only design (each vehicle its own,
    tests/test_one_loop.py); the coupled one is one line; the tuning stays the quarter car's."""
    cfg = _write(tmp_path, TWO)
    code, _, err = run(["simulate", "--config", cfg, "--controller", "lqr"], capsys)
    assert code == 2 and "use controller.design = 'vehicle'" in err
    out = tmp_path / "pso"
    code, _, err = run(["optimize", "--config", cfg, "--out", out, "--iterations", "1"], capsys)
    assert code == 2 and err.count("\n") == 1 and "vbikit optimize tunes the controller of one vehicle" in err
    code, _, err = run(["optimize", "--config", _write(tmp_path, "[simulation]\nlift_off = true\n", "l.toml"),
                        "--out", out], capsys)
    assert code == 2 and "simulation.lift_off = true is not supported there" in err
    assert not out.exists()


def test_study_axis_over_a_missing_vehicle(tmp_path, capsys):
    st = _write(tmp_path, '[study]\n[study.axes]\n"vehicles.7.speed" = [10, 20]\n' + TWO, "st.toml")
    code, stdout, err = run(["study", st, "--out", tmp_path / "o"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "'vehicles.7.speed'" in err and "this scenario has 2 [[vehicles]] tables" in err
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- outputs


def test_simulate_json_numbers_the_outputs(tmp_path, capsys):
    cfg = _write(tmp_path, TWO + "[road]\nclass = 'A'\n")
    code, out, err = run(["simulate", "--config", cfg, "--json", "--out", tmp_path / "o"], capsys)
    assert code == 0, err
    d = json.loads(out)
    for k in ("contact_force_1", "contact_force_2", "bridge_contact_displacement_1", "bridge_contact_displacement_2",
              "tire_force", "body_acceleration", "suspension_travel", "bridge_midspan_displacement"):
        assert k in d["rms"] and k in d["peak"], k
    assert "contact_force" not in d["rms"]
    # the moving force's contact force is its weight P, constant
    assert d["rms"]["contact_force_2"] == pytest.approx(2e4, rel=1e-12)
    assert d["contact"]["min_contact_force_2"] == pytest.approx(2e4, rel=1e-12)
    assert d["contact"]["tensile_share_2"] == 0.0 and "airborne_share" not in d
    assert [t["model"] for t in d["settings"]["vehicles"]] == ["quarter-car", "moving-force"]
    assert config.from_dict(d["settings"]).fleet == config.loads(TWO).fleet
    head = (tmp_path / "o" / "histories.csv").read_text().splitlines()[0].split(",")
    assert {"contact_force_1", "contact_force_2", "bridge_contact_displacement_2"} <= set(head)


def test_lift_off_reports_airborne_share_per_wheel(tmp_path, capsys):
    """Two quarter cars on the class C road: the linear model's contact forces turn tensile (warned per wheel);
    with lift-off none does, and the share of the crossing each wheel is off the deck is reported."""
    text = FAST + "[[vehicles]]\n[[vehicles]]\nx_start = -15\nspeed = 24\n"
    code, out, err = run(["simulate", "--json", "--config", _write(tmp_path, text)], capsys)
    lin = json.loads(out)
    assert code == 0 and lin["contact"]["tensile"] and "wheel 1 turns tensile" in err
    assert lin["contact"]["tensile_share_1"] > 0.01 and lin["contact"]["min_contact_force_1"] < 0
    lifted = fast("lift_off = true\n") + "[[vehicles]]\n[[vehicles]]\nx_start = -15\nspeed = 24\n"
    code, out, err = run(["simulate", "--json", "--config", _write(tmp_path, lifted, "l.toml")], capsys)
    assert code == 0 and "tensile" not in err
    d = json.loads(out)
    assert d["contact"]["lift_off"] is True and d["contact"]["tensile"] is False
    for w in (1, 2):
        assert 0.0 < d[f"airborne_share_{w}"] < 0.5
        assert d["contact"][f"min_contact_force_{w}"] > -1e-6  # never tensile (rounding only)
        assert d["peak"][f"body_acceleration_{w}"] > 0 and f"wk_rms_body_acceleration_{w}" in d


def test_study_over_a_fleet(tmp_path, capsys):
    st = _write(tmp_path, '[study]\nseeds = 2\n[study.axes]\n"vehicles.2.speed" = [20, 30]\n'
                + fast("lift_off = true\n") + TWO_VEHICLES, "st.toml")
    code, out, err = run(["study", st, "--out", tmp_path / "o", "--quiet", "--plot", "airborne_share"], capsys)
    assert code == 0, err
    tab = study.read_table(tmp_path / "o" / "results.csv")
    assert tab.header[0] == "vehicles.2.speed" and len(tab.rows) == 4
    for c in ("rms_contact_force_1", "rms_contact_force_2", "min_contact_force_2", "airborne_share",
              "wk_rms_body_acceleration"):
        assert c in tab.header, c
    assert "tensile_share_1" not in tab.header  # lift-off: the contact force cannot turn tensile
    np.testing.assert_allclose(tab.values("rms_contact_force_2"), 2e4, rtol=1e-12)
    s = study.load_study(st)
    assert list(study.metric_names(s.points[0].scenario)) == list(tab.header[4:])


@pytest.mark.parametrize("name", ["two_vehicles.toml", "convoy.toml"])
def test_examples_run(name, capsys):
    code, out, err = run(["simulate", "--config", EXAMPLES / name, "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    s = config.load(EXAMPLES / name)
    assert len(s.fleet) >= 2
    n = config.build_system(s).vehicle.n_wheels
    for w in range(1, n + 1):
        assert f"contact_force_{w}" in d["rms"] and f"bridge_contact_displacement_{w}" in d["rms"]


def test_study_definition_round_trips():
    st = study.loads_study('[study]\n[study.axes]\n"vehicles.2.speed" = [20, 30]\n' + TWO)
    again = study.loads_study(st.to_toml())
    assert again.digest() == st.digest()
    assert [p.scenario.fleet[1].speed for p in again.points] == [20.0, 30.0]
    assert again.points[0].scenario.fleet[0].vehicle.b_s == 300.0


def test_one_vehicles_table_as_vehicle_section():
    s = config.loads(FAST + "[[vehicles]]\nspeed = 25\nx_start = -5\nb_s = 200\n")
    o = config.one_vehicle(s)
    assert o.vehicles == () and (o.simulation.speed, o.simulation.x_start) == (25.0, -5.0) and o.fleet == s.fleet
    assert config.one_vehicle(config.loads(TWO)) == config.loads(TWO)  # several vehicles: unchanged


def test_measured_road_must_cover_every_wheel(tmp_path, capsys):
    road = (EXAMPLES / "class_b_profile.csv").resolve()  # covers x = -10..70 m
    text = f"[road]\nfile = '{road}'\n" + FAST + "[[vehicles]]\n[[vehicles]]\nx_start = -{back}\nspeed = 25\n"
    code, out, err = run(["simulate", "--json", "--config", _write(tmp_path, text.format(back=8))], capsys)
    assert code == 0, err
    code, out, err = run(["simulate", "--json", "--config", _write(tmp_path, text.format(back=30))], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "covers x = -10..70 m but the path needs x = -30.." in err


def test_truck_example_runs_with_lift_off_and_per_axle_outputs(capsys):
    """examples/truck.toml: the two-axle truck with unilateral tires, its per-axle outputs, airborne shares
    and the DAF under both axle loads in --json."""
    code, out, err = run(["simulate", "--config", EXAMPLES / "truck.toml", "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    for k in ("body_acceleration", "pitch_acceleration", "suspension_travel_1", "tire_force_2", "contact_force_2"):
        assert k in d["rms"], k
    assert 0.0 <= d["airborne_share_1"] < 1.0 and 0.0 <= d["airborne_share_2"] < 1.0
    assert d["contact"]["lift_off"] is True
    assert 1.0 < d["daf"]["bridge_midspan_moment"] < 2.0
    s = config.load(EXAMPLES / "truck.toml")
    assert s.vehicle.build() == vehicle.Truck()  # the file restates the model's defaults


def test_half_car_lists_of_the_wrong_length_and_axle_order_are_one_line(tmp_path, capsys):
    for body, key in (('axles = [1.2, -1.4]\nm_u = [40.0]\n', "vehicle.m_u"),
                      ('axles = [-1.4, 1.2]\n', "vehicle.axles")):
        f = tmp_path / "hc.toml"
        f.write_text('[vehicle]\nmodel = "half-car"\n' + body)
        code, out, err = run(["simulate", "--config", f], capsys)
        assert code == 2 and out == ""
        assert err.count("\n") == 1 and key in err, err


def test_lqr_on_a_half_car_from_the_config(tmp_path, capsys):
    """[controller] kind = "lqr" on a half car: the multi-input LQR (one actuator per axle) through the CLI;
    it lowers body and pitch acceleration against the passive half car (measured 0.77 -> 0.40 m/s^2)."""
    f = tmp_path / "hc.toml"
    f.write_text('[vehicle]\nmodel = "half-car"\n[controller]\nkind = "lqr"\nweights = [1e8, 1e10, 1e12]\n')
    code, out, err = run(["simulate", "--config", f, "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    f.write_text('[vehicle]\nmodel = "half-car"\n')
    code, out0, err = run(["simulate", "--config", f, "--json"], capsys)
    p = json.loads(out0)
    assert d["rms"]["body_acceleration"] < 0.7 * p["rms"]["body_acceleration"]
    assert d["rms"]["pitch_acceleration"] < p["rms"]["pitch_acceleration"]
    assert d["rms"]["actuator_force_1"] > 0.0 and d["rms"]["actuator_force_2"] > 0.0
