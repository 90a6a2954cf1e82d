"""A minimal co-simulation master for an FMI 3.0 controller and plant (issue 24).

The master of :mod:`lanekeep.system.cosim` (Gauss-Seidel, fixed communication step, counted
time t_k = t0 + k dt: plant outputs -> controller inputs, ``controller.doStep(t_k, dt)``,
``delta`` -> plant, record, ``plant.doStep(t_k, dt)``) for the FMI 3.0 pair of
:mod:`lanekeep.fmi.native_build3`, through FMPy's ``FMU3Slave``: the same FMI calls in the
same order, so the same numbers as the FMI 2.0 pair (``tests/test_fmi3.py`` checks every
output bit for bit).

What it does not do (the FMI 2.0 master's extras): the C stepping loop, Jacobi, custom
connections, String records, Ctrl-C between chunks, a progress bar, and the sweep's
reuse of instances (:meth:`CoSimulation3.reset` is there, the sweep does not call it). The
connections are by name: every controller input from the plant output of the same name
(``c_preview`` is one Float64 array of 101 values), and ``delta`` back.
"""

from __future__ import annotations

import logging
import math
import shutil
import tempfile
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lanekeep.errors import ArchiveError, CosimError, check_time, one_line
from lanekeep.system.archive import safe_extract
from lanekeep.system.cosim import CoupledPair, _strict

#: FMI 3.0 element -> the FMU3Slave accessors' suffix
#: the FMI 2.0 type whose value checks (cosim._strict) an FMI 3.0 type takes
_FMI2_TYPE = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Integer",
              "Boolean": "Boolean", "String": "String"}
_ACCESS = {"Float64": "Float64", "Int32": "Int32", "Enumeration": "Int64",
           "Boolean": "Boolean", "String": "String"}


def _size(variable) -> int:
    """The number of values of an FMPy FMI 3.0 variable (1 for a scalar)."""
    n = 1
    for d in variable.dimensions or ():
        if d.start is None:
            raise CosimError(f"{variable.name}: an array sized by a structural parameter is "
                             "not supported")
        n *= int(d.start)
    return n


class FMU3Instance:
    """One FMI 3.0 co-simulation FMU, extracted and instantiated, with access by name.

    Its messages, ``(status, text)`` each, collect in :attr:`messages` and go to the logger
    ``lanekeep.fmu.<name>``.
    """

    def __init__(self, path: Path, name: str, workdir: str | None = None) -> None:
        from fmpy import platform_tuple, read_model_description

        #: initialised (fmi3ExitInitializationMode done): fmi3Terminate is then due at close
        self.initialised = False
        from fmpy.fmi3 import FMU3Slave

        self.path, self.name = Path(path), name
        self.messages: list[tuple[int, str]] = []
        self.slave: Any = None
        self._tmp = tempfile.mkdtemp(prefix=f"lanekeep3_{name}_", dir=workdir)
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._tmp, ignore_errors=True)
        try:
            keep = (lambda n: n == "modelDescription.xml" or n.startswith("resources/")
                    or n.startswith(f"binaries/{platform_tuple}/"))
            folder = str(safe_extract(self.path, Path(self._tmp) / "fmu", keep=keep))
            try:
                self.md = read_model_description(folder, validate=False)
            except Exception as exc:   # noqa: BLE001 - FMPy's parse errors
                raise ArchiveError(f"{self.path.name}/modelDescription.xml cannot be read: "
                                   f"{type(exc).__name__}: {one_line(exc)[:200]}") from None
            if not self.md.fmiVersion.startswith("3.") or self.md.coSimulation is None:
                raise CosimError(f"{self.path.name} is not an FMI 3.0 co-simulation FMU "
                                 f"(fmiVersion {self.md.fmiVersion})")
            self.vars = {v.name: v for v in self.md.modelVariables}
            out = logging.getLogger(f"lanekeep.fmu.{name}")

            def logger(env, status, category, message):
                text = message.decode("utf-8", "replace") if message else ""
                self.messages.append((int(status), text))
                out.log(logging.INFO if status == 0 else logging.WARNING if status == 1
                        else logging.ERROR, text)

            self._logger = logger
            try:
                self.slave = FMU3Slave(guid=self.md.guid, unzipDirectory=folder,
                                       modelIdentifier=self.md.coSimulation.modelIdentifier,
                                       instanceName=name)
                self.slave.instantiate(loggingOn=True, logMessage=logger)
            except Exception as exc:   # noqa: BLE001 - dlopen, NULL instance
                why = "; ".join(m for _, m in self.messages) or one_line(exc)
                self.slave = None
                raise CosimError(f"{self.path.name}: fmi3InstantiateCoSimulation failed: "
                                 f"{why}") from None
        except BaseException:
            self._cleanup()
            raise

    def set(self, values: Mapping[str, object]) -> None:
        """Set variables by name, one FMI call per variable (refusals as CosimError)."""
        from fmpy.fmi1 import FMICallException

        for n, value in values.items():
            v = self.vars.get(n)
            if v is None:
                raise CosimError(f"{self.name} has no variable {n!r}")
            vals = [_strict(self.name, n, _FMI2_TYPE[v.type], x)
                    for x in (value if isinstance(value, (list, tuple)) else [value])]
            seen = len(self.messages)
            try:
                getattr(self.slave, f"set{_ACCESS[v.type]}")([v.valueReference], vals)
            except FMICallException as exc:
                why = "; ".join(m for _, m in self.messages[seen:]) or str(exc)
                raise CosimError(f"{self.name} refused a value: {why}") from None

    def get(self, name: str) -> Any:
        """The value of ``name`` (a list for an array)."""
        v = self.vars[name]
        n = _size(v)
        vals = getattr(self.slave, f"get{_ACCESS[v.type]}")([v.valueReference], n)
        return vals if v.dimensions else vals[0]

    def close(self) -> None:
        slave, self.slave = self.slave, None
        try:
            if slave is not None:
                if self.initialised:      # fmi3Terminate is allowed after initialisation only
                    try:
                        slave.terminate()
                    except Exception:  # noqa: BLE001 - failed already; free regardless
                        pass
                slave.freeInstance()
                slave.freeLibrary()
        finally:
            self._cleanup()


