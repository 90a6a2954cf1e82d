"""The memory a slave shares with lanekeep's native loader (``native/fmi_loader.c``).

A :class:`SharedBlock` holds

* the slave's **Real input buffer**: every Real input lives in one float64 array
  (the only copy; the slave reads it at ``fmi2DoStep``). The loader writes an
  ``fmi2SetReal`` that names inputs only straight into it, without entering
  Python, which is what a step of an FMU with 118 inputs spends most on;
* the **type and input slot** of every value reference, with which the loader
  refuses (``fmi2Error``, logged) a value reference that does not exist or names
  a variable of another type, before pythonfmu would raise and return
  ``fmi2Fatal``;
* the **refusal flag** (``last_set_refused``, value reference 0), which the
  loader reads from memory after each set and step.

The slave offers the block to the loader with ``lanekeep_attach()`` while it is
constructed (inside ``fmi2Instantiate`` or ``fmi2Reset``). The loader is found
with ``RTLD_NOLOAD``: only an already loaded library is used, nothing is loaded.
Without the loader (a host that loads pythonfmu's binary, Windows, the slave
constructed in Python) the block stays private and every call goes through
pythonfmu; the Python setters write the same buffer, so the two paths behave
alike (the tests run both).
"""

from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path

import numpy as np

from lanekeep.fmi.variables import VarSpec

MAGIC = 0x4C4B5348          # "LKSH"
VERSION = 1
TYPE_CODE = {"Real": 1, "Integer": 2, "Boolean": 3, "String": 4}


class _Block(ctypes.Structure):
    # mirrors lanekeep_shared in native/fmi_loader.c, field for field
    _fields_ = [("magic", ctypes.c_uint32), ("version", ctypes.c_uint32),
                ("refused", ctypes.c_int32), ("n_vr", ctypes.c_uint32),
                ("type_of_vr", ctypes.POINTER(ctypes.c_uint8)),
                ("slot_of_vr", ctypes.POINTER(ctypes.c_int32)),
                ("real", ctypes.POINTER(ctypes.c_double)), ("n_slots", ctypes.c_uint32)]


class SharedBlock:
    """Real input buffer, value-reference table and refusal flag of one slave.

    Parameters
    ----------
    variables : sequence of VarSpec
        The FMU's variables; value reference ``i`` is ``variables[i]``.

    Attributes
    ----------
    real : (n_inputs,) ndarray
        The Real inputs, in the order of ``variables``, started at their start values.
    slot : dict
        Name of a Real input -> its index in :attr:`real`.
    attached : bool
        True once the native loader has taken the block.
    """

    def __init__(self, variables: tuple[VarSpec, ...]) -> None:
        inputs = [s for s in variables if s.kind == "input" and s.type == "Real"]
        self.slot = {s.name: i for i, s in enumerate(inputs)}
        self.real = np.array([float(s.start or 0.0) for s in inputs], dtype=np.float64)
        self.slot_of_vr = np.array([self.slot.get(s.name, -1) if s.type == "Real" else -1
                                    for s in variables], dtype=np.int32)
        self.type_of_vr = np.array([TYPE_CODE[s.type] for s in variables], dtype=np.uint8)
        self.slots_of = {vr: int(k) for vr, k in enumerate(self.slot_of_vr) if k >= 0}
        b = _Block()
        b.magic, b.version, b.refused = MAGIC, VERSION, 0
        b.n_vr, b.n_slots = len(variables), len(inputs)
        b.type_of_vr = self.type_of_vr.ctypes.data_as(ctypes.POINTER(ctypes.c_uint8))
        b.slot_of_vr = self.slot_of_vr.ctypes.data_as(ctypes.POINTER(ctypes.c_int32))
        # an empty array still has a valid data pointer; the loader never reads past n_slots
        b.real = self.real.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.block = b
        self.attached = False

    @property
    def refused(self) -> int:
        return self.block.refused

    @refused.setter
    def refused(self, flag: int) -> None:
        self.block.refused = flag

    def attach(self, resources: str | None, model_identifier: str) -> bool:
        """Offer the block to the FMU's loader, if this process has loaded it.

        Returns True when the loader took it. Any failure leaves the block private.
        """
        library = loader_path(resources, model_identifier)
        if library is None:
            return False
        try:
            lib = ctypes.CDLL(str(library), mode=os.RTLD_NOLOAD | os.RTLD_LOCAL)
            attach = lib.lanekeep_attach
        except (OSError, AttributeError):
            return False            # not loaded here, or not lanekeep's loader
        attach.argtypes = [ctypes.POINTER(_Block)]
        attach.restype = ctypes.c_int
        self.attached = attach(ctypes.byref(self.block)) == 0
        return self.attached


def loader_path(resources: str | None, model_identifier: str) -> Path | None:
    """``binaries/linux64/<id>.so`` beside the FMU's ``resources`` folder (Linux only)."""
    if not resources or not sys.platform.startswith("linux") or not hasattr(os, "RTLD_NOLOAD"):
        return None
    return Path(resources).parent / "binaries" / "linux64" / f"{model_identifier}.so"
