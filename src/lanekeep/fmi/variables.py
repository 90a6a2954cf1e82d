"""The FMU interface contract (DESIGN.md): every variable of both FMUs, in one table each.

The slave scripts register their variables from these tables and the build writes
modelDescription.xml from them, so a name, unit, range or description lives in
exactly one place. Value reference 0 of each FMU is ``last_set_refused``, which
the native loader (``fmi_loader.c``) reads to turn a refused write into
``fmi2Discard``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

#: Unit name -> SI base-unit exponents, for <UnitDefinitions>.
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "s": {"s": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "1/s": {"s": -1},
    "1/m": {"m": -1},
    "1/m2": {"m": -2},
    "s2/m2": {"s": 2, "m": -2},
    "1/rad2": {"rad": -2},
    "s2/rad2": {"s": 2, "rad": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/rad": {"kg": 1, "m": 1, "s": -2, "rad": -1},
}

#: Unit -> (display unit, factor): a tool shows ``factor * value`` in the display unit
#: (FMI 2.0 <DisplayUnit>), and every variable in that unit names it as its displayUnit.
DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "rad": ("deg", 180.0 / math.pi),
    "rad/s": ("deg/s", 180.0 / math.pi),
    "m/s": ("km/h", 3.6),
}

#: Unit -> the physical quantity of every Real variable in it (FMI 2.0 ``quantity``); the
#: units of weights and of more than one kind of quantity (1, 1/m2, 1/s, ...) have none.
QUANTITIES: dict[str, str] = {
    "m": "Length",
    "s": "Time",
    "m/s": "Velocity",
    "m/s2": "Acceleration",
    "rad": "Angle",
    "rad/s": "AngularVelocity",
    "1/m": "Curvature",
    "kg": "Mass",
    "kg.m2": "MomentOfInertia",
    "N": "Force",
    "N/rad": "CorneringStiffness",
}


@dataclass(frozen=True)
class EnumType:
    """An FMI 2.0 Enumeration (a <SimpleType> of <TypeDefinitions>) of an Integer variable
    whose values are modes or statuses: ``items`` are (name, value, description). The FMU
    still reads and writes it with fmi2GetInteger/fmi2SetInteger (FMI 2.0, 2.2.3)."""

    name: str
    description: str
    items: tuple[tuple[str, int, str], ...]


#: The enumerations; their item names and values are those of the library's IntEnums
#: (lanekeep.control.modes, lanekeep.world.plant.PlantModel, lanekeep.world.road.RoadType).
STATUS = EnumType("Status", "the controller's operating status: the highest that applies", (
    ("ok", 0, "both marker sides usable"),
    ("one_side", 1, "one marker side: Eq. (4) with the remembered lane width"),
    ("lane_lost", 2, "no usable marker: dead reckoning for lost_timeout, then feedforward only"),
    ("low_speed", 3, "vx below v_min: the last command held"),
    ("rejected", 4, "an input was rejected (NaN/inf, speed above the gain table)"),
))
SAFEGUARD_MODE = EnumType("SafeguardMode", "which safeguard supervises the command", (
    ("paper", 0, "the paper's closed-form barrier, Eq. (33)-(35)"),
    ("robust", 1, "the robust safeguard, (R1)-(R6)"),
    ("measurement", 2, "the measurement-robust safeguard, (M0)-(M6) on (R1)-(R6)"),
))
PREVIEW_SOURCE = EnumType("PreviewSource", "where the feedforward takes the road curvature "
                          "from", (
    ("camera", 0, "the camera's marker polynomial, Eq. (22)"),
    ("samples", 1, "the previewed curvature samples c_preview, Eq. (20)"),
))
PLANT_MODEL = EnumType("PlantModel", "the plant's vehicle model", (
    ("linear_error", 0, "the paper's linear error dynamics, Eq. (6), exact ZOH"),
    ("bicycle", 1, "dynamic bicycle in the global frame"),
))
ROAD_TYPE = EnumType("RoadType", "the road's geometry", (
    ("straight_then_arc", 0, "a straight of road_s0, then an arc of road_radius"),
    ("clothoid", 1, "a straight, a linear-curvature transition of clothoid_length, an arc"),
    ("table", 2, "curvature over distance from the CSV road_table"),
))
SCENARIO_TABLES = EnumType("ScenarioTables", "built-in tables of the plant's resources", (
    ("none", 0, "no built-in table: road_table, speed_table, outage_table as given"),
    ("open_road", 1, "the open road's tables, scenarios/open_road_*.csv"),
    ("test_track", 2, "the test track's tables, scenarios/test_track_*.csv"),
))
#: The file of a built-in scenario's table: SCENARIO_FILES[table] % scenario name.
SCENARIO_FILES = {"road_table": "scenarios/%s_road.csv", "speed_table": "scenarios/%s_speed.csv",
                  "outage_table": "scenarios/%s_outages.csv"}
ROAD_DIRECTION = EnumType("RoadDirection", "the turn of the arc", (
    ("right", -1, "right-hand arc"),
    ("left", 1, "left-hand arc"),
))


@dataclass(frozen=True)
class VarSpec:
    """One FMI 2.0 scalar variable.

    ``kind`` is "parameter" (fixed), "tunable", "input", "output", "local" or
    "constant"; it determines causality, variability and initial.
    """

    name: str
    type: str                     # Real | Integer | Boolean | String
    kind: str
    start: float | int | bool | str | None
    description: str
    unit: str | None = None
    min: float | int | None = None
    max: float | int | None = None
    #: Where the value lives in the library: ``"tuning.R"``, ``"tuning.q[0]"``,
    #: ``"setup.vehicle.m"``, ``"setup.fusion.d_s"`` (None: FMU-only). The start value of a
    #: variable with a field is the dataclass default (:func:`with_defaults`).
    field: str | None = None
    #: An Integer that is a mode or status: its Enumeration (the modelDescription declares
    #: the variable as an Enumeration of this type; the FMU's C table keeps it Integer).
    enum: EnumType | None = None

    @property
    def quantity(self) -> str | None:
        return QUANTITIES.get(self.unit or "") if self.type == "Real" else None

    @property
    def display_unit(self) -> str | None:
        shown = DISPLAY_UNITS.get(self.unit or "") if self.type == "Real" else None
        return shown[0] if shown else None

    @property
    def causality(self) -> str:
        return {"parameter": "parameter", "tunable": "parameter", "input": "input",
                "output": "output", "local": "local", "constant": "local"}[self.kind]

    def variability(self, continuous_outputs: bool) -> str:
        if self.kind == "parameter":
            return "fixed"
        if self.kind == "tunable":
            return "tunable"
        if self.kind == "constant":
            return "constant"
        if self.type != "Real":
            return "discrete"
        if self.kind == "output":
            return "continuous" if continuous_outputs else "discrete"
        if self.kind == "local":
            return "discrete"
        return "continuous"

    @property
    def initial(self) -> str | None:
        if self.kind in ("parameter", "tunable", "constant"):
            return "exact"
        if self.kind in ("output", "local"):
            return "calculated"
        return None               # inputs carry a start, no initial


N_MAX = 100


def _F(field: str, name: str, type_: str, kind: str, description: str, unit: str | None = None,
       min: float | int | None = None, max: float | int | None = None,
       enum: EnumType | None = None) -> VarSpec:
    """A variable bound to a library field; its start is the field's default."""
    return VarSpec(name, type_, kind, None, description, unit, min, max, field, enum)


