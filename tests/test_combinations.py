"""The combination map of issue 21 (acceptance item 1) in the test suite: every controller x vehicle x
lift-off x actuator x bridge x fleet combination on a short case (``benchmarks/bench_combinations.py``,
800 in all), through the scenario path of ``vbikit simulate``.

Each combination either runs and passes the physics checks that apply to it (finite and bounded
outputs; |F| <= force_limit and |dF/dt| <= rate_limit on every limited run; contact forces >= 0 with
lift-off; F v <= 0 for a semi-active damper), or is one of the refusals docs/model.md §22 lists, with
its one-line message. A new refusal, a crash or a failed check fails the test of that vehicle.
"""

from __future__ import annotations

import itertools

import pytest
from benchmark_code import load_benchmark

bench = load_benchmark("bench_combinations")

#: The refusals left (docs/model.md §22): the start of each one-line message.
PREVIEW_LONE_QUARTER_CAR = "controller.preview = 4 needs a vehicle with two or more axles"


def expected_refusal(ctrl: str, veh: str, act: str, fleet: int) -> str | None:
    """The message a combination is refused with, or None: it runs."""
    if ctrl == "preview" and veh == "quarter-car" and fleet == 1:  # physically meaningless: no rear axle
        return PREVIEW_LONE_QUARTER_CAR
    return None


@pytest.mark.parametrize("veh", bench.VEHICLES)
def test_every_combination_runs_within_its_limits_or_is_a_documented_refusal(veh):
    """Of the 800 combinations (160 per vehicle) 8 are refused (docs/model.md §22): the lone quarter car's
    preview, physically meaningless; the others run within their limits."""
    ran, failures, saturated, airborne = 0, [], 0, 0
    for br, fleet, lift in itertools.product(bench.BRIDGES, bench.FLEETS, bench.LIFT_OFF):
        for ctrl, act in itertools.product(bench.CONTROLLERS, bench.ACTUATORS):
            cid = f"{ctrl}|{veh}|lift={'on' if lift else 'off'}|{act}|{br}|fleet={fleet}"
            status, msg, _, sc, res = bench.run_one(bench.scenario_dict(ctrl, veh, lift, act, br, fleet, "C"))
            want = expected_refusal(ctrl, veh, act, fleet)
            if want is not None:
                if status != "refused" or not msg.startswith(want) or "\n" in msg:
                    failures.append(f"{cid}: expected the refusal {want!r}, got {status}: {msg[:200]}")
                continue
            if status != "ran":
                failures.append(f"{cid}: {status}: {msg.strip().splitlines()[-1] if msg else ''}")
                continue
            ran += 1
            done, failed = bench.checks(res, sc)
            if failed:
                failures.append(f"{cid}: {'; '.join(failed)}")
            b = bench.bite(res, sc)
            saturated += b["saturated_steps"] > 0
            airborne += lift and b["zero_contact_steps"] > 0
    assert not failures, "\n".join(failures)
    # 160 per vehicle, less its documented refusals: for the quarter car the 8 lone-car previews (exact counts: a
    # change of either side fails)
    assert ran == (152 if veh == "quarter-car" else 160)
    # the checks bite: of the 32-36 force-limited runs of a vehicle, 24-28 saturate on this class C case (2026-12-25;
    # at least 10 asked), and lift-off runs have a wheel off the deck (of 56-60 lift-off runs: 4 on the tractor-trailer, 16-56 on
    # the others; at least 2 asked) but for the half car, whose wheels stay down on this short case
    assert saturated >= 10
    if veh != "half-car":
        assert airborne >= 2
