"""Speed of the sweep backends (issue 7): a 32-point passive sweep, serial against
a 2-worker local pool and a 2-worker Dask LocalCluster.

    python -m benchmarks.bench_sweeps [--repeat N] [--workers W]

Every point is its own job (no chains: 4 walkers x 8 slopes, cold limit-cycle
search at each), so the backends do the same work. Prints the median wall time over
N repeats (default 3) of ``run_sweep`` without output files, the speed-up over
serial, and the overhead per point: (wall x workers - sum of the points' own
compute times) / points, i.e. the time per point that a worker spends on anything
but computing it (pool or cluster start, pickling, scheduling, record files, idle
tails).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from experiments import sweeps
from experiments.config import from_dict

SWEEP = {
    "name": "bench_sweep32",
    "passive": {"simulate_steps": 0},
    "optimizer": {"enabled": False},
    "sweep": {
        "grid": True,
        "axes": [
            {"key": "walker.mass_ratio", "values": [0.3, 0.5, 1.0, 2.0]},
            {"key": "slope_deg", "values": [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]},
        ],
    },
}


def measure(backend: str, workers: int, repeat: int) -> tuple[float, float, list]:
    """(median wall [s], median overhead per point [s], the last table)."""
    cfg = from_dict(SWEEP)
    walls, overheads, table = [], [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            res = sweeps.run_sweep(cfg, Path(tmp) / "sweep", backend=backend, workers=workers, write_outputs=False)
        assert res.complete and res.computed == 32, (backend, res.errors)
        compute = sum(r["wall_time_s"] for r in res.table)
        n_workers = 1 if backend == "serial" else workers
        walls.append(res.wall_time_s)
        overheads.append((res.wall_time_s * n_workers - compute) / res.points)
        table = res.table
    return statistics.median(walls), statistics.median(overheads), table


def _burn(n: int = 3_000_000) -> int:
    x = 0
    for i in range(n):
        x += i
    return x


def hardware_ceiling(workers: int) -> float:
    """Speed-up of pure-Python busy loops in a process pool over the same loops run
    serially: what the machine itself gives (shared or hyperthreaded vCPUs give < 2)."""
    import concurrent.futures as cf
    import time

    t0 = time.perf_counter()
    for _ in range(2 * workers):
        _burn()
    serial = time.perf_counter() - t0
    with cf.ProcessPoolExecutor(workers) as pool:
        list(pool.map(_burn, [10] * workers))  # start the workers first
        t0 = time.perf_counter()
        list(pool.map(_burn, [3_000_000] * (2 * workers)))
        parallel = time.perf_counter() - t0
    return serial / parallel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    backends = ["serial", "local"]
    try:
        import dask.distributed  # noqa: F401

        backends.append("dask")
    except ImportError:
        print("dask.distributed not installed: pip install -e .[distributed]")
    rows, tables = [], {}
    for b in backends:
        wall, over, tables[b] = measure(b, args.workers, args.repeat)
        rows.append((b, 1 if b == "serial" else args.workers, wall, over))
    serial = rows[0][2]
    print(f"32-point passive sweep, median of {args.repeat} (no output files)")
    print(f"{'backend':<8} {'workers':>7} {'wall [s]':>9} {'speed-up':>9} {'overhead/point [ms]':>20}")
    for b, w, wall, over in rows:
        print(f"{b:<8} {w:>7} {wall:>9.2f} {serial / wall:>8.2f}x {over * 1e3:>20.1f}")
    print(f"machine ceiling: busy loops in {args.workers} processes run {hardware_ceiling(args.workers):.2f}x "
          "faster than serially")
    for b in backends[1:]:
        diffs = sweeps.equal_ignoring_timings(tables["serial"], tables[b])
        print(f"{b} vs serial: {'identical metrics' if not diffs else f'{len(diffs)} differences, e.g. {diffs[0]}'}")


if __name__ == "__main__":
    main()
