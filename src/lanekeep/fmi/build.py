"""Build the FMUs: pythonfmu archive, native loader, full modelDescription, same bytes.

:func:`build_fmu` runs pythonfmu's builder on a slave folder (``fmu_src/…`` or
``plant_models/…``) with the ``lanekeep`` package as project files, then rewrites
the archive:

* ``binaries/linux64/<id>.so`` becomes lanekeep's loader (``native/fmi_loader.c``,
  compiled here with the system C compiler against FMPy's FMI 2.0 headers), with
  pythonfmu's library beside it as ``pythonfmu-export.so``;
* ``resources/lanekeep_python.cfg`` records the build interpreter (libpython,
  prefix, site-packages) for native hosts;
* ``modelDescription.xml`` is written from :mod:`lanekeep.fmi.variables`: unit
  definitions with display units (deg, deg/s, km/h), Enumeration types of the modes and
  statuses, units, quantities, min/max, descriptions, causality/variability/initial,
  ModelStructure (outputs without direct feedthrough; InitialUnknowns),
  DefaultExperiment and LogCategories; author, copyright, license and a
  ``generationDateAndTime`` that is the commit's date (:func:`generation_date`);
* ``model.png`` is drawn here (:mod:`lanekeep.fmi.icons`);
* ``documentation/index.html`` is generated for this flavor
  (:mod:`lanekeep.fmi.documentation`: the folder's ``readme.md`` and the flavor's files,
  timing, statuses, enumerations and variables);
* the GUID is a hash of the content, and the zip has sorted entries and fixed
  timestamps, so the same sources and build environment give the same bytes.
"""

from __future__ import annotations

import datetime
import hashlib
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from lanekeep import __version__
from lanekeep.errors import BuildError
from lanekeep.fmi.documentation import documentation_page
from lanekeep.fmi.icons import model_icon
from lanekeep.fmi.slave import LOG_CATEGORIES
from lanekeep.fmi.variables import DISPLAY_UNITS, UNITS, VarSpec

PACKAGE_DIR = Path(__file__).resolve().parents[1]        # src/lanekeep
LOADER_SRC = Path(__file__).resolve().parent / "native" / "fmi_loader.c"
#: What of lanekeep the pythonfmu FMUs ship: the base modules and the run-time layers, not
#: sim/, system/, study/ or the CLI. Both FMUs ship the same subset: pythonfmu runs every
#: FMU of a process in one interpreter, where the first ``lanekeep`` imported serves them
#: all (a C host loading the controller first then imports the plant's slave from the
#: controller's copy), so each copy must hold both bindings.
SHIPPED_MODULES = ("__init__.py", "errors.py")
SHIPPED_LAYERS = ("control", "world", "fmi")
#: Modules of the fmi layer that only the build machine uses.
BUILD_ONLY = ("build.py", "reference.py", "native", "native_build.py", "native_cross.py",
              "binary_inspect.py", "icons.py", "documentation.py")
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
AUTHOR = "the lanekeep developers"
LICENSE = "MIT"
GUID_NAMESPACE = uuid.UUID("6f1c6d2e-2b55-4b7a-9a55-1a2b3c4d5e6f")


