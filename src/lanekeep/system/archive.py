"""Safe handling of the archives and XML the project reads (FMUs, SSPs, SSD/SSV).

Everything from outside is treated as hostile until checked:

* :func:`safe_extract` refuses a zip entry whose name is absolute, has a drive or a
  ``..`` component, is a symbolic link or a duplicate; refuses archives with too many
  entries, an absurd total uncompressed size or compression ratio (zip bombs); and
  writes only below the destination folder, which it removes again if it refuses.
* :func:`parse_xml` refuses a document that carries a DTD (so no entity can be
  declared, expanded or fetched), reads nothing from the network, and bounds size.
* bombs are bounded per entry (size, and ratio above :data:`RATIO_FLOOR`) and in total
  (size, and ratio: many small entries); encrypted entries, unknown methods, names too
  long or too deep are refused before extraction, and every read-time failure of the
  zip module (bad CRC, corrupt data, lying sizes, header mismatches) is an ArchiveError;
* :func:`check_fmu` also checks the modelDescription and the binary before anything is
  loaded (:mod:`lanekeep.system.fmu_checks`).
"""

from __future__ import annotations

import shutil
import stat
import tempfile
import zipfile
import zlib
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path, PurePosixPath

from lxml import etree

from lanekeep.errors import ArchiveError

MAX_ENTRIES = 20_000
MAX_TOTAL_BYTES = 1 << 30          # 1 GiB uncompressed
MAX_RATIO = 200                    # uncompressed / compressed, per entry and in total
RATIO_FLOOR = 64 << 10             # entries (and totals) below this are not ratio-checked
MAX_ENTRY_BYTES = 256 << 20        # uncompressed, one entry
MAX_NAME_CHARS = 1024              # a path of an entry
MAX_NAME_DEPTH = 64                # components of such a path
MAX_XML_BYTES = 64 << 20
#: what reading a zip can raise besides BadZipFile (bad CRC, corrupt deflate data, the
#: encrypted flag, an unknown method, a lying size, a local/central header mismatch)
ZIP_READ_ERRORS = (zipfile.BadZipFile, zlib.error, RuntimeError, NotImplementedError,
                   EOFError, OSError, ValueError, OverflowError, RecursionError)


def check_members(zf: zipfile.ZipFile, what: str) -> list[zipfile.ZipInfo]:
    """The members of ``zf``, or ArchiveError naming the first unsafe one."""
    infos = zf.infolist()
    if len(infos) > MAX_ENTRIES:
        raise ArchiveError(f"{what}: {len(infos)} entries, more than {MAX_ENTRIES}")
    seen, total, packed = set(), 0, 0
    for info in infos:
        name = info.filename
        if len(name) > MAX_NAME_CHARS or name.count("/") + name.count("\\") >= MAX_NAME_DEPTH:
            raise ArchiveError(f"{what}: an entry name of {len(name)} characters is too long "
                               f"or deeper than {MAX_NAME_DEPTH} folders")
        if "\0" in name or any(ord(ch) < 32 for ch in name):
            raise ArchiveError(f"{what}: entry {name!r} has control characters in its name")
        if info.flag_bits & 0x1:
            raise ArchiveError(f"{what}: entry {name!r} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise ArchiveError(f"{what}: entry {name!r} uses compression method "
                               f"{info.compress_type} (only stored and deflated are read)")
        p = PurePosixPath(name.replace("\\", "/"))
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":") or p.is_absolute():
            raise ArchiveError(f"{what}: entry {name!r} has an absolute path")
        if ".." in p.parts:
            raise ArchiveError(f"{what}: entry {name!r} leaves the archive with '..'")
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise ArchiveError(f"{what}: entry {name!r} is a symbolic link")
        key = str(p).lower()
        if key in seen:
            raise ArchiveError(f"{what}: entry {name!r} occurs twice")
        seen.add(key)
        if info.file_size > MAX_ENTRY_BYTES:
            raise ArchiveError(f"{what}: entry {name!r} declares {info.file_size} bytes, more "
                               f"than {MAX_ENTRY_BYTES}")
        total += info.file_size
        packed += info.compress_size
        if total > MAX_TOTAL_BYTES:
            raise ArchiveError(f"{what}: uncompressed size exceeds {MAX_TOTAL_BYTES} bytes")
        if info.file_size > RATIO_FLOOR and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise ArchiveError(f"{what}: entry {name!r} expands {info.file_size} bytes from "
                               f"{info.compress_size} (ratio above {MAX_RATIO})")
    # many small entries, each below the per-entry floor, are bounded by the total ratio
    if total > RATIO_FLOOR and total > MAX_RATIO * max(packed, 1):
        raise ArchiveError(f"{what}: {len(infos)} entries expand {total} bytes from {packed} "
                           f"(ratio above {MAX_RATIO})")
    return infos