class Float64Transfer:
    """Float64 outputs of one FMU into Float64 inputs of another through one ctypes buffer
    (one fmi3GetFloat64 and one fmi3SetFloat64 a step; arrays as a whole)."""

    def __init__(self, src: FMU3Instance, dst: FMU3Instance, names: list[str],
                 dst_names: list[str] | None = None) -> None:
        from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

        dst_names = dst_names or names
        sizes = [_size(src.vars[n]) for n in names]
        if sizes != [_size(dst.vars[n]) for n in dst_names]:
            raise CosimError(f"{src.name} -> {dst.name}: the sizes of the connected variables "
                             "differ")
        self.n = sum(sizes)
        self.src, self.dst = src.slave, dst.slave
        self.vr_src = (fmi3ValueReference * len(names))(
            *[src.vars[n].valueReference for n in names])
        self.vr_dst = (fmi3ValueReference * len(names))(
            *[dst.vars[n].valueReference for n in dst_names])
        self.nvr = len(names)
        self.buf = (fmi3Float64 * self.n)()

    def __call__(self) -> None:
        self.src.fmi3GetFloat64(self.src.component, self.vr_src, self.nvr, self.buf, self.n)
        self.dst.fmi3SetFloat64(self.dst.component, self.vr_dst, self.nvr, self.buf, self.n)


