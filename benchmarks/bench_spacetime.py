"""Speed of the space-time optimizer (issue: space-time constraints optimizer).

    python -m benchmarks.bench_spacetime [--repeat N]

For each transcription at 20, 40 and 80 intervals: NLP build time (first solve of
that size, CasADi + IPOPT set-up), median solve time and IPOPT iterations (3 stages,
from the paper's +-30 deg seed, 3 deg downhill, eq. 13). Then a warm-started
32-slope eq. 14 sweep (0.25-8 deg) with the solver reused, against the same sweep
solved cold at each slope in the same run (the baseline). Medians of N repeats.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from walker import WalkerParams
from walker.spacetime import _PROBLEMS, GaitOptions, continue_gait, optimize_gait

PARAMS = WalkerParams()
SLOPE = float(np.deg2rad(3.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(
        f"{'transcription':16s} {'N':>4s} {'build [s]':>10s} {'solve [s]':>10s} "
        f"{'wall [s]':>9s} {'iters':>6s} {'ok':>4s}"
    )
    for transcription in ("paper", "trapezoidal", "hermite_simpson"):
        for N in (20, 40, 80):
            opts = GaitOptions(transcription=transcription, intervals=N, seed="paper_large")
            _PROBLEMS.clear()
            first = optimize_gait(PARAMS, SLOPE, opts)
            solves, walls = [], []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                sol = optimize_gait(PARAMS, SLOPE, opts)
                walls.append(time.perf_counter() - t0)
                solves.append(sol.solve_time)
            print(
                f"{transcription:16s} {N:4d} {first.build_time:10.3f} {statistics.median(solves):10.4f} "
                f"{statistics.median(walls):9.4f} {sol.iterations:6d} {sol.success!s:>4s}"
            )
    slopes = np.deg2rad(np.linspace(0.25, 8.0, 32))
    opts = GaitOptions(objective="effort_per_length", seed="paper_large")
    warm, cold = [], []
    for _ in range(max(1, args.repeat // 2)):
        t0 = time.perf_counter()
        sols = continue_gait(PARAMS, slopes, opts)
        warm.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        cold_sols = [optimize_gait(PARAMS, s, opts) for s in slopes]
        cold.append(time.perf_counter() - t0)
    ok = sum(s.success for s in sols)
    print(
        f"\n32-slope eq. 14 sweep: warm-started {statistics.median(warm):.2f} s ({ok}/32 ok), "
        f"cold at each slope {statistics.median(cold):.2f} s ({sum(s.success for s in cold_sols)}/32 ok); "
        "wall time includes the forward-integration check of every solution"
    )


if __name__ == "__main__":
    main()
