"""Every parameter of both FMUs probed at its declared range (issue 19, item 1): just inside
and just outside [min, max] (and NaN and inf for a Real), in the native FMU, the pythonfmu
FMU and the library's dataclasses, with the same verdict everywhere.

An FMU accepts a value when fmi2Set* and fmi2ExitInitializationMode both return fmi2OK
(the value alone changed from the start values); the library when the dataclasses of the
variable's root (``Setup``, ``Tuning``) accept it (construction, ``Tuning.validate``) and
``LaneKeepingController`` designs its gains from them.
The plant's parameters have no library dataclass: its two flavors are compared.
"""

from __future__ import annotations

import math

import pytest
from fmu_probes import _fresh
from native_fmu_helpers import OK, Unpacked

from lanekeep.control.controller import LaneKeepingController, Setup, Tuning
from lanekeep.errors import DesignError, ParameterError
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES, VarSpec, from_values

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


CASES = [(model, v.name, probe) for model, variables in (("controller", CONTROLLER_VARIABLES),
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
def test_same_verdict_everywhere(unpacked, model, name, probe):
    v = SPECS[model, name]
    value = probes(v)[probe]
    verdicts = {flavor: fmu_accepts(unpacked[flavor][model], name, value)
                for flavor in ("native", "python")}
    assert verdicts["native"] == verdicts["python"], verdicts
    if probe in ("below", "above", "nan", "inf"):
        assert not verdicts["native"], f"{name} = {value!r} outside its declared range"
    if model == "controller" and v.field is not None:
        assert library_accepts(v, value) == verdicts["native"], verdicts
