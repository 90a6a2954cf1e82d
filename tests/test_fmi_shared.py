"""The block the slaves share with the native loader (lanekeep.fmi.shared, fmi_loader.c).

The loader writes Real inputs into the slave's buffer without entering Python and
checks value references before pythonfmu sees them. These tests show that both
paths (loader attached, and a slave constructed in Python without it) give the same
values and the same results, that the block survives fmi2Reset and state
restore, and that bad value references are refused and logged, not fatal.
"""

import ctypes
import gc
import math

import numpy as np
import pytest
from fmpy.fmi2 import fmi2Integer, fmi2Real, fmi2ValueReference
from fmu_helpers import open_instance

from lanekeep.fmi.controller_slave import ControllerSlave
from lanekeep.fmi.shared import SharedBlock
from lanekeep.fmi.variables import CONTROLLER_VARIABLES

FMI2_OK, FMI2_ERROR = 0, 3


def inputs(k: int) -> dict:
    """A changing input sequence: curve entry with marker noise (deterministic)."""
    c = 0.002 * min(1.0, k / 10)
    ey = 0.2 * math.sin(0.3 * k)
    d = {"left_ey": 1.8 - ey, "right_ey": -1.8 - ey, "left_c": c, "right_c": c,
         "left_ephi": 0.01 * math.cos(k), "right_ephi": 0.01 * math.cos(k), "vx": 15.0,
         "yaw_rate": 15.0 * c, "vy": 0.01 * math.sin(k), "left_quality": 0.9,
         "right_quality": 0.7}
    d.update({f"c_preview[{j}]": 0.002 * min(1.0, (k + j) / 10) for j in range(101)})
    return d


def python_slave(name: str):
    """The controller slave constructed in Python, outside any FMU: no loader."""
    s = ControllerSlave(instance_name=name, resources=None)
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def live_slave(instance_name: str) -> ControllerSlave:
    """The Python object behind an FMU instance of this process (white-box check)."""
    gc.collect()                       # a slave pythonfmu let go of (fmi2Reset) is a cycle
    found = [o for o in gc.get_objects()
             if isinstance(o, ControllerSlave) and o.instance_name == instance_name]
    assert len(found) == 1, found
    return found[0]


def test_block_layout_matches_the_variables():
    b = SharedBlock(CONTROLLER_VARIABLES)
    reals = [s.name for s in CONTROLLER_VARIABLES if s.kind == "input" and s.type == "Real"]
    assert list(b.slot) == reals and b.block.n_slots == len(reals) == b.real.size
    assert b.block.n_vr == len(CONTROLLER_VARIABLES)
    for vr, spec in enumerate(CONTROLLER_VARIABLES):
        assert b.type_of_vr[vr] == {"Real": 1, "Integer": 2, "Boolean": 3, "String": 4}[spec.type]
        assert b.slot_of_vr[vr] == (b.slot[spec.name] if spec.name in b.slot else -1)
    # the C side reads through these pointers
    assert ctypes.addressof(b.block.real.contents) == b.real.ctypes.data


def test_loader_attaches_and_both_paths_agree(fmus):
    f = open_instance(fmus["controller"], "fast")
    s = python_slave("slow")
    try:
        assert live_slave("fast").shared.attached
        assert not s.shared.attached
        names = list(inputs(0))
        vrs = f.vr(names)
        for k in range(60):
            u = inputs(k)
            f.set(u)                                  # the loader writes the buffer
            s.set_real(vrs, [u[n] for n in names])    # the Python setter writes it
            assert f.get(names) == [u[n] for n in names]     # read back through Python
            f.slave.doStep(0.04 * k, 0.04)
            s.do_step(0.04 * k, 0.04)
            out = ["delta", "h", "delta_bar", "e_y", "status"]
            assert f.get(out) == [s.values[n] for n in out], k
    finally:
        f.close()


def test_mixed_set_goes_through_the_checks(fmus):
    """A set naming an input and a parameter is not the loader's: Python checks it."""
    f = open_instance(fmus["controller"], "mixed")
    try:
        f.set({"vx": 12.0, "R": 200.0})
        assert f.get(["vx", "R"]) == [12.0, 200.0]
        with pytest.raises(Exception, match="refused a value"):
            f.set({"vx": 13.0, "R": -5.0})
        assert f.get(["vx", "R"]) == [13.0, 200.0]   # the input taken, the bad value not
    finally:
        f.close()


