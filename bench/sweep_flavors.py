"""Benchmark: sweep throughput of the native and the pythonfmu pair with 1 and 2 Dask
workers, and peak memory per worker (issue 11's goal: native >= 50x pythonfmu per worker).

Run:  .venv/bin/python bench/sweep_flavors.py [--native-samples N]

A sweep of the paper's scenario (20 s of driving per run, all factors varied): for the
pythonfmu pair 10 samples x 4 controllers = 40 runs, for the native pair 300 x 4 = 1200
(the same first draws: more runs, so that each flavor's clock runs for several
seconds), on a fresh LocalCluster of 1 and of 2 worker processes in this process.
Throughput counts from the first submitted run to the last result, in the steady state of
a sweep: worker start-up is excluded, for both flavors alike. Before the clock starts the
cluster is up, each worker has imported the co-simulation master and built its C step
loop (``warm_up``), and a sweep of 4 runs per worker has given each worker its FMU pair
(the bundle's extraction and the first instantiation: for the pythonfmu pair the slave's
imports, about a second per worker, which a sweep pays once). Peak memory is each worker
process's maximum resident set (getrusage) after the sweep.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from lanekeep.fmi.build import build_all  # noqa: E402
from lanekeep.fmi.flavors import build_native_pair  # noqa: E402
from lanekeep.study.sweep import local_cluster, plan, run_sweep  # noqa: E402


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def warm_up() -> str:
    """A worker's start-up: the master imported, the C step loop built (or why not)."""
    from lanekeep.system import cosim  # noqa: F401
    from lanekeep.system.native_loop import library, unavailable_reason

    return "C loop" if library() is not None else unavailable_reason()


def measure(specs, pair, n: int) -> tuple[float, float, float]:
    """(runs/s, wall s, peak RSS MiB) of ``specs`` on ``pair`` with ``n`` workers."""
    client, cluster = local_cluster(n)
    try:
        client.run(os.getpid)                     # workers up
        loops = set(client.run(warm_up).values())
        if loops != {"C loop"}:
            print(f"note: the workers run the Python loop: {loops}")
        run_sweep(specs[:4 * n], pair["controller"], pair["plant"], client=client,
                  progress=False, batch=1)        # every worker gets its FMU pair
        t0 = time.perf_counter()
        df = run_sweep(specs, pair["controller"], pair["plant"], client=client,
                       progress=False)
        wall = time.perf_counter() - t0
        mem = list(client.run(peak_rss_mib).values())
    finally:
        client.close()
        cluster.close()
    return len(df) / wall, wall, max(mem)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--native-samples", type=int, default=300)
    ap.add_argument("--python-samples", type=int, default=10)
    args = ap.parse_args(argv)
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        pairs = {"native": build_native_pair(Path(tmp) / "native", cross=False),
                 "python": build_all(Path(tmp) / "python", ROOT)}
        samples = {"native": args.native_samples, "python": args.python_samples}
        for flavor, pair in pairs.items():
            specs = plan("paper", samples[flavor], seed=1)
            for n in (1, 2):
                res[flavor, n] = (len(specs), *measure(specs, pair, n))
    print(f"# bench/sweep.py  (python {platform.python_version()}, runs of 20 s, paper "
          "scenario, all factors)\n")
    print("| pair | workers | runs | wall [s] | runs/s | runs/s per worker | speed-up | "
          "peak RSS per worker [MiB] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for (flavor, n), (runs, rate, wall, mem) in res.items():
        print(f"| {flavor} | {n} | {runs} | {wall:.1f} | {rate:.2f} | {rate / n:.2f} | "
              f"{rate / res[flavor, 1][1]:.2f} | {mem:.0f} |")
    for n in (1, 2):
        print(f"\nnative / pythonfmu runs/s with {n} worker(s): "
              f"{res['native', n][1] / res['python', n][1]:.0f}x")


if __name__ == "__main__":
    main()
