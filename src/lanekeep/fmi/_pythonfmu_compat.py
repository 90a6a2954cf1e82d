"""Every workaround for pythonfmu 0.7 (0.7.0 .. 0.7.x), in one place, with the defect.

The loader's C side (``native/fmi_loader.c``) holds the workarounds that must run
before or outside Python; each is listed here too, so this module is the one index.

Python side
-----------
``escape_log`` / ``unescape_log``
    pythonfmu 0.7 hands a slave's log message to the host's logger as its printf
    *format*, with no arguments: a ``%`` in the text is a conversion in a C host (and
    undefined behaviour). The slaves escape ``%`` as ``%%``; a Python host (FMPy's
    logger gets the raw format) undoes it.
``never_raise``
    An exception escaping a callback (``do_step``, setters, state functions) is turned
    into fmi2Fatal by pythonfmu 0.7, which then frees the instance twice. The slave's
    entry points catch everything, KeyboardInterrupt included (a Ctrl-C delivered while
    the host's main thread runs the slave), and refuse the call instead.
``state_from_bytes``
    ``Fmi2Slave._fmu_state_from_bytes`` raises on bytes that are not a state (fmi2Fatal);
    wrapped, they become a state that ``fmi2SetFMUstate`` refuses with the reason.
``GLOBALS_RESERVE`` (in each slave script, ``reserve_globals`` here)
    pythonfmu 0.7's ``findClass`` calls Py_DECREF on the *borrowed* dict of the slave
    module at every instantiation; after a few instances the module's globals are
    freed while in use. The loader gives the reference back after each instantiation
    (``compensate_findclass_decref``); a tuple of references in the module keeps the
    count above zero in between and covers hosts without the loader.
``sys.modules`` path (inline in each slave script, before any lanekeep import)
    In a Python host several FMUs share one interpreter and pythonfmu 0.7 imports each
    slave script with its own ``resources`` first on ``sys.path``: ``lanekeep`` stays
    the first FMU's copy, whose folder the host may delete. The script appends its own
    copy to ``lanekeep.__path__``.
``preflight``
    pythonfmu 0.7 imports the slave module inside ``fmi2Instantiate`` and, when that
    fails (numpy missing), returns NULL with nothing logged. ``preflight`` checks what
    the slave needs first, and hands the reason to the loader (``lanekeep_report``),
    which logs it with fmi2Error. In a C host it also restricts ``sys.path`` to the
    standard library, the recorded (or ``LANEKEEP_PYTHONPATH``) site-packages and the
    FMU's resources, and checks numpy/scipy against the versions recorded at build.

C side (fmi_loader.c)
---------------------
* pythonfmu 0.7's export library does not link libpython (``undefined symbol:
  _Py_NoneStruct`` in a native host): the loader loads libpython RTLD_GLOBAL and starts
  the interpreter itself, checking the Python home first (a wrong home ends the process
  in ``init_fs_encoding``), and never finalises it (pythonfmu would, from a static
  destructor after the extension modules are unloaded: a crash at exit).
* pythonfmu 0.7 returns fmi2OK for every setter whatever the slave decided: the
  loader reads the slave's refusal flag and returns fmi2Discard (fmi2Error for a state).
* pythonfmu 0.7 raises (fmi2Fatal, double free) on a value reference that does not
  exist or has another type, on a NULL array, a non-UTF-8 string, a NULL state: the
  loader refuses them with fmi2Error before Python sees them.
* pythonfmu 0.7 dereferences a NULL slave class when the resource URI is not
  ``file:///<this FMU>/resources`` (SIGSEGV): the loader checks the URI and passes the
  canonical form.
* pythonfmu 0.7 copies ``size`` bytes in ``fmi2SerializeFMUstate`` from a buffer of the
  state's size (an over-read when the host's buffer is larger): the loader copies only
  the state's bytes.
* pythonfmu 0.7 accepts Model Exchange, calls in any FMI state, a GUID of another FMU,
  and forwards messages only while logging is on: the loader refuses Model Exchange, a
  wrong GUID and wrong-state calls, and logs warnings and errors whatever ``loggingOn``
  says.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PYTHONFMU_VERSIONS = "0.7"


# ------------------------------------------------------------------ log text
def escape_log(text: str) -> str:
    """The text as pythonfmu 0.7 must pass it: a printf format without conversions."""
    return text.replace("%", "%%")


def unescape_log(text: str) -> str:
    """What a Python host (which receives the format) shows: ``%%`` back to ``%``."""
    return text.replace("%%", "%")


# ------------------------------------------------------------------ states
def state_from_bytes(parse, data: bytes) -> dict:
    """``parse(data)``, or a state that ``fmi2SetFMUstate`` refuses with the reason."""
    try:
        return parse(data)
    except Exception as exc:    # noqa: BLE001 - pythonfmu would return fmi2Fatal
        return {"invalid": f"the serialised state cannot be read ({type(exc).__name__})"}


def reserve_globals(module_globals: dict, n: int = 1024) -> tuple:
    """References to a slave module's globals that outlive pythonfmu's extra DECREFs."""
    return (module_globals,) * n


# ------------------------------------------------------------------ preflight
def _cfg(resources: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    try:
        text = (resources / "lanekeep_python.cfg").read_text(encoding="utf-8")
    except OSError:
        return out
    for line in text.splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            k, v = line.split("=", 1)
            out[k.strip()] = v.strip()
    return out


def report(resources: Path, model_identifier: str, message: str) -> None:
    """Hand ``message`` to the FMU's loader, which logs it with fmi2Error."""
    import ctypes

    lib = resources.parent / "binaries" / "linux64" / f"{model_identifier}.so"
    try:
        fn = ctypes.CDLL(str(lib), mode=os.RTLD_NOLOAD | os.RTLD_LOCAL).lanekeep_report
    except (OSError, AttributeError):
        sys.stderr.write(f"{model_identifier}: {message}\n")
        return
    fn.argtypes = [ctypes.c_char_p]
    fn.restype = ctypes.c_int
    fn(message.encode("utf-8", "replace")[:1000])


