"""Ctrl-C during a co-simulation: deferred while inside an FMI call, then a clean stop.

Python runs a signal handler in the main thread at the next bytecode, and during
``fmi2DoStep`` of a pythonfmu FMU that bytecode is the slave's, so the default handler
raises KeyboardInterrupt *inside the FMU*: pythonfmu 0.7 turns it into fmi2Fatal and the
process later crashes freeing the instance (issue 12, item 8). While a run is in
progress, :func:`deferred_sigint` replaces the handler by one that only records the
signal; the master checks :attr:`Deferred.pending` between communication steps, stops
there and raises :class:`~lanekeep.errors.Interrupted` with what was computed.

Outside the main thread (Dask workers) signals cannot be handled and nothing changes.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager


class Deferred:
    """The state of one deferral: whether SIGINT arrived."""

    def __init__(self) -> None:
        self.pending = False

    def _handler(self, signum, frame) -> None:   # noqa: ARG002 - signal handler signature
        self.pending = True


@contextmanager
def deferred_sigint():
    """Record SIGINT instead of raising while the block runs; restore the handler after.

    Yields
    ------
    Deferred
        ``pending`` is True once SIGINT arrived.
    """
    d = Deferred()
    if threading.current_thread() is not threading.main_thread():
        yield d
        return
    try:
        old = signal.signal(signal.SIGINT, d._handler)
    except (ValueError, OSError):         # not the main interpreter thread
        yield d
        return
    try:
        yield d
    finally:
        signal.signal(signal.SIGINT, old)
