r"""Road geometry: a centre line defined by its curvature over distance.

Every road is a piecewise-linear curvature profile :math:`\kappa(s)` (steps
allowed), from which the heading :math:`\theta(s) = \int_0^s \kappa` is exact and
the position :math:`(X, Y)(s) = \int_0^s (\cos\theta, \sin\theta)` is integrated
with Simpson's rule on a fine grid. Curvature is positive for a left-hand curve.

* :func:`straight_then_arc` — the paper's Section 5.B road (straight, then a
  constant-radius arc).
* :func:`clothoid` — straight, a linear-curvature transition, then an arc.
* :func:`tabulated` — any table of curvature over distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from scipy.integrate import cumulative_simpson

from lanekeep.errors import ParameterError, check_range

GRID_DS = 0.05          # m; chord sag ds^2/(8R) < 1e-6 m for R >= 10 m... see project()


class RoadType(IntEnum):
    """The plant FMU's ``road_type``."""

    STRAIGHT_THEN_ARC = 0   #: :func:`straight_then_arc`
    CLOTHOID = 1            #: :func:`clothoid`: straight, linear-curvature transition, arc
    TABLE = 2               #: :func:`tabulated`: curvature over distance from a CSV


@dataclass(frozen=True)
class Road:
    """Piecewise-linear curvature profile and its geometry.

    Parameters
    ----------
    s_points : sequence of float
        Non-decreasing distances, m, starting at 0 (a repeated distance is a step).
    kappa_points : sequence of float
        Curvature at each point, 1/m. Beyond the last point the last value holds.
    length : float
        Length over which the geometry is tabulated, m.
    """

    s_points: tuple[float, ...]
    kappa_points: tuple[float, ...]
    length: float = 3000.0
    _grid: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        s = np.asarray(self.s_points, dtype=float)
        k = np.asarray(self.kappa_points, dtype=float)
        if s.ndim != 1 or s.shape != k.shape or s.size < 1:
            raise ParameterError("s_points and kappa_points must be 1-D of the same length, got "
                                 f"{s.shape} and {k.shape}")
        if s[0] != 0.0 or np.any(np.diff(s) < 0) or not np.all(np.isfinite(s)):
            raise ParameterError(f"s_points must start at 0 and not decrease, got {s.tolist()}")
        if not np.all(np.isfinite(k)) or np.any(np.abs(k) > 1.0):
            raise ParameterError(f"kappa_points must be finite with |kappa| <= 1 1/m, got "
                                 f"{k.tolist()}")
        check_range("length", self.length, 1.0, 1e6)
        object.__setattr__(self, "_grid", self._tabulate(s, k))

    # -- curvature -------------------------------------------------------------
    def curvature(self, s) -> np.ndarray | float:
        """Curvature at distance ``s`` (scalar or array); right-continuous at steps."""
        sp = np.asarray(self.s_points)
        kp = np.asarray(self.kappa_points)
        sq = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(sp, sq, side="right") - 1, 0, sp.size - 1)
        j = np.minimum(i + 1, sp.size - 1)
        span = sp[j] - sp[i]
        w = np.where(span > 0, (sq - sp[i]) / np.where(span > 0, span, 1.0), 0.0)
        w = np.clip(w, 0.0, 1.0)
        k = kp[i] + w * (kp[j] - kp[i])
        k = np.where(sq < 0, kp[0], k)
        return float(k) if np.ndim(k) == 0 else k

    def heading(self, s) -> np.ndarray | float:
        """Exact :math:`\\theta(s) = \\int_0^s \\kappa`, rad."""
        sp = np.asarray(self.s_points)
        kp = np.asarray(self.kappa_points)
        seg = 0.5 * (kp[1:] + kp[:-1]) * np.diff(sp)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        sq = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(sp, sq, side="right") - 1, 0, sp.size - 1)
        ds = sq - sp[i]
        k0 = kp[i]
        j = np.minimum(i + 1, sp.size - 1)
        span = sp[j] - sp[i]
        slope = np.where((span > 0) & (j > i), (kp[j] - kp[i]) / np.where(span > 0, span, 1.0),
                         0.0)
        inside = ds <= np.where(j > i, span, np.inf)
        th_in = cum[i] + k0 * ds + 0.5 * slope * ds ** 2
        th_out = cum[j] + kp[j] * (ds - span)      # beyond the segment only for the last one
        th = np.where(inside, th_in, th_out)
        return float(th) if np.ndim(th) == 0 else th

    # -- geometry --------------------------------------------------------------
    def _tabulate(self, sp: np.ndarray, kp: np.ndarray) -> dict:
        n = int(math.ceil(self.length / GRID_DS))
        s = np.linspace(0.0, n * GRID_DS, n + 1)
        th = self.heading(s)
        X = cumulative_simpson(np.cos(th), x=s, initial=0.0)
        Y = cumulative_simpson(np.sin(th), x=s, initial=0.0)
        return {"s": s, "theta": np.asarray(th), "X": X, "Y": Y}

    def point(self, s: float) -> tuple[float, float, float]:
        """``(X, Y, theta)`` of the centre line at distance ``s`` (within the table)."""
        g = self._grid
        if not 0.0 <= s <= g["s"][-1]:
            raise ParameterError(f"s must lie in [0, {g['s'][-1]:g}] m of the road table, got {s}")
        X = float(np.interp(s, g["s"], g["X"]))
        Y = float(np.interp(s, g["s"], g["Y"]))
        return X, Y, float(self.heading(s))

    def points(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`point`, clipped to the table."""
        g = self._grid
        s = np.clip(s, 0.0, g["s"][-1])
        return (np.interp(s, g["s"], g["X"]), np.interp(s, g["s"], g["Y"]),
                np.asarray(self.heading(s)))

    def project(self, X: float, Y: float, s_guess: float) -> tuple[float, float, float]:
        r"""Closest point of the centre line to (X, Y), searched from ``s_guess``.

        Newton's method on :math:`(P - C(s))\cdot T(s) = 0`.

        Returns
        -------
        s : float
            Distance of the foot point, m.
        e_y : float
            Signed offset of (X, Y) from the centre line, left positive, m.
        theta : float
            Heading of the centre line at ``s``, rad.
        """
        s = float(s_guess)
        for _ in range(20):
            cx, cy, th = self.point(min(max(s, 0.0), self._grid["s"][-1]))
            dx, dy = X - cx, Y - cy
            along = dx * math.cos(th) + dy * math.sin(th)
            e_y = -dx * math.sin(th) + dy * math.cos(th)
            k = float(self.curvature(s))
            ds = along / max(1.0 - k * e_y, 0.1)
            s += ds
            if abs(ds) < 1e-10:
                break
        cx, cy, th = self.point(min(max(s, 0.0), self._grid["s"][-1]))
        e_y = -(X - cx) * math.sin(th) + (Y - cy) * math.cos(th)
        return s, e_y, th


def straight_then_arc(s0: float = 100.0, radius: float = 200.0, direction: int = 1,
                      length: float = 3000.0) -> Road:
    """Straight for ``s0`` metres, then an arc of ``radius`` (direction +1 left, -1 right)."""
    check_range("road_s0", s0, 0.0, length)
    check_range("road_radius", radius, 1.0, None)
    if direction not in (1, -1):
        raise ParameterError(f"direction must be +1 (left) or -1 (right), got {direction!r}")
    k = direction / radius
    if s0 == 0.0:
        return Road((0.0,), (k,), length)
    return Road((0.0, s0, s0), (0.0, 0.0, k), length)


def clothoid(s0: float = 100.0, transition: float = 50.0, radius: float = 200.0,
             direction: int = 1, length: float = 3000.0) -> Road:
    """Straight for ``s0`` m, curvature rising linearly over ``transition`` m, then an arc."""
    check_range("road_s0", s0, 0.0, length)
    check_range("transition", transition, 0.0, length, low_open=True)
    check_range("road_radius", radius, 1.0, None)
    if direction not in (1, -1):
        raise ParameterError(f"direction must be +1 (left) or -1 (right), got {direction!r}")
    k = direction / radius
    if s0 == 0.0:
        return Road((0.0, transition), (0.0, k), length)
    return Road((0.0, s0, s0 + transition), (0.0, 0.0, k), length)


def tabulated(s, kappa, length: float | None = None) -> Road:
    """A road from a table of curvature (1/m) over distance (m)."""
    s = tuple(float(v) for v in s)
    kappa = tuple(float(v) for v in kappa)
    return Road(s, kappa, length if length is not None else max(s[-1] + 500.0, 1000.0))
