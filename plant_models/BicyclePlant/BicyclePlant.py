"""BicyclePlant FMU: the thin pythonfmu slave (all maths is in lanekeep).

Variables, units and ranges: lanekeep.fmi_vars.PLANT_VARIABLES.
Mapping onto the library: lanekeep.fmi_plant.PlantSlave.
"""

from lanekeep.fmi_plant import PlantSlave


class BicyclePlant(PlantSlave):
    """Vehicle plant for lane keeping (FMI 2.0 co-simulation)."""
