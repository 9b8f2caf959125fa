"""Every ``vbikit optimize`` tuning resumes (issue 21, item 5): the LQR and the LQG weights of a quarter car,
the skyhook, groundhook and hybrid damping (quarter car and half car), the multi-input LQR weights of a half
car (H and comfort) and of a truck, the LQG's regulator weights of a half car. One mechanism: run.json records the scenario, the swarm options and what is
tuned (``--controller``, ``--fitness``, ``--force-penalty``), the PSO checkpoint is ``checkpoint.npz``, and
``--resume DIR`` dispatches on the stored tuning.

Each case: a tiny swarm (4 particles x 3 iterations) run whole, then the same run interrupted (Ctrl-C in the
2nd iteration's evaluation) and resumed; the resumed run's best.json (less its wall time) and history.csv equal
the uninterrupted run's exactly. A contradicting option or another controller kind on --resume is one line,
exit 2, and leaves the checkpoint for a resume that still ends as the uninterrupted run.
"""

import json

import pytest
from strict_json import strict_load_all

from vbikit import cli, tuning

QUARTER = "[road]\nn_harmonics = 200\n[simulation]\nt_after = 0.2\n"
QUARTER_HOOK = ('[vehicle]\nb_s = 0\nc_s = 0\n[road]\nn_harmonics = 200\n[controller]\nkind = "skyhook"\n'
                'c_min = 200\nc_max = 6000\n[simulation]\ndt = 1e-3\nt_after = 0.2\n')
HALF_HOOK = ('[vehicle]\nmodel = "half-car"\nc_s = 300.0\n[bridge]\nn_modes = 3\n[road]\nn_harmonics = 200\n'
             '[controller]\nkind = "skyhook"\nc_min = 200.0\nc_max = 6000.0\nforce_limit = 3000.0\n'
             '[simulation]\ndt = 1e-3\nt_after = 0.2\n')
HALF_LQR = ('[vehicle]\nmodel = "half-car"\n[bridge]\nn_modes = 3\n[road]\nn_harmonics = 200\n'
            '[controller]\nkind = "lqr"\nschedule = "constant"\n[simulation]\ndt = 1e-3\nt_after = 0.2\n'
            '[pso]\nlower = 1e7\nupper = 1e14\n')
TRUCK3_LQR = ('[vehicle]\nmodel = "truck"\naxles = [3.0, -1.0, -2.3]\nm_u = [700, 1000, 1000]\n'
              'k_s = [4e5, 1e6, 1e6]\nc_s = [1e4, 1e4, 1e4]\nb_s = 0\nk_u = [1.75e6, 3.5e6, 3.5e6]\nc_u = 0\n'
              '[bridge]\nn_modes = 3\n[road]\nn_harmonics = 200\n[controller]\nkind = "lqr"\nr = 1e-4\n'
              'schedule = "constant"\n[simulation]\ndt = 1e-3\nt_after = 0.2\n[pso]\nlower = 1e7\nupper = 1e14\n')

# id: (config, options of the new run, the objective the swarm calls (patched to interrupt it), the stored
# controller, another --controller the resume refuses)
CASES = {
    "lqr-comfort": (QUARTER, ["--fitness", "comfort", "--landscape", "0"], "fitness", "lqr", "skyhook"),
    "lqg-H": (QUARTER, ["--controller", "lqg", "--landscape", "0"], "fitness", "lqg", "lqr"),
    "skyhook-H": (QUARTER_HOOK, ["--controller", "skyhook"], "evaluate_hook", "skyhook", "lqr"),
    "groundhook-comfort": (QUARTER_HOOK, ["--controller", "groundhook", "--fitness", "comfort", "--force-penalty",
                                          "0.01"], "evaluate_hook", "groundhook", "hybrid"),
    "hybrid-H": (QUARTER_HOOK, ["--controller", "hybrid"], "evaluate_hook", "hybrid", "lqg"),
    "skyhook-half-car-H": (HALF_HOOK, [], "evaluate_hook", "skyhook", "lqr"),
    "multi-lqr-half-car-H": (HALF_LQR, [], "evaluate_multi", "lqr", "groundhook"),
    "multi-lqr-3-axle-truck-H": (TRUCK3_LQR, [], "evaluate_multi", "lqr", "skyhook"),
    "multi-lqr-half-car-comfort": (HALF_LQR, ["--fitness", "comfort", "--force-penalty", "0.01"], "evaluate_multi",
                                   "lqr", "hybrid"),
    "multi-lqg-half-car-H": (HALF_LQR.replace('kind = "lqr"\nschedule = "constant"', 'kind = "lqg"\ndesign = "vehicle"'),
                             ["--controller", "lqg"], "evaluate_multi", "lqg", "lqr"),
}


def _best(folder):
    b = json.loads((folder / "best.json").read_text())
    b.pop("elapsed_s")
    return b


def _one_line(capsys, *words):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    return err


