"""The text an engineer reads (issue 22, item 3 and the --plot part of item 7): `simulate` prints the signed maximum
and minimum of every output with their times, the RMS, the DAF where a static reference exists and the unit, forces
in kN and moments in kN·m (files stay SI); `--envelope N` prints the governing sections and writes the full table to
--out; `--plot` without --out writes its figures into one named folder, not the working folder."""

import csv
from pathlib import Path

import numpy as np
import pytest
from strict_json import strict_load_all, strict_loads

from vbikit import cli

FRYBA = Path(__file__).resolve().parents[1] / "examples" / "fryba_moving_force.toml"  # P = 15107.4 N, L = 45 m


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _row(text: str, label: str) -> dict:
    """The table row of ``label``: max, t_max, min, t_min, RMS, DAF (None for '-') and unit, read from the right."""
    line = next(ln for ln in text.splitlines() if ln.startswith(f"  {label}  "))
    tok = line.split()
    num = [None if v == "-" else float(v) for v in tok[-7:-1]]
    return dict(zip(("max", "t_max", "min", "t_min", "rms", "daf"), num), unit=tok[-1])


def _histories(folder: Path):
    with open(folder / "histories.csv", newline="") as f:
        rows = list(csv.reader(f))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    return {h: data[:, i] for i, h in enumerate(head)}


@pytest.fixture(scope="module")
def fryba(tmp_path_factory):
    """One moving-force crossing with --out (text on stdout) and its files."""
    out = tmp_path_factory.mktemp("fryba") / "o"
    import contextlib
    import io

    std, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(std), contextlib.redirect_stderr(err):
        assert cli.main(["simulate", "--config", str(FRYBA), "--out", str(out)]) == 0, err.getvalue()
    return std.getvalue(), strict_loads((out / "summary.json").read_text()), _histories(out)


def test_signed_extremes_with_times(fryba):
    """The midspan deflection is printed as its signed maximum and minimum (the minimum: the deck sags, < 0),
    each at the time it occurs in histories.csv; today one unsigned "peak" = |max| and no time."""
    text, summ, hist = fryba
    assert "peak" not in text.splitlines()[2] and "max" in text and "at t (s)" in text
    r = _row(text, "Bridge displacement at midspan")
    on = hist["on_bridge"] == 1
    w, t = hist["bridge_midspan_displacement"][on], hist["t_s"][on]
    assert r["min"] == pytest.approx(w.min(), rel=1e-4) and r["min"] < -1e-3  # m, signed: the deck sags 1.28 mm
    assert r["max"] == pytest.approx(w.max(), rel=1e-4, abs=1e-12) and r["max"] < 1e-5
    assert r["t_min"] == pytest.approx(t[np.argmin(w)], abs=1e-3) and 1.0 < r["t_min"] < 1.25  # near midspan
    assert r["t_max"] == pytest.approx(t[np.argmax(w)], abs=1e-3)
    assert -r["min"] == pytest.approx(summ["peak"]["bridge_midspan_displacement"], rel=1e-4)  # |min| is the peak
    e = summ["extremes"]["bridge_midspan_displacement"]  # SI in the file, with the times
    assert (e["min"], e["t_min"]) == (pytest.approx(w.min(), rel=1e-8), pytest.approx(t[np.argmin(w)], abs=1e-9))  # csv: 9 digits
    assert r["unit"] == "m" and r["rms"] == pytest.approx(summ["rms"]["bridge_midspan_displacement"], rel=1e-4)


def test_forces_in_kn_moments_in_kn_m_and_the_daf(fryba):
    """Forces in kN, moments in kN·m in the text (SI in summary.json); the DAF printed where a static reference
    exists (midspan displacement and moment), '-' where none (shear at midspan, the reactions)."""
    text, summ, hist = fryba
    P = 15107.4
    c = _row(text, "Contact force (with W)")
    assert c["unit"] == "kN" and c["max"] == pytest.approx(P / 1e3, rel=1e-4) == c["min"]
    assert summ["extremes"]["contact_force"]["max"] == pytest.approx(P, rel=1e-12)  # N in the file
    m = _row(text, "Bridge bending moment at midspan (sagging +)")
    assert m["unit"] == "kN·m"
    assert m["max"] == pytest.approx(summ["extremes"]["bridge_midspan_moment"]["max"] / 1e3, rel=1e-4)
    # the moment's DAF: its peak over the static peak P L / 4 (the load at midspan)
    assert m["daf"] == pytest.approx(summ["daf"]["bridge_midspan_moment"], abs=1e-4)
    assert m["daf"] == pytest.approx(summ["peak"]["bridge_midspan_moment"] / (P * 45.0 / 4), abs=2e-3)
    d = _row(text, "Bridge displacement at midspan")
    assert d["daf"] == pytest.approx(summ["daf"]["bridge_midspan_displacement"], abs=1e-4) and d["daf"] > 1.0
    # the shear's DAF: signed against its governing static peak (P/2 just either side of midspan)
    assert _row(text, "Bridge shear at midspan")["daf"] == pytest.approx(summ["daf"]["bridge_midspan_shear"], abs=1e-4)
    left = _row(text, "bridge_reaction_left")
    assert left["unit"] == "kN" and left["max"] == pytest.approx(P / 1e3, rel=1e-4)  # the load over the left pin


