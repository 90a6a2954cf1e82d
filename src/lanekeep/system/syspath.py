"""``sys.path`` hygiene for a Python process that hosts pythonfmu FMUs.

pythonfmu 0.7 imports a slave script with the instance's ``<unzip folder>/resources``
inserted first on ``sys.path`` (``fmi2Instantiate``) and never takes it off. In this
process that is harmless (``lanekeep`` is already imported, and the slave scripts extend
``lanekeep.__path__`` rather than replace it), but the entry outlives the FMU, and a
child started with multiprocessing's *spawn* method — the worker processes of a Dask
``LocalCluster`` — receives the parent's ``sys.path``. While such a folder still exists
the child imports ``lanekeep`` from the FMU's copy, which ships only the layers the
slaves need (control, world, fmi), and fails at its first study import
(``ModuleNotFoundError: No module named 'lanekeep.study'``).

:func:`forget_resources` undoes the insertion when the orchestrator frees an FMU it
extracted (:meth:`lanekeep.system.cosim.FMUInstance.close`); :func:`drop_shadows` removes
any entry that would shadow the running ``lanekeep`` before worker processes are spawned
(:func:`lanekeep.study.sweep.local_cluster`), and logs what it removed.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

log = logging.getLogger(__name__)

PACKAGE = "lanekeep"


def _resolved(entry: str) -> Path | None:
    try:
        return Path(entry or os.getcwd()).resolve()
    except (OSError, RuntimeError, ValueError):
        return None


def package_root() -> Path:
    """The folder that holds the running ``lanekeep`` package."""
    import lanekeep

    return Path(lanekeep.__file__).resolve().parents[1]


def forget_resources(unzip_folder: str | os.PathLike) -> list[str]:
    """Remove the ``sys.path`` entries pythonfmu added for an FMU extracted to
    ``unzip_folder`` (its ``resources`` folder); return them."""
    target = _resolved(os.path.join(os.fspath(unzip_folder), "resources"))
    gone = [p for p in sys.path if isinstance(p, str) and _resolved(p) == target]
    for p in gone:
        sys.path.remove(p)
    return gone


def shadows(package: str = PACKAGE) -> list[str]:
    """Entries of ``sys.path`` that come before the running package's folder and hold
    another copy of ``package``: what a spawned child would import instead."""
    root = package_root()
    out = []
    for p in sys.path:
        if not isinstance(p, str):
            continue
        where = _resolved(p)
        if where == root:
            break
        if where is not None and (where / package / "__init__.py").is_file():
            out.append(p)
    return out


def drop_shadows(package: str = PACKAGE) -> list[str]:
    """Remove :func:`shadows` from ``sys.path`` (logged with a warning); return them.

    Called before worker processes are spawned, so that they import the same
    ``lanekeep`` as this process.
    """
    gone = shadows(package)
    for p in gone:
        sys.path.remove(p)
    if gone:
        log.warning("removed %d sys.path entr%s holding another copy of %s (left by an "
                    "FMU's loader) so that worker processes import this one: %s", len(gone),
                    "y" if len(gone) == 1 else "ies", package, ", ".join(gone))
    return gone
