"""The in-process closed loop: plant, camera and controller at one sample time.

Master algorithm (the same one :mod:`lanekeep.system.cosim` runs over the FMUs): at
step k, t_k = k*dt (counted, never accumulated),

1. read the plant at t_k (pose, speed, yaw rate, v_y) and the camera at t_k;
2. the controller computes delta_k from those;
3. the plant integrates [t_k, t_k+1] with delta_k held.

So the command reaches the plant in the same step it was computed from: no
artificial delay beyond the camera's own latency.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from lanekeep.control.controller import LaneKeepingController, Measurement, Setup, Tuning
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError, check_time
from lanekeep.sim.signals import COLUMNS, check_record_fits
from lanekeep.world.camera import Camera, CameraParams
from lanekeep.world.plant import BicyclePlant, LinearErrorPlant, PlantModel
from lanekeep.world.road import Road, straight_then_arc
from lanekeep.world.speed import SpeedProfile


#: Columns of a closed-loop record, in order.
@dataclass(frozen=True)
class Scenario:
    """Everything that defines one closed-loop run.

    Attributes
    ----------
    road : Road
    speed : SpeedProfile
    stop_time : float
        s.
    model : int
        0: linear error plant (Eq. 6); 1: dynamic bicycle.
    ey0, ephi0 : float
        Initial errors, m and rad.
    camera : CameraParams
    setup : Setup
    tuning : Tuning
    lateral_force : float
        Constant lateral disturbance force at the c.g., N (both models).
    controller : callable, optional
        ``controller(setup, tuning)`` builds the controller (e.g. a baseline of
        :mod:`lanekeep.control.baselines`); default
        :class:`~lanekeep.control.controller.LaneKeepingController` (its safeguard chosen
        by ``setup.safeguard_mode``).
    plant_vehicle : VehicleParams, optional
        The plant's vehicle when it differs from the controller's (model mismatch);
        default ``setup.vehicle``.
    """

    road: Road = field(default_factory=straight_then_arc)
    speed: SpeedProfile = SpeedProfile(20.0)
    stop_time: float = 20.0
    model: int = 0
    ey0: float = 0.0
    ephi0: float = 0.0
    camera: CameraParams = CameraParams()
    setup: Setup = Setup()
    tuning: Tuning = Tuning()
    lateral_force: float = 0.0
    controller: Callable[[Setup, Tuning], LaneKeepingController] | None = None
    plant_vehicle: VehicleParams | None = None

    def __post_init__(self) -> None:
        # the checks of the CLI's --stop-time: finite, > 0, at most 1e9 s
        object.__setattr__(self, "stop_time", check_time("Scenario.stop_time", self.stop_time))

    def with_tuning(self, **changes) -> Scenario:
        return replace(self, tuning=replace(self.tuning, **changes))

    def make_plant(self):
        dt = self.setup.dt
        vehicle = self.plant_vehicle or self.setup.vehicle
        if self.model == PlantModel.LINEAR_ERROR:
            return LinearErrorPlant(vehicle, self.road, self.speed, dt, self.ey0,
                                    self.ephi0, self.lateral_force)
        if self.model == PlantModel.BICYCLE:
            return BicyclePlant(vehicle, self.road, self.speed, dt, self.ey0,
                                self.ephi0, self.lateral_force)
        raise ParameterError(f"model must be 0 (linear error) or 1 (dynamic bicycle), got "
                         f"{self.model!r}")


def run_closed_loop(controller: LaneKeepingController, plant, camera: Camera, n_steps: int,
                    progress: bool = False, step_times: list | None = None) -> pd.DataFrame:
    """Run ``n_steps`` of the master algorithm and return the record (see COLUMNS).

    With ``step_times`` (a list), the wall time of each ``controller.step`` is appended.
    """
    n_prev = controller.setup.N_max + 1
    rows = np.empty((n_steps + 1, len(COLUMNS)))
    rng = range(n_steps + 1)
    if progress:
        from tqdm import tqdm
        rng = tqdm(rng, desc="closed loop", unit="step")
    ratio = controller.setup.vehicle.steering_ratio
    for k in rng:
        out = plant.outputs()
        left, right = camera.measure(plant, out)
        meas = Measurement(left, right, plant.curvature_preview(n_prev, out=out), out.vx,
                           out.yaw_rate, out.vy)
        if step_times is None:
            cmd = controller.step(meas)
        else:
            t0 = time.perf_counter()
            cmd = controller.step(meas)
            step_times.append(time.perf_counter() - t0)
        rows[k] = (k * plant.dt, out.s, out.curvature, out.e_y, out.e_phi, out.vx, out.yaw_rate,
                   out.vy, out.X, out.Y, out.psi, out.a_y, cmd.delta, ratio * cmd.delta,
                   cmd.delta_star, cmd.delta_feedback, cmd.delta_feedforward, cmd.delta_bar,
                   cmd.h, cmd.barrier_active, cmd.saturated, cmd.status, *cmd.x)
        if k < n_steps:
            plant.step(cmd.delta)
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    for col in ("barrier_active", "saturated"):
        df[col] = df[col].astype(bool)
    df["status"] = df["status"].astype(int)
    return df


def simulate(scenario: Scenario, progress: bool = False) -> pd.DataFrame:
    """One call: build controller, plant and camera from ``scenario`` and run it."""
    ctrl = (scenario.controller or LaneKeepingController)(scenario.setup, scenario.tuning)
    plant = scenario.make_plant()
    camera = Camera(scenario.camera, scenario.setup.dt)
    n = int(round(scenario.stop_time / scenario.setup.dt))
    check_record_fits("Scenario.stop_time", scenario.stop_time, n, scenario.setup.dt)
    return run_closed_loop(ctrl, plant, camera, n, progress)
