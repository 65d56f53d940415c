"""The pathologic grid of issue 15, or any other: every case solved by optimize_gait
(the "auto" strategy), checked by an independent DOP853 integration, with the cost's
monotonicity in the limit and the time per case.

    python -m benchmarks.grid_pathologic                       # the issue's grid
    python -m benchmarks.grid_pathologic --slopes 1.5 2.5 3.5 --rates 35 45 70 100 140 \\
        --rom-slopes 2 4 --roms 12 18 --seeds passive paper_large   # the second grid of its note

Prints one line per case and a summary: successes, independent rejections, pairs of
neighbouring limits whose cost falls as the limit tightens (beyond 1e-6 relative).
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time

from walker.params import WalkerParams
from walker.simulate import SimulationOptions, simulate
from walker.spacetime import GaitOptions, optimize_gait


def _independent_ok(sol) -> bool:
    T = float(sol.step_periods[0])
    sim = simulate(sol.params, sol.slope, sol.x[0, 0], 1, torque=sol.torque_schedule(0),
                   options=SimulationOptions(engine="scipy", max_step_time=3 * T))
    return bool(sim.ok and sim.strike_times[0] >= 0.98 * T)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slopes", type=float, nargs="+", default=[1, 2, 3, 4], help="swing-rate cases [deg]")
    ap.add_argument("--rates", type=float, nargs="+", default=[40, 50, 60, 80, 120], help="[deg/s]")
    ap.add_argument("--rom-slopes", type=float, nargs="*", default=[1, 3], help="swing-angle cases [deg]")
    ap.add_argument("--roms", type=float, nargs="*", default=[10, 15, 20], help="+- swing-angle range [deg]")
    ap.add_argument("--seeds", nargs="+", default=["passive", "paper_small"])
    ap.add_argument("--objectives", nargs="+", default=["effort", "effort_per_length"])
    args = ap.parse_args()
    walker = WalkerParams()
    cases = []
    for objective in args.objectives:
        for seed in args.seeds:
            cases += [(objective, seed, s, "rate", v) for s in args.slopes for v in sorted(args.rates)]
            cases += [(objective, seed, s, "rom", v) for s in args.rom_slopes for v in sorted(args.roms)]
    costs: dict[tuple, list[tuple[float, float]]] = {}
    n_ok = n_indep_bad = 0
    times = []
    for objective, seed, slope, kind, v in cases:
        limit = ({"swing_rate_limit": math.radians(v)} if kind == "rate"
                 else {"swing_angle_limits": (-math.radians(v), math.radians(v))})
        t0 = time.perf_counter()
        sol = optimize_gait(walker, math.radians(slope), GaitOptions(objective=objective, seed=seed, **limit))
        times.append(time.perf_counter() - t0)
        indep = _independent_ok(sol) if sol.success else None
        n_ok += sol.success
        n_indep_bad += indep is False
        if sol.success:
            costs.setdefault((objective, seed, slope, kind), []).append((v, sol.objective))
        print(f"{objective:17s} {seed:11s} {slope:4g} deg {kind} {v:5g}: {'ok  ' if sol.success else 'FAIL'} "
              f"J={sol.objective:.6g} T={sol.step_periods[0]:.3f} s, independent {indep}, {times[-1]:.2f} s, "
              f"{sol.strategy}", flush=True)
    bad = 0
    for key, vs in costs.items():
        for (v_tight, j_tight), (v_loose, j_loose) in itertools.pairwise(vs):
            if j_tight < j_loose - 1e-6 * max(1.0, abs(j_loose)):
                bad += 1
                print(f"non-monotone: {key}: {v_tight:g} gives {j_tight:.6g} < {v_loose:g} gives {j_loose:.6g}")
    print(f"{n_ok}/{len(cases)} succeed, {n_indep_bad} rejected by the independent integration, {bad} non-monotone "
          f"pairs; median {statistics.median(times):.2f} s per case, largest {max(times):.2f} s")


if __name__ == "__main__":
    main()
