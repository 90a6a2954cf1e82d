"""The native product FMUs built from the glue (controller_model.c, plant_model.c) and the
cores: they validate, run in FMPy and equal the library step by step.

The cores are written in other worktrees until the merge: LANEKEEP_CTRL_CORE /
LANEKEEP_PLANT_CORE name their folders (default: beside the glue, as after the merge)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from lanekeep.controller import LaneKeepingController, Measurement
from lanekeep.fmi_controller import BOUND_REPORT, ControllerSlave
from lanekeep.fmi_slave import SpecSlave
from lanekeep.fmi_vars import CONTROLLER_VARIABLES, N_MAX
from lanekeep.lane import MarkerObservation
from lanekeep.native_build import build_native_controller, project_root
from native_fmu_helpers import OK, WARNING, Instance, Unpacked

ROOT = project_root()
CTRL_CORE = Path(os.environ.get("LANEKEEP_CTRL_CORE",
                                ROOT / "fmu_src" / "LaneKeepingController" / "native"))


@pytest.fixture(scope="module")
def controller(tmp_path_factory):
    if not list(CTRL_CORE.glob("lk_*.c")):
        pytest.skip(f"no controller core (lk_*.c) in {CTRL_CORE}")
    fmu = build_native_controller(tmp_path_factory.mktemp("ctrl"), core_dir=CTRL_CORE)
    return Unpacked(fmu, tmp_path_factory.mktemp("ctrl_x"))


def test_controller_fmu_validates(controller):
    assert validate_fmu(str(controller.fmu)) == []


def _library_controller(values: dict) -> LaneKeepingController:
    """The library's controller from the FMU's variables, by ControllerSlave's own mapping."""
    fake = SimpleNamespace(values=values)
    fake.vehicle_params = lambda: SpecSlave.vehicle_params(fake)
    return LaneKeepingController(ControllerSlave.setup(fake), ControllerSlave.tuning(fake))


def _inputs(k: int) -> dict:
    """A drive with a curve, a lost right marker and a dip below v_min."""
    c = 0.0 if k < 50 else 1 / 200
    ey = 0.3 * math.sin(0.05 * k)
    vx = 1.0 if 200 <= k < 205 else 20.0
    u = {"left_ey": 1.8 + ey, "right_ey": -1.8 + ey, "left_ephi": 0.02 * math.cos(0.05 * k),
         "right_ephi": 0.02 * math.cos(0.05 * k), "left_c": c, "right_c": c, "left_dc": 0.0,
         "right_dc": 0.0, "left_quality": 1.0, "right_quality": 0.0 if 100 <= k < 130 else 1.0,
         "left_range": 40.0, "right_range": 40.0, "vx": vx, "yaw_rate": vx * c, "vy": 0.1 * ey}
    u.update({f"c_preview[{j}]": (0.0 if k + j < 50 else 1 / 200) for j in range(N_MAX + 1)})
    return u


def test_controller_equals_the_library(controller):
    values = {v.name: v.start for v in CONTROLLER_VARIABLES if v.start is not None}
    lib = _library_controller(values)
    fmu = Instance(controller, logging_on=True)
    fmu.init()
    worst = 0.0
    for k in range(300):
        u = _inputs(k)
        for name, x in u.items():
            assert fmu.set(name, x) == OK
        if k == 150:                        # a retune between steps, both sides
            assert fmu.set("R", 500.0) == OK
            lib.retune(lib.tuning._replace(R=500.0) if hasattr(lib.tuning, "_replace") else
                       __import__("dataclasses").replace(lib.tuning, R=500.0))
        assert fmu.step(k * 0.04, 0.04) in (OK, WARNING)
        meas = Measurement(MarkerObservation(*(u[f"left_{f}"] for f in MarkerObservation._fields)),
                           MarkerObservation(*(u[f"right_{f}"] for f in
                                               MarkerObservation._fields)),
                           np.array([u[f"c_preview[{j}]"] for j in range(N_MAX + 1)]),
                           u["vx"], u["yaw_rate"], u["vy"])
        cmd = lib.step(meas)
        expect = {"delta": cmd.delta, "delta_star": cmd.delta_star,
                  "delta_feedback": cmd.delta_feedback,
                  "delta_feedforward": cmd.delta_feedforward,
                  "delta_bar": max(-BOUND_REPORT, min(BOUND_REPORT, cmd.delta_bar)),
                  "h": cmd.h, "e_y": cmd.x[0], "de_y": cmd.x[1], "e_phi": cmd.x[2],
                  "de_phi": cmd.x[3]}
        for name, x in expect.items():
            got = fmu.get(name)
            worst = max(worst, abs(got - x))
            assert abs(got - x) <= 1e-9, (k, name, got, x)     # the brief's 1e-9 absolute
        assert fmu.get("status") == cmd.status, k
        assert bool(fmu.get("barrier_active")) == cmd.barrier_active
        assert bool(fmu.get("saturated")) == cmd.saturated
    statuses = " ".join(fmu.messages())
    assert "status 1 (one lane side)" in statuses and "status 3 (below v_min)" in statuses
    assert "gains redesigned" in statuses
    print(f"worst |native - library| over 300 steps: {worst:.3g}")
    fmu.free()


def test_controller_state_round_trip(controller):
    fmu = Instance(controller)
    fmu.init()
    for k in range(20):
        for name, x in _inputs(k + 45).items():
            fmu.set(name, x)
        fmu.step(k * 0.04, 0.04)
    saved = fmu.slave.getFMUstate()
    data = fmu.serialize(saved)
    ref = [fmu.get("delta")]
    for k in range(20, 30):
        fmu.step(k * 0.04, 0.04)
        ref.append(fmu.get("delta"))
    st, restored = fmu.deserialize(data)
    assert st == OK
    fmu.slave.setFMUstate(restored)
    again = [fmu.get("delta")]
    for k in range(20, 30):
        fmu.step(k * 0.04, 0.04)
        again.append(fmu.get("delta"))
    assert again == ref                     # the same machine code on the same state: exact
    fmu.free()
