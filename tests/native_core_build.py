"""ctypes binding of the native controller core (fmu_src/LaneKeepingController/native).

Tests only: :func:`build` compiles the C sources with the system ``cc`` into a shared
library in a folder the caller gives (a pytest tmp folder) and :class:`Core` mirrors the
public structs of ``lk_design.h`` / ``lk_controller.h`` (the parameter structs from the
generator's field lists, :func:`lanekeep.fmi.native_codegen.struct_layout`, as
``lk_params.h`` is; their sizes are checked against ``lk_struct_size``), converts the library's dataclasses to them and drives one
controller instance with :class:`lanekeep.control.controller.Measurement` values.
"""

from __future__ import annotations

import ctypes as C
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from lanekeep.control.controller import Command, Measurement, Setup, Tuning
from lanekeep.control.lane import FusionParams
from lanekeep.control.measurement_safeguard import MeasurementBounds
from lanekeep.control.robust_bounds import RobustBounds
from lanekeep.control.vehicle import VehicleParams
from lanekeep.fmi.native_codegen import CONTROLLER_STRUCTS, struct_layout

NATIVE = Path(__file__).resolve().parents[1] / "fmu_src" / "LaneKeepingController" / "native"
SOURCES = ("lk_linalg.c", "lk_util.c", "lk_design.c", "lk_tracking.c", "lk_controller.c",
           "lk_step.c", "lk_safeguard.c", "lk_robust.c", "lk_measurement.c")
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC")
N_MAX, GRID_MAX, LAG_MAX = 100, 256, 256
ROBUST_LAT_MAX = 64          # LK_ROBUST_LAT_MAX (lk_robust.h)
MEAS_WINDOW_MAX = 32         # LK_MEAS_WINDOW_MAX (MeasurementBounds.window's range)
MEAS_HIST_MAX = 128          # LK_MEAS_HIST_MAX (lk_measurement.h)

D = C.c_double
PD = C.POINTER(C.c_double)
LOG_FN = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p)


def _mirror(cls: type) -> type:
    """The ctypes mirror of a library dataclass, from the generator's field list (the C
    struct of lk_params.h is generated from the same list)."""
    fields = []
    for m in struct_layout(cls):
        t = MIRRORS[m.nested] if m.nested else (D if m.ctype == "double" else C.c_int)
        fields.append((m.name, t * m.length if m.length else t))
    MIRRORS[cls] = type(CONTROLLER_STRUCTS[cls.__name__], (C.Structure,), {"_fields_": fields})
    return MIRRORS[cls]


MIRRORS: dict[type, type] = {}
Vehicle = _mirror(VehicleParams)
Fusion = _mirror(FusionParams)
RobustBoundsC = _mirror(RobustBounds)
MeasBoundsC = _mirror(MeasurementBounds)
SetupC = _mirror(Setup)
TuningC = _mirror(Tuning)


class Marker(C.Structure):
    _fields_ = [(n, D) for n in ("ey", "ephi", "c", "dc", "quality", "range")]


class Inputs(C.Structure):
    _fields_ = [("has_left", C.c_int), ("has_right", C.c_int), ("left", Marker),
                ("right", Marker), ("c_preview", PD), ("n_preview", C.c_int), ("vx", D),
                ("yaw_rate", D), ("vy", D)]


class Outputs(C.Structure):
    _fields_ = [("delta", D), ("delta_star", D), ("delta_feedback", D),
                ("delta_feedforward", D), ("delta_bar", D), ("h", D),
                ("barrier_active", C.c_int), ("saturated", C.c_int), ("status", C.c_int),
                ("x", D * 4), ("n_messages", C.c_int)]


class MeasMemory(C.Structure):
    """lk_meas_memory (lk_measurement.h)."""
    _fields_ = [("n_lat", C.c_int), ("n_s", C.c_int), ("n_keep", C.c_int), ("has_f", C.c_int),
                ("f", D * 4), ("rate_prev", D * 3), ("nu", D * 3), ("s_phi", D),
                ("n_heads", C.c_int), ("head_h", C.c_int),
                ("head_valid", C.c_int * (MEAS_WINDOW_MAX + 1)),
                ("heads", D * (MEAS_WINDOW_MAX + 1)), ("n_rates", C.c_int), ("head_r", C.c_int),
                ("rates", D * MEAS_HIST_MAX), ("J", D * (ROBUST_LAT_MAX + 1))]


class State(C.Structure):
    _fields_ = [("magic", C.c_uint), ("tuning", TuningC), ("delta_prev", D), ("x", D * 4),
                ("c_last", D), ("lost_time", D), ("width", D), ("n_rates", C.c_int),
                ("rates", (D * 3) * LAG_MAX), ("n_hist", C.c_int),
                ("hist", (D * 3) * ROBUST_LAT_MAX), ("meas", MeasMemory)]


class Gains(C.Structure):
    _fields_ = [("vx", D), ("dt", D), ("N", C.c_int), ("Kb", D * 4), ("Kf", D * (N_MAX + 1)),
                ("Kc", D), ("Kcd", D), ("Kc_inf", D), ("Kcd_inf", D), ("P", D * 16),
                ("zeta", D * 16)]


