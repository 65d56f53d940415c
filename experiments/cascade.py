"""The ``cascade`` stage: the bifurcation diagram of the passive gait over slope.

For each of ``cascade.slopes`` slopes the walker walks ``transient_steps`` steps and
then ``steps`` more, whose post-impact stance angles theta_S+ are the diagram's dots
(walker.cascade.sample_attractor; Goswami, Thuilot and Espiau's diagrams). The
doubling slopes are located from the n-step gaits (walker.cascade.locate_doublings)
and drawn as vertical lines.

**Continuation.** The slopes are dealt to ``cascade.chains`` chains in turn (chain
c gets slopes c, c + chains, c + 2 chains, ...). A chain walks its slopes upward,
starting at its first slope from the long-period one-step gait (the unique
attractor there, below the first doubling) and at every later slope from the last
post-impact state of its previous slope; after a fall it restarts from the last
state that did not fall. Each chain so follows the attractor that grows out of the
period-one gait, as a walker would on a slope that steepens slowly. The chains
differ only in the slopes they sample, so the diagram shows one branch; the number
of chains is a config key (not the worker count), so the records do not depend on
the backend.

**Jobs and backends.** The chains and the doubling search are jobs run by the
sweep backends (experiments.backends: ``serial``, ``local`` process pool, ``dask``
LocalCluster), with the same interrupt handling: the workers ignore SIGINT and die
with the driver, the driver checks for an interrupt after every slope and on
Ctrl-C terminates the pool. Each finished slope is written (atomically) to a
temporary folder, which the driver polls for its progress bar.
"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from experiments import backends, interrupts
from experiments.config import ExperimentConfig

Record = dict[str, Any]


@dataclass(frozen=True)
class CascadeJob:
    """One unit of work: a chain of slopes (``kind`` "chain") or the doubling search
    ("doublings"). Slopes in [rad]; ``store`` the folder that finished slopes are
    written to (progress), ``driver_pid`` the driver's pid (worker set-up)."""

    index: int
    key: str
    kind: str
    walker: Any  # walker.WalkerParams
    slopes: tuple[float, ...]
    slope_indices: tuple[int, ...]
    transient_steps: int
    steps: int
    levels: int
    scan_step: float
    tol: float
    store: str | None
    driver_pid: int | None


@dataclass(frozen=True)
class CascadeResult:
    """The diagram's data.

    Attributes:
        slopes_deg: (n,) slopes [deg], increasing.
        theta_s_deg: n arrays (k,) of recorded theta_S+ [deg] (empty where the walker fell).
        fell: (n,) bool, the walker fell, stopped or the integrator failed at that slope.
        reasons: n strings, why it fell ("" where it walked).
        distinct: (n,) number of distinct theta_S+ values (walker.cascade.DISTINCT_TOL).
        chain: (n,) the chain of each slope.
        doublings: walker.cascade.Doubling per level (slope [rad], NaN if not found).
        errors: job failures (exceptions), one line each.
    """

    slopes_deg: np.ndarray
    theta_s_deg: tuple[np.ndarray, ...]
    fell: np.ndarray
    reasons: tuple[str, ...]
    distinct: np.ndarray
    chain: np.ndarray
    doublings: tuple
    errors: tuple[str, ...]


def _slopes_deg(cfg: ExperimentConfig) -> np.ndarray:
    c = cfg.cascade
    return np.linspace(c.slope_start_deg, c.slope_stop_deg, c.slopes)


def jobs_of(cfg: ExperimentConfig, walker, store: str | None, driver_pid: int | None) -> list[CascadeJob]:
    """The doubling search (first: it is the longest single job) and the chains of
    ``walker`` (WalkerParams)."""
    c = cfg.cascade
    slopes = np.radians(_slopes_deg(cfg))
    common = dict(walker=walker, transient_steps=c.transient_steps, steps=c.steps,
                  levels=c.doubling_levels, scan_step=math.radians(c.doubling_scan_deg),
                  tol=math.radians(c.doubling_tol_deg), store=store, driver_pid=driver_pid)
    jobs = []
    if c.doubling_levels:
        jobs.append(CascadeJob(-1, "doublings", "doublings", slopes=(float(slopes[0]), float(slopes[-1])),
                               slope_indices=(), **common))
    for k in range(c.chains):
        idx = tuple(range(k, len(slopes), c.chains))
        jobs.append(CascadeJob(k, f"chain{k:03d}", "chain", slopes=tuple(float(slopes[i]) for i in idx),
                               slope_indices=idx, **common))
    return jobs


