"""Build native (C99) FMI 2.0 co-simulation FMUs: variable table, compile, describe, zip.

A native FMU is the model-free framework ``fmu_src/framework`` (every fmi2 function, the FMI
state machine, value arrays, FMU states) compiled with a model's C files and with a variable
table generated here from the same :class:`~lanekeep.fmi.variables.VarSpec` tuple that the
pythonfmu flavor and its modelDescription.xml use, so names, value references (VR = index in
the tuple), units, ranges and flags have one source of truth.

:func:`generate_variable_table` writes

* ``fw_vars.h``: the modelIdentifier, the GUID, the number of variables and of slots per
  type, and per variable ``FW_VR_<name>`` and its slot ``FW_R_/FW_I_/FW_B_/FW_S_<name>``
  (``c_preview[3]`` is ``c_preview_3``; an array also gets ``FW_R_c_preview`` for element 0
  and ``FW_LEN_c_preview``);
* ``fw_vars.c``: the table (type, kind, slot, start, min, max, name, unit) by VR.

:func:`build_native_fmu` stages every C file in ``sources/`` (listed in ``<SourceFiles>``),
compiles ``binaries/linux64/<id>.so`` with the system ``cc`` and, on request, the other
platforms with the ``ziglang`` package (:mod:`lanekeep.fmi.native_cross`), writes
modelDescription.xml with :func:`lanekeep.fmi.build.model_description` (then marks it
``needsExecutionTool="false"`` and ``canHandleVariableCommunicationStepSize="true"``, issue 20), and
zips with sorted entries and fixed dates: the same sources give the same bytes.
"""

from __future__ import annotations

import hashlib
import math
import re
import shutil
import subprocess
import tempfile
import uuid
from pathlib import Path
from xml.etree import ElementTree as ET

from lanekeep import __version__
from lanekeep.fmi.variables import VarSpec

PACKAGE_DIR = Path(__file__).resolve().parents[1]          # src/lanekeep


#: where an installed wheel keeps the FMUs' sources (setup.py copies them there)
INSTALLED_SOURCES = PACKAGE_DIR / "_sources"


def project_root() -> Path:
    """The folder holding ``fmu_src/`` and ``plant_models/``: the checkout the package runs
    from (``src/lanekeep`` of it), else the copy an installed wheel carries
    (``lanekeep/_sources``)."""
    checkout = PACKAGE_DIR.parents[1]
    if (checkout / "fmu_src" / "framework").is_dir():
        return checkout
    return INSTALLED_SOURCES


FRAMEWORK_DIR = project_root() / "fmu_src" / "framework"
#: the framework, one concern a file: the model-free core both FMI versions share (fw_*,
#: fw_internal.h says which) and the FMI 2.0 layer over it (fmi2_*, fmi2_internal.h)
CORE_FILES = ("fw_core.c", "fw_core.h", "fw_internal.h", "fw_state.c", "fw_step.c",
              "fw_values.c", "model.h")
FRAMEWORK_FILES = ("fmi2_framework.c", "fmi2_framework.h", "fmi2_internal.h", "fmi2_state.c",
                   "fmi2_step.c", "fmi2_values.c", *CORE_FILES)
#: C shared by the framework and both model cores (Python's float repr, the matrix
#: exponentials), header only (static inline: no external name, so two FMUs' sources
#: combine): in every FMU's sources
COMMON_DIR = project_root() / "fmu_src" / "common"
COMMON_FILES = ("lk_expm.h", "lk_repr.h")


def common_c_files() -> list[Path]:
    """The shared compilation units (``fmu_src/common``), for builds of a core alone; the
    folder is also their include directory (``-I COMMON_DIR``)."""
    return [COMMON_DIR / n for n in COMMON_FILES if n.endswith(".c")]
GUID_NAMESPACE = uuid.UUID("1d3b7f0e-8a4c-4e42-9a5e-6c0b7d2f9e11")
#: -ffp-contract=off: no fused multiply-add contraction (clang contracts by default, and on
#: arm64 that changes results): the same IEEE operations as the library on every platform.
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC",
          "-fvisibility=hidden", "-ffp-contract=off")

