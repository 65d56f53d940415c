"""``python -m experiments cache warm|info|clear``: the compiled-function cache (walker.compiled).

``warm CONFIG ...`` runs each config once in a temporary directory with
SPACETIME_GAIT_COMPILE_NLP=1, so that every NLP the run builds is compiled to C and
cached (tens of seconds to a few minutes per problem, once per CasADi version and
platform), along with the small flows (which compile on first use anyway). A
stability NLP is the exception: it is too large to compile whole, so its parts are
compiled instead: the sensitivity rows of one interval with their Jacobian and
Hessian (walker.stability.interval_sensitivity_functions, also compiled on first use),
and its other rows with theirs (walker.spacetime._rest_functions, about a minute). Later
runs load them in milliseconds instead of building them (0.7-1.1 s each) and solve
faster. A config is run as ``run`` runs it (a sweep config: its base run, not the
sweep).
Removing the cache only costs time.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from experiments.config import load


def add_parser(sub) -> None:
    c = sub.add_parser("cache", help="compile the NLPs of configs ahead of time (warm), list or clear the cache",
                       description=__doc__.split("\n\n", 1)[1])
    csub = c.add_subparsers(dest="cache_command", required=True, metavar="ACTION")
    w = csub.add_parser("warm", help="run configs once with NLP compilation on (default configs/uphill.yaml)")
    w.add_argument("configs", nargs="*", default=["configs/uphill.yaml"], metavar="CONFIG")
    w.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key, as for run (the NLP's size, for example)")
    csub.add_parser("info", help="list the cache's entries")
    csub.add_parser("clear", help="remove every entry")


def cmd_cache(args) -> int:
    from walker import compiled

    if args.cache_command == "info":
        rows = compiled.entries()
        print(f"{compiled.cache_dir()}: {len(rows)} entries"
              + ("" if compiled.enabled() else " (compiling is off or no C compiler was found)"))
        for row in rows:
            print(f"  {Path(str(row['file'])).name:52s} {int(row['bytes']) / 2**20:7.2f} MiB  "
                  f"built in {row.get('built_s', '?')} s  casadi {row.get('casadi', '?')}")
        return 0
    if args.cache_command == "clear":
        print(f"removed {compiled.clear()} files from {compiled.cache_dir()}")
        return 0
    if not compiled.enabled():
        print(f"no C compiler found (set CC) or {compiled.COMPILE_ENV}=0: nothing to compile; runs use the "
              "interpreted functions")
        return 0
    cfgs = [load(path, args.overrides) for path in args.configs]  # every config checked before any compiles
    from experiments import pipeline
    from walker.spacetime import COMPILE_NLP_ENV

    before = {str(e["file"]) for e in compiled.entries()}
    os.environ[COMPILE_NLP_ENV] = "1"
    try:
        for path, cfg in zip(args.configs, cfgs):
            print(f"warming {path} (each missing NLP is compiled once; this takes a while) ...", flush=True)
            with tempfile.TemporaryDirectory(prefix="warm-") as tmp:
                metrics = pipeline.run(cfg, Path(tmp) / "run", progress=False, argv=["cache", "warm", path])
            status = metrics.get("run/status")
            note = "" if status == "ok" else " (what it compiled before that is cached all the same)"
            print(f"  {path}: run {status} in {metrics.get('run/wall_time_s', 0.0):.1f} s{note}")
    finally:
        os.environ.pop(COMPILE_NLP_ENV, None)
    new = [e for e in compiled.entries() if str(e["file"]) not in before]
    print(f"{len(new)} new cache entries in {compiled.cache_dir()}")
    for e in new:
        print(f"  {Path(str(e['file'])).name} ({e.get('built_s', '?')} s)")
    return 0

