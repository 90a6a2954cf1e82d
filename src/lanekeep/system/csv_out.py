"""Writing a run's record as CSV: fast, whole or not at all.

A long run's record is large (a 65,000 s run has 1.6 M rows): pandas' ``to_csv`` formats
it row by row in Python (98 s for that run), pyarrow's CSV writer in C++ (about a tenth of
that, the same text for every number: each float is written in its shortest round-trip
form by both, NaN as an empty field, booleans as ``True``/``False``). :func:`write_csv`
uses pyarrow when it is installed and pandas otherwise.

The file appears under its name only once complete: the rows go to a temporary file
beside it (``<name>.tmp``), renamed at the end (an atomic replace on POSIX and Windows).
While it writes, Ctrl-C is held (:func:`~lanekeep.system.interrupt.deferred_sigint`) and
looked at between chunks of rows: a Ctrl-C there stops the write, removes the temporary
file and raises :class:`WriteInterrupted`. So an interrupted write leaves no file, never a
truncated one.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

#: rows per chunk: about 0.1 s of pyarrow's writing, so a Ctrl-C is answered at once
CHUNK_ROWS = 65536


class WriteInterrupted(KeyboardInterrupt):
    """Ctrl-C while a CSV was written: the temporary file is removed, ``path`` untouched."""

    def __init__(self, path: Path) -> None:
        super().__init__(f"interrupted while writing {path}: it was not written")
        self.path = path


def _arrow_chunk(df: pd.DataFrame):
    import pyarrow as pa

    cols = {}
    for name in df.columns:
        col = df[name].to_numpy()
        if col.dtype == bool:                          # pandas' spelling, not Arrow's
            cols[str(name)] = pa.array(np.where(col, "True", "False"))
        else:
            cols[str(name)] = pa.array(col, from_pandas=True)   # NaN: an empty field
    return pa.table(cols)


def _writer(path: Path):
    """A function writing one chunk (``header``: the first) to ``path``."""
    try:
        import pyarrow.csv as pacsv
    except ImportError:
        pacsv = None
    if pacsv is None:
        def write(chunk: pd.DataFrame, header: bool, fh) -> None:
            chunk.to_csv(fh, index=False, header=header)
        return write, "w"

    def write_arrow(chunk: pd.DataFrame, header: bool, fh) -> None:
        opts = pacsv.WriteOptions(include_header=header, quoting_style="none",
                                  quoting_header="none")
        pacsv.write_csv(_arrow_chunk(chunk), fh, write_options=opts)
    return write_arrow, "wb"


def write_csv(df: pd.DataFrame, path: str | os.PathLike,
              chunk_rows: int = CHUNK_ROWS) -> Path:
    """Write ``df`` (no index) to ``path`` as CSV, completely or not at all.

    Parameters
    ----------
    df : DataFrame
        The record; column names must not hold a comma, a quote or a line break.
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
    from lanekeep.system.interrupt import deferred_sigint

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    write, mode = _writer(path)
    done = False
    try:
        with deferred_sigint() as sig, open(tmp, mode) as fh:
            for start in range(0, max(len(df), 1), chunk_rows):
                if sig.pending:
                    raise WriteInterrupted(path)
                write(df.iloc[start:start + chunk_rows], start == 0, fh)
            if sig.pending:
                raise WriteInterrupted(path)
        os.replace(tmp, path)
        done = True
    finally:
        if not done:
            tmp.unlink(missing_ok=True)
    return path
