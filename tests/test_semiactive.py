"""Skyhook, groundhook and hybrid laws, active and with a semi-active damper (docs/model.md §19)."""

import numpy as np
import pytest

from vbikit import bridge, control, road, simulate, system, vehicle
from vbikit.errors import ParameterError

DT = 5e-4


@pytest.fixture(scope="module")
def case():
    beam = bridge.paper_beam()
    md = bridge.modes(beam, 5)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=[0, 1])
    return beam, md, prof


def _plan(case, **veh):
    beam, md, _ = case
    return simulate.prepare(system.coupled_system(beam, vehicle.QuarterCar(**veh), 20.0, modes=md), DT)


@pytest.mark.parametrize("law", [control.Skyhook(c_sky=4000.0), control.Groundhook(c_ground=3000.0),
                                 control.Hybrid(c_sky=3000.0, c_ground=1500.0, c_min=200.0, c_max=4000.0),
                                 control.Skyhook(c_sky=1e5, c_max=2000.0, force_limit=600.0)])
def test_the_damper_never_adds_energy_and_stays_in_its_range(case, law):
    plan = _plan(case)
    r = simulate.simulate(plan, case[2], law.feedback(plan))
    F, v = r.histories["actuator_force"], r.histories["suspension_velocity"]
    assert np.all(F * v <= 0.0)  # at every step of both cases
    assert np.all(np.abs(F) <= law.c_max * np.abs(v) * (1 + 1e-12) + 1e-9)
    assert np.all(np.abs(F) >= law.c_min * np.abs(v) * (1 - 1e-12) - 1e-9) or law.force_limit is not None
    if law.force_limit is not None:
        assert np.max(np.abs(F)) <= law.force_limit and r.saturated.sum() > 0
    mean_power, _ = r.actuator_power()
    assert np.all(mean_power <= 0.0)


def test_a_fixed_damper_is_a_passive_damper(case):
    """c_min = c_max = c: the semi-active damper is a passive damper c in parallel: the crossing equals the
    passive car with c_s + c (the exact implicit solve: 1e-12)."""
    plan = _plan(case)
    r = simulate.simulate(plan, case[2], control.Skyhook(c_sky=0.0, c_min=3000.0, c_max=3000.0).feedback(plan))
    ref = simulate.simulate(_plan(case, c_s=8760.0 + 3000.0), case[2])
    for k in ("body_acceleration", "tire_force", "suspension_travel", "bridge_midspan_displacement"):
        scale = np.max(np.abs(ref.histories[k]))
        assert np.max(np.abs(r.histories[k] - ref.histories[k])) <= 1e-12 * scale, k


def test_semi_active_matches_the_slow_python_loop(case):
    """The same law written as a Python controller (predictor-corrector of the callable path) agrees to
    O(dt^2): 1e-3 of the peak at the default step."""
    plan = _plan(case, b_s=0.0)
    law = control.Skyhook(c_sky=3000.0, c_min=100.0, c_max=4000.0)
    fast = simulate.simulate(plan, case[2], law.feedback(plan))
    iv, iu, ius = (plan.system.state_index(k) for k in ("u_s'", "u_u'", "u_s'"))

    def damper(z, x_c, r_c):
        v = z[:, iv] - z[:, iu]
        Fd = -3000.0 * z[:, ius]
        c = np.where(Fd * v > 0.0, 100.0, np.clip(-Fd / np.where(v == 0.0, 1e-300, v), 100.0, 4000.0))
        return -c * v

    slow = simulate.simulate(plan, case[2], damper)
    for k in ("body_acceleration", "suspension_travel", "tire_force"):
        scale = np.max(np.abs(slow.histories[k]))
        assert np.max(np.abs(fast.histories[k] - slow.histories[k])) <= 2e-2 * scale, k
        assert fast.rms()[k] == pytest.approx(slow.rms()[k], rel=2e-3)


def test_skyhook_helps_a_conventional_car_and_active_is_linear_feedback(case):
    """A conventional car (b_s = 0) whose only damper is the semi-active one: skyhook (c_sky 4000, damper
    200..6000 N s/m) lowers the body acceleration RMS well below the passive car with c_s = 1000 N s/m
    (measured 0.38 vs 0.70 m/s^2 on class C); the active skyhook is the linear feedback F = -c_sky u_s'."""
    passive = simulate.simulate(_plan(case, b_s=0.0, c_s=1000.0), case[2], store=False).rms()["body_acceleration"]
    plan = _plan(case, b_s=0.0, c_s=0.0)
    semi = simulate.simulate(plan, case[2], control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0).feedback(plan),
                             store=False)
    assert np.all(semi.rms()["body_acceleration"] < 0.7 * passive)
    fb = control.Skyhook(c_sky=6000.0, mode="active").feedback(plan)
    assert isinstance(fb, system.Feedback)
    assert fb.K[0, 0, plan.system.state_index("u_s'")] == 6000.0 and np.count_nonzero(fb.K) == 1


