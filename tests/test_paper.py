"""`vbikit paper --quick` end to end: files, figures, summary equal to `vbikit simulate`, reproducible; the report's
sections, numbered captions and plausibility flags; every phase announced; the section functions return their
parts of the summary."""

import contextlib
import io
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from strict_json import strict_load_all

from vbikit import cli, config, paper, report


@pytest.fixture(scope="module")
def run_output(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        assert cli.main(["paper", "--quick", "--out", str(out)]) == 0
    return out, err.getvalue(), std.getvalue()


@pytest.fixture(scope="module")
def quick(run_output):
    return run_output[0]


def test_report_files_and_figures(quick):
    for name in ("report.md", "report.html", "summary.json"):
        assert (quick / name).stat().st_size > 1000
    summ = json.loads((quick / "summary.json").read_text())
    written = strict_load_all(quick)  # every JSON file of the report (summary, the PSO's best.json, ...) is strict
    assert written["summary.json"] == summ and len(written) >= 2
    figs = summ["figures"]
    assert len(figs) >= 12  # Figs. 3-7, 9-13 of the paper, the PSO convergence and the weight-ratio map
    for f in figs:
        data = (quick / "figures" / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, f


def test_html_is_self_contained(quick):
    html = (quick / "report.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:)?//""", html)
    assert "<script" not in html and "<link" not in html
    assert html.count("data:image/png;base64,") == len(json.loads((quick / "summary.json").read_text())["figures"])


def test_summary_equals_vbikit_simulate(quick, capsys):
    summ = json.loads((quick / "summary.json").read_text())
    capsys.readouterr()
    for case in ("passive", "lqr", "pso-lqr"):
        c = summ["controllers"][case]
        argv = ["simulate", "--json", "--dt", repr(summ["settings"]["derived"]["dt_s"])]
        if c["kind"] == "lqr":
            argv += ["--controller", "lqr", "--weights", *map(repr, c["weights"]), "--reading", c["reading"],
                     "--design", c["design"], "--schedule", c["schedule"]]
        assert cli.main(argv) == 0
        sim = json.loads(capsys.readouterr().out)
        for k, v in summ["cases"][case]["rms"].items():
            ref = sim["rms"].get(k, sim.get("wk_rms_body_acceleration") if k == "weighted_body_acceleration" else None)
            assert v == ref, (case, k, v, ref)


def test_rerun_reproduces_summary_exactly_and_quiet_is_quiet(quick, tmp_path, capsys):
    capsys.readouterr()
    assert cli.main(["paper", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    assert cap.err == ""
    assert cap.out.strip().splitlines()[-1].endswith(str((tmp_path / "report.html").resolve()))
    assert (tmp_path / "summary.json").read_text() == (quick / "summary.json").read_text()


def test_readme_section_regenerated(quick, tmp_path):
    from vbikit.paper import README_END, README_FIGURES, README_START, update_readme

    summ = json.loads((quick / "summary.json").read_text())
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\nbefore\n{README_START}\nold\n{README_END}\nafter\n")
    update_readme(summ, quick, readme)
    text = readme.read_text()
    assert text.startswith("# x\n\nbefore\n") and text.endswith("after\n") and "old" not in text
    assert "### Table 2" in text and "Both readings" in text and "Monte Carlo" in text and "inerter help" in text
    assert paper.INITIAL_STATE in text
    pso = summ["cases"]["pso-lqr"]["rms"]["body_acceleration"]
    assert f"| {paper._sig(pso)} |" in text
    assert "](#d" not in text  # the explanations' anchors live in the report, not in the README
    for f in README_FIGURES:
        assert (tmp_path / "docs" / "figures" / f).read_bytes()[:4] == b"\x89PNG"


# ---------------------------------------------------------------- phases


def test_every_phase_is_announced_and_the_path_to_open_ends_the_output(run_output):
    out, err, std = run_output
    lines = err.splitlines()
    for k in range(1, 11):
        assert any(line.startswith(f"[{k}/10] ") for line in lines), k
    for reading in ("road-aware", "road-blind"):
        assert f"PSO {reading}: iteration 8/8, best fitness H" in err
        assert any(line.startswith("[") and "PSO" in line and reading in line for line in lines)
    assert any("Monte Carlo over 4 road realisations" in line for line in lines)
    assert any(line.startswith("[10/10] figures") for line in lines)
    order = [next(i for i, line in enumerate(lines) if line.startswith(f"[{k}/10] ")) for k in range(1, 11)]
    assert order == sorted(order)
    last = std.strip().splitlines()[-1]
    assert last.endswith(str((out / "report.html").resolve())) and "open" in last


# ---------------------------------------------------------------- the report


class _Doc(HTMLParser):
    def __init__(self):
        super().__init__()
        self.h2, self.ids, self.links, self.captions, self.num = [], [], [], [], 0
        self._h2 = self._cap = None
        self.imgs = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "h2":
            self._h2 = ""
        if tag == "a":
            self.links.append(a["href"])
        if tag == "p" and a.get("class") == "caption":
            self._cap = ""
        if tag == "td" and a.get("class") == "num":
            self.num += 1
        if tag == "img":
            self.imgs += 1

    def handle_data(self, data):
        if self._h2 is not None:
            self._h2 += data
        if self._cap is not None:
            self._cap += data

    def handle_endtag(self, tag):
        if tag == "h2":
            self.h2.append(self._h2)
            self._h2 = None
        if tag == "p" and self._cap is not None:
            self.captions.append(self._cap)
            self._cap = None


@pytest.fixture(scope="module")
def doc(quick):
    d = _Doc()
    d.feed((quick / "report.html").read_text())
    return d


def test_report_sections_contents_and_links(doc):
    assert doc.h2 == [f"{i + 1}. {t}" for i, t in enumerate(paper._SECTIONS)]
    toc = [link for link in doc.links if re.match(r"#\d+-", link)]
    assert len(toc) == len(paper._SECTIONS)
    for link in doc.links:
        assert link[1:] in doc.ids, link


def test_tables_and_figures_are_numbered_in_order(doc, quick):
    summ = json.loads((quick / "summary.json").read_text())
    tables = [c for c in doc.captions if c.startswith("Table")]
    figures = [c for c in doc.captions if c.startswith("Figure")]
    assert [int(re.match(r"Table (\d+)\.", c).group(1)) for c in tables] == list(range(1, len(tables) + 1))
    assert [int(re.match(r"Figure (\d+)\.", c).group(1)) for c in figures] == list(range(1, len(figures) + 1))
    assert len(figures) == len(summ["figures"]) == doc.imgs
    assert tables[0].startswith("Table 1. Inputs") and tables[1].startswith("Table 2. RMS")
    assert len(tables) >= 6 and doc.num > 100  # numbers are right-aligned cells


def test_inputs_table_holds_paper_table1_with_the_values_used(quick):
    md = (quick / "report.md").read_text()
    summ = json.loads((quick / "summary.json").read_text())
    for key, label, sym, unit, sc, pv in paper.PAPER_TABLE1:
        used = summ["settings"]["values_used"][key]
        assert f"| {label} | {sym} | {unit} | {pv * sc:.6g} | {used * sc:.6g} |" in md
    assert summ["settings"]["values_used"]["vehicle.b_s"] == 400.0


def test_table2_units_significant_figures_paper_columns_and_notes(quick):
    md = (quick / "report.md").read_text()
    summ = json.loads((quick / "summary.json").read_text())
    sec = md.split("**Table 2.**", 1)[1].split("## 3.", 1)[0].split("**Table 3.**", 1)[0]
    rows = [r for r in sec.splitlines() if r.startswith("| ")]
    # lift-off first (the physical model), then the linear reproduction, then the paper's columns
    assert rows[0].split("|")[3:6] == [" passive ", " LQR ", " PSO-LQR "]
    assert rows[0].split("|")[7:10] == [" linear: passive ", " linear: LQR ", " linear: PSO-LQR "]
    assert rows[0].split("|")[10:13] == [" paper: passive ", " paper: LQR ", " paper: PSO-LQR "]
    body = {r.split("|")[1].strip(): [c.strip() for c in r.split("|")[2:-1]] for r in rows[1:]}
    assert body["Suspension travel"][0] == "mm" and body["Bridge displacement at contact"][0] == "mm"
    assert body["Suspension travel"][8] == "9.64"  # the paper's 0.964 cm
    for label, cells in body.items():
        if cells[0] in ("%", "-"):  # the airborne share and DAF rows
            continue
        for c in cells[1:4] + cells[5:11]:
            if c not in ("-", "0"):
                digits = re.sub(r"e[+-]\d+$", "", c).lstrip("-").replace(".", "").lstrip("0")
                assert len(digits) == 3, (label, c)  # three significant figures
    ours = summ["cases"]["passive"]["rms"]["body_acceleration"]
    assert body["Body acceleration"][5] == paper._sig(ours)
    assert body["Body acceleration"][1] == paper._sig(summ["lift_off"]["passive"]["rms"]["body_acceleration"])
    # the bridge displacement is five orders above the paper's: the note points to its explanation
    assert "[D3](#d3-" in body["Bridge displacement at contact"][-1]
    assert "### " + paper._DIFF_TITLES["d3"] in md
    assert body["Tire dynamic force"][-1] == "-"  # no paper value, no note


def test_plausibility_flags_appear_when_exceeded_and_not_otherwise(quick):
    summ = json.loads((quick / "summary.json").read_text())
    fl = summ["plausibility"]["flags"]
    # the paper's printed weights in the road-blind reading: metres of travel and ~200 kN of actuator force
    kinds = {f["kind"] for f in fl["paper-weights road-blind"]}
    assert kinds == {"stroke", "actuator", "contact-loss"}
    assert summ["other_controllers"]["paper-weights road-blind"]["peak"]["suspension_travel"] > 0.1
    # it diverges: the simulation's warning is kept beside the case (not printed), and shown in the report
    assert any("diverges" in m for m in summ["plausibility"]["warnings"]["paper-weights road-blind"])
    assert "**diverges**" in (quick / "report.md").read_text()
    assert fl["passive"] and all(f["kind"] == "contact-loss" for f in fl["passive"])  # no actuator, no stroke flag
    html = (quick / "report.html").read_text()
    assert "exceeds the 100 mm stroke" in html and "5 kN" in html and "contact lost" in html
    # with limits nothing reaches, no flag and no warning is rendered
    lax = report.PlausibilityLimits(stroke=1e3, actuator_force=1e9, contact_force=-1e9)
    summ2 = {**summ, **paper.paper_plausibility(summ, lax)}
    summ2["plausibility"]["warnings"] = {}  # (the simulation's own divergence warnings are not thresholds)
    md2 = paper._markdown(summ2)
    assert "No case crosses a threshold." in md2
    assert "not physical as computed" not in md2 and "exceeds" not in md2 and "contact lost" not in md2
    assert "**stroke**" in md2  # the thresholds are still stated


def test_conventional_suspension_beside_the_inerter(quick):
    summ = json.loads((quick / "summary.json").read_text())
    cv = summ["conventional"]
    assert cv["b_s"] == 0.0
    a_i = summ["cases"]["passive"]["rms"]["body_acceleration"]
    a_0 = cv["cases"]["passive"]["rms"]["body_acceleration"]
    # regression (quick run, road seed 0, on-bridge window): 6.92 is also issue 11's value for the inerter car once
    # crossings start in equilibrium on the road; the conventional car is three times calmer
    assert a_i == pytest.approx(6.924, rel=1e-3) and a_0 == pytest.approx(2.202, rel=1e-3)
    md = (quick / "report.md").read_text()
    assert re.search(r"\*\*Answer\.\*\* On this case the passive inerter \(b_s = 400 kg\) hurts ride comfort: it "
                     r"multiplies the passive body acceleration RMS by 3\.\d", md)
    # the conventional car is what `vbikit simulate` computes with b_s = 0 (same grid)
    s0 = config.with_values(config.load(), {"vehicle.b_s": 0.0,
                                             "simulation.dt": summ["settings"]["derived"]["dt_s"]})
    _, res, _ = cli.run_case(s0)
    assert float(res.rms()["body_acceleration"][0]) == a_0


def test_model_reference_and_initial_state(quick):
    md = (quick / "report.md").read_text()
    assert "docs/model.md" in md and "MODEL.md" not in md.replace("docs/model.md", "")
    assert paper.INITIAL_STATE in md


def test_pso_folders_hold_the_optimize_files(quick, capsys):
    for folder, land in (("pso", True), ("pso-road-blind", False)):
        names = {p.name for p in (quick / folder).iterdir()}
        want = {"best.json", "history.csv", "convergence.png", "best.toml"} | (
            {"landscape.csv", "landscape.png"} if land else set())
        assert want <= names, (folder, names)
    summ = json.loads((quick / "summary.json").read_text())
    capsys.readouterr()
    assert cli.main(["simulate", "--config", str(quick / "pso" / "best.toml"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["rms"]["body_acceleration"] == summ["cases"]["pso-lqr"]["rms"]["body_acceleration"]


# ---------------------------------------------------------------- the section functions


@pytest.fixture(scope="module")
def prepared(quick):
    return paper.prepare_paper(config.load(), quick, quick=True)


def test_sections_return_their_parts_of_the_summary(prepared, quick):
    summ = json.loads((quick / "summary.json").read_text())
    assert paper.paper_modes(prepared) == {"frequencies_hz": summ["frequencies_hz"]}
    base = paper.paper_baseline(prepared)
    assert set(base.summary) == {"cases", "controllers"} and set(base.histories) == {"passive", "lqr"}
    assert json.loads(json.dumps(base.summary["cases"])) == {k: summ["cases"][k] for k in ("passive", "lqr")}
    theta = summ["controllers"]["pso-lqr"]["weights"]
    comp = paper.paper_comparison(prepared, theta)
    assert json.loads(json.dumps(comp.summary["cases"]["pso-lqr"])) == summ["cases"]["pso-lqr"]
    mc = paper.paper_monte_carlo(prepared, theta)
    assert json.loads(json.dumps(mc)) == {"monte_carlo": summ["monte_carlo"]}
    assert json.loads(json.dumps(paper.paper_gravity_off(prepared, theta))) == {"gravity_off": summ["gravity_off"]}
    pl = paper.paper_plausibility(summ, prepared.limits)
    assert pl == {"plausibility": summ["plausibility"]}


def test_tuning_section_writes_its_files_and_returns_its_record(prepared, tmp_path):
    from dataclasses import replace

    run = replace(prepared, out=Path(tmp_path), particles=4, iterations=2, n_land=3)
    lines = []
    run = replace(run, log=lines.append)
    part = paper.paper_tuning(run, "road-aware", key="pso", folder="t")
    rec = part.summary["pso"]
    assert set(part.summary) == {"pso"} and rec["particles"] == 4 and rec["iterations_requested"] == 2
    assert rec["weights"] == [float(x) for x in part.result.theta]
    assert len(rec["best_cost_history"]) == part.result.pso.iterations
    assert json.loads((tmp_path / "t" / "best.json").read_text())["weights"] == rec["weights"]
    assert part.landscape.cost.shape == (3, 3)
    assert lines[0].startswith("[3/10] PSO") and any("iteration 2/2" in line for line in lines)


def test_report_gives_the_dynamic_amplification(quick):
    """DAF of midspan displacement and moment for the three cases: above 1 on a rough road (the dynamic
    axle load adds to the static one; measured 1.13-1.58 in the quick run), and stated beside Table 2."""
    summ = json.loads((quick / "summary.json").read_text())
    for case in ("passive", "lqr", "pso-lqr"):
        d = summ["cases"][case]["daf"]
        assert set(d) == {"bridge_midspan_displacement", "bridge_midspan_moment"}
        assert all(1.0 < v < 3.0 for v in d.values()), (case, d)
    assert "Dynamic amplification (max over the record" in (quick / "report.md").read_text()


def test_lift_off_cases_beside_the_linear_ones(quick):
    """The report shows the three cases with unilateral tires beside Table 2; with lift-off no contact
    force is tensile and the passive car leaves the deck part of the time (class C road)."""
    md = (quick / "report.md").read_text()
    summ = json.loads((quick / "summary.json").read_text())
    lo = summ["lift_off"]
    assert set(lo) == {"passive", "lqr", "pso-lqr"}
    assert lo["passive"]["contact"]["min_contact_force"] >= 0.0 and not lo["passive"]["contact"]["tensile"]
    assert 0.01 < lo["passive"]["airborne_share"] < 0.5
    assert summ["cases"]["passive"]["contact"]["tensile"]  # the linear model pulls
    sec = md.split("**Table 2.**", 1)[1].split("## 3.", 1)[0]
    assert "lift-off" in sec.split("\n", 1)[0]
    assert "| Wheel off the deck / pulling it (share of the window) |" in sec


def test_controllers_a_car_can_run(quick):
    """The practical section: every controller within the force limit (RMS and peak), the semi-active skyhook
    absorbs energy, the half car's LQR beats its passive car; the report shows both tables."""
    summ = json.loads((quick / "summary.json").read_text())
    pr = summ["practical"]
    lim = pr["force_limit_N"]
    cs = pr["cases"]
    assert {"passive", "pso-lqr, ideal actuator", "pso-lqr, force limit", "skyhook, semi-active"} <= set(cs)
    for name, e in cs.items():
        if "limit" in name or "skyhook" in name:
            assert e["peak"].get("actuator_force", 0.0) <= lim * (1 + 1e-12), name
    assert cs["skyhook, semi-active"]["mean_actuator_power"] <= 0.0
    assert cs["pso-lqr, ideal actuator"]["peak"]["actuator_force"] > lim  # why the limit matters
    hc = pr["half_car"]
    assert hc["lqr, ideal actuator"]["rms"]["body_acceleration"] < hc["passive"]["rms"]["body_acceleration"]
    # the skyhook at both axles (measured on the full run: body 0.698 semi-active, 0.519 active against 0.767
    # passive m/s^2); the semi-active dampers only dissipate, every half-car actuator within the limit
    assert {"skyhook, semi-active", "skyhook, active"} <= set(hc)
    # the LQG from onboard sensors on the half car (full run: 0.396, the full-state LQR's 0.396 m/s^2)
    lqg = hc["lqg, onboard sensors, force limit"]["rms"]["body_acceleration"]
    assert abs(lqg / hc["lqr, force limit"]["rms"]["body_acceleration"] - 1.0) < 0.05
    for name in ("skyhook, semi-active", "skyhook, active", "lqg, onboard sensors, force limit"):
        e = hc[name]
        assert e["rms"]["body_acceleration"] < hc["passive"]["rms"]["body_acceleration"], name
        assert max(e["peak"]["actuator_force_1"], e["peak"]["actuator_force_2"]) <= lim * (1 + 1e-12), name
        assert e["monte_carlo_body_acceleration"]["std"] > 0.0 and "monte_carlo_pitch_acceleration" in e, name
    assert hc["skyhook, semi-active"]["mean_actuator_power"] <= 0.0
    md = (quick / "report.md").read_text()
    sec = md.split("## 8. Controllers a car can run", 1)[1].split("## 9.", 1)[0]
    assert "Half car: RMS over the on-bridge window" in sec and "skyhook, semi-active" in sec
    half = sec.split("Half car: RMS over the on-bridge window", 1)[1]
    assert "| skyhook, semi-active | skyhook, active |" in half and "| Actuator force peak, rear | kN |" in half
    assert "| Pitch acceleration, Monte Carlo | rad/s^2 |" in half
    assert "the LQG with the same weights from the default onboard sensors" in sec


def _small_summary():
    """The least a Table 2 needs: three linear cases, their lift-off crossings, the paper's values."""
    keys = [k for k, *_ in paper.CASE_KEYS]
    rms = {"passive": 1.0, "lqr": 0.5, "pso-lqr": 0.4}

    def case(f, tensile):
        return {"rms": {k: f * (i + 1) for i, k in enumerate(keys)}, "daf": {"bridge_midspan_moment": 1.2, "bridge_midspan_displacement": 1.1},
                "peak": {"suspension_travel": 0.01, "actuator_force": 3e3 * f},
                "contact": {"tensile_share": tensile, "min_contact_force": -1e3 if tensile else 1e3}}

    cases = {k: case(f, 0.12 if k == "passive" else 0.0) for k, f in rms.items()}
    lift = {k: {**case(0.9 * f if k == "passive" else f, 0.0), "airborne_share": 0.1 if k == "passive" else 0.0}
            for k, f in rms.items()}
    flags = {"passive": [{"kind": "contact-loss", "value": -1e3, "limit": 0.0, "message": "contact lost"}],
             "lqr": [], "pso-lqr": []}
    return {"cases": cases, "lift_off": lift, "paper_table2": paper.PAPER_TABLE2,
            "controllers": {"lqr": {"weights": [1e8, 1e12, 1e14], "design": "coupled", "schedule": "frozen"},
                            "pso-lqr": {"weights": [1e8, 2e14, 1e15]}},
            "pso": {"particles": 4, "iterations_requested": 2},
            "plausibility": {"limits": {"stroke_m": 0.1, "actuator_force_n": 5e3, "contact_force_n": 0.0},
                             "flags": flags}}


def test_table2_leads_with_the_lift_off_results_and_says_why():
    """Table 2 (paper._table2, small inputs: no paper run): the lift-off crossings in the first three columns,
    the linear reproduction and the paper's values beside them; the lift-off cases within the limits are
    said to be so (not all flagged 'not physical'); the text says why the models differ, with the numbers."""
    summ = _small_summary()
    lines = paper._table2(summ, paper._Numbering())
    text = "\n".join(lines)
    header = next(r for r in lines if r.startswith("| RMS"))
    assert header.split("|")[3:6] == [" passive ", " LQR ", " PSO-LQR "] and " linear: passive " in header
    row = next(r for r in lines if r.startswith("| Body acceleration |")).split("|")
    # body_acceleration is the third CASE_KEY: lift-off passive 0.9 * 3, linear 1.0 * 3, paper 8.15
    assert [c.strip() for c in row[3:6]] == ["2.70", "1.50", "1.20"]
    assert [c.strip() for c in row[7:10]] == ["3.00", "1.50", "1.20"] and row[10].strip() == "8.15"
    assert "**passive, lift-off: within every plausibility limit.**" in text
    assert "**LQR, lift-off: within every plausibility limit.**" in text
    assert "**passive, linear model: not physical as computed:** contact lost" in text
    assert text.count("not physical") == 1
    assert "the linear tire pulls on 12.0 % of the window" in text and "leaves the deck for 10.0 %" in text
    assert "2.70 m/s^2 against 3.00 m/s^2 linear (-10%)" in text
    assert "LQR: the wheel stays on the deck, so both models give the same crossing" in text
    assert "| Wheel off the deck / pulling it (share of the window) | % | 10.0 % airborne |" in text
    # an actuator over the limit is still said, for the lift-off case too
    summ["lift_off"]["lqr"]["peak"]["actuator_force"] = 9e4
    text = "\n".join(paper._table2(summ, paper._Numbering()))
    assert "**LQR, lift-off: outside a car's limits:** peak actuator force" in text
