"""``vbikit simulate --method covariance`` (docs/model.md §24): the statistics keyed by the deterministic output
names, strict JSON, its files, the scenario key, and the nonlinear or non-random cases refused in one line."""

from __future__ import annotations

import csv
import json

import numpy as np

from vbikit import cli, config, stochastic

FAST = ["--dt", "1e-3", "--frequencies", "20"]


def run(argv, capsys):
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def _strict(text):
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def test_json_keys_are_the_deterministic_names_and_the_numbers_the_apis(capsys, tmp_path):
    code, out, _ = run(["simulate", "--method", "covariance", "--controller", "lqr", *FAST, "--json"], capsys)
    assert code == 0
    d = _strict(out)
    code, det, _ = run(["simulate", "--controller", "lqr", "--dt", "1e-3", "--json"], capsys)
    names = set(_strict(det)["rms"])
    assert set(d["expected_rms"]) == set(d["expected_peak"]) == set(d["expected_min"]) == names
    assert set(d["lift_off_probability"]) == {"contact_force"} and d["frequencies"] == 20
    assert d["daf"]["exceedance_probability"] == 0.05 and 1.0 < d["daf"]["bridge_midspan_moment"] < 2.0
    code, out10, _ = run(["simulate", "--method", "covariance", "--controller", "lqr", *FAST, "--exceedance", "0.5",
                          "--json"], capsys)
    assert _strict(out10)["daf"]["bridge_midspan_moment"] < d["daf"]["bridge_midspan_moment"]
    s = config.load(None)
    s = config.with_values(s, {"simulation.dt": 1e-3, "controller.kind": "lqr"})
    plan = config.build_plan(s)
    ex = stochastic.expected(plan, s.road.spec(), config.build_controller(s).feedback(plan), frequencies=20)
    for k, v in ex.expected_rms().items():
        assert d["expected_rms"][k] == float(v)
    # the expected RMS is close to one road's (the default road is one realisation of the class)
    one = _strict(det)["rms"]["body_acceleration"]
    assert 0.8 < d["expected_rms"]["body_acceleration"] / one < 1.25


def test_out_writes_sigma_csv_and_summary(capsys, tmp_path):
    out = tmp_path / "cov"
    code, text, _ = run(["simulate", "--method", "covariance", *FAST, "--out", str(out)], capsys)
    assert code == 0 and "E[RMS]" in text and "written to" in text
    summ = _strict((out / "summary.json").read_text())
    rows = list(csv.reader((out / "sigma.csv").open()))
    assert rows[0] == ["t"] + list(summ["expected_rms"])  # one column per output, the deterministic names
    sig = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
    assert np.all(np.isfinite(sig)) and np.all(sig >= 0.0)
    t = np.array([float(r[0]) for r in rows[1:]])
    plan = config.build_plan(config.with_values(config.load(None), {"simulation.dt": 1e-3}))
    np.testing.assert_allclose(t, plan.t, atol=5e-7 * plan.t[-1])


def test_the_scenario_key_runs_the_covariance(capsys, tmp_path):
    cfg = tmp_path / "cov.toml"
    cfg.write_text('[simulation]\nmethod = "covariance"\nfrequencies = 20\ndt = 1e-3\n')
    code, out, _ = run(["simulate", "--config", str(cfg), "--json"], capsys)
    assert code == 0 and _strict(out)["method"] == "covariance"
    code, out, _ = run(["simulate", "--config", str(cfg), "--method", "deterministic", "--json"], capsys)
    assert code == 0 and "rms" in _strict(out)
    s = config.load(cfg)
    assert config.loads(config.to_toml(s)).simulation == s.simulation


def test_nonlinear_or_non_random_cases_are_one_line_and_exit_2(capsys, tmp_path):
    lift = tmp_path / "lift.toml"
    lift.write_text("[simulation]\nlift_off = true\n")
    smooth = tmp_path / "smooth.toml"
    smooth.write_text("[road]\nsmooth = true\n")
    for argv, words in ((["--config", str(lift)], "lift-off"), (["--config", str(smooth)], "random road"),
                        (["--plot"], "--plot"), (["--controller", "skyhook"], "semi-active"),
                        (["--force-limit", "1000", "--controller", "lqr"], "force limit"),
                        (["--frequencies", "0"], "frequencies"), (["--exceedance", "1.5"], "exceedance")):
        code, out, err = run(["simulate", "--method", "covariance", "--dt", "1e-3", *argv], capsys)
        assert code == 2, (argv, err)
        assert err.strip().count("\n") == 0 and words in err, (argv, err)
    bad = tmp_path / "bad.toml"
    bad.write_text('[simulation]\nmethod = "monte-carlo"\n')
    code, _, err = run(["simulate", "--config", str(bad)], capsys)
    assert code == 2 and "simulation.method" in err


def test_the_front_door_gives_the_same_statistics():
    import vbikit

    ex = vbikit.simulate(method="covariance", frequencies=20, dt=1e-3, controller="lqr")
    assert isinstance(ex, stochastic.ExpectedResponse)
    s = config.with_values(config.load(None), {"simulation.dt": 1e-3, "controller.kind": "lqr"})
    plan = config.build_plan(s)
    ref = stochastic.expected(plan, s.road.spec(), config.build_controller(s).feedback(plan), frequencies=20)
    np.testing.assert_array_equal(ex.sigma, ref.sigma)
    assert vbikit.simulate(method="fem", dt=1e-3, road_class="A").rms()["body_acceleration"].size == 1  # bridge modes
