"""Ctrl-C (SIGINT) and SIGTERM, honoured at any moment of a run or a sweep.

CasADi checks for signals inside IPOPT and CVODES (``PyErr_CheckSignals``) and
turns the KeyboardInterrupt that a handler raises there into an ordinary solver
error (``NonIpopt_Exception_Thrown``, ``CV_RHSFUNC_FAIL``), or loses it; code that
catches that error then goes on (DESIGN.md, "Known pitfalls"). So a signal is
handled in three layers:

1. **A flag.** The handler remembers the signal for the whole process
   (``received()``), so that no later result can hide it.
2. **Raise, and keep raising.** The handler raises ``Interrupted`` (a
   KeyboardInterrupt), which stops the C call that is running at its next signal
   check, and then re-raises every ``REPEAT_S`` seconds (SIGALRM), so that a search
   that swallowed the first one (a Newton retry after a failed integration) is
   stopped at its next check too.
3. **Checks after library calls.** ``check()`` raises ``Interrupted`` whenever the
   flag is set, whatever the library returned; ``experiments.pipeline`` and
   ``experiments.sweeps`` call it after every stage and every point, so an
   interrupted stage is never recorded as failed, and an interrupted point never
   stored.

4. **A watchdog.** A few C calls check no signals at all (CasADi building an IPOPT
   solver: up to 1.5 s at 40 intervals under load), so the Python handler cannot
   run until they return. The C-level handler still writes the signal number to
   the wakeup fd (``signal.set_wakeup_fd``); a watchdog thread reads it and, if the
   run has not ended ``DEADLINE_S`` later, renames the run's partial directory to
   ``.interrupted`` itself (``on_deadline``) and exits with 130. (CasADi releases the
   GIL while it builds, so the thread runs; measured here.)

Code that must finish once the interrupt is being handled (renaming the run
directory to ``.interrupted``) is marked ``@protected``: no signal raises inside
it. A second signal exits at once (exit code 130), leaving the hidden
``.partial-*`` directory that ``python -m experiments clean`` removes.

Sweep workers ignore SIGINT (the driver coordinates: a terminal's Ctrl-C reaches
the whole process group), die on SIGTERM, and die with the driver
(``worker_init``).

Tests inject signals with the environment variable ``SPACETIME_GAIT_TEST_SIGNAL_AT``
(see ``checkpoint``).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
import types
from collections.abc import Callable, Iterator
from typing import TypeVar

EXIT_INTERRUPTED = 130
# [s] period of the repeated raise after a signal. IPOPT and CVODES check for
# signals at least once per iteration / right-hand side evaluation (each well under
# a millisecond here), so 50 ms bounds the extra latency a swallowed raise adds.
REPEAT_S = 0.05
# [s] after a signal, the watchdog ends the run itself if the main thread has not:
# with the exit's own ~0.1 s this keeps every interrupt under the promised 2 s.
DEADLINE_S = 1.5
TEST_HOOK_ENV = "SPACETIME_GAIT_TEST_SIGNAL_AT"
HANDLED = (signal.SIGINT, signal.SIGTERM)

F = TypeVar("F", bound=Callable)


class Interrupted(KeyboardInterrupt):
    """The process received SIGINT or SIGTERM (``signum``)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_received: int | None = None  # the first signal, once one arrived
_committed = False  # the run's result is final: later signals no longer interrupt it
_depth = 0  # nesting of handling()
_previous: dict[int, object] = {}
_protected: set[types.CodeType] = set()


_deadline_actions: list[Callable[[int], None]] = []  # run by the watchdog before its forced exit
_watchdog_lock = threading.Lock()  # held by a rename, so that the watchdog never races one
_wakeup: tuple[int, int] | None = None  # (read, write) ends of the wakeup pipe, once made


def on_deadline(action: Callable[[int], None]) -> Callable[[], None]:
    """Register ``action(signum)`` for the watchdog's forced exit (rename a partial
    run directory); returns the function that unregisters it."""
    _deadline_actions.append(action)
    return lambda: _deadline_actions.remove(action) if action in _deadline_actions else None


def renaming() -> threading.Lock:
    """The lock a rename of a run directory holds (the watchdog waits for it)."""
    return _watchdog_lock


def _watchdog(read_fd: int) -> None:
    while True:
        try:
            data = os.read(read_fd, 64)
        except OSError:
            return
        if not any(b in (int(signal.SIGINT), int(signal.SIGTERM)) for b in data):
            continue  # SIGALRM of the repeated raise
        signum = next(b for b in data if b in (int(signal.SIGINT), int(signal.SIGTERM)))
        end = time.monotonic() + DEADLINE_S
        while time.monotonic() < end:
            time.sleep(0.02)
            if _depth == 0 or _committed:
                break  # the run ended (or finished before the signal): nothing to force
        else:
            with _watchdog_lock:
                if _committed:
                    continue
                os.write(2, b"interrupted: a library call did not return in time; exiting\n")
                # The main thread may run while the directory is renamed under it: what it
                # would print about that (a missing file) is not the run's outcome.
                os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
                for action in list(_deadline_actions):
                    with contextlib.suppress(Exception):
                        action(signum)
                os._exit(EXIT_INTERRUPTED)


def _start_watchdog() -> None:
    global _wakeup
    if _wakeup is None:
        r, w = os.pipe()
        os.set_blocking(w, False)
        _wakeup = (r, w)
        threading.Thread(target=_watchdog, args=(r,), name="interrupt-watchdog", daemon=True).start()
    signal.set_wakeup_fd(_wakeup[1], warn_on_full_buffer=False)


