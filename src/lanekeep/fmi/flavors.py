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

Each flavor has its own SSP package (:func:`lanekeep.study.cases.pack_flavors`), holding
exactly the FMUs its SSDs bind (``resources/<model>.fmu``): ``dist/LaneKeeping.ssp`` the
native pair, ``dist/python/LaneKeeping.ssp`` the pythonfmu pair. So a tool that unpacks
an SSP with flattened paths finds one FMU of each name, the one it binds.
:func:`lanekeep.system.ssp.run_ssp` with ``flavor=...`` runs the package of that flavor,
the given one or its sibling (:func:`flavor_package`).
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


def flavor_package(package: Path, flavor: str) -> Path:
    """The package of ``flavor`` beside ``package`` in the layout of ``dist/``:
    ``dist/LaneKeeping.ssp`` (native) and ``dist/python/LaneKeeping.ssp``, whichever of
    the two ``package`` is."""
    package = Path(package)
    subs = {d for d in FLAVOR_DIRS.values() if d}
    root = package.parent.parent if package.parent.name in subs else package.parent
    sub = FLAVOR_DIRS[check_flavor(flavor)]
    return (root / sub if sub else root) / package.name


def fmu_flavor(fmu: Path) -> str:
    """The flavor of an FMU file: "python" when its modelDescription says it needs an
    execution tool (pythonfmu's do: CPython), else "native"."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    cs = md.coSimulation
    return "python" if cs is not None and cs.needsExecutionTool else "native"
