"""Every parameter of both FMUs probed at its declared range (issue 19, item 1): just inside
and just outside [min, max] (and NaN and inf for a Real), in the native FMU (FMI 2.0 and
FMI 3.0), the pythonfmu FMU and the library's dataclasses, with the same verdict everywhere;
every modelDescription declares the range of the field (lanekeep.control.ranges); and the C
core's generated range checks refuse what the library refuses, with its message, for every
ranged field (those no variable is bound to too).

An FMU accepts a value when fmi*Set* and fmi*ExitInitializationMode both return OK
(the value alone changed from the start values); the library when the dataclasses of the
variable's root (``Setup``, ``Tuning``) accept it (construction, ``Tuning.validate``) and
``LaneKeepingController`` designs its gains from them.
The plant's parameters have no library dataclass: its flavors are compared.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from fmu_probes import _fresh
from native_fmu_helpers import OK, Unpacked

from lanekeep.control.controller import LaneKeepingController, Setup, Tuning
from lanekeep.control.ranges import Bound, bounds
from lanekeep.errors import DesignError, ParameterError
from lanekeep.fmi.variables import (
    CONTROLLER_VARIABLES,
    PLANT_VARIABLES,
    VarSpec,
    _replace,
    field_bound,
    from_values,
    library_defaults,
)


def _ranged(variables) -> list[VarSpec]:
    return [v for v in variables if v.kind in ("parameter", "tunable")
            and v.type in ("Real", "Integer") and v.min is not None and v.max is not None]


def probes(v: VarSpec) -> dict[str, float | int]:
    """The values probed: the bounds, their neighbours outside, NaN and inf (Reals)."""
    if v.type == "Integer":
        return {"min": int(v.min), "max": int(v.max), "below": int(v.min) - 1,
                "above": int(v.max) + 1}
    return {"min": float(v.min), "max": float(v.max),
            "below": math.nextafter(float(v.min), -math.inf),
            "above": math.nextafter(float(v.max), math.inf), "nan": math.nan, "inf": math.inf}


#: Every probe of every ranged parameter. The fast suite probes just outside each end; the
#: values inside the range (min, max: each an initialisation that designs the gain table in
#: three builds and the library, most of this file's time), NaN and inf run in the slow one.
FAST = ("below", "above")
CASES = [pytest.param(model, v.name, probe, marks=[] if probe in FAST else [pytest.mark.slow],
                      id=f"{model}-{v.name}-{probe}")
         for model, variables in (("controller", CONTROLLER_VARIABLES),
                                  ("plant", PLANT_VARIABLES))
         for v in _ranged(variables) for probe in probes(v)]
SPECS = {("controller", v.name): v for v in CONTROLLER_VARIABLES} | \
        {("plant", v.name): v for v in PLANT_VARIABLES}


@pytest.fixture(scope="module")
def unpacked(flavor_fmus, tmp_path_factory):
    """flavor -> model -> the extracted FMU."""
    return {flavor: {model: Unpacked(path, tmp_path_factory.mktemp(f"{flavor}_{model}"))
                     for model, path in pair.items()}
            for flavor, pair in flavor_fmus.items()}


@pytest.fixture(scope="module")
def fmi3(fmi3_pair, tmp_path_factory):
    """model -> (the extracted FMI 3.0 native FMU, its model description)."""
    from fmpy import extract, read_model_description

    out = {}
    for model, path in fmi3_pair.items():
        folder = extract(str(path), str(tmp_path_factory.mktemp(f"fmi3_{model}")))
        out[model] = (folder, read_model_description(folder))
    return out


def fmi3_accepts(unpacked3, v: VarSpec, value) -> bool:
    """fmi3Set* and fmi3ExitInitializationMode return fmi3OK (FMPy raises otherwise)."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    folder, md = unpacked3
    vr = next(x.valueReference for x in md.modelVariables if x.name == v.name)
    s = FMU3Slave(guid=md.guid, unzipDirectory=folder,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe")
    s.instantiate(loggingOn=False)
    try:
        s.enterInitializationMode(startTime=0.0)
        if v.type == "Real":
            s.setFloat64([vr], [value])
        elif v.enum is not None:
            s.setInt64([vr], [value])
        else:
            s.setInt32([vr], [value])
        s.exitInitializationMode()
        return True
    except FMICallException:
        return False
    finally:
        try:
            s.terminate()
        except FMICallException:
            pass
        s.freeInstance()




def fmu_accepts(u: Unpacked, name: str, value) -> bool:
    inst = _fresh(u, init=False)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        if inst.set(name, value) != OK:
            return False
        try:
            inst.slave.exitInitializationMode()
        except Exception:
            return False
        return True
    finally:
        try:
            inst.slave.terminate()
        except Exception:
            pass
        inst.slave.freeInstance()


def library_accepts(v: VarSpec, value) -> bool:
    values = {w.name: w.start for w in CONTROLLER_VARIABLES if w.field is not None}
    values[v.name] = value
    try:
        setup = from_values(CONTROLLER_VARIABLES, values, "setup", Setup())
        tuning = from_values(CONTROLLER_VARIABLES, values, "tuning", Tuning())
        tuning.validate(setup.N_max)
        LaneKeepingController(setup, tuning)          # the design: Q must be detectable
    except (ParameterError, DesignError):
        return False
    return True


@pytest.mark.parametrize("model, name, probe", CASES)
def test_same_verdict_everywhere(unpacked, fmi3, model, name, probe):
    v = SPECS[model, name]
    value = probes(v)[probe]
    verdicts = {flavor: fmu_accepts(unpacked[flavor][model], name, value)
                for flavor in ("native", "python")}
    verdicts["fmi3"] = fmi3_accepts(fmi3[model], v, value)
    assert verdicts["native"] == verdicts["python"] == verdicts["fmi3"], verdicts
    if probe in ("below", "above", "nan", "inf"):
        assert not verdicts["native"], f"{name} = {value!r} outside its declared range"
    if model == "controller" and v.field is not None:
        assert library_accepts(v, value) == verdicts["native"], verdicts


def test_model_descriptions_declare_the_field_ranges(flavor_fmus, fmi3):
    """Every modelDescription (FMI 2.0 native and pythonfmu, FMI 3.0) declares each ranged
    parameter's range as its VarSpec row has it, and a field-bound row has its field's."""
    from fmpy import read_model_description

    roots = library_defaults()
    mds = {(flavor, model): read_model_description(str(path))
           for flavor, pair in flavor_fmus.items() for model, path in pair.items()}
    mds |= {("fmi3", model): md for model, (_, md) in fmi3.items()}
    for (flavor, model), md in mds.items():
        declared = {x.name: (x.min, x.max) for x in md.modelVariables}
        for v in _ranged(CONTROLLER_VARIABLES if model == "controller" else PLANT_VARIABLES):
            lo, hi = declared[v.name]
            if lo is None and hi is None and v.enum is not None:
                continue                          # an Enumeration: its type's items
            assert (float(lo), float(hi)) == (v.min, v.max), (flavor, model, v.name)
            b = field_bound(roots, v.field) if v.field else None
            if b is not None:
                assert (b.low, b.high) == (v.min, v.max), v.name


# ------------------------------------------------- the C core's checks, every ranged field
def _field_bounds() -> list[tuple[str, Bound]]:
    """(path below the root, bound) of every ranged scalar of Setup, Tuning and the
    dataclasses they nest: the FMU variables' and the fields no variable is bound to."""
    out = []

    def walk(obj, prefix):
        for b in bounds(type(obj)):
            out.append((prefix + b.path, b))
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, f"{prefix}{f.name}.")

    walk(Setup(), "setup.")
    walk(Tuning(), "tuning.")
    return out