def library_defaults() -> dict[str, Any]:
    """The objects whose defaults are the FMU start values (imported late: no cycle)."""
    from lanekeep.control.controller import Setup, Tuning
    return {"tuning": Tuning(), "setup": Setup()}


def get_field(roots: dict[str, Any], path: str) -> Any:
    """The value at ``path`` (``"setup.vehicle.m"``, ``"tuning.q[2]"``) below ``roots``."""
    head, *rest = path.split(".")
    obj = roots[head]
    for part in rest:
        name, _, index = part.partition("[")
        obj = getattr(obj, name)
        if index:
            obj = obj[int(index.rstrip("]"))]
    return obj


def field_bound(roots: dict[str, Any], path: str):
    """The :class:`~lanekeep.control.ranges.Bound` of the field at ``path`` below
    ``roots`` (``"setup.vehicle.m"``, ``"tuning.q[2]"``), or None when it has no range."""
    from lanekeep.control.ranges import bounds

    head, _, last = path.rpartition(".")
    container = get_field(roots, head)
    return next((b for b in bounds(type(container)) if b.path == last), None)


def with_defaults(specs: list[VarSpec]) -> tuple[VarSpec, ...]:
    """``specs`` with each field-bound start taken from the library's defaults, and each
    field-bound parameter's min/max from the field's range
    (:func:`lanekeep.control.ranges.ranged`): a range is written once, in the field.

    Raises
    ------
    ValueError
        A row gives min/max of a ranged field (a second place), or a parameter's range
        is open on a side (FMI declares closed ranges).
    """
    roots = library_defaults()
    out = []
    for v in specs:
        if v.field is not None:
            value = get_field(roots, v.field)
            v = dataclasses.replace(v, start=type(v.start)(value) if v.start is not None
                                    else (bool(value) if v.type == "Boolean" else
                                          int(value) if v.type == "Integer" else float(value)))
            b = field_bound(roots, v.field) if v.kind in ("parameter", "tunable") \
                and v.field is not None else None
            if b is not None:
                if v.min is not None or v.max is not None:
                    raise ValueError(f"{v.name}: its range is {v.field}'s; the row repeats it")
                if b.low is None or b.high is None:
                    raise ValueError(f"{v.name}: {v.field}'s range [{b.low}, {b.high}] is "
                                     f"open; a declared range is closed")
                v = dataclasses.replace(v, min=b.low, max=b.high)
        if v.enum is not None and v.min is None and v.max is None:
            values = [value for _, value, _ in v.enum.items]
            v = dataclasses.replace(v, min=min(values), max=max(values))
        out.append(v)
    return tuple(out)