def read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo | str, what: str,
                limit: int = MAX_ENTRY_BYTES) -> bytes:
    """The bytes of one entry, at most ``limit`` (and its declared size), or ArchiveError."""
    name = info if isinstance(info, str) else info.filename
    try:
        zi = zf.getinfo(name) if isinstance(info, str) else info
        with zf.open(zi) as src:
            data = src.read(min(limit, zi.file_size) + 1)
    except KeyError:
        raise ArchiveError(f"{what}: no entry {name!r}") from None
    except ZIP_READ_ERRORS as exc:
        raise ArchiveError(f"{what}: entry {name!r} cannot be read "
                           f"({type(exc).__name__}: {exc})") from None
    if len(data) > min(limit, zi.file_size):
        raise ArchiveError(f"{what}: entry {name!r} is larger than declared or than "
                           f"{limit} bytes")
    return data


def open_zip(path: Path, kind: str) -> zipfile.ZipFile:
    """``path`` opened as a zip, or ArchiveError naming it (missing, unreadable)."""
    path = Path(path)
    try:
        return zipfile.ZipFile(path)
    except FileNotFoundError:
        raise ArchiveError(f"{path}: no such file") from None
    except ZIP_READ_ERRORS as exc:
        raise ArchiveError(f"{path.name}: not a readable {kind} ({type(exc).__name__})") from None


def safe_extract(archive: Path, dest: Path,
                 keep: Callable[[str], bool] | None = None) -> Path:
    """Extract ``archive`` into the new folder ``dest`` after :func:`check_members`
    (every member is checked; only those whose name ``keep`` accepts are written)."""
    archive = Path(archive)
    zf = open_zip(archive, "zip archive")
    with zf:
        return extract_members(zf, check_members(zf, archive.name), dest, archive.name,
                               keep)


def extract_members(zf: zipfile.ZipFile, infos: list[zipfile.ZipInfo], dest: Path,
                    what: str, keep: Callable[[str], bool] | None = None) -> Path:
    """Write ``infos`` (those whose name ``keep`` accepts) of the open ``zf`` into the new
    folder ``dest``; they must come from
    :func:`check_members` of that same ``zf`` (so one opened archive is checked and
    extracted: nothing is read twice, nothing can change between the check and the
    extraction). Each target must resolve inside ``dest``, each entry must hold no more
    than its declared size; on a refusal ``dest`` is removed again."""
    if keep is not None:
        infos = [i for i in infos if keep(i.filename)]
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=False)
    root = dest.resolve()
    info = None
    try:
        for info in infos:
            target = (root / info.filename).resolve()
            if root not in target.parents and target != root:
                raise ArchiveError(f"{what}: entry {info.filename!r} resolves outside")
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src, open(target, "wb") as out:
                remaining = info.file_size
                while True:             # bounded by the declared size
                    chunk = src.read(1 << 20)
                    if not chunk:
                        break
                    remaining -= len(chunk)
                    if remaining < 0:
                        raise ArchiveError(f"{what}: entry {info.filename!r} is larger "
                                           "than declared")
                    out.write(chunk)
    except ArchiveError:
        shutil.rmtree(dest, ignore_errors=True)
        raise
    except ZIP_READ_ERRORS as exc:
        shutil.rmtree(dest, ignore_errors=True)
        name = info.filename if info is not None else "?"
        raise ArchiveError(f"{what}: entry {name!r} cannot be read "
                           f"({type(exc).__name__}: {exc})") from None
    except BaseException:
        shutil.rmtree(dest, ignore_errors=True)
        raise
    return dest


