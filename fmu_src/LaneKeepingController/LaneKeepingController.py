"""LaneKeepingController FMU: the thin pythonfmu slave (all maths is in lanekeep).

Variables, units and ranges: lanekeep.fmi_vars.CONTROLLER_VARIABLES.
Mapping onto the library: lanekeep.fmi_controller.ControllerSlave.
"""

from lanekeep.fmi_controller import ControllerSlave


class LaneKeepingController(ControllerSlave):
    """Safeguard-protected preview LQR lane-keeping controller (FMI 2.0 co-simulation)."""
