"""lanekeep: safeguard-protected preview lane-keeping control.

The library behind the FMUs: vehicle error dynamics (:mod:`lanekeep.vehicle`),
preview LQR gain design (:mod:`lanekeep.preview`), the control-barrier safeguard
(:mod:`lanekeep.barrier`), lane-marker fusion (:mod:`lanekeep.lane`), the
controller step (:mod:`lanekeep.controller`), roads and plants
(:mod:`lanekeep.road`, :mod:`lanekeep.plant`) and the closed loop
(:mod:`lanekeep.loop`).

Reference: "Safeguard Protected Preview Lane Keeping Control for Automated
Vehicles" (preview LQR + control barrier function, Lincoln MKZ at Mcity).
Equation numbers in docstrings refer to that paper.
"""

__version__ = "0.1.0"
