"""Speed of the stability-constrained space-time solve (issue 14).

    python -m benchmarks.bench_stability [--repeat N]

The 2 deg uphill eq. 14 gait from the paper's small seed at N = 40 (Hermite-Simpson):
the plain solve (the baseline, measured in the same run), and the solve with every
multiplier bounded by rho = 0.8 in each form of the bound (walker.stability: the
Jury rows and the Stein certificate). A stability solve includes the plain one (its
first stage); "stability part" is the rest. Build times are those of the first call
(NLP, derivatives, IPOPT set-up); medians of N repeats after it.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import replace

from walker import WalkerParams
from walker.spacetime import GaitOptions, StabilityOptions, optimize_gait

PARAMS = WalkerParams()
SLOPE = math.radians(-2.0)
PLAIN = GaitOptions(objective="effort_per_length", seed="paper_small")


def _timed(opts: GaitOptions, repeat: int) -> tuple[float, float, list[float], list[float], object]:
    first = optimize_gait(PARAMS, SLOPE, opts)
    walls, solves = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        sol = optimize_gait(PARAMS, SLOPE, opts)
        walls.append(time.perf_counter() - t0)
        solves.append(sol.solve_time)
    return first.build_time, statistics.median(walls), walls, solves, sol


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--forms", nargs="+", default=["jury", "stein"], choices=["jury", "stein"])
    args = ap.parse_args()
    build0, wall0, _, solves0, plain = _timed(PLAIN, args.repeat)
    print(f"{'problem':24s} {'build [s]':>9s} {'wall [s]':>9s} {'solve [s]':>9s} {'stab. part [s]':>14s} "
          f"{'x plain':>8s} {'iters':>6s} {'rho':>8s} {'ratio':>7s} {'ok':>4s}")
    print(f"{'plain (no bound)':24s} {build0:9.2f} {wall0:9.3f} {statistics.median(solves0):9.3f} {'':>14s} "
          f"{1.0:8.2f} {plain.iterations:6d} {plain.max_multiplier:8.4f} {'':>7s} {plain.success!s:>4s}")
    for form in args.forms:
        opts = replace(PLAIN, stability=StabilityOptions(max_multiplier=0.8, form=form))
        build, wall, _, solves, sol = _timed(opts, args.repeat)
        part = statistics.median(solves) - statistics.median(solves0)
        rep = sol.stability
        print(f"{'rho <= 0.8, ' + form:24s} {build:9.2f} {wall:9.3f} {statistics.median(solves):9.3f} {part:14.3f} "
              f"{wall / wall0:8.2f} {sol.iterations:6d} {rep.max_multiplier:8.4f} {rep.effort_ratio:7.4f} "
              f"{sol.success!s:>4s}")


if __name__ == "__main__":
    main()
