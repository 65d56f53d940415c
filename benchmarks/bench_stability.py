"""Speed of the stability-constrained space-time solve (issue 14).

    python -m benchmarks.bench_stability [--repeat N]

The 2 deg uphill eq. 14 gait from the paper's small seed at N = 40 (Hermite-Simpson):
the plain solve (the baseline, measured in the same run), and the solve with every
multiplier bounded by rho = 0.8 in each form of the bound (walker.stability: the
Jury rows and the Stein certificate). A stability solve includes the plain one (its
first stage); "stability part" is the rest. Build times are those of the first call
(NLP, derivatives, IPOPT set-up); medians of N rounds after it, each round timing
every problem once, interleaved; "x plain" is the median of the rounds' ratios.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from dataclasses import replace

from walker import WalkerParams
from walker.spacetime import GaitOptions, StabilityOptions, optimize_gait

PARAMS = WalkerParams()
SLOPE = math.radians(-2.0)
PLAIN = GaitOptions(objective="effort_per_length", seed="paper_small")


def _timed(options: list[GaitOptions], repeat: int) -> list[tuple[float, list[float], list[float], object]]:
    """Per options: (build time of the first call, walls, solve times, last solution),
    the options' solves interleaved in each of ``repeat`` rounds, so that the load's
    drift over the run hits them alike (timed one after the other, the same ratio
    ranged 1.8-3.6x over runs minutes apart)."""
    firsts = [optimize_gait(PARAMS, SLOPE, opts) for opts in options]
    walls: list[list[float]] = [[] for _ in options]
    solves: list[list[float]] = [[] for _ in options]
    sols = list(firsts)
    for _ in range(repeat):
        for k, opts in enumerate(options):
            t0 = time.perf_counter()
            sols[k] = optimize_gait(PARAMS, SLOPE, opts)
            walls[k].append(time.perf_counter() - t0)
            solves[k].append(sols[k].solve_time)
    return [(f.build_time, w, s, sol) for f, w, s, sol in zip(firsts, walls, solves, sols)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--forms", nargs="+", default=["jury", "stein"], choices=["jury", "stein"])
    args = ap.parse_args()
    bounded = [replace(PLAIN, stability=StabilityOptions(max_multiplier=0.8, form=form)) for form in args.forms]
    (build0, walls0, solves0, plain), *rest = _timed([PLAIN, *bounded], args.repeat)
    wall0 = statistics.median(walls0)
    print(f"load {os.getloadavg()[0]:.2f}; medians of {args.repeat} rounds, the solves of a round interleaved; "
          f"'x plain' is the median of the per-round ratios")
    print(f"{'problem':24s} {'build [s]':>9s} {'wall [s]':>9s} {'solve [s]':>9s} {'stab. part [s]':>14s} "
          f"{'x plain':>8s} {'iters':>6s} {'rho':>8s} {'ratio':>7s} {'ok':>4s}")
    print(f"{'plain (no bound)':24s} {build0:9.2f} {wall0:9.3f} {statistics.median(solves0):9.3f} {'':>14s} "
          f"{1.0:8.2f} {plain.iterations:6d} {plain.max_multiplier:8.4f} {'':>7s} {plain.success!s:>4s}")
    for form, (build, walls, solves, sol) in zip(args.forms, rest):
        part = statistics.median(solves) - statistics.median(solves0)
        ratio = statistics.median(w / w0 for w, w0 in zip(walls, walls0))
        rep = sol.stability
        wall, solve = statistics.median(walls), statistics.median(solves)
        print(f"{'rho <= 0.8, ' + form:24s} {build:9.2f} {wall:9.3f} {solve:9.3f} {part:14.3f}"
              f" {ratio:8.2f} {sol.iterations:6d} {rep.max_multiplier:8.4f} {rep.effort_ratio:7.4f} "
              f"{sol.success!s:>4s}")


if __name__ == "__main__":
    main()
