"""The ``price`` stage: what open-loop stability costs in effort (issue 14).

For each case of ``price.cases`` (a slope, an objective and a seed, with the run's
other optimizer options) one job:

1. solves the gait without a stability bound: its max |multiplier| rho0 (the
   transcription's map Jacobian, GaitSolution.max_multiplier) and its effort, the
   objective (eq. 13 or 14) that the bound's solves divide by (the price of
   stability, StabilityReport.effort_ratio);
2. walks the bound on rho down ``price.points`` values geometric from rho0
   (excluded) to ``price.rho_floor``, each solve warm-started from the last
   feasible stability solution (a continuation in rho: ``optimize_gait(initial=)``
   warm-starts the stability problem itself), and stops after two failed bounds
   in a row (a single failure is often the final eigenvalue check landing a few
   1e-5 above the bound, "Unstable_Solution", with a tighter bound feasible);
3. bisects ``price.bisections`` times between the smallest feasible bound and
   the failed one after it (each warm-started from the last feasible solution),
   so that the smallest feasible rho on the path is known to within the final
   bracket.

Why not ``minimize: true`` for the smallest rho: at 2 deg uphill it ran into
IPOPT's iteration limit (1000 iterations, 456 s) with rho 0.099 and 26 times the
effort, not converged (measured for issue 14), while the continuation reaches the
same region in seconds per bound. Each solve is limited to ``price.max_iter``
IPOPT iterations, so that an infeasible bound ends in seconds.

The stability NLP is built once per process and objective (walker.spacetime's
cache), so one job reuses it along its whole path. The jobs run on the sweep
backends (experiments.backends: ``serial`` in process, ``local`` one process per
case), with their interrupt handling.
"""

from __future__ import annotations

import dataclasses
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
from experiments.config import ExperimentConfig, PriceCase

Record = dict[str, Any]


@dataclass(frozen=True)
class PriceJob:
    """One case: its options (walker.spacetime.GaitOptions without stability), the
    bounds' StabilityOptions template, the walker, the path's settings."""

    index: int
    key: str
    case: PriceCase
    walker: Any  # walker.WalkerParams
    options: Any  # walker.spacetime.GaitOptions, stability None
    stability: Any  # walker.spacetime.StabilityOptions (max_multiplier replaced per bound)
    points: int
    rho_floor: float
    bisections: int
    store: str | None = None
    driver_pid: int | None = None


@dataclass(frozen=True)
class PriceResult:
    """Per case label: the records of its solves, in the order solved (the first is
    the gait without the bound, kind "unconstrained"; then kind "bound")."""

    cases: tuple[PriceCase, ...]
    records: dict[str, list[Record]]
    errors: tuple[str, ...]


def jobs_of(cfg: ExperimentConfig, walker, base, store: str | None, driver_pid: int | None) -> list[PriceJob]:
    """One job per case, from ``base`` (the run's GaitOptions, experiments.options.optimizer_options)."""
    st = _stability_template(cfg)
    jobs = []
    for k, case in enumerate(cfg.price.cases):
        opts = dataclasses.replace(base, objective=case.objective, seed=case.seed, stability=None,
                                   max_iter=cfg.price.max_iter)
        jobs.append(PriceJob(k, f"price-{case.label}", case, walker, opts, st, cfg.price.points, cfg.price.rho_floor,
                             cfg.price.bisections, store, driver_pid))
    return jobs


def _stability_template(cfg: ExperimentConfig):
    """StabilityOptions of the bounds: the run's optimizer.stability keys (torque-rate
    bound, form), one solve per bound (the path itself is the continuation)."""
    from walker.spacetime import StabilityOptions

    s = cfg.optimizer.stability
    return StabilityOptions(max_multiplier=1.0, max_torque_rate=s.max_torque_rate_n_m_s, form=s.form, steps=1)


def _record(job: PriceJob, kind: str, bound: float, sol, t0: float) -> Record:
    rep = sol.stability
    rec: Record = {"kind": "point", "name": f"{job.key}-{kind}-{bound:.9g}", "case": job.case.label,
                   "solve": kind, "bound": bound, "success": bool(sol.success), "status": sol.status,
                   "reason": "" if sol.success else sol.reason, "wall_time_s": time.perf_counter() - t0,
                   "iterations": int(sol.iterations)}
    if rep is None:  # the gait without the bound
        rec.update({"effort": float(sol.objective), "effort_ratio": 1.0 if sol.success else math.nan,
                    "max_multiplier": float(sol.max_multiplier)})
    else:
        rec.update({"effort": float(rep.effort), "effort_ratio": float(rep.effort_ratio),
                    "max_multiplier": float(rep.max_multiplier),
                    "recomputed_max_multiplier": float(sol.max_multiplier), "rho_dual": float(rep.rho_dual)})
    return rec


