"""The client side of a sweep on Dask: ship the FMUs, feed the runs, stream the rows.

:func:`drive` submits the runs in Dask tasks of a few runs each
(:func:`lanekeep.study.sweep_worker.run_batch`; :func:`batch_size`: a native run costs
about what Dask spends on a task, so one run per task would halve the throughput) in a
bounded window (a few tasks per worker thread, so a 100,000-run sweep does not put
100,000 tasks on the scheduler at once, and an interrupted client has little to cancel),
hands each finished row to a sink as it arrives, and reports :class:`Progress`.

Failures: a run whose step the FMUs refused is a row (``completed`` false, ``error``
its reason), written as any other. A *task* that raised (a worker without the FMUs'
run-time, a broken archive) or that the scheduler gave up on (``KilledWorker``: its
workers died repeatedly) has each of its runs resubmitted alone under a new key (so
one bad run does not take its batch with it), up to ``retries`` times (each resubmitted
task counted as *retried*); after that the run is *lost*: no row, the sweep ends with
:class:`~lanekeep.errors.SweepError` naming the first reasons, and a resumed sweep
reruns it. A task whose worker died once is rerun by the scheduler under the same key,
invisibly to the client; the progress line counts the workers that left instead.

The scheduler lost: distributed cancels every future of a client that lost its
connection and tries to reconnect. Those runs are held (no retry counted) and submitted
again, under new keys, once the client is back; nothing is submitted meanwhile. A client
that gave up (it closed itself) resolves no future any more, pending ones included, so
the driver looks at the client's status between its looks at the finished tasks and
raises ``ClosedClientError`` (:func:`lanekeep.study.sweep.scheduler_lost` makes it a
:class:`~lanekeep.errors.SchedulerLost`) instead of waiting for ever.
"""

from __future__ import annotations

import collections
import logging
import math
import sys
import threading
import time
from collections.abc import Callable

from lanekeep.errors import SweepError