def fmi_headers() -> Path:
    """FMPy's bundled FMI 2.0 headers."""
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def compile_loader(out: Path, cc: str = "cc") -> Path:
    """Compile the native loader into ``out`` (a shared library)."""
    if shutil.which(cc) is None:
        raise BuildError(f"no C compiler '{cc}' on PATH: the native loader cannot be built")
    cmd = [cc, "-std=c11", "-O2", "-Wall", "-Wextra", "-fPIC", "-shared", "-fvisibility=hidden",
           "-I", str(fmi_headers()), "-o", str(out), str(LOADER_SRC), "-ldl", "-lpthread", "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"compiling the loader failed:\n{res.stderr}")
    return out


def python_config() -> str:
    """The build interpreter, as the loader's configuration file."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    lib = ""
    if sysconfig.get_config_var("Py_ENABLE_SHARED") and soname:
        cand = Path(libdir) / soname
        lib = str(cand) if cand.exists() else ""
    paths = [p for p in site.getsitepackages() if Path(p).is_dir()]
    import numpy
    import scipy
    return ("# lanekeep native loader: the Python this FMU runs in when the host is not Python.\n"
            "# Override with LANEKEEP_LIBPYTHON, LANEKEEP_PYTHONHOME, LANEKEEP_PYTHONPATH.\n"
            f"libpython={lib}\nhome={sys.base_prefix}\npath={':'.join(paths)}\n"
            f"python={sys.version_info[0]}.{sys.version_info[1]}\n"
            f"numpy={numpy.__version__}\nscipy={scipy.__version__}\n")


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def generation_date(checkout: Path | None = None) -> str:
    """The ``generationDateAndTime`` of a build, in UTC: ``SOURCE_DATE_EPOCH`` when it is set
    (the reproducible-builds convention), else the date of the checkout's HEAD commit, else
    (not a git checkout) the zip entries' fixed date; so two builds of one commit give the
    same bytes."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if epoch:
        if not epoch.isdigit():
            raise BuildError(f"SOURCE_DATE_EPOCH={epoch!r} is not a number of seconds")
        seconds = int(epoch)
    else:
        try:
            res = subprocess.run(["git", "-C", str(checkout or PACKAGE_DIR.parents[1]), "log",
                                  "-1", "--format=%ct"], capture_output=True, text=True,
                                 timeout=30)
            seconds = int(res.stdout.strip())
        except (OSError, ValueError, subprocess.SubprocessError):
            return "{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}Z".format(*ZIP_DATE)
    when = datetime.datetime.fromtimestamp(seconds, datetime.timezone.utc)
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


def unit_definitions(root: ET.Element, used) -> None:
    """<UnitDefinitions> of the unit names ``used`` (sorted): base units (:data:`UNITS`) and
    display units (:data:`DISPLAY_UNITS`); the same element in FMI 2.0 and FMI 3.0."""
    units = ET.SubElement(root, "UnitDefinitions")
    for name in sorted(used):
        u = ET.SubElement(units, "Unit", {"name": name})
        if UNITS[name]:
            ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
        if name in DISPLAY_UNITS:
            shown, factor = DISPLAY_UNITS[name]
            ET.SubElement(u, "DisplayUnit", {"name": shown, "factor": _fmt(factor)})


def type_definitions(root: ET.Element, variables, *, fmi3: bool = False) -> None:
    """<TypeDefinitions>: one enumeration per EnumType the variables use, in their order; as
    FMI 2.0 writes it (SimpleType with an Enumeration) or, with ``fmi3``, as FMI 3.0 does
    (EnumerationType), the same items."""
    enums = list(dict.fromkeys(v.enum for v in variables if v.enum is not None))
    if not enums:
        return
    types = ET.SubElement(root, "TypeDefinitions")
    for enum in enums:
        attrs = {"name": enum.name, "description": enum.description}
        if fmi3:
            e = ET.SubElement(types, "EnumerationType", attrs)
        else:
            e = ET.SubElement(ET.SubElement(types, "SimpleType", attrs), "Enumeration")
        for name, value, text in enum.items:
            ET.SubElement(e, "Item", {"name": name, "value": str(value), "description": text})


def unit_and_range(var: VarSpec) -> dict[str, str]:
    """The ``quantity``, ``unit``, ``displayUnit``, ``min`` and ``max`` attributes of a
    variable's type element, those it has (the same in FMI 2.0 and FMI 3.0)."""
    attrs = {k: v for k, v in (("quantity", var.quantity), ("unit", var.unit),
                               ("displayUnit", var.display_unit)) if v}
    if var.type in ("Real", "Integer"):
        attrs.update((k, _fmt(v)) for k, v in (("min", var.min), ("max", var.max))
                     if v is not None)
    return attrs


def model_description(model_name: str, guid: str, description: str, variables, *,
                      continuous_outputs: bool, stop_time: float, step_size: float,
                      author: str = AUTHOR, license: str = LICENSE,
                      generated: str | None = None) -> bytes:
    """modelDescription.xml of a co-simulation FMU from a VarSpec table (``generated``:
    the generationDateAndTime, default :func:`generation_date`)."""
    generated = generated or generation_date()
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model_name, "guid": guid,
        "description": description, "author": author,
        "copyright": f"Copyright (c) {generated[:4]} {author}", "license": license,
        "version": __version__, "generationTool": f"lanekeep {__version__} (pythonfmu)",
        "generationDateAndTime": generated,
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": model_name, "needsExecutionTool": "true",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    unit_definitions(root, {v.unit for v in variables if v.unit})
    type_definitions(root, variables)
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": _fmt(stop_time),
                                              "stepSize": _fmt(step_size)})
    mv = ET.SubElement(root, "ModelVariables")
    outputs, initial_unknowns = [], []
    for i, v in enumerate(variables):
        var: VarSpec = v
        attrs = {"name": var.name, "valueReference": str(i), "description": var.description,
                 "causality": var.causality,
                 "variability": var.variability(continuous_outputs)}
        if var.initial is not None:
            attrs["initial"] = var.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        t = {"declaredType": var.enum.name} if var.enum is not None else {}
        t.update(unit_and_range(var))
        if var.start is not None and var.initial != "calculated":
            t["start"] = _fmt(var.start)
        ET.SubElement(sv, "Enumeration" if var.enum is not None else var.type, t)
        if var.causality == "output":
            outputs.append(i + 1)
            if var.initial in ("approx", "calculated"):
                initial_unknowns.append(i + 1)
    ms = ET.SubElement(root, "ModelStructure")
    if outputs:
        out = ET.SubElement(ms, "Outputs")
        for idx in outputs:   # co-simulation: outputs change in fmi2DoStep only, no feedthrough
            ET.SubElement(out, "Unknown", {"index": str(idx), "dependencies": ""})
    if initial_unknowns:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for idx in initial_unknowns:    # computed at exit from initialisation from everything
            ET.SubElement(iu, "Unknown", {"index": str(idx)})
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") \
        + b"\n"


