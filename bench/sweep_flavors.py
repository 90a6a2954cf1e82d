"""Benchmark: sweep throughput of the native and the pythonfmu pair with 1 and 2 Dask
workers, and peak memory per worker (issue 11's goal: native >= 50x pythonfmu per worker).

Run:  .venv/bin/python bench/sweep_flavors.py [--rounds R] [--native-samples N]
      [--python-samples M]

A sweep of the paper's scenario (20 s of driving per run, all factors varied): per round
the native pair runs 150 samples x 4 controllers = 600 runs and the pythonfmu pair 5 x 4
= 20 (the same first draws: more native runs, so that each clock runs for a few seconds).
For 1 and for 2 worker processes, one LocalCluster in this process serves both flavors
in ``rounds`` interleaved rounds (native, pythonfmu, native, ...), so that a change of the
machine's speed during the benchmark (this VM's varies by tens of per cent over minutes)
falls on both alike; each round's ratio compares runs a few seconds apart, and the
table gives the median over rounds and their range.

Throughput counts from the first submitted run to the last result, in the steady state
of a sweep: before the clock, the workers have imported the co-simulation master and built
its C step loop (``warm_up``), and before each round a sweep of 4 runs per worker has
given every worker its FMU pair of that flavor (a worker keeps one pair per thread, so a
round of the other flavor frees it; the first instantiation of the pythonfmu pair in a
worker, with the slave's imports, about a second, is paid here once). Peak memory is
each worker process's maximum resident set (getrusage) at the end, with both pairs having
run in it.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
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


def rate(client, specs, pair, n: int) -> float:
    """runs/s of ``specs`` on ``pair``, after a sweep of 4 runs per worker."""
    run_sweep(specs[:4 * n], pair["controller"], pair["plant"], client=client,
              progress=False, batch=1)            # every worker gets its FMU pair
    t0 = time.perf_counter()
    df = run_sweep(specs, pair["controller"], pair["plant"], client=client, progress=False)
    return len(df) / (time.perf_counter() - t0)


def measure(specs: dict, pairs: dict, n: int, rounds: int) -> tuple[dict, float]:
    """({flavor: [runs/s per round]}, peak RSS MiB) with ``n`` workers."""
    client, cluster = local_cluster(n)
    try:
        client.run(os.getpid)                     # workers up
        loops = set(client.run(warm_up).values())
        if loops != {"C loop"}:
            print(f"note: the workers run the Python loop: {loops}")
        rates: dict[str, list[float]] = {f: [] for f in pairs}
        for _ in range(rounds):
            for flavor, pair in pairs.items():
                rates[flavor].append(rate(client, specs[flavor], pair, n))
        mem = max(client.run(peak_rss_mib).values())
    finally:
        client.close()
        cluster.close()
    return rates, mem


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--native-samples", type=int, default=150)
    ap.add_argument("--python-samples", type=int, default=5)
    args = ap.parse_args(argv)
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        pairs = {"native": build_native_pair(Path(tmp) / "native", cross=False),
                 "python": build_all(Path(tmp) / "python", ROOT)}
        specs = {"native": plan("paper", args.native_samples, seed=1),
                 "python": plan("paper", args.python_samples, seed=1)}
        for n in (1, 2):
            res[n] = measure(specs, pairs, n, args.rounds)
    print(f"# bench/sweep_flavors.py  (python {platform.python_version()}, runs of 20 s, "
          f"paper scenario, all factors, {args.rounds} interleaved rounds)\n")
    print("| workers | pair | runs per round | runs/s per worker: median (range over rounds) "
          "| native / pythonfmu per round: median (range) | peak RSS per worker [MiB] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for n, (rates, mem) in res.items():
        ratios = [a / b for a, b in zip(rates["native"], rates["python"])]
        for flavor in pairs:
            per = [r / n for r in rates[flavor]]
            ratio = (f"**{statistics.median(ratios):.0f}×** ({min(ratios):.0f}-"
                     f"{max(ratios):.0f})") if flavor == "native" else ""
            print(f"| {n} | {flavor} | {len(specs[flavor])} | {statistics.median(per):.1f} "
                  f"({min(per):.1f}-{max(per):.1f}) | {ratio} | {mem:.0f} |")


if __name__ == "__main__":
    main()
