"""Files that appear whole or not at all: written beside their place, then renamed.

:func:`replacing` is the one way the package writes a result file (a CSV record, a sweep's
parts and manifest, an SSP package): the content goes to a hidden temporary in the same
folder, which replaces ``path`` with :func:`os.replace` (atomic on POSIX and Windows) only
when the writer finished without an exception; otherwise the temporary is removed and
``path`` is as it was. A reader never sees a half-written file, and an interrupted run
leaves nothing behind.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replacing(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces it when the block ends normally.

    Parameters
    ----------
    path : path-like
        The file to write; its folder must exist.

    Yields
    ------
    Path
        Where to write (``.<name>-<8 hex>.tmp`` in the same folder). The block may also
        check what it wrote and raise to discard it.

    Raises
    ------
    BaseException
        Whatever the block raised (KeyboardInterrupt included): the temporary is removed
        and ``path`` is left as it was.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}-{uuid.uuid4().hex[:8]}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