def protected(fn: F) -> F:
    """Mark a function whose body no signal interrupts (a raise is deferred to
    the next ``check()`` outside it)."""
    _protected.add(fn.__code__)
    return fn


def _in_protected(frame: types.FrameType | None) -> bool:
    while frame is not None:
        # A finalizer (__del__, e.g. rerun's RecordingStream) cannot pass an exception on:
        # Python prints it as "Exception ignored in ..." and goes on. The next repeat raises.
        if frame.f_code in _protected or frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _on_signal(signum: int, frame: types.FrameType | None) -> None:
    global _received
    if signum == signal.SIGALRM:
        if _received is None or _committed:
            return
    elif _received is not None:  # the second Ctrl-C / SIGTERM: exit now
        os.write(2, b"interrupted again: exiting at once\n")
        os._exit(EXIT_INTERRUPTED)
    else:
        _received = signum
        if _committed:
            return
        signal.setitimer(signal.ITIMER_REAL, REPEAT_S, REPEAT_S)
    if not _in_protected(frame):
        raise Interrupted(_received)


def received() -> int | None:
    """The signal number received (SIGINT or SIGTERM), or None."""
    return _received


def check() -> None:
    """Raise ``Interrupted`` if a signal arrived (and the result is not final yet).
    Call it after every library call that may have swallowed the interrupt."""
    if _received is not None and not _committed:
        raise Interrupted(_received)


def stop_repeating() -> None:
    """Stop the repeated raise (the interrupt is being handled)."""
    with contextlib.suppress(ValueError):  # not the main thread
        signal.setitimer(signal.ITIMER_REAL, 0.0)


def begin() -> None:
    """A new run starts: raise if a signal arrived since the last one was
    committed, else make signals interrupt again."""
    global _committed
    if _received is not None:
        raise Interrupted(_received)
    _committed = False


def commit() -> None:
    """The run's outcome is final (its directory has its name): a later first
    signal is only remembered, not raised. A second one still exits at once."""
    global _committed
    _committed = True
    stop_repeating()


@contextlib.contextmanager
@protected  # its set-up and its restoring finally block run uninterrupted
def handling() -> Iterator[None]:
    """Install the SIGINT / SIGTERM handlers for the block (main thread only;
    re-entrant; elsewhere a no-op). The previous handlers and state are restored.
    A SIGINT that the process inherited as ignored stays ignored."""
    global _depth, _received, _committed
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _depth == 0:
        _received, _committed = None, False
        for sig in (*HANDLED, signal.SIGALRM):
            if sig == signal.SIGINT and signal.getsignal(sig) == signal.SIG_IGN:
                continue  # ignored by the parent (a background job, `cmd &`): keep ignoring it, as Python does
            _previous[sig] = signal.signal(sig, _on_signal)
        _start_watchdog()
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            stop_repeating()
            signal.set_wakeup_fd(-1)
            for sig, old in _previous.items():
                signal.signal(sig, old)  # type: ignore[arg-type]
            _previous.clear()


# ----------------------------------------------------------------------------- sweep workers

PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCHDOG_S = 0.5  # [s] how often a worker checks that its driver is alive
_worker_ready = False


def worker_init(driver_pid: int) -> None:
    """Set up a sweep worker process (ProcessPoolExecutor initializer, or the first
    task in a Dask worker): ignore SIGINT, die on SIGTERM, and die with the driver
    (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, and a watchdog thread that polls
    ``os.getppid()`` where prctl is missing or the worker was not forked by it)."""
    global _worker_ready, _received, _committed, _depth
    if _worker_ready:
        return
    _worker_ready = True
    _received, _committed, _depth = None, False, 0  # state inherited through fork
    _previous.clear()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
    if os.getppid() != driver_pid:
        return  # a remote worker (its parent is a Dask nanny): the scheduler manages it
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != driver_pid:  # the driver died before prctl took effect
        os._exit(1)

    def watchdog() -> None:
        while True:
            time.sleep(WATCHDOG_S)
            if os.getppid() != driver_pid:
                os._exit(1)

    threading.Thread(target=watchdog, name="driver-watchdog", daemon=True).start()


# ----------------------------------------------------------------------------- test hook


def checkpoint(name: str) -> None:
    """Test hook: with ``SPACETIME_GAIT_TEST_SIGNAL_AT=name[@delay_s][:SIGTERM]``, send
    this process SIGINT (or SIGTERM) ``delay_s`` seconds after reaching point
    ``name`` (0: at once), from a thread, and print ``test-signal <name> <epoch s>``
    to stderr just before. Does nothing when the variable is unset."""
    spec = os.environ.get(TEST_HOOK_ENV)
    if not spec:
        return
    where, _, signame = spec.partition(":")
    point, _, delay = where.partition("@")
    if point != name:
        return
    os.environ.pop(TEST_HOOK_ENV)  # once
    sig = signal.Signals[signame or "SIGINT"]
    pid = os.getpid()

    def send() -> None:
        time.sleep(float(delay or 0.0))
        os.write(2, f"test-signal {name} {time.time():.6f}\n".encode())
        os.kill(pid, sig)

    if float(delay or 0.0) == 0.0:
        send()
    else:
        threading.Thread(target=send, daemon=True).start()
