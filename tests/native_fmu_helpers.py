"""Helpers of the native-FMU tests: build the trivial FMUs once, drive them through FMPy's
low-level FMI 2.0 API with a logger that records every message."""

from __future__ import annotations

import ctypes
import struct
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
    fmi2FMUstate,
)
from fmpy.fmi2 import calloc as fmpy_calloc
from fmpy.fmi2 import free as fmpy_free

from lanekeep.fmi.native_build import TRIVIAL_VARIABLES, build_native_fmu, project_root
from lanekeep.fmi.variables import VarSpec

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
TRIVIAL_DIR = project_root() / "bench" / "Trivial" / "native"
TRIVIAL_FILES = [TRIVIAL_DIR / "trivial_model.c", TRIVIAL_DIR / "model_config.h"]

#: The trivial table plus one variable of each other type and kind the framework handles:
#: the same model C (it only uses dt, u, y) behind a richer table.
PLUS_VARIABLES: tuple[VarSpec, ...] = TRIVIAL_VARIABLES + (
    VarSpec("gain", "Real", "tunable", 1.0, "a tunable", "1", 0.0, 10.0),
    VarSpec("n", "Integer", "parameter", 3, "a fixed integer", min=1, max=5),
    VarSpec("flag", "Boolean", "tunable", False, "a tunable boolean"),
    VarSpec("label", "String", "parameter", "abc", "a fixed string"),
    VarSpec("k_max", "Integer", "constant", 7, "a constant"),
    VarSpec("w[0]", "Real", "input", 0.0, "array input 0", "1", -1.0, 1.0),
    VarSpec("w[1]", "Real", "input", 0.0, "array input 1", "1", -1.0, 1.0),
)


def build_trivials(out: Path) -> dict[str, Path]:
    """Trivial and TrivialPlus (same model, richer table), built by the pipeline."""
    return {
        "Trivial": build_native_fmu(TRIVIAL_FILES, TRIVIAL_VARIABLES, "Trivial", out,
                                    description="benchmark floor: y = u (native)"),
        "TrivialPlus": build_native_fmu(TRIVIAL_FILES, PLUS_VARIABLES, "TrivialPlus", out,
                                        description="trivial model, every variable type"),
    }


class Unpacked:
    """An extracted FMU: folder, modelDescription, VRs by name."""

    def __init__(self, fmu: Path, into: Path):
        self.fmu = fmu
        self.dir = Path(extract(str(fmu), str(into)))
        self.md = read_model_description(str(fmu))
        self.guid = self.md.guid
        self.identifier = self.md.coSimulation.modelIdentifier
        self.var = {v.name: v for v in self.md.modelVariables}
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}


def status_of(call) -> int:
    """The fmi2Status of an FMPy call (FMPy raises above fmi2Warning)."""
    try:
        res = call()
    except FMICallException as exc:
        return exc.status
    return OK if res is None else int(res)


# FMPy's logger proxy (it formats the variadic message in C) keeps ONE Python logger for the
# process, so every instance shares one callbacks struct and the logger dispatches on the
# instance name.
_INSTANCES: dict[str, Instance] = {}
_COUNT = 0
_SHARED: list = []


def _dispatch(env, name, status, category, message):
    inst = _INSTANCES.get(name.decode(errors="replace") if name else "")
    if inst is not None:
        inst.log.append((status, category.decode(), message.decode(errors="replace")))


def _callbacks() -> fmi2CallbackFunctions:
    if not _SHARED:
        from fmpy.logging import addLoggerProxy

        logger = fmi2CallbackLoggerTYPE(_dispatch)
        cb = fmi2CallbackFunctions()
        cb.logger = logger
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
        addLoggerProxy(byref(cb))
        _SHARED[:] = [cb, logger]
    return _SHARED[0]


