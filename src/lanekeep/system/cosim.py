"""FMPy-based master coupling the controller and plant FMUs.

Master algorithm (Gauss-Seidel, fixed communication step ``dt``, counted steps
``t_k = t0 + k*dt``):

* initialisation: both FMUs are instantiated, parameters set, initialised; the
  plant publishes its outputs at t0 in ``fmi2ExitInitializationMode``;
* step k: (1) plant outputs at t_k -> controller inputs (all same-name
  connections); (2) ``controller.doStep(t_k, dt)`` computes delta_k from them;
  (3) ``delta`` -> plant input; (4) record; (5) ``plant.doStep(t_k, dt)``
  integrates [t_k, t_k+1] with delta_k held.

This is the loop of :func:`lanekeep.sim.loop.run_closed_loop`, so an FMU run equals the
in-process run (the tests check it bit for bit). A Jacobi master (both FMUs
stepped on the outputs of t_{k-1}) would instead delay the command by one step.

Three levels, as in FMPy: :class:`FMUInstance` (an FMU2Slave with names),
:class:`CoSimulation` (the coupled system), :func:`simulate_system` (one call).
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import shutil
import tempfile
import weakref
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:                 # pandas is imported where a DataFrame is built
    import pandas as pd

import fmpy.fmi2  # noqa: F401 - the orchestrator's FMI layer, loaded with it (not in a run)

from lanekeep.errors import ArchiveError, CosimError, Interrupted, check_time, one_line
from lanekeep.fmi._pythonfmu_compat import unescape_log
from lanekeep.sim.signals import COLUMNS, check_record_fits
from lanekeep.system.archive import open_fmu
from lanekeep.system.fmu_checks import check_extracted_binary
from lanekeep.system.interrupt import deferred_sigint
from lanekeep.system.model_facts import read_facts
from lanekeep.system.syspath import forget_resources

log = logging.getLogger(__name__)


@dataclass
class FMUInstance:
    """One FMU (extracted to a temporary folder) with access by variable name.

    Its messages (``(status, text)``, :attr:`messages`) also go to the logger
    ``lanekeep.fmu.<name>``. With ``c_logger`` (the default) the FMU's logger is
    ``lk_log`` of :mod:`lanekeep.system.native_loop`, which formats them in C as they come
    and hands them over when :attr:`messages` is read (or the instance is reset or closed);
    without it, or where that library is not available, a Python callback takes each one as
    it comes.
    """

    path: Path
    name: str
    #: folder for the extraction (default: the system's temporary folder)
    workdir: str | None = None
    c_logger: bool = True
    _messages: list[tuple[int, str]] = field(default_factory=list, init=False, repr=False)
    _clog: Any = field(default=None, init=False, repr=False)   # native_loop.MessageLog
    #: initialised (fmi2ExitInitializationMode done): fmi2Terminate is then due at close
    initialised: bool = field(default=False, init=False)

    @property
    def messages(self) -> list[tuple[int, str]]:
        """The FMU's messages so far, ``(status, text)`` each (a list the caller may clear)."""
        self._drain()
        return self._messages

    def _drain(self) -> None:
        if self._clog is None:
            return
        new = self._clog.take()
        if new:
            self._messages.extend(new)
            out = logging.getLogger(f"lanekeep.fmu.{self.name}")
            for st, text in new:
                level = _log_level(st)
                if out.isEnabledFor(level):
                    out.log(level, text)

    def __post_init__(self) -> None:
        from fmpy.fmi2 import FMU2Slave

        self.path = Path(self.path)
        # hostile archives, XML, identifiers refused here; the archive, opened and checked
        # once, is extracted from the same open zip (its members as checked)
        with open_fmu(self.path) as fmu:
            if fmu.root.find("CoSimulation") is None:
                raise CosimError(f"{self.path.name} has no co-simulation interface")
            self.md = read_facts(fmu.root, self.path.name)
            self._tmp = tempfile.mkdtemp(prefix=f"lanekeep_{self.name}_", dir=self.workdir)
            # removed by close(); the finalizer is the backstop when close() is never
            # called (garbage collection, interpreter exit)
            self._cleanup = weakref.finalize(self, shutil.rmtree, self._tmp,
                                             ignore_errors=True)
            self.slave: Any = None   # FMPy's FMU2Slave once instantiated (FMPy is untyped)
            try:
                self._dir = str(fmu.extract(Path(self._tmp) / "fmu", keep=_runtime_member))
            except BaseException:
                self._abandon()
                raise
        try:
            ident = self.md.coSimulation.modelIdentifier
            check_extracted_binary(Path(self._dir), ident)
            self.vars = {v.name: v for v in self.md.modelVariables}
            cwd = os.getcwd()
            try:
                self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                                       modelIdentifier=ident, instanceName=self.name)
            except Exception as exc:   # noqa: BLE001 - OSError of dlopen, a missing symbol
                raise ArchiveError(f"{self.path.name}: its binary cannot be loaded "
                                   f"({type(exc).__name__}: {one_line(exc)[:200]})") from None
            finally:
                os.chdir(cwd)          # FMPy leaves the binary's folder as cwd on a failure
            try:
                self.slave.instantiate(loggingOn=True, callbacks=self._callbacks())
            except Exception as exc:   # noqa: BLE001 - FMICallException: NULL instance
                why = "; ".join(m for _, m in self.messages) or one_line(exc)
                self.slave = None
                raise CosimError(f"{self.path.name}: fmi2Instantiate failed: {why}") from None
        except BaseException:
            self._abandon()
            raise

    def _abandon(self) -> None:
        """Undo a construction that failed: the message buffer, the extraction."""
        if self._clog is not None:         # no instance logs into it
            self._clog.free()
        forget_resources(Path(self._tmp) / "fmu")
        self._cleanup()

    def _callbacks(self):
        """A callback struct of this instance's own.

        FMPy's default struct and its printf proxy are process-global, so with two
        FMUs every message would reach the last logger registered. pythonfmu passes
        the whole message as the format string, so no formatting is needed here.
        """
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        out = logging.getLogger(f"lanekeep.fmu.{self.name}")

        def logger(env, instance, status, category, message):
            text = message.decode("utf-8", "replace") if isinstance(message, bytes) else message
            text = unescape_log(str(text))           # the slaves escape % for printf hosts
            self._messages.append((int(status), text))
            out.log(_log_level(status), text)

        cb = fmi2CallbackFunctions()
        lib = None
        if self.c_logger:
            from lanekeep.system.native_loop import MessageLog, library
            lib = library()
        if lib is not None:
            self._clog = MessageLog(lib)
            cb.logger = ctypes.cast(self._clog.logger, fmi2CallbackLoggerTYPE)
            cb.componentEnvironment = self._clog.environment
        else:
            cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb                  # keep alive while the FMU may call it
        return cb

    # -- names ---------------------------------------------------------------
    def vr(self, names: Iterable[str]) -> list[int]:
        try:
            return [self.vars[n].valueReference for n in names]
        except KeyError as exc:
            raise CosimError(f"{self.name} has no variable {exc.args[0]!r}") from None

    def names(self, causality: str, type_: str | None = None) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality
                and (type_ is None or v.type == type_)]

    def set(self, values: Mapping[str, object]) -> None:
        """Set variables by name (grouped by type into one FMI call each)."""
        groups: dict[str, tuple[list[int], list]] = {}
        for n, val in values.items():
            if n not in self.vars:
                raise CosimError(f"{self.name} has no variable {n!r}")
            t = self.vars[n].type
            g = groups.setdefault(t, ([], []))
            g[0].append(self.vars[n].valueReference)
            g[1].append(val)
        from fmpy.fmi1 import FMICallException

        for t, (vrs, vals) in groups.items():
            seen = len(self.messages)
            try:
                vals = [_strict(self.name, n, t, v) for n, v in zip(
                    [k for k in values if self.vars[k].type == t], vals)]
                if t == "Real":
                    self.slave.setReal(vrs, vals)
                elif t in ("Integer", "Enumeration"):
                    self.slave.setInteger(vrs, vals)
                elif t == "Boolean":
                    self.slave.setBoolean(vrs, vals)
                else:
                    self.slave.setString(vrs, vals)
            except FMICallException as exc:
                why = "; ".join(m for _, m in self.messages[seen:]) or str(exc)
                raise CosimError(f"{self.name} refused a value: {why}") from None

    def get(self, names: list[str]) -> list:
        """Values of ``names`` in order (one FMI call per type)."""
        out: list = [None] * len(names)
        by_type: dict[str, list[int]] = {}
        for i, n in enumerate(names):
            if n not in self.vars:
                raise CosimError(f"{self.name} has no variable {n!r}")
            by_type.setdefault(self.vars[n].type, []).append(i)
        for t, idx in by_type.items():
            vrs = [self.vars[names[i]].valueReference for i in idx]
            vals = (self.slave.getReal(vrs) if t == "Real" else
                    self.slave.getInteger(vrs) if t in ("Integer", "Enumeration") else
                    self.slave.getBoolean(vrs) if t == "Boolean" else self.slave.getString(vrs))
            for i, v in zip(idx, vals):
                out[i] = v
        return out

    def close(self) -> None:
        slave, self.slave = self.slave, None
        try:
            if slave is not None:
                with deferred_sigint():
                    if self.initialised:     # FMI 2.0 allows fmi2Terminate after it only
                        try:
                            slave.terminate()
                        except Exception:  # noqa: BLE001 - already failed; free regardless
                            pass
                    slave.freeInstance()
        finally:
            if self._clog is not None:         # the instance is freed: it logs no more
                self._drain()
                self._clog.free()
            forget_resources(Path(self._tmp) / "fmu")   # pythonfmu's sys.path entry
            self._cleanup()


