r"""The declared uncertainty of the robust safeguard (:mod:`lanekeep.control.robust_barrier`).

A parameter set of its own, so that :class:`~lanekeep.control.controller.Setup` can carry it
(``Setup.robust``, with ``Setup.safeguard_mode``) without importing the safeguard: the
bounds enter the prediction (R3) through the model set :math:`\mathcal M` (stiffness and
mass vertices), the force term :math:`\pm\bar F`, the horizon :math:`H = T_p/\Delta\tau`
of (R1) and the latency hypotheses (R6) of the derivation in that module's docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lanekeep.control.ranges import check_ranges, ranged
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError


@dataclass(frozen=True)
class RobustBounds:
    """Declared uncertainty and the prediction of the robust safeguard.

    Attributes
    ----------
    stiffness : (float, float)
        Range of the plant's cornering stiffness as a factor on the design's
        (``Caf`` and ``Car`` together); the sweep's ``cornering_stiffness`` range.
    mass : (float, float)
        Range of the plant's mass and yaw inertia as a factor (``m`` and ``Iz``
        together); the sweep's ``mass_inertia`` range.
    lateral_force : float
        Bound on a lateral force at the c.g., N, >= 0; the sweep's
        ``lateral_disturbance`` range.
    horizon : float
        Prediction horizon :math:`T_p` of (R1), s.
    latency : float
        Bound on camera latency the estimator does *not* compensate (beyond
        ``Setup.sensor_latency``), s; the sweep's ``latency`` range. (R1) is imposed for
        every hypothesis of it in whole samples (see the module docstring, item 3).
    heading_error : float
        Bound on the heading estimate's error beyond the camera geometry's
        :math:`d_s |c_R|` (item 3), rad.
    v_step : float
        Speed grid of the prediction rows, m/s (the gain table's default spacing).
    grid : int
        Points of the least-violating search (R5), >= 3.
    """

    stiffness: tuple[float, float] = ranged((0.7, 1.3), (0.05, 1.0), (1.0, 20.0))
    mass: tuple[float, float] = ranged((0.8, 1.2), (0.05, 1.0), (1.0, 20.0))
    lateral_force: float = ranged(1500.0, 0.0, 1e5)
    horizon: float = ranged(0.5, 0.001, 5.0)
    latency: float = ranged(0.2, 0.0, 1.0)
    heading_error: float = ranged(0.0, 0.0, 0.5)
    v_step: float = ranged(0.5, 0.01, 10.0)
    grid: int = ranged(21, 3, 1001)

    def __post_init__(self) -> None:
        for name in ("stiffness", "mass"):
            if len(getattr(self, name)) != 2:
                raise ParameterError(f"{name} must be a (low, high) pair, got "
                                     f"{getattr(self, name)!r}")
        check_ranges(self)

    def horizon_steps(self, dt: float) -> int:
        """:math:`H = \\mathrm{round}(T_p/\\Delta\\tau)`, at least 1: the steps of (R1)."""
        return max(1, int(round(self.horizon / dt)))

    def latency_steps(self, dt: float) -> int:
        """:math:`\\bar n = \\mathrm{round}(\\bar\\tau/\\Delta\\tau)`: the latency
        hypotheses of (R6) beyond the present state."""
        return int(round(self.latency / dt))

    def grid_indices(self, v_low: float, v_high: float) -> range:
        """Indices i of the grid speeds i * v_step whose prediction rows cover
        [v_low, v_high] (from the one at or below v_low, at least 1, to the one above
        v_high)."""
        q = self.v_step
        return range(max(int(math.floor(v_low / q)), 1), int(math.floor(v_high / q)) + 2)

    def models(self, vehicle: VehicleParams) -> list[VehicleParams]:
        """The model set :math:`\\mathcal M`: nominal, then the four (stiffness, mass)
        vertices (a vertex equal to the nominal is not repeated)."""
        out = [vehicle]
        for c in self.stiffness:
            for m in self.mass:
                if c == 1.0 and m == 1.0:
                    continue
                out.append(vehicle.scaled(c, m))
        return out