def run_job(job: PriceJob, on_record: Callable[[Record], None] | None = None) -> list[Record]:
    """The records of one case (module docstring). The unit of work of every backend;
    BLAS is held to one thread (4 x 4 matrices, as experiments.sweeps.run_chain)."""
    if job.driver_pid is not None and os.getpid() != job.driver_pid:
        interrupts.worker_init(job.driver_pid)
    with threadpool_limits(limits=1):
        return _path(job, on_record)


def _path(job: PriceJob, on_record) -> list[Record]:
    from walker.spacetime import optimize_gait

    slope = math.radians(job.case.slope_deg)
    out: list[Record] = []

    def emit(rec: Record) -> Record:
        interrupts.check()  # a solve cut short by an interrupt is never recorded
        backends.publish(rec, job.store, out, on_record)
        return rec

    t0 = time.perf_counter()
    free = optimize_gait(job.walker, slope, job.options)
    emit(_record(job, "unconstrained", math.nan, free, t0))
    if not free.success:
        return out
    rho0 = float(free.max_multiplier)

    def solve(bound: float, warm):
        t = time.perf_counter()
        opts = dataclasses.replace(job.options, stability=dataclasses.replace(job.stability, max_multiplier=bound))
        sol = optimize_gait(job.walker, slope, opts, initial=warm)
        return sol, emit(_record(job, "bound", bound, sol, t))

    floor = min(job.rho_floor, rho0)
    path = np.geomspace(rho0, floor, job.points + 1)[1:] if job.points > 0 else np.array([])
    warm, ok, bad, misses = None, rho0, None, 0
    for bound in path:
        sol, rec = solve(float(bound), warm)
        if rec["success"]:
            warm, ok, bad, misses = sol, float(bound), None, 0
            continue
        # One failed bound does not end the path: an isolated failure (e.g. the final
        # eigenvalue check a few 1e-5 above the bound) is followed by a feasible
        # tighter bound warm-started from the last feasible solution; two in a row do.
        bad = float(bound) if bad is None else bad
        misses += 1
        if misses == 2:
            break
    if bad is not None:  # the first failure after the smallest feasible bound
        for _ in range(job.bisections):
            mid = math.sqrt(ok * bad)  # geometric midpoint: the path is geometric in rho
            sol, rec = solve(mid, warm)
            if rec["success"]:
                warm, ok = sol, mid
            else:
                bad = mid
    return out


def compute(cfg: ExperimentConfig, walker, base, progress: bool = False) -> PriceResult:
    """Run every case on ``price.backend`` (the records of each, in order); ``base``
    the run's GaitOptions (experiments.options.optimizer_options), which each case
    changes in slope, objective and seed."""
    pr = cfg.price
    store = tempfile.mkdtemp(prefix="price-progress-")
    records: dict[str, list[Record]] = {c.label: [] for c in pr.cases}
    errors: list[str] = []
    try:
        jobs = jobs_of(cfg, walker, base, store, os.getpid())
        bar = backends.Progress(len(jobs) * (1 + pr.points + pr.bisections), progress)
        bar.bar.set_description("price")

        def collect(recs) -> None:
            for rec in recs:
                if rec not in records[rec["case"]]:
                    records[rec["case"]].append(rec)
                bar.record(rec)

        try:
            if pr.backend == "serial":
                backends.run_serial(jobs, bar, collect, run_job)
            else:
                backends.run_local(jobs, len(jobs), bar, Path(store), set(), collect, errors, run_job)
            interrupts.check()
        finally:
            interrupts.stop_repeating()
            bar.close()
    finally:
        shutil.rmtree(store, ignore_errors=True)
    return PriceResult(cases=pr.cases, records=records, errors=tuple(errors))


def summary(recs: list[Record]) -> dict[str, Any]:
    """Of one case's records: rho0 and the unconstrained effort, the smallest feasible
    bound and the price there, and the failed bound just below it (its status and
    reason): the smallest feasible rho lies between the two."""
    free = recs[0] if recs else None
    bounds = [r for r in recs if r["solve"] == "bound"]
    feasible = [r for r in bounds if r["success"]]
    failed = [r for r in bounds if not r["success"]]
    out: dict[str, Any] = {"unconstrained_ok": bool(free and free["success"])}
    if free:
        out["unconstrained_max_multiplier"] = free["max_multiplier"]
        out["unconstrained_effort"] = free["effort"]
    out["bounds"] = len(bounds)
    out["feasible_bounds"] = len(feasible)
    if feasible:
        best = min(feasible, key=lambda r: r["bound"])
        out["smallest_feasible_rho"] = best["bound"]
        out["smallest_feasible_effort"] = best["effort"]
        out["smallest_feasible_effort_ratio"] = best["effort_ratio"]
        out["smallest_feasible_max_multiplier"] = best["recomputed_max_multiplier"]
    if failed:
        # the failed bound that brackets the smallest feasible one from below (else the lowest failure)
        below = [r for r in failed if feasible and r["bound"] < out["smallest_feasible_rho"]]
        worst = max(below, key=lambda r: r["bound"]) if below else min(failed, key=lambda r: r["bound"])
        out["least_failed_rho"] = worst["bound"]
        out["least_failed_status"] = worst["status"]
        out["least_failed_reason"] = worst["reason"]
    return out


