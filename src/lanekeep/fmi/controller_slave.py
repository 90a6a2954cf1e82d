"""FMI binding of :class:`~lanekeep.control.controller.LaneKeepingController` (no maths here).

A sampled system (issue 20): ``fmi2DoStep(t, h)`` takes the controller's samples at the
instants t0 + k*dt in [t, t + h) from the inputs set at t (none when the step lies between
two instants, several when it spans them) and publishes the last command, which holds
until the next sample; with h = dt that is one sample at t_k, which the master applies
over [t_k, t_k + dt]. See ``fmu_src/LaneKeepingController/readme.md``.
"""

from __future__ import annotations

import numpy as np
from pythonfmu.enums import Fmi2Status

from lanekeep.control.controller import (
    STATUS_OK,
    Command,
    LaneKeepingController,
    Measurement,
    Setup,
    Status,
    Tuning,
)
from lanekeep.control.lane import MarkerObservation
from lanekeep.control.modes import SafeguardMode
from lanekeep.errors import BuildError, ParameterError
from lanekeep.fmi.slave import SpecSlave
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, N_MAX, from_values, values_of

BOUND_REPORT = 10.0      # |delta_bar| reported at most; "no effective bound"


#: The native flavor's fixed memory for the robust safeguard (lk_robust.h): prediction
#: steps, latency hypotheses and doubles of prediction rows. The pythonfmu flavor refuses
#: the same setups, so both flavors of the one variable table accept the same values.
ROBUST_H_MAX, ROBUST_LAT_MAX, ROBUST_ROWS_MAX = 128, 64, 1 << 20


def robust_caps_check(setup: Setup) -> None:
    """Refuse a robust-mode ``setup`` beyond the native flavor's caps, with its message
    (lk_robust_size_check in lk_robust.c).

    Raises
    ------
    ParameterError
        ``robust_horizon / dt`` above :data:`ROBUST_H_MAX` steps, ``robust_latency / dt``
        above :data:`ROBUST_LAT_MAX`, or prediction rows over the speed grid
        (:meth:`lanekeep.control.robust_barrier.RobustBarrier.prepare`, 3 spare speeds)
        above :data:`ROBUST_ROWS_MAX` doubles.
    """
    b, dt = setup.robust, setup.dt
    H, n_lat = b.horizon_steps(dt), b.latency_steps(dt)
    if H > ROBUST_H_MAX:
        raise ParameterError(f"robust safeguard: robust_horizon / dt gives {H} prediction "
                             f"steps; this build holds at most {ROBUST_H_MAX} (LK_ROBUST_H_MAX)")
    if n_lat > ROBUST_LAT_MAX:
        raise ParameterError(f"robust safeguard: robust_latency / dt gives {n_lat} latency "
                             f"hypotheses; this build holds at most {ROBUST_LAT_MAX} "
                             "(LK_ROBUST_LAT_MAX)")
    n_models = len(b.models(setup.vehicle))
    n_grid = len(b.grid_indices(setup.v_min, setup.v_max))
    need = (n_grid + 3) * n_models * (2 * H * (4 + H) + 4 * H)
    if need > ROBUST_ROWS_MAX:
        raise ParameterError(f"robust safeguard: the prediction rows need {need} doubles "
                             f"({n_grid} grid speeds + 3 spare, {n_models} models, {H} steps); "
                             f"this build holds at most {ROBUST_ROWS_MAX} (LK_ROBUST_ROWS_MAX): "
                             "shorten robust_horizon or narrow v_min..v_max")