def from_values(specs, values: dict[str, Any], root: str, default: Any, **extra: Any) -> Any:
    """The library object ``root`` (``"tuning"``, ``"setup"``) rebuilt from FMU ``values``.

    Starts from ``default`` and replaces every field bound to a variable of ``specs``
    (nested dataclasses and tuple entries included), then the keyword ``extra`` fields;
    the dataclasses' own checks run on the result.
    """
    updates: dict[str, Any] = {}
    for v in specs:
        if v.field is not None and v.field.startswith(root + "."):
            updates[v.field[len(root) + 1:]] = values[v.name]
    return _replace(default, updates, extra)


def _replace(obj: Any, updates: dict[str, Any], extra: dict[str, Any]) -> Any:
    direct: dict[str, Any] = dict(extra)
    nested: dict[str, dict[str, Any]] = {}
    items: dict[str, dict[int, Any]] = {}
    for path, value in updates.items():
        head, dot, rest = path.partition(".")
        name, bracket, index = head.partition("[")
        if dot:
            nested.setdefault(name, {})[rest] = value
        elif bracket:
            items.setdefault(name, {})[int(index.rstrip("]"))] = value
        else:
            direct[name] = value
    for name, sub in nested.items():
        direct[name] = _replace(getattr(obj, name), sub, {})
    for name, entries in items.items():
        seq = list(getattr(obj, name))
        for i, value in entries.items():
            seq[i] = value
        direct[name] = tuple(seq)
    return dataclasses.replace(obj, **direct)


def values_of(specs, roots: dict[str, Any]) -> dict[str, Any]:
    """FMU variable name -> value, for every variable of ``specs`` bound below ``roots``."""
    return {v.name: get_field(roots, v.field) for v in specs
            if v.field is not None and v.field.split(".")[0] in roots}


