r"""Plant models the bicycle-plant FMU wraps, and the camera that observes them.

* :class:`LinearErrorPlant` (``model = 0``) — the paper's error dynamics, Eq. (6),
  advanced by the exact ZOH map of Eq. (8) (with :math:`\delta` and
  :math:`c_R(s_k)` held over the step). This is the plant of Section 5.B.
* :class:`BicyclePlant` (``model = 1``) — a dynamic single-track vehicle with
  linear tyres integrated in the global frame, lane errors measured
  geometrically against the road's centre line, so the controller meets model
  mismatch (kinematic coupling, :math:`\cos e_\varphi`, path curvature).

Eq. (6) drops the term :math:`-\ddot\varphi_{des} = -v_x \dot c_R` of the yaw
error: at a curvature *step* model 0's yaw rate :math:`r = \dot e_\varphi + v_x c_R`
jumps by :math:`v_x \Delta c_R`, whereas the bicycle's yaw rate is continuous. On
the paper's road (a step from straight to R = 200 m) the bicycle therefore tracks
the curve entry better than model 0 with the same gains.

Both expose :class:`PlantOutputs`; :class:`Camera` turns them into marker
polynomials (Eq. 1) with seeded noise, latency and dropout, and
:meth:`Plant.curvature_preview` gives the curvature samples
:math:`c_R(k+j) = \kappa(s + v_x \Delta\tau j)` for the controller's preview.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from lanekeep.control.lane import MarkerObservation
from lanekeep.control.vehicle import VehicleParams, continuous_error_model, discrete_error_model
from lanekeep.errors import ParameterError, check_range
from lanekeep.world import counter_rng, lsq
from lanekeep.world.road import Road


class PlantModel(IntEnum):
    """The plant's ``model``."""

    LINEAR_ERROR = 0   #: the paper's error dynamics, Eq. (6), exact ZOH (:class:`LinearErrorPlant`)
    BICYCLE = 1        #: dynamic bicycle in the global frame (:class:`BicyclePlant`)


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


@dataclass(frozen=True)
class PlantOutputs:
    """Ground truth and the signals a vehicle bus would carry."""

    t: float
    s: float
    e_y: float
    e_phi: float
    vx: float
    vy: float
    yaw_rate: float
    X: float
    Y: float
    psi: float
    curvature: float
    a_y: float


class Plant:
    """Common part of the plant models (road, speed, time, preview)."""

    def __init__(self, vehicle: VehicleParams, road: Road, speed: SpeedProfile, dt: float
                 ) -> None:
        self.vehicle, self.road, self.speed = vehicle, road, speed
        self.dt = check_range("dt", dt, 1e-4, 1.0)

    def outputs(self) -> PlantOutputs:
        """The plant's outputs now (each model implements it)."""
        raise NotImplementedError

    def curvature_preview(self, n: int, dt: float | None = None,
                          out: PlantOutputs | None = None) -> np.ndarray:
        """Curvature samples :math:`\\kappa(s + v_x\\Delta\\tau j)`, j = 0 ... n-1 (``out``:
        the plant's outputs now, when the caller has them)."""
        out = self.outputs() if out is None else out
        dt = self.dt if dt is None else dt
        return np.asarray(self.road.curvature(out.s + out.vx * dt * np.arange(n)), dtype=float)


