"""Sweeps at scale: resumable parameter studies on a local pool or a Dask cluster.

``python -m experiments sweep CONFIG [--backend serial|local|dask]`` runs the
config's ``sweep`` section point by point (DESIGN.md: walker conventions, metric
names). Unlike ``run``, which computes an in-process sweep inside one run
directory, this module treats every point as an independent job:

* **A point** is a resolved config (the base config with the swept keys set). Its
  record is a pure function of that config and of its warm start: the swept
  values, a status (``ok``; ``failed``: no gait, a solver failure, data; ``error``:
  an exception, with its text), every metric, the wall time, the config hash and a
  seed derived from it (``int(hash[:8], 16)``; the global NumPy and ``random``
  generators are seeded with it, so a point gives the same record anywhere).
* **A chain** is the points that differ only in ``sweep.chain`` (e.g. the slopes
  of one walker), run in order inside one job; each point's passive gait is
  warm-started from the previous successful point of the chain with
  ``find_limit_cycle(guess=...)`` and falls back to the cold search. With
  ``sweep.period_doubling_deg`` a chain also locates the slope where its long
  gait period-doubles (scan, then bisection: ``period_doubling_slope``).
  Chains run in parallel: ``serial`` (in process), ``local`` (a
  ``concurrent.futures.ProcessPoolExecutor``) or ``dask`` (``dask.distributed``,
  an existing scheduler or a ``LocalCluster``). No scheduling is done here.
* **Resume.** Each record is written, as soon as its point finishes, to
  ``points/<index>-<hash>.json`` (temporary file, rename: never torn; not
  fsynced: a record an OS crash empties does not decode and is recomputed) by the
  process that computed it, or by the driver when the chain of a remote Dask
  worker returns.
  The warm start is part of the record (the post-impact state and step time as
  exact JSON floats), so a chain cut short resumes from its last finished point
  and gives bit-for-bit the records of an uninterrupted run. Running the same
  command again computes only the missing points and those with status
  ``failed`` or ``error``. The optimizer's warm start (primal point and IPOPT
  multipliers, ``opt_warm``) is in the record too, so the optimizer's chain
  resumes exactly as well.
* **Interrupts** (experiments.interrupts). Ctrl-C or SIGTERM stops the driver
  within a fraction of a second: queued chains are cancelled and the pool's
  processes terminated (``backends.terminate``); the workers ignore SIGINT and die with
  the driver (``interrupts.worker_init``). A point is stored only when it
  finished without an interrupt, so points in flight are recomputed on resume.

The sweep directory (default ``runs/<name>/sweep-<config hash[:12]>``, so that the
same command finds it again) holds ``config.yaml``, ``provenance.json``,
``points/``, ``chains/`` and, rewritten atomically after every invocation,
``sweep.csv`` (and ``sweep.parquet`` when pyarrow is importable), ``recording.rrd``,
``maps/*.png`` (two-dimensional sweeps) and ``summary.json``.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import random
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from experiments import backends, baseline, feasibility, interrupts
from experiments.config import ExperimentConfig, SweepSection, dump_yaml
from experiments.metrics import (
    _clean,
    multiplier_gap_metrics,
    passive_metrics,
    sweep_solution_metrics,
    validation_metrics,
)
from experiments.options import optimizer_options, params_of
from experiments.outcome import Metrics
from experiments.rundir import provenance
from experiments.scheduler import check_scheduler
from walker import NoLimitCycleError, find_limit_cycle
from walker.gait import find_gait, slope_predictor
from walker.limit_cycle import LimitCycle, _flip_margin, period_doubling_slope

BACKENDS = ("serial", "local", "dask")
PD_TOL = 1e-6  # [rad] the period-doubling slope is within PD_TOL / 2 (2.9e-5 deg) of the flip
# Brent's method ("secant") needs about 4 gait solves for a 0.5 deg bracket where
# bisection ("bisect", the method before issue 16) needs 14; both are within PD_TOL / 2
# of a sign change of the flip margin, so they differ by less than PD_TOL.
PD_METHOD = "secant"
PD_PREDICTOR = True  # the scan's Newton guesses extrapolated from the last two gaits
PD_SKIP_KNOWN_START = True  # the scan does not solve again the chain point it starts from
Record = dict[str, Any]


# ----------------------------------------------------------------------------- jobs


@dataclass(frozen=True)
class SweepResult:
    """A sweep's points as the run reports them (experiments.pipeline): the swept keys,
    their values, each point's metrics and the summary."""

    keys: tuple[str, ...]
    values: np.ndarray  # (n, n_axes) swept values in config units
    metrics: tuple[Metrics, ...]  # per point, names without the sweep/<k>/ prefix
    summary: Metrics  # points, failed_points, period_doubling_slope_deg (slope sweeps)



@dataclass(frozen=True)
class Point:
    """One sweep point: its position, swept values (config units) and resolved config."""

    index: int
    chain: int
    values: tuple[float, ...]
    config: ExperimentConfig
    config_hash: str

    @property
    def seed(self) -> int:
        return int(self.config_hash[:8], 16)

    @property
    def name(self) -> str:
        """File stem of its record."""
        return f"{self.index:05d}-{self.config_hash[:12]}"


@dataclass(frozen=True)
class ChainJob:
    """Points run in order inside one job, with the records already finished.

    ``period_doubling``: (lo, hi, step) [rad] of the period-doubling search, or None.
    ``store``: the sweep directory, where records are written as points finish
    (None: the driver writes them when the job returns, e.g. remote Dask workers).
    ``driver_pid``: the sweep driver's pid; a worker process running the job sets
    itself up to ignore SIGINT and die with it (None: no set-up).
    """

    index: int
    key: str
    keys: tuple[str, ...]
    stages: tuple[str, ...]
    points: tuple[Point, ...]
    done: tuple[Record, ...]
    period_doubling: tuple[float, float, float] | None
    store: str | None
    driver_pid: int | None = None


