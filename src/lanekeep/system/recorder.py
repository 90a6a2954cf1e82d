"""The orchestrator's per-step record, read through preallocated ctypes arrays.

:class:`Recorder` groups the recorded variables by FMU and type once, then reads each group
per step with ONE call of the FMU's own ``fmi2GetReal``/``fmi2GetInteger``/
``fmi2GetBoolean`` into a fixed buffer: no value-reference list, no ctypes array and no
FMPy call wrapper per step (for the native pair those were most of the run time:
bench/cosim.py). The values are those FMPy's ``getReal``/``getInteger``/``getBoolean``
return (``list`` of the same ctypes array), so a record is unchanged; a status above
fmi2Warning raises FMPy's ``FMICallException`` as FMPy's wrappers do.
"""

from __future__ import annotations

from typing import Any

_TYPES = ("Real", "Integer", "Enumeration", "Boolean")


class Recorder:
    """Reads ``rec`` (a list of (FMUInstance, variable name), the record's column order)."""

    def __init__(self, rec: list[tuple[Any, str]]) -> None:
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

        ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Enumeration": fmi2Integer,
                 "Boolean": fmi2Boolean}
        fname = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger",
                 "Enumeration": "fmi2GetInteger", "Boolean": "fmi2GetBoolean"}
        groups: dict[tuple[int, str], tuple[Any, list[int], list[int]]] = {}
        self.slow: list[tuple[int, Any, str]] = []      # Strings: through FMPy
        for col, (fmu, name) in enumerate(rec, start=1):
            var = fmu.vars[name]
            if var.type not in _TYPES:
                self.slow.append((col, fmu, name))
                continue
            key = (id(fmu), var.type)
            g = groups.setdefault(key, (fmu, [], []))
            g[1].append(var.valueReference)
            g[2].append(col)
        self.n = len(rec) + 1
        self.groups = []
        for (_, t), (fmu, vrs, cols) in groups.items():
            n = len(vrs)
            self.groups.append((getattr(fmu.slave.dll, fname[t]), fmu.slave.component,
                                (fmi2ValueReference * n)(*vrs), n, (ctype[t] * n)(), cols,
                                fname[t]))

    # -- a whole run: a preallocated table, one FMI call per group and step -------
    def allocate(self, rows: int) -> None:
        """Preallocate the table of a run of ``rows`` records (see :meth:`record`)."""
        import ctypes

        import numpy as np

        if self.slow:
            raise ValueError("String variables are recorded through FMPy only")
        self.rows = rows
        self.times = np.empty(rows)
        self.table = []
        for fn, comp, vr, n, buf, cols, name in self.groups:
            ctype = buf._type_
            arr = np.zeros((rows, n), dtype=np.float64 if ctype is ctypes.c_double
                           else np.int32)
            ptr = ctypes.POINTER(ctype)()               # the output argument; its address
            slot = ctypes.c_void_p.from_buffer(ptr)     # is moved to row k in place
            self.table.append((fn, comp, vr, n, ptr, slot, arr.ctypes.data,
                               ctypes.sizeof(ctype) * n, arr, cols, name))

    def record(self, k: int, t: float) -> None:
        """Read record ``k`` (time ``t``) straight into row ``k`` of the table."""
        self.times[k] = t
        for fn, comp, vr, n, ptr, slot, base, stride, _, _, name in self.table:
            slot.value = base + k * stride
            status = fn(comp, vr, n, ptr)
            if status > 1:
                from fmpy.fmi1 import FMICallException
                raise FMICallException(function=name, status=status)

    def columns(self, count: int) -> dict:
        """The first ``count`` records as columns in the record's order (``"time"`` first;
        Integer and Boolean as int64, the values FMPy's getters return)."""
        import numpy as np

        out: dict[int, np.ndarray] = {0: self.times[:count].copy()}
        for *_, arr, cols, _ in self.table:
            for j, col in enumerate(cols):
                c = arr[:count, j]
                out[col] = c.copy() if arr.dtype == np.float64 else c.astype(np.int64)
        return {k: out[k] for k in sorted(out)}

    def row(self, t: float) -> list:
        """``[t, value, ...]`` in the record's order."""
        row: list = [None] * self.n
        row[0] = t
        for fn, comp, vr, n, buf, cols, name in self.groups:
            status = fn(comp, vr, n, buf)
            if status > 1:
                from fmpy.fmi1 import FMICallException
                raise FMICallException(function=name, status=status)
            for col, v in zip(cols, buf):
                row[col] = v
        for col, fmu, name in self.slow:
            row[col] = fmu.get([name])[0]
        return row
