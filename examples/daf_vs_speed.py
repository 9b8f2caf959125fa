"""DAF vs speed: a constant force (and the paper's quarter car) crossing a simply supported span.

What it shows: the dynamic amplification of the midspan deflection under a constant force peaks near
Fryba's speed parameter alpha = 0.618 at 1.732 with 10 modes (Fryba's one-mode value: 1.743);
tests/test_examples.py checks it at that speed (:func:`daf`).

The classic plot (Fryba): dynamic amplification of the midspan deflection and moment against the
speed parameter alpha = v / (2 f_1 L). The static peaks come from the exact influence lines
(``metrics.daf``), not from a slow crossing. Run:

    python examples/daf_vs_speed.py [out.png]

Prints the table and writes the figure (default ``daf_vs_speed.png``). Fryba's one-mode maximum
of the deflection is 1.743 at alpha = 0.618; with 10 modes it is 1.732. The moment DAF can fall
below 1 (0.870 at alpha = 0.2, confirmed by the closed-form series): at that speed the first
mode swings against the static moment when the force passes midspan.
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vbikit import bridge, metrics, simulate, system, vehicle  # noqa: E402


def daf(alpha: float, veh, n_modes: int = 10) -> tuple[float, float]:
    """DAF of the midspan deflection and moment of ``veh`` crossing the simply supported paper beam at
    the speed parameter ``alpha = v / (2 f_1 L)``."""
    beam = bridge.paper_beam("simply-supported")
    f1 = bridge.modes(beam, 1).freq_hz[0]
    sysm = system.coupled_system(beam, veh, alpha * 2 * f1 * beam.length, n_modes)
    res = simulate.simulate(simulate.prepare(sysm, dt=5e-4, t_after=2.0), store=False)
    d = metrics.daf(res, sysm, names=["bridge_midspan_displacement", "bridge_midspan_moment"])
    return float(d["bridge_midspan_displacement"][0]), float(d["bridge_midspan_moment"][0])


def main(path: str = "daf_vs_speed.png") -> None:
    beam = bridge.paper_beam("simply-supported")
    f1 = bridge.modes(beam, 1).freq_hz[0]
    alphas = np.array([0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.618, 0.7, 0.8, 1.0, 1.2])
    rows = {}
    for label, veh in (("moving force", vehicle.MovingForce()), ("quarter car (smooth road)", vehicle.QuarterCar())):
        rows[label] = np.array([daf(a, veh) for a in alphas])
    print("alpha   v (m/s)  " + "  ".join(f"{k[:14]:>14} w / M" for k in rows))
    for i, a in enumerate(alphas):
        cells = "  ".join(f"{r[i, 0]:8.3f} {r[i, 1]:8.3f}" for r in rows.values())
        print(f"{a:5.3f} {a * 2 * f1 * beam.length:8.2f}  {cells}")
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, r in rows.items():
        ax.plot(alphas, r[:, 0], "o-", label=f"{k}: midspan deflection")
        ax.plot(alphas, r[:, 1], "s--", label=f"{k}: midspan moment")
    ax.axhline(1.0, color="k", lw=0.5)
    ax.set_xlabel(r"speed parameter $\alpha = v / (2 f_1 L)$")
    ax.set_ylabel("DAF")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"figure written to {path}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
