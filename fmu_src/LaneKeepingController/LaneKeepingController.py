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

from lanekeep.fmi.controller_slave import ControllerSlave  # noqa: E402

# pythonfmu 0.7 releases, at each instantiation, one reference to this module's globals
# that it does not own; the lanekeep loader gives it back after each fmi2Instantiate, and
# this reserve keeps the count above zero in between (and covers hosts without the loader).
_PYTHONFMU_GLOBALS_RESERVE = (globals(),) * 1024


class LaneKeepingController(ControllerSlave):
    """Safeguard-protected preview LQR lane-keeping controller (FMI 2.0 co-simulation)."""