def run_job(job: CascadeJob, on_record: Callable[[Record], None] | None = None) -> list[Record]:
    """The records of one job (a chain: one per slope; the search: one). The unit of
    work of every backend; BLAS is held to one thread (4x4 matrices, as run_chain)."""
    if job.driver_pid is not None and os.getpid() != job.driver_pid:
        interrupts.worker_init(job.driver_pid)  # Dask workers (the local pool does it in its initializer)
    with threadpool_limits(limits=1):
        return _doublings(job) if job.kind == "doublings" else _chain(job, on_record)


def _doublings(job: CascadeJob) -> list[Record]:
    from walker.cascade import locate_doublings

    t0 = time.perf_counter()
    found = locate_doublings(job.walker, job.slopes[0], job.slopes[-1], job.levels, job.scan_step, job.tol,
                             on_level=lambda _: interrupts.check())
    interrupts.check()
    return [{"kind": "doublings", "name": job.key, "status": "ok", "wall_time_s": time.perf_counter() - t0,
             "doublings": [{"steps": d.steps, "slope": None if math.isnan(d.slope) else d.slope, "reason": d.reason}
                           for d in found]}]


def _chain(job: CascadeJob, on_record) -> list[Record]:
    from walker import find_gait
    from walker.cascade import sample_attractor

    out: list[Record] = []
    state = find_gait(job.walker, job.slopes[0]).state  # the long-period gait: the attractor below 1 -> 2
    for i, slope in zip(job.slope_indices, job.slopes):
        t0 = time.perf_counter()
        sample = sample_attractor(job.walker, slope, state, job.transient_steps, job.steps)
        interrupts.check()  # a slope cut short by an interrupt is never recorded
        state = sample.final_state  # after a fall: the start, the last state that walked
        rec = {"kind": "point", "name": f"slope{i:05d}", "index": i, "chain": job.index, "slope": slope,
               "status": "fell" if sample.fell else "ok", "reason": sample.reason,
               "theta_s": [float(v) for v in sample.theta_s], "distinct": sample.distinct(),
               "wall_time_s": time.perf_counter() - t0}
        backends.publish(rec, job.store, out, on_record)
    return out


def compute(cfg: ExperimentConfig, walker, progress: bool = False) -> CascadeResult:
    """Run every job on ``cascade.backend`` and assemble the diagram of ``walker``
    (WalkerParams, the config's)."""
    from walker import find_gait
    from walker.cascade import Doubling
    from walker.simulate import _rk4_flows

    c = cfg.cascade
    # Build the compiled RK4 step and the gait finder's functions once here, so that
    # forked workers inherit them instead of building them each.
    _rk4_flows(8)
    find_gait(walker, math.radians(c.slope_start_deg))
    store = tempfile.mkdtemp(prefix="cascade-progress-")
    try:
        jobs = jobs_of(cfg, walker, store, os.getpid())
        wanted = {f"slope{i:05d}" for i in range(c.slopes)}
        bar = backends.Progress(c.slopes, progress)
        bar.bar.set_description("cascade")
        records: dict[str, Record] = {}
        errors: list[str] = []

        def collect(recs) -> None:
            for rec in recs:
                records[rec["name"]] = rec
                bar.record(rec)

        workers = c.workers or os.cpu_count() or 1
        try:
            if c.backend == "serial":
                backends.run_serial(jobs, bar, collect, run_job)
            elif c.backend == "local":
                backends.run_local(jobs, workers, bar, Path(store), wanted, collect, errors, run_job)
            else:
                backends.run_dask(jobs, workers, None, bar, Path(store), wanted, collect, errors, run_job)
            interrupts.check()
        finally:
            interrupts.stop_repeating()
            bar.close()
    finally:
        shutil.rmtree(store, ignore_errors=True)
    slopes = _slopes_deg(cfg)
    thetas, fell, reasons, distinct, chain = [], [], [], [], []
    for i in range(len(slopes)):
        rec = records.get(f"slope{i:05d}")
        if rec is None:  # its chain raised (listed in errors)
            rec = {"status": "fell", "reason": "not computed (its chain failed)", "theta_s": [], "distinct": 0,
                   "chain": -1}
        thetas.append(np.degrees(np.array(rec["theta_s"], dtype=float)))
        fell.append(rec["status"] != "ok")
        reasons.append(rec["reason"])
        distinct.append(rec["distinct"])
        chain.append(rec["chain"])
    found = records.get("doublings", {}).get("doublings", [])
    doublings = tuple(Doubling(d["steps"], math.nan if d["slope"] is None else d["slope"], d["reason"])
                      for d in found)
    if c.doubling_levels and not found:
        doublings = tuple(Doubling(2**k, math.nan, "the doubling search did not finish") for k in
                          range(c.doubling_levels))
    return CascadeResult(slopes, tuple(thetas), np.array(fell), tuple(reasons), np.array(distinct, dtype=int),
                         np.array(chain, dtype=int), doublings, tuple(errors))


