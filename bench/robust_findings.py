"""Measurements of the robust safeguard and the tracking design (issue 13), in-process.

Run:  PYTHONPATH=src nice -n 10 .venv/bin/python bench/robust_findings.py [--paper 100]
      [--open-road 20] [--open-road-variants preview,preview_robust,preview_barrier]
      [--track 10] [--parts 0,1,2,3,4,5] [--csv out.csv]

The README's figures: ``--paper 120 --open-road 12 --track 5`` (about 7 minutes of CPU),
``--parts 3 --open-road 32 --open-road-variants preview_robust`` (about 3), and 200 draws
of the paper's road: ``--parts 1 --paper 200 --comp-variants
preview,preview_robust,pd_robust`` and ``--parts 2 --paper 200 --uncomp-variants
preview_robust,pd_robust`` (about 3.5 and 2.5).

Every perturbed run is a draw of ``lanekeep.study.sweep.plan`` (seed 2026, all factors), mapped
onto the in-process loop by ``lanekeep.study.inprocess_sweep.scenario_for`` (the plant FMU's
values), and every variant runs on the same draws (paired).

0. Nominal model, delay-free: peak |e_y| of PD and preview with the paper's and the
   robust safeguard on the three roads at e_ym 0.3 and 0.1 m.
1. Paper's road, latency compensated: preview, preview + robust, PD + robust (and PD +
   paper barrier on the same draws for reference).
2. The same draws, latency not compensated.
3. Open road, not compensated: preview and preview + robust (and + paper barrier).
4. Test track: the tracking design (nominal and perturbed, compensated).
5. Step cost: controller.step wall time on the paper's road, nominal.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import pandas as pd

from lanekeep.control.controller import LaneKeepingController
from lanekeep.control.tracking import TrackingController
from lanekeep.sim.loop import run_closed_loop, simulate
from lanekeep.study.inprocess_sweep import run
from lanekeep.study.paper import PAPER_TUNING, paper_scenario
from lanekeep.study.scenarios import get
from lanekeep.study.sweep import plan
from lanekeep.world.camera import Camera

SEED = 2026


def nominal(name: str):
    return paper_scenario() if name == "paper" else get(name).library_scenario(
        tuning=PAPER_TUNING)


def part0() -> None:
    print("## 0. Nominal model, delay-free: peak |e_y| [m] (safeguard active steps)\n")
    print("| road | e_ym [m] | PD + paper | PD + robust | preview + paper | preview + robust |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in ("paper", "open_road", "test_track"):
        base = nominal(name)
        for eym in (0.3, 0.1):
            cells = []
            for prev in (False, True):
                for mode in ("paper", "robust"):
                    df = simulate(replace(base, setup=replace(
                        base.setup, safeguard_mode=mode)).with_tuning(
                        preview_enabled=prev, barrier_enabled=True, e_ym=eym))
                    cells.append(f"{df['true_e_y'].abs().max():.4f} "
                                 f"({int(df['barrier_active'].sum())})")
            print(f"| {name} | {eym:g} | " + " | ".join(cells) + " |")
    print()


def campaign(scenario: str, samples: int, variants, compensate: bool) -> pd.DataFrame:
    specs = plan(scenario, samples, seed=SEED, controllers=["preview"],
                 compensate_latency=compensate)
    rows = []
    for s in specs:
        for v in variants:
            rows.append(run(s, v))
    return pd.DataFrame(rows)


def table(df: pd.DataFrame, ref: str | None = "preview") -> None:
    print("| variant | runs | peak e_y mean [m] | p95 [m] | max [m] | ellipse broken [%] | "
          "broken beyond 2 cm [%] | runs >= 0.5 m | runs >= 1.0 m | worse than preview "
          "by > 1 cm | largest excess over preview [m] | peak rate max [rad/s] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    base = df[df.variant == ref].set_index("sample")["peak_e_y"] if ref else None
    if base is not None and base.empty:
        base = None
    for v, g in df.groupby("variant", sort=False):
        pk = g["peak_e_y"]
        if base is not None and v != ref and v.split("_")[0] == ref.split("_")[0]:
            d = g.set_index("sample")["peak_e_y"] - base
            worse, excess = f"{int((d > 0.01).sum())}", f"{d.max():.4f}"
        else:
            worse = excess = "-"
        print(f"| {v} | {len(g)} | {pk.mean():.3f} | {pk.quantile(0.95):.3f} | {pk.max():.3f} | "
              f"{100 * g['bound_violated'].mean():.1f} | {100 * g['violated_2cm'].mean():.1f} | "
              f"{int((pk >= 0.5).sum())} | {int((pk >= 1.0).sum())} | {worse} | {excess} | "
              f"{g['peak_steer_rate'].max():.3f} |")
    print()


def worst(df: pd.DataFrame, variant: str, n: int = 3) -> None:
    g = df[df.variant == variant].nlargest(n, "peak_e_y")
    cols = ["sample", "peak_e_y", "cornering_stiffness", "mass_inertia", "speed", "road_radius",
            "camera_noise", "latency", "lateral_disturbance", "dropout"]
    print(f"Worst {variant} runs:\n")
    print("| " + " | ".join(cols) + " |")
    print("| " + " | ".join("---" for _ in cols) + " |")
    for _, r in g.iterrows():
        print("| " + " | ".join(f"{r[c]:.3g}" for c in cols) + " |")
    print()


def part4(samples: int) -> pd.DataFrame:
    print("## 4. Test track, tracking design\n")
    rows = []
    for cls, name in ((None, "preview (paper design)"), (TrackingController, "preview, tracking")):
        df = simulate(replace(nominal("test_track"), controller=cls).with_tuning(
            barrier_enabled=False))
        rate = df["delta"].diff().abs().max() / 0.04
        rows.append(f"| {name} | nominal | {df['true_e_y'].abs().max():.3f} | {rate:.3f} |")
    print("| design | run | peak abs(e_y) [m] | peak rate [rad/s] |")
    print("| --- | --- | --- | --- |")
    print("\n".join(rows))
    out = campaign("test_track", samples, ["preview", "tracking"], True) \
        if samples else pd.DataFrame()
    if samples:
        for v, g in out.groupby("variant", sort=False):
            print(f"| {v} | {len(g)} draws, compensated: mean / max | {g.peak_e_y.mean():.3f} / "
                  f"{g.peak_e_y.max():.3f} | {g.peak_steer_rate.max():.3f} |")
    print()
    return out


class Timed:
    """A controller whose step records wall time (perf_counter) and this thread's CPU time
    (thread_time: what the step itself costs, without the preemption a loaded machine adds)."""

    def __init__(self, ctrl) -> None:
        self.ctrl, self.setup, self.wall, self.cpu = ctrl, ctrl.setup, [], []

    def step(self, meas):
        w, c = time.perf_counter(), time.thread_time()
        out = self.ctrl.step(meas)
        self.cpu.append(time.thread_time() - c)
        self.wall.append(time.perf_counter() - w)
        return out


def part5() -> None:
    print("## 5. Step cost, paper's road, nominal: controller.step, 4 runs of 500 steps\n")
    print("| law + safeguard | wall median [us] | wall p99 [us] | CPU median [us] | "
          "CPU p99 [us] | median / preview |")
    print("| --- | --- | --- | --- | --- | --- |")
    base = paper_scenario()
    ref = None
    for label, mode, prev, bar in (("preview", "paper", True, False),
                                   ("preview + paper", "paper", True, True),
                                   ("preview + robust", "robust", True, True),
                                   ("pd + robust", "robust", False, True),
                                   ("preview + measurement", "measurement", True, True),
                                   ("pd + measurement", "measurement", False, True)):
        sc = replace(base, setup=replace(base.setup, safeguard_mode=mode)).with_tuning(
            preview_enabled=prev, barrier_enabled=bar)
        ctrl = Timed(LaneKeepingController(sc.setup, sc.tuning))
        for _ in range(4):
            ctrl.ctrl.reset()
            run_closed_loop(ctrl, sc.make_plant(), Camera(sc.camera, sc.setup.dt), 500)
        w, c = np.array(ctrl.wall) * 1e6, np.array(ctrl.cpu) * 1e6
        med = float(np.median(w))
        ref = ref or med
        print(f"| {label} | {med:.0f} | {np.percentile(w, 99):.0f} | {np.median(c):.0f} | "
              f"{np.percentile(c, 99):.0f} | {med / ref:.1f} |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--paper", type=int, default=100)
    ap.add_argument("--open-road", type=int, default=20)
    ap.add_argument("--comp-variants", default="preview,preview_robust,pd_robust,pd_barrier")
    ap.add_argument("--uncomp-variants",
                    default="preview,preview_robust,pd_robust,preview_barrier")
    ap.add_argument("--open-road-variants", default="preview,preview_robust,preview_barrier")
    ap.add_argument("--track", type=int, default=10)
    ap.add_argument("--parts", default="0,1,2,3,4,5")
    ap.add_argument("--csv", default="")
    a = ap.parse_args()
    parts = {int(p) for p in a.parts.split(",")}
    frames = []
    t0 = time.process_time()
    if 0 in parts:
        part0()
    sections = [  # part, title, road, draws, variants, latency compensated, worst of
        (1, f"Paper's road, {a.paper} draws, all factors, latency compensated", "paper",
         a.paper, a.comp_variants, True, "pd_robust"),
        (2, f"Paper's road, the same {a.paper} draws, latency not compensated", "paper",
         a.paper, a.uncomp_variants, False, "pd_robust"),
        (3, f"Open road, {a.open_road} draws, latency not compensated", "open_road",
         a.open_road, a.open_road_variants, False, None)]
    for part, title, road, draws, variants, compensated, worst_of in sections:
        if part not in parts or (part == 3 and not draws):     # --open-road 0: no part 3
            continue
        print(f"## {part}. {title}\n")
        df = campaign(road, draws, variants.split(","), compensated)
        table(df)
        if worst_of:
            worst(df, worst_of)
        frames.append(df)
    if 4 in parts:
        frames.append(part4(a.track))
    if 5 in parts:
        part5()
    print(f"(CPU {time.process_time() - t0:.0f} s)")
    if a.csv and frames:
        pd.concat(frames).to_csv(a.csv, index=False)


if __name__ == "__main__":
    main()
