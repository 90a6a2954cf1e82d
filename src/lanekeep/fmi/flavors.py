"""The two flavors of the FMUs, built side by side; the native one is the product.

=========== =============================================== ==================================
flavor      files (``dist/``)                               what the target needs
=========== =============================================== ==================================
``native``  ``LaneKeepingController.fmu``,                  the C runtime only (libc/libm,
            ``BicyclePlant.fmu``                            UCRT, libSystem); or a C99
                                                            compiler for ``sources/``
``python``  ``python/LaneKeepingController.fmu``,           CPython with numpy and scipy
            ``python/BicyclePlant.fmu``                     (pythonfmu; linux64 loader)
=========== =============================================== ==================================

Both flavors of a model carry the same modelIdentifier, variable table and value references,
so an SSP, the orchestrator or a host swaps one for the other by file name alone.

The SSP package (:func:`lanekeep.study.cases.pack_flavors`) binds the native pair in its SSD
(``resources/<model>.fmu``, what libcosim, FMPy's ``simulate_ssp`` and every other SSP tool
run) and carries the pythonfmu pair under ``resources/python/<model>.fmu``;
:func:`lanekeep.system.ssp.run_ssp` with ``flavor="python"`` runs those instead.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from lanekeep.errors import BuildError, ParameterError

#: The flavors, the product one first.
FLAVORS: tuple[str, ...] = ("native", "python")
#: Where a flavor's FMUs sit relative to the native ones (dist/ and the SSP's resources/).
FLAVOR_DIRS: dict[str, str] = {"native": "", "python": "python"}
#: Component name -> model (FMU file stem).
MODELS: dict[str, str] = {"controller": "LaneKeepingController", "plant": "BicyclePlant"}


def check_flavor(flavor: str) -> str:
    """``flavor`` if it is one of :data:`FLAVORS`, else :class:`ParameterError`."""
    if flavor not in FLAVORS:
        raise ParameterError(f"unknown FMU flavor {flavor!r}; valid: {', '.join(FLAVORS)}")
    return flavor


def flavor_path(folder: Path, component: str, flavor: str = "native") -> Path:
    """``folder/[python/]<model>.fmu`` of ``component`` ("controller" or "plant")."""
    sub = FLAVOR_DIRS[check_flavor(flavor)]
    base = Path(folder) / sub if sub else Path(folder)
    return base / f"{MODELS[component]}.fmu"


def cross_available() -> bool:
    """Whether the ``ziglang`` package is importable (so every platform can be built).

    ``LANEKEEP_NATIVE_CROSS=0`` forces the linux64-only build with the system ``cc``."""
    if os.environ.get("LANEKEEP_NATIVE_CROSS", "") == "0":
        return False
    return importlib.util.find_spec("ziglang") is not None


def build_native_pair(out_dir: Path, *, cross: bool | None = None) -> dict[str, Path]:
    """The native controller and plant FMUs in ``out_dir``.

    Parameters
    ----------
    cross : bool, optional
        Build linux64 (glibc 2.17), win64 and darwin64 (universal) with zig; default: when
        :func:`cross_available`, otherwise linux64 only with the system ``cc``.
    """
    from lanekeep.fmi.native_build import (
        NativeBuildError,
        build_native_controller,
        build_native_plant,
    )

    if cross is None:
        cross = cross_available()
    try:
        return {"controller": build_native_controller(Path(out_dir), cross=cross),
                "plant": build_native_plant(Path(out_dir), cross=cross)}
    except NativeBuildError as exc:
        raise BuildError(f"native FMU build failed: {exc}") from exc


def build_python_pair(out_dir: Path, project_root: Path) -> dict[str, Path]:
    """The pythonfmu controller and plant FMUs in ``out_dir`` (same file names)."""
    from lanekeep.fmi.build import build_all

    return build_all(Path(out_dir), Path(project_root))


def build_flavors(out_dir: Path, project_root: Path, *, cross: bool | None = None,
                  flavors: tuple[str, ...] = FLAVORS) -> dict[str, dict[str, Path]]:
    """Both flavors: native in ``out_dir``, pythonfmu in ``out_dir/python``.

    Returns
    -------
    dict
        flavor -> {"controller": path, "plant": path}.
    """
    out: dict[str, dict[str, Path]] = {}
    for flavor in map(check_flavor, flavors):
        folder = Path(out_dir) / FLAVOR_DIRS[flavor]
        out[flavor] = build_native_pair(folder, cross=cross) if flavor == "native" else \
            build_python_pair(folder, project_root)
    return out


def ssp_extra_entries(built: dict[str, dict[str, Path]]) -> dict[str, bytes]:
    """The SSP entries of the non-native flavors: ``resources/python/<model>.fmu``."""
    entries = {}
    for flavor, pair in built.items():
        if flavor == "native":
            continue
        for comp, path in pair.items():
            entries[f"resources/{FLAVOR_DIRS[flavor]}/{MODELS[comp]}.fmu"] = \
                Path(path).read_bytes()
    return entries


def flavor_source(source: str, flavor: str) -> str:
    """An SSD component source (``resources/<model>.fmu``) for ``flavor``."""
    sub = FLAVOR_DIRS[check_flavor(flavor)]
    if not sub:
        return source
    head, _, name = source.rpartition("/")
    return f"{head}/{sub}/{name}" if head else f"{sub}/{name}"