@pytest.mark.parametrize("case", list(CASES))
def test_every_tuning_resumes_bit_identical(case, tmp_path, capsys, monkeypatch):
    text, extra, objective, controller, other = CASES[case]
    cfg = tmp_path / "s.toml"
    cfg.write_text(text)
    argv = ["optimize", "--config", str(cfg), "--particles", "4", "--iterations", "3", "--quiet", *extra, "--out"]
    assert cli.main(argv + [str(tmp_path / "ref")]) == 0, capsys.readouterr().err
    ref = _best(tmp_path / "ref")
    assert ref["iterations"] == 3 and ref["controller"] == controller

    real, calls = getattr(tuning, objective), []

    def interrupted(*a, **k):  # call 1 is the initial swarm: Ctrl-C during the 2nd iteration
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(tuning, objective, interrupted)
    run = tmp_path / "run"
    assert cli.main(argv + [str(run)]) == 130
    _one_line(capsys, "interrupted after iteration 1", f"vbikit optimize --resume {run}")
    monkeypatch.setattr(tuning, objective, real)
    assert not (run / "best.json").exists() and (run / "checkpoint.npz").is_file()
    stored = json.loads((run / "run.json").read_text())
    assert stored["format"] == cli.RUN_FORMAT and stored["options"]["particles"] == 4
    assert stored["options"].get("controller", "lqr") == controller

    # a contradicting option, another controller kind, the other fitness: one line, exit 2, nothing run
    assert cli.main(["optimize", "--resume", str(run), "--iterations", "5"]) == 2
    _one_line(capsys, "--iterations 5 contradicts the stored run (--iterations 3)")
    assert cli.main(["optimize", "--resume", str(run), "--controller", other]) == 2
    _one_line(capsys, f"--controller {other} contradicts the stored run (--controller {controller}, a tuning of")
    assert cli.main(["optimize", "--resume", str(run), "--pso-seed", "99"]) == 2
    _one_line(capsys, "--pso-seed 99 contradicts the stored run")
    assert not (run / "best.json").exists()

    assert cli.main(["optimize", "--resume", str(run), "--quiet"]) == 0, capsys.readouterr().err
    assert _best(run) == ref
    assert (run / "history.csv").read_text() == (tmp_path / "ref" / "history.csv").read_text()
    assert (run / "best.toml").read_text() == (tmp_path / "ref" / "best.toml").read_text()
    assert {"run.json", "best.json", "manifest.json"} <= set(strict_load_all(run))
    # a finished run resumed: the same results again
    assert cli.main(["optimize", "--resume", str(run), "--quiet"]) == 0, capsys.readouterr().err
    assert _best(run) == ref


def test_resume_of_another_kind_and_kind_options_are_one_line(tmp_path, capsys):
    """--resume of a hook run with an LQR option, of a multi-input run with the comfort fitness or a landscape,
    and of an earlier vbikit's multi-input run.json: one line, exit 2, naming what to do."""
    hook, multi = tmp_path / "hook", tmp_path / "multi"
    for folder, text in ((hook, QUARTER_HOOK), (multi, HALF_LQR)):
        cfg = tmp_path / f"{folder.name}.toml"
        cfg.write_text(text)
        assert cli.main(["optimize", "--config", str(cfg), "--particles", "2", "--iterations", "1", "--quiet",
                         "--out", str(folder)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    for argv, words in (
        ([str(hook), "--reading", "road-blind"], ("--reading is an LQR option; --controller skyhook has none",)),
        ([str(hook), "--landscape", "5"], ("--landscape", "no weight-ratio map")),
        ([str(hook), "--controller", "lqg"], ("--controller lqg contradicts", "a tuning of the skyhook law's damping")),
        ([str(multi), "--fitness", "comfort"], ("--fitness comfort contradicts",)),
        ([str(multi), "--controller", "skyhook"], ("a tuning of the multi-input LQR weights",)),
        ([str(multi), "--landscape", "5"], ("--landscape: the multi-input LQR tuning has no weight-ratio map",)),
        ([str(multi), "--speed", "30"], ("--speed gives", "contradicting the stored scenario")),
    ):
        assert cli.main(["optimize", "--resume", *argv]) == 2, argv
        _one_line(capsys, *words)
    # the checkpoint of another run (the hook's, copied into the multi-input run): one line, never taken
    (multi / "checkpoint.npz").write_bytes((hook / "checkpoint.npz").read_bytes())
    assert cli.main(["optimize", "--resume", str(multi)]) == 2
    _one_line(capsys, "checkpoint")
    old = tmp_path / "old"
    old.mkdir()
    (old / "run.json").write_text(json.dumps({"format": cli.MULTI_RUN_FORMAT, "scenario": {}, "options": {}}))
    assert cli.main(["optimize", "--resume", str(old)]) == 2
    _one_line(capsys, "earlier vbikit", "start a new run with --out")