@contextmanager
def extracted(archive: Path, prefix: str = "lanekeep_"):
    """Extract into a fresh temporary folder, removed on exit (also on refusal)."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        yield safe_extract(archive, tmp / "x")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                          dtd_validation=False, huge_tree=False, remove_comments=True)


def parse_xml(data: bytes, what: str) -> etree._Element:
    """Parse XML from outside; refuse DTDs and entities, over-size documents, bad syntax."""
    if len(data) > MAX_XML_BYTES:
        raise ArchiveError(f"{what}: XML of {len(data)} bytes, more than {MAX_XML_BYTES}")
    head = data[:4096].lower()
    if b"<!doctype" in head or b"<!entity" in data.lower():
        raise ArchiveError(f"{what}: XML with a DTD or entity declarations is refused")
    try:
        tree = etree.fromstring(data, _PARSER)
    except etree.XMLSyntaxError as exc:
        raise ArchiveError(f"{what}: malformed XML ({exc})") from None
    doc = tree.getroottree().docinfo
    if doc.doctype or doc.internalDTD is not None:
        raise ArchiveError(f"{what}: XML with a DTD is refused")
    return tree


class CheckedFMU:
    """An FMU archive opened once and checked (:func:`open_fmu`): its zip (open until
    :meth:`close`, or the end of a ``with``), its checked members, the parsed
    modelDescription and its co-simulation modelIdentifier."""

    def __init__(self, path: Path, zf: zipfile.ZipFile, infos: list[zipfile.ZipInfo],
                 root: etree._Element, model_identifier: str) -> None:
        self.path, self.zf, self.infos = path, zf, infos
        self.root, self.model_identifier = root, model_identifier

    def extract(self, dest: Path, keep: Callable[[str], bool] | None = None) -> Path:
        """The checked members (those ``keep`` accepts) written into the new folder
        ``dest`` from this same opened archive (:func:`extract_members`)."""
        return extract_members(self.zf, self.infos, dest, self.path.name, keep)

    def close(self) -> None:
        self.zf.close()

    def __enter__(self) -> CheckedFMU:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_fmu(path: Path) -> CheckedFMU:
    """Open an FMU archive and check its members, its modelDescription.xml and its
    binary (:func:`check_fmu`), keeping it open for the extraction."""
    path = Path(path)
    zf = open_zip(path, "FMU")
    try:
        infos = check_members(zf, path.name)
        names = {i.filename: i for i in infos}
        if "modelDescription.xml" not in names:
            raise ArchiveError(f"{path.name}: no modelDescription.xml")
        data = read_member(zf, names["modelDescription.xml"], path.name, MAX_XML_BYTES)
        root = parse_xml(data, f"{path.name}/modelDescription.xml")
        from lanekeep.system.fmu_checks import (
            check_binary_header,
            check_content_guid,
            check_model_description,
        )
        ident = check_model_description(root, names, path.name)
        check_binary_header(zf, ident, path.name)
        check_content_guid(zf, root, path.name)
    except BaseException:
        zf.close()
        raise
    return CheckedFMU(path, zf, infos, root, ident)


def check_fmu(path: Path) -> etree._Element:
    """Check an FMU archive's members and its modelDescription.xml; return the XML root."""
    with open_fmu(path) as fmu:
        return fmu.root
