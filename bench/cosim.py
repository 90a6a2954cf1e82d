"""Benchmark: real-time factor of the coupled FMU run, native and pythonfmu pair, against
the in-process loop (issue 11's goal: the native pair >= 2000x real time).

Run:  .venv/bin/python bench/cosim.py

60 s of driving on the paper's road (20 m/s, straight then R = 200 m), Gauss-Seidel
master at 0.04 s (1500 steps), recording every output of lanekeep.sim.loop.COLUMNS; for
the native pair also the stepping loop alone (extraction and initialisation, a fixed
~50 ms, excluded). The
baseline is lanekeep.sim.loop.simulate of the same scenario in the same process. Best of
three runs each (the machine is shared; the minimum is the least disturbed).
"""

from __future__ import annotations

import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from lanekeep.fmi.build import build_all  # noqa: E402
from lanekeep.fmi.flavors import build_native_pair  # noqa: E402
from lanekeep.sim.loop import Scenario, simulate  # noqa: E402
from lanekeep.system.cosim import CoSimulation, simulate_system  # noqa: E402

T = 60.0


def best(fn, n=3) -> float:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def run_only(pair, model, n=5) -> float:
    """The stepping loop alone (FMUs extracted and initialised before the clock starts)."""
    out = []
    for _ in range(n):
        with CoSimulation(pair["controller"], pair["plant"],
                          plant_parameters={"model": model}) as sim:
            t0 = time.perf_counter()
            sim.run(T)
            out.append(time.perf_counter() - t0)
    return min(out)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_all(Path(tmp) / "python", ROOT)
        native = build_native_pair(Path(tmp) / "native", cross=False)
        rows = []
        for model in (0, 1):
            lib = best(lambda: simulate(Scenario(stop_time=T, model=model)))
            fmu = best(lambda: simulate_system(fmus["controller"], fmus["plant"], T,
                                               plant_parameters={"model": model}))
            nat = best(lambda: simulate_system(native["controller"], native["plant"], T,
                                               plant_parameters={"model": model}), n=5)
            rows.append((model, lib, fmu, nat, run_only(native, model)))
    print(f"# bench/cosim.py  (python {platform.python_version()}, {T:g} s of driving, "
          "1500 steps)\n")
    print("| plant | in-process loop [s] | RTF | pythonfmu pair [s] | RTF | native pair [s] "
          "| RTF | native speed-up over pythonfmu | native run loop only [s] | RTF |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for model, lib, fmu, nat, loop in rows:
        name = "model 0 (Eq. 6)" if model == 0 else "model 1 (bicycle)"
        print(f"| {name} | {lib:.2f} | {T / lib:.0f} | {fmu:.2f} | {T / fmu:.0f} | "
              f"{nat:.3f} | {T / nat:.0f} | {fmu / nat:.1f} | {loop:.3f} | {T / loop:.0f} |")


if __name__ == "__main__":
    sys.exit(main())
