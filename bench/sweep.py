"""Benchmark: sweep throughput with 1 and 2 Dask workers, on a LocalCluster and on a real
scheduler with ``dask worker`` processes, and peak memory per worker.

Run:  .venv/bin/python bench/sweep.py

A sweep of the paper's scenario (20 s of driving per run, all factors varied), 6
samples x 4 controllers = 24 runs, streamed to a dataset folder as ``lanekeep sweep``
does, on

* a fresh LocalCluster of 1 and of 2 worker processes in this process, and
* a real cluster on the loopback: ``python -m dask scheduler`` and 1 or 2
  ``python -m dask worker ADDRESS --nthreads 1`` processes, each in its own folder; the
  FMUs reach them as bytes (the worker plugin), not as a path.

Throughput counts from the call of ``run_sweep`` (the FMUs' bytes registered on the
workers, the tasks submitted) to the last row on disk; worker start-up is excluded
(the workers are up before the clock starts). Peak memory is each worker process's
maximum resident set (getrusage) after the sweep.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from lanekeep.fmi.build import build_all  # noqa: E402
from lanekeep.study.sweep import local_cluster, plan, run_sweep  # noqa: E402


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def timed(client, specs, fmus, out: Path) -> tuple[float, float, float]:
    """(runs/s, wall s, peak RSS MiB of the largest worker) of one sweep on ``client``."""
    t0 = time.perf_counter()
    df = run_sweep(specs, fmus["controller"], fmus["plant"], client=client, progress=False,
                   out=out)
    wall = time.perf_counter() - t0
    mem = list(client.run(peak_rss_mib).values())
    return len(df) / wall, wall, max(mem)


def real_cluster(n: int, tmp: Path):
    """``(address, processes)``: a scheduler and ``n`` single-threaded workers."""
    env = dict(os.environ)                 # the workers import the lanekeep this runs
    procs = []
    sched = tmp / f"scheduler{n}.json"
    procs.append(subprocess.Popen(
        [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(sched)], cwd=tmp, env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
    deadline = time.monotonic() + 60
    while not sched.exists() or not sched.read_text().strip():
        if time.monotonic() > deadline:
            raise RuntimeError("the scheduler did not start")
        time.sleep(0.1)
    time.sleep(0.2)
    address = json.loads(sched.read_text())["address"]
    for i in range(n):
        w = tmp / f"cluster{n}_worker{i}"
        w.mkdir()
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
             "--no-dashboard", "--host", "127.0.0.1", "--local-directory", str(w),
             "--death-timeout", "30"], cwd=w, env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True))
    return address, procs


def stop(procs) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(10)


def main() -> None:
    from distributed import Client

    specs = plan("paper", 6, seed=1)
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fmus = build_all(tmp / "fmus", ROOT)
        for n in (1, 2):
            client, cluster = local_cluster(n)
            try:
                client.run(os.getpid)                     # workers up
                res[("LocalCluster", n)] = timed(client, specs, fmus, tmp / f"local{n}")
            finally:
                client.close()
                cluster.close()
        for n in (1, 2):
            address, procs = real_cluster(n, tmp)
            try:
                with Client(address, timeout=60) as client:
                    client.wait_for_workers(n, timeout=60)
                    res[("dask scheduler", n)] = timed(client, specs, fmus, tmp / f"real{n}")
            finally:
                stop(procs)
    load = os.getloadavg()[0]
    print(f"# bench/sweep.py  (python {platform.python_version()}, {len(specs)} runs of "
          f"20 s, paper scenario, {os.cpu_count()} cores, load average {load:.1f})\n")
    print("| cluster | workers | wall [s] | runs/s | speed-up | peak RSS per worker [MiB] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for (kind, n), (rate, wall, mem) in res.items():
        base = res[(kind, 1)][0]
        print(f"| {kind} | {n} | {wall:.1f} | {rate:.2f} | {rate / base:.2f} | {mem:.0f} |")


if __name__ == "__main__":
    main()
