"""What outputs.video adds to a CLI run (issue 17, deliverable 2).

    python -m benchmarks.bench_video [--repeat 3] [--config configs/uphill.yaml] [--set KEY=VALUE ...]

Runs ``python -m experiments run CONFIG --out <tmp>`` as a whole process, with
``--set outputs.video=false`` and ``--set outputs.video=true`` alternately (so that
load drifts hit both), ``--repeat`` times each, and prints the median wall time of
each, their difference (what the video adds), the video's own video/render_time_s
and video/frames from metrics.json, and the 1-minute load average before each run.
The run's exit status is not checked (a config may fail by design); a missing
metrics.json is an error. BLAS is limited to one thread (the shared 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _one(config: str, video: bool, extra: list[str], root: Path, k: int) -> dict[str, float]:
    out = root / f"{'video' if video else 'plain'}_{k}"
    cmd = [sys.executable, "-m", "experiments", "run", config, "--out", str(out), "-q",
           "--set", f"outputs.video={'true' if video else 'false'}"]
    for item in extra:
        cmd += ["--set", item]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(REPO))
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, check=False)
    wall = time.perf_counter() - t0
    found = [p for p in (out, out.with_name(out.name + ".failed")) if (p / "metrics.json").exists()]
    if not found:
        raise SystemExit(f"no metrics.json from {' '.join(cmd)}")
    m = json.loads((found[0] / "metrics.json").read_text())
    return {"wall_s": wall, "load": load, "render_s": float(m.get("video/render_time_s", float("nan"))),
            "frames": float(m.get("video/frames", 0)), "status": m.get("video/status", "-")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--config", default="configs/uphill.yaml")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    rows: dict[bool, list[dict]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for video in (False, True):
                r = _one(args.config, video, args.set, Path(tmp), k)
                rows[video].append(r)
                print(f"run {k} video={'on ' if video else 'off'}: {r['wall_s']:.2f} s (load {r['load']:.2f})"
                      + (f", render {r['render_s']:.2f} s, {r['frames']:.0f} frames, {r['status']}" if video else ""),
                      flush=True)
    off = statistics.median(r["wall_s"] for r in rows[False])
    on = statistics.median(r["wall_s"] for r in rows[True])
    loads = [r["load"] for rs in rows.values() for r in rs]
    print(f"{args.config}: median wall time video off {off:.2f} s, on {on:.2f} s: the video adds {on - off:+.2f} s "
          f"(median render time {statistics.median(r['render_s'] for r in rows[True]):.2f} s, "
          f"{rows[True][0]['frames']:.0f} frames; load {min(loads):.2f}-{max(loads):.2f}, {os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
