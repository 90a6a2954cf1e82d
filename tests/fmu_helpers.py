"""Shared helpers of the FMU tests: build once per session, open instances."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONTROLLER_DIR = ROOT / "fmu_src" / "LaneKeepingController"
PLANT_DIR = ROOT / "plant_models" / "BicyclePlant"


def open_instance(path, name="x", params=None):
    """An initialised FMUInstance (caller closes it)."""
    from lanekeep.system.cosim import FMUInstance

    f = FMUInstance(path, name)
    f.slave.setupExperiment(startTime=0.0)
    f.slave.enterInitializationMode()
    if params:
        f.set(params)
    f.slave.exitInitializationMode()
    return f
