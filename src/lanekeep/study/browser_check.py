"""Open an HTML report in headless Chromium (Debian's ``chromium`` package), offline.

Used by the tests and by ``bench/report_check.py``: every host name is made unresolvable
(``--host-resolver-rules``), so a page that needed the network would miss it; the console
is logged to stderr (``--enable-logging=stderr``), where a console message or an uncaught
error appears as a ``CONSOLE`` line.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time

#: the flags every run gets: headless, no sandbox (root), nothing in the background
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-logging=stderr", "--v=0", "--host-resolver-rules=MAP * ~NOTFOUND",
         "--window-size=1400,2000")


def chromium_path() -> str | None:
    """Chromium's executable, or None when it is not installed."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def open_page(url: str, *extra: str, timeout: float = 180.0) -> tuple[str, str, float]:
    """Open ``url`` with :data:`FLAGS` and ``extra`` (e.g. ``--dump-dom``, ``--screenshot=F``)
    in a fresh profile: ``(stdout, stderr, seconds)``. RuntimeError when Chromium is
    missing or exits non-zero."""
    exe = chromium_path()
    if exe is None:
        raise RuntimeError("chromium is not installed (apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="lanekeep_chromium_") as profile:
        t0 = time.monotonic()
        res = subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", *extra, url],
                             capture_output=True, text=True, timeout=timeout)
        took = time.monotonic() - t0
    if res.returncode != 0:
        raise RuntimeError(f"chromium exited {res.returncode}: {res.stderr[-2000:]}")
    return res.stdout, res.stderr, took


def console_lines(log: str) -> list[str]:
    """The console messages and uncaught errors in Chromium's log."""
    return [ln for ln in log.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
