"""Compiled against interpreted CasADi functions (issue 16, deliverable 2).

    python -m benchmarks.bench_compiled [--repeat 7] [--intervals 40] [--seed paper_large]
                                        [--baseline-rev REV] [--warm]

Each row runs in a child process, so that nothing is shared but the disk cache:

- ``interpreted``: SPACETIME_GAIT_COMPILE=0, every function interpreted by CasADi
  (the path of a machine without a C compiler, and this project before issue 16);
  it is the same-run baseline.
- ``compiled``: the cache's compiled functions. The NLP entry must exist
  (``python -m experiments cache warm``, or ``--warm`` here, which compiles it first:
  minutes); the flows compile on first use.

- with ``--baseline-rev REV``: the same two rows for a git worktree of REV, run
  in the same session (its compiled row needs REV's NLP entry: ``--warm`` compiles
  it in both trees).

Tasks (medians of --repeat calls after one untimed call, which also builds):
the NLP build of a new process (``GaitSolution.build_time`` of the first call), the
default solve (``optimize_gait(WalkerParams(), 3 deg, GaitOptions(seed=...))``:
Hermite-Simpson, eq. 13, N = 40, the seed of ``--seed``: the issue's task is the
paper's large seed, the default GaitOptions seed is "passive"; ``solve_time`` is
IPOPT's calls only), the same with
``validate`` (the forward check), and ``find_limit_cycle`` at 3 deg. For the solve,
IPOPT's iterations, time per iteration and the share of its time spent in function
evaluations (t_wall_nlp_* of the solver's stats) against the rest (MUMPS and IPOPT's
own algebra) are printed for the last call of each stage's solver. The 1-min load
average is printed beside each row.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path

from benchmarks.baseline import REPO, revision_tree

_CHILD = r"""
import json, math, statistics, sys, time
repeat, intervals, seed = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
t_import = time.perf_counter()
import walker.spacetime as st
from walker import WalkerParams, find_limit_cycle
from walker.spacetime import GaitOptions, optimize_gait, validate
t_import = time.perf_counter() - t_import
w, slope, opts = WalkerParams(), math.radians(3.0), GaitOptions(intervals=intervals, seed=seed)
calls = []  # (iterations, IPOPT wall time, of which function evaluations) of every IPOPT call
_call = st._call


def counted(*args, **kwargs):
    out = _call(*args, **kwargs)
    stats, seconds = out[1], out[2]
    calls.append((stats["iter_count"], seconds, sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_"))))
    return out


st._call = counted
find_limit_cycle(w, slope)  # the flows (compiled on first use where that applies)
sol = optimize_gait(w, slope, opts)
build = sol.build_time
solve, total, check, lc = [], [], [], []
calls.clear()
for _ in range(repeat):
    t0 = time.perf_counter()
    sol = optimize_gait(w, slope, opts)
    total.append(time.perf_counter() - t0)
    solve.append(sol.solve_time)
    t0 = time.perf_counter()
    v = validate(sol)
    check.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    find_limit_cycle(w, slope)
    lc.append(time.perf_counter() - t0)
stats = [{"iter": i, "t": t, "f": f} for i, t, f in calls]
prob = next(iter(st._PROBLEMS.values()))
print(json.dumps({"build": build, "solve": statistics.median(solve), "total": statistics.median(total),
                  "check": statistics.median(check), "lc": statistics.median(lc), "stats": stats,
                  "compiled_nlp": isinstance(prob.nlp, str), "success": sol.success, "valid": v.ok,
                  "x": sol.x.ravel().tolist(), "import": t_import}))
"""


def _child(root: Path, compiled: bool, repeat: int, intervals: int, seed: str) -> dict:
    env = {**os.environ, "SPACETIME_GAIT_COMPILE": "1" if compiled else "0", "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, "-c", _CHILD, str(repeat), str(intervals), seed], env=env,
                         capture_output=True, text=True, check=True, cwd=root)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _warm(root: Path, intervals: int) -> None:
    # The problem's structure (eq. 13, Hermite-Simpson, N) is what keys the NLP: the
    # uphill config with eq. 13 and no replays builds exactly that one (and without
    # its replays, without its expected open-loop fall, which would fail the run).
    subprocess.run([sys.executable, "-m", "experiments", "cache", "warm", "configs/uphill.yaml",
                    "--set", f"optimizer.intervals={intervals}", "--set", "optimizer.objective=effort",
                    "--set", "mujoco.modes=[]", "--set", "expect={}"], check=True, cwd=root,
                   env={**os.environ, "PYTHONPATH": str(root)})


def _rows(root: Path, prefix: str, args: argparse.Namespace) -> dict:
    rows = {}
    for label, on in (("interpreted", False), ("compiled", True)):
        load = os.getloadavg()[0]
        rows[prefix + label] = (_child(root, on, args.repeat, args.intervals, args.seed), load)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--intervals", type=int, default=40)
    ap.add_argument("--seed", default="paper_large", help="GaitOptions.seed of the solve (default paper_large)")
    ap.add_argument("--baseline-rev", default=None, help="also measure this git revision, in the same run")
    ap.add_argument("--warm", action="store_true", help="compile the default problem's NLP first (minutes)")
    args = ap.parse_args()
    with contextlib.ExitStack() as stack:
        trees = [(REPO, "")]
        if args.baseline_rev:
            trees.append((stack.enter_context(revision_tree(args.baseline_rev)), f"{args.baseline_rev[:7]} "))
        if args.warm:
            for root, _ in trees:
                _warm(root, args.intervals)
        rows = {}
        for root, prefix in trees:
            rows.update(_rows(root, prefix, args))
    print(f"N = {args.intervals}, seed {args.seed}, medians of {args.repeat} calls, one child process per row")
    width = max(len(k) for k in rows) + 1
    print(f"{'':{width}s} {'load':>5s} {'build':>8s} {'solve':>8s} {'+check':>8s} {'check':>8s} {'flc':>8s} "
          f"{'iters':>6s} {'ms/iter':>8s} {'f share':>8s}")
    for label, (r, load) in rows.items():
        it = sum(s["iter"] for s in r["stats"]) / args.repeat
        t = sum(s["t"] for s in r["stats"])
        f = sum(s["f"] for s in r["stats"])
        note = "" if label.endswith("interpreted") or r["compiled_nlp"] else "  (NLP not in the cache: run with --warm)"
        print(f"{label:{width}s} {load:5.2f} {r['build'] * 1e3:6.1f}ms {r['solve'] * 1e3:6.1f}ms "
              f"{(r['solve'] + r['check']) * 1e3:6.1f}ms {r['check'] * 1e3:6.1f}ms {r['lc'] * 1e3:6.1f}ms "
              f"{it:6.0f} {t / args.repeat / max(it, 1) * 1e3:8.2f} {f / max(t, 1e-12):8.0%}{note}")
    a, b = rows["interpreted"][0], rows["compiled"][0]
    diff = max(abs(x - y) for x, y in zip(a["x"], b["x"]))
    print(f"largest state difference between the rows: {diff:.1e}; both valid: {a['valid'] and b['valid']}")


if __name__ == "__main__":
    main()
