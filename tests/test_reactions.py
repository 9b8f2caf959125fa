"""Physical support reactions, and DAF and envelopes of shear and reactions (docs/model.md §15,
"Physical support forces" and "Dynamic amplification and envelopes").

The reaction is the force of the support on the deck: the elastic force, the internal (Kelvin-Voigt)
damping force of the stiffness-proportional Rayleigh term, and the dashpot and mass of an elastic
support, in the mode-acceleration form. Checks: convergence in modes on a continuous beam, a direct
finite-element time integration written here (it shares nothing with vbikit but the beam data),
vertical equilibrium (exactly, for any state; and in a slow crossing), pycba as the static oracle of
the reaction envelope, the DAF of shear and reactions, and the DAF of a hogging section.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import numpy as np
import pytest
import scipy.linalg

from vbikit import metrics, simulate, system, vehicle
from vbikit.bridge import ContinuousBeam, Support, paper_beam, rayleigh_coefficients, static_influence
from vbikit.errors import AccuracyWarning, ParameterError

INF = math.inf
RHO, E, A, I = 2500.0, 7e9, 17.64, 9.8 * 1.8**3 / 12
SPANS = (30.0, 40.0, 30.0)
P, V, DT = 1.0e5, 25.0, 4e-3
# 5 % Rayleigh damping at 1 Hz and 5 Hz: a_1 = 2.65e-3 s, so the internal damping force is a few % of the
# elastic one in the modes that carry the reaction
BEAM = ContinuousBeam.uniform(SPANS, RHO, E, A, I, rayleigh_ratio=0.05, rayleigh_frequencies=(1.0, 5.0))


@functools.cache
def _crossing(n_modes: int):
    """The 100 kN force at 25 m/s over the 30+40+30 m beam, ``n_modes`` exact modes."""
    s = system.coupled_system(BEAM, vehicle.MovingForce(P=P), V, n_modes)
    with warnings.catch_warnings():  # 60 modes reach 600 Hz: coarse there, but those modes are quasi-static
        warnings.simplefilter("ignore", AccuracyWarning)
        plan = simulate.prepare(s, dt=DT, t_after=0.2, position_quantities=())
    return s, simulate.simulate(plan)


def _fe_reactions(spans, rho_a, ei, a0, a1, t, h=1.0, elastic=None):
    """Support forces of a moving downward force ``P`` at ``V`` by direct FE time integration.

    Hermite-cubic beam elements of length about ``h`` (nodes at the supports), consistent mass,
    ``C = a0 M + a1 K`` assembled on every degree of freedom, the average-acceleration Newmark rule,
    pins at the supports. The support force is the residual of the constrained rows,
    ``R = (M u'' + C u' + K u - F)_s``: the variationally consistent reaction, which includes the
    damping force and the inertia of the elements at the support. ``elastic`` maps a support's index to
    ``(k_t, c_t, M_0)``: a spring, dashpot and lumped mass on its node (in ``K``, ``C`` and ``M``, so the
    Rayleigh term damps them too); its force on the deck is ``-(k_t u + (c_t + a1 k_t) u' + M_0 (u'' + a0 u'))``.
    """
    elastic = elastic or {}
    xs = np.concatenate([[0.0], np.cumsum(spans)])
    nodes = np.concatenate([np.linspace(xs[i], xs[i + 1], int(round((xs[i + 1] - xs[i]) / h)) + 1)[:-1]
                            for i in range(len(spans))] + [[xs[-1]]])
    ne, nd = nodes.size - 1, 2 * nodes.size
    K, M = np.zeros((nd, nd)), np.zeros((nd, nd))
    for e in range(ne):
        le = nodes[e + 1] - nodes[e]
        K[2 * e:2 * e + 4, 2 * e:2 * e + 4] += ei / le**3 * np.array(
            [[12, 6 * le, -12, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
             [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
        M[2 * e:2 * e + 4, 2 * e:2 * e + 4] += rho_a * le / 420 * np.array(
            [[156, 22 * le, 54, -13 * le], [22 * le, 4 * le**2, 13 * le, -3 * le**2],
             [54, 13 * le, 156, -22 * le], [-13 * le, -3 * le**2, -22 * le, 4 * le**2]])
    dofs = np.array([2 * int(np.argmin(np.abs(nodes - x))) for x in xs])
    for i, (k_t, _, M_0) in elastic.items():
        K[dofs[i], dofs[i]] += k_t
        M[dofs[i], dofs[i]] += M_0
    C = a0 * M + a1 * K
    for i, (_, c_t, _) in elastic.items():
        C[dofs[i], dofs[i]] += c_t
    sup = np.array([d for i, d in enumerate(dofs) if i not in elastic])
    free = np.setdiff1d(np.arange(nd), sup)

    def forces(u, v, a, F):
        R = np.empty(dofs.size)
        rigid = (M @ a + C @ v + K @ u - F)[sup]
        R[[i for i in range(dofs.size) if i not in elastic]] = rigid
        for i, (k_t, c_t, M_0) in elastic.items():
            d = dofs[i]
            R[i] = -(k_t * u[d] + (c_t + a1 * k_t) * v[d] + M_0 * (a[d] + a0 * v[d]))
        return R

    def load(x):
        F = np.zeros(nd)
        if 0.0 <= x <= xs[-1]:
            e = min(int(np.searchsorted(nodes, x, side="right")) - 1, ne - 1)
            le = nodes[e + 1] - nodes[e]
            s = (x - nodes[e]) / le
            F[2 * e:2 * e + 4] = -P * np.array([1 - 3 * s**2 + 2 * s**3, le * (s - 2 * s**2 + s**3),
                                                3 * s**2 - 2 * s**3, le * (s**3 - s**2)])
        return F

    dt = t[1] - t[0]
    Mf, Cf, Kf = (X[np.ix_(free, free)] for X in (M, C, K))
    lu = scipy.linalg.lu_factor(Kf + 2 / dt * Cf + 4 / dt**2 * Mf)
    u, v, a = np.zeros(nd), np.zeros(nd), np.zeros(nd)
    F = load(V * t[0])
    a[free] = np.linalg.solve(Mf, F[free])
    R = np.zeros((dofs.size, t.size))
    R[:, 0] = forces(u, v, a, F)
    for k in range(1, t.size):
        F = load(V * t[k])
        rhs = F[free] + Mf @ (4 / dt**2 * u[free] + 4 / dt * v[free] + a[free]) + Cf @ (2 / dt * u[free] + v[free])
        un = np.zeros(nd)
        un[free] = scipy.linalg.lu_solve(lu, rhs)
        vn = 2 / dt * (un - u) - v
        a = 4 / dt**2 * (un - u) - 4 / dt * v - a
        u, v = un, vn
        R[:, k] = forces(u, v, a, F)
    return R


def test_interior_reaction_converges_in_modes():
    """30 -> 60 modes changes the interior reactions' peaks by < 2e-4 (measured 8e-5, 9.6e-5) and
    their histories by < 1e-3 P (measured 5.5e-4 P), at the same instant. Before the fix (the jump of
    E I w''' only, the damping force left out) the first one grew by 3.1 % and its peak moved from
    t = 1.144 s to 1.168 s."""
    _, r30 = _crossing(30)
    _, r60 = _crossing(60)
    for name in ("bridge_reaction_1", "bridge_reaction_2"):
        y30, y60 = r30.histories[name][0], r60.histories[name][0]
        p30, p60 = np.abs(y30).max(), np.abs(y60).max()
        assert abs(p60 - p30) < 2e-4 * p60, name
        assert np.abs(y60 - y30).max() < 1e-3 * P, name
        assert np.argmax(np.abs(y30)) == np.argmax(np.abs(y60)), name


def test_reactions_against_a_direct_fe_integration():
    """Every support force of the 60-mode solution against the direct FE integration (1 m elements,
    the same time step): the interior peaks to 1e-4 (measured 2.1e-5, 1.2e-5), at the same instant,
    every history to 1e-3 P (measured 1.2e-4 P at the piers, 4e-4 P at the ends, where the force
    enters and leaves). Before the fix the first interior peak was 6.5 % high and 0.268 s late."""
    s, res = _crossing(60)
    a0, a1 = rayleigh_coefficients(BEAM)
    assert a0 == pytest.approx(2 * 0.05 * (2 * math.pi) * (10 * math.pi) / (12 * math.pi), rel=1e-12)
    R_fe = _fe_reactions(SPANS, RHO * A, E * I, a0, a1, res.t)
    names = system.reaction_names(BEAM)
    for k, name in enumerate(names):
        y = res.histories[name][0]
        assert np.abs(y - R_fe[k]).max() < 1e-3 * P, name
    for k in (1, 2):
        y, f = res.histories[names[k]][0], R_fe[k]
        assert np.abs(y).max() == pytest.approx(np.abs(f).max(), rel=1e-4)
        assert int(np.argmax(np.abs(y))) == int(np.argmax(np.abs(f)))


def test_elastic_support_force_against_a_direct_fe_integration():
    """The same crossing with the second pier on a spring, dashpot and mass (2e9 N/m, 5e6 N s/m,
    5e4 kg), 30 modes: its force on the deck (spring, internal and support damping, mass inertia) and
    the rigid supports' forces against the direct FE integration. Piers: histories to 1e-3 P (measured
    4.8e-4 P, 4.2e-4 P), peaks to 3e-4 (measured 6.7e-5, 1.5e-4) at the same instant; end supports to
    5e-3 P (measured 2.8e-3 P, 3.1e-3 P, at the force's entry and exit over them; 4e-4 P with 60 modes)."""
    pier = (2e9, 5e6, 5e4)
    beam = ContinuousBeam.uniform(SPANS, RHO, E, A, I, interior=(Support(k_t=INF), Support(*pier[:2], M_0=pier[2])),
                                  rayleigh_ratio=0.05, rayleigh_frequencies=(1.0, 5.0))
    s = system.coupled_system(beam, vehicle.MovingForce(P=P), V, 30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        res = simulate.simulate(simulate.prepare(s, dt=DT, t_after=0.2, position_quantities=()))
    a0, a1 = rayleigh_coefficients(beam)
    R_fe = _fe_reactions(SPANS, RHO * A, E * I, a0, a1, res.t, elastic={2: pier})
    names = system.reaction_names(beam)
    for k, name in enumerate(names):
        tol = 1e-3 if k in (1, 2) else 5e-3
        assert np.abs(res.histories[name][0] - R_fe[k]).max() < tol * P, name
    for k in (1, 2):
        y = res.histories[names[k]][0]
        assert np.abs(y).max() == pytest.approx(np.abs(R_fe[k]).max(), rel=3e-4), names[k]
        assert int(np.argmax(np.abs(y))) == int(np.argmax(np.abs(R_fe[k]))), names[k]


def _general_beam(**damping):
    sup = Support(k_t=3e9, c_t=2e6, k_r=5e10, c_r=3e8, M_0=2e4, I_0=1e4)
    return ContinuousBeam.uniform([30.0, 40.0, 30.0], RHO, E, A, I, left=sup, right=Support(k_t=INF),
                                  interior=(Support(k_t=INF), Support(k_t=2e9, c_t=5e6, M_0=5e4)), **damping)


@pytest.mark.parametrize("damping", [dict(rayleigh_ratio=0.05, rayleigh_frequencies=(1.0, 5.0)),
                                     dict(damping_ratio=0.03)], ids=["rayleigh", "ratio"])
def test_reactions_balance_load_inertia_and_external_damping(damping):
    """For any state z and road e: sum_s R_s = sum_w N_w + sum_n Gamma_n (q_n'' + c_ext,n q_n'),
    Gamma_n = int rho A phi_n dx: the deck's inertia and its external damping (a_0 for Rayleigh, the
    whole modal term for a ratio); the support masses (with their share of that damping), the support
    dashpots and the internal a_1 K term are in the reactions. q'' from the state matrix. Elastic supports with masses, dashpots and rotational dashpots, a quarter car.
    Before the fix the balance missed by up to 11 % of the contact force."""
    beam = _general_beam(**damping)
    s = system.coupled_system(beam, None, 20.0, 12)
    x_c = np.array([5.0, 29.0, 55.5, 71.0, 99.0])
    ss = system.state_space(s, x_c)
    om = system.output_map(s, x_c, ss=ss)
    rng = np.random.default_rng(1)
    z = rng.standard_normal(s.n_state) * 1e-3
    e = rng.standard_normal(om.D_r.shape[2]) * 1e-3
    y = np.einsum("gyz,z->gy", om.C, z) + np.einsum("gye,e->gy", om.D_r, e) + om.d_0
    R = sum(y[:, om.index(k)] for k in system.reaction_names(beam))
    N_w = y[:, om.index("contact_force")]
    n, N = s.n_dof, s.n_modes
    qdd = np.einsum("gjz,z->gj", ss.A[:, n:n + N], z) + np.einsum("gje,e->gj", ss.B_r[:, n:n + N], e) + ss.f[:, n:n + N]
    a0, _ = rayleigh_coefficients(beam)
    c_ext = a0 if damping.get("rayleigh_ratio") else 2 * damping["damping_ratio"] * s.modes.omega
    xq = np.linspace(0.0, beam.length, 40001)
    gamma = np.trapezoid(RHO * A * s.modes.phi(xq), xq, axis=1)
    rhs = (qdd + c_ext * z[n:n + N]) @ gamma
    np.testing.assert_allclose(R - N_w, rhs, rtol=0, atol=1e-6 * np.abs(N_w).max())


def test_slow_crossing_reactions_carry_the_load():
    """A creeping force over two spans on an elastic, damped, massive interior support: once past the
    transient of its entry (x_c > 2 m) the reactions sum to P within 3e-4 P at 1 m/s (measured 1.5e-4),
    the rest is the deck's inertia and damping, proportional to the speed (half at 0.5 m/s, to 10 %),
    and each follows its exact influence line to 3e-4 P."""
    beam = ContinuousBeam.uniform([15.0, 15.0], RHO, E, A, I, interior=(Support(k_t=2e9, c_t=5e6, M_0=5e4),),
                                  rayleigh_ratio=0.05, rayleigh_frequencies=(2.0, 20.0))
    miss = []
    for v in (1.0, 0.5):
        s = system.coupled_system(beam, vehicle.MovingForce(P=P), v, 8)
        with warnings.catch_warnings():  # modes up to 95 Hz: coarse there, quasi-static anyway
            warnings.simplefilter("ignore", AccuracyWarning)
            res = simulate.simulate(simulate.prepare(s, dt=5e-3, t_after=0.0, position_quantities=()))
        names = system.reaction_names(beam)
        total = sum(res.histories[k][0] for k in names)
        on = res.on_bridge & (res.x_c > 2.0)
        miss.append(np.abs(total - P)[on].max())
        for k in names:
            st = metrics.static_response(s, k, res.x_c)
            assert np.abs(res.histories[k][0] - st)[on].max() < 3e-4 * P, (v, k)
    assert miss[0] < 3e-4 * P
    assert miss[1] / miss[0] == pytest.approx(0.5, rel=0.1)


def test_daf_and_envelope_of_shear_and_reactions():
    """Simply supported 45 m span, moving force: the default DAF set has the shear and the reactions;
    their static peaks are P/2 (midspan shear, both signs), P (reactions); the DAF is the dynamic
    extreme of the static peak's sign over it; the envelope's static shear and reactions are the
    closed forms, its dynamic ones the window extremes."""
    beam = paper_beam("simply-supported", damping_ratio=0.02)
    L = beam.length
    s = system.coupled_system(beam, vehicle.MovingForce(P=P), 30.0, 10)
    sections = metrics.envelope_sections(L, 5)
    res = simulate.simulate(simulate.prepare(s, dt=1.8e-3, t_after=0.5, positions=tuple(sections)))
    d = metrics.daf(res, s)
    for k in ("bridge_midspan_shear", "bridge_shear_at_11.25m", "bridge_reaction_left", "bridge_reaction_right"):
        assert k in d and k in metrics.daf_outputs(s, res.names), k
    assert metrics.static_extremes(s, "bridge_midspan_shear") == pytest.approx((P / 2, -P / 2), rel=1e-6)
    assert metrics.static_peak(s, "bridge_reaction_left", signed=True) == pytest.approx(P, rel=1e-12)
    i = res.names.index("bridge_reaction_left")
    assert d["bridge_reaction_left"][0] == pytest.approx(res.stats["max"][1, i, 0] / P, rel=1e-12)
    i = res.names.index("bridge_midspan_shear")  # both signs govern: the larger ratio
    both = (res.stats["max"][1, i, 0] / (P / 2), res.stats["min"][1, i, 0] / (-P / 2))
    assert d["bridge_midspan_shear"][0] == pytest.approx(max(both), rel=1e-6)
    assert 0.9 < d["bridge_midspan_shear"][0] < 1.3 and 1.0 <= d["bridge_reaction_left"][0] < 1.1
    assert 1.0 < d["bridge_reaction_right"][0] < 1.6  # the free vibration adds its inertia as the force leaves
    env = metrics.envelope(res, s, sections)
    a = sections
    np.testing.assert_allclose(env.static_shear_max[1:-1], P * (L - a[1:-1]) / L, rtol=1e-6)  # load just right
    np.testing.assert_allclose(env.static_shear_min[1:-1], -P * a[1:-1] / L, rtol=1e-6)  # load just left
    np.testing.assert_allclose(env.reaction_x, [0.0, L])
    np.testing.assert_allclose(env.static_reaction_max, [P, P], rtol=1e-12)
    np.testing.assert_allclose(env.static_reaction_min, [0.0, 0.0], atol=1e-9 * P)
    j = [res.names.index(k) for k in system.reaction_names(beam)]
    np.testing.assert_array_equal(env.reaction_max, res.stats["max"][1, j].T)
    np.testing.assert_array_equal(env.shear_min[0, 2], res.stats["min"][1, res.names.index("bridge_shear_at_22.5m"), 0])


def test_reaction_envelope_uplift_against_pycba():
    """The static reaction envelope of the three-span beam: the end support lifts (R < 0) under a load
    on the middle span, by the amount pycba gives (sampled finer than pycba's grid, so <= and within 1e-4);
    the first pier carries slightly more than P with the load just inside the long span."""
    import pycba  # in the test extra: an independent continuous-beam solver

    s = system.coupled_system(BEAM, vehicle.MovingForce(P=P), V, 6)
    res = simulate.simulate(simulate.prepare(s, dt=5e-3, t_after=0.0, positions=(50.0,)))
    env = metrics.envelope(res, s, [50.0])
    lows = []
    for a in np.linspace(1.0, 39.0, 39):
        ba = pycba.BeamAnalysis(list(SPANS), E * I, R=[-1, 0] * 4, LM=[[2, 2, P, a]])
        ba.analyze(npts=200)
        lows.append(ba.beam_results.R[0])
    assert min(lows) < 0.0
    assert env.static_reaction_min[0] <= min(lows) * (1 - 1e-9)
    assert env.static_reaction_min[0] == pytest.approx(min(lows), rel=1e-4)
    at_pier = P * static_influence(BEAM, "reaction", [30.0], [30.0])[0, 0]
    assert at_pier == pytest.approx(P, rel=1e-12) and at_pier < env.static_reaction_max[1] < 1.01 * P


def test_hogging_daf_is_signed_against_the_hogging_peak():
    """Over the first pier (x = 30 m) the moment is hogging under a load on the first two spans and
    slightly sagging under one on the third: its governing static peak is the hogging one and the DAF
    is min_t M / min_a M_st; a sagging excursion of the dynamic response, however large, does not
    enter it (with |.| it would)."""
    s = system.coupled_system(BEAM, vehicle.MovingForce(P=P), V, 12)
    res = simulate.simulate(simulate.prepare(s, dt=DT, t_after=0.5, positions=(30.0,),
                                             position_quantities=("moment",)))
    name = "bridge_moment_at_30m"
    hi, lo = metrics.static_extremes(s, name)
    assert 0.0 < hi < -0.25 * lo and metrics.static_peak(s, name, signed=True) == lo
    i = res.names.index(name)
    d = metrics.daf(res, s, [name])[name]
    assert d[0] == pytest.approx(res.stats["min"][1, i, 0] / lo, rel=1e-12)
    assert 1.0 < d[0] < 1.3
    spiked = res.stats.max.copy()
    spiked[:, i] = 5.0 * abs(lo)  # a sagging spike five times the hogging peak
    fake = dataclasses.replace(res, stats=dataclasses.replace(res.stats, max=spiked))
    assert metrics.daf(fake, s, [name])[name][0] == d[0]


def test_static_response_to_a_point_moment():
    """static_influence(load="moment"): a unit counter-clockwise moment on a simply supported span,
    closed forms (reactions +-1/L, the moment jumps by -1 at the load, constant shear 1/L); Maxwell-Betti
    against the slope of the force influence line; the reactions of a beam on elastic supports sum to
    zero; static_correction(load="moment") is the part the modes leave out, shrinking with more modes."""
    from vbikit.bridge import modal_values, modes, static_correction, support_positions

    ss = paper_beam("simply-supported")
    L = ss.length
    a = np.array([0.0, 10.0, 30.0])
    np.testing.assert_allclose(static_influence(ss, "reaction", [0.0, L], a, load="moment"),
                               np.tile([[1 / L], [-1 / L]], (1, 3)), rtol=1e-12)
    x = np.array([5.0, 10.0, 20.0])
    M = static_influence(ss, "moment", x, a, load="moment")
    closed = x[:, None] / L - (x[:, None] >= a[None, :])  # right limits: the jump at x = a is in
    np.testing.assert_allclose(M, closed, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(static_influence(ss, "shear", x, a, load="moment"), 1 / L, rtol=1e-10)
    eps = 1e-4
    slope = (static_influence(ss, "displacement", [10.0 + eps], x) - static_influence(ss, "displacement",
                                                                                    [10.0 - eps], x)) / (2 * eps)
    np.testing.assert_allclose(static_influence(ss, "displacement", x, [10.0], load="moment")[:, 0], -slope[0],
                               rtol=1e-6)
    beam = _general_beam()
    R = static_influence(beam, "reaction", support_positions(beam), [0.0, 12.0, 70.0], load="moment")
    np.testing.assert_allclose(R.sum(axis=0), 0.0, atol=1e-12)
    m10 = modes(ss, 10)
    S = static_correction(m10, "moment", [20.0], [0.0, 10.0], load="moment")
    kept = modal_values(m10, "moment", [20.0])[:, 0] / m10.omega**2 @ m10.dphi(np.array([0.0, 10.0]))
    np.testing.assert_allclose(S[0], static_influence(ss, "moment", [20.0], [0.0, 10.0], load="moment")[0] - kept,
                               rtol=1e-12, atol=1e-15)
    corr = [np.abs(static_correction(modes(ss, n), "moment", [20.0], [0.0, 10.0], load="moment")).max()
            for n in (10, 40)]
    assert corr[1] < 0.8 * corr[0] and corr[0] < 0.05  # the modal series of a point moment converges slowly
    with pytest.raises(ParameterError, match="load = 'torque' is unknown"):
        static_influence(ss, "moment", [1.0], [2.0], load="torque")