def _log_level(status: int) -> int:
    """The logging level of an FMU message of this fmi2Status."""
    return logging.INFO if status == 0 else logging.WARNING if status == 1 else logging.ERROR


def _runtime_member(name: str) -> bool:
    """What an instance on this platform reads: modelDescription.xml, resources/ and
    binaries/<this platform>/ (not sources/, documentation/ or other platforms'
    binaries; every member is checked all the same)."""
    from fmpy import platform

    return (name == "modelDescription.xml" or name.startswith("resources/")
            or name.startswith(f"binaries/{platform}/"))


def _strict(fmu: str, name: str, type_: str, value):
    """``value`` as the FMI type ``type_``, refusing what would be silently converted:
    a non-integral or Boolean number for an Integer, anything but a bool (or 0/1) for a
    Boolean, a non-number for a Real, a non-str for a String."""
    import math
    import numbers

    bad = CosimError(f"{fmu}: {name} is {type_}, got {type(value).__name__} {value!r}"[:300])
    if type_ == "Real":
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise bad
        return float(value)
    if type_ in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise bad
        if isinstance(value, numbers.Integral):
            v = int(value)
        elif math.isfinite(float(value)) and float(value).is_integer():
            raise CosimError(f"{fmu}: {name} is Integer, got the Real {value!r} (an Integer "
                             "is not read from a Real)")
        else:
            raise bad
        if not -2**31 <= v < 2**31:
            raise CosimError(f"{fmu}: {name} = {v} does not fit a 32-bit fmi2Integer")
        return v
    if type_ == "Boolean":
        if isinstance(value, bool) or (isinstance(value, numbers.Integral) and value in (0, 1)):
            return bool(value)
        raise bad
    if not isinstance(value, str):
        raise bad
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise CosimError(f"{fmu}: {name} is not encodable as UTF-8") from None
    return value


