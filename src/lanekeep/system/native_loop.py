"""The orchestrator's step loop in C: ``step_loop.c``, compiled once per process, via ctypes.

:meth:`lanekeep.system.cosim.CoSimulation.run` makes 11 FMI calls per communication step;
with the native FMUs the Python around those calls (about 10 µs a step) cost more than the
FMUs' own work. :func:`library` compiles ``step_loop.c`` (beside this module) with the
system's C compiler (``$CC``, else ``cc``), or with zig's (the pinned ``ziglang`` package)
when there is none, into a temporary folder, loads it and removes the folder; the loop then
runs a chunk of steps per call, with the same FMI functions (the pointers FMPy resolved),
in the same order, with the same arguments, into the recorder's table, so its record is
the Python loop's bit for bit (``tests/test_cosim_loop.py``).

The same library holds ``lk_log``, an FMI 2.0 logger that formats each message with its
variadic arguments (which a ctypes callback cannot read) into a buffer of the instance's
(:class:`MessageLog`); :class:`~lanekeep.system.cosim.FMUInstance` drains it when its
messages are read, so an FMU's messages cost no Python call each.

Degraded mode: when the loop cannot be compiled or loaded, :func:`library` logs the reason
once (a warning) and returns None; :class:`~lanekeep.system.cosim.CoSimulation` then runs
its Python loop, with the same results, slower (``loop="native"`` refuses instead).
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

from lanekeep.system.fmu_checks import shared_library_suffix

log = logging.getLogger(__name__)

SOURCE = Path(__file__).with_name("step_loop.c")
#: C99, warnings on, FMA contraction off (``t0 + k*dt`` as Python computes it)
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-fPIC", "-ffp-contract=off")

_GET = ctypes.c_void_p          # function pointers travel as addresses
_VR = ctypes.POINTER(ctypes.c_uint)


class LkTransfer(ctypes.Structure):
    _fields_ = [("get", _GET), ("src", ctypes.c_void_p), ("src_vr", _VR),
                ("set", _GET), ("dst", ctypes.c_void_p), ("dst_vr", _VR),
                ("n", ctypes.c_size_t), ("buf", ctypes.POINTER(ctypes.c_double))]


class LkGroup(ctypes.Structure):
    _fields_ = [("get_real", _GET), ("get_int", _GET), ("comp", ctypes.c_void_p),
                ("vr", _VR), ("n", ctypes.c_size_t), ("base", ctypes.c_void_p),
                ("stride", ctypes.c_size_t)]


class LkLoop(ctypes.Structure):
    _fields_ = [("into_ctrl", LkTransfer), ("into_plant", LkTransfer),
                ("ctrl_step", _GET), ("plant_step", _GET),
                ("ctrl", ctypes.c_void_p), ("plant", ctypes.c_void_p),
                ("groups", ctypes.POINTER(LkGroup)), ("n_groups", ctypes.c_size_t),
                ("times", ctypes.c_void_p), ("t0", ctypes.c_double), ("dt", ctypes.c_double),
                ("k0", ctypes.c_longlong), ("n", ctypes.c_longlong),
                ("gauss_seidel", ctypes.c_int),
                ("written", ctypes.c_longlong), ("plant_steps", ctypes.c_longlong),
                ("failed_call", ctypes.c_int), ("failed_group", ctypes.c_int),
                ("status", ctypes.c_int)]


class LkLog(ctypes.Structure):
    _fields_ = [("buf", ctypes.c_void_p), ("len", ctypes.c_size_t), ("cap", ctypes.c_size_t),
                ("lost", ctypes.c_size_t)]


class MessageLog:
    """An FMU's messages, collected in C by ``lk_log`` (its ``componentEnvironment`` is this
    log's buffer) and read with :meth:`take`.

    Parameters
    ----------
    lib : ctypes.CDLL
        The loaded library (:func:`library`).
    """

    def __init__(self, lib: ctypes.CDLL) -> None:
        self._lib = lib
        self._log = LkLog()
        self.environment = ctypes.cast(ctypes.pointer(self._log), ctypes.c_void_p)
        self.logger = _address(lib.lk_log)

    def take(self) -> list[tuple[int, str]]:
        """The messages since the last call, ``(status, text)`` each, oldest first (one more,
        a warning, says how many found no memory)."""
        log = self._log
        out: list[tuple[int, str]] = []
        if log.len:
            data = ctypes.string_at(log.buf, log.len).decode("utf-8", "replace")
            log.len = 0
            out = [(ord(r[0]) - 48, r[1:]) for r in data.split("\0")[:-1]]
        if log.lost:
            out.append((1, f"{log.lost} messages of this FMU could not be kept (no memory)"))
            log.lost = 0
        return out

    def free(self) -> None:
        """Return the buffer's memory (after fmi2FreeInstance: the FMU logs no more)."""
        self._lib.lk_log_free(ctypes.byref(self._log))


#: ``failed_call`` -> the FMI function that returned above fmi2Warning (LK_CALL_* of the C)
CALLS = {1: "fmi2GetReal", 2: "fmi2SetReal", 3: "fmi2DoStep", 4: "fmi2GetReal",
         5: "fmi2SetReal", 6: "fmi2DoStep"}
RECORD_CALL = 7

_LOCK = threading.Lock()
_STATE: dict = {}               # "lib": the loaded library or None, "why": the reason


