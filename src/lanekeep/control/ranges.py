"""A parameter's range, written once: in its dataclass field, beside its default.

A field made with :func:`ranged` carries its closed range ``[low, high]`` (``None``: that
side unbounded) in its metadata. Everything that checks or declares the range reads it
from there:

* the library: :func:`check_ranges` in the dataclass's ``__post_init__`` (or
  ``Tuning.validate``), the messages of :func:`lanekeep.errors.check_range` /
  :func:`~lanekeep.errors.check_int`;
* the FMUs: a ``VarSpec`` row bound to the field (``field=``) declares it as its min/max
  (:func:`lanekeep.fmi.variables.with_defaults`), which both flavors' frameworks enforce;
* the native core: :mod:`lanekeep.fmi.native_codegen` writes one ``lk_*_ranges`` check per
  C struct from it, with the same messages.

A condition between fields (``v_max > v_min``, ``v_step <= v_max - v_min``) stays
hand-written, after the simple ranges, and reads a bound it needs with :func:`bound`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from lanekeep.errors import check_int, check_range

#: The metadata key of a field's range.
RANGE = "lanekeep.range"


@dataclass(frozen=True)
class Bound:
    """The range of one scalar: a ranged field, or one entry of a ranged tuple field.

    Attributes
    ----------
    path : str
        The scalar below its dataclass: ``"R"``, ``"q[0]"``, ``"stiffness[1]"``.
    name : str
        Its name in the messages: ``"R"``, ``"q_ey"``, ``"stiffness[1]"``.
    low, high : float, int or None
        The closed range; None: unbounded on that side.
    integer : bool
        An int field (checked with :func:`~lanekeep.errors.check_int`; ``low`` required).
    """

    path: str
    name: str
    low: float | int | None
    high: float | int | None
    integer: bool = False


def ranged(default: Any, low: Any, high: Any, *, names: tuple[str, ...] | None = None
           ) -> Any:
    """A dataclass field of ``default`` whose value must lie in ``[low, high]``.

    Parameters
    ----------
    default : float, int or tuple of floats
        The default (immutable).
    low, high : float, int, None, or a tuple of them
        The closed bounds; None leaves a side unbounded. For a tuple default, one bound
        for every entry or a tuple of one per entry.
    names : tuple of str, optional
        For a tuple default, the entries' names in the messages (default ``field[i]``).
    """
    if isinstance(default, tuple):
        n = len(default)
        lows = low if isinstance(low, tuple) else (low,) * n
        highs = high if isinstance(high, tuple) else (high,) * n
        if len(lows) != n or len(highs) != n or (names is not None and len(names) != n):
            raise ValueError(f"ranged{default!r}: one bound and name per entry")
        spec: Any = (tuple(zip(lows, highs)), names)
    else:
        if names is not None:
            raise ValueError("names are for tuple fields")
        spec = ((low, high), None)
    return dataclasses.field(default=default, metadata={RANGE: spec})


def bounds(cls: type) -> tuple[Bound, ...]:
    """The :class:`Bound` of every ranged scalar of the dataclass ``cls``, in field order
    (nested dataclasses are not entered: each has its own)."""
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(RANGE)
        if spec is None:
            continue
        pairs, names = spec
        if isinstance(f.default, tuple):
            for i, (lo, hi) in enumerate(pairs):
                out.append(Bound(f"{f.name}[{i}]", names[i] if names else f"{f.name}[{i}]",
                                 lo, hi))
        else:
            lo, hi = pairs
            integer = isinstance(f.default, int) and not isinstance(f.default, bool)
            if integer and lo is None:
                raise ValueError(f"{cls.__name__}.{f.name}: an int range needs a low bound")
            out.append(Bound(f.name, f.name, lo, hi, integer))
    return tuple(out)


def bound(cls: type, path: str) -> Bound:
    """The :class:`Bound` of ``path`` (``"v_max"``, ``"q[0]"``) in the dataclass ``cls``;
    KeyError when it has no range."""
    for b in bounds(cls):
        if b.path == path:
            return b
    raise KeyError(f"{cls.__name__}.{path} has no range")


def value_at(obj: Any, path: str) -> Any:
    """The scalar at ``path`` (``"R"``, ``"q[0]"``) of the dataclass instance ``obj``."""
    name, bracket, index = path.partition("[")
    value = getattr(obj, name)
    return value[int(index.rstrip("]"))] if bracket else value


def check_ranges(obj: Any) -> None:
    """Raise ParameterError for the first ranged scalar of ``obj`` (field order) outside
    its range, with the message of ``check_range`` / ``check_int``."""
    for b in bounds(type(obj)):
        value = value_at(obj, b.path)
        if b.integer:
            if b.low is None:
                raise TypeError(f"{b.path}: an integer range needs a low bound")
            check_int(b.name, value, int(b.low), None if b.high is None else int(b.high))
        else:
            check_range(b.name, value, b.low, b.high)
