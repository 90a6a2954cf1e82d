"""Writing a run's record as CSV: fast, whole or not at all.

A record is a table of numpy columns (a DataFrame, or ``{name: array}`` as
:meth:`~lanekeep.system.cosim.CoSimulation.run_columns` gives). Its text is pandas'
``to_csv``'s: each float in its shortest round-trip form (``repr``), NaN as an empty
field, booleans as ``True``/``False``. Up to :data:`LARGE_ROWS` rows it is formatted
column-wise with ``repr`` (no import; 3-4 times faster than ``to_csv``); a longer record
(a 65,000 s run has 1.6 M rows: 98 s with pandas) goes through pyarrow's C++ writer when
pyarrow is installed (about 9 times faster than pandas), which spells the same numbers
without a trailing ``.0`` (``20`` for 20.0): the values read back are the same doubles.

The file appears under its name only once complete: the rows go to a temporary file
beside it (``<name>.tmp``), renamed at the end (an atomic replace on POSIX and Windows).
While it writes, Ctrl-C is held (:func:`~lanekeep.system.interrupt.deferred_sigint`) and
looked at between chunks of rows: a Ctrl-C there stops the write, removes the temporary
file and raises :class:`WriteInterrupted`. So an interrupted write leaves no file, never a
truncated one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: rows per chunk: at most about 0.1 s of writing, so a Ctrl-C is answered at once
CHUNK_ROWS = 65536
#: records longer than this are written by pyarrow when it is installed
LARGE_ROWS = 100_000


class WriteInterrupted(KeyboardInterrupt):
    """Ctrl-C while a CSV was written: the temporary file is removed, ``path`` untouched."""

    def __init__(self, path: Path) -> None:
        super().__init__(f"interrupted while writing {path}: it was not written")
        self.path = path


def _columns(table) -> dict[str, Any]:
    """``{name: numpy array}`` of a DataFrame or a mapping of columns."""
    if isinstance(table, Mapping):
        return dict(table)
    return {str(c): table[c].to_numpy() for c in table.columns}


def _text(col) -> list[str]:
    """pandas' text of a column's values."""
    if col.dtype.kind == "f":
        return ["" if math.isnan(x) else repr(x) for x in col.tolist()]
    return list(map(repr, col.tolist()))


def _write_repr(cols: dict, start: int, stop: int, fh) -> None:
    text = [_text(c[start:stop]) for c in cols.values()]
    fh.write("\n".join(map(",".join, zip(*text))) + "\n")


def _arrow_writer():
    """A chunk writer through pyarrow's CSV writer, or None without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        return None
    import numpy as np

    opts = pacsv.WriteOptions(include_header=False, quoting_style="none")

    def write(cols: dict, start: int, stop: int, fh) -> None:
        arrays = {}
        for name, col in cols.items():
            part = col[start:stop]
            arrays[name] = (pa.array(np.where(part, "True", "False")) if part.dtype == bool
                            else pa.array(part, from_pandas=True))    # NaN: an empty field
        buf = pa.BufferOutputStream()
        pacsv.write_csv(pa.table(arrays), buf, write_options=opts)
        fh.write(buf.getvalue().to_pybytes().decode())
    return write


def write_csv(table, path: str | os.PathLike, chunk_rows: int = CHUNK_ROWS) -> Path:
    """Write ``table`` (no index) to ``path`` as CSV, completely or not at all.

    Parameters
    ----------
    table : DataFrame or mapping of str to 1-D numpy arrays
        The record (columns of one length); names must not hold a comma, a quote or a
        line break.
    path : path-like
        The file; its folder must exist. Replaced only once the new file is complete.
    chunk_rows : int
        Rows written between two looks at Ctrl-C.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    WriteInterrupted
        Ctrl-C arrived during the write: nothing is left of it, ``path`` is as it was.
    OSError
        The file cannot be written (the temporary file is removed).
    """
    from lanekeep.system.atomic import replacing
    from lanekeep.system.interrupt import deferred_sigint

    cols = _columns(table)
    rows = len(next(iter(cols.values()))) if cols else 0
    write = (_arrow_writer() if rows > LARGE_ROWS else None) or _write_repr
    path = Path(path)
    with replacing(path) as tmp, deferred_sigint() as sig, \
            open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(cols) + "\n")
        for start in range(0, rows, chunk_rows):
            if sig.pending:
                raise WriteInterrupted(path)
            write(cols, start, min(start + chunk_rows, rows), fh)
        if sig.pending:
            raise WriteInterrupted(path)
    return path
