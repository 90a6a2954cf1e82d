"""The measurements behind the README's account of the barrier under perturbation.

Run:  .venv/bin/python bench/barrier_findings.py      (about 2 minutes)

1. PD + barrier on the paper's road (in-process) against camera latency, noise and
   dropout, and with the slack epsilon = 0.2.
2. Run 163 of the compensated campaign (`lanekeep sweep --scenario paper --samples 250
   --seed 2026 --compensate-latency`), replayed through the FMUs with actuator rate
   limits of 0.5, 2 and 5 rad/s.
3. The closed-form barrier against the CBF-QP on 40 perturbed draws of the paper's road
   (every fourth run of `plan("paper", 40, seed=2026)`, PD + barrier, latency
   compensated, in-process with the scenario's plant parameters mapped onto the library).
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

from lanekeep.control.baselines import make_controller
from lanekeep.control.vehicle import VehicleParams
from lanekeep.fmi.build import build_all
from lanekeep.sim.loop import run_closed_loop, simulate
from lanekeep.study.cases import CONTROLLER_SETS
from lanekeep.study.paper import paper_scenario
from lanekeep.study.sweep import duration, plan, plant_parameters
from lanekeep.system.cosim import CoSimulation
from lanekeep.world.camera import Camera, CameraParams
from lanekeep.world.plant import LinearErrorPlant
from lanekeep.world.road import straight_then_arc
from lanekeep.world.speed import SpeedProfile

ROOT = Path(__file__).resolve().parents[1]
PD_BARRIER = dict(preview_enabled=False, barrier_enabled=True)


def part1() -> None:
    base = paper_scenario()
    print("## 1. PD + barrier, paper road: peak |e_y| [m]\n")
    print("| latency [s] | exact camera | noise 0.2 | dropout 0.15 | noise 0.2 + dropout 0.15 |"
          " exact camera, epsilon 0.2 |")
    print("| --- | --- | --- | --- | --- | --- |")
    for lat in (0.0, 0.04, 0.08):
        cells = []
        for n, dr, eps in ((0, 0, 0), (0.2, 0, 0), (0, 0.15, 0), (0.2, 0.15, 0), (0, 0, 0.2)):
            cam = CameraParams(noise_ey=0.05 * n, noise_ephi=0.005 * n, noise_c=2e-4 * n,
                               dropout=dr, latency=lat, seed=3)
            df = simulate(replace(base, camera=cam).with_tuning(epsilon=eps, **PD_BARRIER))
            cells.append(f"{df['true_e_y'].abs().max():.3g}")
        print(f"| {lat:g} | " + " | ".join(cells) + " |")
    from lanekeep.control.controller import Setup
    fast = replace(base, camera=CameraParams(latency=0.08),
                   setup=Setup(delta_rate_max=50.0, delta_max=1.0))
    df = simulate(fast.with_tuning(**PD_BARRIER))
    print(f"\nLatency 0.08 s with the rate limit raised to 50 rad/s (delta_max 1 rad): peak "
          f"{df['true_e_y'].abs().max():.3g} m.\n")


def part2(fmus) -> None:
    spec = plan("paper", 250, seed=2026, compensate_latency=True)[163]
    print(f"## 2. Run 163 ({spec.controller}, latency compensated) through the FMUs\n")
    print("| rate limit [rad/s] | peak abs(e_y) [m] |")
    print("| --- | --- |")
    for rate in (0.5, 2.0, 5.0):
        ctrl = dict(CONTROLLER_SETS[spec.controller])
        ctrl.update(sensor_latency=dict(spec.factors)["latency"], delta_rate_max=rate)
        with CoSimulation(fmus["controller"], fmus["plant"], controller_parameters=ctrl,
                          plant_parameters=plant_parameters(spec),
                          record=["true_e_y"]) as sim:
            df = sim.run(duration(spec))
        print(f"| {rate:g} | {df['true_e_y'].abs().max():.3g} |")
    print()


def part3() -> None:
    v, sc = VehicleParams(), paper_scenario()
    print("## 3. PD + barrier on 40 perturbed draws: runs beyond 0.35 m\n")
    print("| safeguard | runs beyond 0.35 m |")
    print("| --- | --- |")
    for guard in ("closed_form", "qp"):
        bad = 0
        for s in plan("paper", 40, seed=2026)[::4]:
            f = dict(s.factors)
            pv = replace(v, Caf=v.Caf * f["cornering_stiffness"],
                         Car=v.Car * f["cornering_stiffness"], m=v.m * f["mass_inertia"],
                         Iz=v.Iz * f["mass_inertia"])
            plant = LinearErrorPlant(pv, straight_then_arc(100, 200 * f["road_radius"]),
                                     SpeedProfile(20.0, scale=f["speed"]), 0.04,
                                     lateral_force=f["lateral_disturbance"])
            n = f["camera_noise"]
            cam = Camera(CameraParams(noise_ey=0.05 * n, noise_ephi=0.005 * n,
                                      noise_c=2e-4 * n, latency=f["latency"],
                                      dropout=f["dropout"], seed=s.seed), 0.04)
            ctrl = make_controller("pd", guard, replace(sc.setup, sensor_latency=f["latency"]),
                                   sc.tuning)
            df = run_closed_loop(ctrl, plant, cam, 500)
            bad += int(df["true_e_y"].abs().max() > 0.35)
        print(f"| {guard} | {bad} of 40 |")
    print()


def main() -> None:
    part1()
    with tempfile.TemporaryDirectory() as tmp:
        part2(build_all(Path(tmp), ROOT))
    part3()


if __name__ == "__main__":
    main()
