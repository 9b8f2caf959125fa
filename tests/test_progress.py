"""The progress line (issue 22, item 7): one carriage-return-updated line on a terminal's stderr, shown
only after ``_progress.AFTER`` s, ended with a newline; nothing off a terminal or with ``--quiet``;
never on stdout, so ``simulate --json`` stays strict JSON with it on."""

import io
import json
import sys

import pytest

from vbikit import _progress, cli
from vbikit._progress import Progress

FAST = "[bridge]\nn_modes = 3\n[simulation]\nspeed = 25.0\n[road]\nn_harmonics = 200\n"


class Terminal(io.StringIO):
    """A stream that says it is a terminal (no file descriptor: ``COLUMNS`` wide)."""

    def isatty(self):
        return True


@pytest.fixture(autouse=True)
def _wide(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # a stream without a terminal size: shutil's, from COLUMNS


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _segments(text: str) -> list[str]:
    """What a terminal shows, one entry per redraw or line (the padding stripped)."""
    return [s.rstrip() for s in text.replace("\r", "\n").split("\n") if s.strip()]


def _screen(text: str) -> list[str]:
    """What a terminal shows at the end: a carriage return moves to column 0, later text overwrites."""
    lines, cur, col = [], [], 0
    for ch in text.replace("\033[K", "\0"):  # ESC [ K: erase from the cursor to the end of the line
        if ch == "\0":
            del cur[col:]
        elif ch == "\r":
            col = 0
        elif ch == "\n":
            lines.append("".join(cur).rstrip())
            cur, col = [], 0
        else:
            cur[col:col + 1] = [ch]
            col += 1
    return lines + (["".join(cur).rstrip()] if cur else [])


def _strict(text: str):
    def refuse(c):
        raise ValueError(f"non-finite JSON constant {c}")

    return json.loads(text, parse_constant=refuse)


def test_the_line_shows_after_the_threshold_with_count_percent_elapsed_and_time_left():
    clock, term = Clock(), Terminal()
    p = Progress("optimize", 10, "iterations", stream=term, after=2.0, clock=clock, tick=0)
    clock.t += 1.0
    p.update(1, stage="PSO", detail="best fitness 2.50000 (feasible)")  # 1 s in: below the threshold
    assert term.getvalue() == ""
    clock.t += 2.0  # 3 s in, 2 s after the first update: 2 more iterations at 1 per s
    p.update(3, detail="best fitness 2.40000 (feasible)")
    shown = term.getvalue()
    assert shown.startswith("\r") and "\n" not in shown
    assert _segments(shown) == ["optimize: PSO  [###.........] 3/10 iterations  30%  elapsed 3 s, left 7 s  "
                                "best fitness 2.40000 (feasible)"]
    clock.t += 7.0
    p.update(10, detail="best fitness 2.30000 (feasible)")
    p.close()
    out = term.getvalue()
    assert out.endswith("\n") and out.count("\n") == 1
    last = _segments(out)[-1]
    assert "10/10 iterations 100%" in last and "elapsed 10 s" in last and "left" not in last
    assert last.endswith("best fitness 2.30000 (feasible)")
    p.update(11)  # after close: nothing more
    assert term.getvalue() == out


def test_a_short_run_stays_silent_and_the_threshold_is_the_module_default(monkeypatch):
    clock, term = Clock(), Terminal()
    assert _progress.AFTER == 2.0
    with Progress("study", 4, "cases", stream=term, clock=clock, tick=0) as p:
        for k in range(1, 5):
            clock.t += 0.45  # done at 1.8 s: never past AFTER
            p.update(k)
    assert term.getvalue() == ""  # closed without a line: no newline either
    monkeypatch.setattr(_progress, "AFTER", 0.5)
    with Progress("study", 4, "cases", stream=term, clock=clock, tick=0) as p:
        clock.t += 0.4
        p.update(1)
        assert term.getvalue() == ""
        clock.t += 0.2
        p.update(2)
        assert "2/4 cases" in term.getvalue()
    assert term.getvalue().endswith("\n")


def test_nothing_off_a_terminal_or_when_quiet_but_log_lines_off_a_terminal():
    clock = Clock()
    for stream, quiet in ((io.StringIO(), False), (Terminal(), True)):
        with Progress("paper", 3, stream=stream, quiet=quiet, after=0.0, clock=clock, tick=0) as p:
            clock.t += 5.0
            p.update(1, stage="PSO")
            p.write("[2/3] PSO")
        assert not p.enabled
        assert stream.getvalue() == ("" if quiet else "[2/3] PSO\n")  # a pipe gets the log, not the line


def test_a_log_line_or_warning_goes_above_the_line_which_is_drawn_again():
    clock, term = Clock(), Terminal()
    with Progress("paper", 10, "stages", stream=term, after=0.0, clock=clock, tick=0, eta=False) as p:
        p.update(2, stage="PSO of the LQR weights")
        p.write("[3/10] PSO of the LQR weights")
        with p.paused():
            term.write("vbikit: warning: x\n")
        clock.t += 65.0
        p.update(3)
    seg = _segments(term.getvalue())
    assert seg[0] == "paper: PSO of the LQR weights  [##..........] 2/10 stages  20%  elapsed 0 s"
    # on the screen: each log line whole on a line of its own, the progress line last (and ended)
    assert _screen(term.getvalue()) == ["[3/10] PSO of the LQR weights", "vbikit: warning: x",
                                        "paper: PSO of the LQR weights  [###.........] 3/10 stages  30%  "
                                        "elapsed 1 min 05 s"]
    assert term.getvalue().endswith("\n")


def test_the_line_fits_the_terminal(monkeypatch):
    """On 80 columns the bar goes first, then the unit (the PSO's fitness stays readable), then it is cut."""
    monkeypatch.setenv("COLUMNS", "80")
    clock, term = Clock(), Terminal()
    with Progress("optimize", 10, "iterations", stream=term, after=0.0, clock=clock, tick=0) as p:
        p.update(1, stage="PSO")
        clock.t += 15.0
        p.update(9, detail="best fitness 2.30000 (feasible)")
        assert _segments(term.getvalue())[-1] == "optimize: PSO  9/10  90%  15 s (2 s left)  best fitness 2.30000 (feasible)"
        p.update(detail="best fitness 2.30000 (feasible) " + "x" * 200)
    assert all(len(s) <= 79 for s in term.getvalue().replace("\r", "\n").split("\n"))
    assert _segments(term.getvalue())[-1].endswith("(feasible) x...")


def test_the_background_tick_keeps_the_elapsed_time_current():
    """With no update at all (one long compiled call) the line still shows and counts."""
    import time

    term = Terminal()
    with Progress("simulate", stream=term, after=0.0, tick=0.01) as p:
        p.update(stage="running the crossing")  # one draw
        t0 = time.monotonic()
        while term.getvalue().count("\r") < 3 and time.monotonic() - t0 < 10.0:  # two ticks (a loaded machine)
            time.sleep(0.01)
        n = term.getvalue().count("\r")
    assert n >= 3 and _segments(term.getvalue())[-1].startswith("simulate: running the crossing  elapsed ")
    assert not p._thread.is_alive()


def _terminal(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    monkeypatch.setattr(_progress, "AFTER", 0.0)
    monkeypatch.setattr(cli, "NOTICE_AFTER", 1e6)  # the first-run notice is test_one_loop's


def test_simulate_json_stays_strict_with_the_line_on_and_quiet_turns_it_off(tmp_path, monkeypatch, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text(FAST)
    _terminal(monkeypatch)
    capsys.readouterr()
    assert cli.main(["simulate", "--config", str(cfg), "--json"]) == 0
    cap = capsys.readouterr()
    d = _strict(cap.out)  # stdout: the JSON only
    assert d["rms"]["body_acceleration"] > 0
    seg = _segments(cap.err)
    assert any(s.startswith("simulate: building the model  elapsed") for s in seg)
    assert any(s.startswith("simulate: running the crossing  elapsed") for s in seg)
    screen = _screen(cap.err)  # the warnings whole (this road lifts the wheel off), the line last, ended
    assert screen[-1].startswith("simulate: done  elapsed") and cap.err.endswith("\n")
    assert len(screen) > 1 and all(s.startswith("vbikit: warning: ") for s in screen[:-1])
    assert cli.main(["simulate", "--config", str(cfg), "--json", "--quiet"]) == 0
    cap2 = capsys.readouterr()  # the warnings stay (whole lines), the progress line goes
    assert "\r" not in cap2.err and "simulate:" not in cap2.err and _strict(cap2.out) == d
    assert cap2.err.splitlines() == screen[:-1]
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)  # a pipe: no line either
    assert cli.main(["simulate", "--config", str(cfg), "--json"]) == 0
    cap3 = capsys.readouterr()
    assert cap3.err == cap2.err and _strict(cap3.out) == d


def test_optimize_line_ends_with_the_results_fitness_and_quiet_is_quiet(tmp_path, monkeypatch, capsys):
    cfg = tmp_path / "q.toml"
    cfg.write_text(FAST + "[controller]\nkind = 'lqr'\nschedule = 'constant'\n")
    _terminal(monkeypatch)
    capsys.readouterr()
    argv = ["optimize", "--config", str(cfg), "--particles", "4", "--iterations", "2", "--landscape", "0"]
    assert cli.main([*argv, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    best = json.loads((tmp_path / "a" / "best.json").read_text())
    pso = [s for s in _segments(err) if s.startswith("optimize: PSO")]
    assert "2/2 iterations 100%" in pso[-1] and f"best fitness {best['fitness']:.5f} (feasible" in pso[-1]
    assert err.endswith("\n")
    assert cli.main([*argv, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert json.loads((tmp_path / "b" / "best.json").read_text())["fitness"] == best["fitness"]


def test_study_line_counts_cases_and_off_a_terminal_only_the_banner(tmp_path, monkeypatch, capsys):
    f = tmp_path / "st.toml"
    f.write_text(FAST + "[study]\nseeds = 2\nchunk = 1\n[study.axes]\n\"simulation.speed\" = [20.0, 25.0]\n")
    _terminal(monkeypatch)
    capsys.readouterr()
    assert cli.main(["study", str(f), "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    screen = _screen(err)  # the banner, then the line (ended)
    banner = f"study {f}: 2 points x 2 seeds = 4 cases in 4 chunks, serially"
    assert len(screen) == 2 and screen[0] == banner and err.endswith("\n")
    assert screen[1].startswith("study  [############] 4/4 cases 100%  elapsed ") and "cases/s" in screen[1]
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert cli.main(["study", str(f), "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and err.splitlines() == [banner]
    assert cli.main(["study", str(f), "--out", str(tmp_path / "c"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_paper_log_moves_the_line_by_phase():
    clock, term = Clock(), Terminal()
    with Progress("paper", unit="stages", stream=term, after=0.0, clock=clock, tick=0, eta=False) as line:
        log = cli._paper_log(line)
        log("[1/10] bridge modes")
        log("       modes: 1 Hz")
        clock.t += 3.0
        log("[3/10] PSO of the LQR weights, road-aware reading")
        assert line.done == 2 and line.total == 10 and line.detail.startswith("PSO of the LQR weights")
        line.update(line.total)
    assert _screen(term.getvalue()) == ["[1/10] bridge modes", "       modes: 1 Hz",
                                        "[3/10] PSO of the LQR weights, road-aware reading",
                                        "paper  [############] 10/10 stages 100%  elapsed 3 s  PSO of the LQR weights, "
                                        "road-aware reading"]


@pytest.mark.parametrize("command", ["simulate", "optimize", "paper", "study"])
def test_quiet_is_an_option_of_every_command_that_runs_crossings(command):
    sp = cli.build_parser()._subparsers._group_actions[0].choices[command]
    assert "--quiet" in sp.option_names()


def test_a_broken_stderr_turns_the_line_off_without_an_error():
    class Broken(Terminal):
        def write(self, s):
            raise BrokenPipeError(32, "Broken pipe")

    with Progress("study", 4, stream=Broken(), after=0.0, tick=0) as p:
        p.update(1)
        assert not p.enabled
        p.update(2)


def test_a_warning_during_the_run_takes_the_progress_lines_place(monkeypatch, capsys):
    """The CLI's warnings (cli._show_warning, its warnings.showwarning) erase a progress line drawn there."""
    _terminal(monkeypatch)
    with Progress("study", 4, "cases", tick=0) as p:  # sys.stderr, the captured one that says it is a terminal
        p.update(1, detail="x" * 60)
        cli._show_warning(UserWarning("short"), UserWarning, "f", 1)
        p.update(2)
    err = capsys.readouterr().err
    assert _screen(err) == ["vbikit: warning: short", _segments(err)[-1]] and "2/4 cases" in _screen(err)[-1]
