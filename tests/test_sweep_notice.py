"""A sweep's messages about its cluster: a scheduler without a worker is said so (on
stderr, a quiet sweep too); a local cluster warns about no port."""

from __future__ import annotations

import threading
import time
import warnings

import pytest

from lanekeep.study.sweep_driver import wait_for_workers

#: real Dask schedulers and local clusters: the slow suite (CI runs it)
pytestmark = pytest.mark.slow


def test_a_scheduler_without_a_worker_is_said_so(capsys):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        joined = threading.Timer(2.5, lambda: cluster.scale(1))
        joined.start()
        t0 = time.monotonic()
        try:
            n = wait_for_workers(client, notice_after=1.0, poll=0.1)
        finally:
            joined.cancel()
        took = time.monotonic() - t0
    err = capsys.readouterr().err
    assert n == 1 and 2.0 < took < 30.0
    lines = err.strip().splitlines()
    assert lines[0].startswith("lanekeep: sweep: no Dask worker is connected to the scheduler "
                               "at tcp://127.0.0.1:"), err
    assert "dask worker tcp://127.0.0.1:" in lines[0] and "(waited 1 s)" in lines[0]
    assert lines[-1] == "lanekeep: sweep: 1 worker connected; the runs start"


def test_workers_present_say_nothing(capsys):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        assert wait_for_workers(client, notice_after=0.0) == 1
    assert capsys.readouterr().err == ""


def test_local_cluster_warns_of_no_taken_port():
    """Dask's "Port 8787 is already in use" reached the user when 8787 was taken."""
    import socket

    from lanekeep.study.sweep import local_cluster

    held = socket.socket()
    try:
        held.bind(("127.0.0.1", 8787))
        held.listen()
    except OSError:
        pass                                # taken already: the case itself
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            client, cluster = local_cluster(1)
            client.close()
            cluster.close()
    finally:
        held.close()
    assert not [w for w in seen if "already in use" in str(w.message)], \
        [str(w.message) for w in seen]


@pytest.mark.slow
def test_quiet_sweep_on_an_empty_scheduler_says_so(flavor_fmus, tmp_path):
    """``lanekeep sweep --scheduler ADDR --quiet`` with no worker: a line on stderr within
    a few seconds, then Ctrl-C ends it (130)."""
    import signal
    import subprocess
    import sys

    from distributed import LocalCluster

    pair = flavor_fmus["native"]
    with LocalCluster(n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster:
        proc = subprocess.Popen(
            [sys.executable, "-m", "lanekeep.cli", "sweep", "--samples", "1",
             "--scheduler", cluster.scheduler_address, "--fmus", str(pair["controller"].parent),
             "--out", str(tmp_path / "s.parquet"), "--quiet"],
            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            line = proc.stderr.readline()          # blocks until the notice
            assert line.startswith("lanekeep: sweep: no Dask worker is connected"), line
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 130, err
