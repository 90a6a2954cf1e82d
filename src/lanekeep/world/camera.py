r"""The camera: marker polynomials (Eq. 1) of a plant's lane, with seeded noise, latency,
dropout and outages.

:class:`Camera` observes a :class:`~lanekeep.world.plant.Plant`'s outputs; the noise and the
dropout come from the counter-based generator of :mod:`lanekeep.world.counter_rng` (one
stream each), and the near-field fit from :mod:`lanekeep.world.lsq`, so the native plant
reproduces it bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from lanekeep.control.lane import MarkerObservation
from lanekeep.errors import check_range
from lanekeep.world import counter_rng, lsq
from lanekeep.world.plant import Plant, PlantOutputs

#: The camera sees a marker point only inside its horizontal field of view, +-25 deg
#: (plus 2.5 m at the lens, so both markers are seen at the bottom of the image): in a
#: tight turn the marker leaves the image, and the fitted range shrinks as in a real camera.
FOV_TAN = math.tan(math.radians(25.0))
#: The cubic of Eq. (1) is fitted only to at least this many points spanning this far, m.
MIN_FIT_POINTS, MIN_FIT_SPAN = 8, 5.0


@dataclass(frozen=True)
class CameraParams:
    """Camera model parameters.

    Attributes
    ----------
    lane_width : float
        Distance between the markers, m.
    d_s : float
        Camera position ahead of the c.g., m.
    range : float
        Distance over which the marker polynomial is fitted, m.
    noise_ey, noise_ephi, noise_c : float
        Standard deviations of white noise on offset (m), heading (rad), curvature (1/m).
    latency : float
        Delay of the measurement, s (rounded to whole steps).
    dropout : float
        Probability that a side is not detected in a step.
    outages : tuple of (s_start, s_end, quality)
        Stretches of road with faded (0 < quality < 1: noise divided by the quality,
        dropout raised to 1 - (1 - dropout) quality) or absent (quality 0) markers.
    seed : int
        Seed of the noise and dropout generator.
    """

    lane_width: float = 3.6
    d_s: float = 0.4
    range: float = 40.0
    noise_ey: float = 0.0
    noise_ephi: float = 0.0
    noise_c: float = 0.0
    latency: float = 0.0
    dropout: float = 0.0
    outages: tuple[tuple[float, float, float], ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        check_range("lane_width", self.lane_width, 1.0, 10.0)
        check_range("camera_range", self.range, 5.0, 200.0)
        for n in ("noise_ey", "noise_ephi", "noise_c"):
            check_range(n, getattr(self, n), 0.0, 1.0)
        check_range("latency", self.latency, 0.0, 1.0)
        check_range("dropout", self.dropout, 0.0, 1.0)


class Camera:
    """Marker polynomials (Eq. 1) seen from the plant, with noise, latency and dropout.

    For :class:`BicyclePlant` each marker (centre line shifted by half the lane
    width) is sampled every 0.5 m in the camera frame; offset and heading
    (:math:`\\hat e_y, \\hat e_\\varphi`) are the line through the points within 1 m
    of the lens, and :math:`\\hat c_R, \\dot{\\hat c}_R` the least-squares cubic terms of
    Eq. (1) over the points in view (range and a +-25 deg field of view). For
    :class:`LinearErrorPlant`
    there is no global pose to sample: offset and heading follow from the error
    state (:math:`\\hat e_y = -e_y - d_s e_\\varphi \\pm w/2`,
    :math:`\\hat e_\\varphi = -e_\\varphi`), and curvature and its rate are the
    least-squares line through :math:`\\kappa` over the range (Eq. 2 fitted to
    the road).

    The lines and cubic terms are the closed-form least squares of :mod:`lanekeep.lsq`;
    noise and dropout come from the counter-based generator of
    :mod:`lanekeep.counter_rng` keyed by ``seed``: measurement ``m`` uses the normals
    ``6 m + 3 side + i`` (side 0 left, 1 right; i = 0, 1, 2 for offset, heading,
    curvature) of stream ``NOISE`` and the uniform ``2 m + side`` of stream
    ``DROPOUT``, drawn for every side whatever is seen.
    """

    def __init__(self, params: CameraParams, dt: float) -> None:
        self.params = params
        self.dt = dt
        self.reset()

    def reset(self) -> None:
        self._noise_key = counter_rng.stream_key(self.params.seed, counter_rng.NOISE)
        self._drop_key = counter_rng.stream_key(self.params.seed, counter_rng.DROPOUT)
        self.count = 0          # measurements made: the generator's position
        n = int(round(self.params.latency / self.dt))
        self._buffer: deque = deque(maxlen=n + 1)

    def _ideal(self, plant: Plant, out: PlantOutputs
               ) -> tuple[tuple[float, float, float, float] | None, ...]:
        p = self.params
        half = 0.5 * p.lane_width
        xs = np.arange(0.0, p.range + 1e-9, 0.5)
        if not plant.has_global_pose:
            # Eq. (2) fitted to the road ahead: least-squares line through kappa
            kap = np.asarray(plant.road.curvature(out.s + p.d_s + xs))
            dc, c = lsq.line_fit(xs.tolist(), kap.tolist())
            base = -out.e_y - p.d_s * out.e_phi
            return tuple((base + sgn * half, -out.e_phi, float(c), float(dc))
                         for sgn in (1, -1))
        road = plant.road
        cx = out.X + p.d_s * math.cos(out.psi)
        cy = out.Y + p.d_s * math.sin(out.psi)
        ss = out.s + np.arange(-2.0, p.range + 5.0, 0.5)
        X, Y, th = road.points(ss)
        res: list[tuple[float, float, float, float] | None] = []
        for sgn in (1, -1):
            mx, my = X - sgn * half * np.sin(th), Y + sgn * half * np.cos(th)
            lx = (mx - cx) * math.cos(out.psi) + (my - cy) * math.sin(out.psi)
            ly = -(mx - cx) * math.sin(out.psi) + (my - cy) * math.cos(out.psi)
            keep = (lx >= 0.0) & (lx <= p.range) & (np.abs(ly) <= FOV_TAN * lx + 2.5)
            near = np.abs(lx) <= 1.0
            if (keep.sum() < MIN_FIT_POINTS or np.ptp(lx[keep]) < MIN_FIT_SPAN
                    or near.sum() < 3 or np.abs(ly[near]).max() > 10.0):
                res.append(None)                 # not in view (e.g. the car left the road)
                continue
            # offset and heading where the camera measures best, at the lens (x = 0); the
            # curvature terms of Eq. (1) by least squares over what is in view
            a1, a0 = lsq.line_fit(lx[near].tolist(), ly[near].tolist())
            x = lx[keep]
            a2, a3 = lsq.cubic_terms(x.tolist(), (ly[keep] - a0 - a1 * x).tolist())
            res.append((float(a0), float(a1), float(2.0 * a2), float(6.0 * a3)))
        return tuple(res)

    def measure(self, plant: Plant, out: PlantOutputs | None = None
                ) -> tuple[MarkerObservation | None, MarkerObservation | None]:
        """Left and right markers as the controller receives them (None when lost);
        ``out``: the plant's outputs now, when the caller has them."""
        p = self.params
        out = plant.outputs() if out is None else out
        s = out.s
        quality = 1.0
        for s0, s1, q in p.outages:
            if s0 <= s <= s1:
                quality = min(quality, q)
        sides: list[MarkerObservation | None] = []
        # faded markers (0 < quality < 1): noise / quality, dropout 1 - (1 - dropout) quality
        p_drop = 1.0 - (1.0 - p.dropout) * quality
        gain = 1.0 / quality if quality > 0.0 else 0.0
        m = self.count
        self.count += 1
        for side, ideal in enumerate(self._ideal(plant, out)):
            # drawn for every side: the streams do not depend on what is seen
            noise = [counter_rng.normal(self._noise_key, 6 * m + 3 * side + i)
                     for i in range(3)]
            drop = counter_rng.uniform(self._drop_key, 2 * m + side) < p_drop
            if ideal is None or drop or quality <= 0.0:
                sides.append(None)
                continue
            ey, ephi, c, dc = ideal
            sides.append(MarkerObservation(ey + gain * p.noise_ey * noise[0],
                                           ephi + gain * p.noise_ephi * noise[1],
                                           c + gain * p.noise_c * noise[2], dc, quality,
                                           p.range))
        self._buffer.append(tuple(sides))
        return self._buffer[0]

    def get_state(self) -> dict:
        """Generator position and latency buffer, as JSON-compatible values."""
        buf = [[None if o is None else o._asdict() for o in sides] for sides in self._buffer]
        return {"count": self.count, "buffer": buf}

    def set_state(self, st: dict) -> None:
        self.count = int(st["count"])
        self._buffer.clear()
        for sides in st["buffer"]:
            self._buffer.append(tuple(None if o is None else MarkerObservation(**o)
                                      for o in sides))
