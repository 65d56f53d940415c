"""Dask scheduler addresses: checked before a sweep does any work.

Light on purpose (no dask, numpy or walker import), so that the CLI refuses a bad
``--scheduler`` within a second of starting.
"""

from __future__ import annotations

import re
import socket


class SchedulerError(ValueError):
    """A --scheduler address that is malformed or where nothing answers."""


_SCHEDULER = re.compile(
    r"^(?:(?P<proto>tcp|tls|ws|wss)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>\d{1,5})$"
)
SCHEDULER_TIMEOUT_S = 2.0  # [s] to open a TCP connection to the scheduler; a local one answers in < 10 ms


def check_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> None:
    """Raise SchedulerError unless ``address`` is ``[tcp|tls|ws|wss://]host:port`` and
    a TCP connection to it opens within ``timeout`` [s]. Called before the sweep
    directory is created, so that a dead scheduler fails in seconds (dask's own
    connect timeout is 30 s) and leaves nothing behind."""
    m = _SCHEDULER.match(address.strip())
    if not m or not 0 < int(m["port"]) < 65536:
        raise SchedulerError(f"{address!r}: expected a dask scheduler address [tcp://]HOST:PORT, "
                             "e.g. tcp://127.0.0.1:8786")
    host = m["host"].strip("[]")
    try:
        socket.create_connection((host, int(m["port"])), timeout=timeout).close()
    except OSError as err:
        why = "timed out" if isinstance(err, TimeoutError) else (err.strerror or str(err))
        raise SchedulerError(f"{address}: no dask scheduler answers ({why} within {timeout:g} s)") from None