def compiler() -> list[str] | None:
    """The C compiler command: ``$CC``, ``cc``, or zig's; None when there is none."""
    cc = os.environ.get("CC") or "cc"
    if shutil.which(cc):
        return [cc]
    from lanekeep.fmi.native_cross import NativeBuildError, zig_cc
    try:
        return zig_cc()
    except NativeBuildError:       # no ziglang: no compiler
        return None


def _declare(lib: ctypes.CDLL) -> ctypes.CDLL:
    lib.lk_run.argtypes = [ctypes.POINTER(LkLoop), ctypes.c_longlong, ctypes.c_longlong]
    lib.lk_run.restype = ctypes.c_longlong
    lib.lk_log_free.argtypes = [ctypes.POINTER(LkLog)]
    lib.lk_log_free.restype = None
    return lib


def prebuilt() -> ctypes.CDLL | None:
    """The loop built at install (``setup.py``: ``_step_loop<suffix>`` beside this module),
    if it was built from the source that is here now; else None."""
    import hashlib
    from importlib.machinery import EXTENSION_SUFFIXES

    want = hashlib.sha256(SOURCE.read_bytes()).hexdigest().encode()
    for suffix in EXTENSION_SUFFIXES:
        path = Path(__file__).with_name("_step_loop" + suffix)
        if not path.is_file():
            continue
        try:
            lib = ctypes.CDLL(str(path))
            lib.lk_source_sha256.restype = ctypes.c_char_p
            if lib.lk_source_sha256() == want:
                return _declare(lib)
        except (OSError, AttributeError):
            pass
        log.info("%s was built from another step_loop.c: compiling the loop", path.name)
    return None


def _build() -> ctypes.CDLL:
    cmd = compiler()
    if cmd is None:
        raise OSError("no C compiler ($CC, cc or the ziglang package)")
    tmp = tempfile.mkdtemp(prefix="lanekeep_loop_")
    try:
        out = os.path.join(tmp, "lanekeep_step_loop" + shared_library_suffix())
        res = subprocess.run([*cmd, *CFLAGS, "-shared", "-o", out, str(SOURCE)],
                             capture_output=True, text=True, timeout=300)
        if res.returncode != 0:
            raise OSError(f"{' '.join(cmd)} failed: {res.stderr.strip()[:300]}")
        return _declare(ctypes.CDLL(out))
    finally:
        # a loaded library stays mapped without its file; Windows keeps the file locked,
        # and the folder is then left to the system's temporary-file cleanup
        shutil.rmtree(tmp, ignore_errors=True)


def library() -> ctypes.CDLL | None:
    """The compiled loop: the one built at install (:func:`prebuilt`), else compiled at the
    first call of this process; or None with the reason logged once: the caller then runs
    the Python loop."""
    with _LOCK:
        if "lib" not in _STATE:
            try:
                _STATE["lib"], _STATE["why"] = prebuilt() or _build(), ""
            except (OSError, subprocess.SubprocessError) as exc:
                _STATE["lib"], _STATE["why"] = None, str(exc)
                log.warning("the C step loop is not available (%s): co-simulations run the "
                            "Python loop, with the same results, slower", exc)
        return _STATE["lib"]


def unavailable_reason() -> str:
    """Why :func:`library` returned None ("" when it did not, or was not called)."""
    return _STATE.get("why", "")


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value or 0


def _transfer(raw: tuple) -> LkTransfer:
    src, vr_src, n, buf, get, dst, vr_dst, set_ = raw
    return LkTransfer(_address(get), src, ctypes.cast(vr_src, _VR), _address(set_), dst,
                      ctypes.cast(vr_dst, _VR), n, ctypes.cast(buf, ctypes.POINTER(
                          ctypes.c_double)))


def make_loop(sim, n: int) -> tuple[LkLoop, list[str]]:
    """The C loop's arguments for the next ``n`` plant steps of ``sim`` (a
    :class:`~lanekeep.system.cosim.CoSimulation` whose recorder holds a table of n + 1
    records): ``(loop, the record groups' FMI function names)``. The loop holds its group
    array (ctypes keeps what a pointer field is given)."""
    rec = sim._recorder
    groups = (LkGroup * max(1, len(rec.table)))()
    names = []
    for g, (fn, comp, vr, count, _, _, base, stride, arr, _, name) in enumerate(rec.table):
        real = arr.dtype.kind == "f"
        groups[g] = LkGroup(_address(fn) if real else None, None if real else _address(fn),
                            comp, ctypes.cast(vr, _VR), count, base, stride)
        names.append(name)
    loop = LkLoop()
    loop.into_ctrl = _transfer(sim._into["controller"].raw())
    loop.into_plant = _transfer(sim._into["plant"].raw())
    loop.ctrl_step = _address(sim.ctrl.slave.dll.fmi2DoStep)
    loop.plant_step = _address(sim.plant.slave.dll.fmi2DoStep)
    loop.ctrl, loop.plant = sim.ctrl.slave.component, sim.plant.slave.component
    loop.groups, loop.n_groups = groups, len(rec.table)
    loop.times = rec.times.ctypes.data
    loop.t0, loop.dt, loop.k0, loop.n = sim.t0, sim.dt, sim.k, n
    loop.gauss_seidel = int(sim.algorithm == "gauss-seidel")
    return loop, names