def _refused() -> VarSpec:
    return VarSpec("last_set_refused", "Integer", "local", None,
                   "1 if the last fmi2Set*/fmi2DoStep call refused a value (reason logged), "
                   "else 0",
                   min=0, max=1)


def _vehicle(p: str = "") -> list[VarSpec]:
    return [
        _F("setup.vehicle.m", "m", "Real", "parameter", f"{p}vehicle mass", "kg"),
        _F("setup.vehicle.Iz", "Iz", "Real", "parameter", f"{p}yaw moment of inertia", "kg.m2"),
        _F("setup.vehicle.lf", "lf", "Real", "parameter", f"{p}distance c.g. to front axle",
           "m"),
        _F("setup.vehicle.lr", "lr", "Real", "parameter", f"{p}distance c.g. to rear axle", "m"),
        _F("setup.vehicle.Caf", "Caf", "Real", "parameter",
           f"{p}cornering stiffness of one front wheel", "N/rad"),
        _F("setup.vehicle.Car", "Car", "Real", "parameter",
           f"{p}cornering stiffness of one rear wheel", "N/rad"),
        _F("setup.vehicle.steering_ratio", "steering_ratio", "Real", "parameter",
           f"{p}steering-wheel angle over front-wheel angle", "1"),
    ]


def _markers(kind: str, what: str) -> list[VarSpec]:
    out = []
    for side in ("left", "right"):
        out += [
            VarSpec(f"{side}_ey", "Real", kind, 1.8 if side == "left" else -1.8,
                    f"{side} marker lateral offset at the camera, left positive (Eq. 1){what}",
                    "m", -20.0, 20.0),
            VarSpec(f"{side}_ephi", "Real", kind, 0.0,
                    f"{side} marker heading relative to the vehicle (Eq. 1){what}", "rad",
                    -1.5, 1.5),
            VarSpec(f"{side}_c", "Real", kind, 0.0,
                    f"{side} marker curvature at the camera, left positive (Eq. 2){what}", "1/m",
                    -1.0, 1.0),
            VarSpec(f"{side}_dc", "Real", kind, 0.0,
                    f"{side} marker curvature rate per metre (Eq. 2){what}", "1/m2", -1.0, 1.0),
            VarSpec(f"{side}_quality", "Real", kind, 1.0,
                    f"{side} marker detection quality, 0 = not detected{what}", "1", 0.0, 1.0),
            VarSpec(f"{side}_range", "Real", kind, 40.0,
                    f"{side} marker visible range{what}", "m", 0.0, 300.0),
        ]
    return out


def _preview(kind: str, what: str) -> list[VarSpec]:
    return [VarSpec(f"c_preview[{j}]", "Real", kind, 0.0,
                    f"road curvature {j} controller steps ahead, c_R(k+{j}) (Eq. 12){what}",
                    "1/m", -1.0, 1.0) for j in range(N_MAX + 1)]


def _motion(kind: str, what: str) -> list[VarSpec]:
    return [
        VarSpec("vx", "Real", kind, 20.0, f"longitudinal speed{what}", "m/s", 0.0, 100.0),
        VarSpec("yaw_rate", "Real", kind, 0.0, f"yaw rate, left positive{what}", "rad/s",
                -10.0, 10.0),
        VarSpec("vy", "Real", kind, 0.0, f"lateral velocity of the c.g., body frame{what}",
                "m/s", -50.0, 50.0),
    ]


