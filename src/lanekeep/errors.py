"""Error classes and argument checks shared by the library.

Every check names the parameter, the range it must lie in and the value given,
in the manner of python-control's ``ControlArgument``/``ControlDimension``.
"""

from __future__ import annotations

import math
import numbers
from typing import Any


class LanekeepError(Exception):
    """Base class of the errors raised by lanekeep."""


class ParameterError(LanekeepError, ValueError):
    """A parameter lies outside its allowed range."""


class DimensionError(LanekeepError, ValueError):
    """An array argument has the wrong shape."""


class DesignError(LanekeepError, ValueError):
    """A gain design is impossible (e.g. the pair (A, B) is not stabilisable)."""


class ArchiveError(LanekeepError, ValueError):
    """An archive (FMU, SSP) or XML document is unsafe or malformed."""


class SSPError(LanekeepError, ValueError):
    """An SSP (or one of its files) is invalid; the message lists the problems."""


class FileFormatError(LanekeepError, ValueError):
    """A data file (CSV table, Parquet results) cannot be read as what it must be."""


class BuildError(LanekeepError, RuntimeError):
    """An FMU could not be built (no compiler, pythonfmu failed, ...)."""


class CosimError(LanekeepError, RuntimeError):
    """An FMU refused a call during a co-simulation.

    ``partial`` holds what was recorded up to the refused step (a DataFrame, or None).
    """

    def __init__(self, message: str, partial=None) -> None:
        super().__init__(message)
        self.partial = partial


class Interrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C at a communication point; ``partial`` holds the record.

    A KeyboardInterrupt (so anything that handles Ctrl-C still does), raised by the
    master between FMI calls, never inside one.
    """

    def __init__(self, message: str, partial=None) -> None:
        super().__init__(message)
        self.partial = partial


def check_time(name: str, value, *, allow_none: bool = False):
    """``value`` as a finite float > 0 (s), or ParameterError naming ``name``."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be a number of seconds, got {value!r}")
    return check_range(f"{name} (s)", value, 0.0, 1e9, low_open=True)


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (a multi-line list joined with '; ')."""
    parts = [s.strip() for s in str(exc).splitlines() if s.strip()]
    return "; ".join(parts) or type(exc).__name__


def check_range(name: str, value: Any, low: float | None = None, high: float | None = None,
                *, low_open: bool = False, high_open: bool = False) -> float:
    """Return ``value`` as float, or raise ParameterError naming the allowed range.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : float
        Value to check; must be finite.
    low, high : float or None
        Bounds; None means unbounded on that side.
    low_open, high_open : bool
        Whether the bound itself is excluded.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a real number, got {value!r}") from None
    lo_ok = low is None or (v > low if low_open else v >= low)
    hi_ok = high is None or (v < high if high_open else v <= high)
    if not math.isfinite(v) or not (lo_ok and hi_ok):
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        interval = ("(" if low_open or low is None else "[") + f"{lo}, {hi}" + \
                   (")" if high_open or high is None else "]")
        raise ParameterError(f"{name} must lie in {interval}, got {value!r}")
    return v


def check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    """Return ``value`` as int, or raise ParameterError naming the allowed range."""
    # numpy's integer and floating scalars register as numbers.Integral / numbers.Real
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, numbers.Real) and float(value).is_integer():
            value = int(float(value))
        else:
            raise ParameterError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < low or (high is not None and v > high):
        hi = "inf" if high is None else str(high)
        raise ParameterError(f"{name} must be an integer in [{low}, {hi}], got {v}")
    return v


def check_shape(name: str, array: Any, shape: tuple[int, ...]):
    """Return ``array`` as a float ndarray of ``shape``, or raise DimensionError."""
    import numpy as np

    a = np.asarray(array, dtype=float)
    if a.shape != shape:
        raise DimensionError(f"{name} must have shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite, got {a.tolist()}")
    return a


class ManifestError(LanekeepError, ValueError):
    """A sweep's output folder holds another sweep (its manifest differs), or none."""


class SweepError(LanekeepError, RuntimeError):
    """A sweep could not finish: runs failed on the cluster after their retries."""


class SchedulerLost(SweepError):
    """The Dask scheduler of a sweep went away (killed, its machine lost) before the sweep
    ended. The rows received so far are on disk; ``--resume`` against a new scheduler runs
    the rest."""

    def __init__(self, message: str, address: str | None = None) -> None:
        super().__init__(message)
        self.address = address
