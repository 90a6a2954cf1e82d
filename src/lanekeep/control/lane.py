r"""Lane-marker polynomials and fusion, Eq. (1)-(5).

A camera (Mobileye 660 style) reports each marker as the cubic

.. math::
    y(x) = \tfrac16 \dot{\hat c}_R x^3 + \tfrac12 \hat c_R x^2 + \hat e_\varphi x + \hat e_y
    \qquad (1)

in the camera frame (x forward, y to the left), with the curvature
:math:`\hat c(x) = \hat c_R + \dot{\hat c}_R x` (Eq. 2). The offset is moved to the
c.g., :math:`\hat e_y := \hat e_y - d_s \hat e_\varphi` (Eq. 3). The reference path
is then a marker shifted to the lane centre plus the desired offset :math:`d_o`
(Eq. 4, one side) or the quality-weighted blend of both (Eq. 5).

Notes
-----
Eq. (5) is printed as :math:`\Omega = \mu\hat\Omega^L + (1-\mu)\hat\Omega^R + d_o`,
which puts the car on the centre only for :math:`\mu = 1/2`. Here each marker is
first moved to the centre by half the lane width (measured while both are seen,
remembered for one-side driving), so the blend weights headings and curvatures
by quality without pulling the car toward the better-seen marker; with the width
measured, the blended offset equals the printed form at :math:`\mu = 1/2`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from lanekeep.control.ranges import check_ranges, ranged


class MarkerObservation(NamedTuple):
    """One lane marker as the camera reports it (camera frame, Eq. 1); immutable.

    Attributes
    ----------
    ey : float
        Lateral offset of the marker at the camera, m (left positive).
    ephi : float
        Heading of the marker relative to the vehicle, rad.
    c : float
        Curvature at the camera, 1/m.
    dc : float
        Curvature rate per metre, 1/m^2.
    quality : float
        Detection quality in [0, 1].
    range : float
        Longest distance the marker is seen to, m.
    """

    ey: float
    ephi: float
    c: float
    dc: float
    quality: float = 1.0
    range: float = 40.0

    def is_finite(self) -> bool:
        # a NaN or an infinity makes the sum non-finite (inf - inf is NaN); so would an
        # overflow of absurd magnitudes (> 1e307), which is rejected alike
        return math.isfinite(sum(self))


class LanePath(NamedTuple):
    """The fused reference path at the c.g. (after Eq. 3 and Eq. 4/5); immutable.

    ``ey`` and ``ephi`` are the path's offset and heading seen from the vehicle
    (so the tracking errors are ``e_y = -ey``, ``e_phi = -ephi``).
    """

    ey: float
    ephi: float
    c: float
    dc: float
    sides: int
    mu: float


@dataclass(frozen=True)
class FusionParams:
    """Parameters of the lane fusion.

    Attributes
    ----------
    d_s : float
        Camera position ahead of the c.g., m (Eq. 3).
    d_o : float
        Desired offset of the c.g. from the lane centre, m, left positive (Eq. 4-5).
    lane_width : float
        Lane width assumed until both markers have been seen, m.
    quality_min : float
        Quality below which a marker is treated as not detected.
    range_min : float
        Range below which a marker is treated as not detected, m.
    """

    d_s: float = ranged(0.4, -5.0, 5.0)
    d_o: float = ranged(0.0, -2.0, 2.0)
    lane_width: float = ranged(3.6, 1.0, 10.0)
    quality_min: float = ranged(0.3, 0.0, 1.0)
    range_min: float = ranged(5.0, 0.0, None)

    def __post_init__(self) -> None:
        check_ranges(self)


class LaneFusion:
    """Fuses left and right markers into one reference path; remembers the width."""

    def __init__(self, params: FusionParams = FusionParams()) -> None:
        self.params = params
        self.width = params.lane_width

    def usable(self, obs: MarkerObservation | None) -> bool:
        """A marker is used if present, finite, of enough quality and range."""
        # the acceptance test is fuse_finite's own (one marker alone changes no memory)
        return obs is not None and obs.is_finite() and self.fuse_finite(obs, None) is not None

    def fuse(self, left: MarkerObservation | None, right: MarkerObservation | None
             ) -> LanePath | None:
        """Return the reference path, or None when neither marker is usable."""
        return self.fuse_finite(left if left is None or left.is_finite() else None,
                                right if right is None or right.is_finite() else None)

    def fuse_finite(self, left: MarkerObservation | None, right: MarkerObservation | None
                    ) -> LanePath | None:
        """:meth:`fuse` of markers known to be finite (or None): the controller's path,
        which has checked them already."""
        p = self.params
        q_min, r_min = p.quality_min, p.range_min
        if left is not None and not (left.quality >= q_min and left.range >= r_min):
            left = None                       # seen, but not usable
        if right is not None and not (right.quality >= q_min and right.range >= r_min):
            right = None
        if left is not None and right is not None:
            width = left.ey - right.ey
            if 1.0 <= width <= 10.0:          # a plausible measurement updates the memory
                self.width = width
        half = 0.5 * self.width
        # Eq. (3) moves each offset to the c.g.; then the marker is shifted to the centre
        if left is not None and right is not None:
            l_ey, l_ephi, l_c, l_dc, l_q, _ = left
            r_ey, r_ephi, r_c, r_dc, r_q, _ = right
            q_sum = l_q + r_q
            mu = l_q / q_sum if q_sum > 0.0 else 0.5     # both at quality 0 (quality_min = 0)
            nu = 1.0 - mu
            ey = mu * (l_ey - p.d_s * l_ephi - half) + nu * (r_ey - p.d_s * r_ephi
                                                            + half)               # Eq. (5)
            ephi = mu * l_ephi + nu * r_ephi
            c = mu * l_c + nu * r_c
            dc = mu * l_dc + nu * r_dc
            sides = 2
        elif left is not None:
            ey, ephi, c, dc = left.ey - p.d_s * left.ephi - half, left.ephi, left.c, left.dc
            mu, sides = 1.0, 1                                                    # Eq. (4)
        elif right is not None:
            ey, ephi, c, dc = right.ey - p.d_s * right.ephi + half, right.ephi, right.c, right.dc
            mu, sides = 0.0, 1
        else:
            return None
        return LanePath(ey + p.d_o, ephi, c, dc, sides, mu)