def _measurement() -> list[VarSpec]:
    """The measurement-robust safeguard's sensor model (``Setup.measurement``,
    lanekeep.control.measurement_safeguard.MeasurementBounds; derivation M0-M6 there).
    Ranges: MeasurementBounds' fields."""
    return [
        _F("setup.measurement.noise_ey", "measurement_noise_ey", "Real", "parameter",
           "measurement mode: declared offset noise std at quality 1, scaled by (1 - q) / q "
           "for a faded marker (M1)", "m"),
        _F("setup.measurement.noise_ephi", "measurement_noise_ephi", "Real", "parameter",
           "measurement mode: declared heading noise std at quality 1, scaled by (1 - q) / q "
           "(M1)", "rad"),
        _F("setup.measurement.sigmas", "measurement_sigmas", "Real", "parameter",
           "measurement mode: standard deviations the estimate's error box spans (M0)", "1"),
        _F("setup.measurement.range_ref", "measurement_range_ref", "Real", "parameter",
           "measurement mode: marker range below which the heading bound grows (M1)", "m"),
        _F("setup.measurement.process_ey", "measurement_process_ey", "Real", "parameter",
           "measurement mode: dead-reckoned offset prediction error per step, std (M0)", "m"),
        _F("setup.measurement.process_ephi", "measurement_process_ephi", "Real", "parameter",
           "measurement mode: dead-reckoned heading prediction error per step, std (M0)",
           "rad"),
        _F("setup.measurement.window", "measurement_window", "Integer", "parameter",
           "measurement mode: steps of the heading history that tests the latency "
           "hypotheses (M5)"),
        _F("setup.measurement.latency_tol", "measurement_latency_tol", "Real", "parameter",
           "measurement mode: heading tolerance of the latency test beyond the measured "
           "noise (M5)", "rad"),
    ]


def _robust() -> list[VarSpec]:
    """The safeguard mode and the robust safeguard's declared bounds (``Setup.robust``,
    lanekeep.control.robust_bounds.RobustBounds; derivation R1-R6 in
    lanekeep.control.robust_barrier). Ranges: the RobustBounds checks."""
    return [
        _F("setup.safeguard_mode", "safeguard_mode", "Integer", "parameter",
           "safeguard while barrier_enabled: 0 the paper's barrier (Eq. 33-35), 1 the robust "
           "safeguard (R1-R6: prediction over robust_horizon, rate-limit aware, every model of "
           "the stiffness x mass box, force +-robust_lateral_force, latency hypotheses), 2 the "
           "measurement-robust safeguard (M0-M6: R1-R6 on a quality-weighted estimate, "
           "tightened by its error bound from the markers; measurement_* parameters)",
           enum=SAFEGUARD_MODE),
        _F("setup.robust.latency", "robust_latency", "Real", "parameter",
           "robust mode: bound on camera latency beyond sensor_latency (hypotheses R6)", "s"),
        _F("setup.robust.horizon", "robust_horizon", "Real", "parameter",
           "robust mode: prediction horizon T_p of (R1), round(T_p / dt) steps", "s"),
        _F("setup.robust.lateral_force", "robust_lateral_force", "Real", "parameter",
           "robust mode: bound on a lateral force at the c.g. (R3)", "N"),
        _F("setup.robust.stiffness[0]", "robust_stiffness_min", "Real", "parameter",
           "robust mode: lowest cornering stiffness, factor on Caf and Car (R3)", "1"),
        _F("setup.robust.stiffness[1]", "robust_stiffness_max", "Real", "parameter",
           "robust mode: highest cornering stiffness, factor on Caf and Car (R3)", "1"),
        _F("setup.robust.mass[0]", "robust_mass_min", "Real", "parameter",
           "robust mode: lowest mass and yaw inertia, factor on m and Iz (R3)", "1"),
        _F("setup.robust.mass[1]", "robust_mass_max", "Real", "parameter",
           "robust mode: highest mass and yaw inertia, factor on m and Iz (R3)", "1"),
        _F("setup.robust.heading_error", "robust_heading_error", "Real", "parameter",
           "robust mode: bound on the heading estimate's error (hypotheses R6)", "rad"),
    ]


