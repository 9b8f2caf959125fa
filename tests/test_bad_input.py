"""Every bad-input case of issue 23 in one table: exit code 2, one line naming the user's field, no
traceback, and refused before any work (no crossing prepared, no absurd number of modes computed,
within a few seconds, nothing written).

Each case is ``(argv, files, fragment)``: ``argv`` with ``{d}`` for a fresh folder, ``files`` the
files written there first (name -> text; a TOML snippet is a scenario), ``fragment`` a part of
the one error line. Memory is pinned at 16 GiB available, so the refusals do not depend on the
machine.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import vbikit.bridge
import vbikit.paper
import vbikit.simulate
import vbikit.study
import vbikit.system
import vbikit.tuning
from vbikit.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TRUCK = (EXAMPLES / "truck.toml").read_text(encoding="utf-8")
CONVOY = (EXAMPLES / "convoy.toml").read_text(encoding="utf-8")
PROFILE = (EXAMPLES / "class_b_profile.csv").read_text(encoding="utf-8")
#: Seconds a refusal may take in this process (imports done; the machine may be loaded).
FAST_S = 5.0

C = "--config"
CASES = [
    # ---- 2. physically impossible vehicles (a static wheel load <= 0)
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": TRUCK.replace("[2.5, -2.5]", "[5.0, 3.0]")},
                 "vehicle.axles = [5.0, 3.0] m: the static load of axle 1 (front = 1) is -1.457e+05 N",
                 id="truck-axles-ahead"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[[vehicles]]\nmodel = 'half-car'\naxles = [-1.0, -3.0]\n"},
                 "vehicles.1.axles = [-1.0, -3.0] m: the static load of axle 2 (front = 1) is -2943 N",
                 id="half-car-axles-behind"),
    pytest.param(["simulate", C, "{d}/s.toml"],
                 {"s.toml": "[vehicle]\nmodel = 'tractor-trailer'\ntrailer_axles = [9.0, 8.0, 7.0]\n"
                            "hinge_trailer = 10.0\n"},
                 "trailer_axles = [9.0, 8.0, 7.0] m, hinge_tractor = -2.15 m, hinge_trailer = 10.0 m: the static load "
                 "of axle 1", id="trailer-axles-ahead"),
    # ---- 5. conflicting settings
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[road]\nfile = 'p.csv'\nsmooth = true\n", "p.csv": PROFILE},
                 "road.smooth = true and road.file = 'p.csv' contradict each other", id="road-file-and-smooth"),
    pytest.param(["simulate", C, "{d}/s.toml", "--road-class", "B"], {"s.toml": "[road]\nfile = 'p.csv'\n",
                                                                      "p.csv": PROFILE},
                 "--road-class B: the road is the measured profile of the config's road.file", id="class-over-file"),
    pytest.param(["simulate", "--road-file", "{d}/p.csv", "--road-seed", "3"], {"p.csv": PROFILE},
                 "--road-seed 3: the road is the measured profile of --road-file", id="seed-with-road-file"),
    pytest.param(["simulate", C, "{d}/s.toml", "--road-file", "{d}/p.csv"], {"s.toml": CONVOY, "p.csv": PROFILE},
                 "the config's road is smooth (road.smooth = true", id="road-file-on-convoy"),
    pytest.param(["simulate", "--weights", "1", "2", "3"], {},
                 "--weights 1 2 3: the controller (the default controller.kind = 'passive') does not use it",
                 id="weights-passive"),
    pytest.param(["simulate", "--controller", "skyhook", "--weights", "1", "2", "3"], {},
                 "--weights 1 2 3: the controller (--controller skyhook) does not use it", id="weights-skyhook"),
    pytest.param(["simulate", "--controller", "lqg", "--schedule", "constant"], {},
                 "--schedule constant: the controller (--controller lqg) does not use it (only lqr does)",
                 id="schedule-lqg"),
    pytest.param(["simulate", "--speed", "10", "--speed", "30"], {},
                 "--speed given twice (--speed 10.0 and --speed 30.0); give it once", id="speed-twice"),
    pytest.param(["simulate", "--out", "{d}/a", "--out", "{d}/b"], {},
                 "--out given twice", id="out-twice"),
    pytest.param(["road", "--seed", "1", "--seed=2"], {}, "--seed given twice", id="road-seed-twice"),
    # ---- 6. bad sizes
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[bridge]\nn_modes = 100000\n"},
                 "bridge.n_modes = 100000 is more than the 1000 modes the exact method computes (about 139 h",
                 id="n-modes-100000"),
    pytest.param(["modes", "--modes", "5000"], {},
                 "bridge.n_modes = 5000 is more than the 1000 modes the exact method computes (about 20.8 min", id="modes-5000"),
    pytest.param(["modes", "--modes", "200", "--method", "fem"], {},
                 "bridge.n_modes = 200 is more than the 150 modes the fem method computes", id="modes-fem-200"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": CONVOY.replace("count = 5 ", "count = 100000 ")},
                 "the setting that drives it: vehicles.1.count = 100000 x headway = 15 m", id="convoy-100000"),
    pytest.param(["optimize", "--landscape", "100000", "--out", "{d}/o"], {},
                 "--landscape 100000: a 100000 x 100000 map is 1e+10 crossings", id="landscape-100000"),
    pytest.param(["simulate", "--envelope", "2000"], {},
                 "--envelope 2000: more than 1000 sections (0.0225 m apart; the crossing would need about 1.6 GiB)",
                 id="envelope-2000"),
    pytest.param(["paper", "--quick", "--out", "{d}/p", "--readme", "{d}/README.md"],
                 {"README.md": "root:x:0:0:root:/root:/bin/bash\n"},
                 "README.md: has no <!-- paper-results:start -->", id="paper-readme-without-section"),
    pytest.param(["modes", "--plot", "{d}/no/such/folder/m.png"], {}, "does not exist", id="modes-plot-folder"),
    # ---- 7. messages that name the user's field
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[vehicle]\nk_s = 1e300\n"},
                 "(simulation.dt is not set), which resolves a natural frequency of the model above",
                 id="k_s-1e300"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[vehicle]\nk_s = 1e300\n"},
                 "check vehicle.k_s = 1e+300", id="k_s-1e300-named"),
    pytest.param(["simulate", "--speed", "1e7"], {},
                 "resolves the road's content at simulation.speed = 1e+07 m/s", id="speed-1e7"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[simulation]\ndt = 10\n"},
                 "simulation.dt = 10.0 s must be < 0.04 s", id="dt-10"),
    pytest.param(["simulate", "--envelope", "1000000"], {},
                 "--envelope 1000000: more than 1000 sections", id="envelope-1e6"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[controller]\nkind = 'lqg'\nnoise = [1e300, 1e-3]\n"},
                 "controller.noise[0] = 1e+300 is so large that its variance overflows", id="lqg-noise-1e300"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[controller]\nkind = 'lqg'\nnoise_seed = -1\n"},
                 "controller.noise_seed = -1 must be an integer >= 0", id="lqg-noise-seed"),
    pytest.param(["modes", C, "{d}/s.toml"], {"s.toml": "[bridge]\nspans = [30.0, 40.0]\n[[bridge.interior]]\nk_t = -5.0\n"},
                 "bridge.interior[0].k_t = -5.0 must be >= 0", id="interior-support"),
    pytest.param(["simulate", "--out", "{d}/dangling"], {"dangling": "->{d}/missing"},
                 "--out {d}/dangling: is a symbolic link to", id="out-dangling-symlink"),
    pytest.param(["simulate", C, "{d}/s.toml"],
                 {"s.toml": "[road]\nfile = 'shadow'\n", "shadow": "root:$6$salt$SECRETHASH:19000:0:99999:7:::\n"},
                 "has no column 'x_m' (header: line 1 has 1 cell that does not look like a column name, not shown)",
                 id="road-file-not-echoed"),
    # ---- 8. questionable values
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[simulation]\npositions = [10.0, 20.0, 10.0]\n"},
                 "simulation.positions = [10.0, 20.0, 10.0] lists 10.0 m twice", id="positions-twice"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[simulation]\npositions = [10.0, 10.0000001]\n"},
                 "10.0 and 10.0000001 m give the same outputs (bridge_*_at_10m", id="positions-same-name"),
    pytest.param(["optimize", C, "{d}/s.toml", "--out", "{d}/o"], {"s.toml": "[pso]\nroad_seeds = [0, 0, 0]\n"},
                 "pso.road_seeds = [0, 0, 0] lists seed 0 3 times", id="road-seeds-repeated"),
    pytest.param(["simulate", C, "{d}/s.toml"], {"s.toml": "[controller]\nkind = 'skyhook'\nc_sky = 0\n"},
                 "controller.c_sky = 0: the skyhook law then commands no force", id="c_sky-0"),
    pytest.param(["road", "--plot", "{d}/p.txt"], {}, "--plot {d}/p.txt: the figure is written as PNG", id="plot-txt"),
]


def _no_work(*a, **k):
    raise AssertionError("work started before the input was refused")


@pytest.mark.parametrize("argv, files, fragment", CASES)
def test_bad_input_is_refused_early_in_one_line(argv, files, fragment, tmp_path, capsys, monkeypatch):
    d = str(tmp_path)
    for name, text in files.items():
        if text.startswith("->"):
            (tmp_path / name).symlink_to(text[2:].format(d=d))
        else:
            (tmp_path / name).write_text(text, encoding="utf-8")
    for mod, name in ((vbikit.simulate, "prepare"), (vbikit.simulate, "simulate"), (vbikit.study, "simulate"),
                      (vbikit.paper, "run_paper"), (vbikit.tuning, "tune"), (vbikit.tuning, "landscape")):
        monkeypatch.setattr(mod, name, _no_work)
    modes = vbikit.bridge.modes

    def few_modes(beam, n, *a, **k):  # computing an absurd number of modes is work too
        assert n <= 1000, f"{n} modes computed"
        return modes(beam, n, *a, **k)

    monkeypatch.setattr(vbikit.bridge, "modes", few_modes)
    monkeypatch.setattr(vbikit.system, "bridge_modes", few_modes)
    monkeypatch.setattr(vbikit.study, "available_memory", lambda: 16 * 2**30)
    before = sorted(p.name for p in tmp_path.iterdir())
    t0 = time.perf_counter()
    rc = main([a.format(d=d) for a in argv])
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vbikit: error: "), err
    assert "Traceback" not in err
    assert fragment.format(d=d) in lines[0], lines[0]
    assert elapsed < FAST_S, f"refused after {elapsed:.1f} s"
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    if "shadow" in files:
        assert "SECRETHASH" not in err and "19000" not in err