log = logging.getLogger(__name__)


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    s = round(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else \
        f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class Progress:
    """Counts of a sweep and the line that reports them.

    ``done`` counts the rows on disk (or held) including those of earlier sessions
    (``session`` those of this one),
    ``failed`` the rows of runs the FMUs stopped, ``retried`` the resubmitted tasks,
    ``lost`` the tasks given up. The rate is over the rows of the last ``window``
    seconds of this session; time left = runs left / rate.

    Parameters
    ----------
    total : int
        Runs planned.
    done : int
        Rows already on disk (a resumed sweep).
    stream : file, optional
        Where lines go (default ``sys.stderr``); None for silence.
    every : float
        Seconds between log lines (without a tty) or bar refreshes.
    bar : bool, optional
        tqdm bar with the counts as postfix; default: when ``stream`` is a tty.
    """

    def __init__(self, total: int, done: int = 0, *, stream=sys.stderr, every: float = 10.0,
                 bar: bool | None = None, window: float = 60.0) -> None:
        self.total, self.done, self.failed, self.retried, self.lost = total, done, 0, 0, 0
        self.session = 0
        self.workers, self.workers_lost = 0, 0
        self.stream, self.every, self.window = stream, every, window
        self.t0 = time.monotonic()
        self._stamps: collections.deque = collections.deque()
        self._last = self.t0
        use_bar = bar if bar is not None else bool(stream is not None and
                                                   getattr(stream, "isatty", lambda: False)())
        self._bar = None
        if use_bar and stream is not None:
            from tqdm import tqdm
            self._bar = tqdm(total=total, initial=done, desc="sweep", unit="run", file=stream,
                             bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")

    def rate(self) -> float:
        """Rows per second of this session over the last ``window`` s (over the session
        while it is younger): a stalled cluster shows its rate falling to 0."""
        now = time.monotonic()
        while self._stamps and now - self._stamps[0] > self.window:
            self._stamps.popleft()
        span = min(now - self.t0, self.window)
        return len(self._stamps) / span if span > 0 else 0.0

    def row(self, row: dict) -> None:
        self.done += 1
        self.session += 1
        self.failed += not row.get("completed", True)
        self._stamps.append(time.monotonic())
        if self._bar is not None:
            self._bar.update(1)
        self._maybe()

    def retry(self) -> None:
        self.retried += 1
        self._maybe()

    def lose(self) -> None:
        self.lost += 1
        self._maybe()

    def counts(self) -> str:
        """``failed, retried, lost; rate, time left, workers`` (the bar's postfix)."""
        r = self.rate()
        left = 0.0 if self.done >= self.total else \
            (self.total - self.done) / r if r > 0 else float("inf")
        w = f", {self.workers} workers" if self.workers else ""
        w += f" ({self.workers_lost} left)" if self.workers_lost else ""
        return (f"{self.failed} failed, {self.retried} retried, {self.lost} lost; "
                f"{r:.2f} runs/s, {_hms(left)} left{w}")

    def line(self) -> str:
        """The whole report, e.g. ``120/400 runs done, 2 failed, ... 1m27s left``."""
        return (f"{self.done}/{self.total} runs done ({self.session} in this session), "
                f"{self.counts()}")

    def _maybe(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.stream is None or (not force and now - self._last < self.every):
            return
        self._last = now
        if self._bar is not None:
            self._bar.set_postfix_str(self.counts(), refresh=True)
        else:
            print(f"sweep: {self.line()}", file=self.stream, flush=True)

    def tick(self) -> None:
        """A periodic report without a new row (e.g. after a worker count update)."""
        self._maybe()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.stream is not None:
            print(f"sweep: {self.line()}", file=self.stream, flush=True)


class Sink:
    """Rows in batches: ``flush(rows)`` after ``rows`` rows, or ``seconds`` s after the
    last flush (checked at each row and, between :meth:`start` and :meth:`stop`, by a
    thread of its own, so a stalled cluster does not hold finished rows in memory)."""

    def __init__(self, flush: Callable[[list], object], rows: int = 500,
                 seconds: float = 30.0) -> None:
        if rows < 1 or seconds <= 0:
            raise ValueError(f"a part needs rows >= 1 and seconds > 0, got {rows}, {seconds}")
        self._flush, self.rows, self.seconds = flush, rows, seconds
        self.buf: list = []
        self._t = time.monotonic()
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    def add(self, row: dict) -> None:
        with self._lock:
            self._raise()
            self.buf.append(row)
            if len(self.buf) >= self.rows or time.monotonic() - self._t >= self.seconds:
                self._write()

    def flush(self) -> None:
        """Hand the buffer over; it is emptied only once that returned (an interrupt
        while a part is written leaves the rows for the next flush)."""
        with self._lock:
            self._raise()
            self._write()

    def _write(self) -> None:
        self._t = time.monotonic()
        if self.buf:
            self._flush(list(self.buf))
            self.buf = []

    def _raise(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def _run(self) -> None:
        while not self._stop.wait(min(1.0, self.seconds / 4)):
            with self._lock:
                if self.buf and time.monotonic() - self._t >= self.seconds:
                    try:
                        self._write()
                    except Exception as exc:          # noqa: BLE001 - raised in the caller
                        self._error = exc
                        return

    def start(self) -> None:
        """Flush on time from a background thread too."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="lanekeep-sink",
                                            daemon=True)
            self._thread.start()

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None


def register(client, bundle, attempts: int = 3, pause: float = 1.0) -> None:
    """Register ``bundle`` on every worker, present and future.

    The scheduler stores the plugin, then broadcasts it; a worker that dies meanwhile
    fails the broadcast with a connection error although the plugin is stored (and the
    survivors have it). Such a registration is repeated (an equal bundle replaces
    itself); a worker refusing the bundle (a digest mismatch) raises at once.
    """
    for attempt in range(attempts):
        try:
            client.register_plugin(bundle, name=bundle.name)
            return
        except OSError as exc:                    # CommClosedError is one
            if attempt == attempts - 1:
                raise SweepError(f"the FMUs could not be sent to the workers: {exc}") from exc
            time.sleep(pause)


#: Seconds a sweep waits for its scheduler's first worker before it says so.
NO_WORKER_NOTICE = 5.0


def say(message: str) -> None:
    """``message`` on stderr, above a progress bar if one is drawn (not through it)."""
    from tqdm import tqdm

    tqdm.write(message, file=sys.stderr)


def wait_for_workers(client, notice_after: float = NO_WORKER_NOTICE,
                     poll: float = 0.5) -> int:
    """Return the number of workers once ``client``'s scheduler has one; after
    ``notice_after`` s without any, say on stderr what the sweep waits for (always, a
    ``--quiet`` sweep too), and say again when one has come."""
    from lanekeep.system.interrupt import deferred_sigint

    t0 = time.monotonic()
    told = False
    while True:
        # Ctrl-C is taken between polls, not inside distributed's call to the scheduler
        # (an interrupt there could leave the client waiting on its event loop)
        with deferred_sigint() as sig:
            n = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        if sig.pending:
            raise KeyboardInterrupt
        if n:
            break
        if not told and time.monotonic() - t0 >= notice_after:
            addr = getattr(client.scheduler, "address", "?")
            say(f"lanekeep: sweep: no Dask worker is connected to the scheduler at {addr} "
                f"(waited {notice_after:g} s); the runs wait for one to join (start one "
                f"with `dask worker {addr}`; Ctrl-C stops)")
            told = True
        time.sleep(poll)
    if told:
        say(f"lanekeep: sweep: {n} worker{'s' if n > 1 else ''} connected; the runs start")
    return n


#: Longest wait (s) for a finished task before the client's status is looked at again.
POLL = 0.1

#: Most runs in one Dask task.
MAX_BATCH = 32


def batch_size(runs: int, threads: int, cap: int = MAX_BATCH) -> int:
    """Runs per Dask task: ``ceil(runs / (4 threads))`` within ``[1, cap]``.

    Dask spends about 4 ms on a task (scheduling, two messages, the result's
    serialisation), as much as a 20 s run of the native pair; a batch of ``cap`` runs
    brings that to about one per cent. The batch is smaller for a short sweep, so that every
    worker thread still gets about four tasks and none waits at the end.
    """
    if runs < 1:
        return 1
    return max(1, min(cap, math.ceil(runs / (4 * max(1, threads)))))


def _connection_lost(fut) -> bool:
    """Whether the cancelled ``fut`` was cancelled because its client lost the scheduler
    (distributed's reason ``scheduler-connection-lost``); called while the client runs."""
    from distributed.client import FutureCancelledError

    try:
        fut.result()
    except FutureCancelledError as exc:
        return getattr(exc, "reason", None) == "scheduler-connection-lost"
    except Exception:                             # noqa: BLE001 - another outcome
        return False
    return False


def drive(client, tasks: list[dict], bundle, sink: Sink, progress: Progress, *,
          retries: int = 2, window: int | None = None, key_prefix: str = "lanekeep",
          max_lost: int = 20, batch: int | None = None,
          notice_after: float = NO_WORKER_NOTICE) -> None:
    """Run ``tasks`` on ``client``'s cluster with the FMUs of ``bundle``.

    Registers ``bundle`` (a :class:`~lanekeep.study.sweep_worker.FMUBundle`) as a worker
    plugin, submits the runs ``batch`` to a Dask task (default: :func:`batch_size` of the
    cluster when this starts), keeps at most ``window`` tasks in flight (default: 4 per
    worker thread, at least 16, updated every 5 s as workers come and go), and gives every
    row to ``sink`` as it arrives. The sink is flushed and the unfinished tasks cancelled
    however this returns (an interrupt included). A scheduler without a worker is waited
    for, and said so after ``notice_after`` s (:func:`wait_for_workers`).
    """
    from distributed import as_completed
    from distributed.client import ClosedClientError

    from lanekeep.study.sweep_worker import run_batch

    if batch is not None and (not isinstance(batch, int) or batch < 1):
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    register(client, bundle)
    wait_for_workers(client, notice_after)
    limit = [window or 16]
    todo = collections.deque(tasks)
    inflight: dict = {}
    parked: list = []            # (group, attempt) cancelled while the client was away
    reasons: list[str] = []
    ac = as_completed()
    seen_workers: set = set()
    last_info = [0.0]
    threads = [1]
    returns = [0]                # times the client came back to its scheduler

    def status() -> str:
        return getattr(client, "status", "running")

    def submit(group: list[dict], attempt: int) -> None:
        rid = group[0]["row"]["run_id"]
        key = f"{key_prefix}-{rid}" + (f"+{len(group) - 1}" if len(group) > 1 else "") \
            + (f"-retry{attempt}" if attempt else "") \
            + (f"-back{returns[0]}" if returns[0] else "")
        fut = client.submit(run_batch, group, bundle.name, key=key, pure=False)
        inflight[fut.key] = (fut, group, attempt)
        ac.add(fut)

    def refill() -> None:
        if status() != "running":                 # submitted later, not buffered
            return
        if parked:                                # back on the scheduler (or another)
            returns[0] += 1
            register(client, bundle)
            while parked:
                submit(*parked.pop())
        while todo and len(inflight) < limit[0]:
            submit([todo.popleft() for _ in range(min(size, len(todo)))], 0)

    def workers() -> None:
        if time.monotonic() - last_info[0] < 5.0 or status() != "running":
            return
        last_info[0] = time.monotonic()
        info = client.scheduler_info(n_workers=-1).get("workers", {})
        now = set(info)
        threads[0] = sum(w.get("nthreads", 1) for w in info.values())
        if window is None:                    # the window follows the cluster's size
            limit[0] = max(16, 4 * threads[0])
        progress.workers_lost += len(seen_workers - now)
        seen_workers.clear()
        seen_workers.update(now)
        progress.workers = len(now)

    def finished() -> list:
        """The futures done since the last call, waiting for one; ClosedClientError once
        the client closed (it resolves none of its futures from then on)."""
        # as_completed notifies this condition as each future finishes (its own
        # iterator waits on it the same way); a plain pause where it has none
        cond = getattr(ac, "thread_condition", None)
        while True:
            done = ac.next_batch(block=False)
            if done or (status() == "running" and (parked or not inflight)):
                return done                       # (the caller submits what waits)
            if status() not in ("running", "connecting", "newly-created"):
                raise ClosedClientError(f"the client is {status()} with "
                                        f"{len(inflight) + len(parked)} tasks unfinished")
            if cond is None:
                time.sleep(POLL / 10)
                continue
            with cond:
                if not ac.has_ready():
                    cond.wait(POLL)

    def handle(fut) -> None:
        _, group, attempt = inflight.pop(fut.key)
        if fut.status == "finished":
            for row in fut.result():
                sink.add(row)
                progress.row(row)
        elif fut.status == "cancelled" and (status() != "running" or _connection_lost(fut)):
            parked.append((group, attempt))       # the connection went: not the run's fault
        else:
            try:
                exc = fut.exception() if fut.status == "error" else None
                why = f"{type(exc).__name__}: {exc}" if exc is not None else fut.status
            except Exception as e:                    # noqa: BLE001 - cancelled
                why = f"{type(e).__name__}: {e}"
            for task in group:                        # each run alone from here
                if attempt < retries:
                    progress.retry()
                    submit([task], attempt + 1)
                    continue
                progress.lose()
                reasons.append(f"run {task['row']['run_id']}: {why}")
                if len(reasons) >= max_lost:
                    raise SweepError(f"{len(reasons)} runs failed on the cluster after "
                                     f"{retries} retries each (first: {reasons[0]}); the "
                                     "sweep stops")
        fut.release()

    try:
        sink.start()
        workers()
        size = batch or batch_size(len(tasks), threads[0])
        refill()
        while inflight or parked or todo:
            for fut in finished():
                handle(fut)
            workers()
            refill()
            progress.tick()
        if reasons:
            raise SweepError(f"{len(reasons)} runs failed on the cluster after {retries} "
                             f"retries each and have no row: " + "; ".join(reasons[:3]))
    finally:
        try:
            sink.stop()
            sink.flush()
        finally:
            try:
                pending = [f for f, _, _ in inflight.values()]
                if pending and status() == "running":
                    client.cancel(pending)      # (a client without its scheduler cannot)
            except Exception as exc:          # noqa: BLE001 - the scheduler may be gone
                log.warning("the unfinished runs could not be cancelled: %s", exc)
            finally:
                progress.close()
