"""The probes of tests/fmu_probes.py for the native FMI 3.0 FMUs: one per row of
lanekeep.fmi.documentation.BEHAVIOUR that the FMI 3.0 page shows. Each makes the calls the
row describes on a fresh instance, through ctypes (every status as the FMU returns it,
warnings included), and returns the answer as the page names it ("fmi3OK" ... "fmi3Error",
"NULL" for an instantiation that gives no instance). A probe making several calls returns
their one status, or all of them when they differ (then no row can be true)."""

from __future__ import annotations

import ctypes as C
import math
from pathlib import Path

from fmpy import extract, platform_tuple, read_model_description, sharedLibraryExtension
from fmu_probes import shared_probes

NAMES = ("fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal")
LOG = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)
_P, _D, _B, _Z = C.c_void_p, C.c_double, C.c_bool, C.c_size_t
#: modelDescription type -> (accessor suffix, ctypes element)
ACCESS = {"Float64": ("Float64", C.c_double), "Int32": ("Int32", C.c_int32),
          "Enumeration": ("Int64", C.c_int64), "Boolean": ("Boolean", C.c_bool),
          "String": ("String", C.c_char_p)}


class Unpacked3:
    """An extracted FMI 3.0 FMU: folder, modelDescription, its library with the argument
    types of the functions the probes call, variables by name."""

    def __init__(self, fmu: Path, into: Path):
        self.dir = Path(extract(str(fmu), str(into)))
        self.md = read_model_description(str(self.dir))
        self.token = self.md.guid.encode()
        ident = self.md.coSimulation.modelIdentifier
        lib = C.CDLL(str(self.dir / "binaries" / platform_tuple / (ident
                                                                    + sharedLibraryExtension)))
        lib.fmi3InstantiateCoSimulation.restype = _P
        lib.fmi3InstantiateCoSimulation.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, _B, _B,
                                                    _B, _B, C.POINTER(C.c_uint32), _Z, _P, LOG,
                                                    _P]
        lib.fmi3InstantiateModelExchange.restype = _P
        lib.fmi3InstantiateModelExchange.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, _B, _B,
                                                     _P, LOG]
        lib.fmi3InstantiateScheduledExecution.restype = _P
        lib.fmi3InstantiateScheduledExecution.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p,
                                                          _B, _B, _P, LOG, _P, _P, _P]
        lib.fmi3FreeInstance.argtypes = [_P]
        lib.fmi3EnterInitializationMode.argtypes = [_P, _B, _D, _D, _B, _D]
        lib.fmi3DoStep.argtypes = [_P, _D, _D, _B, C.POINTER(_B), C.POINTER(_B), C.POINTER(_B),
                                   C.POINTER(_D)]
        for name in ("fmi3ExitInitializationMode", "fmi3EnterEventMode",
                     "fmi3EnterConfigurationMode"):
            getattr(lib, name).argtypes = [_P]
        lib.fmi3GetOutputDerivatives.argtypes = [_P, _P, _Z, _P, _P, _Z]
        for suffix, _ in ACCESS.values():
            for kind in ("Get", "Set"):
                getattr(lib, f"fmi3{kind}{suffix}").argtypes = [_P, _P, _Z, _P, _Z]
        self.lib = lib
        self.var = {v.name: v for v in self.md.modelVariables}
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}


def _size(var) -> int:
    return int(var.dimensions[0].start) if var.dimensions else 1


