"""The sweep's client when its connection to the scheduler goes: on an in-process cluster
(one worker thread), with runs that wait for the test's word so that they are in flight
when the connection goes.

A future is resolved by the client's event loop; a client that closed itself (it failed
to reconnect) with a future still pending leaves that future pending for ever, so a
driver that only waits on its futures waits for ever. A future cancelled because the
connection went is not a run's failure: it is submitted again once the client is back,
and counts as no retry.
"""

from __future__ import annotations

import threading
import time

import pytest

from lanekeep.study.sweep import scheduler_lost
from lanekeep.study.sweep_driver import Progress, Sink, drive
from lanekeep.study.sweep_worker import FMUBundle

#: Set by the test to let the runs return; set by a run once it started.
GATE, STARTED = threading.Event(), threading.Event()
#: Seconds within which the driver must notice a closed client: it looks every
#: sweep_driver.POLL (0.1 s) at most; the rest is margin for a loaded machine.
NOTICE = 10.0


class GatedBundle(FMUBundle):
    """A bundle whose runs wait (at most 60 s) for GATE, then return a row."""

    def setup(self, worker=None):
        self.paths = {"controller": "-", "plant": "-"}

    def run(self, task):
        STARTED.set()
        GATE.wait(60.0)
        return {"run_id": task["row"]["run_id"], "completed": True, "error": ""}


class StatusOf:
    """A client whose ``status`` the test sets; everything else is the real client's."""

    def __init__(self, client):
        self._client = client
        self.status = client.status

    def __getattr__(self, name):
        return getattr(self._client, name)


@pytest.fixture
def client():
    from distributed import Client

    GATE.clear()
    STARTED.clear()
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=None) as c:
        yield c
    GATE.set()


def _drive_in_thread(client, runs: int, rows: list, progress: Progress) -> tuple:
    tasks = [{"row": {"run_id": i}} for i in range(runs)]
    out: dict = {}

    def target():
        try:
            drive(client, tasks, GatedBundle({"controller": b"c", "plant": b"p"}),
                  Sink(rows.extend, rows=1), progress, batch=1)
        except BaseException as exc:                 # noqa: BLE001 - the test looks at it
            out["error"] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    assert STARTED.wait(30.0), "no run started"
    return t, out


def test_a_client_that_closed_with_runs_in_flight_ends_the_sweep(client):
    """The client closes itself (as after a failed reconnect) while its futures are still
    pending: the driver stops waiting and raises what `scheduler_lost` recognises."""
    from distributed.client import ClosedClientError

    proxy = StatusOf(client)
    rows: list = []
    t, out = _drive_in_thread(proxy, 3, rows, Progress(3, stream=None))
    proxy.status = "closed"
    t.join(NOTICE)
    alive = t.is_alive()
    GATE.set()                                       # let the run finish either way
    t.join(30.0)
    assert not alive, f"the driver still waited {NOTICE} s after its client closed"
    assert isinstance(out.get("error"), ClosedClientError), out
    assert scheduler_lost(proxy, out["error"]) is not None
    assert rows == []


def test_a_lost_connection_that_comes_back_loses_no_run_and_counts_no_retry(client):
    """The client's connection to the scheduler drops while runs are in flight; distributed
    cancels every future and reconnects: the sweep ends with every row once, and the
    cancelled runs are neither retries nor lost."""
    rows: list = []
    progress = Progress(4, stream=None)
    t, out = _drive_in_thread(client, 4, rows, progress)
    before = client.scheduler_comm
    client.loop.add_callback(before.comm.abort)
    deadline = time.monotonic() + 30.0
    while client.scheduler_comm is before and time.monotonic() < deadline:
        time.sleep(0.005)                            # until the client noticed
    assert client.scheduler_comm is not before, "the client did not notice the abort"
    GATE.set()
    t.join(60.0)
    assert not t.is_alive() and "error" not in out, out
    assert sorted(r["run_id"] for r in rows) == [0, 1, 2, 3]
    assert (progress.retried, progress.lost, progress.done) == (0, 0, 4)
