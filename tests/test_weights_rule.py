"""One rule for the controller weights (config.weights_rule): the same count and order in TOML, on the
command line (``--weights``) and in the API, an error naming them; and ``best.toml`` of ``optimize``
carries only the tuned controller's keys and reruns to the fitness it reports (issue 22, item 5)."""

import json

import pytest

from vbikit import cli, config, control
from vbikit.errors import VbikitError

FAST = "[bridge]\nn_modes = 3\n[simulation]\nspeed = 25.0\n[road]\nn_harmonics = 200\n"
HALF = FAST + "[vehicle]\nmodel = 'half-car'\n"


def _parse(text):
    return config.loads(text)


@pytest.mark.parametrize("text, n", [
    (FAST + "[controller]\nkind = 'lqr'\nweights = [1e8, 1e10, 1e12, 1e14]\n", 4),
    (FAST + "[controller]\nkind = 'lqr'\nweights = [1e8, 1e10]\n", 2),
    (FAST + "[controller]\nkind = 'lqg'\nweights = [1e8, 1e10, 1e12, 1e14]\n", 4),
    (HALF + "[controller]\nkind = 'lqg'\ndesign = 'vehicle'\nweights = [1e8, 2e8, 1e12, 1e14]\n", 4),
])
def test_three_weights_where_theta_is_the_rule(text, n):
    """The quarter car's LQR and LQG, and the LQG of any vehicle, take the paper's three: the message gives the
    count given, the count expected and the order."""
    with pytest.raises(VbikitError) as e:
        _parse(text)
    msg = str(e.value)
    assert f"has {n} numbers" in msg
    assert "takes 3 (theta_1 body acceleration, theta_2 suspension travel, theta_3 tire deflection)" in msg


def test_half_car_lqr_takes_three_four_or_one_per_output():
    """3 (theta), 4 per kind, or one per cost output (6 on the half car); 2 is refused with the whole rule."""
    for w in ([1e8, 1e12, 1e14], [1e8, 1.96e8, 1e12, 1e14], [1e8, 2e8, 1e12, 1e12, 1e14, 1e14]):
        s = _parse(HALF + f"[controller]\nkind = 'lqr'\nweights = {w!r}\n")
        assert isinstance(config.build_controller(s), (control.LQR, control.MultiLQR))
    with pytest.raises(VbikitError) as e:
        _parse(HALF + "[controller]\nkind = 'lqr'\nweights = [1e8, 1e12]\n")
    assert "4 per kind (body acceleration, pitch acceleration, suspension travel, tire deflection)" in str(e.value)
    # the three are the paper's theta on every axle: the same design as the four per kind they stand for
    theta = _parse(HALF + "[controller]\nkind = 'lqr'\nweights = [1e8, 1e12, 1e14]\n")
    assert config.weights_rule("lqr", "half-car")[0] is None and config.weights_rule("lqg", "half-car")[0] == (3,)
    assert config.weights_rule("lqr", "quarter-car") == ((3,), config.WEIGHTS_THETA)
    assert list(theta.controller.weights) == [1e8, 1e12, 1e14]


def test_cli_weights_follow_the_same_rule(tmp_path, capsys):
    """``--weights`` takes what the TOML takes: four on the half car (the same numbers as the TOML's), and on
    the quarter car the error is the TOML's, one line, exit 2, before any work."""
    cfg = tmp_path / "half.toml"
    cfg.write_text(HALF + "[controller]\nkind = 'lqr'\n")
    w = ["1e8", "1.96e8", "1e12", "1e14"]
    assert cli.main(["simulate", "--config", str(cfg), "--weights", *w, "--json"]) == 0
    by_flag = json.loads(capsys.readouterr().out)["rms"]
    cfg2 = tmp_path / "half4.toml"
    cfg2.write_text(HALF + "[controller]\nkind = 'lqr'\nweights = [1e8, 1.96e8, 1e12, 1e14]\n")
    assert cli.main(["simulate", "--config", str(cfg2), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rms"] == by_flag
    q = tmp_path / "q.toml"
    q.write_text(FAST)
    assert cli.main(["simulate", "--config", str(q), "--controller", "lqr", "--weights", *w]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has 4 numbers" in err and "takes 3 (theta_1 body acceleration" in err


def _controller_table(path):
    import tomllib

    return tomllib.loads(path.read_text())["controller"]


def test_best_toml_round_trip_quarter_car_lqr(tmp_path, capsys, monkeypatch):
    """optimize (a tiny swarm) writes best.toml with the LQR keys only; ``simulate --config best.toml`` gives
    RMS whose ratios to the passive RMS of best.json sum to the reported fitness (1e-9)."""
    cfg = tmp_path / "q.toml"
    cfg.write_text(FAST + "[controller]\nkind = 'lqr'\nschedule = 'constant'\n")
    out = tmp_path / "pso"
    import sys

    from vbikit import _progress

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)  # the progress line is a terminal's
    monkeypatch.setattr(_progress, "AFTER", 0.0)
    monkeypatch.setattr(cli, "NOTICE_AFTER", 1e6)
    monkeypatch.setenv("COLUMNS", "200")  # the whole line (a captured stderr has no terminal size)
    assert cli.main(["optimize", "--config", str(cfg), "--particles", "4", "--iterations", "2", "--landscape", "0",
                     "--out", str(out)]) == 0
    text = capsys.readouterr()
    best = json.loads((out / "best.json").read_text())
    ctrl = _controller_table(out / "best.toml")
    assert set(ctrl) <= set(config.controller_keys("lqr")) and "c_sky" not in ctrl and "sensors" not in ctrl
    assert ctrl["kind"] == "lqr" and ctrl["weights"] == pytest.approx(best["weights"], rel=1e-15)
    # the progress line's last fitness is the result's
    last = [ln for ln in text.err.replace("\r", "\n").splitlines() if "2/2 iterations" in ln][-1]
    assert f"best fitness {best['fitness']:.5f}" in last
    assert cli.main(["simulate", "--config", str(out / "best.toml"), "--json"]) == 0
    rms = json.loads(capsys.readouterr().out)["rms"]
    H = sum(rms[k] / best["passive_rms"][k] for k in best["ratios"])
    assert H == pytest.approx(best["fitness"], rel=1e-9)


def test_best_toml_of_a_hook_tuning_has_no_lqr_keys(tmp_path, capsys):
    cfg = tmp_path / "sky.toml"
    cfg.write_text(FAST + "[vehicle]\nc_s = 1000.0\n[controller]\nkind = 'skyhook'\nc_min = 200.0\nc_max = 6000.0\n")
    out = tmp_path / "sky"
    assert cli.main(["optimize", "--config", str(cfg), "--particles", "4", "--iterations", "2",
                     "--out", str(out)]) == 0
    capsys.readouterr()
    ctrl = _controller_table(out / "best.toml")
    assert set(ctrl) <= set(config.controller_keys("skyhook")) and "weights" not in ctrl
    best = json.loads((out / "best.json").read_text())
    # the tuned gain stays within the damper's range; the passive reference is the damper held at its middle
    assert 200.0 <= best["parameters"]["c_sky"] <= 6000.0 and best["c_passive"] == 3100.0
