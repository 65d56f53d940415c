"""What the robustness of issue 15 costs: the easy case against a baseline revision,
and the added time of the "auto" strategy in the hard cases.

    python -m benchmarks.bench_pathologic [--repeat 5] [--baseline-rev 3517801]

1. The easy case (3 deg, passive seed, no limit, N = 40): the median wall time of
   optimize_gait in this tree and in ``--baseline-rev`` (checked out in a temporary
   git worktree), measured in alternating child processes of the same run (the
   machine is noisy: only the ratio of the same run is meaningful). Each child
   builds the NLP once, then times ``--repeat`` solves.
2. The hard cases (swing-rate limits of the issue's grid): "auto" against "single"
   (one solve from the seed, today's behaviour, which may fail) in this tree.
Medians; the load average is printed beside them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_CHILD = """
import json, math, sys, time
from walker.params import WalkerParams
from walker.spacetime import GaitOptions, optimize_gait
w, repeat = WalkerParams(), int(sys.argv[1])
optimize_gait(w, math.radians(3), GaitOptions())  # build
times = []
for _ in range(repeat):
    t0 = time.perf_counter()
    sol = optimize_gait(w, math.radians(3), GaitOptions())
    times.append(time.perf_counter() - t0)
assert sol.success
print(json.dumps(times))
"""

HARD = [(2, 60, "effort"), (1, 50, "effort"), (3, 80, "effort"), (1, 40, "effort_per_length"),
        (4, 40, "effort_per_length")]


def _child_times(root: Path, repeat: int) -> list[float]:
    env = {**os.environ, "PYTHONPATH": str(root), "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _CHILD, str(repeat)], cwd=root, env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def easy_case(repeat: int, rev: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), rev], cwd=REPO, check=True,
                       capture_output=True)
        try:
            now, then = [], []
            for _ in range(3):  # alternate, so that load drifts hit both
                now += _child_times(REPO, repeat)
                then += _child_times(base, repeat)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=REPO, check=True)
    m_now, m_then = statistics.median(now), statistics.median(then)
    print(f"easy case (3 deg, passive seed, no limit), {len(now)} solves each, load {os.getloadavg()[0]:.2f}")
    print("| tree | median [ms] | min [ms] |\n|---|---|---|")
    print(f"| baseline {rev} | {1e3 * m_then:.1f} | {1e3 * min(then):.1f} |")
    print(f"| this tree | {1e3 * m_now:.1f} | {1e3 * min(now):.1f} |")
    print(f"ratio (this / baseline): {m_now / m_then:.3f} (issue 15 allows 1.2)\n")


def hard_cases(repeat: int) -> None:
    from walker.params import WalkerParams
    from walker.spacetime import GaitOptions, optimize_gait

    w = WalkerParams()
    print(f"hard cases: 'auto' against 'single', medians of {repeat}, load {os.getloadavg()[0]:.2f}")
    print("| slope | limit | objective | single [s] | single ok | auto [s] | auto ok | solves | strategy |")
    print("|---|---|---|---|---|---|---|---|---|")
    for deg, rate, objective in HARD:
        row = []
        for strategy in ("single", "auto"):
            opts = GaitOptions(objective=objective, swing_rate_limit=math.radians(rate), strategy=strategy)
            optimize_gait(w, math.radians(deg), opts)  # build
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                sol = optimize_gait(w, math.radians(deg), opts)
                times.append(time.perf_counter() - t0)
            row.append((statistics.median(times), sol))
        (t_s, s_s), (t_a, s_a) = row
        print(f"| {deg} deg | {rate} deg/s | {objective} | {t_s:.2f} | {s_s.success} | {t_a:.2f} | {s_a.success} | "
              f"{len(s_a.attempts)} | {s_a.strategy} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline-rev", default="3517801", help="git revision of the baseline (before issue 15)")
    args = ap.parse_args()
    easy_case(args.repeat, args.baseline_rev)
    hard_cases(max(1, args.repeat // 2) if args.repeat > 2 else args.repeat)


if __name__ == "__main__":
    main()
