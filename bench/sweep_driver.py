"""Benchmark: the sweep driver's own cost a task (``lanekeep.study.sweep_driver.drive``).

An in-process Dask cluster (2 workers of 1 thread) runs tasks of one run each whose
"run" sleeps ``--work`` seconds (releasing the GIL, as an FMU's step does): with short runs, the time is the driver's
and Dask's (submission, the finished-task loop, the sink), not the FMUs'. Prints, per
round, the wall time, the work's share of it (runs x work / 2 workers / wall, the
baseline in the same process) and the overhead a task.

    PYTHONPATH=src python bench/sweep_driver.py [--runs 400] [--work 0.002] [--rounds 3]
"""

from __future__ import annotations

import argparse
import time

from lanekeep.study.sweep_driver import Progress, Sink, drive
from lanekeep.study.sweep_worker import FMUBundle


class BusyBundle(FMUBundle):
    """Runs that sleep ``work`` seconds and return a row; no FMU is unpacked."""

    work = 0.0

    def setup(self, worker=None):
        self.paths = {"controller": "-", "plant": "-"}

    def run(self, task):
        time.sleep(self.work)
        return {"run_id": task["row"]["run_id"], "completed": True, "error": ""}


def main() -> None:
    from distributed import Client

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=400)
    ap.add_argument("--work", type=float, default=0.002, help="seconds a run")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    bundle = BusyBundle({"controller": b"c", "plant": b"p"})
    bundle.work = args.work
    with Client(processes=False, n_workers=2, threads_per_worker=1,
                dashboard_address=None) as client:
        for r in range(args.rounds):
            rows: list = []
            tasks = [{"row": {"run_id": i}} for i in range(args.runs)]
            t0 = time.perf_counter()
            drive(client, tasks, bundle, Sink(rows.extend, rows=100),
                  Progress(args.runs, stream=None), batch=1, key_prefix=f"bench-{r}")
            wall = time.perf_counter() - t0
            assert len(rows) == args.runs
            share = args.runs * args.work / 2 / wall
            print(f"round {r + 1}: {args.runs} tasks in {wall:.3f} s; work {100 * share:.0f} % "
                  f"of it; {1e3 * (wall - args.runs * args.work / 2) / args.runs:.2f} ms "
                  "overhead a task")


if __name__ == "__main__":
    main()
