"""Speed of the two-step (stride) machinery for asymmetric walkers (issue 6).

    python -m benchmarks.bench_stride [--repeat N]

Each row is measured against a baseline in the same run (the machines are noisy):

* find_stride_cycle for a 0.1% shorter right leg at 3 deg (leg homotopy from the
  mean walker + exact multipliers) against find_limit_cycle of the mean walker;
* follow_leg_homotopy to where a 3% LLD walker's gait is lost (bracket 1e-6);
* optimize_gait(steps=2) (Hermite-Simpson, N = 40 per phase, eq. 13, staged) for the
  equal-leg walker at 3 deg, against optimize_gait (N = 40, same objective);
* optimize_gait(steps=2) for the 3% LLD walker on level ground at 0.7 m/s (eq. 14).

Medians of N repeats; the NLP build time (once per size) is reported apart.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from walker import WalkerParams
from walker.limit_cycle import find_limit_cycle
from walker.params import AsymmetricWalkerParams, LegParams
from walker.spacetime import GaitOptions, optimize_gait
from walker.stride import _mean_walker, find_stride_cycle, follow_leg_homotopy

SLOPE = float(np.deg2rad(3.0))
LLD01 = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.999))
LLD3 = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.97))


def _median(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    n = ap.parse_args().repeat
    # Warm the CasADi function caches and build both NLPs once.
    find_limit_cycle(WalkerParams(), SLOPE)
    t0 = time.perf_counter()
    optimize_gait(WalkerParams(), SLOPE, GaitOptions(seed="paper_large"))
    gait_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    optimize_gait(WalkerParams(), SLOPE, GaitOptions(seed="paper_large"), steps=2)
    stride_build = time.perf_counter() - t0
    rows = []
    t, c = _median(lambda: find_stride_cycle(LLD01, SLOPE), n)
    tb, _ = _median(lambda: find_limit_cycle(_mean_walker(LLD01), SLOPE), n)
    rows.append(
        ("find_stride_cycle, 0.1% LLD, 3 deg", t, "find_limit_cycle, mean walker", tb, f"|l|max {c.max_multiplier:.3f}")
    )
    t, h = _median(lambda: follow_leg_homotopy(LLD3, SLOPE, tol=1e-6), n)
    rows.append(
        ("follow_leg_homotopy, 3% LLD, 3 deg", t, "-", float("nan"), f"lost at {100 * h.lost_discrepancy[1]:.4f}%")
    )
    t, s = _median(lambda: optimize_gait(WalkerParams(), SLOPE, GaitOptions(seed="paper_large"), steps=2), n)
    tb, g = _median(lambda: optimize_gait(WalkerParams(), SLOPE, GaitOptions(seed="paper_large")), n)
    rows.append(("2 steps, equal legs, 3 deg", t, "optimize_gait, N = 40", tb, f"ok {s.success and g.success}"))
    opts = GaitOptions(objective="effort_per_length", seed="paper_small", speed=0.7)
    t, s = _median(lambda: optimize_gait(LLD3, 0.0, opts, steps=2), n)
    rows.append(("2 steps, 3% LLD, level 0.7 m/s", t, "-", float("nan"), f"ok {s.success}, {s.iterations} it"))
    print(f"NLP build (first solve incl. build): one-step {gait_build:.2f} s, stride {stride_build:.2f} s\n")
    print("| task | median [s] | baseline (same run) | median [s] | ratio | note |")
    print("|---|---|---|---|---|---|")
    for task, t, base, tb, note in rows:
        ratio = f"{t / tb:.2f}" if np.isfinite(tb) else "-"
        tb_text = f"{tb:.4f}" if np.isfinite(tb) else "-"
        print(f"| {task} | {t:.4f} | {base} | {tb_text} | {ratio} | {note} |")


if __name__ == "__main__":
    main()