#: The trivial FMU of ``bench/Trivial`` (same table as ``bench/Trivial/Trivial.py``).
TRIVIAL_VARIABLES: tuple[VarSpec, ...] = (
    VarSpec("last_set_refused", "Integer", "local", None, "refusal flag", min=0, max=1),
    VarSpec("dt", "Real", "parameter", 0.04, "sample time", "s", 0.001, 1.0),
    VarSpec("u", "Real", "input", 0.0, "input", "1", -1e9, 1e9),
    VarSpec("y", "Real", "output", None, "output = input", "1"),
)

_TYPES = {"Real": ("FW_REAL", "R"), "Integer": ("FW_INTEGER", "I"),
          "Boolean": ("FW_BOOLEAN", "B"), "String": ("FW_STRING", "S")}
_KINDS = {"parameter": "FW_PARAMETER", "tunable": "FW_TUNABLE", "input": "FW_INPUT",
          "output": "FW_OUTPUT", "local": "FW_LOCAL", "constant": "FW_CONSTANT"}


class NativeBuildError(RuntimeError):
    """A native FMU could not be built (bad table, no compiler, compile error)."""


def c_identifier(name: str) -> str:
    """``c_preview[3]`` -> ``c_preview_3``: the macro suffix of a variable name."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name).strip("_")
    if not ident or ident[0].isdigit():
        raise NativeBuildError(f"variable name {name!r} gives no C identifier")
    return ident


def c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8, non-printable bytes as octal escapes)."""
    out = []
    for b in text.encode("utf-8"):
        ch = chr(b)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= b < 127 and ch != "?":
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def c_double(x: float) -> str:
    """A C double literal that reads back as exactly ``x`` (repr is round-trip exact)."""
    x = float(x)
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    if math.isnan(x):
        raise NativeBuildError("NaN in the variable table")
    text = repr(x)
    return text if any(c in text for c in ".eE") else text + ".0"


def generate_variable_table(variables, model_identifier: str, guid: str) -> dict[str, str]:
    """``fw_vars.h`` and ``fw_vars.c`` of a VarSpec table (VR = index in the tuple).

    Returns
    -------
    dict
        File name -> text.
    """
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", model_identifier):
        raise NativeBuildError(f"modelIdentifier {model_identifier!r} is not a C identifier")
    if len(guid.encode()) >= 64 or '"' in guid or "\\" in guid:
        raise NativeBuildError(f"GUID {guid!r} must be shorter than 64 bytes, no quotes")
    counts = {t: 0 for t in _TYPES}
    rows: list[str] = []
    defines: list[str] = []
    seen: dict[str, int] = {}
    arrays: dict[str, list[tuple[int, str, int]]] = {}
    for vr, var in enumerate(variables):
        if var.type not in _TYPES or var.kind not in _KINDS:
            raise NativeBuildError(f"{var.name}: unknown type {var.type!r} or kind {var.kind!r}")
        ident = c_identifier(var.name)
        if ident in seen:
            raise NativeBuildError(f"{var.name} and {seen[ident]} give the same macro {ident}")
        seen[ident] = var.name
        ctype, letter = _TYPES[var.type]
        slot = counts[var.type]
        counts[var.type] += 1
        defines.append(f"#define FW_VR_{ident} {vr}")
        defines.append(f"#define FW_{letter}_{ident} {slot}")
        m = re.fullmatch(r"(.+)\[(\d+)\]", var.name)
        if m:
            arrays.setdefault(c_identifier(m.group(1)), []).append((int(m.group(2)), letter,
                                                                     slot))
        if var.type == "String":
            start, start_str = "0.0", c_string("" if var.start is None else str(var.start))
        else:
            start = c_double(0.0 if var.start is None else float(var.start))
            start_str = '""'
        lo = c_double(var.min) if var.min is not None else "0.0"
        hi = c_double(var.max) if var.max is not None else "0.0"
        rows.append(f"    {{{c_string(var.name)}, {c_string(var.unit or '')}, {ctype}, "
                    f"{_KINDS[var.kind]}, {slot}u, {start}, {start_str}, "
                    f"{int(var.min is not None)}, {int(var.max is not None)}, {lo}, {hi}}},")
    for base, items in arrays.items():
        items.sort()
        letters = {it[1] for it in items}
        first = items[0][2]
        contiguous = (len(letters) == 1 and [i for i, _, _ in items] == list(range(len(items)))
                      and [s for _, _, s in items] == list(range(first, first + len(items))))
        if contiguous and base not in seen:
            defines.append(f"#define FW_{items[0][1]}_{base} {first}")
            defines.append(f"#define FW_LEN_{base} {len(items)}")
    header = "\n".join([
        "/* Generated by lanekeep.fmi.native_build from the Python variable table: do not edit. */",
        "#ifndef FW_VARS_H", "#define FW_VARS_H", "",
        f"#define FW_MODEL_IDENTIFIER {c_string(model_identifier)}",
        f"#define FW_MODEL_ID {model_identifier}    /* the prefix of every external name */",
        f"#define FW_GUID {c_string(guid)}",
        f"#define FW_NVARS {len(variables)}",
        f"#define FW_NR {counts['Real']}", f"#define FW_NI {counts['Integer']}",
        f"#define FW_NB {counts['Boolean']}", f"#define FW_NS {counts['String']}", "",
        *defines, "", "#endif", ""])
    source = "\n".join([
        "/* Generated by lanekeep.fmi.native_build from the Python variable table: do not edit. */",
        "#include <math.h>", "", '#include "fmi2_framework.h"', "",
        "/* name, unit, type, kind, slot, start, start string, has_min, has_max, min, max */",
        "static const FwVar FW_TABLE[FW_NVARS] = {", *rows, "};", "",
        "const FwVar *fw_var_table(void)", "{", "    return FW_TABLE;", "}", ""])
    return {"fw_vars.h": header, "fw_vars.c": source}