class RealTransfer:
    """Copy Real outputs of one FMU to Real inputs of another through preallocated
    ctypes arrays (fmi2GetReal into the buffer, fmi2SetReal from it), as a native
    master does: no Python list per step."""

    def __init__(self, src: FMUInstance, src_names: list[str], dst: FMUInstance,
                 dst_names: list[str]) -> None:
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        n = len(src_names)
        self.src, self.dst, self.n = src.slave, dst.slave, n
        self.vr_src = (fmi2ValueReference * n)(*src.vr(src_names))
        self.vr_dst = (fmi2ValueReference * n)(*dst.vr(dst_names))
        self.buf = (fmi2Real * n)()

    def raw(self) -> tuple:
        """``(source component, its value references, n, buffer, fmi2GetReal, destination
        component, its value references, fmi2SetReal)``: the ctypes functions themselves,
        for a stepping loop without FMPy's wrappers (the caller checks the status)."""
        return (self.src.component, self.vr_src, self.n, self.buf, self.src.dll.fmi2GetReal,
                self.dst.component, self.vr_dst, self.dst.dll.fmi2SetReal)

    def get(self) -> None:
        """fmi2GetReal of the source outputs into the buffer."""
        self.src.fmi2GetReal(self.src.component, self.vr_src, self.n, self.buf)

    def put(self) -> None:
        """fmi2SetReal of the buffer into the destination inputs."""
        self.dst.fmi2SetReal(self.dst.component, self.vr_dst, self.n, self.buf)

    def __call__(self) -> None:
        self.get()
        self.put()