def _atomic_write(path: Path, text: str, durable: bool = True) -> None:
    """Write through a temporary file and a rename: a reader never sees a torn file.
    ``durable``: fsync before the rename (survives an OS crash; about 4 ms here)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        if durable:
            fh.flush()
            os.fsync(fh.fileno())
    os.replace(tmp, path)


def _persist(store: str | Path, record: Record) -> None:
    """A finished record, atomically. Not fsynced: the stability atlas's 1600 records
    cost 6 s of worker time with fsync, and a record that an OS crash loses or leaves
    empty does not decode, so load_records drops it and the point is computed again
    (an interrupt or a killed worker cannot tear it: the rename is atomic)."""
    folder = Path(store) / ("points" if record["kind"] == "point" else "chains")
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(folder / f"{record['name']}.json", json.dumps(record, sort_keys=True) + "\n", durable=False)


def _passive(point: Point, warm: dict | None) -> tuple[str, str, dict, dict | None]:
    """Status, reason, metrics and warm start of the passive stage at one point."""
    cfg = point.config
    params = params_of(cfg)
    slope = cfg.slope_rad
    m: dict[str, Any] = {}
    cycle = None
    if warm is not None and slope > 0:
        try:
            cycle = find_limit_cycle(params, slope, guess=np.asarray(warm["state"], float),
                                     step_period_guess=float(warm["step_period"]))
        except (NoLimitCycleError, RuntimeError):
            cycle = None
        except Exception as err:  # a bug below walker's API; the cold search still decides the point
            m["passive/warm_start_error"] = f"{type(err).__name__}: {err}"
            cycle = None
        if cycle is not None and cycle.gait != cfg.passive.gait:
            cycle = None
        m["passive/warm_started"] = cycle is not None
    try:
        cycle = cycle or find_limit_cycle(params, slope, gait=cfg.passive.gait)
    except NoLimitCycleError as err:
        m.update({"passive/exists": False, "passive/status": "failed", "passive/reason": str(err)})
        return "failed", str(err), m, None
    m.update(passive_metrics(cycle))
    m.update({"passive/exists": True, "passive/status": "ok", "passive/gait": cycle.gait})
    return "ok", "", m, {"state": [float(v) for v in cycle.state], "step_period": float(cycle.step_period)}


def compute_point(point: Point, stages: tuple[str, ...], warm: dict | None = None, opt_warm=None) -> tuple[Record, Any]:
    """The record of one point (and the optimized gait, for the next point's warm
    start). Never raises: an exception becomes status ``error`` with its text."""
    t0 = time.perf_counter()
    random.seed(point.seed)
    np.random.seed(point.seed)
    status, reason, metrics, warm_out, sol = "ok", "", {}, None, None
    try:
        if "passive" in stages:
            status, reason, m, warm_out = _passive(point, warm)
            metrics.update(m)
        if "optimizer" in stages:
            from walker import spacetime as st

            cfg, params = point.config, params_of(point.config)
            opts = optimizer_options(cfg)
            if opt_warm is not None:
                sol = st.optimize_gait(params, cfg.slope_rad, opts, initial=opt_warm)
            if sol is None or not sol.success:
                sol = st.optimize_gait(params, cfg.slope_rad, opts)
            metrics.update(sweep_solution_metrics(cfg, sol, "opt"))
            if not sol.success and status == "ok":
                status, reason = "failed", f"optimizer: {sol.status}: {sol.reason}"
            if "validation" in stages and sol.success:
                val = st.validate(sol, multipliers=cfg.validation.multipliers)
                metrics.update(validation_metrics(val))
                metrics.update(multiplier_gap_metrics(sol, val.max_multiplier))
                if not val.ok and status == "ok":
                    status, reason = "failed", f"validation: {val.reason}"
    except Exception as err:  # a point that raises is data; the sweep goes on
        interrupts.check()  # ... but an interrupt that CasADi turned into an error is not
        status = "error"
        reason = f"{type(err).__name__}: {err}"
        metrics["error/traceback"] = traceback.format_exc(limit=6)
    interrupts.check()  # an interrupted point is never stored, even if a library swallowed the signal
    opt_out = sol if sol is not None and sol.success else opt_warm
    record = {
        "kind": "point", "name": point.name, "index": point.index, "chain": point.chain,
        "values": list(point.values), "status": status, "reason": reason,
        "metrics": {k: _clean(v) for k, v in metrics.items()},
        "wall_time_s": time.perf_counter() - t0, "seed": point.seed, "config_hash": point.config_hash,
        "warm": warm_out,
    }
    if "optimizer" in stages:
        record["opt_warm"] = _opt_warm_record(opt_out)
    return record, opt_out


@dataclass(frozen=True)
class StoredWarmStart:
    """The part of a GaitSolution that ``optimize_gait(initial=...)`` reads, rebuilt
    from a record: ``intervals``, ``options.transcription`` and ``warm`` (``x``,
    ``lam_x``, ``lam_g``: 1-D arrays of the NLP's variables and constraints)."""

    intervals: int
    options: Any  # walker.spacetime.GaitOptions (only .transcription is read)
    warm: dict[str, np.ndarray]


def _opt_warm_record(sol) -> dict | None:
    """The optimizer warm start handed to the next point, as exact JSON floats."""
    if sol is None:
        return None
    return {"intervals": int(sol.intervals), "transcription": str(sol.options.transcription),
            "warm": {k: [float(v) for v in np.asarray(a).ravel()] for k, a in sol.warm.items()}}


def _opt_warm_of(rec: Record, point: Point, current):
    """The optimizer warm start after a stored point (the chain's ``current`` one
    if the record holds none)."""
    stored = rec.get("opt_warm")
    if stored is None:
        return current
    opts = dataclasses.replace(optimizer_options(point.config), transcription=stored["transcription"])
    return StoredWarmStart(stored["intervals"], opts, {k: np.array(v, dtype=float) for k, v in stored["warm"].items()})


def _flip_margin_of(metrics: dict) -> float:
    """min over real multipliers of (lambda + 1), from a point record's metrics."""
    real = [metrics[f"passive/multiplier_{i}_re"] for i in range(4)
            if abs(metrics[f"passive/multiplier_{i}_im"]) < 1e-9]
    return min(real) + 1.0 if real else math.inf


def _period_doubling(point: Point, lo: float, hi: float, step: float, known: list[Record]) -> tuple[float, str]:
    """Slope [rad] in [lo, hi] where the long gait's multiplier passes -1 (NaN and
    why if not found). The chain's own long-gait points (``known``, by slope)
    bracket the flip where they can; between the bracket's ends the gait is
    continued in ``step`` and the flip is then located (``period_doubling_slope``).
    Everything comes from the records, so a resumed chain gives the same slope."""
    params = params_of(point.config)
    pts = sorted((r["config_slope"], _flip_margin_of(r["metrics"]), r["warm"]) for r in known
                 if lo <= r["config_slope"] <= hi and r["metrics"].get("passive/gait") == "long")
    first_flip = next((k for k, (_, margin, _) in enumerate(pts) if margin <= 0), None)
    start, warm, stop = lo, None, hi
    if first_flip is None and pts:
        start, _, warm = pts[-1]
    elif first_flip is not None:
        stop = pts[first_flip][0]
        if first_flip > 0:
            start, _, warm = pts[first_flip - 1]
    slopes = [*np.arange(start, stop, step), stop]

    def solve(s: float, prev, prev2):
        """The long gait at slope s: extrapolated from prev2 and prev, else continued from
        prev (or the start's record), else the cold search; None if none is found."""
        lc = None
        guess = prev if prev is not None else (np.asarray(warm["state"]) if warm else None)
        if prev2 is not None and PD_PREDICTOR:
            # The two previous gaits extrapolated in slope: fewer Newton iterations than from
            # prev alone (the fallback: a point that fails here is retried exactly as before).
            try:
                lc = LimitCycle.of(find_gait(params, s, 1, guess=slope_predictor(prev2, prev, s)))
                lc = lc if lc.gait == "long" else None
            except (NoLimitCycleError, RuntimeError, ValueError):
                lc = None
        if guess is not None and lc is None:
            try:
                lc = find_limit_cycle(params, s, guess=guess, step_period_guess=None if prev else warm["step_period"])
                lc = lc if lc.gait == "long" else None
            except (NoLimitCycleError, RuntimeError, ValueError):
                lc = None
        if lc is None:
            with contextlib.suppress(NoLimitCycleError):
                lc = find_limit_cycle(params, s)
        return lc

    # The scan's first slope is a point of the chain when warm is set: its record holds
    # the gait's flip margin (> 0) and state, so it is solved again only if the flip
    # comes at the next slope, where the secant starts from it.
    skip_start = warm is not None and PD_SKIP_KNOWN_START
    prev = prev2 = None
    for k, s in enumerate(slopes):
        if k == 0 and skip_start:
            continue
        lc = solve(s, prev, prev2)
        started = prev is not None or (skip_start and k > 0)
        if lc is None:
            where = f"{math.degrees(s):.4g} deg"
            if not started:
                return math.nan, f"no long-period gait at {where}, the start of the scan"
            return math.nan, f"long-period gait lost at {where} without a period doubling"
        if _flip_margin(lc) <= 0:
            if not started:
                return math.nan, f"already period-doubled at {math.degrees(s):.4g} deg, the start of the scan"
            if prev is None:  # the flip is at the slope after the start: the start's gait, from its record
                prev = solve(slopes[0], None, None)
                if prev is None or _flip_margin(prev) <= 0:
                    return math.nan, f"the gait of the record at {math.degrees(slopes[0]):.4g} deg was not found again"
            try:
                return period_doubling_slope(params, prev.slope, s, prev, tol=PD_TOL, method=PD_METHOD, end=lc), ""
            except (NoLimitCycleError, RuntimeError, ValueError) as err:
                return math.nan, f"locating the flip failed: {err}"
        prev2, prev = prev, lc
    return math.nan, f"no period doubling up to {math.degrees(hi):.4g} deg"


def run_chain(job: ChainJob, on_record: Callable[[Record], None] | None = None) -> list[Record]:
    """Records of the chain's unfinished points (in order) and of its chain-level
    results. The unit of work of every backend.

    BLAS is held to one thread: the walker's linear algebra is on 4x4 matrices,
    where OpenBLAS's threads only spin (measured: 60% more CPU time, no speed-up),
    and with one process per core they steal the other workers' core.
    """
    if job.driver_pid is not None and os.getpid() != job.driver_pid:
        interrupts.worker_init(job.driver_pid)  # Dask workers (the local pool does it in its initializer)
    with threadpool_limits(limits=1):
        return _run_chain(job, on_record)


def _run_chain(job: ChainJob, on_record: Callable[[Record], None] | None) -> list[Record]:
    done = {r["name"]: r for r in job.done}
    out: list[Record] = []
    warm, opt_warm = None, None
    for point in job.points:
        rec = done.get(point.name)
        if rec is None or rec["status"] != "ok":
            rec, opt_warm = compute_point(point, job.stages, warm, opt_warm)
            if job.store is not None:
                _persist(job.store, rec)
            out.append(rec)
            if on_record is not None:
                on_record(rec)
        else:
            opt_warm = _opt_warm_of(rec, point, opt_warm)
        warm = rec["warm"] or warm  # a failed point keeps the previous warm start
    if job.period_doubling is not None and (job.key not in done or done[job.key]["status"] != "ok"):
        t0 = time.perf_counter()
        try:
            by_name = {**done, **{r["name"]: r for r in out}}
            known = [{**by_name[p.name], "config_slope": p.config.slope_rad} for p in job.points
                     if by_name.get(p.name, {}).get("status") == "ok"]
            pd, why = _period_doubling(job.points[0], *job.period_doubling, known)
            metrics = {"passive/period_doubling_slope_deg": _clean(math.degrees(pd))}
            if why:
                metrics["passive/period_doubling_reason"] = why
            status, reason = "ok", ""
        except Exception as err:
            interrupts.check()
            metrics, status, reason = {}, "error", f"{type(err).__name__}: {err}"
        interrupts.check()
        rec = {"kind": "chain", "name": job.key, "chain": job.index, "status": status, "reason": reason,
               "metrics": metrics, "wall_time_s": time.perf_counter() - t0}
        if job.store is not None:
            _persist(job.store, rec)
        out.append(rec)
        if on_record is not None:
            on_record(rec)
    return out


# ----------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class Plan:
    config: ExperimentConfig
    keys: tuple[str, ...]
    points: tuple[Point, ...]
    chains: tuple[tuple[Point, ...], ...]
    chain_keys: tuple[str, ...]

    @property
    def period_doubling(self) -> tuple[float, float, float] | None:
        sw = self.config.sweep
        if sw.period_doubling_deg is None:
            return None
        lo, hi = sw.period_doubling_deg
        return math.radians(lo), math.radians(hi), math.radians(sw.period_doubling_step_deg)


def plan(cfg: ExperimentConfig) -> Plan:
    """Every point (resolved and hashed) and their grouping into chains."""
    if not cfg.sweep.enabled:
        raise ValueError(f"{cfg.name}: the config has no sweep section (sweep.axes is empty)")
    keys = tuple(a.key for a in cfg.sweep.axes)
    rows = cfg.sweep.rows()
    base = dataclasses.replace(cfg, sweep=SweepSection())
    configs = [cfg.sweep.by_slope.apply(_with_values(base, keys, row)) for row in rows]  # config._check_by_slope
    chain_of: dict[tuple, int] = {}
    raw = []
    for i, (row, pc) in enumerate(zip(rows, configs)):
        group = tuple(v for k, v in zip(keys, row) if k != cfg.sweep.chain) if cfg.sweep.chain else (i,)
        c = chain_of.setdefault(group, len(chain_of))
        raw.append(Point(i, c, tuple(float(v) for v in row), pc, pc.config_hash()))
    chains = tuple(tuple(p for p in raw if p.chain == c) for c in range(len(chain_of)))
    extra = json.dumps(cfg.sweep.period_doubling_deg) + str(cfg.sweep.period_doubling_step_deg)
    chain_keys = tuple(
        f"chain{c:04d}-" + hashlib.sha256(("".join(p.config_hash for p in ch) + extra).encode()).hexdigest()[:12]
        for c, ch in enumerate(chains)
    )
    return Plan(cfg, keys, tuple(raw), chains, chain_keys)


def _with_values(cfg: ExperimentConfig, keys: tuple[str, ...], row: tuple[float, ...]) -> ExperimentConfig:
    """The config with each dotted key set. Every sweep value was validated when the
    config was loaded (config._check_semantics), so this only rebuilds the frozen
    tree (config.with_value would re-validate the whole config: 40 ms a point)."""

    def put(node, parts, value):
        if len(parts) == 1:
            old = getattr(node, parts[0])
            value = int(value) if isinstance(old, int) and float(value).is_integer() else float(value)
            return dataclasses.replace(node, **{parts[0]: value})
        return dataclasses.replace(node, **{parts[0]: put(getattr(node, parts[0]), parts[1:], value)})

    for key, v in zip(keys, row):
        cfg = put(cfg, key.split("."), v)
    return cfg


def default_sweep_dir(cfg: ExperimentConfig, root: str | Path = "runs") -> Path:
    """runs/<name>/sweep-<config hash[:12]>: the same command finds the same directory."""
    return Path(root) / cfg.name / f"sweep-{cfg.config_hash()[:12]}"


def load_records(out: Path) -> dict[str, Record]:
    """Finished records in a sweep directory, by name (points and chains)."""
    records = {}
    for sub in ("points", "chains"):
        for f in sorted((out / sub).glob("*.json")) if (out / sub).is_dir() else []:
            with contextlib.suppress(json.JSONDecodeError, OSError):  # never torn, but be tolerant
                rec = json.loads(f.read_text())
                records[rec["name"]] = rec
    return records


# ----------------------------------------------------------------------------- backends


@dataclass
class SweepOutcome:
    """What one invocation did. ``computed``: point records computed now."""

    out_dir: Path
    points: int
    computed: int
    reused: int
    failed: int
    missing: int
    wall_time_s: float
    table: list[dict]
    errors: list[str]

    @property
    def complete(self) -> bool:
        return self.missing == 0


# ----------------------------------------------------------------------------- driver


def run_sweep(cfg: ExperimentConfig, out_dir: str | Path | None = None, *, backend: str = "local",
              workers: int | None = None, scheduler: str | None = None, progress: bool = False,
              argv: list[str] | None = None, write_outputs: bool = True) -> SweepOutcome:
    """Compute the missing or failed points of the sweep into ``out_dir`` (default
    ``default_sweep_dir``) and rewrite its table, recording and maps."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    t0 = time.perf_counter()
    pl = plan(cfg)
    out = Path(out_dir) if out_dir is not None else default_sweep_dir(cfg)
    if backend == "dask" and scheduler:
        check_scheduler(scheduler)  # before the directory exists
    marker = out / "config.yaml"
    if marker.is_file():
        first = marker.read_text().splitlines()[0]
        if cfg.config_hash()[:16] not in first:
            raise FileExistsError(f"{out}: holds a sweep of another config ({first}); choose another --out")
    else:
        out.mkdir(parents=True, exist_ok=True)
        _atomic_write(out / "provenance.json", json.dumps(provenance(cfg.config_hash(), argv), indent=2) + "\n")
        _atomic_write(marker, dump_yaml(cfg))
    records = load_records(out)
    before = dict(records)
    jobs, wanted = [], set()
    remote = bool(backend == "dask" and scheduler)
    for c, (chain, key) in enumerate(zip(pl.chains, pl.chain_keys)):
        todo = [p for p in chain if records.get(p.name, {}).get("status") != "ok"]
        pd_todo = pl.period_doubling is not None and records.get(key, {}).get("status") != "ok"
        if not todo and not pd_todo:
            continue
        wanted.update(p.name for p in todo)
        done = tuple(records[p.name] for p in chain if p.name in records and p not in todo)
        done += (records[key],) if key in records and not pd_todo else ()
        jobs.append(ChainJob(c, key, pl.keys, cfg.sweep.stages, chain, done, pl.period_doubling,
                             None if remote else str(out), driver_pid=os.getpid()))
    reused = len(pl.points) - len(wanted)
    errors: list[str] = []
    bar = backends.Progress(len(wanted), progress)

    def collect(recs: Iterable[Record]) -> None:
        for rec in recs:
            if remote and records.get(rec["name"]) != rec:
                # Remote workers cannot write here. Local ones stored the record already
                # (rewriting it costs an fsync, about 4 ms, per record in the driver).
                _persist(out, rec)
            records[rec["name"]] = rec
            bar.record(rec)

    try:
        with interrupts.handling():
            if backend == "serial":
                backends.run_serial(jobs, bar, collect, run_chain)
            elif backend == "local":
                backends.run_local(jobs, workers or os.cpu_count() or 1, bar, out, wanted, collect, errors, run_chain)
            else:
                backends.run_dask(jobs, workers or os.cpu_count() or 1, scheduler, bar, out, wanted, collect, errors,
                                  run_chain)
            interrupts.check()
    finally:
        interrupts.stop_repeating()
        bar.close()
    records = load_records(out)  # what is on disk is the truth (workers wrote as they went)
    table = build_table(pl, records)
    missing = sum(1 for r in table if r["status"] == "missing")
    failed = sum(1 for r in table if r["status"] in ("failed", "error"))
    recomputed = sum(1 for n in wanted if n in records and records[n] != before.get(n))
    outcome = SweepOutcome(out, len(pl.points), recomputed, reused, failed, missing, time.perf_counter() - t0,
                           table, errors)
    if write_outputs:
        write_outputs_of(pl, outcome)
    return outcome


# ----------------------------------------------------------------------------- outputs


def build_table(pl: Plan, records: dict[str, Record]) -> list[dict]:
    """One row per point: index, chain, swept values, status, reason, every metric
    (chain-level ones repeated on each of its points), wall time, seed, hash."""
    rows = []
    for p in pl.points:
        rec = records.get(p.name)
        row: dict[str, Any] = {"point": p.index, "chain": p.chain}
        row.update(dict(zip(pl.keys, p.values)))
        if rec is None:
            row.update({"status": "missing", "reason": "not computed yet"})
        else:
            row.update({"status": rec["status"], "reason": rec["reason"]})
            row.update({k: v for k, v in rec["metrics"].items() if k != "error/traceback"})
        chain = records.get(pl.chain_keys[p.chain])
        if chain is not None:
            row.update(chain["metrics"])
        row["wall_time_s"] = rec["wall_time_s"] if rec else None
        row["seed"], row["config_hash"] = p.seed, p.config_hash
        rows.append(row)
    return rows


def columns(table: list[dict]) -> list[str]:
    head = [*table[0].keys()][:2] if table else []
    seen = {k for r in table for k in r}
    first = [k for k in table[0] if k not in ("wall_time_s", "seed", "config_hash")] if table else []
    metrics = sorted(seen - set(first) - {"wall_time_s", "seed", "config_hash"})
    return [*dict.fromkeys([*head, *first, *metrics, "wall_time_s", "seed", "config_hash"])]


def _write_csv(table: list[dict], path: Path) -> None:
    cols = columns(table)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in table:
            w.writerow(["" if r.get(c) is None else repr(r[c]) if isinstance(r[c], float) else r[c] for c in cols])
    os.replace(tmp, path)


def _write_parquet(table: list[dict], path: Path) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    data = {}
    for c in columns(table):
        vals = [r.get(c) for r in table]
        kinds = {type(v) for v in vals if v is not None}
        if kinds <= {bool}:
            data[c] = pa.array(vals, pa.bool_())
        elif kinds <= {int}:
            data[c] = pa.array(vals, pa.int64())
        elif kinds <= {int, float}:
            data[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
        else:
            data[c] = pa.array([None if v is None else str(v) for v in vals], pa.string())
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(pa.table(data), tmp)
    os.replace(tmp, path)
    return True


def write_outputs_of(pl: Plan, outcome: SweepOutcome) -> None:
    out, table = outcome.out_dir, outcome.table
    cfg = pl.config
    maps = cfg.outputs.figures and len(pl.keys) >= 2
    # Forked first, before this process imports rerun and matplotlib (and starts their threads).
    child = _start_map_child(pl, table, out / "maps") if maps else None
    try:
        _write_csv(table, out / "sweep.csv")
        _write_parquet(table, out / "sweep.parquet")
        if cfg.outputs.recording:
            tmp = out / ".recording.rrd.tmp"
            write_recording(pl, table, tmp)
            os.replace(tmp, out / "recording.rrd")
        if maps:
            write_maps(pl, table, out / "maps", skip=_CHILD_MAPS if child is not None else ())
        _join_map_child(child)
    finally:
        if child is not None and child.is_alive():  # an interrupt or an error here
            child.kill()
            child.join()
    extra = {}
    if feasibility.applies(cfg):
        extra.update(feasibility.metrics(table, pl.keys))
        if cfg.outputs.figures:
            feasibility.figure(table, pl.keys, cfg, out / "maps" / "feasibility_map.png")
    if _is_slope_continuation(cfg, pl.keys):
        extra["sweep/period_doubling_slope_deg"] = _clean(math.degrees(slope_sweep_period_doubling(pl, table)))
    if cfg.outputs.figures and len(pl.keys) == 1:
        write_sweep_figure(pl, table, extra, out / "figures" / "sweep.png")
    summary = {
        "sweep/points": outcome.points, "sweep/computed": outcome.computed, "sweep/reused": outcome.reused,
        "sweep/failed_points": outcome.failed, "sweep/missing_points": outcome.missing,
        "sweep/chains": len(pl.chains), "sweep/wall_time_s": outcome.wall_time_s,
        "sweep/point_wall_time_s": sum(r["wall_time_s"] or 0.0 for r in table),
        "sweep/errors": outcome.errors,
        **extra,
    }
    _atomic_write(out / "summary.json", json.dumps(summary, indent=1) + "\n")


# The maps a forked child draws while the driver writes the table and the recording
# and draws the other maps: about 1.5 s of the stability atlas's 3.5 s of outputs
# (each map takes 0.4-0.7 s, the recording 0.4 s, importing matplotlib 0.4 s).
_CHILD_MAPS = ("passive/max_multiplier", "passive/period_doubling_slope_deg")


def _map_child_main(pl: Plan, table: list[dict], folder: Path, driver_pid: int) -> None:
    interrupts.worker_init(driver_pid)  # ignore SIGINT, die with the driver
    write_maps(pl, table, folder, only=_CHILD_MAPS)


def _start_map_child(pl: Plan, table: list[dict], folder: Path):
    """A forked process drawing the _CHILD_MAPS (None where fork is missing: then the
    caller draws them too)."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    folder.mkdir(parents=True, exist_ok=True)
    proc = multiprocessing.get_context("fork").Process(target=_map_child_main, name="sweep-maps",
                                                       args=(pl, table, folder, os.getpid()))
    proc.start()
    return proc


def _join_map_child(proc) -> None:
    """Wait for the map child; its failure is this process's."""
    if proc is None:
        return
    proc.join()
    if proc.exitcode != 0:
        raise RuntimeError(f"drawing the maps {', '.join(_CHILD_MAPS)} failed (exit code {proc.exitcode})")


def _is_slope_continuation(cfg: ExperimentConfig, keys: tuple[str, ...]) -> bool:
    """The sweep for which `run` locates the period-doubling slope between its points
    (experiments.pipeline._run_sweep): slope_deg alone, passive stage, long gait."""
    return keys == ("slope_deg",) and "passive" in cfg.sweep.stages and cfg.passive.gait == "long"


def slope_sweep_period_doubling(pl: Plan, table: list[dict]) -> float:
    """Slope [rad] where the long gait period-doubles between two consecutive points of
    a slope sweep (the first pair whose flip margin changes sign), bisected to the
    tolerance that `run` uses (walker.continue_slope); NaN when no pair brackets it."""
    params = params_of(pl.config)
    for a, b in itertools.pairwise(table):
        if a.get("passive/status") != "ok" or b.get("passive/status") != "ok":
            continue
        if _flip_margin_of(a) > 0 >= _flip_margin_of(b):
            lo, hi = math.radians(a["slope_deg"]), math.radians(b["slope_deg"])
            return period_doubling_slope(params, lo, hi)
    return math.nan


def write_sweep_figure(pl: Plan, table: list[dict], summary: dict, path: Path) -> Path | None:
    """figures/sweep.png of a one-axis sweep: the figure `run` writes for the same
    config (experiments.figures.sweep), from the table's points."""
    from types import SimpleNamespace

    from experiments import figures

    key = pl.keys[0]
    values = np.array([[float(r[key])] for r in table])  # (n, 1) swept values in config units
    metrics = tuple({k: v for k, v in r.items() if k not in ("point", "chain", "status", "reason")} for r in table)
    sweep = SweepResult(keys=pl.keys, values=values, metrics=metrics, summary=summary)
    path.parent.mkdir(parents=True, exist_ok=True)
    return figures.sweep(SimpleNamespace(sweep=sweep, metrics=summary), path)


def _numeric(table: list[dict], name: str) -> np.ndarray:
    return np.array([float(r[name]) if isinstance(r.get(name), (int, float)) and r.get(name) is not None
                     else np.nan for r in table])


def timeline_name(key: str) -> str:
    """Rerun timeline of a swept key: sequences are integers, so the value x 1000."""
    return f"{key.rsplit('.', 1)[-1]}_x1000"


def write_recording(pl: Plan, table: list[dict], path: Path) -> Path:
    """``sweep/<metric>`` scalars (points, not lines: several points share a value
    of one key) on the timeline ``point`` and one ``<key>_x1000`` timeline per
    swept key; ``summary`` a markdown table of the sweep."""
    import rerun as rr
    import rerun.blueprint as rrb

    numeric = [c for c in columns(table) if c not in ("point", "chain", "seed", *pl.keys)
               and any(isinstance(r.get(c), (int, float)) and not isinstance(r.get(c), bool) for r in table)]
    main = [m for m in ("passive/max_multiplier", "passive/step_period_s", "passive/speed_m_s",
                        "passive/period_doubling_slope_deg", "opt/objective") if m in numeric]
    views = [rrb.TimeSeriesView(origin=f"sweep/{m}", name=m, plot_legend=rrb.PlotLegend(visible=False))
             for m in main] or [rrb.TimeSeriesView(origin="sweep", name="sweep metrics")]
    lead = next((k for k in pl.keys if k != pl.config.sweep.chain), pl.keys[0])
    bp = rrb.Blueprint(rrb.Horizontal(rrb.Grid(*views), rrb.TextDocumentView(origin="summary", name="summary"),
                                      column_shares=[3, 1]),
                       rrb.TimePanel(timeline=timeline_name(lead), expanded=False), collapse_panels=True)
    rec = rr.RecordingStream("spacetime_gait", recording_id=f"{pl.config.name}-sweep-{pl.config.config_hash()[:12]}")
    rec.save(str(path), default_blueprint=bp)
    idx = np.arange(len(table), dtype=np.int64)
    times = {k: np.round(np.array([r[k] for r in table], float) * 1000.0).astype(np.int64) for k in pl.keys}
    status_ok = np.array([1.0 if r["status"] == "ok" else 0.0 for r in table])
    for name in [*numeric, "ok"]:
        vals = status_ok if name == "ok" else _numeric(table, name)
        keep = np.isfinite(vals)
        if not np.any(keep):
            continue
        entity = f"sweep/{name}"
        rec.log(entity, rr.SeriesPoints(marker_sizes=[3.0], names=[name]), static=True)
        indexes = [rr.TimeColumn("point", sequence=idx[keep])]
        indexes += [rr.TimeColumn(timeline_name(k), sequence=times[k][keep]) for k in pl.keys]
        rec.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=vals[keep]))
    n_ok = int(status_ok.sum())
    lines = [f"# Sweep `{pl.config.name}`", "", pl.config.description, "",
             f"{len(table)} points ({n_ok} ok), {len(pl.chains)} chains; swept: "
             + ", ".join(f"`{k}` (timeline `{timeline_name(k)}`, value x 1000)" for k in pl.keys), "",
             "| status | points |", "| --- | --- |"]
    for st in sorted({r["status"] for r in table}):
        lines.append(f"| {st} | {sum(1 for r in table if r['status'] == st)} |")
    rec.log("summary", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    return path


MAPS = {  # metric -> (title, colorbar label)
    "passive/max_multiplier": ("max |Floquet multiplier| of the period-one gait", "max |multiplier| [-], log scale"),
    "passive/step_period_s": ("step period (paper: stride period)", "step period [s]"),
    "passive/speed_m_s": ("mean walking speed", "speed [m/s]"),
    "passive/period_doubling_slope_deg": ("slope of the period-doubling (flip) bifurcation",
                                          "period-doubling slope [deg]"),
    "opt/objective": ("optimized objective", "objective"),
}
LABELS = {"walker.mass_ratio": "mass ratio μ = m_L / M_H [-]",
          "walker.mass_distribution": "mass distribution β = d_CM / L [-]",
          "slope_deg": "slope γ [deg]",
          "optimizer.constraints.swing_rate_limit_deg_s": "swing-rate limit |θ̇_N| ≤ [deg/s]"}


def _facet_label(key: str, v: float) -> str:
    return f"slope {v:g}°" if key == "slope_deg" else f"{key.rsplit('.', 1)[-1]} = {v:g}"


def write_maps(pl: Plan, table: list[dict], folder: Path, *, only: Iterable[str] | None = None,
               skip: Iterable[str] = ()) -> list[Path]:
    """PNG maps over the first two swept keys other than the chain key (one panel
    per value of a third key): colour the metric, hatch points without a gait,
    and on max |multiplier| draw the |multiplier| = 1 stability boundary.
    ``only`` / ``skip``: draw only these metrics of MAPS / not these."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.colors as mcolors
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt

    keys = list(pl.keys)
    chain = pl.config.sweep.chain
    xy = [k for k in keys if k != chain][:2] if len(keys) > 2 else keys[:2]
    if len(xy) < 2:
        xy = keys[:2]
    rest = [k for k in keys if k not in xy]
    xs = sorted({r[xy[0]] for r in table})
    ys = sorted({r[xy[1]] for r in table})
    facets = sorted({r[rest[0]] for r in table}) if rest else [None]
    if len(rest) > 1 or len(facets) > 8:
        return []
    folder.mkdir(parents=True, exist_ok=True)
    written = []

    def edges(v):
        v = np.asarray(v, float)
        if len(v) == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = 0.5 * (v[1:] + v[:-1])
        return np.r_[v[0] - (mid[0] - v[0]), mid, v[-1] + (v[-1] - mid[-1])]

    wanted = [m for m in MAPS if (only is None or m in only) and m not in skip]
    for metric, (title, clabel) in ((m, MAPS[m]) for m in wanted):
        if not any(isinstance(r.get(metric), float) for r in table):
            continue
        if metric.startswith("opt/") and feasibility.applies(pl.config):
            continue  # feasibility_map.png draws it, one colour bar per objective
        per_point = metric != "passive/period_doubling_slope_deg"
        panels = facets if per_point else facets[:1]
        grids = []
        for f in panels:
            Z = np.full((len(ys), len(xs)), np.nan)
            for r in table:
                if f is not None and per_point and r[rest[0]] != f:
                    continue
                v = r.get(metric)
                # a failed point's optimizer numbers are its last iterate's: hatched, not coloured
                if isinstance(v, (int, float)) and v is not None and r["status"] != "missing" and (
                        r["status"] == "ok" or not metric.startswith("opt/")):
                    Z[ys.index(r[xy[1]]), xs.index(r[xy[0]])] = float(v)
            grids.append(Z)
        early_cells = {(xs.index(r[xy[0]]), ys.index(r[xy[1]])) for r in table
                       if str(r.get("passive/period_doubling_reason", "")).startswith("already")}
        finite = np.concatenate([g[np.isfinite(g)] for g in grids])
        if finite.size == 0:
            continue
        n = len(panels)
        fig, axes = plt.subplots(1, n, figsize=(4.3 * n + 1.2, 4.4), squeeze=False, constrained_layout=True)
        if metric == "passive/max_multiplier":
            lo, hi = max(float(finite.min()), 1e-3), max(float(finite.max()), 1.0 + 1e-9)
            norm = mcolors.TwoSlopeNorm(vmin=math.log10(lo), vcenter=0.0, vmax=max(math.log10(hi), 1e-3))
            cmap, transform = plt.get_cmap("RdBu_r"), np.log10
        else:
            norm = mcolors.Normalize(vmin=float(finite.min()), vmax=float(finite.max()))
            cmap, transform = plt.get_cmap("viridis"), (lambda a: a)
        cmap = cmap.copy()
        cmap = cmap.with_extremes(bad="none")
        X, Y = edges(xs), edges(ys)
        for ax, f, Z in zip(axes[0], panels, grids):
            # Cells without a value: hatched, light grey (no gait / lost without a
            # flip) or dark grey (already period-doubled at the start of the scan).
            for iy, ix in zip(*np.nonzero(~np.isfinite(Z))):
                early = not per_point and (ix, iy) in early_cells
                ax.add_patch(mpatches.Rectangle((X[ix], Y[iy]), X[ix + 1] - X[ix], Y[iy + 1] - Y[iy],
                                                facecolor="#7f7f7f" if early else "#e0e0e0", edgecolor="#8c8c8c",
                                                hatch=None if early else "///", linewidth=0.0))
            with np.errstate(invalid="ignore", divide="ignore"):
                mesh = ax.pcolormesh(X, Y, transform(Z), cmap=cmap, norm=norm, shading="flat")
            if metric == "passive/max_multiplier" and np.any(Z < 1) and np.any(Z > 1):
                ax.contour(xs, ys, np.log10(Z), levels=[0.0], colors="k", linewidths=1.6)
            ax.set_xlabel(LABELS.get(xy[0], xy[0]))
            ax.set_title(_facet_label(rest[0], f) if (f is not None and per_point)
                         else "" if per_point else "per walker, scanned up the slope",
                         fontsize=10)
            ax.set_xlim(X[0], X[-1])
            ax.set_ylim(Y[0], Y[-1])
        axes[0][0].set_ylabel(LABELS.get(xy[1], xy[1]))
        cb = fig.colorbar(mesh, ax=axes[0].tolist(), shrink=0.9, pad=0.02)
        cb.set_label(clabel)
        if metric == "passive/max_multiplier":
            ticks = [t for t in (0.1, 0.2, 0.3, 0.5, 0.7, 1, 1.5, 2, 3, 5, 10, 20, 50) if lo <= t <= hi]
            cb.set_ticks([math.log10(t) for t in ticks], labels=[f"{t:g}" for t in ticks])
        missing_label = ("no valid gait (failed point)" if metric.startswith("opt/") else "no long-period gait found"
                         ) if per_point else "gait lost (or none) without a period doubling"
        handles = [mpatches.Patch(facecolor="#e0e0e0", hatch="///", edgecolor="#8c8c8c", label=missing_label)]
        if not per_point and early_cells:
            lo_deg = pl.config.sweep.period_doubling_deg[0] if pl.config.sweep.period_doubling_deg else 0
            handles.append(mpatches.Patch(facecolor="#7f7f7f", label=f"already period-doubled at {lo_deg:g}°"))
        if metric == "passive/max_multiplier":
            handles += [mpatches.Patch(color=plt.get_cmap("RdBu_r")(0.15), label="stable (|λ| < 1)"),
                        mpatches.Patch(color=plt.get_cmap("RdBu_r")(0.85), label="unstable (|λ| > 1)"),
                        plt.Line2D([], [], color="k", lw=1.6, label="|λ| = 1")]
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
        fig.suptitle(f"{pl.config.name}: {title}", fontsize=11)
        path = folder / f"{metric.split('/', 1)[1]}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def equal_ignoring_timings(a: list[dict], b: list[dict]) -> list[str]:
    """Differences between two tables apart from timing columns (``*_time_s``)."""
    diffs = []
    if len(a) != len(b):
        return [f"{len(a)} rows against {len(b)}"]
    for ra, rb in zip(a, b):
        keys = {k for k in (*ra, *rb) if not baseline.is_timing(k)}
        for k in sorted(keys):
            va, vb = ra.get(k), rb.get(k)
            if va != vb and not (isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb)):
                diffs.append(f"point {ra.get('point')}: {k}: {va!r} != {vb!r}")
    return diffs