class LinearErrorPlant(Plant):
    """Model 0: the error dynamics of Eq. (6), exact ZOH (Eq. 8)."""

    def __init__(self, vehicle: VehicleParams, road: Road, speed: SpeedProfile,
                 dt: float = 0.04, ey0: float = 0.0, ephi0: float = 0.0,
                 lateral_force: float = 0.0) -> None:
        super().__init__(vehicle, road, speed, dt)
        self._x0 = np.array([ey0, 0.0, ephi0, 0.0])
        self.lateral_force = check_range("lateral_force", lateral_force, -1e5, 1e5)
        self._cache: dict[float, tuple] = {}
        self.reset()

    def reset(self) -> None:
        self.k = 0
        self.x = self._x0.copy()
        self.s = 0.0
        self._delta = 0.0

    def _model(self, vx: float):
        """(A, B, D, E) of Eq. (8) at ``vx``, E for a lateral force F at the c.g.
        (continuous input column [0, 1/m, 0, 0]), all by one exact ZOH."""
        m = self._cache.get(vx)
        if m is None:
            if len(self._cache) > 64:
                self._cache.clear()
            A, B, D = discrete_error_model(self.vehicle, vx, self.dt)
            E = np.zeros(4)
            if self.lateral_force:
                Ao = continuous_error_model(self.vehicle, vx)[0]
                M = np.zeros((5, 5))
                M[:4, :4] = Ao
                M[1, 4] = 1.0 / self.vehicle.m
                E = scipy.linalg.expm(M * self.dt)[:4, 4]
            m = self._cache[vx] = (A, B, D, E)
        return m

    def step(self, delta: float) -> None:
        """Advance one step of ``dt`` with ``delta`` held (front wheel, rad)."""
        t = self.k * self.dt
        vx = self.speed.at(t, self.s)
        c = float(self.road.curvature(self.s))
        if vx > 0:
            A, B, D, E = self._model(vx)
            self.x = A @ self.x + B * delta + D * c
            if self.lateral_force:
                self.x = self.x + E * self.lateral_force
        self.s += vx * self.dt
        self._delta = float(delta)
        self.k += 1

    def outputs(self) -> PlantOutputs:
        t = self.k * self.dt
        vx = self.speed.at(t, self.s)
        c = float(self.road.curvature(self.s))
        e_y, de_y, e_phi, de_phi = (float(v) for v in self.x)
        a_y = 0.0
        if vx > 0:
            Ao, Bo, Do = continuous_error_model(self.vehicle, vx)
            a_y = float((Ao @ self.x + Bo * self._delta + Do * c)[1]) + vx * vx * c \
                + self.lateral_force / self.vehicle.m
        X, Y, th = self.road.point(min(self.s, self.road.length))
        psi = th + e_phi
        X -= e_y * math.sin(th)
        Y += e_y * math.cos(th)
        return PlantOutputs(t=t, s=self.s, e_y=e_y, e_phi=e_phi, vx=vx,
                            vy=de_y - vx * e_phi, yaw_rate=de_phi + vx * c, X=X, Y=Y, psi=psi,
                            curvature=c, a_y=a_y)

    def get_state(self) -> dict:
        return {"k": self.k, "x": self.x.tolist(), "s": self.s, "delta": self._delta}

    def set_state(self, st: dict) -> None:
        self.k, self.s, self._delta = int(st["k"]), float(st["s"]), float(st["delta"])
        self.x = np.array(st["x"], dtype=float)


#: Model 1's RK4: largest :math:`h\lambda` of a sub-step and the fewest sub-steps per dt
#: (measured error against DOP853 in :class:`BicyclePlant`'s docstring).
RK4_HLAMBDA, RK4_MIN_SUBSTEPS = 0.05, 4