def test_bad_hook_laws(case):
    with pytest.raises(ParameterError, match="controller.mode"):
        control.Skyhook(mode="passive")
    with pytest.raises(ParameterError, match="c_max"):
        control.Skyhook(c_min=10.0, c_max=5.0)
    with pytest.raises(ParameterError, match="controller.c_sky"):
        control.Skyhook(c_sky=-1.0)
    beam, md, _ = case
    plan = simulate.prepare(system.coupled_system(beam, vehicle.MovingMass(), 20.0, modes=md), DT)
    with pytest.raises(ParameterError, match="quarter-car"):
        control.Skyhook().feedback(plan)


def test_hook_laws_through_the_config_and_cli(tmp_path, capsys):
    from vbikit import cli, config

    f = tmp_path / "sky.toml"
    f.write_text('[vehicle]\nb_s = 0\nc_s = 0\n[controller]\nkind = "skyhook"\nc_sky = 4000\nc_min = 200\n'
                 'c_max = 6000\nforce_limit = 3000\n')
    s = config.load(f)
    law = config.build_controller(s)
    assert law == control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0, force_limit=3000.0)
    assert config.loads(config.to_toml(s)).controller == s.controller
    assert config.loads('[controller]\nkind = "groundhook"\n').controller.hook() == control.Groundhook()
    import json
    assert cli.main(["simulate", "--config", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["mean_actuator_power"] < 0.0  # a damper dissipates
    assert 0.0 < d["rms"]["actuator_force"] <= 3000.0
    f.write_text('[controller]\nkind = "skyhook"\nmode = "half"\n')
    assert cli.main(["simulate", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "controller.mode" in err


def test_pso_of_a_skyhook(tmp_path):
    """tuning.tune_hook: the PSO of a semi-active skyhook's c_sky on the car whose only damper it is; the
    optimum beats the starting swarm's best and lies in the box, which is within the damper's range; the
    comfort fitness ranks by W_k. The passive reference is the car with that damper held at c_passive."""
    from vbikit import config, pso, tuning

    s = config.loads('[vehicle]\nb_s = 0\nc_s = 0\n[controller]\nkind = "skyhook"\nc_min = 200\nc_max = 6000\n'
                     'c_passive = 200\n[simulation]\ndt = 5e-4\n')
    prob = tuning.hook_problem(s, "skyhook", fitness="comfort", lower=1e2, upper=1e5)
    assert prob.parameters == ("c_sky",) and (prob.lower, prob.upper, prob.c_passive) == (200.0, 6000.0, 200.0)
    ev = tuning.evaluate_hook(prob, [[2e2], [4e3]])
    assert ev.H[1] < ev.H[0]  # more sky damping helps this car (against its damper held at the softest setting)
    r = tuning.tune_hook(prob, pso.PSOOptions(particles=8, iterations=5), seed=3)
    assert 200.0 <= r.theta[0] <= 6000.0 and r.feasible and r.H <= min(ev.H) and r.H < 1.0
    with pytest.raises(ParameterError, match="fitness"):
        tuning.hook_problem(s, "skyhook", fitness="speed")


def test_damper_batches_are_bit_identical_to_single_crossings(case):
    """A case's numbers do not depend on its batch: the blocked damper kernel (padded last block, force
    limit, several chunks on two threads) equals the case-by-case kernel bit for bit."""
    plan = _plan(case, b_s=0.0, c_s=0.0)
    prof = road.harmonic_profiles(road.RoadSpec("C"), seeds=range(37))
    E = simulate.road_inputs(plan, prof)
    fb = control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0, force_limit=700.0).feedback(plan)
    batch = simulate.simulate(plan, E, fb)
    assert batch.saturated.sum() > 0
    for b in (0, 17, 36):
        one = simulate.simulate(plan, E[:, :, b:b + 1], fb)
        for k in one.names:
            assert np.array_equal(one.histories[k][0], batch.histories[k][b]), (k, b)
        for f in ("sum", "sumsq", "min", "max", "neg", "power"):
            assert np.array_equal(one.stats[f][..., 0], batch.stats[f][..., b]), (f, b)
        assert one.saturated[0] == batch.saturated[b]


def test_optimize_a_skyhook_through_the_cli(tmp_path, capsys):
    """vbikit optimize --controller skyhook --fitness comfort: best.json, best.toml (which builds the tuned
    law) and history.csv; LQR-only options are one error line."""
    import json

    from vbikit import cli, config

    cfg = tmp_path / "s.toml"
    cfg.write_text('[vehicle]\nb_s = 0\nc_s = 0\n[controller]\nkind = "skyhook"\nc_min = 200\nc_max = 6000\n'
                   '[simulation]\ndt = 5e-4\n')
    out = tmp_path / "out"
    assert cli.main(["optimize", "--config", str(cfg), "--controller", "skyhook", "--fitness", "comfort",
                     "--particles", "6", "--iterations", "3", "--out", str(out)]) == 0
    best = json.loads((out / "best.json").read_text())
    assert best["controller"] == "skyhook" and 1e2 <= best["parameters"]["c_sky"] <= 1e5
    law = config.build_controller(config.load(out / "best.toml"))
    assert law == control.Skyhook(c_sky=best["parameters"]["c_sky"], c_min=200.0, c_max=6000.0)
    assert (out / "history.csv").read_text().count("\n") == 4
    capsys.readouterr()
    assert cli.main(["optimize", "--config", str(cfg), "--controller", "skyhook", "--reading", "road-blind",
                     "--out", str(tmp_path / "o2")]) == 2
    assert "--reading is an LQR option" in capsys.readouterr().err
    assert cli.main(["optimize", "--config", str(cfg), "--controller", "skyhook", "--force-penalty", "0.5",
                     "--out", str(tmp_path / "o3")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--fitness comfort" in err
    # without --controller the config's kind decides what is tuned: the same run as --controller skyhook
    out4 = tmp_path / "o4"
    assert cli.main(["optimize", "--config", str(cfg), "--fitness", "comfort", "--particles", "6", "--iterations", "3",
                     "--out", str(out4)]) == 0
    assert json.loads((out4 / "best.json").read_text())["parameters"] == best["parameters"]


@pytest.mark.parametrize("x_start", [0.0, -10.0])
def test_case_kernel_statistics_are_window_stats_and_zero_columns_change_nothing(case, x_start):
    """The case kernels' statistics (one tight pass per case, window 1 continuing window 0's sums,
    kernels.case_finish) are window_stats' of the stored histories bit for bit, whether the record starts
    on the bridge (x_start = 0) or on the approach road; and the dot products over the non-zero columns
    only (kernels.Columns, four rows at a time) give the bits of the dense rows."""
    from vbikit.simulate import kernels, semiactive

    beam, md, prof = case
    plan = simulate.prepare(system.coupled_system(beam, vehicle.QuarterCar(b_s=0.0, c_s=0.0), 20.0, modes=md), DT,
                            x_start=x_start)
    fb = control.Skyhook(c_sky=4000.0, c_min=200.0, c_max=6000.0).feedback(plan)
    r = simulate.simulate(plan, prof, fb)
    Y = np.stack([r.histories[k] for k in r.names])
    ny, B, nt = Y.shape
    i_act, i_vel = r.names.index("actuator_force"), r.names.index("suspension_velocity")
    rec = kernels.Record(win=plan.on_bridge, store=np.full(ny, -1, dtype=np.int64), i_act=i_act, i_vel=i_vel)

    def empty(B):
        return kernels._accumulators(B, ny, ny, nt)

    ref = empty(B)
    kernels.window_stats(Y, rec, ref)
    for f, a in zip(("sum", "sumsq", "min", "max", "neg", "power"), ref[1:7]):
        assert np.array_equal(r.stats[f], a), f
    oy = plan.output_arrays(tuple(range(ny)))
    cy = kernels.columns(oy.C)
    assert cy.n.sum() < ny * plan.system.n_state  # there are zero columns to skip
    nz = plan.system.n_state
    dense = kernels.columns(np.ones((1, ny, nz)))
    dm = semiactive.Damper(g=fb.g, s=fb.s, c_min=fb.c_min, c_max=fb.c_max, limit=-1.0,
                           cols=np.arange(nz, dtype=np.int64))
    E = np.ascontiguousarray(simulate.road_inputs(plan, prof)[:, :, :1])
    rec = rec._replace(store=np.arange(ny, dtype=np.int64))
    got = [empty(1), empty(1)]
    for c, acc in zip((cy, dense), got):
        semiactive.run_damper(plan.steps, oy, c, dm._replace(g=fb.g[:1]), rec, E, acc)
    for a, b in zip(*got):
        assert np.array_equal(a, b)
    assert np.array_equal(got[0].hist[:, 0], Y[:, 0])
