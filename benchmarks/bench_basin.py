"""Speed of the open-loop basin map (issue 14: the 400-point map, both engines, in at
most 60 s on 2 cores; the analytic and MuJoCo parts quoted separately).

    python -m benchmarks.bench_basin [--repeat N] [--points N] [--workers N] [--gaits passive,uphill]

Prints one table: for each gait, the median over N runs (default 3) of the wall time
of the analytic engine (walker.simulate, ``--workers`` forked processes) and of the
MuJoCo engine (walker.replay.replay_batch, mujoco.rollout with ``--workers`` threads),
and their sum, with the basin fractions and the agreement of the last run. Gaits:
``passive``, the passive 3 deg gait (max |multiplier| 0.58); ``uphill``, the 2 deg
uphill eq. 14 gait from the paper's small seed without a stability bound (1.65).
The gaits are built once, outside the timing. The machine has two cores shared
with other jobs: the load average is printed with the table, and the times move with it.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics

from walker import WalkerParams, find_limit_cycle
from walker.basin import ENGINES, BasinOptions, basin_map
from walker.spacetime import GaitOptions, optimize_gait

PARAMS = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)
BUDGET_S = 60.0


def gaits(names: list[str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for name in names:
        if name == "passive":
            out[name] = find_limit_cycle(PARAMS, math.radians(3.0))
        elif name == "uphill":
            sol = optimize_gait(PARAMS, math.radians(-2.0), GaitOptions(objective="effort_per_length",
                                                                        seed="paper_small"))
            if not sol.success:
                raise SystemExit(f"the uphill gait failed: {sol.reason}")
            out[name] = sol
        else:
            raise SystemExit(f"unknown gait {name!r} (passive, uphill)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--points", type=int, default=20, help="grid values per axis (20: the 400-point map)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--gaits", default="passive,uphill")
    args = ap.parse_args()

    todo = gaits(args.gaits.split(","))
    opts = BasinOptions(points=args.points)
    times: dict[tuple[str, str], list[float]] = {(g, e): [] for g in todo for e in ENGINES}
    last = {}
    for _ in range(args.repeat):  # interleaved, so that load changes hit every gait alike
        for name, gait in todo.items():
            res = basin_map(gait, opts, workers=args.workers)
            for e in ENGINES:
                times[name, e].append(res.maps[e].wall_time)
            last[name] = res
    load = os.getloadavg()
    print(f"basin map of {args.points} x {args.points} points, {opts.steps} steps, {args.workers} workers; "
          f"medians of {args.repeat} runs; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; "
          f"budget {BUDGET_S:.0f} s for both engines")
    print(f"{'gait':9s} {'analytic [s]':>13s} {'MuJoCo [s]':>11s} {'total [s]':>10s}  "
          "fraction analytic / MuJoCo, agreement (last run)")
    for name in todo:
        a, m = (statistics.median(times[name, e]) for e in ENGINES)
        res = last[name]
        print(f"{name:9s} {a:13.1f} {m:11.1f} {a + m:10.1f}  {100 * res.fraction('analytic'):.2f}% / "
              f"{100 * res.fraction('mujoco'):.2f}%, {100 * res.agreement:.2f}%")


if __name__ == "__main__":
    main()