def embedded() -> bool:
    """True when the lanekeep loader started this interpreter (a C host)."""
    return os.environ.get("LANEKEEP_EMBEDDED") == "1"


def allowed_path(cfg: dict[str, str], resources: Path) -> list[str]:
    """``sys.path`` of a C host: the standard library of the running Python, the
    recorded (or LANEKEEP_PYTHONPATH) site-packages, the FMU's resources."""
    configured = os.environ.get("LANEKEEP_PYTHONPATH") or cfg.get("path", "")
    site = [p for p in configured.split(":") if p]
    std = [p for p in sys.path if p and ("site-packages" not in p and "dist-packages" not in p)
           and Path(p).resolve() != resources.resolve()]
    return [str(resources)] + std + site


def preflight(resources: str | os.PathLike, model_identifier: str) -> None:
    """Check, before the slave is imported, that what it needs is there.

    Raises
    ------
    ImportError
        With the reason, which the loader also logs (fmi2Error) whatever ``loggingOn``
        says: numpy or scipy not importable from the allowed paths, or of another major
        version than the FMU was built with.
    """
    resources = Path(resources)
    cfg = _cfg(resources)
    if embedded():
        sys.path[:] = list(dict.fromkeys(allowed_path(cfg, resources)))
        searched = os.environ.get("LANEKEEP_PYTHONPATH") or cfg.get("path", "")
    else:
        extra = [p for p in os.environ.get("LANEKEEP_PYTHONPATH", "").split(":") if p]
        sys.path.extend(p for p in extra if p not in sys.path)
        searched = ":".join(p for p in sys.path if p) or "an empty sys.path"
    problems = []
    for name in ("numpy", "scipy"):
        try:
            mod = __import__(name)
        except ImportError as exc:
            problems.append(f"{name} cannot be imported ({exc.__class__.__name__}: {exc}); "
                            f"searched {searched or 'no site-packages'}; set "
                            f"LANEKEEP_PYTHONPATH to a site-packages "
                            f"with {name} {cfg.get(name, '')}".rstrip())
            continue
        want = cfg.get(name)
        have = getattr(mod, "__version__", "?")
        if want and want.split(".")[0] != have.split(".")[0]:
            problems.append(f"{name} {have} found, the FMU was built with {want} (another "
                            "major version)")
    if problems:
        message = "; ".join(problems)
        report(resources, model_identifier, message)
        raise ImportError(message)