class Instance3:
    """One co-simulation instance with a logger that keeps every message."""

    def __init__(self, u: Unpacked3, instantiate: bool = True):
        self.u, self.lib = u, u.lib
        self.log: list[tuple[int, str]] = []
        self._logger = LOG(lambda env, st, cat, msg: self.log.append(
            (st, (msg or b"").decode(errors="replace"))))
        self.flags = (False, False, False)
        self.last_time = math.nan
        self.c = self.instantiate() if instantiate else None

    def instantiate(self, token: bytes | None = None, event_mode: bool = False,
                    required: int = 0):
        """fmi3InstantiateCoSimulation; the instance, or None when refused."""
        vrs = (C.c_uint32 * max(required, 1))(*([self.u.vr["delta"]] * required))
        return self.lib.fmi3InstantiateCoSimulation(
            b"probe", self.u.token if token is None else token,
            (str(self.u.dir / "resources") + "/").encode(), False, False, event_mode, False,
            vrs if required else None, required, None, self._logger, None)

    def raw_instantiate(self, guid: bytes):
        """An instantiation with another instantiation token (the FMI 2.0 GUID)."""
        return self.instantiate(token=guid)

    def init(self, params: dict | None = None) -> None:
        self.enter()
        for name, value in (params or {}).items():
            self.set(name, value)
        assert self.lib.fmi3ExitInitializationMode(self.c) <= 1, self.log

    def enter(self) -> None:
        assert self.lib.fmi3EnterInitializationMode(self.c, False, 0.0, 0.0, False, 0.0) == 0

    def exit_init(self) -> int:
        return self.lib.fmi3ExitInitializationMode(self.c)

    def set(self, name: str, value, vr: int | None = None, n: int | None = None) -> int:
        """fmi3Set<type> of the variable ``name`` (a list for an array), at ``vr`` and with
        ``n`` values when given."""
        var = self.u.var[name]
        suffix, ctype = ACCESS[var.type]
        values = value if isinstance(value, list) else [value]
        if ctype is C.c_char_p:
            values = [v.encode() for v in values]
        arr = (ctype * len(values))(*values)
        refs = (C.c_uint32 * 1)(self.u.vr[name] if vr is None else vr)
        return getattr(self.lib, f"fmi3Set{suffix}")(self.c, refs, 1, arr,
                                                     len(values) if n is None else n)

    def get_float64(self, vr: int, n: int) -> tuple[int, list[float]]:
        buf = (C.c_double * max(n, 1))()
        st = self.lib.fmi3GetFloat64(self.c, (C.c_uint32 * 1)(vr), 1, buf, n)
        return st, list(buf)[:n]

    def step(self, t: float, h: float) -> int:
        flags = [C.c_bool() for _ in range(3)]
        last = C.c_double()
        st = self.lib.fmi3DoStep(self.c, t, h, False, *map(C.byref, flags), C.byref(last))
        self.flags = tuple(f.value for f in flags)
        self.last_time = last.value
        return st

    def free(self) -> None:
        if self.c:
            self.lib.fmi3FreeInstance(self.c)
            self.c = None


def _one(*answers: str) -> str:
    """The answer of several calls: their one status, or all of them."""
    return answers[0] if len(set(answers)) == 1 else "/".join(answers)


def _fresh(u: Unpacked3, init: bool = True, params: dict | None = None) -> Instance3:
    inst = Instance3(u)
    if init:
        inst.init(params)
    return inst


def _wrong_state(u):
    inst = _fresh(u, init=False)
    return NAMES[inst.step(0.0, 0.04)], inst


def _unknown_vr(u):
    inst = _fresh(u)
    return NAMES[inst.set("dt", 0.04, vr=10 ** 6)], inst


def _wrong_type(u):
    """fmi3SetFloat64 on an Int32 (last_set_refused), fmi3SetInt32 on an Enumeration."""
    inst = _fresh(u)
    answers = [NAMES[inst.lib.fmi3SetFloat64(inst.c, (C.c_uint32 * 1)(inst.u.vr[
        "last_set_refused"]), 1, (C.c_double * 1)(0.0), 1)]]
    enum = next(v for v in inst.u.md.modelVariables
                if v.type == "Enumeration" and v.causality == "parameter")
    answers.append(NAMES[inst.lib.fmi3SetInt32(inst.c, (C.c_uint32 * 1)(enum.valueReference),
                                               1, (C.c_int32 * 1)(0), 1)])
    return _one(*answers), inst


