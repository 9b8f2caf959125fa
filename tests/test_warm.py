"""Compiling the kernels ahead (vbikit.simulate.warm): the groups shared among processes by their measured
compile time, bad input one line and exit code 2, a failed group only a warning (a run compiles anyway)."""

from __future__ import annotations

import pytest

from vbikit.simulate import warm


def test_groups_are_shared_by_compile_time():
    parts = warm._share(["loop", "lanes", "one-wheel"], 2)
    assert sorted(map(sorted, parts)) == [["lanes", "one-wheel"], ["loop"]]  # 61 s against 34 + 33 s
    assert warm._share(["loop", "lanes"], 8) == [["loop"], ["lanes"]]  # never more processes than groups
    assert warm._share(["lanes"], 1) == [["lanes"]]


def test_bad_input_is_one_line_and_exit_2(capsys):
    assert warm.main(["nonsense"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown kernel group 'nonsense'" in err and "loop" in err
    assert warm.main(["--jobs", "0"]) == 2
    assert warm.main(["--jobs"]) == 2
    with pytest.raises(ValueError, match="unknown kernel group"):
        warm.warm(["loops"])


def test_a_failing_group_is_a_warning_not_a_failure(monkeypatch, capsys):
    monkeypatch.setattr(warm, "warm", lambda groups, jobs: (_ for _ in ()).throw(RuntimeError("exit codes [1]")))
    assert warm.main(["lanes"]) == 0
    assert "warning: exit codes [1]" in capsys.readouterr().err


def test_a_group_compiles_in_its_own_process():
    """The lanes group in one process (loaded from numba's cache after ``make test``'s warm step): it runs its
    crossings and reports a wall time."""
    t = warm.warm(["lanes"], jobs=1)
    assert 0.0 < t < 300.0
