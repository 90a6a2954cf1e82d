"""Benchmark: median fmi2DoStep (with its set/get) of each FMU against a trivial FMU, for
both flavors, and the controller's instantiate + initialisation.

Run:  .venv/bin/python bench/fmu_step.py

The floor of each flavor is its trivial FMU (y = u) built by the same pipeline:
bench/Trivial for pythonfmu (+ the lanekeep loader), bench/Trivial/native
(``native_build.build_trivial``) for the native flavor; each case's ratio is to its own
flavor's floor (issue 11's goals: native controller within 1.5x, native plant within 3x). Every FMU is driven as a native master drives it: fmi2SetReal of
its inputs and fmi2GetReal of what the other side needs, through preallocated
ctypes arrays, around fmi2DoStep, all in this process.

* controller, held: its 118 Real inputs set (the plant's outputs at t = 0, every
  step the same: a straight road at 20 m/s, on the centre line), step, delta got;
* controller, replayed: the plant outputs of the paper's scenario (Fig. 6, 15 m/s,
  recorded here through both FMUs) set one row per step, so markers, curvature and
  the barrier's state change as on the road;
* the plant, model 0 and 1: delta set, step, the 118 Reals the controller needs got.

Timer noise on a shared machine drifts over seconds, so the cases are timed in
interleaved rounds (ROUNDS x STEPS steps each, after WARM steps) and each ratio is
taken within a round, against the floor timed in the same round; the table gives
the median over the rounds and the range of the per-round ratios.
"""

from __future__ import annotations

import ctypes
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

from lanekeep.fmi.build import build_all, build_fmu  # noqa: E402
from lanekeep.fmi.flavors import build_native_pair  # noqa: E402
from lanekeep.fmi.native_build import build_trivial  # noqa: E402
from lanekeep.system.cosim import RealTransfer  # noqa: E402

ROUNDS, STEPS, WARM = 9, 400, 100
DT = 0.04


class Case:
    """One FMU driven step by step: ``before(k)``; fmi2DoStep; ``after()``."""

    def __init__(self, name: str, fmu, before, after) -> None:
        self.name, self.fmu, self.before, self.after = name, fmu, before, after
        self.k = 0
        self.medians: list[float] = []
        self.samples: list[float] = []

    def run(self, n: int, keep: bool) -> None:
        step, comp = self.fmu.slave.fmi2DoStep, self.fmu.slave.component
        before, after, clock = self.before, self.after, time.perf_counter
        ts = []
        for _ in range(n):
            t0 = clock()
            before(self.k)
            step(comp, self.k * DT, DT, 1)
            after()
            ts.append(clock() - t0)
            self.k += 1
        if keep:
            self.medians.append(statistics.median(ts))
            self.samples.extend(ts)


def record_paper_inputs(fmus: dict, n: int) -> list:
    """The controller's 118 inputs over ``n`` steps of the paper's scenario (closed loop)."""
    c = open_instance(fmus["controller"], "rec_ctrl")
    p = open_instance(fmus["plant"], "rec_plant")
    links = c.names("input")
    to_c = RealTransfer(p, links, c, links)
    to_p = RealTransfer(c, ["delta"], p, ["delta"])
    rows = []
    for k in range(n):
        to_c()
        rows.append((ctypes.c_double * to_c.n)(*to_c.buf))
        c.slave.fmi2DoStep(c.slave.component, k * DT, DT, 1)
        to_p()
        p.slave.fmi2DoStep(p.slave.component, k * DT, DT, 1)
    c.close()
    p.close()
    return rows


