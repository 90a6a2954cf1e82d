"""lanekeep: safeguard-protected preview lane-keeping control.

The controller of "Safeguard Protected Preview Lane Keeping Control for Automated
Vehicles" (preview LQR + control barrier function, Lincoln MKZ at Mcity); equation numbers
in docstrings refer to that paper. The layers (README, "Architecture"):

* :mod:`lanekeep.control` — the paper's maths: vehicle error model (Eq. 6-8), preview LQR
  design (Eq. 12-24), the barrier (Eq. 25-35), lane fusion (Eq. 1-5), the controller step,
  the baselines (MPC, CBF-QP); numpy/scipy only;
* :mod:`lanekeep.world` — the test rig: roads, speed profiles, plants, camera;
* :mod:`lanekeep.sim` — the in-process closed loop;
* :mod:`lanekeep.fmi` — the FMU binding: variable table, slaves, build;
* :mod:`lanekeep.system` — co-simulation master, archives, SSP;
* :mod:`lanekeep.study` — the paper's cases, scenarios, reproduction, sweeps, reports.

The names below are the public API; they are imported on first use, so ``import lanekeep``
stays light (an FMU slave imports only the layers it needs).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    "VehicleParams": "lanekeep.control.vehicle",
    "design_preview": "lanekeep.control.preview",
    "PreviewGains": "lanekeep.control.preview",
    "GainTable": "lanekeep.control.preview",
    "SafetyBarrier": "lanekeep.control.barrier",
    "MarkerObservation": "lanekeep.control.lane",
    "LaneKeepingController": "lanekeep.control.controller",
    "Measurement": "lanekeep.control.controller",
    "Command": "lanekeep.control.controller",
    "Setup": "lanekeep.control.controller",
    "Tuning": "lanekeep.control.controller",
    "Status": "lanekeep.control.controller",
    "PreviewSource": "lanekeep.control.controller",
    "SafeguardMode": "lanekeep.control.controller",
    "RobustBounds": "lanekeep.control.robust_bounds",
    "Scenario": "lanekeep.sim.loop",
    "simulate": "lanekeep.sim.loop",
    "simulate_system": "lanekeep.system.cosim",
    "run_ssp": "lanekeep.system.ssp",
    "PAPER_TUNING": "lanekeep.study.cases",
    "LanekeepError": "lanekeep.errors",
    "ParameterError": "lanekeep.errors",
    "DesignError": "lanekeep.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lanekeep' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value              # cached: later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
