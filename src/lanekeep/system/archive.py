"""Safe handling of the archives and XML the project reads (FMUs, SSPs, SSD/SSV).

Everything from outside is treated as hostile until checked:

* :func:`safe_extract` refuses a zip entry whose name is absolute, has a drive or a
  ``..`` component, is a symbolic link or a duplicate; refuses archives with too many
  entries, an absurd total uncompressed size or compression ratio (zip bombs); and
  writes only below the destination folder, which it removes again if it refuses.
* :func:`parse_xml` refuses a document that carries a DTD (so no entity can be
  declared, expanded or fetched), reads nothing from the network, and bounds size.
"""

from __future__ import annotations

import shutil
import stat
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path, PurePosixPath

from lxml import etree

from lanekeep.errors import ArchiveError

MAX_ENTRIES = 20_000
MAX_TOTAL_BYTES = 1 << 30          # 1 GiB uncompressed
MAX_RATIO = 200                    # uncompressed / compressed, per entry (> 1 MiB)
MAX_XML_BYTES = 64 << 20


def check_members(zf: zipfile.ZipFile, what: str) -> list[zipfile.ZipInfo]:
    """The members of ``zf``, or ArchiveError naming the first unsafe one."""
    infos = zf.infolist()
    if len(infos) > MAX_ENTRIES:
        raise ArchiveError(f"{what}: {len(infos)} entries, more than {MAX_ENTRIES}")
    seen, total = set(), 0
    for info in infos:
        name = info.filename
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
        total += info.file_size
        if total > MAX_TOTAL_BYTES:
            raise ArchiveError(f"{what}: uncompressed size exceeds {MAX_TOTAL_BYTES} bytes")
        if info.file_size > (1 << 20) and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise ArchiveError(f"{what}: entry {name!r} expands {info.file_size} bytes from "
                               f"{info.compress_size} (ratio above {MAX_RATIO})")
    return infos


def safe_extract(archive: Path, dest: Path) -> Path:
    """Extract ``archive`` into the new folder ``dest`` after :func:`check_members`."""
    archive, dest = Path(archive), Path(dest)
    what = archive.name
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ArchiveError(f"{what}: not a readable zip archive ({exc})") from None
    with zf:
        infos = check_members(zf, what)
        dest.mkdir(parents=True, exist_ok=False)
        root = dest.resolve()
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
        except Exception:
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


def check_fmu(path: Path) -> etree._Element:
    """Check an FMU archive's members and its modelDescription.xml; return the XML root."""
    path = Path(path)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ArchiveError(f"{path.name}: not a readable FMU ({exc})") from None
    with zf:
        check_members(zf, path.name)
        try:
            data = zf.read("modelDescription.xml")
        except KeyError:
            raise ArchiveError(f"{path.name}: no modelDescription.xml") from None
    return parse_xml(data, f"{path.name}/modelDescription.xml")
