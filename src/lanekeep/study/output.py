"""An output folder that is written completely or left as it was.

The commands that write several files (``lanekeep paper``, ``export``) compute into a
hidden staging folder inside the output folder and move the results into place only when
everything succeeded. On a refusal or an error (a bad argument found late, a package
refused halfway, Ctrl-C) the staging folder is removed, and so are the output folder and
the parents that the command created: the output folder is as it was. Nothing is written
outside it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

STAGING_PREFIX = ".lanekeep-staging-"


def _missing_parents(out: Path) -> list[Path]:
    """``out`` and its ancestors that do not exist yet, deepest first."""
    missing = []
    p = out
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _move_into(stage: Path, out: Path) -> None:
    """Move every entry of ``stage`` to ``out``, replacing what has its name."""
    old = stage / ".replaced"
    old.mkdir()
    for item in sorted(stage.iterdir()):
        if item == old:
            continue
        dst = out / item.name
        if dst.is_dir() and not dst.is_symlink():
            os.replace(dst, old / item.name)          # a folder of a previous run
        os.replace(item, dst)
    shutil.rmtree(old)


@contextmanager
def staged(out: str | os.PathLike) -> Iterator[Path]:
    """A folder to write a command's results into, moved into ``out`` on success.

    Parameters
    ----------
    out : path-like
        The output folder; created if needed (with its parents).

    Yields
    ------
    Path
        The staging folder (inside ``out``). Write results there under the names they
        are to have in ``out``; an entry replaces the one of that name in ``out``.

    Raises
    ------
    NotADirectoryError
        ``out`` exists and is not a folder (nothing is written).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"the output folder {out} exists and is not a folder")
    created = _missing_parents(out)
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
    try:
        yield stage
        _move_into(stage, out)
        stage.rmdir()
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        for p in created:                              # deepest first
            try:
                p.rmdir()
            except OSError:
                break
        raise