def metrics(res: PriceResult) -> dict[str, Any]:
    """price/<label>/... (summary's names; rho [-], effort in the case's objective
    units, effort_ratio [-]) and per solve price/<label>/<k>/{bound, success,
    effort, effort_ratio, max_multiplier} in the order solved (k = 0: without the
    bound, bound NaN)."""
    m: dict[str, Any] = {}
    for case in res.cases:
        recs = res.records.get(case.label, [])
        p = f"price/{case.label}"
        m[f"{p}/slope_deg"] = case.slope_deg
        m.update({f"{p}/{k}": v for k, v in summary(recs).items()})
        for k, r in enumerate(recs):
            for name in ("bound", "success", "status", "effort", "effort_ratio", "max_multiplier"):
                m[f"{p}/{k:02d}/{name}"] = r[name]
    if res.errors:
        m["price/errors"] = "; ".join(res.errors)
    return m


def failure(res: PriceResult) -> tuple[str, str] | None:
    """("failed", why) when a case raised or its gait without the bound did not solve
    (there is then no price to measure); an infeasible bound is the sweep's result."""
    if res.errors:
        return "failed", "; ".join(res.errors)
    for case in res.cases:
        recs = res.records.get(case.label, [])
        if not recs:
            return "failed", f"case {case.label}: not computed"
        if not recs[0]["success"]:
            return "failed", f"case {case.label}: the gait without the bound failed: {recs[0]['status']}: " \
                             f"{recs[0]['reason']}"
    return None


def figure(res: PriceResult, path: Path, title: str = "") -> Path | None:
    """figures/stability_price.png: per case (one panel each) the effort against the
    bound on rho (log axis, falling to the right, as the bound tightens), the gait
    without the bound (star, at its rho0), the smallest feasible bound (filled
    diamond) and the failed bounds (crosses); the effort ratio on the right axis
    where the unconstrained effort is not ~0 (a passive optimum makes it meaningless)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    cases = [c for c in res.cases if res.records.get(c.label)]
    if not cases:
        return None
    fig, axes = plt.subplots(1, len(cases), figsize=(5.6 * len(cases), 4.4), squeeze=False, constrained_layout=True)
    for ax, case in zip(axes[0], cases):
        recs = res.records[case.label]
        s = summary(recs)
        free = recs[0]
        ok = sorted((r for r in recs if r["solve"] == "bound" and r["success"]), key=lambda r: -r["bound"])
        bad = [r for r in recs if r["solve"] == "bound" and not r["success"]]
        unit = "eq. 14, effort per step length" if case.objective == "effort_per_length" else "eq. 13, effort"
        xs = [free["max_multiplier"], *(r["bound"] for r in ok)]
        ys = [free["effort"], *(r["effort"] for r in ok)]
        ax.plot(xs, ys, "-o", color="C0", ms=4, label="optimum under the bound |λ| ≤ ρ")
        ax.plot([free["max_multiplier"]], [free["effort"]], "*", color="C1", ms=14,
                label=f"without the bound: ρ₀ = {free['max_multiplier']:.3g}")
        if "smallest_feasible_rho" in s:
            ax.plot([s["smallest_feasible_rho"]], [s["smallest_feasible_effort"]], "D", color="C2", ms=9,
                    label=f"smallest feasible ρ = {s['smallest_feasible_rho']:.3g}")
        if bad:
            ymax = max(ys)
            ax.plot([r["bound"] for r in bad], [ymax] * len(bad), "x", color="C3", ms=9, mew=2,
                    label="bound failed (" + ", ".join(sorted({r["status"] for r in bad})) + ")")
        ax.axvline(1.0, color="0.6", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.invert_xaxis()
        # Labels at a few round bounds only: every minor tick of a log axis crowds at 0.1.
        ticks = [t for t in (2.0, 1.0, 0.5, 0.3, 0.2, 0.1, 0.05, 0.02) if min(xs + [r["bound"] for r in bad]) * 0.9
                 <= t <= max(xs) * 1.1]
        ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(ticks))
        ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%.2g"))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("bound ρ on max |multiplier| (open loop) [-]")
        ax.set_ylabel(f"objective ({unit})")
        ax.set_title(f"{case.label}: slope {case.slope_deg:g}°", fontsize=10)
        if free["effort"] > 1e-6 * max(ys):  # a ratio to a ~0 (passive) effort means nothing
            sec = ax.secondary_yaxis("right", functions=(lambda y, e=free["effort"]: y / e,
                                                         lambda r, e=free["effort"]: r * e))
            sec.set_ylabel("effort ratio (price of stability) [-]")
        # Below the axes: inside, the failed bounds' long label covers the curve.
        ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(title or "the price of open-loop stability", fontsize=11)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
