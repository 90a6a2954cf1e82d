"""Shared helpers of the FMU tests: build once per session, open instances."""

from __future__ import annotations

import importlib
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


def resolves(dotted: str) -> bool:
    """True if ``lanekeep.a.b.C`` names a module, or an attribute of the longest module
    prefix that imports (the texts the FMUs ship cite the library by such names)."""
    parts = dotted.split(".")
    for n in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:n]))
        except ImportError:
            continue
        try:
            for attr in parts[n:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False
