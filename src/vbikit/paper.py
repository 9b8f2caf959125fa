"""The paper's case study in one call: every figure and table of Sections 2.3 and 4 recomputed.

``vbikit paper`` (what ``make run`` calls) runs :func:`run_paper` on the
embedded defaults (Table 1, class C road, 20 m/s, 5 modes) and writes
``report.md``, a self-contained ``report.html``, ``summary.json``, the figures
(PNG) and, in ``pso/`` and ``pso-road-blind/``, the files of both PSO runs
(the same files ``vbikit optimize`` writes).

:func:`run_paper` runs one function per section; each returns its part of the
summary: :func:`prepare_paper` (modes, system, road), :func:`paper_modes`,
:func:`paper_baseline` (passive vs untuned LQR), :func:`paper_tuning` (a PSO
run), :func:`paper_comparison` (PSO-LQR), :func:`paper_readings` (the paper's
weights and the road-blind reading), :func:`paper_gravity_off`,
:func:`paper_conventional` (b_s = 0), :func:`paper_monte_carlo`,
:func:`paper_plausibility`, :func:`paper_figures` and :func:`write_report`.
"""

from __future__ import annotations

import json
import math
import platform
import re
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from . import __version__, bridge, config, metrics, report, road as road_mod, tuning
from .control import LQR, Passive
from .errors import AccuracyWarning
from .files import encode_infinite
from .simulate import road_inputs, simulate

__all__ = ["run_paper", "PAPER_TABLE1", "PAPER_TABLE2", "CASE_KEYS", "INITIAL_STATE", "LARGE_DIFFERENCE",
           "PaperRun", "CasesPart", "TuningPart", "prepare_paper", "paper_modes", "paper_baseline", "paper_tuning",
           "paper_weight_fitness", "paper_comparison", "paper_readings", "paper_gravity_off", "paper_conventional", "paper_monte_carlo",
           "paper_plausibility", "paper_figures", "write_report", "update_readme"]

#: The paper's Table 1: key (as in ``config.get_value``), symbol, unit shown, scale to that unit, paper value (SI).
PAPER_TABLE1 = (
    ("vehicle.m_s", "Sprung mass", "m_s", "kg", 1.0, 1460.0),
    ("vehicle.m_u", "Unsprung mass", "m_u", "kg", 1.0, 80.0),
    ("vehicle.k_s", "Suspension stiffness", "k_s", "N/m", 1.0, 2.944e4),
    ("vehicle.c_s", "Suspension damping", "c_s", "N s/m", 1.0, 8760.0),
    ("vehicle.k_u", "Tire stiffness", "k_u", "N/m", 1.0, 2.5e6),
    ("vehicle.c_u", "Tire damping", "c_u", "N s/m", 1.0, 700.0),
    ("vehicle.b_s", "Inertance of the inerter", "b_s", "kg", 1.0, 400.0),
    ("bridge.length", "Length", "L", "m", 1.0, 45.0),
    ("bridge.height", "Height", "h", "m", 1.0, 1.8),
    ("bridge.width", "Width", "b", "m", 1.0, 9.8),
    ("bridge.density", "Density", "rho", "kg/m^3", 1.0, 2500.0),
    ("bridge.youngs_modulus", "Elastic modulus", "E", "GPa", 1e-9, 7e9),
    ("bridge.left.k_t", "Boundary translational stiffness", "k_t", "N/m", 1.0, 4.5e10),
    ("bridge.left.c_t", "Boundary translational damping", "c_t", "N s/m", 1.0, 1e5),
    ("bridge.left.k_r", "Boundary rotational stiffness", "k_r", "N m/rad", 1.0, 8.6e12),
    ("bridge.left.c_r", "Boundary rotational damping", "c_r", "N m s/rad", 1.0, 2.5e8),
)

#: The paper's Table 2 and Sec. 4 numbers (RMS), SI units.
PAPER_TABLE2 = {
    "passive": {"contact_force": 49436.04, "body_acceleration": 8.15, "suspension_travel": 0.00964,
                "bridge_contact_displacement": 2.79e-8},
    "lqr": {"contact_force": 48300.27, "body_acceleration": 5.70, "suspension_travel": 0.00539,
            "bridge_contact_displacement": 1.46e-8},
    "pso-lqr": {"contact_force": 46828.94, "body_acceleration": 3.04, "suspension_travel": 0.00296,
                "bridge_contact_displacement": 1.27e-8, "bridge_midspan_displacement": 0.985e-8},
}

#: Rows of the RMS tables: key, label, unit shown, scale from SI to that unit.
CASE_KEYS = (
    ("contact_force", "Vehicle-bridge contact force (with W)", "kN", 1e-3),
    ("tire_force", "Tire dynamic force", "kN", 1e-3),
    ("body_acceleration", "Body acceleration", "m/s^2", 1.0),
    ("weighted_body_acceleration", "Body acceleration, ISO 2631-1 W_k", "m/s^2", 1.0),
    ("suspension_travel", "Suspension travel", "mm", 1e3),
    ("tire_deflection", "Tire deflection", "mm", 1e3),
    ("bridge_contact_displacement", "Bridge displacement at contact", "mm", 1e3),
    ("bridge_midspan_displacement", "Bridge displacement at midspan", "mm", 1e3),
    ("actuator_force", "Actuator force", "kN", 1e-3),
)

#: Outputs whose dynamic amplification factor the report gives.
DAF_KEYS = ("bridge_midspan_displacement", "bridge_midspan_moment")

#: The initial state of every crossing, as the report states it.
INITIAL_STATE = ("each crossing starts in static equilibrium on the road under its wheels: the vehicle displaced with "
                 "the road elevation at x_start, at zero vertical velocity; the bridge at rest")

#: Relative difference from the paper's value above which Table 2 points to an explanation.
LARGE_DIFFERENCE = 0.25

#: Which explanation (a heading of "Differences from the paper") covers each row of Table 2.
_EXPLAINED_BY = {"contact_force": "d2", "body_acceleration": "d1", "suspension_travel": "d1",
                 "bridge_contact_displacement": "d3", "bridge_midspan_displacement": "d3"}
_DIFF_TITLES = {"d1": "D1. Vehicle outputs: road realisation and the LQR weights",
                "d2": "D2. Vehicle-bridge force: three times the axle load",
                "d3": "D3. Bridge displacement: five orders of magnitude",
                "d4": "D4. PSO optimum", "d5": "D5. Modes", "d6": "D6. Support dashpots and the static axle load"}

_NAMES = {"passive": "passive", "lqr": "LQR", "pso-lqr": "PSO-LQR"}


def _slug(text: str) -> str:
    return report._slug(text)


def _anchor(key: str) -> str:
    return "#" + _slug(_DIFF_TITLES[key])


# ------------------------------------------------------------------ the run

def _quiet(msg: str) -> None:
    """The default log: say nothing.

    Parameters
    ----------
    msg : str
        The line that would be logged.

    Returns
    -------
    None
    """


@dataclass(frozen=True, eq=False)
class PaperRun:
    """What every section of the case study shares: the scenario, sizes, the modes, one time grid, the road.

    Built by :func:`prepare_paper`.

    Parameters
    ----------
    s : config.Scenario
        The scenario.
    out : pathlib.Path
        Output folder.
    particles, iterations : int
        PSO swarm size and iterations.
    n_mc : int
        Number of Monte Carlo road realisations.
    n_land : int
        Size of the n x n weight-ratio landscape.
    quick : bool
        Whether this is the small end-to-end run.
    modes, modes_fem : bridge.Modes
        The modes used (``bridge.method``) and the FEM modes (a check).
    plan : simulate.Plan
        The one time grid of every case (the controlled default time step).
    profile : road profile or None
        The road (None for a smooth road).
    road_rms : float
        RMS road elevation under the wheel on the bridge, m.
    limits : report.PlausibilityLimits
        Plausibility thresholds.
    log : callable
        Receives one line per phase and PSO progress lines.
    """

    s: config.Scenario
    out: Path
    particles: int
    iterations: int
    n_mc: int
    n_land: int
    quick: bool
    modes: Any
    modes_fem: Any
    plan: Any
    profile: Any
    road_rms: float
    limits: report.PlausibilityLimits
    log: Callable[[str], None] = _quiet

    def controller(self, weights, reading: str = "road-aware") -> LQR:
        """The scenario's LQR (design, schedule, r, force limit) with these weights and reading.

        Parameters
        ----------
        weights : sequence of 3 floats
            theta_1..theta_3 (dimensionless weights of body acceleration,
            suspension travel, tire deflection).
        reading : str
            ``"road-aware"`` or ``"road-blind"``.

        Returns
        -------
        control.LQR
        """
        c = self.s.controller
        return LQR(weights=tuple(float(x) for x in weights), reading=reading, design=c.design, schedule=c.schedule,
                   r=c.r, force_limit=c.force_limit, n_min=self.s.road.n_min)

    @property
    def baseline_weights(self) -> tuple:
        """The untuned 'LQR' weights: the scenario's own if its controller is an LQR, else the documented baseline."""
        c = self.s.controller
        return tuple(float(x) for x in (c.weights if c.kind == "lqr" else config.BASELINE_WEIGHTS))


class CasesPart(NamedTuple):
    """Some crossings: their part of the summary and their results.

    Parameters
    ----------
    summary : dict
        ``{"cases": {name: {"rms", "peak", "contact", ...}}, "controllers": {name: settings}}`` (SI units).
    histories : dict
        Name -> ``simulate.Results`` (time histories).
    """

    summary: dict
    histories: dict


class TuningPart(NamedTuple):
    """A PSO run: its part of the summary, the tuning result, the weight-ratio landscape, the problem.

    Parameters
    ----------
    summary : dict
        ``{key: record}`` (:func:`report.tuning_record` plus the best-fitness history).
    result : tuning.TuningResult
        The PSO outcome.
    landscape : tuning.Landscape or None
        The fitness map over the weight ratios.
    problem : tuning.TuningProblem
        The problem tuned.
    """

    summary: dict
    result: Any
    landscape: Any
    problem: Any


