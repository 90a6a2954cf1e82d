"""lanekeep: safeguard-protected preview lane-keeping control.

The library behind the FMUs: vehicle error dynamics (:mod:`lanekeep.control.vehicle`),
preview LQR gain design (:mod:`lanekeep.control.preview`), the control-barrier safeguard
(:mod:`lanekeep.control.barrier`), lane-marker fusion (:mod:`lanekeep.control.lane`), the
controller step (:mod:`lanekeep.control.controller`), roads and plants
(:mod:`lanekeep.world.road`, :mod:`lanekeep.world.plant`) and the closed loop
(:mod:`lanekeep.sim.loop`).

Reference: "Safeguard Protected Preview Lane Keeping Control for Automated
Vehicles" (preview LQR + control barrier function, Lincoln MKZ at Mcity).
Equation numbers in docstrings refer to that paper.
"""

__version__ = "0.1.0"