class GainTableC(C.Structure):
    _fields_ = [("n_speeds", C.c_int), ("N", C.c_int), ("q", D * 4), ("R", D), ("dt", D),
                ("vehicle", Vehicle), ("speeds", D * GRID_MAX), ("Kb", (D * 4) * GRID_MAX),
                ("Kf", (D * (N_MAX + 1)) * GRID_MAX), ("Kc", D * GRID_MAX),
                ("Kcd", D * GRID_MAX)]


def build(folder: Path) -> C.CDLL:
    """Compile the core with the system ``cc`` into ``folder``/liblkcore.so and load it."""
    return load(compile_core(folder))


def compile_core(folder: Path) -> Path:
    """Compile the core with the system ``cc`` into ``folder``/liblkcore.so; its path.

    ``LK_CORE_CC`` (a command, split on spaces) replaces ``cc`` and ``LK_CORE_CFLAGS``
    adds flags, e.g. ``LK_CORE_CC="python -m ziglang cc"`` to check clang's build or
    ``LK_CORE_CFLAGS="-O3 -march=native"`` to check that FMA contraction stays off.
    """
    cc = os.environ.get("LK_CORE_CC", "").split() or [shutil.which("cc") or ""]
    if not cc[0]:
        raise RuntimeError("no C compiler (cc) on PATH")
    out = Path(folder) / "liblkcore.so"
    extra = os.environ.get("LK_CORE_CFLAGS", "").split()
    from lanekeep.fmi.native_build import COMMON_DIR, common_c_files
    from lanekeep.fmi.native_codegen import write_core_sources

    generated = write_core_sources("LaneKeepingController", Path(folder) / "generated")
    proc = subprocess.run(["nice", "-n", "10", *cc, *CFLAGS, *extra, "-shared", "-I",
                           str(COMMON_DIR), "-I", str(NATIVE), "-I", str(generated[0].parent),
                           "-o", str(out), *(str(NATIVE / s) for s in SOURCES),
                           *map(str, generated), *map(str, common_c_files()), "-lm"],
                          capture_output=True,
                          text=True, check=False)
    if proc.returncode:
        raise RuntimeError(f"compiling the core failed:\n{proc.stderr}")
    return out


def load(path: Path) -> C.CDLL:
    """Load a compiled core, its functions declared and its struct sizes checked against
    the ctypes mirrors. (Each call gives a CDLL object of its own, so modules that
    declare more functions do not share their declarations.)"""
    lib = C.CDLL(str(path))
    _declare(lib)
    for which, cls in enumerate((SetupC, TuningC, Inputs, Outputs, State)):
        assert lib.lk_struct_size(which) == C.sizeof(cls), cls.__name__
    assert lib.lk_struct_size(6) == C.sizeof(GainTableC)
    assert lib.lk_struct_size(7) == C.sizeof(Gains)
    assert lib.lk_meas_struct_size(0) == C.sizeof(MeasMemory)
    return lib


