"""LaneKeepingController FMU: the thin pythonfmu slave (all maths is in lanekeep).

Variables, units and ranges: lanekeep.fmi.variables.CONTROLLER_VARIABLES.
Mapping onto the library: lanekeep.fmi.controller_slave.ControllerSlave.
"""

import os
import sys

# In a Python host several FMUs share one interpreter: if lanekeep was imported from
# another FMU's extraction folder (which the host may since have deleted), look in
# this FMU's bundled copy too.
if "lanekeep" in sys.modules:
    sys.modules["lanekeep"].__path__.append(os.path.join(os.path.dirname(__file__), "lanekeep"))

# pythonfmu 0.7 workarounds: lanekeep.fmi._pythonfmu_compat (the defects and why)
from lanekeep.fmi import _pythonfmu_compat  # noqa: E402

# numpy/scipy reachable (only the recorded site-packages in a C host), else a logged reason
_pythonfmu_compat.preflight(os.path.dirname(os.path.abspath(__file__)), "LaneKeepingController")

from lanekeep.fmi.controller_slave import ControllerSlave  # noqa: E402

_PYTHONFMU_GLOBALS_RESERVE = _pythonfmu_compat.reserve_globals(globals())


class LaneKeepingController(ControllerSlave):
    """Safeguard-protected preview LQR lane-keeping controller (FMI 2.0 co-simulation)."""
