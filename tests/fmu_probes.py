"""One probe per documented behaviour of the FMUs (lanekeep.fmi.documentation.BEHAVIOUR):
each makes the call the documentation describes on a fresh instance and returns what the FMU
answered, as the documentation names it ("fmi2OK" ... "fmi2Error", or "NULL" for an
fmi2Instantiate that returns no instance)."""

from __future__ import annotations

import math
from ctypes import byref, c_int

from fmpy.fmi2 import fmi2ModelExchange, fmi2Real
from native_fmu_helpers import Instance, Unpacked, status_of

NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal")


def _fresh(unpacked: Unpacked, init: bool = True, params: dict | None = None) -> Instance:
    inst = Instance(unpacked)
    if init:
        inst.init(params)
    return inst


def _status(call) -> str:
    return NAMES[status_of(call)]


def shared_probes(instance, names) -> dict:
    """The probes whose calls read alike in FMI 2.0 and FMI 3.0, for an ``instance`` class
    (native_fmu_helpers.Instance, fmu_probes3.Instance3: init, enter, exit_init, set, step,
    raw_instantiate) answering by ``names``."""
    def fresh(u):
        inst = instance(u)
        inst.init()
        return inst

    def out_of_range(u):
        inst = fresh(u)
        return names[inst.set("dt", 5.0)], inst        # both models: dt in [0.001, 1] s

    def fixed_after_init(u):
        inst = fresh(u)
        return names[inst.set("m", 1500.0)], inst

    def multiple_step(u):
        inst = fresh(u)
        return names[inst.step(0.0, 0.12)], inst

    def step_time_mismatch(u):
        inst = fresh(u)
        return names[inst.step(1.0, 0.04)], inst

    def input_out_of_range(u):
        inst = fresh(u)
        name = "vx" if "vx" in u.var and u.var["vx"].causality == "input" else "delta"
        inst.set(name, 1e3)                              # above its declared max
        return names[inst.step(0.0, 0.04)], inst

    def no_stabilising_design(u):
        """Tunables that give no stabilising design (every q_* zero): refused at the next
        step, which runs on the last valid tuning."""
        inst = fresh(u)
        for name in ("q_ey", "q_dey", "q_ephi", "q_dephi"):
            inst.set(name, 0.0)
        return names[inst.step(0.0, 0.04)], inst

    def foreign_guid(u):
        inst = instance(u, instantiate=False)
        c = inst.raw_instantiate(guid=b"{00000000-0000-0000-0000-000000000000}")
        return ("NULL" if not c else "instance"), inst

    def bad_combination(u):
        """A combination refused when initialisation ends: the controller's speed range
        v_min > v_max, the plant's road_type 2 without a road_table."""
        inst = instance(u)
        inst.enter()
        if "v_min" in u.vr:
            inst.set("v_min", 30.0)
            inst.set("v_max", 10.0)
        else:
            inst.set("road_type", 2)
        return names[inst.exit_init()], inst

    return {"out_of_range": out_of_range, "fixed_after_init": fixed_after_init,
            "multiple_step": multiple_step, "step_time_mismatch": step_time_mismatch,
            "input_out_of_range": input_out_of_range,
            "no_stabilising_design": no_stabilising_design,
            "foreign_guid": foreign_guid, "bad_combination": bad_combination}


def _wrong_state(u):
    inst = _fresh(u, init=False)
    return _status(lambda: inst.slave.fmi2DoStep(inst.c, 0.0, 0.04, 1)), inst


def _unknown_vr(u):
    inst = _fresh(u)
    return _status(lambda: inst.slave.setReal([10 ** 6], [0.0])), inst


def _wrong_type(u):
    inst = _fresh(u)
    return _status(lambda: inst.slave.setReal([inst.u.vr["last_set_refused"]], [0.0])), inst


def _write_output(u):
    inst = _fresh(u)
    out = next(v.name for v in inst.u.md.modelVariables
               if v.causality == "output" and v.type == "Real")
    return NAMES[inst.set(out, 0.0)], inst


def _not_finite(u):
    inst = _fresh(u, init=False)
    inst.enter()
    return NAMES[inst.set("dt", math.nan)], inst


def _off_grid_step(u):
    inst = _fresh(u)
    return NAMES[inst.step(0.0, 0.05)], inst       # dt = 0.04 s


def _non_positive_step(u):
    inst = _fresh(u)
    return NAMES[inst.step(0.0, 0.0)], inst


def _get_status(u):
    inst = _fresh(u)
    inst.step(0.0, 0.04)
    return _status(lambda: inst.slave.fmi2GetStatus(inst.c, 0, byref(c_int()))), inst


def _last_successful_time(u):
    inst = _fresh(u)
    inst.step(0.0, 0.04)
    value = fmi2Real()
    st = _status(lambda: inst.slave.fmi2GetRealStatus(inst.c, 2, byref(value)))
    assert value.value == 0.04
    return st, inst


def _model_exchange(u):
    inst = Instance(u, instantiate=False)
    c = inst.raw_instantiate(kind=fmi2ModelExchange)
    return ("NULL" if not c else "instance"), inst


PROBES = {
    "wrong_state": _wrong_state,
    "unknown_vr": _unknown_vr,
    "wrong_type": _wrong_type,
    "write_output": _write_output,
    "not_finite": _not_finite,
    "off_grid_step": _off_grid_step,
    "non_positive_step": _non_positive_step,
    "get_status": _get_status,
    "last_successful_time": _last_successful_time,
    "model_exchange": _model_exchange,
    **shared_probes(Instance, NAMES),
}


def probe(unpacked: Unpacked, key: str) -> str:
    """What the FMU answers to the situation ``key``."""
    answer, inst = PROBES[key](unpacked)
    if inst.c:
        try:
            inst.free()
        except Exception:   # noqa: BLE001 - an instance in the error state may refuse
            pass
    return answer