def flavor_cases(tag: str, fmus: dict, triv, inst, rows) -> list[Case]:
    """The floor, the controller (held, replayed) and the plant (model 0, 1) of a flavor."""
    a, b = inst(triv, f"{tag}_trivial_a"), inst(triv, f"{tag}_trivial_b")
    t_put, t_get = RealTransfer(b, ["y"], a, ["u"]), RealTransfer(a, ["y"], b, ["u"])
    cases = [Case(f"{tag}: trivial (y = u): 1 input set, step, 1 output get", a,
                  lambda k: t_put.put(), t_get.get)]
    c, p = inst(fmus["controller"], f"{tag}_ctrl"), inst(fmus["plant"], f"{tag}_plant")
    links = c.names("input")
    held = RealTransfer(p, links, c, links)
    held.get()                              # the plant's outputs at t0, held (own buffer)
    to_c, to_p = RealTransfer(p, links, c, links), RealTransfer(c, ["delta"], p, ["delta"])
    cases.append(Case(f"{tag}: controller, held inputs: 118 set, step, delta get", c,
                      lambda k: held.put(), to_p.get))
    cr = inst(fmus["controller"], f"{tag}_ctrl_replay")
    set_real, comp_r, vr_r = cr.slave.fmi2SetReal, cr.slave.component, held.vr_dst
    n_in = held.n
    get_r = RealTransfer(cr, ["delta"], p, ["delta"])
    cases.append(Case(f"{tag}: controller, paper scenario replayed: 118 set, step, delta get",
                      cr, lambda k: set_real(comp_r, vr_r, n_in, rows[k]), get_r.get))
    cases.append(Case(f"{tag}: plant (model 0): delta set, step, 118 outputs get", p,
                      lambda k: to_p.put(), to_c.get))
    p1 = inst(fmus["plant"], f"{tag}_plant1", {"model": 1})
    to_c1, to_p1 = RealTransfer(p1, links, c, links), RealTransfer(c, ["delta"], p1, ["delta"])
    cases.append(Case(f"{tag}: plant (model 1): delta set, step, 118 outputs get", p1,
                      lambda k: to_p1.put(), to_c1.get))
    return cases


def instantiate_times(path, n: int) -> list[float]:
    """fmi2Instantiate + setup + enter/exit initialisation (the gain table) of the
    controller, library already loaded, ``n`` times (each instance freed after)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    with tempfile.TemporaryDirectory() as d:
        extract(str(path), d)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=d,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="inst")
        out = []
        for _ in range(n):
            t0 = time.perf_counter()
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            out.append(time.perf_counter() - t0)
            slave.fmi2FreeInstance(slave.component)
        slave.freeLibrary()
    return out


def main() -> None:
    from Trivial import Trivial

    opened = []
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_all(Path(tmp) / "python", ROOT)
        triv = build_fmu(ROOT / "bench" / "Trivial", Path(tmp) / "python", Trivial)
        native = build_native_pair(Path(tmp) / "native", cross=False)
        ntriv = build_trivial(Path(tmp) / "native")

        def inst(path, name, params=None):
            f = open_instance(path, name, params)
            opened.append(f)
            return f

        rows = record_paper_inputs(fmus, WARM + ROUNDS * STEPS)
        groups = [flavor_cases("native", native, ntriv, inst, rows),
                  flavor_cases("python", fmus, triv, inst, rows)]
        cases = [c for g in groups for c in g]
        for case in cases:
            case.run(WARM, keep=False)
        for _ in range(ROUNDS):
            for case in cases:
                case.run(STEPS, keep=True)
        for f in opened:
            f.close()
        init = {"native": instantiate_times(native["controller"], 50),
                "python": instantiate_times(fmus["controller"], 3)}

    print(f"# bench/fmu_step.py  (python {platform.python_version()}, {ROUNDS} rounds x "
          f"{STEPS} steps)\n")
    print("| FMU step | median [us] | p99 [us] | ratio to its flavor's trivial "
          "(range over rounds) |")
    print("| --- | --- | --- | --- |")
    for group in groups:
        floor = group[0]
        for case in group:
            ratios = [m / f for m, f in zip(case.medians, floor.medians)]
            ts = sorted(case.samples)
            med, p99 = statistics.median(case.medians), ts[int(0.99 * len(ts))]
            print(f"| {case.name} | {1e6 * med:.1f} | {1e6 * p99:.0f} | "
                  f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f}) |")
    print("\n| controller instantiate + initialisation | median [ms] | max [ms] | runs |")
    print("| --- | --- | --- | --- |")
    for flavor, ts in init.items():
        print(f"| {flavor} | {1e3 * statistics.median(ts):.2f} | {1e3 * max(ts):.2f} | "
              f"{len(ts)} |")


if __name__ == "__main__":
    main()