CONTROLLER_VARIABLES: tuple[VarSpec, ...] = with_defaults([
    _refused(),
    _F("setup.N_max", "N_max", "Integer", "constant",
       "longest preview window (build-time constant): c_preview has N_max + 1 entries"),
    # tunable
    _F("tuning.q[0]", "q_ey", "Real", "tunable", "weight of e_y^2 in Q (Eq. 9)", "1/m2"),
    _F("tuning.q[1]", "q_dey", "Real", "tunable", "weight of de_y^2 in Q (Eq. 9)", "s2/m2"),
    _F("tuning.q[2]", "q_ephi", "Real", "tunable", "weight of e_phi^2 in Q (Eq. 9)", "1/rad2"),
    _F("tuning.q[3]", "q_dephi", "Real", "tunable", "weight of de_phi^2 in Q (Eq. 9)",
       "s2/rad2"),
    _F("tuning.R", "R", "Real", "tunable", "weight of delta^2 (Eq. 9)", "1/rad2"),
    _F("tuning.N", "N", "Integer", "tunable", "preview steps (window of N+1 samples, Eq. 12)",
            min=0, max=N_MAX),
    _F("tuning.e_ym", "e_ym", "Real", "tunable", "lateral bound of the safe ellipse (Eq. 25)", "m"),
    _F("tuning.e_phim", "e_phim", "Real", "tunable", "heading bound of the safe ellipse (Eq. 25)",
       "rad"),
    _F("tuning.gamma", "gamma", "Real", "tunable", "barrier decay rate gamma (Eq. 27)", "1/s"),
    _F("tuning.epsilon", "epsilon", "Real", "tunable", "barrier slack epsilon (Eq. 27)", "1"),
    _F("tuning.preview_enabled", "preview_enabled", "Boolean", "tunable",
            "true: preview law (Eq. 20/22); false: PD baseline (Eq. 24)"),
    _F("tuning.barrier_enabled", "barrier_enabled", "Boolean", "tunable",
            "true: the safety barrier supervises the command (Eq. 35)"),
    _F("tuning.preview_source", "preview_source", "Integer", "tunable",
            "feedforward source: 0 camera polynomial (Eq. 22), 1 curvature samples (Eq. 20)",
            enum=PREVIEW_SOURCE),
    _F("tuning.tracking", "tracking", "Boolean", "tunable",
       "false: the paper's design (Eq. 9 penalises delta); true: the tracking design, its cost "
       "measured from the steady arc of the previewed curvature (zero steady error on an arc; "
       "readme, T1-T4); a change redesigns the gains"),
    # fixed
    *_vehicle(),
    _F("setup.dt", "dt", "Real", "parameter",
            "controller sample time: it samples at t0 + k dt whatever the communication step", "s"),
    _F("setup.fusion.d_s", "d_s", "Real", "parameter", "camera position ahead of the c.g. (Eq. 3)",
       "m"),
    _F("setup.fusion.d_o", "d_o", "Real", "parameter",
            "desired offset of the c.g. from the lane centre, left positive (Eq. 4-5)", "m"),
    _F("setup.fusion.lane_width", "lane_width", "Real", "parameter",
            "lane width assumed until both markers have been seen", "m"),
    _F("setup.delta_max", "delta_max", "Real", "parameter", "front-wheel angle limit", "rad"),
    _F("setup.delta_rate_max", "delta_rate_max", "Real", "parameter", "front-wheel rate limit",
       "rad/s"),
    _F("setup.v_min", "v_min", "Real", "parameter",
            "speed below which the controller holds its last command (status 3)", "m/s"),
    _F("setup.v_max", "v_max", "Real", "parameter", "highest speed of the gain table", "m/s"),
    _F("setup.lost_timeout", "lost_timeout", "Real", "parameter",
            "dead reckoning time after the markers are lost, then feedforward only", "s"),
    _F("setup.sensor_latency", "sensor_latency", "Real", "parameter",
            "known age of the camera markers; the estimate is carried forward to the present "
            "with the yaw rate and lateral velocity", "s"),
    # inputs
    *_markers("input", ""),
    *_preview("input", ""),
    *_motion("input", ""),
    # outputs
    VarSpec("delta", "Real", "output", None, "front-wheel steering command, left positive",
            "rad", -1.5, 1.5),
    VarSpec("steering_wheel_angle", "Real", "output", None,
            "steering-wheel angle steering_ratio * delta", "rad"),
    VarSpec("delta_star", "Real", "output", None,
            "nominal command before the barrier (preview or PD)", "rad"),
    VarSpec("delta_feedback", "Real", "output", None, "feedback part -K_b x (Eq. 20)", "rad"),
    VarSpec("delta_feedforward", "Real", "output", None,
            "feedforward part on the previewed curvature (Eq. 20/22)", "rad"),
    VarSpec("delta_bar", "Real", "output", None,
            "barrier bound (Eq. 34); +-10 rad means no effective bound", "rad", -10.0, 10.0),
    VarSpec("h", "Real", "output", None, "control barrier function h = 1 - x'wx (Eq. 26)", "1"),
    VarSpec("barrier_active", "Boolean", "output", None,
            "true while the barrier changes the command"),
    VarSpec("saturated", "Boolean", "output", None,
            "true while the angle or rate limit changes the command"),
    VarSpec("status", "Integer", "output", None,
            "0 ok, 1 one lane side, 2 lane lost, 3 below v_min, 4 input rejected "
            "(the highest that applies)", min=0, max=4, enum=STATUS),
    VarSpec("e_y", "Real", "output", None, "estimated lateral error, left of the path positive",
            "m"),
    VarSpec("de_y", "Real", "output", None, "estimated lateral error rate", "m/s"),
    VarSpec("e_phi", "Real", "output", None, "estimated heading error", "rad"),
    VarSpec("de_phi", "Real", "output", None, "estimated heading error rate", "rad/s"),
    # fixed, the safeguard mode (appended: the value references above are unchanged)
    *_robust(),
    *_measurement(),
])