class Instance:
    """One FMU2Slave with a recording logger (messages formatted by FMPy's proxy)."""

    def __init__(self, unpacked: Unpacked, name: str = "inst", logging_on: bool = False,
                 instantiate: bool = True):
        global _COUNT
        _COUNT += 1
        self.u = unpacked
        self.name = f"{name}#{_COUNT}"          # unique: the shared logger dispatches on it
        self.log: list[tuple[int, str, str]] = []
        _INSTANCES[self.name] = self
        self.slave = FMU2Slave(guid=unpacked.guid, unzipDirectory=str(unpacked.dir),
                               modelIdentifier=unpacked.identifier, instanceName=self.name)
        self.callbacks = _callbacks()
        if instantiate:
            self.slave.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.c = self.slave.component

    def messages(self, status: int | None = None) -> list[str]:
        return [m for s, _, m in self.log if status is None or s == status]

    def clear(self) -> None:
        self.log.clear()

    def raw_instantiate(self, name=None, kind=fmi2CoSimulation, guid=None, uri=None,
                        logging_on=False):
        """fmi2Instantiate with any arguments; returns the component (None if refused)."""
        name = self.name.encode() if name is None else name
        guid = self.u.guid.encode() if guid is None else guid
        uri = (self.u.dir / "resources").as_uri().encode() if uri is None else uri
        return self.slave.fmi2Instantiate(name, kind, guid, uri, byref(self.callbacks), 0,
                                          int(logging_on))

    def enter(self, start: float = 0.0) -> None:
        """fmi2SetupExperiment at ``start``, fmi2EnterInitializationMode."""
        self.slave.setupExperiment(startTime=start)
        self.slave.enterInitializationMode()

    def exit_init(self) -> int:
        """The status of fmi2ExitInitializationMode."""
        return status_of(lambda: self.slave.fmi2ExitInitializationMode(self.c))

    def init(self, params: dict | None = None, start: float = 0.0) -> None:
        self.enter(start)
        for name, value in (params or {}).items():
            self.set(name, value)
        self.slave.exitInitializationMode()

    # typed access by name -------------------------------------------------
    def _var(self, name):
        return next(v for v in self.u.md.modelVariables if v.name == name)

    def set(self, name, value) -> int:
        v, vr = self._var(name), [self.u.vr[name]]
        f = {"Real": self.slave.setReal, "Integer": self.slave.setInteger,
             "Enumeration": self.slave.setInteger,      # FMI 2.0: an Enumeration is set
             "Boolean": self.slave.setBoolean, "String": self.slave.setString}[v.type]
        return status_of(lambda: f(vr, [value]))

    def get(self, name):
        v, vr = self._var(name), [self.u.vr[name]]
        f = {"Real": self.slave.getReal, "Integer": self.slave.getInteger,
             "Enumeration": self.slave.getInteger,      # and read as an fmi2Integer
             "Boolean": self.slave.getBoolean, "String": self.slave.getString}[v.type]
        out = f(vr)[0]
        return out.decode() if isinstance(out, bytes) else out

    def step(self, t: float, h: float) -> int:
        return status_of(lambda: self.slave.fmi2DoStep(self.c, t, h, 1))

    def time(self) -> float:
        return self.slave.getRealStatus(2)          # fmi2LastSuccessfulTime

    def serialize(self, state) -> bytes:
        return bytes(self.slave.serializeFMUstate(state))

    def deserialize(self, data: bytes, size: int | None = None):
        """(status, state) of fmi2DeSerializeFMUstate with an explicit size."""
        state = fmi2FMUstate()
        buf = ctypes.create_string_buffer(data, len(data))
        st = status_of(lambda: self.slave.fmi2DeSerializeFMUstate(
            self.c, buf, len(data) if size is None else size, byref(state)))
        return st, state

    def free(self) -> None:
        self.slave.freeInstance()


# an independent reading of the framework's serialised state layout (fmi2_state.c):
# header = 6 x uint32 (magic, version, size, nvars, values_size, model_size), 64-byte GUID,
# uint64 FNV-1a 64 checksum of every byte after the header.
HEADER = struct.Struct("<6I64sQ")


def fnv1a64(data: bytes) -> int:
    h = 1469598103934665603
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def reseal(data: bytes) -> bytes:
    """``data`` with its checksum recomputed (so only the content checks can refuse it)."""
    fields = list(HEADER.unpack_from(data))
    fields[-1] = fnv1a64(data[HEADER.size:])
    return HEADER.pack(*fields) + data[HEADER.size:]


__all__ = [
    "DISCARD",
    "ERROR",
    "FATAL",
    "HEADER",
    "OK",
    "PLUS_VARIABLES",
    "WARNING",
    "Instance",
    "Unpacked",
    "build_trivials",
    "c_char_p",
    "c_double",
    "c_int",
    "c_size_t",
    "c_uint",
    "c_void_p",
    "fmi2FMUstate",
    "fnv1a64",
    "reseal",
    "status_of",
]