class CoSimulation3(CoupledPair):
    """An FMI 3.0 controller and plant coupled at a fixed communication step (Gauss-Seidel).

    Parameters
    ----------
    controller, plant : path
        The two FMI 3.0 FMUs (``dist/fmi3/``).
    controller_parameters, plant_parameters : mapping
        Start values set in Initialization Mode (names as in the FMUs).
    dt : float
        Communication step, s.
    record : list of str, optional
        Variables recorded (default :data:`lanekeep.sim.signals.COLUMNS`), each from the
        controller's outputs, else the plant's.
    start_time : float
        t0.
    """

    def __init__(self, controller, plant, *, controller_parameters: Mapping | None = None,
                 plant_parameters: Mapping | None = None, dt: float = 0.04,
                 record: list[str] | None = None, start_time: float = 0.0,
                 workdir: str | None = None) -> None:
        self.dt = check_time("dt", dt)
        self.t0 = float(start_time)
        if not math.isfinite(self.t0):
            raise CosimError(f"start_time must be finite, got {start_time!r}")
        self.ctrl = FMU3Instance(Path(controller), "controller", workdir)
        try:
            self.plant = FMU3Instance(Path(plant), "plant", workdir)
        except BaseException:
            self.ctrl.close()
            raise
        try:
            inputs = [v.name for v in self.ctrl.md.modelVariables if v.causality == "input"]
            linked = [n for n in inputs if n in self.plant.vars
                      and self.plant.vars[n].causality == "output"]
            for fmu, n, caus in [*((self.plant, n, "output") for n in linked),
                                 *((self.ctrl, n, "input") for n in linked),
                                 (self.ctrl, "delta", "output"), (self.plant, "delta", "input")]:
                v = fmu.vars.get(n)
                if v is None or v.causality != caus or v.type != "Float64":
                    raise CosimError(f"{fmu.name} has no Float64 {caus} {n!r}")
            self._into_c = Float64Transfer(self.plant, self.ctrl, linked)
            self._into_p = Float64Transfer(self.ctrl, self.plant, ["delta"])
            self._resolve_record(record)
            self._initialise(controller_parameters, plant_parameters)
        except BaseException:
            self.close()
            raise

    def _initialise(self, controller_parameters, plant_parameters) -> None:
        self._initialise_each(controller_parameters, plant_parameters,
                              lambda fmu: fmu.slave.enterInitializationMode(startTime=self.t0))

    def reset(self, controller_parameters: Mapping | None = None,
              plant_parameters: Mapping | None = None) -> None:
        """fmi3Reset both FMUs and initialise them again: the instances serve another run."""
        for fmu in (self.ctrl, self.plant):
            fmu.slave.reset()
            fmu.messages.clear()
        self._initialise(controller_parameters, plant_parameters)

    def _row(self, t: float) -> list:
        return [t, *(fmu.get(n) for fmu, n in self._rec)]

    def run(self, stop_time: float):
        """Run to ``stop_time``; the record (a DataFrame, one row per t_k, k = 0..n)."""
        from fmpy.fmi1 import FMICallException

        stop_time = check_time("stop_time", stop_time)
        n = int(round((stop_time - self.t0) / self.dt))
        rows = []
        try:
            for i in range(n + 1):
                t = self.t0 + self.k * self.dt
                self._into_c()
                self.ctrl.slave.doStep(t, self.dt)
                self._into_p()
                rows.append(self._row(t))
                if i < n:
                    self.plant.slave.doStep(t, self.dt)
                    self.k += 1
        except FMICallException as exc:
            why = "; ".join(m for fmu in (self.ctrl, self.plant) for st, m in fmu.messages[-3:]
                            if st >= 2) or str(exc)
            err = CosimError(f"the run stopped at t = {self.t0 + self.k * self.dt:.2f} s: "
                             f"{why}")
            err.partial = self._frame(rows)       # the record so far, as the FMI 2.0 master
            raise err from None
        return self._frame(rows)

    def _frame(self, rows: list):
        import pandas as pd

        df = pd.DataFrame(rows, columns=["time", *self.record])
        if "status" in df:
            df["status"] = df["status"].astype(int)
        return df

    def run_columns(self, stop_time: float) -> dict:
        """:meth:`run`'s record as ``{name: numpy array}``, as
        :meth:`lanekeep.system.cosim.CoSimulation.run_columns` gives it (a sweep's worker
        runs either master)."""
        df = self.run(stop_time)
        return {c: df[c].to_numpy() for c in df.columns}



def simulate_system3(controller, plant, stop_time: float = 20.0, *, dt: float = 0.04,
                     controller_parameters: Mapping | None = None,
                     plant_parameters: Mapping | None = None,
                     record: list[str] | None = None):
    """One call: couple the FMI 3.0 pair, run to ``stop_time``, return the record."""
    with CoSimulation3(controller, plant, controller_parameters=controller_parameters,
                       plant_parameters=plant_parameters, dt=dt, record=record) as sim:
        return sim.run(stop_time)


def fmi_version(fmu: Path) -> str:
    """The fmiVersion of an FMU file ("2.0", "3.0")."""
    from fmpy import read_model_description

    return read_model_description(str(fmu), validate=False).fmiVersion
