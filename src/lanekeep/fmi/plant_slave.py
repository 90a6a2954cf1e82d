"""FMI binding of the plants and camera of :mod:`lanekeep.world.plant` (no maths here).

``fmi2DoStep(t, h)`` integrates [t, t + h] with the input ``delta`` held (whole plant
samples, and parts of one where h is not a multiple of dt: issue 20), and publishes the
preview and ground truth at t + h; the camera measures at the sample instants k*dt only
and its outputs hold in between. The outputs
at t0 are published in ``fmi2ExitInitializationMode``. See
``plant_models/BicyclePlant/readme.md``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pythonfmu.enums import Fmi2Status

from lanekeep.errors import FileFormatError, ParameterError
from lanekeep.fmi.slave import SpecSlave
from lanekeep.fmi.variables import N_MAX, PLANT_VARIABLES, SCENARIO_FILES, SCENARIO_TABLES
from lanekeep.world.camera import Camera, CameraParams
from lanekeep.world.plant import BicyclePlant, LinearErrorPlant, Plant, PlantModel
from lanekeep.world.road import RoadType, clothoid, straight_then_arc, tabulated
from lanekeep.world.speed import SpeedProfile


def read_table(path, columns: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    """Read a CSV with ``len(columns)`` columns (a header line is allowed)."""
    header = _header(path)
    try:
        data = np.loadtxt(path, delimiter=",", comments="#", ndmin=2,
                          skiprows=1 if header else 0)
    except (OSError, ValueError) as exc:      # the message of exc may quote a line: not shown
        raise FileFormatError(f"cannot read {','.join(columns)} table {Path(path).name}: "
                              f"not numeric CSV ({type(exc).__name__})") from None
    if data.shape[1] != len(columns) or data.shape[0] < 1 or not np.all(np.isfinite(data)):
        raise FileFormatError(f"{path} must hold finite rows '{','.join(columns)}', got shape "
                         f"{data.shape}")
    return tuple(data[:, i] for i in range(len(columns)))


def _header(path) -> list[str] | None:
    """The header line's names, or None when the first line is data."""
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline(4096)
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"cannot read {Path(path).name} ({type(exc).__name__})") from None
    try:
        [float(x) for x in first.split(",")]
        return None
    except ValueError:
        return [x.strip() for x in first.split(",")]


def table(values: dict, name: str) -> str:
    """The String parameter ``name`` of the plant's ``values`` (a table's file), or when it
    is empty the built-in table of ``scenario`` (none for scenario 0)."""
    given, k = values[name], values["scenario"]
    if given or not k:
        return given
    item = next(n for n, value, _ in SCENARIO_TABLES.items if value == k)
    return SCENARIO_FILES[name] % item


