"""Step cost of the native robust and measurement-robust safeguards against the native
paper barrier (issues 13 and 23).

Records the controller inputs of the library's closed loop on the paper's road (camera
noise, dropout, 80 ms uncompensated latency, a 1 kN side force: the robust safeguard acts
on many steps), compiles ``bench/robust_native.c`` with the C core (``cc -O2``) and times
``lk_controller_step_rows`` over the recorded inputs in both modes, PD and preview law
(median and minimum per step over repeated passes; the machine is shared).

    PYTHONPATH=src python bench/robust_native.py [--reps 40]
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from lanekeep.control.controller import LaneKeepingController, Measurement
from lanekeep.fmi.native_build import COMMON_DIR, common_c_files
from lanekeep.fmi.native_codegen import write_core_sources
from lanekeep.study.paper import paper_scenario
from lanekeep.world.camera import Camera, CameraParams

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ROOT / "fmu_src" / "LaneKeepingController" / "native"


def record(preview: bool, steps: int = 500) -> np.ndarray:
    """(steps, 118) inputs of the library's closed loop, robust mode, in the C layout."""
    sc = replace(paper_scenario(20.0), ey0=0.2, lateral_force=1000.0,
                 camera=CameraParams(noise_ey=0.02, noise_ephi=0.002, noise_c=5e-5,
                                     dropout=0.1, latency=0.08, seed=3))
    sc = replace(sc, setup=replace(sc.setup, safeguard_mode="robust"))
    sc = sc.with_tuning(preview_enabled=preview, barrier_enabled=True)
    ctrl = LaneKeepingController(sc.setup, sc.tuning)
    plant, camera = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    rows = np.zeros((steps, 118))
    for k in range(steps):
        out = plant.outputs()
        left, right = camera.measure(plant, out)
        cp = np.array(plant.curvature_preview(101, out=out), dtype=float)
        row = rows[k]
        if left is not None:
            row[0], row[1:7] = 1.0, [float(v) for v in left]
        if right is not None:
            row[7], row[8:14] = 1.0, [float(v) for v in right]
        row[14:17] = float(out.vx), float(out.yaw_rate), float(out.vy)
        row[17:] = cp
        m = Measurement(left, right, cp, float(out.vx), float(out.yaw_rate), float(out.vy))
        plant.step(ctrl.step(m).delta)
    return rows


def library_step_us(data: np.ndarray, preview: bool, mode: str) -> float:
    """The library's step on the same inputs (one pass, after construction), us."""
    from lanekeep.control.controller import Setup, Tuning
    from lanekeep.control.lane import MarkerObservation
    ctrl = LaneKeepingController(Setup(safeguard_mode=mode),
                                 Tuning(preview_enabled=preview, barrier_enabled=True))
    meas = [Measurement(MarkerObservation(*r[1:7]) if r[0] else None,
                        MarkerObservation(*r[8:14]) if r[7] else None, r[17:].copy(),
                        float(r[14]), float(r[15]), float(r[16])) for r in data]
    t0 = time.perf_counter()
    for m in meas:
        ctrl.step(m)
    return 1e6 * (time.perf_counter() - t0) / len(meas)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=40)
    args = ap.parse_args()
    cc = shutil.which("cc")
    if not cc:
        raise SystemExit("no C compiler (cc) on PATH")
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "robust_native"
        generated = write_core_sources("LaneKeepingController", Path(tmp) / "generated")
        subprocess.run(["nice", "-n", "10", cc, "-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L",
                        f"-I{NATIVE}", f"-I{COMMON_DIR}", f"-I{Path(tmp) / 'generated'}",
                        str(ROOT / "bench" / "robust_native.c"),
                        *sorted(str(p) for p in NATIVE.glob("lk_*.c")), *map(str, generated),
                        *map(str, common_c_files()), "-lm", "-o", str(exe)],
                       check=True)
        for preview in (False, True):
            data = record(preview)
            path = Path(tmp) / "inputs.bin"
            with open(path, "wb") as f:
                f.write(np.int32(len(data)).tobytes())
                f.write(np.ascontiguousarray(data, dtype="<f8").tobytes())
            out = subprocess.run(["nice", "-n", "10", str(exe), str(path), str(int(preview)),
                                  str(args.reps)], check=True, capture_output=True,
                                 text=True).stdout
            vals = {m: dict(re.findall(r"(\w+)=([\d.]+)", line))
                    for line in out.splitlines() for m in ("paper", "robust", "measurement")
                    if line.startswith(m)}
            prep = re.search(r"prepare_ms=([\d.]+)", out)
            p, r = vals["paper"], vals["robust"]
            law = "preview" if preview else "pd"
            print(f"{law:7s} paper {float(p['median_us']):7.2f} us/step (min {float(p['min_us']):.2f}, "
                  f"active {p['active']}/{p['steps']}), robust {float(r['median_us']):7.2f} us/step "
                  f"(min {float(r['min_us']):.2f}, active {r['active']}/{r['steps']}): ratio "
                  f"{float(r['median_us']) / float(p['median_us']):.1f} (median), "
                  f"{float(r['min_us']) / float(p['min_us']):.1f} (min); rows prepared in "
                  f"{float(prep.group(1)):.1f} ms")
            q = vals["measurement"]
            print(f"{'':7s} measurement {float(q['median_us']):7.2f} us/step (min "
                  f"{float(q['min_us']):.2f}, active {q['active']}/{q['steps']})")
            lp, lr = (library_step_us(data, preview, m) for m in ("paper", "robust"))
            print(f"{'':7s} library (NumPy): paper {lp:.1f} us/step, robust {lr:.1f} us/step; "
                  f"C robust is {lr / float(r['median_us']):.0f}x faster than the library's")


if __name__ == "__main__":
    main()
