"""Where sweep jobs run: in process, on a local process pool or on Dask.

A job is any picklable object with ``index`` (for messages) and ``key`` (a Dask key
prefix), run by ``fn(job)`` (a module-level function, so that it pickles), which
returns the job's records and writes each one, as it finishes, under
``<store>/points/<name>.json`` for the progress bar. experiments.sweeps (chains of
sweep points) and experiments.cascade (the bifurcation diagram's chains) use them.

Interrupts (experiments.interrupts): Ctrl-C or SIGTERM stops the driver within a
fraction of a second; queued jobs are cancelled and the pool's processes
terminated (``terminate``); the workers ignore SIGINT and die with the driver
(``interrupts.worker_init``, the pool's initializer).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import logging
import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

from experiments import interrupts

Record = dict


class Progress:
    """tqdm bar over the points to compute: done, failed, remaining and ETA."""

    def __init__(self, total: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc="sweep", unit="pt", disable=not enabled, smoothing=0.1, dynamic_ncols=True)
        self.seen: set[str] = set()
        self.failed = 0
        self.total = total

    def record(self, rec: Record) -> None:
        if rec["kind"] != "point" or rec["name"] in self.seen:
            return
        self.seen.add(rec["name"])
        self.failed += rec["status"] != "ok"
        self.bar.update(1)
        self.bar.set_postfix(failed=self.failed, remaining=self.total - len(self.seen), refresh=False)

    def poll(self, store: Path, wanted: set[str]) -> None:
        folder = store / "points"
        if not folder.is_dir():
            return
        for f in folder.glob("*.json"):
            if f.stem in wanted and f.stem not in self.seen:
                with contextlib.suppress(json.JSONDecodeError, OSError):
                    self.record(json.loads(f.read_text()))

    def close(self) -> None:
        self.bar.close()


def write_record(store: str | Path, rec: Record) -> None:
    """Write a finished record where the driver's progress bar polls for it
    (``store``/points/<name>.json), atomically (a temporary file, then a rename)."""
    folder = Path(store) / "points"
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{rec['name']}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(rec))
    os.replace(tmp, folder / f"{rec['name']}.json")


def publish(rec: Record, store: str | Path | None, out: list, on_record: Callable | None) -> None:
    """Hand a job's finished record on: to the store's progress files (if any), the
    job's list ``out`` and the caller's ``on_record``."""
    if store is not None:
        write_record(store, rec)
    out.append(rec)
    if on_record is not None:
        on_record(rec)


def run_serial(jobs, progress, collect, fn: Callable) -> None:
    """Run the jobs in process, in order; ``fn(job, on_record=...)`` is the unit of work."""
    for job in jobs:
        collect(fn(job, on_record=progress.record))


def run_futures(futures: dict, wait_any, progress, store, wanted, collect, errors) -> None:
    """Drain futures (concurrent.futures or Dask), polling the store for progress."""
    pending = set(futures)
    while pending:
        finished, pending = wait_any(pending)
        progress.poll(store, wanted)
        for fut in finished:
            try:
                collect(fut.result())
            except Exception as err:  # a lost worker: its chain's unfinished points stay missing
                errors.append(f"chain {futures[fut]}: {type(err).__name__}: {err}")


def run_local(jobs, workers, progress, store, wanted, collect, errors, fn: Callable) -> None:
    # fork: workers inherit the imported modules and CasADi functions (spawn costs ~2 s each).
    ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else None)
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=interrupts.worker_init,
                                  initargs=(os.getpid(),))
    try:
        futures = {pool.submit(fn, job): job.index for job in jobs}

        def wait_any(pending):
            return cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)

        run_futures(futures, wait_any, progress, store, wanted, collect, errors)
    except BaseException:  # Ctrl-C, SIGTERM or a driver error: stop now, not after the running chains
        interrupts.stop_repeating()
        terminate(pool)
        raise
    pool.shutdown(wait=True)


@interrupts.protected
def terminate(pool: cf.ProcessPoolExecutor, grace_s: float = 1.0) -> None:
    """Cancel the queued chains and end the pool's processes: SIGTERM, then SIGKILL
    after ``grace_s`` [s]. (``ProcessPoolExecutor.terminate_workers`` is Python
    3.14+; ``_processes`` is the pid -> Process map it uses.)"""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    deadline = time.monotonic() + grace_s
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)


def run_dask(jobs, workers, scheduler, progress, store, wanted, collect, errors, fn: Callable) -> None:
    try:
        from dask.distributed import Client, LocalCluster, wait
    except ImportError as err:  # pragma: no cover - depends on the install
        raise RuntimeError("the dask backend needs dask.distributed: pip install -e .[distributed]") from err
    with contextlib.ExitStack() as stack:
        cluster = None
        if scheduler:
            client = stack.enter_context(Client(scheduler))
        else:
            cluster = stack.enter_context(LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                       dashboard_address=None, silence_logs=logging.WARNING))
            client = stack.enter_context(Client(cluster))
        futures = {client.submit(fn, job, key=f"{job.key}-{os.getpid()}-{time.time_ns()}", pure=False):
                   job.index for job in jobs}
        stack.callback(cancel_dask, client, list(futures))  # runs first on the way out, also on Ctrl-C

        def wait_any(pending):
            try:
                res = wait(list(pending), timeout=0.5, return_when="FIRST_COMPLETED")
            except TimeoutError:  # dask raises on timeout
                return set(), pending
            return set(res.done), set(res.not_done)

        try:
            run_futures(futures, wait_any, progress, store, wanted, collect, errors)
        except BaseException:
            interrupts.stop_repeating()  # the cluster's close below must not be interrupted
            if cluster is not None:  # else the nanny waits 4 s for a busy worker before it kills it
                kill_local_workers(cluster)
            raise


@interrupts.protected
def kill_local_workers(cluster) -> None:
    """SIGKILL the worker processes of our own LocalCluster (they hold nothing
    unsaved: records are written atomically)."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        with contextlib.suppress(Exception):
            nanny.close_gracefully(reason="sweep interrupted")  # Nanny's "do not restart the worker"
        pid = getattr(nanny, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


@interrupts.protected
def cancel_dask(client, futures: list) -> None:
    """Cancel the chains still queued or running (a no-op for finished ones)."""
    with contextlib.suppress(Exception):
        client.cancel(futures, force=True)