ALGORITHMS = ("gauss-seidel", "jacobi")
LOOPS = ("auto", "native", "python")
#: communication steps per call of the C loop (Ctrl-C and the progress bar between calls)
CHUNK = 256


def check_connections(connections) -> None:
    """One source per input; each connection four names of two distinct elements."""
    into: dict[tuple[str, str], tuple[str, str]] = {}
    for c in connections:
        if not (isinstance(c, (tuple, list)) and len(c) == 4
                and all(isinstance(x, str) for x in c)):
            raise CosimError(f"a connection must be four names (start element, connector, "
                             f"end element, connector), got {c!r}"[:300])
        a, sa, e, se = c
        if (e, se) in into:
            raise CosimError(f"input {e}.{se} is fed twice: from {'.'.join(into[(e, se)])} "
                             f"and from {a}.{sa} (one source per input)")
        into[(e, se)] = (a, sa)


_P = TypeVar("_P", bound="CoupledPair")


class CoupledPair:
    """What a master of a controller and a plant (``self.ctrl``, ``self.plant``, each with
    ``close()``) does at its end, for the FMI 2.0 and the FMI 3.0 master alike: ``close``
    frees both (either may be missing after a failed construction), and ``with`` closes;
    and how each is initialised."""

    ctrl: Any
    plant: Any
    k: int

    def close(self) -> None:
        for fmu in (getattr(self, "ctrl", None), getattr(self, "plant", None)):
            if fmu is not None:
                fmu.close()

    def _resolve_record(self, record: list[str] | None) -> None:
        """``self.record`` (default: :data:`COLUMNS` but time) and ``self._rec``: each name
        with the FMU it is read from, a controller output else any plant variable."""
        self.record = list(record) if record is not None else \
            [c for c in COLUMNS if c != "time"]
        self._rec = []
        for n in self.record:
            if n in self.ctrl.vars and self.ctrl.vars[n].causality == "output":
                self._rec.append((self.ctrl, n))
            elif n in self.plant.vars:
                self._rec.append((self.plant, n))
            else:
                raise CosimError(f"cannot record {n!r}: neither FMU has it")

    def _initialise_each(self, controller_parameters, plant_parameters, enter) -> None:
        """Each FMU: ``enter(fmu)`` (the version's way into initialisation), its start
        values, out of initialisation; a refusal is a CosimError with the FMU's reasons.
        ``fmu.initialised`` says whether fmi*Terminate is due at close."""
        from fmpy.fmi1 import FMICallException

        for fmu, params in ((self.ctrl, controller_parameters),
                            (self.plant, plant_parameters)):
            seen = len(fmu.messages)
            fmu.initialised = False
            try:
                enter(fmu)
                if params:
                    fmu.set(dict(params))
                fmu.slave.exitInitializationMode()
                fmu.initialised = True
            except FMICallException as exc:
                why = "; ".join(m for st, m in fmu.messages[seen:] if st >= 1) or str(exc)
                raise CosimError(f"{fmu.name} refused its initialisation: {why}") from None
        self.k = 0

    def __enter__(self: _P) -> _P:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CoSimulation(CoupledPair):
    """Controller and plant FMUs coupled at a fixed communication step.

    Parameters
    ----------
    controller, plant : path
        The two FMUs.
    controller_parameters, plant_parameters : mapping
        Start values set before initialisation (names as in the FMUs).
    dt : float
        Communication step, s (default 0.04, the controller's sample time).
    record : list of str, optional
        Variables to record (default :data:`lanekeep.sim.loop.COLUMNS`); a name is looked up
        in the controller's outputs first, then the plant's.
    connections : list of (start element, start connector, end element, end connector)
        Elements are "controller" and "plant"; default: every controller input from the
        plant output of the same name, and controller.delta -> plant.delta.
    algorithm : {"gauss-seidel", "jacobi"}
        Gauss-Seidel (default, see the module docstring) adds no delay; Jacobi steps both
        FMUs on the outputs of the previous communication point (as libcosim's fixed-step
        algorithm does), which delays the command by one step.
    workdir : str, optional
        Folder for the FMUs' extraction (default: the system's temporary folder); a
        sweep's worker extracts into its bundle's folder, which its teardown removes.
    loop : {"auto", "native", "python"}
        The loop of :meth:`run`: the C loop of :mod:`lanekeep.system.native_loop`
        ("native"; refused with CosimError where it cannot be compiled), the Python loop
        ("python"), or the C loop where it is available and else, with a warning logged
        once, the Python loop ("auto", the default). Both make the same FMI calls in the
        same order and give the same record bit for bit.
    """

    def __init__(self, controller, plant, *, controller_parameters: Mapping | None = None,
                 plant_parameters: Mapping | None = None, dt: float = 0.04,
                 record: list[str] | None = None, start_time: float = 0.0,
                 connections: list[tuple[str, str, str, str]] | None = None,
                 algorithm: str = "gauss-seidel", workdir: str | None = None,
                 loop: str = "auto") -> None:
        if algorithm not in ALGORITHMS:
            raise CosimError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
        if loop not in LOOPS:
            raise CosimError(f"loop must be one of {LOOPS}, got {loop!r}")
        self.algorithm = algorithm
        self._loop_lib = None
        if loop != "python":
            from lanekeep.system.native_loop import library, unavailable_reason
            self._loop_lib = library()
            if self._loop_lib is None and loop == "native":
                raise CosimError(f"the C step loop is not available: {unavailable_reason()}")
        self.loop = "native" if self._loop_lib is not None else "python"
        self.dt = check_time("dt", dt)
        self.t0 = float(start_time)
        if not math.isfinite(self.t0) or abs(self.t0) > 1e9:
            raise CosimError(f"start_time must be finite, got {start_time!r}")
        if connections is not None:
            check_connections(connections)
        with deferred_sigint() as ctrl_c:     # no Ctrl-C inside the FMUs' construction
            c_logger = self._loop_lib is not None
            self.ctrl = FMUInstance(Path(controller), "controller", workdir=workdir,
                                    c_logger=c_logger)
            try:
                self.plant = FMUInstance(Path(plant), "plant", workdir=workdir,
                                         c_logger=c_logger)
            except BaseException:
                self.ctrl.close()
                raise
        if ctrl_c.pending:
            self.close()
            raise Interrupted("interrupted while the FMUs were instantiated")
        try:
            self.connections = connections or self.default_connections()
            self._into = {}
            elements = {"controller": self.ctrl, "plant": self.plant}
            for end in ("controller", "plant"):
                links = [c for c in self.connections if c[2] == end]
                for a, sa, e, se in links:
                    if a not in elements or a == end:
                        raise CosimError(f"connection {a}.{sa} -> {e}.{se}: the start must be "
                                         "the other element")
                    for fmu, n, caus in ((elements[a], sa, "output"), (elements[e], se, "input")):
                        v = fmu.vars.get(n)
                        if v is None or v.causality != caus or v.type != "Real":
                            raise CosimError(f"connection {a}.{sa} -> {e}.{se}: {fmu.name} has "
                                             f"no Real {caus} {n!r}")
                other = elements["plant" if end == "controller" else "controller"]
                self._into[end] = RealTransfer(other, [c[1] for c in links], elements[end],
                                               [c[3] for c in links])
            self._resolve_record(record)
            self._rec_names = [(fmu, [n for f, n in self._rec if f is fmu])
                               for fmu in (self.ctrl, self.plant)
                               if any(f is fmu for f, _ in self._rec)]
            from lanekeep.system.recorder import Recorder
            self._recorder = Recorder(self._rec)
            self._initialise(controller_parameters, plant_parameters)
        except Exception:
            self.close()
            raise

    def _initialise(self, controller_parameters, plant_parameters) -> None:
        def enter(fmu: FMUInstance) -> None:
            fmu.slave.setupExperiment(startTime=self.t0)
            fmu.slave.enterInitializationMode()

        with deferred_sigint():
            self._initialise_each(controller_parameters, plant_parameters, enter)

    def reset(self, controller_parameters: Mapping | None = None,
              plant_parameters: Mapping | None = None) -> None:
        """``fmi2Reset`` both FMUs and initialise them again with new parameters: the same
        instances serve another run (as the sweep's workers do)."""
        for fmu in (self.ctrl, self.plant):
            fmu.slave.reset()
            fmu.messages.clear()
        self._initialise(controller_parameters, plant_parameters)

    def default_connections(self) -> list[tuple[str, str, str, str]]:
        """Same-name connections plant -> controller, and controller.delta -> plant.delta."""
        conns = [("plant", n, "controller", n) for n in self.ctrl.names("input")
                 if n in self.plant.vars and self.plant.vars[n].causality == "output"]
        return conns + [("controller", "delta", "plant", "delta")]

    def _advance(self, emit: Callable[[float], Any] | None = None,
                 step_plant: bool = True) -> Any:
        """The master's step k (see the module docstring), through FMPy's wrappers: the
        one Python reference of the C loop (``lanekeep/system/step_loop.c``, which makes
        the same FMI calls in the same order). ``emit(t_k)`` records at the record point;
        its result is returned. Without ``step_plant`` the plant stays at t_k (the last
        record of a run)."""
        t = self.t0 + self.k * self.dt
        into_c, into_p = self._into["controller"], self._into["plant"]
        if self.algorithm == "gauss-seidel":
            into_c()
            self.ctrl.slave.doStep(currentCommunicationPoint=t, communicationStepSize=self.dt)
            into_p()
            row = emit(t) if emit is not None else None
        else:                                   # jacobi: both from the values at t_k
            into_c.get()
            into_p.get()
            into_c.put()
            into_p.put()
            row = emit(t) if emit is not None else None
            self.ctrl.slave.doStep(currentCommunicationPoint=t, communicationStepSize=self.dt)
        if step_plant:
            self.plant.slave.doStep(currentCommunicationPoint=t, communicationStepSize=self.dt)
            self.k += 1
        return row

    def step(self, record: bool = True) -> list | None:
        """One communication step (see the module docstring); returns the record at t_k."""
        return self._advance(self._recorder.row if record else None)

    def run(self, stop_time: float, progress: bool = False) -> pd.DataFrame:
        """Run to ``stop_time`` and return the record, one row per step (t_k, k = 0..n)."""
        cols = self._run(stop_time, progress)
        import pandas as pd

        return cols if isinstance(cols, pd.DataFrame) else pd.DataFrame(cols)

    def run_columns(self, stop_time: float, progress: bool = False) -> dict:
        """:meth:`run` with the record as ``{name: numpy array}`` ("time" first, "status"
        as int64: the DataFrame's columns), without building a DataFrame (a sweep's worker
        reduces each run to a row; the CLI writes it without importing pandas). A refused
        step raises as :meth:`run` does."""
        cols = self._run(stop_time, progress)
        if not isinstance(cols, dict):                      # a DataFrame
            return {c: cols[c].to_numpy() for c in cols.columns}
        return cols

    def _run(self, stop_time: float, progress: bool):
        """The record of :meth:`run` as columns (a DataFrame on the row-by-row path)."""
        stop_time = check_time("stop_time", stop_time)
        if stop_time < self.t0:
            raise CosimError(f"stop_time {stop_time!r} s lies before the start {self.t0!r} s")
        n = int(round((stop_time - self.t0) / self.dt))
        check_record_fits("stop_time", stop_time, n, self.dt, columns=1 + len(self.record))
        from fmpy.fmi1 import FMICallException

        rec = self._recorder
        if rec.slow:                      # String variables: the row-by-row path
            return self._run_rows(n, progress)
        rec.allocate(n + 1)
        count = 0
        try:
            with deferred_sigint() as ctrl_c:
                count = self._run_table(n, ctrl_c, progress)
                if count < n + 1:
                    raise self._interrupted(self._table_frame(count))
        except FMICallException as exc:
            raise self._stopped(exc, self._table_frame(self._written)) from None
        return self._table_columns(count)

    def _run_table(self, n: int, ctrl_c, progress: bool) -> int:
        """Records ``self.k`` .. ``self.k + n`` into the recorder's table, in C or in Python
        (see ``loop``); returns the records written (fewer than n + 1 after Ctrl-C)."""
        if self._loop_lib is not None:
            return self._run_table_c(n, ctrl_c, progress)
        return self._run_table_py(n, ctrl_c, progress)

    def _run_table_c(self, n: int, ctrl_c, progress: bool) -> int:
        """:meth:`_run_table_py` in C (:mod:`lanekeep.system.native_loop`), :data:`CHUNK`
        steps a call; a status above fmi2Warning raises FMPy's ``FMICallException`` with the
        function's name, as the Python loop does."""
        from fmpy.fmi1 import FMICallException

        from lanekeep.system.native_loop import CALLS, RECORD_CALL, make_loop

        lib = self._loop_lib
        assert lib is not None                  # _run_table's choice
        loop, names = make_loop(self, n)
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n + 1, desc="co-simulation", unit="step")
        self._written = 0
        ref, run = ctypes.byref(loop), lib.lk_run
        try:
            first = 0
            while first <= n:
                count = min(CHUNK, n + 1 - first)
                run(ref, first, count)
                self.k += loop.plant_steps
                loop.plant_steps = 0
                self._written = loop.written
                for fmu in (self.ctrl, self.plant):   # messages to the logger as they come,
                    fmu._drain()                      # and C memory bounded by a chunk's
                if loop.failed_call:
                    name = names[loop.failed_group] if loop.failed_call == RECORD_CALL \
                        else CALLS[loop.failed_call]
                    raise FMICallException(function=name, status=loop.status)
                first += count
                if bar is not None:
                    bar.update(count)
                if ctrl_c.pending:
                    return first
        finally:
            if bar is not None:
                bar.close()
        return n + 1

    def _run_table_py(self, n: int, ctrl_c, progress: bool) -> int:
        """Records ``self.k`` .. ``self.k + n`` into the recorder's table through
        :meth:`_advance`; returns the records written (fewer than n + 1 after Ctrl-C)."""
        record = self._recorder.record
        return self._steps(n, ctrl_c, progress, lambda i: lambda t: record(i, t))

    def _steps(self, n: int, ctrl_c, progress: bool, emit_of) -> int:
        """Steps k .. k + n through :meth:`_advance`, ``emit_of(i)`` recording step i (the
        plant not stepped after the last record); returns the records written (fewer
        than n + 1 after Ctrl-C)."""
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n + 1, desc="co-simulation", unit="step")
        self._written = 0
        try:
            for i in range(n + 1):
                self._advance(emit_of(i), step_plant=i < n)
                self._written = i + 1
                if bar is not None:
                    bar.update()
                if ctrl_c.pending:
                    return i + 1
        finally:
            if bar is not None:
                bar.close()
        return n + 1

    def _table_columns(self, count: int) -> dict:
        cols = self._recorder.columns(count)
        out = {name: cols[i] for i, name in enumerate(["time"] + self.record)}
        if "status" in out:
            out["status"] = out["status"].astype(int)
        return out

    def _table_frame(self, count: int) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self._table_columns(count))

    def _run_rows(self, n: int, progress: bool) -> pd.DataFrame:
        """:meth:`run` record by record through :meth:`_advance` (String variables
        recorded)."""
        from fmpy.fmi1 import FMICallException

        rows: list = []
        row = self._recorder.row
        try:
            with deferred_sigint() as ctrl_c:
                count = self._steps(n, ctrl_c, progress, lambda i: lambda t: rows.append(row(t)))
                if count < n + 1:
                    raise self._interrupted(self._frame(rows))
        except FMICallException as exc:
            raise self._stopped(exc, self._frame(rows)) from None
        return self._frame(rows)

    def _interrupted(self, partial: pd.DataFrame) -> Interrupted:
        return Interrupted(f"interrupted at t = {self.t0 + self.k * self.dt:.2f} s", partial)

    def _stopped(self, exc: Exception, partial: pd.DataFrame) -> CosimError:
        """The error of a refused FMI call, with the FMUs' last error messages and the
        record so far (``partial``)."""
        why = "; ".join(m for fmu in (self.ctrl, self.plant) for st, m in fmu.messages[-3:]
                        if st >= 2) or str(exc)
        err = CosimError(f"the run stopped at t = {self.t0 + self.k * self.dt:.2f} s: {why}")
        err.partial = partial
        return err

    def _frame(self, rows: list) -> pd.DataFrame:
        import pandas as pd

        df = pd.DataFrame(rows, columns=["time"] + self.record)
        for col in df.columns:
            if len(df) and df[col].map(type).eq(bool).all():
                df[col] = df[col].astype(bool)
        if "status" in df:
            df["status"] = df["status"].astype(int)
        return df



def simulate_system(controller, plant, stop_time: float = 20.0, *, dt: float = 0.04,
                    controller_parameters: Mapping | None = None,
                    plant_parameters: Mapping | None = None, record: list[str] | None = None,
                    connections=None, algorithm: str = "gauss-seidel",
                    progress: bool = False) -> pd.DataFrame:
    """One call, in the style of ``fmpy.simulate_fmu``: couple, run, return the record.

    ``stop_time`` and ``dt`` must be finite and positive (ParameterError naming them).
    """
    check_time("stop_time", stop_time)
    check_time("dt", dt)
    with CoSimulation(controller, plant, controller_parameters=controller_parameters,
                      plant_parameters=plant_parameters, dt=dt, record=record,
                      connections=connections, algorithm=algorithm) as sim:
        return sim.run(stop_time, progress=progress)