class BicyclePlant(Plant):
    r"""Model 1: dynamic single-track vehicle in the global frame.

    .. math::
        \dot X = v_x\cos\psi - v_y\sin\psi,\quad \dot Y = v_x\sin\psi + v_y\cos\psi,\quad
        \dot\psi = r,

        m(\dot v_y + v_x r) = F_{yf}\cos\delta + F_{yr},\quad
        I_z\dot r = l_f F_{yf}\cos\delta - l_r F_{yr},

        F_{yf} = 2C_{\alpha f}\Big(\delta - \frac{v_y + l_f r}{v_x}\Big),\quad
        F_{yr} = -2C_{\alpha r}\frac{v_y - l_r r}{v_x}.

    ``lateral_force`` (N, at the c.g., e.g. wind or the bank component
    :math:`m g \sin\phi_{bank}`) enters the :math:`v_y` equation. Integrated over
    each step with :math:`\delta` and :math:`v_x` held by classical RK4 in
    :meth:`substeps` fixed sub-steps (a C core repeats it operation by operation);
    the errors are measured by projecting the c.g. on the centre line.
    ``integrator="dop853"`` keeps the former ``solve_ivp`` (DOP853, rtol 1e-9,
    atol 1e-10) as the yardstick.

    Measured error of RK4 (``RK4_HLAMBDA`` 0.05, at least 4 sub-steps: 13 at 20 m/s,
    15-18 on the scenario tables) against DOP853 at rtol 1e-9, both driven by the
    same delta sequence (the closed-loop run's), max abs over the run: the paper's
    road at 20 m/s (20 s) e_y 2.8e-11 m, e_phi 7.7e-12 rad, v_y 4.9e-10 m/s; the test
    track e_y 6.0e-11 m, e_phi 1.5e-11 rad, X 8.3e-11 m, v_y 6.5e-10 m/s; the open road
    e_y 4.6e-11 m. This is the size of DOP853's own tolerance: far below anything the
    campaigns report (cm, mrad). With ``RK4_HLAMBDA`` 0.2 (4-5 sub-steps) e_y moves
    up to 1.2e-8 m.
    """

    def __init__(self, vehicle: VehicleParams, road: Road, speed: SpeedProfile,
                 dt: float = 0.04, ey0: float = 0.0, ephi0: float = 0.0,
                 lateral_force: float = 0.0, integrator: str = "rk4") -> None:
        super().__init__(vehicle, road, speed, dt)
        if integrator not in ("rk4", "dop853"):
            raise ParameterError(f"integrator must be 'rk4' or 'dop853', got {integrator!r}")
        self.integrator = integrator
        self.ey0, self.ephi0 = ey0, ephi0
        self.lateral_force = check_range("lateral_force", lateral_force, -1e5, 1e5)
        self.reset()

    def reset(self) -> None:
        X, Y, th = self.road.point(0.0)
        vx = self.speed.at(0.0, 0.0)
        self.k = 0
        self.z = np.array([X - self.ey0 * math.sin(th), Y + self.ey0 * math.cos(th),
                           th + self.ephi0, 0.0, vx * float(self.road.curvature(0.0))])
        self.s = 0.0
        self._delta = 0.0
        self._update_projection()

    def _rhs(self, t, z, delta, vx):
        v = self.vehicle
        X, Y, psi, vy, r = z
        Fyf = 2.0 * v.Caf * (delta - (vy + v.lf * r) / vx)
        Fyr = -2.0 * v.Car * (vy - v.lr * r) / vx
        cd = math.cos(delta)
        return [vx * math.cos(psi) - vy * math.sin(psi), vx * math.sin(psi) + vy * math.cos(psi),
                r, (Fyf * cd + Fyr + self.lateral_force) / v.m - vx * r,
                (v.lf * Fyf * cd - v.lr * Fyr) / v.Iz]

    def substeps(self, vx: float) -> int:
        r"""RK4 sub-steps per ``dt`` at ``vx``: :math:`\max(n_{min}, \lceil \Delta\tau
        \lambda / (h\lambda)_{max} \rceil)` with :math:`\lambda = (\sigma_1/m +
        |\sigma_3|/I_z)/v_x` bounding the tyre modes' rates (see :data:`RK4_HLAMBDA`)."""
        v = self.vehicle
        lam = (2.0 * (v.Caf + v.Car) / v.m
               + 2.0 * (v.lf * v.lf * v.Caf + v.lr * v.lr * v.Car) / v.Iz) / vx
        return max(RK4_MIN_SUBSTEPS, math.ceil(self.dt * lam / RK4_HLAMBDA))

    def _rk4(self, z: list[float], delta: float, vx: float) -> list[float]:
        """Classical RK4 over ``dt`` in :meth:`substeps` equal sub-steps, ``delta`` and
        ``vx`` held; the C core repeats these operations in this order."""
        n = self.substeps(vx)
        h = self.dt / n
        h2, h6 = 0.5 * h, h / 6.0
        f = self._rhs
        for _ in range(n):
            k1 = f(0.0, z, delta, vx)
            k2 = f(0.0, [z[i] + h2 * k1[i] for i in range(5)], delta, vx)
            k3 = f(0.0, [z[i] + h2 * k2[i] for i in range(5)], delta, vx)
            k4 = f(0.0, [z[i] + h * k3[i] for i in range(5)], delta, vx)
            z = [z[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(5)]
        return z

    def _update_projection(self) -> None:
        self.s, self._e_y, th = self.road.project(self.z[0], self.z[1], self.s)
        self._e_phi = math.remainder(self.z[2] - th, 2.0 * math.pi)

    def step(self, delta: float) -> None:
        t = self.k * self.dt
        vx = self.speed.at(t, self.s)
        if vx > 0.5:
            if self.integrator == "dop853":
                sol = solve_ivp(self._rhs, (0.0, self.dt), self.z, method="DOP853", rtol=1e-9,
                                atol=1e-10, args=(float(delta), vx))
                self.z = sol.y[:, -1].copy()
            else:
                self.z = np.array(self._rk4([float(v) for v in self.z], float(delta), vx))
        elif vx > 0:        # creeping: kinematic, no tyre slip model (singular at 0)
            X, Y, psi, vy, r = self.z
            self.z = np.array([X + vx * self.dt * math.cos(psi), Y + vx * self.dt * math.sin(psi),
                               psi, 0.0, 0.0])
        else:
            self.z[3:] = 0.0
        self._delta = float(delta)
        self.k += 1
        self._update_projection()

    def outputs(self) -> PlantOutputs:
        t = self.k * self.dt
        vx = self.speed.at(t, self.s)
        X, Y, psi, vy, r = (float(v) for v in self.z)
        a_y = 0.0
        if vx > 0.5:
            a_y = float(self._rhs(t, self.z, self._delta, vx)[3]) + vx * r
        return PlantOutputs(t=t, s=self.s, e_y=self._e_y, e_phi=self._e_phi, vx=vx, vy=vy,
                            yaw_rate=r, X=X, Y=Y, psi=psi,
                            curvature=float(self.road.curvature(self.s)), a_y=a_y)

    def get_state(self) -> dict:
        return {"k": self.k, "z": self.z.tolist(), "s": self.s, "delta": self._delta}

    def set_state(self, st: dict) -> None:
        self.k, self.s, self._delta = int(st["k"]), float(st["s"]), float(st["delta"])
        self.z = np.array(st["z"], dtype=float)
        self._update_projection()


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
        if isinstance(plant, LinearErrorPlant):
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