def _bound_probes(b: Bound) -> dict[str, float | int]:
    if b.integer:
        out = {"min": b.low, "below": b.low - 1}
        return out | ({} if b.high is None else {"max": b.high, "above": b.high + 1})
    out = {"nan": math.nan, "inf": math.inf}
    if b.low is not None:
        out |= {"min": b.low, "below": math.nextafter(b.low, -math.inf)}
    if b.high is not None:
        out |= {"max": b.high, "above": math.nextafter(b.high, math.inf)}
    return out


CORE_CASES = [(path, probe) for path, b in _field_bounds() for probe in _bound_probes(b)]
BOUNDS = dict(_field_bounds())


@pytest.fixture(scope="module")
def core(lk_core_path):
    import native_core_build as nb

    return nb.load(lk_core_path)


def _library_message(root: str, rest: str, value) -> str | None:
    try:
        if root == "setup":
            _replace(Setup(), {rest: value}, {})
        else:
            _replace(Tuning(), {rest: value}, {}).validate(Setup().N_max)
    except ParameterError as exc:
        return str(exc)
    return None


def _core_message(core, root: str, rest: str, value) -> str | None:
    import ctypes as C

    import native_core_build as nb

    struct = nb.to_c(Setup() if root == "setup" else Tuning())
    *heads, last = rest.split(".")
    target = struct
    for h in heads:
        target = getattr(target, h)
    name, bracket, index = last.partition("[")
    if bracket:
        getattr(target, name)[int(index.rstrip("]"))] = value
    else:
        setattr(target, name, value)
    err = C.create_string_buffer(1024)
    rc = core.lk_setup_check(C.byref(struct), err, 1024) if root == "setup" else \
        core.lk_tuning_check(C.byref(struct), Setup().N_max, err, 1024)
    return None if rc == 0 else err.value.decode()


@pytest.mark.parametrize("path, probe", CORE_CASES)
def test_core_checks_like_the_library(core, path, probe):
    """The generated C range checks (lk_*_ranges, through lk_setup_check / lk_tuning_check)
    refuse what the library refuses, with its message, at every ranged field's bounds."""
    value = _bound_probes(BOUNDS[path])[probe]
    root, _, rest = path.partition(".")
    lib, c = _library_message(root, rest, value), _core_message(core, root, rest, value)
    if c is not None and "LK_" in c and lib is None:
        pytest.skip(f"a limit of this build, not a range: {c}")
    assert c == lib
    if probe not in ("min", "max"):              # at a bound a condition between fields
        assert lib is not None                   # may still refuse (v_min = 100 > v_max)
