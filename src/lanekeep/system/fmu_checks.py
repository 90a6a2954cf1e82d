"""Checks of an FMU's modelDescription and binary before anything of it is loaded.

FMPy builds the path of the shared library it ``dlopen()``s from the
``modelIdentifier`` (``binaries/<platform>/<modelIdentifier>.so``): an identifier that is
an absolute path or holds ``..`` or ``/`` makes it load a library from outside the FMU,
whose constructor then runs. FMI 2.0 (section 2.2.1) says ``modelIdentifier`` "must be a
valid C function name", so anything else is refused here; the binary must then be a
regular file entry of the archive (and, after extraction, a regular file that resolves
inside the extracted folder: :func:`check_extracted_binary`).

The structure FMPy's reader relies on (every ScalarVariable with a name, a unique
integer value reference and exactly one type element) is checked too, so a broken
description is one :class:`~lanekeep.errors.ArchiveError` naming the file and the
element at fault, never FMPy's AttributeError/KeyError/IndexError.

For an FMU built by lanekeep (``generationTool`` ``lanekeep ... (pythonfmu)``) the GUID is
a hash of the archive's content (:func:`lanekeep.fmi.build.content_guid`); an edited
GUID or an edited file is refused (:func:`check_content_guid`).
"""

from __future__ import annotations

import os
import re
import stat
import sys
import zipfile
from pathlib import Path

from lxml import etree

from lanekeep.errors import ArchiveError

#: FMI 2.0, 2.2.1: modelIdentifier is a C identifier (also a file name without suffix)
C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,127}")
GUID_TEXT = re.compile(r"[!-~]{1,128}")   # printable ASCII, no blanks, bounded
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local",
               "independent")


def platform_dir() -> str:
    """FMI 2.0's name of this platform's binaries folder (the FMPy host's)."""
    if sys.platform.startswith("linux"):
        return "linux64" if sys.maxsize > 2**32 else "linux32"
    if sys.platform == "darwin":
        return "darwin64"
    return "win64" if sys.maxsize > 2**32 else "win32"