def _declare(lib: C.CDLL) -> None:
    err = (C.c_char_p, C.c_size_t)
    sig = {
        "lk_struct_size": (C.c_size_t, [C.c_int]),
        "lk_meas_struct_size": (C.c_size_t, [C.c_int]),
        "lk_expm": (C.c_int, [C.c_int, PD, PD]),
        "lk_spectral_radius4": (C.c_int, [PD, PD]),
        "lk_discrete_model": (C.c_int, [C.POINTER(Vehicle), D, D, PD, PD, PD, *err]),
        "lk_dare": (C.c_int, [PD, PD, PD, D, PD, PD, *err]),
        "lk_dare_residual": (C.c_int, [PD, PD, PD, D, PD, PD]),
        "lk_design_preview": (C.c_int, [C.POINTER(Vehicle), D, PD, D, C.c_int, D,
                                        C.POINTER(Gains), *err]),
        "lk_speed_grid": (C.c_int, [D, D, D, PD, C.c_int, C.POINTER(C.c_int), *err]),
        "lk_table_design": (C.c_int, [C.POINTER(GainTableC), C.POINTER(Vehicle), PD, D, C.c_int,
                                      D, PD, C.c_int, *err]),
        "lk_table_at": (C.c_int, [C.POINTER(GainTableC), D, PD, PD, PD, PD, *err]),
        "lk_setup_check": (C.c_int, [C.POINTER(SetupC), *err]),
        "lk_tuning_check": (C.c_int, [C.POINTER(TuningC), C.c_int, *err]),
        "lk_tuning_needs_redesign": (C.c_int, [C.POINTER(TuningC), C.POINTER(TuningC)]),
        "lk_controller_init": (C.c_int, [C.c_void_p, C.POINTER(SetupC), C.POINTER(TuningC),
                                         *err]),
        "lk_controller_reset": (C.c_int, [C.c_void_p]),
        "lk_controller_validate": (C.c_int, [C.c_void_p, *err]),
        "lk_controller_retune": (C.c_int, [C.c_void_p, C.POINTER(TuningC),
                                           C.POINTER(GainTableC), *err]),
        "lk_controller_step": (C.c_int, [C.c_void_p, C.POINTER(Inputs), C.POINTER(Outputs),
                                         LOG_FN, C.c_void_p]),
        "lk_controller_step_rows": (C.c_int, [C.c_void_p, C.c_void_p, C.POINTER(Inputs),
                                              C.POINTER(Outputs), LOG_FN, C.c_void_p]),
        "lk_robust_prepare": (C.c_int, [C.c_void_p, C.POINTER(Vehicle), D,
                                        C.POINTER(RobustBoundsC), D, D, *err]),
        "lk_robust_prediction_rows": (C.c_int, [C.POINTER(Vehicle), D, D, C.c_int, PD, PD, PD]),
        "lk_robust_struct_size": (C.c_size_t, [C.c_int]),
        "lk_controller_get_state": (C.c_int, [C.c_void_p, C.POINTER(State)]),
        "lk_controller_set_state": (C.c_int, [C.c_void_p, C.POINTER(State),
                                              C.POINTER(GainTableC), *err]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args


def ptr(a: np.ndarray):
    """A double* to a C-contiguous float64 array (kept alive by the caller)."""
    assert a.dtype == np.float64 and a.flags.c_contiguous
    return a.ctypes.data_as(PD)


def to_c(obj):
    """A library dataclass (Setup, Tuning, VehicleParams, ...) as its C struct."""
    values = []
    for m in struct_layout(type(obj)):
        v = getattr(obj, m.name)
        values.append(to_c(v) if m.nested else (D * m.length)(*v) if m.length
                      else float(v) if m.ctype == "double" else int(v))
    return MIRRORS[type(obj)](*values)


vehicle_c = robust_c = meas_c = setup_c = tuning_c = to_c


class Core:
    """One native controller instance (the C struct in a ctypes buffer)."""

    def __init__(self, lib: C.CDLL, setup: Setup, tuning: Tuning) -> None:
        self.lib = lib
        self.buf = C.create_string_buffer(lib.lk_struct_size(5))
        self.err = C.create_string_buffer(1024)
        self.work = GainTableC()
        self.setup, self.tuning = setup, tuning
        self._setup_c, self._tuning_c = setup_c(setup), tuning_c(tuning)
        rc = lib.lk_controller_init(self.buf, C.byref(self._setup_c), C.byref(self._tuning_c),
                                    self.err, len(self.err))
        if rc:
            raise ValueError(self.err.value.decode())
        self.rows = None               # the robust safeguard's prediction rows (robust mode)
        if int(setup.safeguard_mode):
            self.rows = C.create_string_buffer(lib.lk_robust_struct_size(0))
            sc = self._setup_c
            rc = lib.lk_robust_prepare(self.rows, C.byref(sc.vehicle), sc.dt, C.byref(sc.robust),
                                       sc.v_min, sc.v_max, self.err, len(self.err))
            if rc:
                raise ValueError(self.err.value.decode())
        self.messages: list[tuple[int, str]] = []
        self._log = LOG_FN(lambda env, level, msg: self.messages.append((level, msg.decode())))
        self._inp, self._out = Inputs(), Outputs()
        self._cp = np.zeros(0)

    def retune(self, tuning: Tuning) -> None:
        t = tuning_c(tuning)
        rc = self.lib.lk_controller_retune(self.buf, C.byref(t), C.byref(self.work), self.err,
                                           len(self.err))
        if rc:
            raise ValueError(self.err.value.decode())
        self.tuning = tuning

    def step(self, meas: Measurement) -> Command:
        """One step; returns a Command with the messages logged during it."""
        inp = self._inp
        left, right, cp, vx, r, vy = meas
        inp.has_left, inp.has_right = left is not None, right is not None
        if left is not None:
            inp.left = Marker(*left)
        if right is not None:
            inp.right = Marker(*right)
        if cp is None:
            inp.c_preview, inp.n_preview = None, -1
        else:
            self._cp = np.ascontiguousarray(cp, dtype=float)
            inp.c_preview, inp.n_preview = ptr(self._cp), self._cp.size
        inp.vx, inp.yaw_rate, inp.vy = vx, r, vy
        self.messages = []
        rc = self.lib.lk_controller_step_rows(self.buf, self.rows, C.byref(inp),
                                              C.byref(self._out), self._log, None)
        if rc:
            raise RuntimeError(f"lk_controller_step returned {rc}")
        o = self._out
        assert o.n_messages == len(self.messages)
        return Command(o.delta, o.delta_star, o.delta_feedback, o.delta_feedforward, o.delta_bar,
                       o.h, bool(o.barrier_active), bool(o.saturated), o.status, tuple(o.x),
                       tuple(m for _, m in self.messages))

    def get_state(self) -> State:
        st = State()
        assert self.lib.lk_controller_get_state(self.buf, C.byref(st)) == 0
        return st

    def set_state(self, st: State) -> int:
        return self.lib.lk_controller_set_state(self.buf, C.byref(st), C.byref(self.work),
                                                self.err, len(self.err))
