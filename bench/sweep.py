"""Benchmark: sweep throughput with 1 and 2 Dask workers, and peak memory per worker.

Run:  .venv/bin/python bench/sweep.py

A sweep of the paper's scenario (20 s of driving per run, all factors varied), 6
samples x 4 controllers = 24 runs, on a fresh LocalCluster of 1 and of 2 worker
processes in this process. Throughput counts from the first submitted run to the last
result (worker start-up excluded: the cluster is up before the clock starts). Peak
memory is each worker process's maximum resident set (getrusage) after the sweep.
"""

from __future__ import annotations

import os
import platform
import resource
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from lanekeep.fmi.build import build_all  # noqa: E402
from lanekeep.study.sweep import local_cluster, plan, run_sweep  # noqa: E402


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    specs = plan("paper", 6, seed=1)
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_all(Path(tmp), ROOT)
        for n in (1, 2):
            client, cluster = local_cluster(n)
            try:
                client.run(os.getpid)                     # workers up
                t0 = time.perf_counter()
                df = run_sweep(specs, fmus["controller"], fmus["plant"], client=client,
                               progress=False)
                wall = time.perf_counter() - t0
                mem = list(client.run(peak_rss_mib).values())
            finally:
                client.close()
                cluster.close()
            res[n] = (len(df) / wall, wall, max(mem))
    print(f"# bench/sweep.py  (python {platform.python_version()}, {len(specs)} runs of "
          "20 s, paper scenario)\n")
    print("| workers | wall [s] | runs/s | speed-up | peak RSS per worker [MiB] |")
    print("| --- | --- | --- | --- | --- |")
    for n, (rate, wall, mem) in res.items():
        print(f"| {n} | {wall:.1f} | {rate:.2f} | {rate / res[1][0]:.2f} | {mem:.0f} |")


if __name__ == "__main__":
    main()