def test_bad_value_references_are_refused_and_logged(fmus):
    f = open_instance(fmus["controller"], "badvr")
    dll, comp = f.slave.dll, f.slave.component
    n_vr = len(CONTROLLER_VARIABLES)
    real_vr = f.vr(["vx"])[0]
    int_vr = f.vr(["N"])[0]
    try:
        one = (fmi2Real * 1)(1.0)
        st = dll.fmi2SetReal(comp, (fmi2ValueReference * 1)(n_vr + 7), 1, one)
        assert st == FMI2_ERROR
        assert f"value reference {n_vr + 7} does not exist (0 .. {n_vr - 1})" in \
            f.messages[-1][1]
        st = dll.fmi2GetReal(comp, (fmi2ValueReference * 1)(int_vr), 1, one)
        assert st == FMI2_ERROR and "is an Integer, not a Real" in f.messages[-1][1]
        iv = (fmi2Integer * 1)(0)
        st = dll.fmi2GetInteger(comp, (fmi2ValueReference * 1)(real_vr), 1, iv)
        assert st == FMI2_ERROR and "is a Real, not an Integer" in f.messages[-1][1]
        st = dll.fmi2SetReal(comp, (fmi2ValueReference * 1)(real_vr), 1, None)
        assert st == FMI2_ERROR and "value array is NULL" in f.messages[-1][1]
        # the instance is unharmed: it still sets, steps and reports
        f.set(inputs(3))
        assert dll.fmi2DoStep(comp, 0.0, 0.04, 1) == FMI2_OK
        assert math.isfinite(f.get(["delta"])[0])
    finally:
        f.close()


def test_reset_attaches_the_new_slave(fmus):
    f = open_instance(fmus["controller"], "again")
    g = open_instance(fmus["controller"], "fresh")
    try:
        for k in range(20):
            f.set(inputs(k))
            f.slave.doStep(0.04 * k, 0.04)
        f.slave.reset()
        f.slave.setupExperiment(startTime=0.0)
        f.slave.enterInitializationMode()
        f.slave.exitInitializationMode()
        assert live_slave("again").shared.attached
        for k in range(20):
            for h in (f, g):
                h.set(inputs(k))
                h.slave.doStep(0.04 * k, 0.04)
            assert f.get(["delta", "e_y"]) == g.get(["delta", "e_y"]), k
    finally:
        f.close()
        g.close()


def test_restored_state_brings_back_the_inputs(fmus):
    """Inputs set before fmi2GetFMUstate are part of the state: after restoring, a step
    without setting them again uses them."""
    f = open_instance(fmus["controller"], "instate")
    try:
        for k in range(10):
            f.set(inputs(k))
            f.slave.doStep(0.04 * k, 0.04)
        f.set(inputs(10))
        state = f.slave.getFMUstate()
        f.slave.doStep(0.4, 0.04)
        expected = f.get(["delta", "e_y", "h"])
        f.slave.setFMUstate(state)
        f.set(inputs(40))                     # overwritten ...
        f.slave.setFMUstate(state)            # ... and restored with the state
        assert f.get(["vx", "left_ey"]) == [inputs(10)["vx"], inputs(10)["left_ey"]]
        f.slave.doStep(0.4, 0.04)
        assert f.get(["delta", "e_y", "h"]) == expected
        f.slave.freeFMUstate(state)
    finally:
        f.close()


def test_python_slave_input_buffer_is_the_only_copy():
    s = python_slave("buf")
    vr = next(i for i, v in enumerate(CONTROLLER_VARIABLES) if v.name == "c_preview[3]")
    s.set_real([vr], [0.125])
    assert s.inputs[s.slot["c_preview[3]"]] == 0.125
    assert "c_preview[3]" not in s.values
    assert s.get_real([vr]) == [0.125]
    s.inputs[s.slot["c_preview[3]"]] = -1.5
    assert s.get_real([vr]) == [-1.5]
    np.testing.assert_array_equal(s.measurement().c_preview[:4], [0.0, 0.0, 0.0, -1.5])


@pytest.mark.parametrize("blob", [b"\x00\xffnot json", b"[1, 2, 3]", b'{"values": {}}',
                                  b'{"invalid": 1}'])
def test_malformed_state_is_refused_not_fatal(fmus, blob):
    """Bytes that are not this FMU's state: fmi2DeSerializeFMUstate accepts them (it only
    reads), fmi2SetFMUstate refuses them with fmi2Error and the reason, nothing changes."""
    from fmpy.fmi1 import FMICallException
    f = open_instance(fmus["controller"], "badstate")
    try:
        for k in range(5):
            f.set(inputs(k))
            f.slave.doStep(0.04 * k, 0.04)
        before = f.get(["delta", "e_y", "h"])
        state = f.slave.deSerializeFMUstate(blob)
        with pytest.raises(FMICallException, match="error"):
            f.slave.setFMUstate(state)
        assert "fmi2SetFMUstate refused" in f.messages[-1][1], f.messages[-1]
        assert f.get(["delta", "e_y", "h"]) == before
        f.set(inputs(5))
        f.slave.doStep(0.2, 0.04)                 # still running
        assert math.isfinite(f.get(["delta"])[0])
        f.slave.freeFMUstate(state)
    finally:
        f.close()