PLANT_VARIABLES: tuple[VarSpec, ...] = with_defaults([
    _refused(),
    *_vehicle(),
    VarSpec("model", "Integer", "parameter", 0,
            "0: linear error dynamics of Eq. (6), exact ZOH; 1: dynamic bicycle in the "
            "global frame", min=0, max=1, enum=PLANT_MODEL),
    VarSpec("dt", "Real", "parameter", 0.04,
            "plant sample time: the camera measures and vx is held at t0 + k dt, any "
            "communication step is integrated", "s", 0.001, 1.0),
    VarSpec("vx0", "Real", "parameter", 20.0, "constant speed, or the speed before the table",
            "m/s", 0.0, 100.0),
    VarSpec("speed_table", "String", "parameter", "",
            "CSV of speed over time (header t,vx) or over distance (header s,vx), a path "
            "inside the FMU's resources; empty = constant vx0"),
    VarSpec("speed_scale", "Real", "parameter", 1.0, "factor on every speed (vx0 or table)",
            "1", 0.1, 3.0),
    VarSpec("road_type", "Integer", "parameter", 0,
            "0 straight then arc, 1 straight, clothoid, arc, 2 curvature table", min=0, max=2,
            enum=ROAD_TYPE),
    VarSpec("road_s0", "Real", "parameter", 100.0, "length of the initial straight", "m",
            0.0, 1e5),
    VarSpec("road_radius", "Real", "parameter", 200.0, "radius of the arc", "m", 1.0, 1e6),
    VarSpec("road_direction", "Integer", "parameter", 1, "+1 left-hand arc, -1 right-hand arc",
            min=-1, max=1, enum=ROAD_DIRECTION),
    VarSpec("clothoid_length", "Real", "parameter", 50.0,
            "length of the linear-curvature transition (road_type 1)", "m", 0.1, 1e4),
    VarSpec("road_table", "String", "parameter", "",
            "CSV (s [m], curvature [1/m]), a path inside the FMU's resources (road_type 2)"),
    VarSpec("curvature_scale", "Real", "parameter", 1.0,
            "factor on the road curvature (1/scale on road_radius)", "1", 0.1, 3.0),
    VarSpec("road_length", "Real", "parameter", 3000.0, "length of the tabulated road geometry",
            "m", 10.0, 1e4),
    VarSpec("lane_width", "Real", "parameter", 3.6, "distance between the markers", "m",
            1.0, 10.0),
    VarSpec("ey0", "Real", "parameter", 0.0, "initial lateral error", "m", -5.0, 5.0),
    VarSpec("ephi0", "Real", "parameter", 0.0, "initial heading error", "rad", -1.0, 1.0),
    VarSpec("lateral_force", "Real", "parameter", 0.0,
            "constant lateral disturbance force at the c.g. (wind, bank angle), left positive",
            "N", -1e5, 1e5),
    VarSpec("d_s", "Real", "parameter", 0.4, "camera position ahead of the c.g.", "m",
            -5.0, 5.0),
    VarSpec("camera_range", "Real", "parameter", 40.0,
            "distance over which the marker polynomial is fitted", "m", 5.0, 200.0),
    VarSpec("noise_ey", "Real", "parameter", 0.0, "std of marker offset noise", "m", 0.0, 1.0),
    VarSpec("noise_ephi", "Real", "parameter", 0.0, "std of marker heading noise", "rad",
            0.0, 1.0),
    VarSpec("noise_c", "Real", "parameter", 0.0, "std of marker curvature noise", "1/m",
            0.0, 1.0),
    VarSpec("latency", "Real", "parameter", 0.0, "camera latency (rounded to whole dt)", "s",
            0.0, 1.0),
    VarSpec("dropout", "Real", "parameter", 0.0, "probability a marker side is lost in a step",
            "1", 0.0, 1.0),
    VarSpec("outage_table", "String", "parameter", "",
            "CSV (s_start, s_end, quality) of road stretches with faded (0 < quality < 1) or no "
            "(quality 0) markers; empty = none"),
    VarSpec("seed", "Integer", "parameter", 0, "seed of the camera noise and dropout",
            min=0, max=2147483647),
    VarSpec("delta", "Real", "input", 0.0, "front-wheel steering angle, left positive", "rad",
            -1.5, 1.5),
    *_markers("output", ", as the camera reports it"),
    *_preview("output", ", from the road map"),
    *_motion("output", ""),
    VarSpec("true_e_y", "Real", "output", None, "true lateral error of the c.g.", "m"),
    VarSpec("true_e_phi", "Real", "output", None, "true heading error", "rad"),
    VarSpec("X", "Real", "output", None, "global position X of the c.g.", "m"),
    VarSpec("Y", "Real", "output", None, "global position Y of the c.g.", "m"),
    VarSpec("psi", "Real", "output", None, "yaw angle", "rad"),
    VarSpec("s", "Real", "output", None, "distance along the road", "m"),
    VarSpec("curvature", "Real", "output", None, "road curvature at s", "1/m"),
    VarSpec("a_y", "Real", "output", None, "lateral acceleration", "m/s2"),
    # appended: the value references above are unchanged
    VarSpec("scenario", "Integer", "parameter", 0,
            "built-in tables for whichever of road_table, speed_table and outage_table is "
            "empty, for hosts that set no String parameter: 0 none, 1 open_road, "
            "2 test_track (resources/scenarios/<name>_road.csv, _speed.csv, _outages.csv)",
            min=0, max=2, enum=SCENARIO_TABLES),
])


BEGIN, END = "<!-- variables:begin -->", "<!-- variables:end -->"


def markdown_table(variables, continuous_outputs: bool) -> str:
    """The variables as a markdown table (for the FMU folders' readme.md)."""
    rows = ["| vr | name | causality | variability | type | unit | start | min | max | "
            "description |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for i, v in enumerate(variables):
        start = "" if v.start is None else (f"{v.start:.6g}" if isinstance(v.start, float)
                                            else str(v.start))
        rng = [("" if x is None else f"{x:g}") for x in (v.min, v.max)]
        rows.append(f"| {i} | `{v.name}` | {v.causality} | {v.variability(continuous_outputs)} "
                    f"| {v.type} | {v.unit or ''} | {start} | {rng[0]} | {rng[1]} | "
                    f"{v.description} |")
    return "\n".join(rows)


def readme_with_table(text: str, variables, continuous_outputs: bool) -> str:
    """``text`` with the part between the variables markers replaced by the table."""
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:a] + "\n" + markdown_table(variables, continuous_outputs) + "\n" + text[b:]