def doubling_metric(steps: int) -> str:
    """cascade/doubling_<n>_<2n>_deg."""
    return f"cascade/doubling_{steps}_{2 * steps}_deg"


def metrics(res: CascadeResult) -> dict[str, Any]:
    """cascade/* metrics: the doubling slopes [deg], falls, and per band between
    consecutive doublings the median and range of the distinct-value counts."""
    m: dict[str, Any] = {"cascade/slopes": len(res.slopes_deg),
                         "cascade/fell_slopes": int(res.fell.sum()),
                         "cascade/points": int(sum(len(t) for t in res.theta_s_deg))}
    walked = res.slopes_deg[~res.fell]
    m["cascade/last_walking_slope_deg"] = float(walked.max()) if walked.size else None
    m["cascade/first_fall_slope_deg"] = float(res.slopes_deg[res.fell].min()) if res.fell.any() else None
    for d in res.doublings:
        m[doubling_metric(d.steps)] = math.degrees(d.slope) if math.isfinite(d.slope) else None
        if d.reason:
            m[doubling_metric(d.steps).replace("_deg", "_reason")] = d.reason
    # Bands between consecutive located doublings: period_1 below the first,
    # period_2 up to the second, ..., and after_<n>_<2n> beyond the last one.
    located = [d for d in res.doublings if math.isfinite(d.slope)]
    edges = [-math.inf, *(math.degrees(d.slope) for d in located), math.inf]
    for k, (a, b) in enumerate(itertools.pairwise(edges)):
        name = f"period_{2**k}" if k < len(located) else f"after_{located[-1].steps}_{2 * located[-1].steps}"
        inside = (res.slopes_deg >= a) & (res.slopes_deg < b) & ~res.fell
        if not inside.any():
            continue
        counts = res.distinct[inside]
        m[f"cascade/band_{name}/slopes"] = int(inside.sum())
        m[f"cascade/band_{name}/distinct_median"] = float(np.median(counts))
        m[f"cascade/band_{name}/distinct_min"] = int(counts.min())
        m[f"cascade/band_{name}/distinct_max"] = int(counts.max())
    if res.errors:
        m["cascade/errors"] = "; ".join(res.errors)
    return m


def failure(res: CascadeResult) -> tuple[str, str] | None:
    """(outcome, reason) of a failed diagram (outcome failed, every_slope_fell or
    doubling_not_found, as config.ExpectSection.cascade names them), else None."""
    if res.errors:
        return "failed", "; ".join(res.errors)
    if res.fell.all():
        return "every_slope_fell", f"the walker fell at every one of the {len(res.fell)} slopes"
    missing = [d for d in res.doublings if not math.isfinite(d.slope)]
    if missing:
        d = missing[0]
        return "doubling_not_found", f"{d.steps} -> {2 * d.steps}: {d.reason}"
    return None


def write_data(res: CascadeResult, out: Path) -> None:
    """cascade.npz (slopes_deg (n,), theta_s_deg (n, k) with NaN rows where the walker
    fell, fell (n,), distinct (n,), chain (n,), doubling_steps and doubling_slopes_deg
    (levels,)) and cascade.csv (one row per slope and dot; fell slopes one row with
    an empty theta)."""
    k = max((len(t) for t in res.theta_s_deg), default=0)
    theta = np.full((len(res.slopes_deg), k), np.nan)
    for i, t in enumerate(res.theta_s_deg):
        theta[i, : len(t)] = t
    np.savez_compressed(out / "cascade.npz", slopes_deg=res.slopes_deg, theta_s_deg=theta, fell=res.fell,
                        distinct=res.distinct, chain=res.chain,
                        doubling_steps=np.array([d.steps for d in res.doublings], dtype=int),
                        doubling_slopes_deg=np.degrees(np.array([d.slope for d in res.doublings], dtype=float)))
    with open(out / "cascade.csv", "w") as fh:
        fh.write("slope_deg,fell,distinct,theta_s_deg\n")
        for s, f, n, t in zip(res.slopes_deg, res.fell, res.distinct, res.theta_s_deg):
            if f or len(t) == 0:
                fh.write(f"{s!r},true,0,\n")
            for v in t:
                fh.write(f"{s!r},false,{n},{v!r}\n")

