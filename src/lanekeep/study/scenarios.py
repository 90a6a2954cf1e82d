"""The scenario library: the paper's simulation, an open road, a test track.

Each scenario is a road (curvature over distance, with clothoid transitions), a
speed profile (over distance, slowing in curves to a lateral-acceleration limit),
marker outages (faded or absent stretches) and a plant model. It exists in three
forms from one definition here: FMU parameters of the plant (tables as CSV in the
plant FMU's resources, ``scenarios/``), an SSP plant parameter set of the same name,
and an in-process :class:`lanekeep.sim.loop.Scenario`.

* ``paper``: Section 5.B, straight 100 m then R = 200 m, 20 m/s, the linear error
  plant of Eq. (6) (model 0).
* ``open_road``: like the paper's Ann Arbor drive (Fig. 7-8): curves down to R = 75 m,
  32 km/h then 50 km/h, slowing in curves, a stretch of faded markers and an
  intersection with none; dynamic bicycle (model 1).
* ``test_track``: like the Mcity highway loop (Fig. 9): 60 km/h straights, tight turns
  (R = 25-40 m) at reduced speed, short marker outages in the turns; model 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lanekeep.errors import ParameterError, check_time
from lanekeep.world.road import RoadType


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario of the library (see the module docstring)."""

    name: str
    description: str
    model: int
    segments: tuple[tuple[float, float], ...] = ()     # (length m, curvature 1/m)
    transition: float = 20.0                             # clothoid length between segments, m
    set_speeds: tuple[tuple[float, float], ...] = ()     # (from s, set speed m/s)
    a_lat_max: float = 1.5                               # m/s^2, speed cap in curves
    a_lon_max: float = 0.8                               # m/s^2, speed changes
    outages: tuple[tuple[float, float, float], ...] = ()  # (s_start, s_end, quality)
    vx: float | None = None                              # constant speed (no table)
    straight_then_arc: tuple[float, float] | None = None  # (s0, radius) of road_type 0
    stop_time: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "stop_time", check_time(f"ScenarioSpec({self.name!r}).stop_time",
                                                         self.stop_time, allow_none=True))

    # ------------------------------------------------------------------ tables
    def road_table(self) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoints (s, curvature): segments joined by linear-curvature transitions."""
        s, k = [0.0], [self.segments[0][1]]
        pos = 0.0
        for i, (length, kap) in enumerate(self.segments):
            if i > 0 and kap != self.segments[i - 1][1]:
                pos += self.transition
                s.append(pos)
                k.append(kap)
            pos += length
            s.append(pos)
            k.append(kap)
        return np.array(s), np.array(k)

    @property
    def length(self) -> float:
        if self.straight_then_arc:
            return 3000.0
        return float(self.road_table()[0][-1])

    def speed_table(self, ds: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
        """Speed over distance: set speed, capped by sqrt(a_lat_max / |kappa|) looking 40 m
        ahead, then limited to +-a_lon_max (forward and backward passes)."""
        from lanekeep.world.road import tabulated

        s_pts, k_pts = self.road_table()
        road = tabulated(s_pts, k_pts)
        s = np.arange(0.0, s_pts[-1] + ds / 2, ds)
        starts = np.array([a for a, _ in self.set_speeds])
        vals = np.array([v for _, v in self.set_speeds])
        v = vals[np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(vals) - 1)]
        look = np.array([np.abs(road.curvature(np.linspace(x, x + 40.0, 9))).max() for x in s])
        v = np.minimum(v, np.sqrt(self.a_lat_max / np.maximum(look, 1e-9)))
        for i in range(1, len(v)):                      # accelerate at most a_lon_max
            v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * self.a_lon_max * ds))
        for i in range(len(v) - 2, -1, -1):             # brake at most a_lon_max
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * self.a_lon_max * ds))
        return s, v

    def duration(self) -> float:
        """Time to drive the road (or the scenario's stop_time)."""
        if self.stop_time is not None:
            return self.stop_time
        s, v = self.speed_table()
        t = np.concatenate([[0.0], np.cumsum(np.diff(s) / (0.5 * (v[1:] + v[:-1])))])
        return float(math.floor((t[-1] - 2.0) / 0.04) * 0.04)

    # ------------------------------------------------------------------ forms
    def table_files(self) -> dict[str, bytes]:
        """The CSV tables of this scenario, by file name (under scenarios/)."""
        if self.straight_then_arc:
            return {}
        files = {}
        s, k = self.road_table()
        files[f"{self.name}_road.csv"] = _csv(("s", "curvature"), s, k)
        s, v = self.speed_table()
        files[f"{self.name}_speed.csv"] = _csv(("s", "vx"), s, v)
        if self.outages:
            a, b, q = zip(*self.outages)
            files[f"{self.name}_outages.csv"] = _csv(("s_start", "s_end", "quality"), a, b, q)
        return files

    def plant_parameters(self) -> dict:
        """Start values of the plant FMU (tables named relative to its resources)."""
        if self.straight_then_arc:
            s0, r = self.straight_then_arc
            return {"model": self.model, "road_type": int(RoadType.STRAIGHT_THEN_ARC),
                    "road_s0": s0, "road_radius": r, "road_direction": 1, "vx0": self.vx}
        p = {"model": self.model, "road_type": int(RoadType.TABLE),
             "road_table": f"scenarios/{self.name}_road.csv",
             "speed_table": f"scenarios/{self.name}_speed.csv",
             "road_length": self.length + 200.0}
        if self.outages:
            p["outage_table"] = f"scenarios/{self.name}_outages.csv"
        return p

    def library_scenario(self, **overrides):
        """The same scenario for the in-process loop (:func:`lanekeep.sim.loop.simulate`)."""
        from lanekeep.sim.loop import Scenario
        from lanekeep.world.camera import CameraParams
        from lanekeep.world.road import straight_then_arc, tabulated
        from lanekeep.world.speed import SpeedProfile

        if self.straight_then_arc:
            road = straight_then_arc(*self.straight_then_arc)
            speed = SpeedProfile(self.vx)
        else:
            s, k = self.road_table()
            road = tabulated(s, k, self.length + 200.0)
            x, v = self.speed_table()
            speed = SpeedProfile(v[0], tuple(x), tuple(v), "distance")
        kwargs = dict(road=road, speed=speed, stop_time=self.duration(), model=self.model,
                      camera=CameraParams(outages=self.outages))
        kwargs.update(overrides)
        return Scenario(**kwargs)


def _csv(header, *cols) -> bytes:
    lines = [",".join(header)]
    lines += [",".join(repr(float(c)) for c in row) for row in zip(*cols)]
    return ("\n".join(lines) + "\n").encode()


SCENARIOS: dict[str, ScenarioSpec] = {
    "paper": ScenarioSpec(
        "paper", "Section 5.B: straight 100 m, then R = 200 m left, 20 m/s, model 0",
        model=0, vx=20.0, straight_then_arc=(100.0, 200.0), stop_time=20.0),
    "open_road": ScenarioSpec(
        "open_road", "open road: curves to R = 75 m, 32 then 50 km/h slowing in curves, "
        "faded markers at 330-400 m, none at the intersection 640-680 m, model 1",
        model=1,
        segments=((60.0, 0.0), (80.0, 1 / 150), (60.0, 0.0), (70.0, -1 / 100), (80.0, 0.0),
                  (80.0, 1 / 75), (140.0, 0.0), (120.0, -1 / 200), (100.0, 0.0),
                  (90.0, 1 / 120), (120.0, 0.0)),
        transition=25.0, set_speeds=((0.0, 32 / 3.6), (680.0, 50 / 3.6)), a_lat_max=1.2,
        outages=((330.0, 400.0, 0.35), (640.0, 680.0, 0.0))),
    "test_track": ScenarioSpec(
        "test_track", "test track: 60 km/h straights, turns of R = 40, 25, 30 m at reduced "
        "speed, 15 m marker outages in two turns, model 1",
        model=1,
        segments=((150.0, 0.0), (63.0, -1 / 40), (100.0, 0.0), (39.0, 1 / 25), (150.0, 0.0),
                  (94.0, -1 / 30), (120.0, 0.0)),
        transition=15.0, set_speeds=((0.0, 60 / 3.6),), a_lat_max=2.5, a_lon_max=1.5,
        outages=((190.0, 205.0, 0.0), (480.0, 495.0, 0.0))),
}


def get(name: str) -> ScenarioSpec:
    """The scenario ``name``, or ParameterError listing the valid names."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ParameterError(f"no scenario {name!r}; valid: {', '.join(SCENARIOS)}") from None


def write_tables(folder: Path) -> list[Path]:
    """Write every scenario's CSVs into ``folder`` (the plant's resources/scenarios)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for spec in SCENARIOS.values():
        for name, data in spec.table_files().items():
            (folder / name).write_bytes(data)
            out.append(folder / name)
    return out
