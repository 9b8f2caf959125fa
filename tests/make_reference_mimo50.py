"""Regenerate ``_REF_50`` of tests/test_mimo.py: the half car's multi-input LQR gains at 50 digits.

mpmath (not a vbikit dependency: ``pip install mpmath``) finds the stable invariant subspace of the
Hamiltonian of the road-aware design model at midspan; the gains on ``[zeta | road state per wheel]``
are printed with vbikit's error. Run: ``python tests/make_reference_mimo50.py``.
"""

import pprint

import mpmath as mp
import numpy as np

from vbikit import bridge, control, system, vehicle

WEIGHTS = (1e8, 1e10, 1e12, 1e14)


def reference(design: str):
    """The 50-digit gains (m, n + n_w) and vbikit's, of one design."""
    s = system.coupled_system(bridge.paper_beam(), vehicle.HalfCar(), 20.0, n_modes=3)
    names, kinds = control.cost_outputs(s)
    x = [s.length / 2]
    dm = control.multi_design_model(s, x, "road-aware", design)
    g = control.multi_design_gains(s, WEIGHTS, x, "road-aware", design)
    n, m, nw = dm.A.shape[1], dm.B.shape[1], dm.a.size
    k = n + nw
    A = np.zeros((k, k))
    A[:n, :n], A[:n, n:], A[n:, n:] = dm.A[0], dm.A_r[0], -np.diag(dm.a)
    B = np.vstack([dm.B, np.zeros((nw, m))])
    C = np.hstack([dm.E[0], dm.E_r[0]])
    W = mp.diag([mp.mpf(float(WEIGHTS[j] / WEIGHTS[0])) for j in kinds])
    A_, B_, C_, F_ = (mp.matrix(a.tolist()) for a in (A, B, C, dm.F))
    Q, N, R = C_.T * W * C_, C_.T * W * F_, F_.T * W * F_
    Ri = R ** -1
    Ab, G, Qb = A_ - B_ * Ri * N.T, B_ * Ri * B_.T, Q - N * Ri * N.T
    H = mp.zeros(2 * k, 2 * k)
    for i in range(k):
        for j in range(k):
            H[i, j], H[i, k + j], H[k + i, j], H[k + i, k + j] = Ab[i, j], -G[i, j], -Qb[i, j], -Ab[j, i]
    E, V = mp.eig(H)
    stable = [i for i in range(2 * k) if mp.re(E[i]) < 0]
    assert len(stable) == k
    U = mp.matrix(2 * k, k)
    for c, i in enumerate(stable):
        for r in range(2 * k):
            U[r, c] = V[r, i]
    X = U[k:, :] * U[:k, :] ** -1
    K = Ri * (B_.T * X + N.T)
    ref = np.array([[float(mp.re(K[i, j])) for j in range(k)] for i in range(m)])
    return ref, np.hstack([g.K[0, 0][:, dm.index], g.h[0, 0]])


if __name__ == "__main__":
    mp.mp.dps = 50
    out = {}
    for design in ("coupled", "vehicle"):
        ref, got = reference(design)
        print(f"{design}: vbikit normwise {np.max(np.abs(got - ref)) / np.max(np.abs(ref)):.2e}")
        out[design] = ref.tolist()
    print("_REF_50 = " + pprint.pformat(out, width=115, compact=True))