def _case(plan, prof, ctl, store=True, log=None):
    """One crossing and its summary; simulation warnings (a diverging response) go to ``summ["warnings"]``
    and the log, not to stderr: the report shows them beside the case."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AccuracyWarning)
        res = simulate(plan, prof, ctl.feedback(plan), store=store)
    for w in caught:
        if not issubclass(w.category, AccuracyWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    summ = metrics.summary(res)
    # dynamic amplification of the midspan displacement and moment (max over the record / static, influence lines)
    summ["daf"] = {k: float(v[0]) for k, v in metrics.daf(res, plan.system, names=DAF_KEYS).items()}
    summ["warnings"] = [str(w.message) for w in caught if issubclass(w.category, AccuracyWarning)]
    if log is not None:
        for m in summ["warnings"]:
            log(f"       {ctl.describe()}: warning: {m} (shown in the report)")
    return res, summ


def _rms_row(summ):
    row = dict(summ["rms"])
    row.pop("suspension_velocity", None)
    row["weighted_body_acceleration"] = summ.get("wk_rms_body_acceleration")
    return row


def _entry(summ, ctl) -> dict:
    return {"rms": _rms_row(summ), "peak": {k: v for k, v in summ["peak"].items() if k != "suspension_velocity"},
            "contact": summ.get("contact"), "mean_actuator_power": summ.get("mean_actuator_power"),
            "controller": _ctl_settings(ctl), "warnings": summ.get("warnings", []), "daf": summ.get("daf", {})}


def _ctl_settings(ctl) -> dict:
    if isinstance(ctl, Passive):
        return {"kind": "passive"}
    w = np.atleast_2d(np.asarray(ctl.weights, dtype=float))[0]
    return {"kind": "lqr", "weights": [float(x) for x in w], "reading": ctl.reading, "design": ctl.design,
            "schedule": ctl.schedule}


def prepare_paper(s: config.Scenario | None = None, out="results/paper", quick: bool = False, log=None,
                  limits: report.PlausibilityLimits | None = None) -> PaperRun:
    """Modes, coupled system, one time grid for every case and the road under the wheel.

    Parameters
    ----------
    s : config.Scenario, optional
        Defaults to the paper's case (Table 1, class C, 20 m/s, 5 modes).
    out : path-like
        Output folder.
    quick : bool
        Small swarm (12 particles x 8 iterations), 4 Monte Carlo seeds, 8 x 8
        landscape: the end-to-end test.
    log : callable, optional
        Receives one line per phase; default silent.
    limits : report.PlausibilityLimits, optional
        Plausibility thresholds (stroke m, actuator force N, contact force N).

    Returns
    -------
    PaperRun
    """
    s = config.load() if s is None else s
    log = _quiet if log is None else log
    P, I = (12, 8) if quick else (s.pso.particles, s.pso.iterations)
    log(f"[1/10] bridge modes ({s.bridge.n_modes}, {s.bridge.method} and FEM), coupled system, road")
    md = bridge.modes(s.bridge.beam(), s.bridge.n_modes, method=s.bridge.method)
    md_fem = bridge.modes(s.bridge.beam(), s.bridge.n_modes, method="fem")
    log(f"       modes: {', '.join(f'{f:.3f}' for f in md.freq_hz)} Hz")
    system = config.build_system(s, modes=md)
    plan = config.build_plan(s, system, controlled=True)  # one grid for passive and controlled cases
    prof = config.build_road(s, plan)
    road_rms = 0.0
    if prof is not None:
        r, _ = prof.on_grid(plan.x_c[0], s.simulation.speed * plan.dt, plan.nt)
        road_rms = float(np.sqrt(np.mean(r[0][plan.on_bridge] ** 2)))
    return PaperRun(s=s, out=Path(out), particles=P, iterations=I, n_mc=4 if quick else 20, n_land=8 if quick else 25,
                    quick=quick, modes=md, modes_fem=md_fem, plan=plan, profile=prof, road_rms=road_rms,
                    limits=report.PlausibilityLimits() if limits is None else limits, log=log)


def paper_modes(run: PaperRun) -> dict:
    """The natural frequencies, exact and FEM.

    Parameters
    ----------
    run : PaperRun
        The prepared case.

    Returns
    -------
    dict
        ``{"frequencies_hz": {"exact": [...], "fem": [...]}}`` (Hz).
    """
    return {"frequencies_hz": {"exact": [float(f) for f in run.modes.freq_hz],
                               "fem": [float(f) for f in run.modes_fem.freq_hz]}}


def _crossings(run: PaperRun, named) -> CasesPart:
    cases, controllers, hist = {}, {}, {}
    for name, ctl in named:
        res, summ = _case(run.plan, run.profile, ctl, log=run.log)
        cases[name], controllers[name], hist[name] = _entry(summ, ctl), _ctl_settings(ctl), res
    return CasesPart(summary={"cases": cases, "controllers": controllers}, histories=hist)


def paper_baseline(run: PaperRun) -> CasesPart:
    """Passive and untuned LQR crossings (the paper's Figs. 5-7).

    Parameters
    ----------
    run : PaperRun
        The prepared case.

    Returns
    -------
    CasesPart
        ``summary = {"cases": {"passive", "lqr"}, "controllers": {...}}`` (RMS and peaks in SI units).
    """
    run.log("[2/10] passive and untuned LQR crossings")
    return _crossings(run, [("passive", Passive()), ("lqr", run.controller(run.baseline_weights))])


class _PSOLog:
    """PSO progress as log lines, about ten per run."""

    def __init__(self, log, label: str, total: int):
        self.log, self.label, self.total = log, label, total
        self.every = max(1, total // 10)

    def __call__(self, it: int, state: dict):
        if it % self.every == 0 or it == self.total:
            H = state.get("best_fitness", state["best_cost"])  # the result's fitness (tuning adds it)
            self.log(f"       {self.label}: iteration {it}/{self.total}, best fitness H {H:.5f}"
                     f"{'' if state.get('best_feasible', True) else ' (infeasible)'}, {state['elapsed']:.1f} s")
        return False


def paper_tuning(run: PaperRun, reading: str = "road-aware", key: str = "pso", folder: str = "pso",
                 landscape: bool = True, phase: str = "[3/10]") -> TuningPart:
    """A PSO run of the LQR weights; writes its files (best.json, history.csv, best.toml, ...) to ``out/folder``.

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    reading : str
        The LQR reading tuned (``"road-aware"`` or ``"road-blind"``).
    key : str
        The summary key of the run.
    folder : str
        Sub-folder of ``run.out`` for the files of :func:`report.write_tuning_files`.
    landscape : bool
        Also map the fitness over the weight ratios (``run.n_land`` squared evaluations).
    phase : str
        Prefix of the announcement.

    Returns
    -------
    TuningPart
        ``summary = {key: record}`` with the weights, fitness H (dimensionless),
        ratios, PSO settings and the best-fitness history.
    """
    run.log(f"{phase} PSO of the LQR weights, {reading} reading: {run.particles} particles x {run.iterations} iterations")
    prob = tuning.tuning_problem(run.s, reading=reading, plan=run.plan)
    opts = replace(tuning.pso_options(run.s), particles=run.particles, iterations=run.iterations)
    tr = tuning.tune(prob, opts, seed=run.s.pso.seed, callback=_PSOLog(run.log, f"PSO {reading}", opts.iterations))
    files = report.write_tuning_files(run.out / folder, run.s, prob, tr, opts, run.s.pso.seed,
                                      landscape_n=run.n_land if landscape else 0)
    rec = dict(files.best)
    rec["best_cost_history"] = [float(x) for x in tr.pso.best_cost]
    run.log(f"       done in {tr.elapsed:.1f} s: theta = ({', '.join(f'{x:.4g}' for x in tr.theta)}), H = {tr.H:.4f}; "
            f"files in {run.out / folder}")
    return TuningPart(summary={key: rec}, result=tr, landscape=files.landscape, problem=prob)


def _fitness_entry(prob, theta) -> dict:
    ev = tuning.evaluate(prob, theta)
    return {"weights": [float(x) for x in theta], "fitness": float(ev.H[0]), "feasible": bool(ev.feasible[0]),
            "ratios": {k: float(v) for k, v in zip(tuning.RATIO_KEYS, ev.ratios[0])}}


def paper_weight_fitness(run: PaperRun, tuned: TuningPart) -> dict:
    """Fitness of the paper's printed weights and of the untuned baseline on the tuned problem.

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    tuned : TuningPart
        The road-aware PSO run (its problem).

    Returns
    -------
    dict
        ``{"paper_weights": ..., "baseline_weights": ...}``: weights, fitness H, feasibility, ratios M/P.
    """
    return {"paper_weights": _fitness_entry(tuned.problem, config.PAPER_WEIGHTS),
            "baseline_weights": _fitness_entry(tuned.problem, run.baseline_weights)}


def paper_comparison(run: PaperRun, theta) -> CasesPart:
    """The PSO-LQR crossing (the paper's Figs. 9-13).

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    theta : sequence of 3 floats
        The PSO weights.

    Returns
    -------
    CasesPart
        ``summary = {"cases": {"pso-lqr"}, "controllers": {"pso-lqr"}}``.
    """
    run.log("[4/10] PSO-LQR crossing")
    return _crossings(run, [("pso-lqr", run.controller(theta))])


def paper_readings(run: PaperRun, theta, theta_blind) -> dict:
    """The paper's printed weights and the road-blind reading (the paper's text taken literally).

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    theta : sequence of 3 floats
        The road-aware PSO weights.
    theta_blind : sequence of 3 floats
        The weights of the road-blind PSO run.

    Returns
    -------
    dict
        ``{"other_controllers": {name: {"rms", "peak", "contact", "controller", ...}}}`` (SI units).
    """
    run.log("[6/10] the paper's printed weights and the road-blind reading")
    named = [("paper-weights road-aware", run.controller(config.PAPER_WEIGHTS, "road-aware")),
             ("paper-weights road-blind", run.controller(config.PAPER_WEIGHTS, "road-blind")),
             ("lqr road-blind", run.controller(run.baseline_weights, "road-blind")),
             ("pso-lqr weights road-blind", run.controller(theta, "road-blind")),
             ("pso-lqr road-blind (own PSO)", run.controller(theta_blind, "road-blind"))]
    out = {}
    for name, ctl in named:
        _, summ = _case(run.plan, run.profile, ctl, store=["body_acceleration"], log=run.log)
        out[name] = _entry(summ, ctl)
    return {"other_controllers": out}


def _three_cases(run: PaperRun, theta) -> list:
    """The paper's three cases: ``[(name, controller)]`` for passive, the baseline LQR and the PSO-LQR."""
    return [("passive", Passive()), ("lqr", run.controller(run.baseline_weights)), ("pso-lqr", run.controller(theta))]


def paper_gravity_off(run: PaperRun, theta) -> dict:
    """Passive, LQR and PSO-LQR with gravity off: the paper's convention (equilibrium under self-weight, no W).

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    theta : sequence of 3 floats
        The PSO weights.

    Returns
    -------
    dict
        ``{"gravity_off": {case: {"rms": ...}}}`` (SI units).
    """
    run.log("[7/10] gravity off (the paper's equilibrium convention)")
    s_ng = config.with_values(run.s, {"simulation.gravity": False})
    plan_ng = config.build_plan(s_ng, config.build_system(s_ng, modes=run.modes), controlled=True)
    out = {}
    for name, ctl in _three_cases(run, theta):
        _, summ = _case(plan_ng, run.profile, ctl, store=["body_acceleration"], log=run.log)
        out[name] = {"rms": _rms_row(summ)}
    return {"gravity_off": out}


def paper_lift_off(run: PaperRun, theta) -> dict:
    """Passive, LQR and PSO-LQR with unilateral tires (a wheel leaves the deck instead of pulling it).

    The same grid, road and controllers as the linear cases (docs/model.md §18);
    the LQR designs are the linear ones (the design model has no contact law).

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    theta : sequence of 3 floats
        The PSO weights.

    Returns
    -------
    dict
        ``{"lift_off": {case: {"rms", "peak", "airborne_share", "daf", ...}}}`` (SI units; share 0..1 of the
        on-bridge window).
    """
    run.log("[7/10] lift-off: the three cases with unilateral tires")
    # the scenario's own plan with unilateral tires (same grid: the dt of the linear cases)
    s_lo = config.with_values(run.s, {"simulation.lift_off": True, "simulation.dt": run.plan.dt})
    plan_lo = config.build_plan(s_lo, run.plan.system, controlled=True)
    out = {}
    for name, ctl in _three_cases(run, theta):
        res, summ = _case(plan_lo, run.profile, ctl, store=["body_acceleration"], log=run.log)
        e = _entry(summ, ctl)
        e["airborne_share"] = float(res.airborne_share()["airborne_share"][0])
        out[name] = e
    return {"lift_off": out}


def _mc_seeds(run: PaperRun) -> list:
    if run.profile is None or run.s.road.file is not None:
        return []
    return [run.s.road.seed + 1 + i for i in range(run.n_mc)]


def _monte_carlo(plan, prof_mc, ctl, n_seeds: int) -> dict:
    res = simulate(plan, prof_mc, ctl.feedback(plan), store=["body_acceleration"])
    rms = res.rms()
    ddof = 1 if n_seeds > 1 else 0
    e = {k: {"mean": float(np.mean(v)), "std": float(np.std(v, ddof=ddof))} for k, v in rms.items()
         if k != "suspension_velocity"}
    w = metrics.weighted_body_rms(res)
    e["weighted_body_acceleration"] = {"mean": float(np.mean(w)), "std": float(np.std(w, ddof=ddof))}
    e["tensile_share_mean"] = float(np.mean(res.negative_share("contact_force")))
    return e


def paper_conventional(run: PaperRun, theta) -> dict:
    """The same car without the inerter (b_s = 0), passive and under LQR, beside the inerter car.

    The LQR designs are recomputed for the conventional car (same weights);
    the Monte Carlo mean of the passive conventional car uses the seeds of
    :func:`paper_monte_carlo`.

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    theta : sequence of 3 floats
        The PSO weights (tuned for the inerter car).

    Returns
    -------
    dict
        ``{"conventional": {"b_s": 0.0, "cases": {...}, "monte_carlo": {...}}}`` (SI units).
    """
    run.log("[8/10] conventional suspension (b_s = 0) beside the inerter one")
    s0 = config.with_values(run.s, {"vehicle.b_s": 0.0})
    plan0 = config.build_plan(s0, config.build_system(s0, modes=run.modes), controlled=True)
    cases = {}
    for name, ctl in _three_cases(run, theta):
        _, summ = _case(plan0, run.profile, ctl, store=["body_acceleration"], log=run.log)
        cases[name] = _entry(summ, ctl)
    seeds = _mc_seeds(run)
    mc = {}
    if seeds:
        mc["passive"] = _monte_carlo(plan0, config.build_road(s0, plan0, seeds=seeds), Passive(), len(seeds))
    return {"conventional": {"b_s": 0.0, "cases": cases, "monte_carlo": mc}}


def paper_monte_carlo(run: PaperRun, theta) -> dict:
    """Passive, LQR and PSO-LQR over ``run.n_mc`` further road realisations (weights fixed).

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    theta : sequence of 3 floats
        The PSO weights.

    Returns
    -------
    dict
        ``{"monte_carlo": {"seeds": [...], "results": {case: {key: {"mean", "std"}}}}}`` (SI units;
        empty for a measured or smooth road).
    """
    seeds = _mc_seeds(run)
    mc = {}
    if seeds:
        run.log(f"[9/10] Monte Carlo over {len(seeds)} road realisations (seeds {seeds[0]}..{seeds[-1]})")
        prof_mc = config.build_road(run.s, run.plan, seeds=seeds)
        for name, ctl in _three_cases(run, theta):
            mc[name] = _monte_carlo(run.plan, prof_mc, ctl, len(seeds))
    else:
        run.log("[9/10] Monte Carlo skipped (measured or smooth road)")
    return {"monte_carlo": {"seeds": seeds, "results": mc}}


#: The force limit of the practical comparison, N: the report's plausibility limit for a suspension actuator
#: (report.PlausibilityLimits.actuator_force), the order of the peak force of production active-suspension
#: actuators of passenger cars.
PRACTICAL_FORCE_LIMIT = report.PlausibilityLimits().actuator_force
#: The real actuator of the practical comparison: a first-order lag of 100 Hz, sampled at 1 kHz.
PRACTICAL_ACTUATOR = dict(bandwidth=100.0, sample_rate=1000.0)


def _practical_controllers(run: PaperRun, theta) -> list:
    from .control import LQG, Actuated, Skyhook
    from .system import Actuator

    lim = PRACTICAL_FORCE_LIMIT
    pso = run.controller(theta)
    c_s = float(config.get_value(run.s, "vehicle.c_s"))
    return [("passive", Passive()),
            ("pso-lqr, ideal actuator", pso),
            ("pso-lqr, force limit", replace(pso, force_limit=lim)),
            ("pso-lqr, force limit, 100 Hz actuator at 1 kHz", Actuated(replace(pso, force_limit=lim),
                                                                      Actuator(**PRACTICAL_ACTUATOR))),
            ("lqg, onboard sensors, force limit", LQG(weights=theta, design="coupled", reading=pso.reading,
                                                      road_class=run.s.road.road_class, force_limit=lim,
                                                      n_min=run.s.road.n_min)),
            ("lqg, vehicle-only design, force limit", LQG(weights=theta, design="vehicle", reading=pso.reading,
                                                           road_class=run.s.road.road_class, force_limit=lim,
                                                           n_min=run.s.road.n_min)),
            ("lqr baseline, force limit", replace(run.controller(run.baseline_weights), force_limit=lim)),
            ("skyhook, semi-active", Skyhook(c_sky=4000.0, c_min=0.0, c_max=c_s, force_limit=lim)),
            ("skyhook, active", Skyhook(c_sky=4000.0, mode="active", force_limit=lim))]


def paper_practical(run: PaperRun, theta) -> dict:
    """Controllers a car can run: the PSO-LQR with a force limit and a real actuator, the classic skyhook
    (semi-active and active) and passive, on the case's road and over the Monte Carlo roads.

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    theta : sequence of 3 floats
        The PSO weights.

    Returns
    -------
    dict
        ``{"practical": {"force_limit_N", "actuator", "cases": {name: {"rms", "peak", "mean_actuator_power",
        "controller", "monte_carlo"}}}}`` (SI units).
    """
    run.log(f"[9/10] controllers a car can run (force limit {PRACTICAL_FORCE_LIMIT:g} N)")
    seeds = _mc_seeds(run)
    prof_mc = config.build_road(run.s, run.plan, seeds=seeds) if seeds else None
    out = {}
    for name, ctl in _practical_controllers(run, theta):
        _, summ = _case(run.plan, run.profile, ctl, store=["body_acceleration"], log=run.log)
        e = {"rms": _rms_row(summ), "peak": {k: v for k, v in summ["peak"].items() if k != "suspension_velocity"},
             "mean_actuator_power": summ.get("mean_actuator_power"), "controller": ctl.describe(),
             "warnings": summ.get("warnings", [])}
        if prof_mc is not None:
            e["monte_carlo"] = _monte_carlo(run.plan, prof_mc, ctl, len(seeds))
        out[name] = e
    return {"practical": {"force_limit_N": PRACTICAL_FORCE_LIMIT, "actuator": PRACTICAL_ACTUATOR, "cases": out,
                          "half_car": _practical_half_car(run, prof_mc, len(seeds))}}


#: Weights of the half car's LQR in the practical comparison (per kind: body, pitch from the wheelbase,
#: travel, tire deflection; control.MultiLQR): an untuned choice, stated as such.
HALF_CAR_WEIGHTS = (1e8, 1e10, 1e12)


def _practical_half_car(run: PaperRun, prof_mc, n_seeds: int) -> dict:
    """The passive half car (vehicle.HalfCar defaults), its multi-input LQR (ideal and force-limited) and the
    skyhook at both axles (semi-active: a 0..c_s damper in parallel with each passive one, as on the quarter car;
    active) and the LQG from onboard sensors (vehicle-only design), each within the force limit."""
    from .control import LQG, LQR, Skyhook
    from .simulate import prepare as _prepare
    from .system import coupled_system
    from .vehicle import HalfCar

    p = run.plan
    car = HalfCar()
    sys_h = coupled_system(p.system.modes.beam, car, p.system.speed, modes=p.system.modes)
    plan_h = _prepare(sys_h, p.dt, p.x_start, p.t_after)
    lim = PRACTICAL_FORCE_LIMIT
    out = {}
    # the case's road and the Monte Carlo roads in one batch: one kernel (and one compilation) per controller
    E = road_inputs(plan_h, run.profile)
    n_mc = 0
    if prof_mc is not None:
        E_mc = road_inputs(plan_h, prof_mc)
        n_mc = E_mc.shape[2]
        E = np.concatenate([E, E_mc], axis=2)
    for name, ctl in (("passive", Passive()), ("lqr, ideal actuator", LQR(weights=HALF_CAR_WEIGHTS)),
                      ("lqr, force limit", LQR(weights=HALF_CAR_WEIGHTS, force_limit=lim)),
                      ("lqg, onboard sensors, force limit", LQG(weights=HALF_CAR_WEIGHTS, design="vehicle",
                                                                force_limit=lim)),
                      ("skyhook, semi-active", Skyhook(c_sky=4000.0, c_min=0.0, c_max=float(max(car.c_s)),
                                                       force_limit=lim)),
                      ("skyhook, active", Skyhook(c_sky=4000.0, mode="active", force_limit=lim))):
        res = simulate(plan_h, E, ctl.feedback(plan_h), store=False)
        rms, peak = res.rms(), res.peak()
        e = {"rms": {k: float(v[0]) for k, v in rms.items()}, "peak": {k: float(v[0]) for k, v in peak.items()},
             "controller": ctl.describe()}
        if any(k.startswith("actuator_force") for k in rms):
            e["mean_actuator_power"] = float(res.actuator_power()[0][0])
        if n_mc:
            ddof = 1 if n_seeds > 1 else 0
            for key in ("body_acceleration", "pitch_acceleration"):
                mc = rms[key][1:]
                e[f"monte_carlo_{key}"] = {"mean": float(np.mean(mc)), "std": float(np.std(mc, ddof=ddof))}
        out[name] = e
    return out


def paper_plausibility(summary: dict, limits: report.PlausibilityLimits) -> dict:
    """Plausibility flags of every case in the summary (:func:`report.plausibility_flags`).

    Parameters
    ----------
    summary : dict
        The summary so far (``cases``, ``other_controllers``, ``conventional``).
    limits : report.PlausibilityLimits
        Stroke (m), actuator force (N), contact force (N) limits.

    Returns
    -------
    dict
        ``{"plausibility": {"limits": {...}, "flags": {case: [{"kind", "value", "limit", "message"}]}}}``.
    """
    groups = [("", summary.get("cases", {})), ("", summary.get("other_controllers", {})),
              ("b_s = 0 ", summary.get("conventional", {}).get("cases", {}))]
    flags, warned = {}, {}
    for prefix, cases in groups:
        for name, e in cases.items():
            flags[prefix + name] = [f._asdict() for f in report.plausibility_flags(e, limits)]
            if e.get("warnings"):
                warned[prefix + name] = list(e["warnings"])
    return {"plausibility": {"limits": {"stroke_m": limits.stroke, "actuator_force_n": limits.actuator_force,
                                        "contact_force_n": limits.contact_force}, "flags": flags,
                             "warnings": warned}}


def paper_figures(run: PaperRun, baseline: CasesPart, comparison: CasesPart, tuned: TuningPart) -> dict:
    """Draw every figure into ``out/figures``.

    Parameters
    ----------
    run : PaperRun
        The prepared case.
    baseline, comparison : CasesPart
        The passive/LQR and PSO-LQR crossings (their time histories).
    tuned : TuningPart
        The road-aware PSO run (convergence and landscape).

    Returns
    -------
    dict
        ``{"figures": {file name: caption}}`` in report order.
    """
    s, plan, fig = run.s, run.plan, run.out / "figures"
    run.log(f"[10/10] figures ({fig}) and report")
    figures = {}
    cmp_modes, labels = [run.modes], [f"{s.bridge.supports} supports"]
    for preset in ("simply-supported", "clamped"):
        b2 = replace(s.bridge, supports=preset, left=(), right=())
        cmp_modes.append(bridge.modes(b2.beam(), s.bridge.n_modes))
        labels.append(preset)
    report.plot_modes(cmp_modes, fig / "fig04_modes.png", labels=labels)
    figures["fig04_modes.png"] = ("First modes and natural frequencies: the paper's supports beside simply supported "
                                  "and clamped (paper Fig. 4)")
    if run.profile is not None:
        from scipy import signal

        dx = s.simulation.speed * plan.dt
        r, _ = run.profile.on_grid(plan.x_c[0], dx, plan.nt)
        n, p = signal.welch(r[0], fs=1.0 / dx, nperseg=min(plan.nt, 2048))
        synth = s.road.file is None
        band = (s.road.n_min, s.road.n_max) if synth else None
        n_iso = np.geomspace(s.road.n_min, s.road.n_max, 50)
        report.plot_road(plan.x_c, r[0], n, p, n_iso, road_mod.iso_psd(n_iso, s.road.road_class),
                         fig / "fig03_road.png", band=band,
                         title=f"ISO 8608 class {s.road.road_class}, seed {s.road.seed} (path of the wheel)" if synth
                         else f"measured profile {Path(s.road.file).name}")
        figures["fig03_road.png"] = ("Road profile under the wheel and its Welch PSD against ISO 8608, shown over the "
                                     "generated band n_min..n_max (paper Fig. 3)")
    hist = {**baseline.histories, **comparison.histories}
    on = np.flatnonzero(plan.on_bridge)
    window = (float(plan.t[on[0]]), float(plan.t[on[-1]])) if on.size else None
    spec = "Left: time history (grey: on the bridge); right: single-sided amplitude spectrum (see above)"
    for key, name, cap, which in [
        ("tire_force", "fig05_tire_force.png", "Tire dynamic force, passive vs LQR (paper Fig. 5)", ("passive", "lqr")),
        ("body_acceleration", "fig06_body_acceleration.png", "Body acceleration, passive vs LQR (paper Fig. 6)",
         ("passive", "lqr")),
        ("suspension_travel", "fig07_suspension_travel.png", "Suspension travel, passive vs LQR (paper Fig. 7)",
         ("passive", "lqr")),
    ]:
        _plot_cases(hist, which, key, fig / name, window)
        figures[name] = f"{cap}. {spec}"
    tr = tuned.result
    report.plot_convergence(tr.pso.best_cost, tr.pso.mean_cost, fig / "fig08_pso_convergence.png")
    figures["fig08_pso_convergence.png"] = ("PSO convergence: global best and swarm mean fitness per iteration (the "
                                            "paper's Fig. 8 is the flowchart)")
    if tuned.landscape is not None:
        a, b, cost = tuned.landscape
        report.plot_landscape(a, b, cost, (math.log10(tr.theta[1] / tr.theta[0]), math.log10(tr.theta[2] / tr.theta[0])),
                              fig / "fig08b_weight_ratio_map.png")
        figures["fig08b_weight_ratio_map.png"] = ("Fitness over the two weight ratios (only ratios matter), PSO "
                                                  "optimum marked")
    three = ("passive", "lqr", "pso-lqr")
    for key, name, cap in [
        ("tire_force", "fig09_tire_force.png", "Tire dynamic force, passive vs LQR vs PSO-LQR (paper Fig. 9)"),
        ("body_acceleration", "fig10_body_acceleration.png", "Body acceleration (paper Fig. 10)"),
        ("suspension_travel", "fig11_suspension_travel.png", "Suspension travel (paper Fig. 11)"),
        ("bridge_contact_displacement", "fig12_bridge_contact.png", "Bridge displacement at the contact point (paper Fig. 12)"),
        ("bridge_midspan_displacement", "fig13_bridge_midspan.png", "Bridge displacement at midspan (paper Fig. 13)"),
    ]:
        _plot_cases(hist, three, key, fig / name, window)
        figures[name] = f"{cap}. {spec}"
    return {"figures": figures}


#: Display scale and unit of the time-history figures (SI otherwise).
_FIG_UNITS = {"suspension_travel": (1e3, "mm"), "tire_force": (1e-3, "kN"),
              "bridge_contact_displacement": (1e3, "mm"), "bridge_midspan_displacement": (1e3, "mm")}


def _plot_cases(hist, which, key, path, window):
    scale, unit = _FIG_UNITS.get(key, (1.0, None))
    report.plot_responses({_NAMES[k]: (hist[k].t, hist[k].histories[key][0], hist[k].dt) for k in which}, key, path,
                          scale=scale, unit=unit, window=window)


def write_report(out, summary: dict) -> Path:
    """Write ``summary.json`` (without wall-clock times, so reruns are identical), ``report.md`` and ``report.html``.

    Parameters
    ----------
    out : path-like
        Output folder holding ``figures/``.
    summary : dict
        The whole summary of :func:`run_paper`.

    Returns
    -------
    pathlib.Path
        The path of ``report.html`` (the file to open).
    """
    out = Path(out)
    report.write_json(out / "summary.json", _drop_elapsed(summary))
    md_text = _markdown(summary)
    report.atomic_write_text(out / "report.md", md_text)
    report.atomic_write_text(out / "report.html", report.markdown_to_html(md_text, out, title="vbikit case study"))
    return out / "report.html"


def run_paper(s: config.Scenario | None = None, out="results/paper", quick: bool = False, log=None,
              limits: report.PlausibilityLimits | None = None) -> dict:
    """Run the whole case study and write the report.

    Parameters
    ----------
    s : config.Scenario, optional
        Defaults to the paper's case (Table 1, class C, 20 m/s, 5 modes).
    out : path-like
        Output folder.
    quick : bool
        Small swarm (12 particles x 8 iterations), 4 Monte Carlo seeds, small
        landscape: the end-to-end test.
    log : callable, optional
        Receives one line per phase and PSO progress lines (``vbikit paper``
        prints them on stderr); default silent.
    limits : report.PlausibilityLimits, optional
        Plausibility thresholds (default 0.1 m stroke, 5 kN actuator, 0 N contact).

    Returns
    -------
    dict
        The summary (what ``summary.json`` holds, plus ``elapsed_s`` and ``report``, the path of report.html).
    """
    t_start = time.perf_counter()
    run = prepare_paper(s, out, quick=quick, log=log, limits=limits)
    base = paper_baseline(run)
    tuned = paper_tuning(run, "road-aware", key="pso", folder="pso", phase="[3/10]")
    theta = tuple(float(x) for x in tuned.result.theta)
    comp = paper_comparison(run, theta)
    blind = paper_tuning(run, "road-blind", key="pso_road_blind", folder="pso-road-blind", landscape=False,
                         phase="[5/10]")
    summary = {"vbikit_version": __version__,
               "settings": _settings(run),
               **paper_modes(run),
               "controllers": {**base.summary["controllers"], **comp.summary["controllers"]},
               "cases": {**base.summary["cases"], **comp.summary["cases"]},
               **paper_readings(run, theta, blind.result.theta),
               **paper_gravity_off(run, theta),
               **paper_lift_off(run, theta),
               **tuned.summary,
               **blind.summary,
               **paper_weight_fitness(run, tuned),
               **paper_conventional(run, theta),
               **paper_monte_carlo(run, theta),
               **paper_practical(run, theta),
               "paper_table2": PAPER_TABLE2}
    summary.update(paper_plausibility(summary, run.limits))
    summary.update(paper_figures(run, base, comp, tuned))
    summary["elapsed_s"] = round(time.perf_counter() - t_start, 1)
    summary["report"] = str(write_report(run.out, summary))
    return summary


def _drop_elapsed(summary):
    """summary.json must be reproducible bit for bit: leave wall-clock times (and the output path) out of it."""
    d = json.loads(json.dumps(summary))
    d.pop("elapsed_s", None)
    d.pop("report", None)
    for k in ("pso", "pso_road_blind"):
        d[k].pop("elapsed_s", None)
    return d


def _settings(run: PaperRun) -> dict:
    import matplotlib
    import numba
    import scipy

    s, plan, md = run.s, run.plan, run.modes
    d = encode_infinite(config.to_dict(s, full=True))  # every parameter the report used (an ideal support: "inf")
    d["simulation"]["dt"] = plan.dt  # the step every crossing of the report ran with (the controlled one): one dt
    d["derived"] = {
        "dt_s": plan.dt, "n_steps": plan.nt, "t_end_s": float(plan.t[-1]),
        "on_bridge_samples": int(plan.on_bridge.sum()), "road_rms_on_bridge_m": run.road_rms,
        "pso_particles": run.particles, "pso_iterations": run.iterations, "quick": run.quick,
        "monte_carlo_seeds": run.n_mc, "landscape_n": run.n_land, "road": config.describe_road(s),
        "support_damping_ratios": [float(x) for x in np.diag(bridge.damping_matrix(md)) / (2 * md.omega)],
        "initial_state": INITIAL_STATE,
    }
    d["values_used"] = {key: _value(s, key) for key, *_ in PAPER_TABLE1}
    d["versions"] = {"vbikit": __version__, "python": platform.python_version(), "numpy": np.__version__,
                     "scipy": scipy.__version__, "numba": numba.__version__, "matplotlib": matplotlib.__version__}
    return d


def _value(s, key):
    v = config.get_value(s, key)
    return float(v) if isinstance(v, (int, float)) else v


# ------------------------------------------------------------------ the report text

def _sig(v, scale: float = 1.0, n: int = 3) -> str:
    """``v * scale`` with ``n`` significant figures: plain notation for 1e-3 <= |x| < 1e5, else scientific."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    x = float(v) * scale
    if x == 0:
        return "0"
    e = math.floor(math.log10(abs(x)))
    if not (-3 <= e < 5):
        return f"{x:.{n - 1}e}"
    x = round(x, n - 1 - e)
    e = math.floor(math.log10(abs(x))) if x else 0  # rounding may carry (9.996 -> 10.0)
    d = n - 1 - e
    return f"{x:.{d}f}" if d > 0 else f"{x:.0f}"


def _pct(a, b):
    if a is None or b is None or b == 0:
        return "-"
    d = 100.0 * (a - b) / b
    return "0%" if round(d) == 0 else f"{d:+.0f}%"


class _Numbering:
    """Running numbers of the tables and figures of one report."""

    def __init__(self):
        self.n = {"Table": 0, "Figure": 0}

    def __call__(self, kind: str, caption: str) -> str:
        self.n[kind] += 1
        return f"**{kind} {self.n[kind]}.** {caption}"


def _flag_text(flags) -> str:
    return "; ".join(f["message"] for f in flags) if flags else ""


def _flag_short(flags, warned=None) -> str:
    names = {"stroke": "stroke", "actuator": "actuator", "contact-loss": "contact loss"}
    short = [f"**{names[f['kind']]}**" for f in flags or []] + (["**diverges**"] if warned else [])
    return ", ".join(short) or "-"


_SECTIONS = ("Inputs", "Table 2: RMS of the performance indicators", "Plausibility", "Does the inerter help?",
             "PSO tuning", "Both readings of the LQR formulation", "Monte Carlo over road realisations",
             "Controllers a car can run", "Figures", "Differences from the paper", "Settings used")
#: Section numbers the text refers to (1-based).
_SEC_PLAUSIBILITY = _SECTIONS.index("Plausibility") + 1
_SEC_DIFFERENCES = _SECTIONS.index("Differences from the paper") + 1


def _heading(i: int) -> str:
    return f"## {i + 1}. {_SECTIONS[i]}"


def _markdown(summary) -> str:
    st = summary["settings"]
    der = st["derived"]
    num = _Numbering()
    L = ["# vbikit: the case study of Zhang et al., Machines 2025, 13, 935, recomputed\n"]
    L.append(f"vbikit {summary['vbikit_version']}; "
             f"{'QUICK run (small swarm, few seeds): not the full case study; ' if der['quick'] else ''}"
             f"road: {der['road']}; {st['simulation']['speed']:g} m/s, "
             f"{st['bridge']['n_modes']} modes, dt = {der['dt_s']:g} s, gravity "
             f"{'on' if st['simulation']['gravity'] else 'off'}. The model (equations, conventions, outputs) is "
             "documented in `docs/model.md` of the vbikit repository.\n")
    L.append(f"Initial state: {INITIAL_STATE}. RMS values and peaks are taken over the on-bridge window "
             "(0 <= x_c <= L), the shaded band of the time plots.\n")
    L.append("**Contents.**\n")
    L.extend(f"- [{i + 1}. {t}](#{_slug(f'{i + 1}. {t}')})" for i, t in enumerate(_SECTIONS))
    L.append("")
    L.append(_heading(0) + "\n")
    L.extend(_inputs_table(summary, num))
    L.append(_heading(1) + "\n")
    L.extend(_table2(summary, num))
    L.append(_heading(2) + "\n")
    L.extend(_plausibility_md(summary))
    L.append(_heading(3) + "\n")
    L.extend(_conventional_md(summary, num))
    L.append(_heading(4) + "\n")
    L.extend(_pso_md(summary, num))
    L.append(_heading(5) + "\n")
    L.extend(_readings_md(summary, num))
    L.append(_heading(6) + "\n")
    L.extend(_mc_md(summary, num))
    L.append(_heading(7) + "\n")
    L.extend(_practical_md(summary, num))
    L.append(_heading(8) + "\n")
    L.append("In the time-domain panels the grey band is the vehicle on the bridge (the window of every RMS and "
             f"peak). The frequency-domain panels show the {report.SPECTRUM_DEFINITION}.\n")
    for f, cap in summary["figures"].items():
        L.append(f"![{cap}](figures/{f})\n")
        L.append(num("Figure", cap) + "\n")
    L.append(_heading(9) + "\n")
    L.extend(_differences(summary))
    L.append("\n" + _heading(10) + "\n")
    L.extend(_settings_md(st))
    return "\n".join(L) + "\n"


def _settings_md(st: dict) -> list[str]:
    """The settings dump, grouped: the scenario (TOML sections, ``vbikit simulate --config``), the derived grid,
    the values of the paper's Table 1 and the software versions; the time step once (``simulation.dt``)."""
    groups = {k: v for k, v in st.items() if k not in ("derived", "values_used", "versions")}
    derived = {k: v for k, v in st.get("derived", {}).items() if k != "dt_s"}  # (= simulation.dt)
    L = ["Every parameter actually used, grouped. The scenario in the TOML sections of `vbikit simulate --config` "
         "(the time step `simulation.dt` is the one every crossing ran with):\n"]
    L.append("```json\n" + json.dumps(groups, indent=1) + "\n```\n")
    for title, part in (("The derived grid and run sizes", derived), ("The paper's Table 1 inputs, as used",
                                                                       st.get("values_used", {})),
                        ("Software versions", st.get("versions", {}))):
        if part:
            L.append(f"{title}:\n")
            L.append("```json\n" + json.dumps(part, indent=1) + "\n```\n")
    return L


def _inputs_table(summary, num) -> list[str]:
    used = summary["settings"]["values_used"]
    L = [num("Table", "Inputs: the paper's Table 1 and the values used (both supports alike unless overridden). "
                      "Inputs the paper's Table 1 does not list follow it.") + "\n",
         "| parameter | symbol | unit | paper | used |", "|---|---|---|---:|---:|"]
    for key, label, sym, unit, sc, pv in PAPER_TABLE1:
        right = summary["settings"].get("bridge", {}).get("right", {})
        note = ""
        k_end = key.split(".")[-1]
        if key.startswith("bridge.left.") and k_end in right and right[k_end] != used.get(key):
            note = f" (right end: {right[k_end] * sc:.6g})"
        u = used.get(key)
        b = summary["settings"].get("bridge", {})
        if key in ("bridge.height", "bridge.width") and b.get("area") is not None:
            u = f"- (A = {b['area']:g} m^2, I = {b['inertia']:g} m^4 given)"
        else:
            u = "-" if u is None else f"{u * sc:.6g}"
        L.append(f"| {label} | {sym} | {unit} | {pv * sc:.6g} | {u}{note} |")
    st = summary["settings"]
    der = st["derived"]
    L += ["", "| not in the paper's Table 1 | used |", "|---|---|",
          f"| speed | {st['simulation']['speed']:g} m/s (paper Sec. 2.3: 20 m/s) |",
          f"| road | {der['road']}" + (f", {st['road']['n_harmonics']} harmonics over {st['road']['n_min']:g}.."
                                      f"{st['road']['n_max']:g} cycle/m" if "class" in st["road"] else "") + " |",
          f"| bridge modes | {st['bridge']['n_modes']} ({st['bridge']['method']}), modal damping ratio "
          f"{st['bridge']['damping_ratio']:g} |",
          f"| time step, record | dt = {der['dt_s']:g} s, {der['n_steps']} steps, t_end = {der['t_end_s']:.4g} s |",
          f"| static axle load W | {'included (gravity on)' if st['simulation']['gravity'] else 'left out (gravity off)'} |",
          f"| PSO | {der['pso_particles']} particles x {der['pso_iterations']} iterations, seed {st['pso']['seed']}, "
          f"weights in [{st['pso']['lower']:g}, {st['pso']['upper']:g}] |", ""]
    return L


def _table2(summary, num) -> list[str]:
    if summary.get("lift_off"):  # the physically valid results lead, beside the paper's linear model
        return _table2_lift_off(summary, num)
    cs = summary["cases"]
    pap = summary["paper_table2"]
    L = [_controllers_line(summary)]
    L.append(num("Table", "RMS of the performance indicators over the on-bridge window (the paper's Table 2 and "
                          "Sec. 4), three significant figures; the paper's values in their own columns.") + "\n")
    L.append("| RMS | unit | passive | LQR | PSO-LQR | PSO-LQR vs passive | paper: passive | paper: LQR "
             "| paper: PSO-LQR | note |")
    L.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
    noted = {}
    for key, label, unit, sc in CASE_KEYS:
        v = [cs[k]["rms"].get(key) for k in ("passive", "lqr", "pso-lqr")]
        p = [pap[k].get(key) for k in ("passive", "lqr", "pso-lqr")]
        note = _paper_note(key, label, v, p, noted)
        L.append(f"| {label} | {unit} | {' | '.join(_sig(x, sc) for x in v)} | {_pct(v[2], v[0])} | "
                 f"{' | '.join(_sig(x, sc) for x in p)} | {note} |")
    L.append("")
    if all(cs[k].get("daf") for k in ("passive", "lqr", "pso-lqr")):
        L.append("Dynamic amplification (max over the record / max of the same axle load crossing quasi-statically, "
                 "exact influence lines; the paper gives none): "
                 + "; ".join(lab + " " + " / ".join(f"{cs[k]['daf'][key]:.3f}" for k in ("passive", "lqr", "pso-lqr"))
                             for key, lab in (("bridge_midspan_displacement", "midspan displacement"),
                                              ("bridge_midspan_moment", "midspan moment")))
                 + " (passive / LQR / PSO-LQR).\n")
    if noted:
        L.append(f"Note: rows whose value differs from the paper's by more than {100 * LARGE_DIFFERENCE:.0f}% point to "
                 f"their explanation in section {_SEC_DIFFERENCES}: "
                 + "; ".join(f"[{d.upper()}]({_anchor(d)}) {_DIFF_TITLES[d].split('. ', 1)[1]} ({', '.join(rows)})"
                             for d, rows in sorted(noted.items())) + ".\n")
    for k in ("passive", "lqr", "pso-lqr"):
        fl = summary["plausibility"]["flags"].get(k)
        if fl:
            L.append(f"- **{_NAMES[k]}: not physical as computed:** {_flag_text(fl)} (section 3).")
    L.append("")
    L.extend(_lift_off_md(summary, num))  # (no lift-off crossings: nothing)
    return L


def _paper_note(key: str, label: str, ours, paper, noted: dict) -> str:
    """The note of a Table 2 row: the explanation a value more than LARGE_DIFFERENCE from the paper's points to
    (recorded in ``noted``), or ``-``."""
    if not any(abs(a / b - 1) > LARGE_DIFFERENCE for a, b in zip(ours, paper) if a is not None and b):
        return "-"
    d = _EXPLAINED_BY.get(key, "d1")
    noted.setdefault(d, []).append(label.lower())
    return f"[{d.upper()}]({_anchor(d)})"


def _controllers_line(summary) -> str:
    ctl, pso = summary["controllers"], summary["pso"]
    return (f"LQR = untuned baseline weights theta = ({', '.join(f'{x:.3g}' for x in ctl['lqr']['weights'])}); "
            f"PSO-LQR = theta = ({', '.join(f'{x:.4g}' for x in ctl['pso-lqr']['weights'])}) from a "
            f"{pso['particles']} x {pso['iterations_requested']} PSO (road-aware reading, {ctl['lqr']['design']} "
            f"design, {ctl['lqr']['schedule']} schedule).\n")


def _table2_lift_off(summary, num) -> list[str]:
    """Table 2 led by the physically valid crossings (unilateral tires: lift-off on), beside our reproduction of
    the paper's linear model and the paper's values, and why the two models differ (small inputs suffice:
    ``summary`` needs ``cases``, ``lift_off``, ``paper_table2``, ``controllers``, ``pso``, ``plausibility``)."""
    cs, lo, pap = summary["cases"], summary["lift_off"], summary["paper_table2"]
    ks = ("passive", "lqr", "pso-lqr")
    L = [_controllers_line(summary)]
    L.append(num("Table", "RMS of the performance indicators over the on-bridge window, three significant figures. "
                          "First the physically valid model: unilateral tires (lift-off on: the contact force is "
                          "max(0, W - F_t), a wheel that would pull leaves the deck); then our reproduction of the "
                          "paper's linear model (the tire pulls the wheel and the deck together) and the paper's "
                          "values (its Table 2 and Sec. 4); the LQR gains are the linear designs.") + "\n")
    L.append("| RMS | unit | passive | LQR | PSO-LQR | PSO-LQR vs passive | linear: passive | linear: LQR "
             "| linear: PSO-LQR | paper: passive | paper: LQR | paper: PSO-LQR | note |")
    L.append("|---|---|" + "---:|" * 10 + "---|")
    noted = {}
    for key, label, unit, sc in CASE_KEYS:
        w = [lo[k]["rms"].get(key) for k in ks]
        v = [cs[k]["rms"].get(key) for k in ks]
        p = [pap[k].get(key) for k in ks]
        note = _paper_note(key, label, v, p, noted)
        L.append(f"| {label} | {unit} | {' | '.join(_sig(x, sc) for x in w)} | {_pct(w[2], w[0])} | "
                 f"{' | '.join(_sig(x, sc) for x in v)} | {' | '.join(_sig(x, sc) for x in p)} | {note} |")
    air = [f"{100 * lo[k]['airborne_share']:.1f} % airborne" for k in ks]
    pull = [f"{100 * cs[k]['contact']['tensile_share']:.1f} % tensile" if cs[k].get("contact") else "-" for k in ks]
    L.append(f"| Wheel off the deck / pulling it (share of the window) | % | {' | '.join(air)} | - | "
             f"{' | '.join(pull)} | - | - | - | - |")
    L.append("")
    if all(lo[k].get("daf") and cs[k].get("daf") for k in ks):
        L.append("Dynamic amplification (max over the record / max of the same axle load crossing quasi-statically, "
                 "exact influence lines; the paper gives none), with lift-off: "
                 + "; ".join(lab + " " + ", ".join(f"{_NAMES[k]} {lo[k]['daf'][key]:.3f} (linear {cs[k]['daf'][key]:.3f})"
                                                   for k in ks)
                             for key, lab in (("bridge_midspan_displacement", "midspan displacement"),
                                              ("bridge_midspan_moment", "midspan moment"))) + ".\n")
    L.extend(_why_lift_off(cs, lo))
    if noted:
        L.append(f"Note: rows whose linear value differs from the paper's by more than {100 * LARGE_DIFFERENCE:.0f}% "
                 f"point to their explanation in section {_SEC_DIFFERENCES}: "
                 + "; ".join(f"[{d.upper()}]({_anchor(d)}) {_DIFF_TITLES[d].split('. ', 1)[1]} ({', '.join(rows)})"
                             for d, rows in sorted(noted.items())) + ".\n")
    lim = summary["plausibility"]["limits"]
    limits = report.PlausibilityLimits(stroke=lim["stroke_m"], actuator_force=lim["actuator_force_n"],
                                       contact_force=lim["contact_force_n"])
    forced = False
    for k in ks:
        fl = [f._asdict() for f in report.plausibility_flags(lo[k], limits)]
        forced |= any(f["kind"] == "actuator" for f in fl)
        L.append(f"- **{_NAMES[k]}, lift-off: " + (f"outside a car's limits:** {_flag_text(fl)} (section 3)."
                                                   if fl else "within every plausibility limit.**"))
    for k in ks:
        fl = summary["plausibility"]["flags"].get(k)
        if fl:
            L.append(f"- **{_NAMES[k]}, linear model: not physical as computed:** {_flag_text(fl)} (section 3).")
    if forced:
        L.append(f"\nAn LQR that asks for more force than a car's actuator gives is run within a force limit, "
                 f"through a real actuator, in section {_SECTIONS.index('Controllers a car can run') + 1}.")
    L.append("")
    return L


def _why_lift_off(cs, lo) -> list[str]:
    """Why the lift-off and the linear crossings differ, in the numbers of this run."""
    out = []
    for k in ("passive", "lqr", "pso-lqr"):
        c = cs[k].get("contact") or {}
        a, b = cs[k]["rms"].get("body_acceleration"), lo[k]["rms"].get("body_acceleration")
        share, air = c.get("tensile_share", 0.0), lo[k]["airborne_share"]
        if a is None or b is None:
            continue
        if share > 0 or air > 0:
            out.append(f"{_NAMES[k][0].upper() + _NAMES[k][1:]}: the linear tire pulls on {100 * share:.1f} % of the window (minimum contact "
                       f"force {c.get('min_contact_force', float('nan')) / 1e3:.3g} kN); with lift-off the wheel "
                       f"leaves the deck for {100 * air:.1f} % and lands again, and the body acceleration RMS is "
                       f"{_sig(b)} m/s^2 against {_sig(a)} m/s^2 linear ({_pct(b, a)})")
        else:
            out.append(f"{_NAMES[k][0].upper() + _NAMES[k][1:]}: the wheel stays on the deck, so both models give the same crossing "
                       f"(body acceleration {_sig(b)} m/s^2)")
    return ["Why the two models differ: a tire can push the wheel off the deck but cannot pull it back. The "
            "paper's linear model lets the contact force turn negative (the tire pulls the wheel down onto the deck), "
            "which no tire does; where the linear contact force never turns negative the two models are the same "
            "crossing. " + "; ".join(out) + ". The paper's own numbers are those of the linear model, so they are "
            "compared with our linear columns (notes D1-D3).\n"]


def _lift_off_md(summary, num) -> list[str]:
    lo = summary.get("lift_off")
    if not lo:
        return []
    cs = summary["cases"]
    ks = ("passive", "lqr", "pso-lqr")
    L = [num("Table", "The three cases with unilateral tires (lift-off: the contact force is held at max(0, W - F_t), "
                      "a wheel that would pull leaves the deck) beside the linear model of Table 2, RMS over the "
                      "on-bridge window; the LQR gains are the linear designs.") + "\n"]
    L.append("| RMS | unit | passive | passive, lift-off | LQR | LQR, lift-off | PSO-LQR | PSO-LQR, lift-off |")
    L.append("|---|---|---:|---:|---:|---:|---:|---:|")
    for key, label, unit, sc in CASE_KEYS:
        cells = []
        for k in ks:
            cells += [_sig(cs[k]["rms"].get(key), sc), _sig(lo[k]["rms"].get(key), sc)]
        L.append(f"| {label} | {unit} | {' | '.join(cells)} |")
    cells = []
    for k in ks:
        cells += [f"{100 * cs[k]['contact']['tensile_share']:.1f} % tensile" if cs[k].get("contact") else "-",
                  f"{100 * lo[k]['airborne_share']:.1f} %"]
    L.append(f"| Wheel off the deck (share of the window) | % | {' | '.join(cells)} |")
    if all(lo[k].get("daf") for k in ks):
        cells = []
        for k in ks:
            cells += [f"{cs[k]['daf']['bridge_midspan_moment']:.3f}", f"{lo[k]['daf']['bridge_midspan_moment']:.3f}"]
        L.append(f"| DAF of the midspan moment | - | {' | '.join(cells)} |")
    L.append("")
    L.append("In the linear model the tire pulls the wheel and the deck together while the contact force is "
             "negative; with lift-off the wheel flies and lands (a wheel hop), which changes the wheel-side "
             "quantities most and the deck a little.\n")
    return L


def _plausibility_md(summary) -> list[str]:
    lim = summary["plausibility"]["limits"]
    L = ["A linear model computes any number; these checks say where a number stops being physical for a passenger "
         "car. Thresholds (`report.PlausibilityLimits`, adjustable):\n",
         f"- **stroke**: peak |suspension travel| above {1e3 * lim['stroke_m']:g} mm, the order of a passenger car's "
         "wheel travel between its bump and rebound stops (an order-of-magnitude bound, not one vehicle's data).",
         f"- **actuator**: peak |actuator force| above {lim['actuator_force_n'] / 1e3:g} kN. An automotive "
         "active-suspension actuator designed from on-road requirements peaks at +-5.3 kN (MR-clutch actuator, "
         "J. Intell. Mater. Syst. Struct. 2021, doi:10.1177/1045389X21991237; see also Gysen et al., IEEE Trans. Veh. "
         "Technol. 59(3), 2010, for the specifications of an electromagnetic one).",
         f"- **contact loss**: total contact force W - F_t (static axle load less the dynamic tire force) below "
         f"{lim['contact_force_n']:g} N. A wheel cannot pull on the deck: it would lift off, which the linear model "
         "cannot represent, so every output of that case is invalid.", ""]
    flagged = {k: v for k, v in summary["plausibility"]["flags"].items() if v or summary["plausibility"]
               .get("warnings", {}).get(k)}
    if not flagged:
        L.append("No case crosses a threshold.\n")
        return L
    L.append("| case | flags |")
    L.append("|---|---|")
    warned = summary["plausibility"].get("warnings", {})
    for k, v in summary["plausibility"]["flags"].items():
        w = "; ".join(f"simulation warning: {m.split(';')[0]}" for m in warned.get(k, []))
        L.append(f"| {_NAMES.get(k, k)} | {'; '.join(x for x in (_flag_text(v), w) if x) or 'plausible'} |")
    L.append("")
    return L


def _conventional_md(summary, num) -> list[str]:
    cv = summary["conventional"]
    cs = summary["cases"]
    c0 = cv["cases"]
    mc, mc0 = summary["monte_carlo"]["results"], cv.get("monte_carlo", {})
    L = [f"The same car with the inerter removed (b_s = 0 kg instead of {summary['settings']['values_used']['vehicle.b_s']:g}"
         " kg), everything else equal, on the same road; the LQR designs are recomputed for that car with the same "
         "weights (tuned for the inerter car).\n"]
    L.append(num("Table", f"Inerter (b_s = {summary['settings']['values_used']['vehicle.b_s']:g} kg) vs conventional "
                          "(b_s = 0) suspension, RMS over the on-bridge window.") + "\n")
    head = "| RMS | unit | passive, inerter | passive, b_s = 0 | b_s = 0 vs inerter | PSO-LQR weights, inerter | PSO-LQR weights, b_s = 0 |"
    sep = "|---|---|---:|---:|---:|---:|---:|"
    if mc and mc0:
        head += " passive inerter, MC mean | passive b_s = 0, MC mean |"
        sep += "---:|---:|"
    L += [head, sep]
    for key, label, unit, sc in CASE_KEYS:
        if key == "actuator_force":
            continue
        a, b = cs["passive"]["rms"].get(key), c0["passive"]["rms"].get(key)
        row = (f"| {label} | {unit} | {_sig(a, sc)} | {_sig(b, sc)} | {_pct(b, a)} | "
               f"{_sig(cs['pso-lqr']['rms'].get(key), sc)} | {_sig(c0['pso-lqr']['rms'].get(key), sc)} |")
        if mc and mc0:
            row += f" {_sig(mc['passive'].get(key, {}).get('mean'), sc)} | {_sig(mc0['passive'].get(key, {}).get('mean'), sc)} |"
        L.append(row)
    L.append("")
    L.append("**Answer.** " + _inerter_answer(summary) + "\n")
    return L


def _inerter_answer(summary) -> str:
    cs, c0 = summary["cases"], summary["conventional"]["cases"]
    used = summary["settings"]["values_used"]
    keys = (("body_acceleration", "body acceleration", 1.0, "m/s^2"), ("suspension_travel", "suspension travel", 1e3, "mm"),
            ("tire_force", "tire dynamic force", 1e-3, "kN"))
    pi = {k: cs["passive"]["rms"][k] for k, *_ in keys}
    p0 = {k: c0["passive"]["rms"][k] for k, *_ in keys}
    ai = {k: cs["pso-lqr"]["rms"][k] for k, *_ in keys}
    a0 = {k: c0["pso-lqr"]["rms"][k] for k, *_ in keys}
    acc = "body_acceleration"
    if not (pi[acc] > 0 and p0[acc] > 0):
        return "Without road roughness there is nothing to compare."
    if pi[acc] > 1.05 * p0[acc]:
        verdict = f"hurts ride comfort: it multiplies the passive body acceleration RMS by {pi[acc] / p0[acc]:.2g}"
    elif pi[acc] < p0[acc] / 1.05:
        verdict = f"helps ride comfort: it divides the passive body acceleration RMS by {p0[acc] / pi[acc]:.2g}"
    else:
        verdict = "makes little difference to ride comfort"
    txt = (f"On this case the passive inerter (b_s = {used['vehicle.b_s']:g} kg) {verdict}: "
           + "; ".join(f"{lab} {_sig(pi[k], sc)} with it vs {_sig(p0[k], sc)} {u} without it" for k, lab, sc, u in keys)
           + ". ")
    if pi[acc] > 1.05 * p0[acc]:
        txt += (f"With the soft spring (k_s = {used['vehicle.k_s']:g} N/m) the inerter's force "
                "b_s (u_u'' - u_s''), which grows with frequency, passes the wheel's motion into the body instead of "
                "isolating it, so the passive baseline the paper improves on is a poor one. ")
    rel = abs(ai[acc] / a0[acc] - 1) if a0[acc] else math.inf
    txt += (f"Under PSO-LQR (weights tuned for the inerter car) the inerter {'hardly matters' if rel < 0.05 else 'matters'}: "
            f"body acceleration {_sig(ai[acc])} m/s^2 with it, {_sig(a0[acc])} m/s^2 without it. The paper's improvements "
            "are relative to the passive inerter car; relative to a conventional passive car the PSO-LQR inerter car "
            "changes " + ", ".join(f"{lab} by {_pct(ai[k], p0[k])}" for k, lab, *_ in keys) + ".")
    return txt


def _pso_md(summary, num) -> list[str]:
    pso = summary["pso"]
    r = pso["ratios"]
    L = [f"Fitness H = {pso['fitness']:.4f} ({'feasible' if pso['feasible'] else 'infeasible'}); ratios M/P: "
         + ", ".join(f"{k} {v:.3f}" for k, v in r.items())
         + f". Only theta_2/theta_1 = {pso['weight_ratios']['theta2/theta1']:.4g} and theta_3/theta_1 = "
         f"{pso['weight_ratios']['theta3/theta1']:.4g} matter (R scales with theta_1). The files of both PSO runs "
         "(best.json, history.csv, best.toml, convergence.png, landscape) are in `pso/` and `pso-road-blind/` next to "
         "this report; `vbikit simulate --config pso/best.toml` reruns the PSO-LQR case.\n"]
    L.append(num("Table", "Fitness H = sum of M_i/P_i (active over passive RMS) of three weight sets; feasible when "
                          "every M_i < P_i.") + "\n")
    L.append("| weights | H | feasible (all M_i < P_i) | body acc. M/P | susp. travel M/P | tire defl. M/P |")
    L.append("|---|---:|---|---:|---:|---:|")
    for name, e in [("PSO optimum", pso),
                    ("paper's printed (1.096e14, 8.542e9, 1.448e6)", summary["paper_weights"]),
                    ("untuned baseline", summary["baseline_weights"])]:
        rr = e["ratios"]
        L.append(f"| {name} | {e['fitness']:.4f} | {'yes' if e['feasible'] else 'no'} | {rr['body_acceleration']:.3f} | "
                 f"{rr['suspension_travel']:.3f} | {rr['tire_deflection']:.3f} |")
    L.append("")
    return L


def _readings_md(summary, num) -> list[str]:
    cs = summary["cases"]
    fl = summary["plausibility"]["flags"]
    L = ["The road-aware reading feeds back the road under the wheel (tire deflection measured); the road-blind "
         "reading is the paper's text taken literally (the road is an unmodelled disturbance).\n"]
    L.append(num("Table", "Both readings of the LQR formulation: RMS over the on-bridge window and the plausibility "
                          "flags of section 3.") + "\n")
    L.append("| controller | body acc. (m/s^2) | susp. travel (mm) | tire defl. (mm) | contact force (kN) "
             "| actuator (kN) | flags |")
    L.append("|---|---:|---:|---:|---:|---:|---|")
    rows = [("passive", "passive", cs["passive"]), ("LQR baseline, road-aware", "lqr", cs["lqr"]),
            ("PSO-LQR, road-aware", "pso-lqr", cs["pso-lqr"])]
    rows += [(k, k, v) for k, v in summary["other_controllers"].items()]
    for name, key, v in rows:
        q = v["rms"]
        L.append(f"| {name} | {_sig(q['body_acceleration'])} | {_sig(q['suspension_travel'], 1e3)} | "
                 f"{_sig(q['tire_deflection'], 1e3)} | {_sig(q['contact_force'], 1e-3)} | "
                 f"{_sig(q.get('actuator_force'), 1e-3)} | {_flag_short(fl.get(key), v.get('warnings'))} |")
    L.append("")
    return L


def _mc_md(summary, num) -> list[str]:
    mc = summary["monte_carlo"]
    if not mc["results"]:
        return ["Not run (measured or smooth road).\n"]
    L = [f"Mean +/- standard deviation of each RMS over {len(mc['seeds'])} road realisations (seeds "
         f"{mc['seeds'][0]}..{mc['seeds'][-1]}), weights fixed: the paper's single realisation cannot tell a real "
         "improvement from luck.\n"]
    L.append(num("Table", f"RMS over {len(mc['seeds'])} road realisations, mean +/- standard deviation.") + "\n")
    L.append("| RMS | unit | passive | LQR | PSO-LQR |")
    L.append("|---|---|---:|---:|---:|")
    for key, label, unit, sc in CASE_KEYS:
        cells = []
        for k in ("passive", "lqr", "pso-lqr"):
            e = mc["results"][k].get(key)
            cells.append("-" if e is None else f"{_sig(e['mean'], sc)} +/- {_sig(e['std'], sc, 2)}")
        L.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
    L.append("")
    return L


def _practical_md(summary, num) -> list[str]:
    pr = summary.get("practical")
    if not pr:
        return ["Not run.\n"]
    cs = pr["cases"]
    names = list(cs)
    act = pr["actuator"]
    L = [f"The paper's controllers ask for forces no suspension actuator delivers. Here each acts within a force "
         f"limit of {pr['force_limit_N'] / 1e3:g} kN (the report's plausibility limit, the order of the peak force "
         "of production active-suspension actuators of passenger cars), the PSO-LQR also through a real actuator "
         f"({act['bandwidth']:g} Hz first-order lag, sampled at {act['sample_rate']:g} Hz), the LQG with the PSO "
         "weights from the sensors a car has (a body accelerometer and a suspension travel sensor, noisy; the "
         "filter's road model filtered white noise of the case's class; coupled: the bridge modes frozen at "
         "midspan in the filter, vehicle-only: the bridge unmodelled), beside the classic "
         "skyhook (c_sky = 4000 N s/m; semi-active: a damper in parallel with the passive one, 0..c_s N s/m) and "
         "passive. Same road as Table 2; the last row is the Monte Carlo mean +/- standard deviation over the "
         "roads of section 7.\n"]
    L.append(num("Table", "Controllers a car can run: RMS over the on-bridge window, actuator force RMS and peak, "
                          "mean actuator power (negative: the actuator absorbs energy).") + "\n")
    L.append("| | unit | " + " | ".join(names) + " |")
    L.append("|---|---|" + "---:|" * len(names))
    rows = [("body_acceleration", "Body acceleration", "m/s^2", 1.0),
            ("weighted_body_acceleration", "Body acceleration, ISO 2631-1 W_k", "m/s^2", 1.0),
            ("suspension_travel", "Suspension travel", "mm", 1e3), ("tire_deflection", "Tire deflection", "mm", 1e3),
            ("tire_force", "Tire dynamic force", "kN", 1e-3), ("actuator_force", "Actuator force RMS", "kN", 1e-3)]
    for key, label, unit, sc in rows:
        L.append(f"| {label} | {unit} | " + " | ".join(_sig(cs[n]["rms"].get(key), sc) for n in names) + " |")
    L.append("| Actuator force peak | kN | " + " | ".join(_sig(cs[n]["peak"].get("actuator_force"), 1e-3)
                                                     for n in names) + " |")
    L.append("| Mean actuator power | W | " + " | ".join(_sig(cs[n].get("mean_actuator_power"), 1.0)
                                                     for n in names) + " |")
    if all("monte_carlo" in cs[n] for n in names):
        cells = []
        for n in names:
            e = cs[n]["monte_carlo"]["body_acceleration"]
            cells.append(f"{_sig(e['mean'], 1.0)} +/- {_sig(e['std'], 1.0, 2)}")
        L.append("| Body acceleration, Monte Carlo | m/s^2 | " + " | ".join(cells) + " |")
    L.append("")
    for n in names:
        if cs[n].get("warnings"):
            L.append(f"- **{n}:** {'; '.join(cs[n]['warnings'])}")
    L.append("")
    hc = pr.get("half_car")
    if hc:
        hn = list(hc)
        L.append(f"The half car (vehicle.HalfCar defaults, docs/model.md §17) on the same road and bridge, its multi-"
                 f"input LQR (one actuator per axle, untuned weights ({', '.join(f'{w:.0e}' for w in HALF_CAR_WEIGHTS)}) "
                 "on body acceleration, suspension travel and tire deflection, pitch from the wheelbase), ideal "
                 "and within the same force limit, beside the skyhook at both axles (docs/model.md §19, \"Several "
                 "dampers\": c_sky = 4000 N s/m on the body velocity at each axle; semi-active: a damper in parallel "
                 "with each passive one, 0..c_s N s/m as on the quarter car; active), each within the same force "
                 "limit per actuator, and the LQG with the same weights from the default onboard sensors (the body's vertical "
                 "accelerometer and a suspension travel sensor at each axle, default noise; vehicle-only design, the "
                 "filter's road a white-noise-driven state per wheel; docs/model.md §21, \"Several actuators\"). "
                 "The last rows are the Monte Carlo mean +/- standard deviation over the roads of section 7:\n")
        L.append(num("Table", "Half car: RMS over the on-bridge window, actuator force RMS and peak per axle, mean "
                              "actuator power (both axles).") + "\n")
        L.append("| | unit | " + " | ".join(hn) + " |")
        L.append("|---|---|" + "---:|" * len(hn))
        for key, label, unit, sc in (("body_acceleration", "Body acceleration", "m/s^2", 1.0),
                                     ("pitch_acceleration", "Pitch acceleration", "rad/s^2", 1.0),
                                     ("suspension_travel_1", "Suspension travel, front", "mm", 1e3),
                                     ("suspension_travel_2", "Suspension travel, rear", "mm", 1e3),
                                     ("tire_force_1", "Tire dynamic force, front", "kN", 1e-3),
                                     ("actuator_force_1", "Actuator force RMS, front", "kN", 1e-3),
                                     ("actuator_force_2", "Actuator force RMS, rear", "kN", 1e-3)):
            L.append(f"| {label} | {unit} | " + " | ".join(_sig(hc[n]["rms"].get(key), sc) for n in hn) + " |")
        for key, label in (("actuator_force_1", "Actuator force peak, front"),
                           ("actuator_force_2", "Actuator force peak, rear")):
            L.append(f"| {label} | kN | " + " | ".join(_sig(hc[n]["peak"].get(key), 1e-3) for n in hn) + " |")
        L.append("| Mean actuator power | W | " + " | ".join(_sig(hc[n].get("mean_actuator_power"), 1.0)
                                                         for n in hn) + " |")
        for key, label, unit in (("body_acceleration", "Body acceleration, Monte Carlo", "m/s^2"),
                                 ("pitch_acceleration", "Pitch acceleration, Monte Carlo", "rad/s^2")):
            if all(f"monte_carlo_{key}" in hc[n] for n in hn):
                L.append(f"| {label} | {unit} | " + " | ".join(
                    f"{_sig(hc[n][f'monte_carlo_{key}']['mean'], 1.0)} +/- "
                    f"{_sig(hc[n][f'monte_carlo_{key}']['std'], 1.0, 2)}" for n in hn) + " |")
        L.append("")
        top = max((v for n in hn for k, v in hc[n]["peak"].items() if k.startswith("actuator_force")), default=0.0)
        if top < pr["force_limit_N"]:
            L.append(f"No half-car actuator reaches the limit on this road (largest peak {_sig(top, 1e-3)} kN): on "
                     "the light half car the limit does not bind.\n")
    return L


def _differences(summary) -> list[str]:
    cs = summary["cases"]
    pap = summary["paper_table2"]
    fr = summary["frequencies_hz"]["exact"]
    g0 = summary["gravity_off"]
    out = [f"### {_DIFF_TITLES['d1']}\n"]
    for key, label, unit, sc in [("body_acceleration", "Body acceleration", "m/s^2", 1.0),
                                 ("suspension_travel", "Suspension travel", "mm", 1e3)]:
        ours = [cs[k]["rms"][key] for k in ("passive", "lqr", "pso-lqr")]
        theirs = [pap[k].get(key) for k in ("passive", "lqr", "pso-lqr")]
        out.append(f"- {label} RMS ({unit}): paper {' / '.join(_sig(x, sc) for x in theirs)}; ours "
                   f"{' / '.join(_sig(x, sc) for x in ours)} (passive / LQR / PSO-LQR).")
    out.append("- The passive values depend only on Table 1 and the road: their agreement or difference measures how "
               "close our road realisation and window are to the paper's (the paper's seed and harmonics are unknown; "
               "the Monte Carlo table shows the spread over realisations).")
    out.append("- The LQR values depend on the weights, which the paper gives only for PSO-LQR; our 'LQR' is a "
               "documented untuned baseline, not the paper's (unprinted) one.\n")
    out.append(f"### {_DIFF_TITLES['d2']}\n")
    out.append(f"- The paper's vehicle-bridge force RMS (49.4 kN) is three times the static axle load W = 15.1 kN; our "
               f"RMS of the total contact force is {_sig(cs['passive']['rms']['contact_force'], 1e-3)} kN (dynamic tire "
               f"force {_sig(cs['passive']['rms']['tire_force'], 1e-3)} kN). An RMS of 49 kN around a 15 kN mean "
               "needs the wheel to leave the deck for much of the crossing; the paper's tire-force peaks (82-95 kN) "
               "say the same. See the contact-loss flags of section 3.\n")
    out.append(f"### {_DIFF_TITLES['d3']}\n")
    out.append(f"- Paper: RMS at contact 2.79e-8 / 1.46e-8 / 1.27e-8 m, midspan 0.985e-8 m (PSO-LQR). Ours with the "
               f"axle load W: {_sig(cs['passive']['rms']['bridge_contact_displacement'], 1e3)} mm at contact (passive), "
               f"{_sig(cs['pso-lqr']['rms']['bridge_midspan_displacement'], 1e3)} mm at midspan (PSO-LQR); with gravity "
               f"off (the paper's equilibrium convention, dynamic tire force only): "
               f"{_sig(g0['passive']['rms']['bridge_contact_displacement'], 1e3)} / "
               f"{_sig(g0['lqr']['rms']['bridge_contact_displacement'], 1e3)} / "
               f"{_sig(g0['pso-lqr']['rms']['bridge_contact_displacement'], 1e3)} mm at contact. A 15 kN load on this "
               "45 m span deflects it by a few tenths of a millimetre (docs/model.md), five orders above the paper's "
               "figures, which do not follow from Table 1; we report ours and do not tune to theirs.\n")
    out.append(f"### {_DIFF_TITLES['d4']}\n")
    out.append(f"- Paper theta = (1.096e14, 8.542e9, 1.448e6); ours "
               f"({', '.join(f'{x:.4g}' for x in summary['pso']['weights'])}). On our road realisation the paper's "
               f"weights give fitness {summary['paper_weights']['fitness']:.3f} "
               f"({'feasible' if summary['paper_weights']['feasible'] else 'infeasible: some RMS above passive'}) while "
               f"ours give {summary['pso']['fitness']:.3f}. The optimum depends on the road realisation, the LQR "
               "reading and the design model, none of which the paper pins down.\n")
    out.append(f"### {_DIFF_TITLES['d5']}\n")
    out.append(f"- Ours: {', '.join(f'{f:.3f}' for f in fr)} Hz (exact frequency equation; the FEM agrees to "
               f"{max(abs(a / b - 1) for a, b in zip(summary['frequencies_hz']['fem'], fr)):.1e}). The paper took its "
               "modes from ANSYS and prints them only in a figure; we cannot compare digit by digit.\n")
    out.append(f"### {_DIFF_TITLES['d6']}\n")
    out.append("- We include the modal damping of the support dashpots (C^b, docs/model.md); the paper's appendix shows "
               "only the tire terms. Its damping ratios are tiny "
               f"({', '.join(f'{x:.1e}' for x in summary['settings']['derived']['support_damping_ratios'])}), so this "
               "changes little.")
    out.append("- The static axle load is included by default (docs/model.md); the paper's text drops it. It shifts the "
               "contact force and the bridge displacement, not the vehicle's dynamic outputs (the model is linear).")
    return out


README_START = "<!-- paper-results:start -->"
README_END = "<!-- paper-results:end -->"
README_FIGURES = ("fig10_body_acceleration.png", "fig11_suspension_travel.png", "fig08b_weight_ratio_map.png")


def _section(md: str, i: int) -> str:
    """The body of numbered section ``i`` (0-based) of the report markdown, without its heading."""
    body = md.split(_heading(i) + "\n", 1)[1]
    return body.split(_heading(i + 1) + "\n", 1)[0].strip() if i + 1 < len(_SECTIONS) else body.strip()


def update_readme(summary: dict, out, readme) -> None:
    """Replace the results section of ``readme`` (between the markers) with the report's tables and three figures.

    ``vbikit paper --readme README.md`` runs the case study and then this: one
    command regenerates every number of that section. The figures are copied
    next to the README into ``docs/figures/``.

    Parameters
    ----------
    summary : dict
        The summary of :func:`run_paper` (or ``summary.json``).
    out : path-like
        The folder of that run (its ``figures/``).
    readme : path-like
        The README with a ``<!-- paper-results:start -->`` ... ``<!-- paper-results:end -->`` section.

    Returns
    -------
    None
    """
    import shutil

    readme = Path(readme)
    text = readme.read_text(encoding="utf-8")
    # the markers count only on lines of their own (prose may quote them)
    lines = text.split("\n")
    if README_START not in lines or README_END not in lines[lines.index(README_START) if README_START in lines
                                                               else 0:]:
        raise ValueError(f"{readme} has no {README_START} ... {README_END} section (each marker on a line of its own)")
    i0 = lines.index(README_START)
    i1 = i0 + lines[i0:].index(README_END)
    figdir = readme.parent / "docs" / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    for f in README_FIGURES:
        shutil.copyfile(Path(out) / "figures" / f, figdir / f)
    md = re.sub(r"\[(D\d)\]\(#[a-z0-9-]+\)", r"\1", _markdown(summary))  # the explanations are in the report
    st = summary["settings"]
    sec = [README_START,
           "## The paper's case study, recomputed (`vbikit paper`)",
           "",
           f"Regenerated by `vbikit paper --readme README.md` (vbikit {summary['vbikit_version']}, "
           f"dt = {st['derived']['dt_s']:g} s, PSO {st['derived']['pso_particles']} x {st['derived']['pso_iterations']}). "
           "The full report, with its inputs table, every figure, the plausibility checks, both LQR readings and the "
           "differences from the paper, is `results/paper/report.html` after `make run`. "
           f"Initial state: {INITIAL_STATE}.",
           "",
           "### Table 2", "", _section(md, 1).replace("(section 3)", "(see the report's plausibility section)")
           .replace(f"in section {_SEC_DIFFERENCES}", f"in the report's section {_SEC_DIFFERENCES}"), "",
           "### Does the inerter help?", "", _section(md, 3), "",
           "### PSO", "", _section(md, 4).replace("next to this report", "next to the report"), "",
           "### Both readings of the LQR formulation (RMS, on-bridge window)", "", _section(md, 5), "",
           "### Monte Carlo over road realisations", "", _section(md, 6), "",
           "### Controllers a car can run", "", _section(md, 7), "",
           *[f"![{f}](docs/figures/{f})" for f in README_FIGURES], "", README_END]
    new = "\n".join(lines[:i0] + sec + lines[i1 + 1:])
    report.atomic_write_text(readme, new)