def shared_library_suffix() -> str:
    return {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")


def binary_entry(model_identifier: str) -> str:
    return f"binaries/{platform_dir()}/{model_identifier}{shared_library_suffix()}"


def check_model_description(root: etree._Element, members: dict[str, zipfile.ZipInfo],
                            what: str) -> str:
    """Refuse a modelDescription FMPy would misread or that points outside the FMU.

    Parameters
    ----------
    root : lxml element
        The parsed ``modelDescription.xml``.
    members : dict
        The archive's entries by name (already checked by ``check_members``).
    what : str
        The FMU's file name, for the messages.

    Returns
    -------
    str
        The co-simulation modelIdentifier.
    """
    md = f"{what}/modelDescription.xml"
    if etree.QName(root).localname != "fmiModelDescription":
        raise ArchiveError(f"{md}: the root element is <{etree.QName(root).localname}>, not "
                           "<fmiModelDescription>")
    if root.get("fmiVersion") != "2.0":
        raise ArchiveError(f"{md}: fmiVersion {root.get('fmiVersion')!r}, only '2.0' is read")
    guid = root.get("guid")
    if guid is None or not GUID_TEXT.fullmatch(guid):
        raise ArchiveError(f"{md}: guid missing or not printable text of 1 to 128 characters")
    cs = [e for e in root if isinstance(e.tag, str) and e.tag == "CoSimulation"]
    if len(cs) != 1:
        raise ArchiveError(f"{md}: {len(cs)} CoSimulation elements, exactly one needed "
                           "(lanekeep runs co-simulation FMUs only)")
    ident = cs[0].get("modelIdentifier") or ""
    if not C_IDENTIFIER.fullmatch(ident):
        raise ArchiveError(f"{md}: modelIdentifier {ident[:80]!r} is not a C identifier "
                           "(FMI 2.0, 2.2.1); refused before anything is loaded")
    entry = binary_entry(ident)
    info = members.get(entry)
    if info is None:
        raise ArchiveError(f"{what}: no binary {entry} for modelIdentifier {ident!r}")
    mode = info.external_attr >> 16
    if info.is_dir() or (mode and not stat.S_ISREG(mode)):
        raise ArchiveError(f"{what}: {entry} is not a regular file")
    mvs = [e for e in root if isinstance(e.tag, str) and e.tag == "ModelVariables"]
    if len(mvs) != 1:
        raise ArchiveError(f"{md}: {len(mvs)} ModelVariables elements, exactly one needed")
    names: set[str] = set()
    for i, sv in enumerate(e for e in mvs[0] if isinstance(e.tag, str)):
        where = f"{md}: ScalarVariable {i + 1}"
        if sv.tag != "ScalarVariable":
            raise ArchiveError(f"{where}: unexpected element <{sv.tag}>")
        name = sv.get("name")
        if not name:
            raise ArchiveError(f"{where} has no name")
        if name in names:
            raise ArchiveError(f"{where}: the name {name[:80]!r} occurs twice")
        names.add(name)
        raw = sv.get("valueReference", "")
        if not raw.isdigit() or int(raw) > 0xFFFFFFFF:
            raise ArchiveError(f"{where} ({name[:80]!r}): valueReference {raw[:20]!r} is not "
                               "an unsigned 32-bit integer")
        typed = [e for e in sv if isinstance(e.tag, str) and e.tag in TYPES]
        if len(typed) != 1:
            raise ArchiveError(f"{where} ({name[:80]!r}): {len(typed)} type elements, exactly "
                               f"one of {', '.join(TYPES)} needed")
        caus = sv.get("causality", "local")
        if caus not in CAUSALITIES:
            raise ArchiveError(f"{where} ({name[:80]!r}): causality {caus[:40]!r} unknown")
    return ident


#: ELF e_machine of the platforms lanekeep runs on
_ELF_MACHINE = {"x86_64": 62, "amd64": 62, "aarch64": 183, "arm64": 183}


def check_binary_header(zf: zipfile.ZipFile, model_identifier: str, what: str) -> None:
    """On Linux, the binary must be a 64-bit little-endian ELF shared object for this
    machine (its header read from the archive, nothing loaded)."""
    import platform

    if not sys.platform.startswith("linux"):
        return
    entry = binary_entry(model_identifier)
    try:
        with zf.open(entry) as f:
            head = f.read(20)
    except Exception as exc:       # noqa: BLE001 - any read failure of the entry
        raise ArchiveError(f"{what}: {entry} cannot be read ({type(exc).__name__})") from None
    machine = _ELF_MACHINE.get(platform.machine().lower())
    ok = (len(head) == 20 and head[:4] == b"\x7fELF" and head[4] == 2 and head[5] == 1
          and int.from_bytes(head[16:18], "little") == 3
          and (machine is None or int.from_bytes(head[18:20], "little") == machine))
    if not ok:
        raise ArchiveError(f"{what}: {entry} is not a 64-bit ELF shared library for "
                           f"{platform.machine()}")


def check_extracted_binary(folder: Path, model_identifier: str) -> Path:
    """The extracted binary, after checking it is a regular file inside ``folder``."""
    folder = Path(folder).resolve()
    path = folder / binary_entry(model_identifier)
    try:
        st = os.lstat(path)
    except OSError:
        raise ArchiveError(f"{folder.name}: no binary {binary_entry(model_identifier)}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ArchiveError(f"{binary_entry(model_identifier)} is not a regular file")
    real = path.resolve()
    if folder not in real.parents:
        raise ArchiveError(f"{binary_entry(model_identifier)} resolves outside the FMU")
    return real


ZERO_GUID = "{00000000-0000-0000-0000-000000000000}"


def check_content_guid(zf: zipfile.ZipFile, root: etree._Element, what: str) -> None:
    """For an FMU built by lanekeep, the GUID must be the hash of the archive's content."""
    tool = root.get("generationTool") or ""
    if not (tool.startswith("lanekeep ") and tool.endswith("(pythonfmu)")):
        return
    from lanekeep.fmi.build import content_guid
    from lanekeep.system.archive import read_member

    guid = root.get("guid") or ""
    entries = {}
    for info in zf.infolist():
        if info.is_dir():
            continue
        if info.filename in ("modelDescription.xml", "resources/lanekeep_python.cfg"):
            entries[info.filename] = b""
        else:
            entries[info.filename] = read_member(zf, info, what)
    md = read_member(zf, "modelDescription.xml", what)
    entries["modelDescription.xml"] = md.replace(f'guid="{guid}"'.encode(),
                                                 f'guid="{ZERO_GUID}"'.encode(), 1)
    if content_guid(entries) != guid:
        raise ArchiveError(f"{what}: the GUID {guid} is not that of the FMU's content (an "
                           "edited modelDescription or file, or parts of two builds)")