class ControllerSlave(SpecSlave):
    """The lane-keeping controller as an FMI 2.0 co-simulation slave."""

    VARIABLES = CONTROLLER_VARIABLES
    description = ("Safeguard-protected preview LQR lane-keeping controller: preview LQR "
                   "(Eq. 20/22) or PD (Eq. 24), supervised by a control barrier (Eq. 35)")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        # built at initialisation (build_model); no FMI call reaches the model before
        self.ctrl: LaneKeepingController = None  # type: ignore[assignment]
        self._last_status: int = STATUS_OK
        self._last_active = False
        sl = self.slot
        # the scalar inputs in the order of a Measurement: left marker, right, vx, r, vy
        self._scalars = np.array([sl[f"{side}_{k}"] for side in ("left", "right")
                                  for k in MarkerObservation._fields]
                                 + [sl["vx"], sl["yaw_rate"], sl["vy"]])
        self._preview = slice(sl["c_preview[0]"], sl["c_preview[0]"] + N_MAX + 1)
        if [sl[f"c_preview[{j}]"] for j in range(N_MAX + 1)] != list(range(
                self._preview.start, self._preview.stop)):
            raise BuildError("c_preview[0..N_max] must be consecutive Real inputs")

    # -------------------------------------------------------------- mapping
    def tuning(self) -> Tuning:
        """The tunable variables as a :class:`Tuning` (mapping: the variables' fields)."""
        return from_values(self.VARIABLES, self.values, "tuning", Tuning())

    def setup(self) -> Setup:
        """The fixed variables as a :class:`Setup`; ``N_max`` is the build-time constant."""
        return from_values(self.VARIABLES, self.values, "setup", Setup(), N_max=N_MAX)

    def measurement(self) -> Measurement:
        """The inputs as a :class:`Measurement`. Its ``c_preview`` is a view of the input
        buffer, which the master overwrites after the step: valid for this step only."""
        u = self.inputs[self._scalars].tolist()
        return Measurement(MarkerObservation._make(u[0:6]), MarkerObservation._make(u[6:12]),
                           self.inputs[self._preview], u[12], u[13], u[14])

    def publish(self, cmd: Command) -> None:
        v = self.values
        d, d_bar = cmd.delta, cmd.delta_bar
        v["delta"] = d
        v["steering_wheel_angle"] = self._ratio * d          # = ctrl.steering_wheel_angle
        v["delta_star"] = cmd.delta_star
        v["delta_feedback"] = cmd.delta_feedback
        v["delta_feedforward"] = cmd.delta_feedforward
        v["delta_bar"] = (BOUND_REPORT if d_bar > BOUND_REPORT else
                          -BOUND_REPORT if d_bar < -BOUND_REPORT else d_bar)
        v["h"] = cmd.h
        v["barrier_active"] = cmd.barrier_active
        v["saturated"] = cmd.saturated
        v["status"] = cmd.status
        v["e_y"], v["de_y"], v["e_phi"], v["de_phi"] = cmd.x

    # -------------------------------------------------------------- hooks
    def build_model(self) -> None:
        setup = self.setup()
        if setup.safeguard_mode != SafeguardMode.PAPER:   # robust and measurement: the rows
            robust_caps_check(setup)             # the same setups as the native flavor
        self.ctrl = LaneKeepingController(setup, self.tuning())
        self._ratio = self.ctrl.setup.vehicle.steering_ratio
        self._last_status, self._last_active = int(STATUS_OK), False
        v = self.values
        for name in ("delta", "steering_wheel_angle", "delta_star", "delta_feedback",
                     "delta_feedforward", "e_y", "de_y", "e_phi", "de_phi"):
            v[name] = 0.0
        v["delta_bar"], v["h"], v["status"] = BOUND_REPORT, 1.0, STATUS_OK
        v["barrier_active"] = v["saturated"] = False

    def apply_tuning(self) -> None:
        new = self.tuning()
        try:
            self.ctrl.retune(new)
        except ValueError as exc:
            self.values.update(values_of(self.VARIABLES, {"tuning": self.ctrl.tuning}))
            self.refuse(f"new tuning refused ({exc}); running on the last valid tuning",
                        Fmi2Status.warning)
            return
        self.note(f"gains redesigned: Q = diag{tuple(new.q)}, R = {new.R:g}, N = {new.N}, "
                  f"preview {'on' if new.preview_enabled else 'off'}, barrier "
                  f"{'on' if new.barrier_enabled else 'off'}")

    def model_step(self, n: int) -> None:
        meas, step = self.measurement(), self.ctrl.step
        cmd = step(meas)
        for _ in range(n - 1):
            cmd = step(meas)
        self.publish(cmd)
        if cmd.status != self._last_status or (cmd.barrier_active and not self._last_active):
            text = "; ".join(cmd.messages) or "normal operation"
            status = Fmi2Status.ok if cmd.status == STATUS_OK else Fmi2Status.warning
            self.note(f"t = {self.t0 + (self.k + n) * self.model_dt():.3f} s: status "
                      f"{cmd.status} ({Status(cmd.status).text}): {text}", status)
        self._last_status, self._last_active = cmd.status, cmd.barrier_active

    def model_state(self) -> dict:
        return {"ctrl": self.ctrl.get_state(), "last_status": self._last_status,
                "last_active": self._last_active}

    def restore_model_state(self, state: dict) -> None:
        self.ctrl.set_state(state["ctrl"])
        self._last_status = int(state["last_status"])
        self._last_active = bool(state["last_active"])
