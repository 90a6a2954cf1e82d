"""Reference input/output CSVs of the FMUs, computed with the library alone.

The FMUs' tests feed ``<Model>_in.csv`` to each FMU through FMPy and compare with
``<Model>_ref.csv``; these functions produce both from the library, applying FMI
co-simulation timing: the outputs at t_{k+1} are the result of the step from t_k
with the inputs at t_k; the outputs at t0 are those after initialisation.

Run ``python -m lanekeep.fmi.reference PROJECT_ROOT`` to rewrite the CSVs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from lanekeep.control.controller import LaneKeepingController, Measurement, Setup, Tuning
from lanekeep.control.lane import MarkerObservation
from lanekeep.control.vehicle import VehicleParams
from lanekeep.fmi.variables import N_MAX
from lanekeep.sim.loop import Scenario, simulate
from lanekeep.world.camera import Camera, CameraParams
from lanekeep.world.plant import LinearErrorPlant
from lanekeep.world.road import straight_then_arc
from lanekeep.world.speed import SpeedProfile

DT = 0.04
STOP = 10.0
CONTROLLER_OUTPUTS = ("delta", "delta_star", "delta_feedback", "delta_feedforward", "h",
                      "status", "barrier_active", "e_y", "de_y", "e_phi", "de_phi")
PLANT_OUTPUTS = ("true_e_y", "true_e_phi", "vx", "yaw_rate", "vy", "left_ey", "left_ephi",
                 "left_c", "left_dc", "right_ey", "c_preview[0]", "c_preview[50]", "s",
                 "curvature")

def controller_inputs() -> pd.DataFrame:
    """Inputs from a noisy bicycle-plant run of the paper's road, with a lost-lane and a
    one-side stretch: every input of the controller, at each sample."""
    sc = Scenario(stop_time=STOP, model=1,
                  camera=CameraParams(noise_ey=0.01, noise_ephi=0.001, seed=11))
    plant = sc.make_plant()
    cam = Camera(sc.camera, DT)
    ctrl = LaneKeepingController(sc.setup, sc.tuning)
    rows = []
    n = int(round(STOP / DT))
    for k in range(n + 1):
        t = k * DT
        out = plant.outputs()
        left, right = cam.measure(plant)
        if 6.0 <= t < 6.5:
            left = right = None                 # lane lost
        if 7.0 <= t < 7.5:
            right = None                        # one side
        cp = plant.curvature_preview(N_MAX + 1)
        row = {"time": t}
        for side, obs in (("left", left), ("right", right)):
            o = obs or MarkerObservation(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            row.update({f"{side}_{f}": getattr(o, f) for f in MarkerObservation._fields})
        row.update({f"c_preview[{j}]": float(c) for j, c in enumerate(cp)})
        row.update({"vx": out.vx, "yaw_rate": out.yaw_rate, "vy": out.vy})
        rows.append(row)
        cmd = ctrl.step(_measurement(row))
        if k < n:
            plant.step(cmd.delta)
    return pd.DataFrame(rows)


def _measurement(row) -> Measurement:
    def marker(side):
        return MarkerObservation(*(row[f"{side}_{f}"] for f in MarkerObservation._fields))
    cp = np.array([row[f"c_preview[{j}]"] for j in range(N_MAX + 1)])
    return Measurement(marker("left"), marker("right"), cp, row["vx"], row["yaw_rate"],
                       row["vy"])


def controller_reference(inputs: pd.DataFrame) -> pd.DataFrame:
    """The controller's outputs for ``inputs`` with default parameters (FMI CS timing)."""
    ctrl = LaneKeepingController(Setup(), Tuning())
    first = {"time": 0.0, "delta": 0.0, "delta_star": 0.0, "delta_feedback": 0.0,
             "delta_feedforward": 0.0, "h": 1.0, "status": 0, "barrier_active": False,
             "e_y": 0.0, "de_y": 0.0, "e_phi": 0.0, "de_phi": 0.0}
    rows = [first]
    for _, row in inputs.iloc[:-1].iterrows():
        cmd = ctrl.step(_measurement(row))
        rows.append({"time": row["time"] + DT, "delta": cmd.delta, "delta_star": cmd.delta_star,
                     "delta_feedback": cmd.delta_feedback,
                     "delta_feedforward": cmd.delta_feedforward, "h": cmd.h,
                     "status": cmd.status, "barrier_active": cmd.barrier_active,
                     "e_y": cmd.x[0], "de_y": cmd.x[1], "e_phi": cmd.x[2], "de_phi": cmd.x[3]})
    df = pd.DataFrame(rows)
    df["time"] = np.round(np.arange(len(df)) * DT, 10)
    return df


def plant_inputs() -> pd.DataFrame:
    """A steering profile: the delta of the paper's preview run, then a 2-degree pulse."""
    df = simulate(Scenario(stop_time=STOP))
    delta = df["delta"].to_numpy().copy()
    t = df["time"].to_numpy()
    delta[(t >= 8.0) & (t < 8.5)] += np.radians(2.0)
    return pd.DataFrame({"time": np.round(t, 10), "delta": delta})


def plant_reference(inputs: pd.DataFrame) -> pd.DataFrame:
    """The plant's outputs (defaults: model 0, straight then R = 200 m, 20 m/s)."""
    plant = LinearErrorPlant(VehicleParams(), straight_then_arc(100.0, 200.0, 1, 3000.0),
                             SpeedProfile(20.0), DT)
    cam = Camera(CameraParams(), DT)
    rows = []
    for k, d in enumerate(inputs["delta"].to_numpy()):
        out = plant.outputs()
        left, right = cam.measure(plant)
        assert left is not None and right is not None     # no dropout in this run
        cp = plant.curvature_preview(N_MAX + 1)
        rows.append({"time": round(k * DT, 10), "true_e_y": out.e_y, "true_e_phi": out.e_phi,
                     "vx": out.vx, "yaw_rate": out.yaw_rate, "vy": out.vy,
                     "left_ey": left.ey, "left_ephi": left.ephi, "left_c": left.c,
                     "left_dc": left.dc, "right_ey": right.ey, "c_preview[0]": cp[0],
                     "c_preview[50]": cp[50], "s": out.s, "curvature": out.curvature})
        if k < len(inputs) - 1:
            plant.step(d)
    return pd.DataFrame(rows)


def write_all(root: Path) -> list[Path]:
    c_dir = root / "fmu_src" / "LaneKeepingController"
    p_dir = root / "plant_models" / "BicyclePlant"
    cin = controller_inputs()
    pin = plant_inputs()
    files = {c_dir / "LaneKeepingController_in.csv": cin,
             c_dir / "LaneKeepingController_ref.csv": controller_reference(cin),
             p_dir / "BicyclePlant_in.csv": pin,
             p_dir / "BicyclePlant_ref.csv": plant_reference(pin)}
    for path, df in files.items():
        df.to_csv(path, index=False, float_format="%.17g")
    return list(files)
