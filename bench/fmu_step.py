"""Benchmark: median fmi2DoStep (with its set/get) of each FMU against a trivial FMU.

Run:  .venv/bin/python bench/fmu_step.py

The floor is bench/Trivial (y = u), built by the same pipeline (pythonfmu + the
lanekeep loader). Every FMU is driven as a native master drives it: fmi2SetReal of
its inputs and fmi2GetReal of what the other side needs, through preallocated
ctypes arrays (lanekeep.cosim.RealTransfer), around fmi2DoStep. The controller sets
its 118 Real inputs, steps, gets delta; the plant sets delta, steps, gets the 118
Reals the controller needs. All in this process; 2000 timed steps after 50 warm-up.
"""

from __future__ import annotations

import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench" / "Trivial"))

from fmu_helpers import open_instance  # noqa: E402
from lanekeep.cosim import RealTransfer  # noqa: E402
from lanekeep.fmu_build import build_all, build_fmu  # noqa: E402

N, WARM = 2000, 50


def timed(fmu, before, after) -> list[float]:
    """Per-step times of before(); fmi2DoStep; after() on ``fmu``."""
    out, t = [], 0.0
    step = fmu.slave.fmi2DoStep
    comp = fmu.slave.component
    for k in range(N + WARM):
        t0 = time.perf_counter()
        before()
        step(comp, t, 0.04, 1)
        after()
        dt = time.perf_counter() - t0
        t += 0.04
        if k >= WARM:
            out.append(dt)
    return out


def main() -> None:
    from Trivial import Trivial

    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_all(Path(tmp), ROOT)
        triv = build_fmu(ROOT / "bench" / "Trivial", Path(tmp), Trivial)
        a, b = open_instance(triv, "trivial_a"), open_instance(triv, "trivial_b")
        res["trivial (y = u): 1 input set, step, 1 output get"] = timed(
            a, RealTransfer(b, ["y"], a, ["u"]).put, RealTransfer(a, ["y"], b, ["u"]).get)
        c = open_instance(fmus["controller"], "ctrl")
        p = open_instance(fmus["plant"], "plant")
        links = c.names("input")
        to_c = RealTransfer(p, links, c, links)
        to_p = RealTransfer(c, ["delta"], p, ["delta"])
        to_c.get()                              # the plant's outputs at t0, held
        res["controller: 118 inputs set, step, delta get"] = timed(c, to_c.put, to_p.get)
        res["plant (model 0): delta set, step, 118 outputs get"] = timed(p, to_p.put, to_c.get)
        p1 = open_instance(fmus["plant"], "plant1", {"model": 1})
        to_c1 = RealTransfer(p1, links, c, links)
        to_p1 = RealTransfer(c, ["delta"], p1, ["delta"])
        res["plant (model 1): delta set, step, 118 outputs get"] = timed(p1, to_p1.put,
                                                                         to_c1.get)
        for f in (a, b, c, p, p1):
            f.close()
    floor = statistics.median(next(iter(res.values())))
    print(f"# bench/fmu_step.py  (python {platform.python_version()}, {N} steps)\n")
    print("| FMU step | median [us] | p99 [us] | ratio to trivial |")
    print("| --- | --- | --- | --- |")
    for name, ts in res.items():
        ts = sorted(ts)
        med, p99 = statistics.median(ts), ts[int(0.99 * len(ts))]
        print(f"| {name} | {1e6 * med:.0f} | {1e6 * p99:.0f} | {med / floor:.1f} |")


if __name__ == "__main__":
    main()
