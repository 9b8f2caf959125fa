"""The README's Python API examples run as they stand (each block asserts its own claims)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def api_blocks() -> list[str]:
    """The ```python blocks of the README section "The Python API", in order."""
    text = README.read_text(encoding="utf-8")
    start = text.index("\n## The Python API\n")
    end = text.index("\n## ", start + 1)
    return re.findall(r"```python\n(.*?)```", text[start:end], flags=re.S)


def api_sessions() -> list[tuple[str, int]]:
    """The ```pycon blocks (``>>>`` sessions) of the README section "The Python API", in order, with the
    README line (from 0) each starts on."""
    text = README.read_text(encoding="utf-8")
    start = text.index("\n## The Python API\n")
    end = text.index("\n## ", start + 1)
    return [(m.group(1), text.count("\n", 0, start + m.start(1)))
            for m in re.finditer(r"```pycon\n(.*?)```", text[start:end], flags=re.S)]


def test_readme_front_door_session_is_a_doctest(tmp_path, monkeypatch):
    """The front-door session runs as a doctest: every printed number must match."""
    import doctest

    sessions = api_sessions()
    assert sessions and "vbikit.simulate(" in sessions[0][0] and "to_xarray()" in sessions[0][0]
    monkeypatch.chdir(tmp_path)  # nothing it does may depend on (or write to) the working folder
    parser, runner = doctest.DocTestParser(), doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    out = []
    for i, (text, line) in enumerate(sessions):
        test = parser.get_doctest(text, {"__name__": "readme"}, f"README.md pycon block {i + 1}", str(README), line)
        assert len(test.examples) >= 5
        runner.run(test, out=out.append)
    assert runner.failures == 0, "".join(out)


def test_readme_api_section_has_the_examples():
    blocks = api_blocks()
    assert len(blocks) >= 2
    assert any("state_index" in b and "system.Feedback" in b for b in blocks)  # the skyhook example
    assert all(b.count("assert") >= 1 for b in blocks)  # each block checks what the text claims


def test_readme_api_blocks_run(capsys):
    namespace: dict = {"__name__": "readme"}
    for i, block in enumerate(api_blocks()):
        try:
            exec(compile(block, f"README.md python block {i + 1}", "exec"), namespace)
        except Exception as e:  # pragma: no cover - the failure message is the point
            pytest.fail(f"README python block {i + 1} fails: {type(e).__name__}: {e}")
    assert "W_k body acceleration" in capsys.readouterr().out


def test_states_are_named_in_the_layout_the_readme_gives():
    """z = [q_1..q_N, u_s, u_u, q_1'..q_N', u_s', u_u'] and the actuator acts +1 on m_s, -1 on m_u."""
    import numpy as np

    from vbikit import bridge, system, vehicle
    from vbikit.errors import ParameterError

    sysm = system.coupled_system(bridge.paper_beam(), vehicle.QuarterCar(), speed=20.0, n_modes=4)
    N, n = 4, sysm.n_dof
    expect = {"q_1": 0, "q_4": 3, "u_s": N, "u_u": N + 1, "q_1'": n, "q_3'": n + 2, "u_s'": n + N, "u_u'": n + N + 1}
    assert {k: sysm.state_index(k) for k in expect} == expect
    assert np.array_equal(sysm.vehicle.actuator, [1.0, -1.0])
    moving_mass = system.coupled_system(bridge.paper_beam(), vehicle.MovingMass(), speed=20.0, n_modes=2)
    assert moving_mass.state_index("u_m'") == 2 + 1 + 2
    for bad in ("q_5", "u_x", "u_s''", ""):
        with pytest.raises(ParameterError, match="states: q_1, q_2, q_3, q_4, u_s, u_u"):
            sysm.state_index(bad)
