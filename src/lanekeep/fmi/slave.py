"""A pythonfmu ``Fmi2Slave`` driven by a :mod:`lanekeep.fmi.variables` table.

What it adds to pythonfmu, in the manner of the Modelica Reference-FMUs:

* every write is checked: a fixed parameter after initialisation, a constant or
  an output, a value out of [min, max], a non-finite parameter, a wrong type —
  each is **refused**, the previous value kept, and the reason logged; the flag
  ``last_set_refused`` (value reference 0) tells the native loader to return
  ``fmi2Discard`` for that call (pythonfmu itself ignores a setter's result and
  turns an exception into ``fmi2Fatal``, so nothing here raises);
* Real inputs live in one buffer shared with the native loader
  (:mod:`lanekeep.fmi.shared`), which writes them without entering Python;
  subclasses read them with :meth:`input` or from ``self.inputs`` at the
  indices ``self.slot[name]``;
* tunable parameters are applied at the next ``fmi2DoStep`` (:meth:`apply_tuning`);
* no exception reaches pythonfmu (which would return ``fmi2Fatal`` and then free
  the instance twice): a failure is logged and the step refused with ``fmi2Discard``;
* communication steps are counted: ``t = t0 + k*dt + phase``; a step of any length is cut
  at the sample instants it crosses (:meth:`SpecSlave.model_step` for a whole sample
  interval, :meth:`SpecSlave.model_advance` for a part of one), as the native framework;
* ``fmi2GetFMUstate``/``fmi2SerializeFMUstate`` cover all internal state through
  :meth:`model_state` / :meth:`restore_model_state`, as JSON.

Subclasses define ``VARIABLES``, ``model_dt()``, ``build_model()``,
``model_step(n)`` and the state hooks.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

from lanekeep import __version__
from lanekeep.control.vehicle import VehicleParams
from lanekeep.fmi import _pythonfmu_compat as compat
from lanekeep.fmi.shared import SharedBlock
from lanekeep.fmi.variables import VarSpec, from_values

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_DEFAULT = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}

LOG_CATEGORIES = {
    "logStatusWarning": "Messages with fmi2Warning status.",
    "logStatusDiscard": "Messages with fmi2Discard status (refused writes and steps).",
    "logStatusError": "Messages with fmi2Error status.",
    "logStatusFatal": "Messages with fmi2Fatal status.",
    "logAll": "All messages, including status changes of the model.",
}


MAX_STRING_BYTES = 255     # a file name of the resources; longer is refused
MAX_SUBSTEPS = 100_000     # model samples in one fmi2DoStep (4000 s at 0.04 s): bounded time


def resource_file_problem(resources: str | None, value: str) -> tuple[str | None, Path | None]:
    """(why ``value`` is not a file inside ``resources``, None) or (None, its path)."""
    import os
    import stat

    if len(value.encode("utf-8", "surrogatepass")) > MAX_STRING_BYTES:
        return f"longer than {MAX_STRING_BYTES} bytes", None
    if any(ord(ch) < 32 or 0xD800 <= ord(ch) < 0xE000 for ch in value) or "\\" in value:
        return "control characters, surrogates or backslashes in the path", None
    if value.startswith("/") or (len(value) > 1 and value[1] == ":"):
        return "an absolute path: only files inside the FMU's resources are read", None
    parts = value.split("/")
    if ".." in parts:
        return "a path may not contain '..'", None
    if not resources:
        return "the FMU has no resources folder", None
    root = Path(resources).resolve()
    cur = root
    for part in [p for p in parts if p not in ("", ".")]:
        cur = cur / part
        try:
            st = os.lstat(cur)
        except OSError:
            return "no such file in the FMU's resources", None
        if stat.S_ISLNK(st.st_mode):
            return "the path goes through a symbolic link", None
    if not stat.S_ISREG(os.lstat(cur).st_mode) or root not in cur.resolve().parents:
        return "not a regular file inside the FMU's resources", None
    return None, cur


#: two times closer than TIME_TOL * dt are the same instant (FW_TIME_TOL of the framework)
TIME_TOL = 1e-9


def step_pieces(phase: float, h: float, dt: float) -> tuple[int, float]:
    """(sample instants reached, offset of the end in the last interval) of a step ``h``
    from ``phase`` into a sample interval of ``dt``: an instant within ``TIME_TOL * dt`` of
    the end is reached (the end is that instant). As fmi2DoStep of fmi2_step.c."""
    tol = TIME_TOL * dt
    end = phase + h
    crossed = math.floor((end + tol) / dt)
    rest = end - crossed * dt if crossed > 0 else end
    if crossed > 0 and rest <= tol:
        rest = 0.0
    if rest >= dt - tol:                        # rounding at the boundary
        crossed, rest = crossed + 1, 0.0
    return crossed, rest


class SpecSlave(Fmi2Slave):
    """Base slave: variables from ``VARIABLES``, validated writes, counted steps."""

    VARIABLES: tuple[VarSpec, ...] = ()
    log_categories = LOG_CATEGORIES
    author = "the lanekeep developers"       # lanekeep.fmi.build.AUTHOR (build-only module)
    license = "MIT"
    version = __version__

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.specs = {s.name: s for s in self.VARIABLES}
        self.shared = SharedBlock(self.VARIABLES)
        self.inputs = self.shared.real          # the Real inputs (shared with the loader)
        self.slot = self.shared.slot
        self.values: dict[str, Any] = {
            s.name: (s.start if s.start is not None else _DEFAULT[s.type]) for s in self.VARIABLES
            if s.name not in self.slot and s.name != "last_set_refused"}
        self.mode = "instantiated"
        self.tuning_dirty = False
        self.config_error: str | None = None
        self.k = 0
        #: time since the sample instant t0 + k*dt, in [0, dt): the time is t0 + k*dt + phase
        self.phase = 0.0
        self.t0 = 0.0
        #: the inputs outside their range at the last step (first five indices, count)
        self._range_bad: tuple[int, ...] = ()
        for spec in self.VARIABLES:
            self._register(spec)
        self._input_lists: dict[tuple, list[int]] = {}
        import numpy as np
        order = sorted(self.slot, key=lambda name: self.slot[name])
        self._in_names = order
        self._in_lo = np.array([-math.inf if self.specs[n].min is None else self.specs[n].min
                                for n in order])
        self._in_hi = np.array([math.inf if self.specs[n].max is None else self.specs[n].max
                                for n in order])
        self.shared.attach(self.resources, type(self).__name__)

    # ------------------------------------------------------------ registration
    def _register(self, spec: VarSpec) -> None:
        cls = _TYPES[spec.type]
        getter: Callable[[], Any]
        if spec.name in self.slot:
            i = self.slot[spec.name]
            getter = (lambda: self.inputs[i])
        elif spec.name == "last_set_refused":
            getter = (lambda: min(self.shared.refused, 1))
        else:
            n = spec.name
            getter = (lambda: self.values[n])
        kw = dict(causality=Fmi2Causality[spec.causality],
                  variability=Fmi2Variability[spec.variability(self.continuous_outputs())],
                  description=spec.description, getter=getter,
                  setter=lambda v, s=spec: self._write(s, v))
        if spec.initial is not None:
            kw["initial"] = Fmi2Initial[spec.initial]
        self.register_variable(cls(spec.name, **kw))

    @classmethod
    def continuous_outputs(cls) -> bool:
        """Real outputs are continuous (plant) or discrete (sampled controller)."""
        return False

    # ------------------------------------------------------------ writes
    def refuse(self, reason: str, status: Fmi2Status = Fmi2Status.discard) -> None:
        """Log why a call was refused and raise the ``last_set_refused`` flag (2 in the shared
        block for ``status=fmi2Error``: the loader then returns fmi2Error, not fmi2Discard)."""
        self.shared.refused = 2 if status == Fmi2Status.error else 1
        cat = {Fmi2Status.discard: "logStatusDiscard",
               Fmi2Status.error: "logStatusError"}.get(status, "logStatusWarning")
        self._emit(reason, status, cat)

    def note(self, msg: str, status: Fmi2Status = Fmi2Status.ok) -> None:
        cat = "logStatusWarning" if status == Fmi2Status.warning else "logAll"
        self._emit(msg, status, cat)

    def _emit(self, msg: str, status: Fmi2Status, category: str) -> None:
        # pythonfmu hands the text to the host logger as its printf format (compat)
        self.log(compat.escape_log(f"[{self.instance_name}] {msg}"), status, category)

    def _write(self, spec: VarSpec, value: Any) -> None:
        name = spec.name
        if spec.kind in ("output", "local", "constant"):   # an illegal call in FMI 2.0: Error
            return self.refuse(f"{name} is {spec.causality}"
                               f"{' constant' if spec.kind == 'constant' else ''}: it cannot "
                               "be set", Fmi2Status.error)
        if spec.kind == "parameter" and self.mode == "step":
            return self.refuse(f"{name} is a fixed parameter: it can only be set before "
                               "fmi2ExitInitializationMode (now in step mode); kept "
                               f"{self.values[name]!r}")
        if spec.type == "Real":
            value = float(value)
            if spec.kind != "input":
                lo = -math.inf if spec.min is None else spec.min
                hi = math.inf if spec.max is None else spec.max
                if not (math.isfinite(value) and lo <= value <= hi):
                    return self.refuse(f"{name} = {value!r} refused: must be finite in "
                                       f"[{lo:g}, {hi:g}] {spec.unit or ''}; kept "
                                       f"{self.values[name]!r}".rstrip())
        elif spec.type == "Integer":
            value = int(value)
            if (spec.min is not None and value < spec.min) or (spec.max is not None
                                                               and value > spec.max):
                return self.refuse(f"{name} = {value} refused: must be an integer in "
                                   f"[{spec.min}, {spec.max}]; kept {self.values[name]!r}")
            if name == "road_direction" and value == 0:
                return self.refuse("road_direction = 0 refused: must be +1 or -1")
        elif spec.type == "Boolean":
            value = bool(value)
        else:
            value = str(value)
            problem = self.check_string(spec, value)
            if problem:
                return self.refuse(f"{name} = {value!r} refused: {problem}")
        if name in self.slot:
            self.inputs[self.slot[name]] = value
            return
        self.values[name] = value
        if spec.kind == "tunable":
            self.tuning_dirty = True

    def check_string(self, spec: VarSpec, value: str) -> str | None:
        """A String parameter names a CSV file inside the FMU's resources: a relative path
        of at most 255 bytes, no '..', no absolute path, no backslash or control
        character, no symbolic link on the way, a regular file. The message names the
        rule broken, never anything of a file's content."""
        if value == "":
            return None
        return resource_file_problem(self.resources, value)[0]

    def resolve(self, value: str) -> Path:
        """The file a String parameter names. Values reach ``self.values`` only through
        :meth:`check_string` (the setter) or a checked state, so a host cannot name a file
        outside the resources; a relative name is taken inside them."""
        p = Path(value)
        return p if p.is_absolute() else Path(self.resources or ".") / p

    def input(self, name: str) -> float:
        """The current value of the Real input ``name``."""
        return float(self.inputs[self.slot[name]])

    def set_real(self, vrs, values):
        """A call naming Real inputs only writes the input buffer (what the loader does
        itself when it is attached); everything else goes through :meth:`_write`."""
        self.shared.refused = 0
        key = tuple(vrs)
        slots = self._input_lists.get(key)
        if slots is None:
            slots = [self.shared.slots_of.get(vr, -1) for vr in key]
            if -1 in slots or len(self._input_lists) >= 16:
                return super().set_real(vrs, values)
            self._input_lists[key] = slots
        self.inputs[slots] = values

    def set_integer(self, vrs, values):
        self.shared.refused = 0
        super().set_integer(vrs, values)

    def set_boolean(self, vrs, values):
        self.shared.refused = 0
        super().set_boolean(vrs, values)

    def set_string(self, vrs, values):
        self.shared.refused = 0
        super().set_string(vrs, values)

    # ------------------------------------------------------------ life cycle
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None) -> None:
        self.t0 = float(start_time)

    def enter_initialization_mode(self) -> None:
        self.mode = "init"

    def exit_initialization_mode(self) -> None:
        # the flag speaks of this call only: a write refused earlier in initialisation
        # mode (fmi2Discard, the previous value kept) must not turn the exit into fmi2Error
        self.shared.refused = 0
        self.mode = "step"
        self.k, self.phase = 0, 0.0
        try:
            self.build_model()
            self.tuning_dirty = False
        except ValueError as exc:
            self.config_error = f"parameters inconsistent, the model cannot run: {exc}"
            self.refuse(self.config_error)
        except Exception as exc:    # noqa: BLE001 - never let pythonfmu see it (fatal)
            self.config_error = f"initialisation failed: {type(exc).__name__}: {exc}"
            self.refuse(self.config_error)

    #: what a finite input outside its declared [min, max] becomes: "invalid" (NaN, which
    #: the model treats as a missing measurement) or "clamp" (saturated to the range)
    OUT_OF_RANGE = "invalid"

    def check_inputs(self) -> bool:
        """Inputs outside their declared [min, max] (the variable table), as
        :attr:`OUT_OF_RANGE` says: marked invalid (NaN, the model's missing measurement)
        or clamped, and fmi2Warning returned; the warning naming them is logged when the
        set of such inputs changes (an episode starts, changes or ends: an info line then),
        not at every step of an episode, as the native framework does. NaN and infinities
        are left to the model, which treats them as it always has (the controller as a
        missing measurement; the plant propagates them, as its C core does). So no
        finite input, however absurd, reaches the model outside its designed range."""
        import numpy as np

        u = self.inputs
        inside = (u >= self._in_lo) & (u <= self._in_hi)
        bad = np.flatnonzero(~inside & np.isfinite(u)) if not inside.all() else inside[:0]
        key = tuple(int(i) for i in bad[:5]) + (bad.size,)
        said, self._range_bad = self._range_bad, key
        if not bad.size:                  # NaN/inf only: the model's own treatment
            if len(said) > 1:
                self.note("inputs back inside their declared range")
            return True
        text = ", ".join(f"{self._in_names[i]} = {float(u[i])!r}" for i in bad[:5]) + \
            (", ..." if bad.size > 5 else "") if key != said else ""
        if self.OUT_OF_RANGE == "clamp":
            np.clip(u, self._in_lo, self._in_hi, out=u)
            what = "clamped to their declared range"
        else:
            u[bad] = np.nan
            what = "outside their declared range, taken as invalid (not measured)"
        if key == said:                   # the same episode: fmi2Warning again, said once
            self.shared.refused = max(self.shared.refused, 1)
        else:
            self.refuse(f"inputs {what}: {text}", Fmi2Status.warning)
        return True

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            return self._do_step(current_time, step_size)
        except BaseException as exc:     # noqa: BLE001 - KeyboardInterrupt too (compat)
            self.refuse(f"step at t = {current_time!r} s interrupted "
                        f"({type(exc).__name__}); nothing more computed")
            return False

    def _do_step(self, current_time: float, step_size: float) -> bool:
        self.shared.refused = 0
        if self.config_error:
            self.refuse(self.config_error)
            return False
        dt = self.model_dt()
        if not (math.isfinite(step_size) and math.isfinite(current_time) and step_size > 0):
            self.refuse(f"communication step {step_size!r} s at t = {current_time!r} s "
                        "refused: both must be finite, the step > 0", Fmi2Status.error)
            return False
        phase = self.phase
        end = phase + step_size                 # the step's end, from t0 + k*dt
        if not end / dt <= MAX_SUBSTEPS + 0.5:
            self.refuse(f"communication step {step_size!r} s refused: more than "
                        f"{MAX_SUBSTEPS} samples of dt = {dt!r} s in one step")
            return False
        crossed, rest = step_pieces(phase, step_size, dt)
        expected = self.t0 + self.k * dt + phase
        if abs(current_time - expected) > 1e-6 * max(1.0, abs(expected)):
            self.note(f"step starts at t = {current_time!r} s, {self.k} steps counted "
                      f"(and {phase!r} s) give {expected!r} s; using the counted time",
                      Fmi2Status.warning)
        if not self.check_inputs():
            return False
        clamped = self.shared.refused
        try:
            if self.tuning_dirty:
                self.tuning_dirty = False
                self.apply_tuning()
            self._run_pieces(step_size, dt, crossed, rest)
        except Exception as exc:    # noqa: BLE001 - an exception would be fmi2Fatal, and
            # pythonfmu then frees the instance twice: refuse this and every later step
            self.config_error = (f"step at t = {current_time!r} s failed, the instance cannot "
                                 f"continue: {type(exc).__name__}: {exc}")
            self.refuse(self.config_error)
            return False
        self.shared.refused = self.shared.refused or clamped
        return True

    def _run_pieces(self, h: float, dt: float, crossed: int, rest: float) -> None:
        """The pieces of a step (as fmi2_step.c): to the first sample instant reached
        (the whole step when it reaches none), the whole intervals after it
        (:meth:`model_step`), the part of the last interval (:meth:`model_advance`)."""
        whole = crossed
        if self.phase > 0.0 and crossed > 0:        # the rest of the current interval
            self.model_advance(dt, h if crossed == 1 and rest == 0.0 else dt - self.phase)
            self.k, self.phase = self.k + 1, 0.0
            whole -= 1
        if whole > 0:
            self.model_step(whole)
            self.k += whole
        if rest > 0.0:
            self.model_advance(rest, h if crossed == 0 else rest)
            self.phase = rest

    # ------------------------------------------------------------ state
    def _get_fmu_state(self) -> dict:
        return {"values": copy.deepcopy(self.values), "inputs": self.inputs.tolist(),
                "mode": self.mode, "k": self.k, "phase": self.phase,
                "t0": self.t0, "tuning_dirty": self.tuning_dirty,
                "config_error": self.config_error,
                "model": self.model_state() if self.mode == "step" and not self.config_error
                else None}

    def _state_problem(self, state: Any) -> str | None:
        """Why ``state`` is not a state of this FMU (None if it is one): every key, type
        and range is checked before anything is changed."""
        if not isinstance(state, dict):
            return f"not a state object ({type(state).__name__})"
        if "invalid" in state:
            return str(state["invalid"])
        keys = {"values", "inputs", "mode", "k", "phase", "t0", "tuning_dirty", "config_error",
                "model"}
        if set(state) != keys:
            return f"keys differ: missing {sorted(keys - set(state))}, extra " \
                   f"{sorted(map(str, set(state) - keys))[:5]}"
        values = state["values"]
        if not isinstance(values, dict) or set(values) != set(self.values):
            return "its variables are not this FMU's"
        for name, v in values.items():
            spec = self.specs[name]
            fixed = spec.kind in ("parameter", "tunable")
            if spec.type == "Real":
                ok = (isinstance(v, float) or (isinstance(v, int) and not isinstance(v, bool))) \
                    and (math.isfinite(v) or not fixed)
            else:
                ok = isinstance(v, {"Integer": int, "Boolean": bool, "String": str}[spec.type]) \
                    and (spec.type == "Boolean" or not isinstance(v, bool))
            if not ok:
                return f"{name} = {v!r:.60} is not a{' finite' if fixed else ''} {spec.type}"
            if spec.type in ("Real", "Integer") and spec.kind in ("parameter", "tunable") and (
                    (spec.min is not None and v < spec.min) or
                    (spec.max is not None and v > spec.max)):
                return f"{name} = {v!r} lies outside [{spec.min}, {spec.max}]"
            if spec.type == "String" and spec.kind in ("parameter", "tunable") and v and \
                    resource_file_problem(self.resources, v)[0]:
                return f"{name}: {resource_file_problem(self.resources, v)[0]}"
        inputs = state["inputs"]
        if not isinstance(inputs, list) or len(inputs) != self.inputs.size or not all(
                isinstance(x, (float, int)) and not isinstance(x, bool) for x in inputs):
            return f"{self.inputs.size} Real inputs expected"
        if state["mode"] not in ("instantiated", "init", "step"):
            return f"unknown mode {state['mode']!r:.40}"
        if not isinstance(state["k"], int) or isinstance(state["k"], bool) or \
                not 0 <= state["k"] < 2**53:
            return "the step count k is not a non-negative integer"
        ph = state["phase"]
        if not isinstance(ph, (int, float)) or isinstance(ph, bool) or not (
                ph == 0 or (state["mode"] == "step" and 0 < ph < float(
                    state["values"].get("dt", 0)))):
            return "the phase is not a time in [0, dt)"
        if not isinstance(state["t0"], (int, float)) or isinstance(state["t0"], bool) or \
                not math.isfinite(state["t0"]):
            return "the start time t0 is not a finite number"
        if not isinstance(state["tuning_dirty"], bool):
            return "tuning_dirty is not a bool"
        if not (state["config_error"] is None or isinstance(state["config_error"], str)):
            return "config_error is neither None nor a text"
        model = state["model"]
        if state["mode"] == "step" and state["config_error"] is None:
            if not isinstance(model, dict):
                return "a state in step mode without its model state"
        elif model is not None:
            return "a model state outside step mode"
        return None

    def _set_fmu_state(self, state: dict) -> None:
        """Restore a state of :meth:`_get_fmu_state`. A malformed or foreign one is refused
        (fmi2Error from the loader) and changes nothing: it is checked completely first,
        and should the restore still fail part-way the previous state is put back."""
        self.shared.refused = 0
        problem = self._state_problem(state)
        if problem:
            return self.refuse(f"fmi2SetFMUstate refused: {problem}; the state is unchanged",
                               Fmi2Status.error)
        before = self._get_fmu_state()
        try:
            self._restore(state)
        except Exception as exc:    # noqa: BLE001 - pythonfmu would make it fmi2Fatal
            try:
                self._restore(before)
                why = "the state is unchanged"
            except Exception:       # noqa: BLE001
                self.config_error = "fmi2SetFMUstate failed and the previous state could not " \
                                    "be put back: the instance cannot continue"
                why = "the instance cannot continue"
            self.refuse(f"fmi2SetFMUstate refused: {type(exc).__name__}: {exc}; {why}",
                        Fmi2Status.error)

    def _restore(self, state: dict) -> None:
        self.values = copy.deepcopy(state["values"])
        self.inputs[:] = state["inputs"]      # in place: the loader holds this buffer
        if state["model"] is not None:
            self.build_model()                 # from the restored parameters...
            self.restore_model_state(state["model"])
            self.values = copy.deepcopy(state["values"])   # ...and the restored outputs
        self.mode, self.k, self.t0 = state["mode"], int(state["k"]), float(state["t0"])
        self.phase = float(state["phase"])
        self.tuning_dirty = bool(state["tuning_dirty"])
        self.config_error = state["config_error"]

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict:
        """Deserialise without raising (pythonfmu would return fmi2Fatal): bytes that are
        not a state become one that :meth:`_set_fmu_state` refuses with the reason."""
        return compat.state_from_bytes(Fmi2Slave._fmu_state_from_bytes, state)

    # ------------------------------------------------------------ hooks
    def vehicle_params(self) -> VehicleParams:
        """Table 2 parameters from the FMU's vehicle variables (both FMUs declare them)."""
        return from_values(self.VARIABLES, self.values, "setup.vehicle", VehicleParams())

    def model_dt(self) -> float:
        return float(self.values["dt"])

    def build_model(self) -> None:              # pragma: no cover - abstract
        raise NotImplementedError

    def apply_tuning(self) -> None:
        pass

    def model_step(self, n: int) -> None:       # pragma: no cover - abstract
        """``n`` whole sample intervals from the sample instant t0 + k*dt (a sampled model
        takes its samples there, from the inputs as they are; its outputs hold)."""
        raise NotImplementedError

    def model_advance(self, to: float, length: float) -> None:
        """A part of sample interval k, from the offset :attr:`phase` to ``to`` (``to ==
        dt``: up to the next sample instant), ``length`` long (the host's step itself when
        the part is the whole step). A sampled model (this default) takes its sample k when
        the part starts at the sample instant and otherwise does nothing: its outputs
        hold. A continuous model (the plant) integrates the part."""
        if self.phase == 0.0:
            self.model_step(1)

    def model_state(self) -> dict:              # pragma: no cover - abstract
        raise NotImplementedError

    def restore_model_state(self, state: dict) -> None:   # pragma: no cover - abstract
        raise NotImplementedError