def content_guid(entries: dict[str, bytes]) -> str:
    """The GUID of an FMU: a hash of every entry but the loader's configuration, with the
    modelDescription as written with the zero GUID (checked by the orchestrator)."""
    h = hashlib.sha256()
    for name in sorted(entries):
        if name in ("modelDescription.xml", "resources/lanekeep_python.cfg"):
            continue          # the description holds the GUID; the cfg is the host's setup
        h.update(name.encode() + b"\0" + hashlib.sha256(entries[name]).digest())
    h.update(entries["modelDescription.xml"])
    return "{" + str(uuid.uuid5(GUID_NAMESPACE, h.hexdigest())) + "}"


def write_zip(path: Path, entries: dict[str, bytes]) -> Path:
    """A zip with sorted entries, fixed dates and modes: same entries, same bytes."""
    with zipfile.ZipFile(path, "w") as z:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            mode = 0o755 if name.startswith("binaries/") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            info.create_system = 3
            z.writestr(info, entries[name])
    return path


def stage_package(dest: Path, layers) -> Path:
    """Copy the part of lanekeep an FMU needs into ``dest``: the base modules and ``layers``
    (less the build-only modules)."""
    dest.mkdir(parents=True)
    for module in SHIPPED_MODULES:
        shutil.copy2(PACKAGE_DIR / module, dest / module)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", *BUILD_ONLY)
    for layer in layers:
        shutil.copytree(PACKAGE_DIR / layer, dest / layer, ignore=skip)
    return dest


def build_fmu(slave_dir: Path, out_dir: Path, slave_class, *, stop_time: float = 20.0,
              step_size: float = 0.04) -> Path:
    """Build ``<out_dir>/<name>.fmu`` from the slave script in ``slave_dir``.

    Parameters
    ----------
    slave_dir : Path
        Folder with ``<name>.py`` (the thin slave) and ``readme.md``.
    out_dir : Path
        Destination folder (created).
    slave_class : type
        The lanekeep slave base the script subclasses (for variables and texts).
    """
    from pythonfmu.builder import FmuBuilder

    slave_dir, out_dir = Path(slave_dir).resolve(), Path(out_dir)
    name = slave_dir.name
    script = slave_dir / f"{name}.py"
    if not script.is_file():
        raise BuildError(f"no slave script {script}")
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="lanekeep_fmu_") as tmp_name:
        tmp = Path(tmp_name)
        staged = stage_package(tmp / "lanekeep", SHIPPED_LAYERS)
        extra = [slave_dir / "scenarios"] if (slave_dir / "scenarios").is_dir() else []
        raw = FmuBuilder.build_FMU(script, dest=tmp / "raw", project_files=[staged, *extra])
        with zipfile.ZipFile(raw) as z:
            entries = {n: z.read(n) for n in z.namelist() if not n.endswith("/")}
        so = f"binaries/linux64/{name}.so"
        if so not in entries:
            raise BuildError(f"pythonfmu produced no {so}")
        entries["binaries/linux64/pythonfmu-export.so"] = entries.pop(so)
        entries[so] = compile_loader(tmp / "loader.so").read_bytes()
        entries["resources/lanekeep_python.cfg"] = python_config().encode()
        entries["model.png"] = model_icon(name)
        readme = slave_dir / "readme.md"
        if readme.is_file():
            entries["documentation/index.html"] = documentation_page(
                name, "python", slave_class.description, slave_class.VARIABLES, readme,
                [*entries, "modelDescription.xml"],
                continuous_outputs=slave_class.continuous_outputs())
        md = lambda guid: model_description(   # noqa: E731
            name, guid, slave_class.description, slave_class.VARIABLES,
            continuous_outputs=slave_class.continuous_outputs(), stop_time=stop_time,
            step_size=step_size)
        entries["modelDescription.xml"] = md("{00000000-0000-0000-0000-000000000000}")
        guid = content_guid(entries)
        entries["modelDescription.xml"] = md(guid)
        # the loader refuses an fmi2Instantiate with another GUID (FMI 2.0, 2.1.5)
        entries["resources/lanekeep_python.cfg"] += f"guid={guid}\n".encode()
        return write_zip(out_dir / f"{name}.fmu", entries)


def build_all(out_dir: Path, project_root: Path) -> dict[str, Path]:
    """Build both FMUs of the project into ``out_dir``."""
    from lanekeep.fmi.controller_slave import ControllerSlave
    from lanekeep.fmi.plant_slave import PlantSlave

    return {
        "controller": build_fmu(project_root / "fmu_src" / "LaneKeepingController", out_dir,
                                ControllerSlave),
        "plant": build_fmu(project_root / "plant_models" / "BicyclePlant", out_dir, PlantSlave),
    }
