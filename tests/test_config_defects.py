"""Three scenario-file defects (issue 21 follow-up): each was silent or unreadable before.

(a) the generic vehicle's ``accelerations`` (and ``dof_names``) were not writable in TOML (every vehicle value was
    read as a number); (b) a passive car with actuator keys (``bandwidth`` ...) simulated and ignored them; (c) the
    multi-input LQR of a vehicle with more actuators than weighted accelerations (a 3-axle truck, the tractor-
    trailer) at the default ``r = 0`` failed deep in the design with no key to set.
"""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import vbikit
from vbikit import cli, config
from vbikit.errors import VbikitError

GENERIC = ('[vehicle]\nmodel = "generic"\naccelerations = [["body_acceleration", 0], ["wheel_acc", 1], '
           '["twice_body", [2.0, 0.0]]]\ndof_names = ["body", "wheel"]\n[bridge]\nn_modes = 3\n'
           '[road]\nn_harmonics = 200\n')
TRUCK3 = ('[vehicle]\nmodel = "truck"\naxles = [3.0, -1.0, -2.3]\nm_u = [700, 1000, 1000]\n'
          'k_s = [4e5, 1e6, 1e6]\nc_s = [1e4, 1e4, 1e4]\nb_s = 0\nk_u = [1.75e6, 3.5e6, 3.5e6]\nc_u = 0\n'
          '[controller]\nkind = "lqr"\n[bridge]\nn_modes = 3\n[road]\nn_harmonics = 200\n')


def _rms(scenario, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the default car's contact-force warning)
        return vbikit.simulate(scenario, **kw).rms()


def test_generic_accelerations_and_dof_names_from_toml(tmp_path):
    """A degree of freedom or a row of coefficients per acceleration output, read from TOML: a row is linear
    (2 x the body row = 2 x body_acceleration), a degree of freedom reads that coordinate (wheel_acc equals the
    body_acceleration of the vehicle whose acceleration output reads degree of freedom 1); to_toml writes
    them back and the scenario reads back equal."""
    s = config.loads(GENERIC)
    vm = s.fleet[0].vehicle.matrices()
    assert [n for n, _ in vm.accelerations] == ["body_acceleration", "wheel_acc", "twice_body"]
    assert vm.dof_names == ("body", "wheel")
    r = _rms(s)
    np.testing.assert_allclose(r["twice_body"], 2.0 * r["body_acceleration"], rtol=1e-12)
    wheel = _rms(config.loads(GENERIC.replace('[["body_acceleration", 0], ["wheel_acc", 1], '
                                              '["twice_body", [2.0, 0.0]]]', '[["body_acceleration", 1]]')))
    np.testing.assert_allclose(r["wheel_acc"], wheel["body_acceleration"], rtol=1e-12)
    again = config.loads(config.to_toml(s, full=True))
    assert again.fleet[0].vehicle.matrices().accelerations[:2] == vm.accelerations[:2]
    np.testing.assert_array_equal(again.fleet[0].vehicle.matrices().accelerations[2][1], vm.accelerations[2][1])
    assert config.to_dict(config.from_dict(json.loads(json.dumps(config.to_dict(s))))) == config.to_dict(s)


@pytest.mark.parametrize("line, words", [
    ('accelerations = [["body_acceleration", 5]]', "degree of freedom 5; allowed range 0..1"),
    ('accelerations = [[0, "body_acceleration"]]', "accelerations[0] = [0, 'body_acceleration'] must be [name, dof]"),
    ('accelerations = [["a", 0.5]]', "must be a degree of freedom (an integer)"),
    ('accelerations = [["a", [1.0]]]', "row of 2 coefficients"),
    ('dof_names = ["a", 1]', "dof_names = ['a', 1] must be a list of names"),
])
def test_bad_generic_accelerations_are_one_line(tmp_path, capsys, line, words):
    cfg = tmp_path / "g.toml"
    cfg.write_text(f'[vehicle]\nmodel = "generic"\n{line}\n')
    assert cli.main(["simulate", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err


@pytest.mark.parametrize("key, value", [("bandwidth", "10"), ("rate_limit", "1e5"), ("sample_rate", "1000"),
                                        ("delay", "1"), ("force_limit", "3000")])
def test_passive_car_with_actuator_keys_is_one_line(tmp_path, capsys, key, value):
    """The passive crossing of a scenario that says kind = "passive" refuses an actuator key (simulate and
    vbikit.simulate), naming it; --controller passive (the passive car of a scenario, for comparison) runs."""
    cfg = tmp_path / "p.toml"
    cfg.write_text(f'[controller]\nkind = "passive"\n{key} = {value}\n')
    assert cli.main(["simulate", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"controller.{key} = " in err and "passive" in err, err
    with pytest.raises(VbikitError, match=f"controller.{key}"):
        vbikit.simulate(str(cfg))
    # the passive car of an active scenario (--controller passive, for comparison) runs
    assert cli.main(["simulate", "--config", str(cfg), "--controller", "passive", "--json"]) == 0
    assert _rms(str(cfg), controller="passive")["body_acceleration"][0] > 0


def test_multi_input_lqr_of_a_three_axle_truck_names_r(tmp_path, capsys):
    """r = 0 (the default) on a 3-axle truck: one line naming [controller] r before any work; with the r it
    suggests the LQR runs and lowers the body and pitch accelerations below the passive truck's."""
    cfg = tmp_path / "t.toml"
    cfg.write_text(TRUCK3)
    assert cli.main(["simulate", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "controller.r = 0.0" in err and "set [controller] r > 0" in err, err
    assert "3 actuator forces are more than the 2 accelerations" in err
    passive = _rms(str(cfg), controller="passive")
    active = _rms(str(cfg), values={"controller.r": 1e-4})
    for k in ("body_acceleration", "pitch_acceleration"):  # measured 0.75 / 0.81 of passive (r = 1e-4): the LQR
        assert active[k][0] < 0.9 * passive[k][0], k  # works; 0.9 leaves a 10 % margin on the pitch
    # the 2-axle example truck (2 forces, body and pitch) needs no r
    ex = config.load(Path(__file__).resolve().parents[1] / "examples" / "truck.toml")
    config.check_force_weight(config.with_values(ex, {"controller.kind": "lqr"}))