def _write_output(u):
    """A scalar Float64 output, and time."""
    inst = _fresh(u)
    out = next(v.name for v in inst.u.md.modelVariables
               if v.causality == "output" and v.type == "Float64" and not v.dimensions)
    return _one(NAMES[inst.set(out, 0.0)], NAMES[inst.set(out, 0.0, vr=inst.u.vr["time"])]), \
        inst


def _inside_array(u):
    """Set and get at c_preview's second element."""
    inst = _fresh(u)
    vr = inst.u.vr["c_preview"] + 1
    return _one(NAMES[inst.set("c_preview", 0.0, vr=vr)],
                NAMES[inst.get_float64(vr, 1)[0]]), inst


def _array_size(u):
    """A set of c_preview with 100 values, a get with 102."""
    inst = _fresh(u)
    size = _size(inst.u.var["c_preview"])
    return _one(NAMES[inst.set("c_preview", [0.0] * (size - 1))],
                NAMES[inst.get_float64(inst.u.vr["c_preview"], size + 1)[0]]), inst


def _not_finite(u):
    inst = _fresh(u, init=False)
    inst.enter()
    return _one(NAMES[inst.set("dt", math.nan)], NAMES[inst.set("dt", math.inf)]), inst


def _off_grid_step(u):
    inst = _fresh(u)
    return _one(*(NAMES[inst.step(t, h)] for t, h in ((0.0, 0.001), (0.001, 0.025),
                                                      (0.026, 0.1)))), inst


def _non_positive_step(u):
    inst = _fresh(u)
    return _one(*(NAMES[inst.step(0.0, h)] for h in (0.0, -0.04, math.nan, math.inf))), inst


def _step_flags(u):
    inst = _fresh(u)
    st = NAMES[inst.step(0.0, 0.04)]
    return (st if inst.flags == (False, False, False) else f"{st} with {inst.flags}"), inst


def _last_successful_time(u):
    inst = _fresh(u)
    inst.step(0.0, 0.04)
    inst.step(0.04, 0.025)
    st, (t,) = inst.get_float64(inst.u.vr["time"], 1)
    assert inst.last_time == t == 0.065, (inst.last_time, t)
    return NAMES[st], inst


def _model_exchange(u):
    inst = Instance3(u, instantiate=False)
    res = (str(inst.u.dir / "resources") + "/").encode()
    me = inst.lib.fmi3InstantiateModelExchange(b"probe", inst.u.token, res, False, False, None,
                                               inst._logger)
    se = inst.lib.fmi3InstantiateScheduledExecution(b"probe", inst.u.token, res, False, False,
                                                    None, inst._logger, None, None, None)
    return _one(*("NULL" if not c else "instance" for c in (me, se))), inst


def _event_mode(u):
    inst = Instance3(u, instantiate=False)
    answers = ["NULL" if not c else "instance"
               for c in (inst.instantiate(event_mode=True), inst.instantiate(required=1))]
    return _one(*answers), inst


def _unsupported(u):
    inst = _fresh(u)
    lib = inst.lib
    return _one(NAMES[lib.fmi3EnterEventMode(inst.c)],
                NAMES[lib.fmi3EnterConfigurationMode(inst.c)],
                NAMES[lib.fmi3GetOutputDerivatives(inst.c, None, 0, None, None, 0)]), inst


PROBES = {
    "wrong_state": _wrong_state,
    "unknown_vr": _unknown_vr,
    "wrong_type": _wrong_type,
    "write_output": _write_output,
    "inside_array": _inside_array,
    "array_size": _array_size,
    "not_finite": _not_finite,
    "off_grid_step": _off_grid_step,
    "non_positive_step": _non_positive_step,
    "step_flags": _step_flags,
    "last_successful_time": _last_successful_time,
    "model_exchange": _model_exchange,
    "event_mode": _event_mode,
    "unsupported": _unsupported,
    **shared_probes(Instance3, NAMES),
}


def probe3(unpacked: Unpacked3, key: str) -> tuple[str, list[tuple[int, str]]]:
    """What the FMI 3.0 FMU answers to the situation ``key``, and every message it
    logged."""
    answer, inst = PROBES[key](unpacked)
    inst.free()
    return answer, inst.log
