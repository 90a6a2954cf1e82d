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

Both expose :class:`PlantOutputs`; :class:`~lanekeep.world.camera.Camera` turns them into marker
polynomials (Eq. 1) with seeded noise, latency and dropout, and
:meth:`Plant.curvature_preview` gives the curvature samples
:math:`c_R(k+j) = \kappa(s + v_x \Delta\tau j)` for the controller's preview.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from lanekeep.control.vehicle import VehicleParams, continuous_error_model, discrete_error_model
from lanekeep.errors import ParameterError, check_range
from lanekeep.world.road import Road
from lanekeep.world.speed import SpeedProfile

#: Below this speed (m/s) the linear error model's state does not move: Eq. (6) is singular
#: at vx = 0, and at a denormal speed such as 5e-324 its 1/vx entries overflow to inf.
V_MOVING = 1e-3


class PlantModel(IntEnum):
    """The plant's ``model``."""

    LINEAR_ERROR = 0   #: the paper's error dynamics, Eq. (6), exact ZOH (:class:`LinearErrorPlant`)
    BICYCLE = 1        #: dynamic bicycle in the global frame (:class:`BicyclePlant`)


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

    #: Whether the model has a global pose (X, Y, psi) the camera can sample the lane
    #: from; without one the camera fits the road ahead from the error state.
    has_global_pose: bool = False
    #: time since the sample instant ``k*dt`` (0 there; each model's reset sets it)
    phase: float = 0.0

    def __init__(self, vehicle: VehicleParams, road: Road, speed: SpeedProfile, dt: float
                 ) -> None:
        self.vehicle, self.road, self.speed = vehicle, road, speed
        self.dt = check_range("dt", dt, 1e-4, 1.0)

    def outputs(self) -> PlantOutputs:
        """The plant's outputs now (each model implements it)."""
        raise NotImplementedError

    def step(self, delta: float) -> None:
        """Advance one sample with the steering angle ``delta`` held (each model)."""
        raise NotImplementedError

    def advance(self, delta: float, to: float, length: float) -> None:
        """Advance a part of the current sample interval (issue 20: a host step that is not
        a multiple of dt), from :attr:`phase` to the offset ``to`` (``to == dt``: up to the
        next sample instant, which ends the interval), over ``length`` (``to - phase`` as
        the caller measures it), ``delta`` held and ``vx`` (and model 0's curvature) held
        at their values of the sample instant ``k*dt`` (each model)."""
        raise NotImplementedError

    def _check_part(self, to: float, length: float) -> bool:
        """Whether the part ends the interval (``to == dt``); a part outside it raises."""
        if not (length > 0 and self.phase < to <= self.dt):
            raise ParameterError(f"a part of a sample interval from {self.phase!r} to {to!r} "
                                 f"s ({length!r} s long) is not inside [0, {self.dt!r}] s")
        return to == self.dt

    def get_state(self) -> dict:
        """All internal memory as plain values (each model)."""
        raise NotImplementedError

    def set_state(self, st: dict) -> None:
        """Restore what :meth:`get_state` returned (each model)."""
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
        self._cache: dict[tuple[float, float], tuple] = {}
        self.reset()

    def reset(self) -> None:
        self.k = 0
        self.phase = 0.0        # time since the sample instant k*dt
        self.x = self._x0.copy()
        self.s = 0.0
        self.s0 = 0.0           # s at the sample instant k*dt
        self._delta = 0.0

    def _model(self, vx: float, h: float | None = None):
        """(A, B, D, E) of Eq. (8) at ``vx`` over ``h`` (default dt), E for a lateral force
        F at the c.g. (continuous input column [0, 1/m, 0, 0]), all by one exact ZOH;
        cached by (vx, h)."""
        h = self.dt if h is None else h
        m = self._cache.get((vx, h))
        if m is None:
            if len(self._cache) > 64:
                self._cache.clear()
            A, B, D = discrete_error_model(self.vehicle, vx, h)
            E = np.zeros(4)
            if self.lateral_force:
                Ao = continuous_error_model(self.vehicle, vx)[0]
                M = np.zeros((5, 5))
                M[:4, :4] = Ao
                M[1, 4] = 1.0 / self.vehicle.m
                E = scipy.linalg.expm(M * h)[:4, 4]
            m = self._cache[(vx, h)] = (A, B, D, E)
        return m

    def step(self, delta: float) -> None:
        """Advance one step of ``dt`` with ``delta`` held (front wheel, rad)."""
        self._span(delta, self.dt, self.dt, True)

    def advance(self, delta: float, to: float, length: float) -> None:
        self._span(delta, to, length, self._check_part(to, length))

    def _span(self, delta: float, to: float, h: float, ends: bool) -> None:
        t = self.k * self.dt
        vx = self.speed.at(t, self.s0)
        c = float(self.road.curvature(self.s0))
        if vx > V_MOVING:
            A, B, D, E = self._model(vx, h)
            self.x = A @ self.x + B * delta + D * c
            if self.lateral_force:
                self.x = self.x + E * self.lateral_force
        self.s = self.s0 + vx * (self.dt if ends else to)
        self._delta = float(delta)
        if ends:
            self.k, self.phase, self.s0 = self.k + 1, 0.0, self.s
        else:
            self.phase = to

    def outputs(self) -> PlantOutputs:
        # vx and c held from the sample instant k*dt (at it, s0 == s)
        t = self.k * self.dt
        vx = self.speed.at(t, self.s0)
        c = float(self.road.curvature(self.s0))
        t += self.phase
        e_y, de_y, e_phi, de_phi = (float(v) for v in self.x)
        a_y = 0.0
        if vx > V_MOVING:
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
        return {"k": self.k, "x": self.x.tolist(), "s": self.s, "delta": self._delta,
                "phase": self.phase, "s0": self.s0}

    def set_state(self, st: dict) -> None:
        self.k, self.s, self._delta = int(st["k"]), float(st["s"]), float(st["delta"])
        self.phase, self.s0 = float(st.get("phase", 0.0)), float(st.get("s0", self.s))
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

    has_global_pose = True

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
        self.phase = 0.0        # time since the sample instant k*dt
        self.z = np.array([X - self.ey0 * math.sin(th), Y + self.ey0 * math.cos(th),
                           th + self.ephi0, 0.0, vx * float(self.road.curvature(0.0))])
        self.s = 0.0
        self._delta = 0.0
        self._update_projection()
        self.s0 = self.s        # s at the sample instant k*dt (for vx)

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
        return self._rk4_steps(z, delta, vx, n, self.dt / n)

    def _rk4_span(self, z: list[float], delta: float, vx: float, length: float) -> list[float]:
        """RK4 over ``length`` <= dt in equal sub-steps no longer than a whole dt's (the
        C core's rk4_span)."""
        n = self.substeps(vx)
        k = min(n, max(1, math.ceil(length * n / self.dt - 1e-9)))
        return self._rk4_steps(z, delta, vx, k, length / k)

    def _rk4_steps(self, z: list[float], delta: float, vx: float, n: int, h: float
                   ) -> list[float]:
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
        self._span(delta, self.dt, None, True)

    def advance(self, delta: float, to: float, length: float) -> None:
        self._span(delta, to, length, self._check_part(to, length))

    def _span(self, delta: float, to: float, length: float | None, ends: bool) -> None:
        """Integrate from :attr:`phase` to ``to``; ``length`` None: the whole interval."""
        t = self.k * self.dt
        vx = self.speed.at(t, self.s0)
        span = self.dt if length is None else length
        if vx > 0.5:
            if self.integrator == "dop853":
                sol = solve_ivp(self._rhs, (0.0, span), self.z, method="DOP853", rtol=1e-9,
                                atol=1e-10, args=(float(delta), vx))
                self.z = sol.y[:, -1].copy()
            elif length is None:
                self.z = np.array(self._rk4([float(v) for v in self.z], float(delta), vx))
            else:
                self.z = np.array(self._rk4_span([float(v) for v in self.z], float(delta), vx,
                                                 span))
        elif vx > 0:        # creeping: kinematic, no tyre slip model (singular at 0)
            X, Y, psi, vy, r = self.z
            self.z = np.array([X + vx * span * math.cos(psi), Y + vx * span * math.sin(psi),
                               psi, 0.0, 0.0])
        else:
            self.z[3:] = 0.0
        self._delta = float(delta)
        if ends:
            self.k, self.phase = self.k + 1, 0.0
        else:
            self.phase = to
        self._update_projection()
        if ends:
            self.s0 = self.s

    def outputs(self) -> PlantOutputs:
        # vx held from the sample instant k*dt (at it, s0 == s)
        t = self.k * self.dt
        vx = self.speed.at(t, self.s0)
        t += self.phase
        X, Y, psi, vy, r = (float(v) for v in self.z)
        a_y = 0.0
        if vx > 0.5:
            a_y = float(self._rhs(t, self.z, self._delta, vx)[3]) + vx * r
        return PlantOutputs(t=t, s=self.s, e_y=self._e_y, e_phi=self._e_phi, vx=vx, vy=vy,
                            yaw_rate=r, X=X, Y=Y, psi=psi,
                            curvature=float(self.road.curvature(self.s)), a_y=a_y)

    def get_state(self) -> dict:
        return {"k": self.k, "z": self.z.tolist(), "s": self.s, "delta": self._delta,
                "phase": self.phase, "s0": self.s0}

    def set_state(self, st: dict) -> None:
        self.k, self.s, self._delta = int(st["k"]), float(st["s"]), float(st["delta"])
        self.phase = float(st.get("phase", 0.0))
        self.z = np.array(st["z"], dtype=float)
        self._update_projection()
        self.s0 = float(st.get("s0", self.s))