def stage_sources(model_files, variables, model_identifier: str, guid: str) -> dict[str, bytes]:
    """Every file of ``sources/``: the framework, the model's files, the generated table and
    parameter code (:func:`lanekeep.fmi.native_codegen.model_sources`)."""
    files: dict[str, bytes] = {}
    for name in FRAMEWORK_FILES:
        files[name] = (FRAMEWORK_DIR / name).read_bytes()
    for name in COMMON_FILES:
        files[name] = (COMMON_DIR / name).read_bytes()
    for path in map(Path, model_files):
        if path.name in files:
            raise NativeBuildError(f"model file {path.name} clashes with a framework file")
        files[path.name] = path.read_bytes()
    from lanekeep.fmi.native_codegen import model_sources

    generated = {**generate_variable_table(variables, model_identifier, guid),
                 **model_sources(model_identifier, variables)}
    for name, text in generated.items():
        if name in files:
            raise NativeBuildError(f"model file {name} clashes with a generated file")
        files[name] = text.encode()
    return files


def c_files(sources: dict[str, bytes]) -> list[str]:
    """The compilation units of ``sources/``, in a fixed order."""
    return sorted(n for n in sources if n.endswith(".c"))


def compile_linux64(sources: dict[str, bytes], out: Path, cc: str = "cc",
                    extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile ``sources`` into the shared library ``out`` with the system C compiler.

    The files are written to a scratch folder and compiled there with relative names, so the
    result does not depend on where the build ran.
    """
    from lanekeep.fmi.build import fmi_headers

    if shutil.which(cc) is None:
        raise NativeBuildError(f"no C compiler '{cc}' on PATH")
    with tempfile.TemporaryDirectory(prefix="lanekeep_native_") as tmp_name:
        tmp = Path(tmp_name)
        for name, data in sources.items():
            (tmp / name).write_bytes(data)
        cmd = [cc, *CFLAGS, *extra_flags, "-shared", "-I", str(fmi_headers()), "-I", ".",
               "-o", "out.so", *c_files(sources), "-lm"]
        res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if res.returncode != 0:
            raise NativeBuildError(f"{' '.join(cmd)} failed:\n{res.stderr}")
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(tmp / "out.so", out)
    return out


def native_model_description(model_identifier: str, guid: str, description: str, variables,
                             source_files: list[str], *, continuous_outputs: bool,
                             stop_time: float, step_size: float) -> bytes:
    """modelDescription.xml of a native FMU: the pythonfmu flavor's description, marked as
    self-contained (no execution tool, fixed communication steps) and with its sources."""
    from lanekeep.fmi.build import model_description

    raw = model_description(model_identifier, guid, description, variables,
                            continuous_outputs=continuous_outputs, stop_time=stop_time,
                            step_size=step_size)
    root = ET.fromstring(raw)
    root.set("generationTool", f"lanekeep {__version__} (native C99)")
    cs = root.find("CoSimulation")
    if cs is None:
        raise NativeBuildError("the modelDescription has no CoSimulation element")
    cs.set("needsExecutionTool", "false")
    cs.set("canHandleVariableCommunicationStepSize", "true")
    cs.set("canNotUseMemoryManagementFunctions", "true")
    sf = ET.SubElement(cs, "SourceFiles")
    for name in source_files:
        ET.SubElement(sf, "File", {"name": name})
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") \
        + b"\n"


def default_guid(model_identifier: str, variables, model_files, description: str) -> str:
    """A GUID from the content: the table, the model's and the framework's sources."""
    h = hashlib.sha256()
    h.update(model_identifier.encode() + b"\0" + description.encode() + b"\0")
    h.update(repr(tuple(variables)).encode())
    for path in [*(FRAMEWORK_DIR / n for n in FRAMEWORK_FILES),
                 *(COMMON_DIR / n for n in COMMON_FILES), *map(Path, model_files)]:
        h.update(path.name.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    return "{" + str(uuid.uuid5(GUID_NAMESPACE, h.hexdigest())) + "}"


def add_resources(entries: dict[str, bytes], resources: dict[str, bytes] | None,
                  model_identifier: str) -> None:
    """The FMU's resources/ files into the archive's ``entries``, and a README there when it
    has none: the framework refuses a resource location that is not a folder (both FMI
    versions)."""
    for name, data in (resources or {}).items():
        entries[f"resources/{name}"] = data
    if not any(n.startswith("resources/") for n in entries):
        entries["resources/README.txt"] = (f"Resources of the native FMU {model_identifier} "
                                           "(none needed).\n").encode()


def build_native_fmu(model_files, variables, model_identifier: str, out_dir: Path, *,
                     guid: str | None = None, description: str = "",
                     continuous_outputs: bool = False, stop_time: float = 20.0,
                     step_size: float = 0.04, resources: dict[str, bytes] | None = None,
                     documentation: dict[str, bytes] | None = None, cc: str = "cc",
                     cross: bool = False, cache_dir: Path | None = None,
                     fmu_name: str | None = None, readme: Path | None = None) -> Path:
    """Build ``<out_dir>/<fmu_name or model_identifier>.fmu``.

    Parameters
    ----------
    model_files : list of Path
        The model's C files and headers (``model_config.h`` among them); they go to
        ``sources/`` beside the framework and the generated table.
    variables : tuple of VarSpec
        The variable table (VR = index).
    model_identifier : str
        A plain C identifier: the binary's name.
    guid : str, optional
        Default: :func:`default_guid` (a hash of the content, so stable).
    readme : Path, optional
        The model's ``readme.md``: ``documentation/index.html`` is then generated for the
        native flavor (:func:`lanekeep.fmi.documentation.documentation_page`).
    cross : bool
        Also build win64 and darwin64 and make linux64 the glibc 2.17 baseline, with the
        ``ziglang`` package (:mod:`lanekeep.fmi.native_cross`); otherwise linux64 only, with ``cc``.
    """
    from lanekeep.fmi.build import write_zip
    from lanekeep.fmi.icons import model_icon

    model_files = [Path(p) for p in model_files]
    if guid is None:
        guid = default_guid(model_identifier, variables, model_files, description)
    sources = stage_sources(model_files, variables, model_identifier, guid)
    entries: dict[str, bytes] = {f"sources/{n}": d for n, d in sources.items()}
    with tempfile.TemporaryDirectory(prefix="lanekeep_native_") as tmp_name:
        tmp = Path(tmp_name)
        if cross:
            from lanekeep.fmi.native_cross import build_all_platforms

            for platform_dir, data in build_all_platforms(sources, model_identifier,
                                                          cache_dir=cache_dir).items():
                entries[platform_dir] = data
        else:
            so = compile_linux64(sources, tmp / f"{model_identifier}.so", cc=cc)
            entries[f"binaries/linux64/{model_identifier}.so"] = so.read_bytes()
    add_resources(entries, resources, model_identifier)
    for name, data in (documentation or {}).items():
        entries[f"documentation/{name}"] = data
    entries["model.png"] = model_icon(model_identifier)
    if readme is not None:
        from lanekeep.fmi.documentation import documentation_page

        entries["documentation/index.html"] = documentation_page(
            model_identifier, "native", description, variables, readme,
            [*entries, "modelDescription.xml"], continuous_outputs=continuous_outputs)
    entries["modelDescription.xml"] = native_model_description(
        model_identifier, guid, description, variables, c_files(sources),
        continuous_outputs=continuous_outputs, stop_time=stop_time, step_size=step_size)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return write_zip(out_dir / f"{fmu_name or model_identifier}.fmu", entries)


def build_trivial(out_dir: Path, **kwargs) -> Path:
    """The trivial native FMU (y = u, dt 0.04) of ``bench/Trivial/native``."""
    d = project_root() / "bench" / "Trivial" / "native"
    return build_native_fmu([d / "trivial_model.c", d / "model_config.h"], TRIVIAL_VARIABLES,
                            "Trivial", out_dir, description="benchmark floor: y = u (native)",
                            **kwargs)


def _model_files(glue_dir: Path, core_dir: Path, prefix: str) -> list[Path]:
    files = sorted(Path(glue_dir).glob("*.[ch]"))
    core = sorted(p for p in Path(core_dir).glob(f"{prefix}*.[ch]"))
    if not core:
        raise NativeBuildError(f"no {prefix}*.c/h core files in {core_dir}")
    return files + [p for p in core if p.name not in {f.name for f in files}]


def build_native_controller(out_dir: Path, core_dir: Path | None = None, **kwargs) -> Path:
    """The native LaneKeepingController FMU: the glue ``controller_model.c`` and the core
    ``lk_*.c`` (both in ``fmu_src/LaneKeepingController/native`` unless ``core_dir``)."""
    from lanekeep.fmi.controller_slave import ControllerSlave

    folder = project_root() / "fmu_src" / "LaneKeepingController"
    glue = folder / "native"
    files = _model_files(glue, core_dir or glue, "lk_")
    return build_native_fmu(files, ControllerSlave.VARIABLES, "LaneKeepingController", out_dir,
                            description=ControllerSlave.description,
                            continuous_outputs=ControllerSlave.continuous_outputs(),
                            readme=folder / "readme.md",
                            **kwargs)


def plant_resources() -> dict[str, bytes]:
    """The plant FMU's ``resources/``: the scenario tables of
    ``plant_models/BicyclePlant/scenarios`` as ``scenarios/<name>.csv``."""
    folder = project_root() / "plant_models" / "BicyclePlant" / "scenarios"
    return {f"scenarios/{p.name}": p.read_bytes() for p in sorted(folder.glob("*.csv"))}


def build_native_plant(out_dir: Path, core_dir: Path | None = None,
                       resources: dict[str, bytes] | None = None, **kwargs) -> Path:
    """The native BicyclePlant FMU: the glue ``plant_model.c`` and the core ``bp_*.c`` (both
    in ``plant_models/BicyclePlant/native`` unless ``core_dir``); ``resources`` default to
    the CSV tables of ``plant_models/BicyclePlant/resources`` when that folder exists."""
    from lanekeep.fmi.plant_slave import PlantSlave

    folder = project_root() / "plant_models" / "BicyclePlant"
    glue = folder / "native"
    files = _model_files(glue, core_dir or glue, "bp_")
    if resources is None:
        resources = plant_resources()
    return build_native_fmu(files, PlantSlave.VARIABLES, "BicyclePlant", out_dir,
                            description=PlantSlave.description,
                            continuous_outputs=PlantSlave.continuous_outputs(),
                            resources=resources,
                            readme=folder / "readme.md", **kwargs)