def test_envelope_prints_governing_sections_and_writes_the_table(tmp_path, capsys):
    """--envelope 41: no row per section in the text (today 4 x 41 of them), the governing max and min of each
    quantity with where and when; the full table (41 rows) in envelope.csv, the same numbers as summary.json."""
    out = tmp_path / "o"
    code, text, err = run(["simulate", "--config", FRYBA, "--envelope", "41", "--out", out], capsys)
    assert code == 0, err
    assert "_at_" not in text and len(text.splitlines()) < 30  # not 41 rows per quantity
    env = strict_loads((out / "summary.json").read_text())["envelope"]
    with open(out / "envelope.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 41
    assert [float(r["x_m"]) for r in rows] == pytest.approx(np.linspace(0, 45, 41))
    for q, u in (("displacement", "m"), ("moment", "N_m")):
        for what in ("max", "min"):
            np.testing.assert_allclose([float(r[f"{q}_{what}_{u}"]) for r in rows], env[f"{q}_{what}"], rtol=1e-8)
            np.testing.assert_allclose([float(r[f"t_{q}_{what}_s"]) for r in rows], env[f"t_{q}_{what}"], rtol=1e-8)
            np.testing.assert_allclose([float(r[f"static_{q}_{what}_{u}"]) for r in rows], env[f"static_{q}_{what}"],
                                       rtol=1e-8)
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("  bending moment (sagging +)"))
    tok = lines[i].split()  # ... max value x t static ratio unit
    j = int(np.argmax(env["moment_max"]))
    assert tok[-1] == "kN·m" and float(tok[-6]) == pytest.approx(env["moment_max"][j] / 1e3, rel=1e-4)
    assert float(tok[-5]) == pytest.approx(env["x"][j], abs=1e-2) and float(tok[-4]) == pytest.approx(
        env["t_moment_max"][j], abs=1e-3)
    assert float(tok[-3]) == pytest.approx(env["static_moment_max"][j] / 1e3, rel=1e-4)
    # the governing sagging moment is near midspan, above the static P L / 4 of the load there
    assert abs(env["x"][j] - 22.5) <= 2.25 and float(tok[-2]) > 1.0
    tok = lines[i - 1].split()  # the displacement's rows come first: its min just above the moment's max
    k = int(np.argmin(env["displacement_min"]))
    assert tok[0] == "min" and float(tok[1]) == pytest.approx(env["displacement_min"][k], rel=1e-4)
    assert f"written to {out / 'envelope.csv'}" in text
    code, text, err = run(["simulate", "--config", FRYBA, "--envelope", "41"], capsys)
    assert code == 0 and "_at_" not in text and "--out DIR writes it" in text


def test_plot_without_out_writes_one_named_folder(tmp_path, capsys, monkeypatch):
    """--plot without --out: no PNG in the working folder; the figures in ./vbikit-plots (a set with its manifest),
    whose path is printed (on stderr with --json, so stdout stays one JSON document)."""
    monkeypatch.chdir(tmp_path)
    code, text, err = run(["simulate", "--config", FRYBA, "--plot", "--envelope", "5", "--json"], capsys)
    assert code == 0, err
    strict_loads(text)
    assert list(tmp_path.glob("*.png")) == []
    folder = tmp_path / cli.PLOT_FOLDER
    names = {f["name"] for f in strict_load_all(folder)["manifest.json"]["files"]}
    assert names == {"bridge_contact_displacement.png", "bridge_midspan_displacement.png", "envelope.png"}
    for n in names:
        assert (folder / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"figures (3) written to {folder.resolve()}" in err