class PlantSlave(SpecSlave):
    """Bicycle plant (model 0 or 1) with road, speed profile and camera."""

    VARIABLES = PLANT_VARIABLES
    OUT_OF_RANGE = "clamp"          # delta beyond +-1.5 rad: the steering saturates
    description = ("Vehicle plant for lane keeping: linear error dynamics (Eq. 6) or dynamic "
                   "bicycle in the global frame, with roads, speed profiles and a camera model")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        # built at initialisation (build_model); no FMI call reaches the model before
        self.plant: Plant = None  # type: ignore[assignment]
        self.camera: Camera = None  # type: ignore[assignment]
        self._delta = 0.0

    @classmethod
    def continuous_outputs(cls) -> bool:
        return True

    # -------------------------------------------------------------- mapping
    def road(self):
        v = self.values
        L, k = v["road_length"], v["curvature_scale"]
        if v["road_type"] == RoadType.STRAIGHT_THEN_ARC:
            return straight_then_arc(v["road_s0"], v["road_radius"] / k, v["road_direction"], L)
        if v["road_type"] == RoadType.CLOTHOID:
            return clothoid(v["road_s0"], v["clothoid_length"], v["road_radius"] / k,
                            v["road_direction"], L)
        if not table(self.values, "road_table"):
            raise ParameterError("road_type 2 needs road_table, the name of a CSV (s, curvature)")
        s, kap = read_table(self.resolve(table(self.values, "road_table")), ("s", "curvature"))
        return tabulated(s, kap * k, L)

    def speed(self) -> SpeedProfile:
        v = self.values
        if not table(self.values, "speed_table"):
            return SpeedProfile(v["vx0"], scale=v["speed_scale"])
        path = self.resolve(table(self.values, "speed_table"))
        over = "distance" if (_header(path) or ["t"])[0] == "s" else "time"
        x, vx = read_table(path, ("s" if over == "distance" else "t", "vx"))
        return SpeedProfile(v["vx0"], tuple(x), tuple(vx), over, v["speed_scale"])

    def outages(self) -> tuple[tuple[float, float, float], ...]:
        if not table(self.values, "outage_table"):
            return ()
        a, b, q = read_table(self.resolve(table(self.values, "outage_table")),
                             ("s_start", "s_end", "quality"))
        return tuple(zip(a.tolist(), b.tolist(), q.tolist()))

    def publish(self, measure: bool = True) -> None:
        """The outputs now; ``measure`` False (between sample instants): the camera's
        outputs are the last measurement's."""
        v = self.values
        out = self.plant.outputs()
        sides = zip(("left", "right"), self.camera.measure(self.plant, out)) if measure else ()
        for side, obs in sides:
            if obs is None:
                v[f"{side}_ey"] = v[f"{side}_ephi"] = v[f"{side}_c"] = v[f"{side}_dc"] = 0.0
                v[f"{side}_quality"] = 0.0
                v[f"{side}_range"] = 0.0
            else:
                v[f"{side}_ey"], v[f"{side}_ephi"] = obs.ey, obs.ephi
                v[f"{side}_c"], v[f"{side}_dc"] = obs.c, obs.dc
                v[f"{side}_quality"], v[f"{side}_range"] = obs.quality, obs.range
        for j, c in enumerate(self.plant.curvature_preview(N_MAX + 1, out=out)):
            v[f"c_preview[{j}]"] = float(c)
        v["vx"], v["yaw_rate"], v["vy"] = out.vx, out.yaw_rate, out.vy
        v["true_e_y"], v["true_e_phi"] = out.e_y, out.e_phi
        v["X"], v["Y"], v["psi"], v["s"] = out.X, out.Y, out.psi, out.s
        v["curvature"], v["a_y"] = out.curvature, out.a_y

    # -------------------------------------------------------------- hooks
    def build_model(self) -> None:
        v = self.values
        veh = self.vehicle_params()
        road, speed, dt = self.road(), self.speed(), v["dt"]
        if v["model"] == PlantModel.LINEAR_ERROR:
            self.plant = LinearErrorPlant(veh, road, speed, dt, v["ey0"], v["ephi0"],
                                          v["lateral_force"])
        else:
            self.plant = BicyclePlant(veh, road, speed, dt, v["ey0"], v["ephi0"],
                                      v["lateral_force"])
        cam = CameraParams(lane_width=v["lane_width"], d_s=v["d_s"], range=v["camera_range"],
                           noise_ey=v["noise_ey"], noise_ephi=v["noise_ephi"],
                           noise_c=v["noise_c"], latency=v["latency"], dropout=v["dropout"],
                           outages=self.outages(), seed=v["seed"])
        self.camera = Camera(cam, dt)
        self._delta = 0.0
        self.publish()

    def _hold_delta(self) -> None:
        d = self.input("delta")
        if not math.isfinite(d):
            self.note(f"input delta = {d!r} is not finite: holding the last valid "
                      f"{self._delta!r} rad", Fmi2Status.warning)
        else:
            self._delta = d

    def model_advance(self, to: float, length: float) -> None:
        """A part of a sample interval: the plant integrates it; the camera measures only
        when it ends at the sample instant (``to == dt``)."""
        self._hold_delta()
        self.plant.advance(self._delta, to, length)
        self.publish(measure=to == self.plant.dt)

    def model_step(self, n: int) -> None:
        self._hold_delta()
        for i in range(n):
            self.plant.step(self._delta)
            if i < n - 1:
                self.camera.measure(self.plant)     # the camera ticks every plant sample
        self.publish()

    def model_state(self) -> dict:
        return {"plant": self.plant.get_state(), "camera": self.camera.get_state(),
                "delta": self._delta}

    def restore_model_state(self, state: dict) -> None:
        self.plant.set_state(state["plant"])
        self.camera.set_state(state["camera"])
        self._delta = float(state["delta"])
