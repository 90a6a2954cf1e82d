r"""The lane-keeping controller: one :meth:`LaneKeepingController.step` per sample.

Pipeline of a step (DESIGN.md, "Data flow"):

1. **Checks** — non-finite inputs are rejected group by group (status 4).
2. **Lane fusion** — markers to a reference path (Eq. 1-5, :mod:`lanekeep.control.lane`).
3. **State estimate** — :math:`e_y = -\hat e_y`, :math:`e_\varphi = -\hat e_\varphi`,
   :math:`\dot e_y = v_y + v_x e_\varphi`, :math:`\dot e_\varphi = r - v_x c_R`
   (the kinematics behind Eq. 6). With no usable marker the offsets are
   dead-reckoned from the same rates (status 2).
4. **Law** — preview :math:`\delta^* = -K_b x + \sum_j K_{f,j} c_R(k+j)` (Eq. 20,
   curvature samples) or :math:`-K_b x + K_c c_R + K_{cd}\dot c_R` (Eq. 22, camera
   polynomial); with preview off the PD law :math:`-K_b x` (Eq. 24). Gains come
   from a speed-scheduled :class:`~lanekeep.control.preview.GainTable`.
5. **Safeguard** — by default :class:`~lanekeep.control.barrier.SafetyBarrier`'s closed
   form supervises :math:`\delta^*` (Eq. 33-35); with ``Setup.safeguard_mode`` "robust"
   the robust safeguard (R1-R6 of :mod:`lanekeep.control.robust_barrier`).

The law (4) and the safeguard (5) are objects given to the controller
(:mod:`lanekeep.control.stages`): the baselines and new safeguards plug in there.
6. **Limits** — saturation at ``delta_max``, then a rate limit ``delta_rate_max``.

Degraded modes (all logged through :attr:`Command.messages`):

* status 1 — one marker side: Eq. (4) with the remembered lane width.
* status 2 — no usable marker: dead reckoning for ``lost_timeout`` s; after that
  the feedback is dropped and only the curvature feedforward (if the preview
  samples are valid) remains, so the host must hand over.
* status 3 — ``vx < v_min``: the model is singular at standstill; the last
  command is held and the barrier is off.
* status 4 — an input was rejected (NaN/inf, or speed above the gain table):
  speed/yaw-rate/v_y rejected → last command held; markers rejected → that side
  is treated as lost; preview samples rejected → feedforward falls back to the
  camera polynomial.

``status`` is the highest code that applies.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, replace
from typing import NamedTuple

import numpy as np

from lanekeep.control.barrier import SafetyBarrier
from lanekeep.control.lane import FusionParams, LaneFusion, LanePath, MarkerObservation
from lanekeep.control.measurement_safeguard import MeasurementBounds, MeasurementSafeguard
from lanekeep.control.modes import PreviewSource, SafeguardMode, Status
from lanekeep.control.preview import (
    DEFAULT_DT,
    DEFAULT_N,
    DEFAULT_Q,
    DEFAULT_R,
    GainTable,
    cached_gain_table,
)
from lanekeep.control.ranges import bound, check_ranges, ranged
from lanekeep.control.robust_bounds import RobustBounds
from lanekeep.control.robust_safeguard import RobustSafeguard
from lanekeep.control.stages import ClosedFormBarrier, NominalLaw, PaperLaw, Safeguard, StepContext
from lanekeep.control.tracking_design import cached_tracking_table
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError, check_int, check_range

STATUS_OK, STATUS_ONE_SIDE, STATUS_LANE_LOST, STATUS_LOW_SPEED, STATUS_REJECTED = Status
PREVIEW_CAMERA, PREVIEW_SAMPLES = PreviewSource
#: The names of the entries of ``Tuning.q`` (the FMU's variables, the messages).
Q_NAMES = ("q_ey", "q_dey", "q_ephi", "q_dephi")


@dataclass(frozen=True)
class Tuning:
    """Tunable parameters (may change between steps).

    Each range is written in the field (:func:`~lanekeep.control.ranges.ranged`) and checked
    by :meth:`validate`; the FMU declares the same.

    Attributes
    ----------
    q : tuple of 4 floats
        Diagonal of Q for (e_y, de_y, e_phi, de_phi).
    R : float
        Steering weight.
    N : int
        Preview steps, 0 ... N_max.
    e_ym, e_phim, gamma, epsilon : float
        Barrier parameters (see :class:`~lanekeep.control.barrier.SafetyBarrier`).
    preview_enabled : bool
        False gives the PD baseline of Eq. (24).
    barrier_enabled : bool
    preview_source : int
        0: camera polynomial (Eq. 22); 1: curvature samples (Eq. 20).
    tracking : bool
        False: the paper's design (cost Eq. 9 on absolute delta); True: the tracking design
        of :mod:`lanekeep.control.tracking_design` (cost measured from the steady arc of
        the previewed curvature, (T1)-(T5)). Changing it redesigns the gains, as q, R, N.
    """

    q: tuple[float, float, float, float] = ranged(DEFAULT_Q, 0.0, 1e6, names=Q_NAMES)
    R: float = ranged(DEFAULT_R, 1e-6, 1e8)
    N: int = DEFAULT_N
    e_ym: float = ranged(0.3, 0.01, 5.0)
    e_phim: float = ranged(math.radians(15.0), 0.001, 1.5)
    gamma: float = ranged(4.0, 0.001, 100.0)
    epsilon: float = ranged(0.0, 0.0, 0.99)
    preview_enabled: bool = True
    barrier_enabled: bool = True
    preview_source: int = ranged(PREVIEW_SAMPLES, 0, 1)
    tracking: bool = False

    def validate(self, N_max: int) -> Tuning:
        """Return self, or raise ParameterError naming the offending parameter.

        The fields' ranges (:func:`~lanekeep.control.ranges.check_ranges`), then ``N``
        against ``N_max`` and the type of ``tracking``.
        """
        if len(self.q) != 4:
            raise ParameterError(f"q must hold 4 weights, got {len(self.q)}")
        check_ranges(self)
        check_int("N", self.N, 0, N_max)
        if self.tracking not in (False, True):
            raise ParameterError(f"tracking must be a bool, got {self.tracking!r}")
        return self


@dataclass(frozen=True)
class Setup:
    """Fixed parameters (set before initialisation).

    Each range is written in the field (:func:`~lanekeep.control.ranges.ranged`, the
    nested dataclasses' too) and checked at construction, then ``v_min < v_max`` and
    ``v_step <= v_max - v_min``; the FMU declares the same.

    Attributes
    ----------
    vehicle : VehicleParams
    dt : float
        Controller sample time, s.
    fusion : FusionParams
        Camera position, lane offset and width, marker acceptance.
    delta_max : float
        Front-wheel angle limit, rad.
    delta_rate_max : float
        Front-wheel rate limit, rad/s.
    v_min, v_max : float
        Speed range of the gain table, m/s; below ``v_min`` the controller holds.
    v_step : float
        Spacing of the gain table's speed grid, m/s.
    N_max : int
        Longest preview window (size of the ``c_preview`` input minus one).
    lost_timeout : float
        Seconds of dead reckoning after the markers are lost.
    sensor_latency : float
        Known age of the camera's markers, s (0: none). The estimator carries the
        measured offset and heading forward over the last round(latency / dt) samples
        with the current-time rates, so the law and the barrier act on the present state.
    safeguard_mode : SafeguardMode
        Stage 5's safeguard when the controller is given none (:func:`safeguard_for`):
        ``PAPER`` (0, Eq. 33-35), ``ROBUST`` (1, R1-R6 of
        :mod:`lanekeep.control.robust_barrier`, its prediction rows computed over the speed
        range at construction) or ``MEASUREMENT`` (2, M1-M5 of
        :mod:`lanekeep.control.measurement_safeguard` on the same rows). A name ("paper",
        "robust", "measurement") or the number is accepted and stored as the member.
    robust : RobustBounds
        The robust safeguard's declared bounds (used in robust and measurement mode).
    measurement : MeasurementBounds
        The camera's declared noise model and the latency test of the measurement-robust
        safeguard (``MEASUREMENT``, 2: (M1)-(M5) of
        :mod:`lanekeep.control.measurement_safeguard`).
    """

    vehicle: VehicleParams = VehicleParams()
    dt: float = ranged(DEFAULT_DT, 0.001, 1.0)
    fusion: FusionParams = FusionParams()
    delta_max: float = ranged(0.5, 0.001, 1.5)
    delta_rate_max: float = ranged(0.5, 0.001, 100.0)
    v_min: float = ranged(2.0, 0.1, 100.0)
    v_max: float = ranged(45.0, 1.0, 100.0)
    v_step: float = ranged(0.5, 0.01, None)
    N_max: int = ranged(100, 0, 1000)
    lost_timeout: float = ranged(2.0, 0.0, 60.0)
    sensor_latency: float = ranged(0.0, 0.0, 1.0)
    safeguard_mode: SafeguardMode = SafeguardMode.PAPER
    robust: RobustBounds = RobustBounds()
    measurement: MeasurementBounds = MeasurementBounds()

    def __post_init__(self) -> None:
        check_ranges(self)
        # between fields (the C core's lk_setup_check, by hand too)
        check_range("v_max", self.v_max, self.v_min, bound(Setup, "v_max").high, low_open=True)
        check_range("v_step", self.v_step, bound(Setup, "v_step").low, self.v_max - self.v_min)
        object.__setattr__(self, "safeguard_mode", SafeguardMode.of(self.safeguard_mode))
        if not isinstance(self.robust, RobustBounds):
            raise ParameterError(f"robust must be a RobustBounds, got {self.robust!r}")
        if not isinstance(self.measurement, MeasurementBounds):
            raise ParameterError(f"measurement must be a MeasurementBounds, got "
                                 f"{self.measurement!r}")

    @property
    def latency_steps(self) -> int:
        return int(round(self.sensor_latency / self.dt))

    def speed_grid(self) -> np.ndarray:
        n = int(math.ceil((self.v_max - self.v_min) / self.v_step - 1e-9))
        return np.linspace(self.v_min, self.v_min + n * self.v_step, n + 1)


def safeguard_for(setup: Setup) -> Safeguard:
    """Stage 5's safeguard of ``setup.safeguard_mode``: the one way a mode is chosen."""
    mode = setup.safeguard_mode
    if mode == SafeguardMode.ROBUST:
        return RobustSafeguard(setup, setup.robust)
    if mode == SafeguardMode.MEASUREMENT:
        return MeasurementSafeguard(setup)
    return ClosedFormBarrier()


class Measurement(NamedTuple):
    """Inputs of one step (immutable).

    Attributes
    ----------
    left, right : MarkerObservation or None
        Camera markers (None: not reported).
    c_preview : ndarray or None
        Curvature samples c_R(k), ..., c_R(k+N) (or longer), 1/m.
    vx : float
        Longitudinal speed, m/s.
    yaw_rate : float
        rad/s.
    vy : float
        Lateral velocity of the c.g. in the body frame, m/s.
    """

    left: MarkerObservation | None
    right: MarkerObservation | None
    c_preview: np.ndarray | None
    vx: float
    yaw_rate: float
    vy: float = 0.0


class Command(NamedTuple):
    """Output of one step with its parts (all angles front-wheel, rad); immutable.

    ``x`` is the state estimate :math:`(e_y, \\dot e_y, e_\\varphi, \\dot e_\\varphi)`
    as 4 floats (m, m/s, rad, rad/s).
    """

    delta: float
    delta_star: float
    delta_feedback: float
    delta_feedforward: float
    delta_bar: float
    h: float
    barrier_active: bool
    saturated: bool
    status: int
    x: tuple[float, float, float, float]
    messages: tuple[str, ...] = ()


class LaneKeepingController:
    """Safeguard-protected preview lane-keeping controller.

    Parameters
    ----------
    setup : Setup
        Fixed parameters.
    tuning : Tuning
        Initial tunable parameters; validated, gains designed at construction.
    law : NominalLaw, optional
        Stage 4 of the step (default :class:`~lanekeep.control.stages.PaperLaw`: preview
        Eq. 20/22, or PD Eq. 24 with ``preview_enabled`` false).
    safeguard : Safeguard, optional
        Stage 5, used while ``barrier_enabled`` (default by ``setup.safeguard_mode``:
        :class:`~lanekeep.control.stages.ClosedFormBarrier`, Eq. 34-35, or
        :class:`~lanekeep.control.robust_safeguard.RobustSafeguard` with ``setup.robust``).

    Raises
    ------
    ParameterError, DesignError
        If the tuning is out of range or gives no stabilising design.
    """

    def __init__(self, setup: Setup = Setup(), tuning: Tuning = Tuning(),
                 law: NominalLaw | None = None, safeguard: Safeguard | None = None) -> None:
        self.setup = setup
        self.law: NominalLaw = PaperLaw() if law is None else law
        if safeguard is None:
            safeguard = safeguard_for(setup)
        self.safeguard: Safeguard = safeguard
        # a safeguard that bounds the dead-reckoned estimate's error keeps supervising
        # after lost_timeout (the measurement-robust one, M4)
        self._supervises_lost = bool(getattr(safeguard, "supervises_lost", False))
        self._speeds = tuple(setup.speed_grid().tolist())
        self.tuning = tuning
        self._table = self._gain_table(tuning.validate(setup.N_max))
        self._barrier = SafetyBarrier(tuning.gamma, tuning.e_ym, tuning.e_phim, tuning.epsilon)
        self.reset()

    # ------------------------------------------------------------------ tuning
    def _gain_table(self, tuning: Tuning) -> GainTable:
        s = self.setup
        table = cached_tracking_table if tuning.tracking else cached_gain_table
        return table(s.vehicle, tuple(float(q) for q in tuning.q), float(tuning.R),
                     int(tuning.N), float(s.dt), self._speeds)

    def retune(self, tuning: Tuning) -> None:
        """Switch to new tunable parameters; gains are redesigned before the next step.

        On error nothing changes: the controller keeps its last valid tuning.
        """
        tuning.validate(self.setup.N_max)
        table = self._gain_table(tuning)
        barrier = SafetyBarrier(tuning.gamma, tuning.e_ym, tuning.e_phim, tuning.epsilon)
        self.tuning, self._table, self._barrier = tuning, table, barrier

    def update(self, **changes) -> None:
        """:meth:`retune` with some fields of the current tuning replaced."""
        self.retune(replace(self.tuning, **changes))

    @property
    def gain_table(self) -> GainTable:
        return self._table

    @property
    def safeguard_mode(self) -> str:
        """The safeguard's name: ``"paper"`` (Eq. 34-35), ``"robust"``, ``"qp"``, ..."""
        return str(getattr(self.safeguard, "safeguard_mode", type(self.safeguard).__name__))

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget all memory (estimator, rate limiter, lane width, timers)."""
        self._fusion = LaneFusion(self.setup.fusion)
        self._delta_prev = 0.0
        self._x = (0.0, 0.0, 0.0, 0.0)            # last state estimate, as floats
        self._c_last = 0.0
        self._lost_time = 0.0
        self._lag = self.setup.latency_steps
        self._kb_of: np.ndarray | None = None             # the array K_b ...
        self._kb = (0.0, 0.0, 0.0, 0.0)                   # ... and it as floats
        self._rates: deque = deque(maxlen=self._lag or None)
        self.law.reset()
        self.safeguard.reset()

    def get_state(self) -> dict:
        """All internal memory as plain values (for FMU get/serialise state)."""
        return {"tuning": asdict(self.tuning), "delta_prev": self._delta_prev,
                "x": list(self._x), "c_last": self._c_last, "lost_time": self._lost_time,
                "width": self._fusion.width,
                "rates": [list(r) for r in self._rates],
                **({"safeguard": self.safeguard.get_state()}      # a safeguard with memory
                   if hasattr(self.safeguard, "get_state") else {})}

    def set_state(self, state: dict) -> None:
        """Restore what :meth:`get_state` returned (the gain table is redesigned or reused)."""
        t = dict(state["tuning"])
        t["q"] = tuple(t["q"])
        self.retune(Tuning(**t))
        self._delta_prev = float(state["delta_prev"])
        e_y, de_y, e_phi, de_phi = (float(v) for v in state["x"])
        self._x = (e_y, de_y, e_phi, de_phi)
        self._c_last = float(state["c_last"])
        self._lost_time = float(state["lost_time"])
        self._fusion.width = float(state["width"])
        self._rates.clear()
        self._rates.extend(tuple(r) for r in state.get("rates", []))
        if hasattr(self.safeguard, "set_state"):
            self.safeguard.set_state(state.get("safeguard", {}))

    def steering_wheel_angle(self, command: Command) -> float:
        """Steering-wheel angle kappa_s * delta, rad."""
        return self.setup.vehicle.steering_ratio * command.delta

    # ------------------------------------------------------------------ step
    def _hold(self, status: int, messages: list[str]) -> Command:
        d = self._delta_prev
        return Command(delta=d, delta_star=d, delta_feedback=0.0, delta_feedforward=0.0,
                       delta_bar=math.inf, h=self._barrier.h(self._x), barrier_active=False,
                       saturated=False, status=status, x=self._x,
                       messages=tuple(messages))

    @property
    def delta_prev(self) -> float:
        """The command of the previous step (what the rate limit starts from)."""
        return self._delta_prev

    def step(self, meas: Measurement) -> Command:
        """Compute the steering command for one sample: the pipeline of the module docstring.

        Parameters
        ----------
        meas : Measurement

        Returns
        -------
        Command
            ``delta`` is always finite and within ``delta_max``.
        """
        msgs: list[str] = []
        checked = self._check_inputs(meas, msgs)                      # 1. checks
        if isinstance(checked, Command):
            return checked
        status, left, right, samples, ff_samples, vx, r, vy, gains = checked
        width_prev = self._fusion.width
        path = self._fusion.fuse_finite(left, right)                   # 2. fusion, Eq. 1-5
        c_now = self._current_curvature(samples, path)
        x, status = self._estimate(path, c_now, vx, r, vy, status, msgs)   # 3. estimate
        s, tun = self.setup, self.tuning
        lost_long = path is None and self._lost_time > s.lost_timeout
        ctx = StepContext(x, vx, c_now, samples, ff_samples, path, lost_long, self._lost_time,
                          gains, self._delta_prev, s, tun, self._barrier, msgs, left, right,
                          self._fusion.width, width_prev)
        self.safeguard.observe(ctx)
        d_fb, d_ff = self.law(ctx)                                     # 4. law
        if lost_long:
            msgs.append("lane lost beyond lost_timeout: feedback off, feedforward only; "
                        "hand over")
        d_star = d_fb + d_ff
        if tun.barrier_enabled and (not lost_long or self._supervises_lost):  # 5. safeguard
            h, d_bar, active, d_sup = self.safeguard(d_star, ctx)
            if active:
                msgs.append(f"barrier intervened: h={h:.4f}, delta*={d_star:.5f} -> "
                            f"{d_sup:.5f} rad")
        else:
            h, d_bar, active, d_sup = self._barrier.h(x), math.inf, False, d_star
        d, saturated = self._limit(d_sup, msgs)                         # 6. limits
        return Command(d, d_star, d_fb, d_ff, d_bar, h, active, saturated, status, x,
                       tuple(msgs))

    # -- the stages of step(), in order ------------------------------------------------
    def _check_inputs(self, meas: Measurement, msgs: list[str]):
        """Stage 1: reject non-finite inputs group by group; the gains at ``vx``.

        Returns a held :class:`Command` (vehicle inputs rejected, or below ``v_min``), or
        ``(status, left, right, samples, ff_samples, vx, r, vy, gains)`` with rejected
        markers set to None and rejected samples to None.
        """
        s, tun = self.setup, self.tuning
        status = STATUS_OK
        left, right, c_preview, vx, r, vy = meas
        if not math.isfinite(vx + r + vy):      # NaN or inf in any of them
            msgs.append(f"rejected vehicle inputs vx={vx!r}, yaw_rate={r!r}, vy={vy!r}: "
                        "holding the last command")
            return self._hold(STATUS_REJECTED, msgs)
        vx, r, vy = float(vx), float(r), float(vy)
        if vx < s.v_min:
            return self._hold(STATUS_LOW_SPEED, [f"vx={vx:g} m/s below v_min={s.v_min:g} m/s: "
                                                 "holding the last command"])
        if vx > s.v_max:
            msgs.append(f"vx={vx:g} m/s above v_max={s.v_max:g} m/s of the gain table: "
                        f"using the design at {s.v_max:g} m/s")
            status = STATUS_REJECTED
        Kb, Kf, Kc, Kcd = self._table.at(vx if vx <= s.v_max else s.v_max)
        if Kb is not self._kb_of:               # the table returns the same arrays at one vx
            self._kb_of, self._kb = Kb, tuple(Kb.tolist())

        # MarkerObservation.is_finite, inlined (the hot path of every step)
        if left is not None and not math.isfinite(sum(left)):
            msgs.append(f"rejected non-finite left marker {left}: side treated as lost")
            status, left = STATUS_REJECTED, None
        if right is not None and not math.isfinite(sum(right)):
            msgs.append(f"rejected non-finite right marker {right}: side treated as lost")
            status, right = STATUS_REJECTED, None

        samples: np.ndarray | None = None
        ff_samples: float | None = None
        if c_preview is not None:
            cp = np.asarray(c_preview, dtype=float)
            need = tun.N + 1
            if cp.size < need:
                msgs.append(f"c_preview holds {cp.size} samples, N+1={need} needed: ignored")
                status = STATUS_REJECTED
            else:
                samples = cp[:need]
                # Eq. (20)'s sum, also the check: with K_f finite it is finite exactly when
                # every sample is (a NaN or an inf propagates, even through a zero gain);
                # an overflow of absurd magnitudes is rejected alike
                ff_samples = float(Kf.dot(samples))     # .dot: the same sum as @, faster
                if not math.isfinite(ff_samples):
                    msgs.append("rejected non-finite c_preview samples: feedforward from the "
                                "camera")
                    status = STATUS_REJECTED
                    samples = ff_samples = None
        return status, left, right, samples, ff_samples, vx, r, vy, (self._kb, Kf, Kc, Kcd)

    def _current_curvature(self, samples: np.ndarray | None, path: LanePath | None) -> float:
        """The curvature the kinematics and the barrier use: the samples' first (Eq. 20
        source) or the camera's, whichever is valid, else the last one."""
        if self.tuning.preview_source == PREVIEW_SAMPLES and samples is not None:
            c_now = float(samples[0])
        elif path is not None:
            c_now = path.c
        elif samples is not None:
            c_now = float(samples[0])
        else:
            c_now = self._c_last
        self._c_last = c_now
        return c_now

    def _estimate(self, path: LanePath | None, c_now: float, vx: float, r: float, vy: float,
                  status: int, msgs: list[str]) -> tuple[tuple[float, float, float, float], int]:
        """Stage 3: the state estimate (kinematics behind Eq. 6; latency carried forward;
        dead reckoning without markers) and the status it implies."""
        s = self.setup
        x_prev = self._x
        if path is not None:
            e_y, e_phi = -path.ey, -path.ephi
            if self._lag:                       # the markers are latency_steps old
                for vy_j, vx_j, dphi_j in self._rates:
                    e_y += s.dt * (vy_j + vx_j * e_phi)
                    e_phi += s.dt * dphi_j
            self._lost_time = 0.0
            if path.sides == 1:
                status = max(status, STATUS_ONE_SIDE)
                msgs.append("one marker side usable: reference from Eq. (4)")
        else:
            status = max(status, STATUS_LANE_LOST)
            dt = s.dt
            e_phi = x_prev[2] + dt * x_prev[3]       # dead reckoning from the last rates
            e_y = x_prev[0] + dt * x_prev[1]
            self._lost_time += dt
            msgs.append(f"no usable lane marker for {self._lost_time:.2f} s: dead reckoning")
        de_y = vy + vx * e_phi
        de_phi = r - vx * c_now
        x = self._x = (e_y, de_y, e_phi, de_phi)
        if self._lag:
            self._rates.append((vy, vx, de_phi))
        return x, status

    def _limit(self, d_sup: float, msgs: list[str]) -> tuple[float, bool]:
        """Stage 6: saturation at ``delta_max``, then the rate limit; (command, limited)."""
        s = self.setup
        d_max, step_max, d_prev = s.delta_max, s.delta_rate_max * s.dt, self._delta_prev
        d_cmd = d_max if d_sup > d_max else (-d_max if d_sup < -d_max else d_sup)
        move = d_cmd - d_prev
        if move > step_max:
            d = d_prev + step_max
        elif move < -step_max:
            d = d_prev - step_max
        else:               # within the rate limit: the command itself, not d_prev + move,
            d = d_cmd       # which may differ from it in the last bit (a false "limited")
        saturated = d != d_sup
        if saturated:
            msgs.append(f"steering limited: requested {d_sup:.5f} rad, commanded {d:.5f} rad")
        self._delta_prev = d
        return d, saturated
