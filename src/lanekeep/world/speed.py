"""Speed profiles: constant, or a table over time or distance (the plant's ``vx0``,
``speed_table`` and ``speed_scale``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lanekeep.errors import ParameterError, check_range


@dataclass(frozen=True)
class SpeedProfile:
    """Speed: constant ``vx0``, or a piecewise-linear table over time or over distance.

    Attributes
    ----------
    vx0 : float
        Constant speed (no table), m/s.
    t_points, v_points : tuple of float
        The table: abscissae (s of time, or m of distance) and speeds (m/s).
    over : {"time", "distance"}
        What the table's abscissae are.
    scale : float
        Factor on every speed (a sweep factor).
    """

    vx0: float = 20.0
    t_points: tuple[float, ...] = ()
    v_points: tuple[float, ...] = ()
    over: str = "time"
    scale: float = 1.0

    def __post_init__(self) -> None:
        check_range("vx0", self.vx0, 0.0, 100.0)
        check_range("speed_scale", self.scale, 0.0, 10.0, low_open=True)
        if self.over not in ("time", "distance"):
            raise ParameterError(f"speed table over must be 'time' or 'distance', got "
                                 f"{self.over!r}")
        if len(self.t_points) != len(self.v_points):
            raise ParameterError("speed table t_points and v_points must have the same length, "
                                 f"got {len(self.t_points)} and {len(self.v_points)}")
        if self.t_points and (np.any(np.diff(self.t_points) <= 0)
                              or min(self.v_points) < 0 or max(self.v_points) > 100):
            raise ParameterError("speed table must have increasing abscissae and speeds in "
                                 "[0, 100] m/s")

    def at(self, t: float, s: float = 0.0) -> float:
        """Speed at time ``t`` (s) and distance ``s`` (m)."""
        if not self.t_points:
            return self.vx0 * self.scale
        x = t if self.over == "time" else s
        return float(np.interp(x, self.t_points, self.v_points)) * self.scale
