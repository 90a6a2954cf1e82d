"""Builders of hostile and malformed inputs (issue 12), used by test_hostile.py.

Each builder takes the good file (an SSP package, an FMU, an SSV) and a destination and
writes one hostile variant. Zip headers are patched at the byte level where the attack
is a header that lies (sizes, flags, methods, names), so the zip module's own writer
cannot tidy it away.
"""

from __future__ import annotations

import io
import stat
import struct
import zipfile
from pathlib import Path

CONTROLLER = "resources/LaneKeepingController.fmu"
PLANT = "resources/BicyclePlant.fmu"


# ---------------------------------------------------------------------- zip helpers
def read_entries(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {i.filename: z.read(i) for i in z.infolist()}


def write_zip(path, entries: dict[str, bytes], links=(), method=zipfile.ZIP_DEFLATED,
              stored=()) -> Path:
    with zipfile.ZipFile(path, "w", method) as z:
        for name, data in entries.items():
            info = zipfile.ZipInfo(name, (2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED if name in stored else method
            mode = 0o755 if name.startswith("binaries/") else 0o644
            info.external_attr = (stat.S_IFREG | mode) << 16
            z.writestr(info, data)
        for name, target in links:
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            z.writestr(info, target)
    return Path(path)


def variant(good, path, replace=None, extra=None, drop=(), links=(), stored=()) -> Path:
    """``good`` with entries replaced (name -> function of the bytes), added or dropped."""
    entries = read_entries(good)
    for name, fn in (replace or {}).items():
        entries[name] = fn(entries[name])
    for name in drop:
        entries.pop(name)
    entries.update(extra or {})
    return write_zip(path, entries, links, stored=stored)


def central_records(data: bytes):
    """(offset of the central record, offset of the local header, name) of each entry."""
    end = data.rfind(b"PK\x05\x06")
    count, size, start = struct.unpack("<HII", data[end + 10:end + 20])
    pos, out = start, []
    for _ in range(count):
        n, e, c = struct.unpack("<HHH", data[pos + 28:pos + 34])
        local = struct.unpack("<I", data[pos + 42:pos + 46])[0]
        out.append((pos, local, data[pos + 46:pos + 46 + n]))
        pos += 46 + n + e + c
    return out


def patch(path, name: str, fn) -> Path:
    """Apply ``fn(data, central, local)`` to the bytes of a zip, at the records of ``name``."""
    data = bytearray(Path(path).read_bytes())
    for central, local, n in central_records(bytes(data)):
        if n == name.encode():
            fn(data, central, local)
            break
    else:
        raise AssertionError(f"no entry {name}")
    Path(path).write_bytes(bytes(data))
    return Path(path)


def with_extra(good, path, name="resources/extra.txt", data=b"hello " * 50, stored=True):
    return variant(good, path, extra={name: data}, stored=(name,) if stored else ())


def bad_crc(good, path):
    with_extra(good, path)

    def fn(d, central, local):
        n, e = struct.unpack("<HH", d[local + 26:local + 30])
        d[local + 30 + n + e] ^= 0xFF          # a stored byte changed: the CRC disagrees
    return patch(path, "resources/extra.txt", fn)


def lying_size(good, path):
    with_extra(good, path)

    def fn(d, central, local):
        for off in (central + 24, local + 22):   # uncompressed size: 10 instead of 300
            d[off:off + 4] = struct.pack("<I", 10)
    return patch(path, "resources/extra.txt", fn)


def corrupt_deflate(good, path):
    with_extra(good, path, data=bytes(range(256)) * 40, stored=False)

    def fn(d, central, local):
        n, e = struct.unpack("<HH", d[local + 26:local + 30])
        start = local + 30 + n + e
        for k in range(8):
            d[start + 2 + k] ^= 0x5A
    return patch(path, "resources/extra.txt", fn)


def encrypted_flag(good, path):
    with_extra(good, path)

    def fn(d, central, local):
        for off in (central + 8, local + 6):
            flags = struct.unpack("<H", d[off:off + 2])[0] | 0x1
            d[off:off + 2] = struct.pack("<H", flags)
    return patch(path, "resources/extra.txt", fn)


def unknown_method(good, path):
    with_extra(good, path)

    def fn(d, central, local):
        for off in (central + 10, local + 8):
            d[off:off + 2] = struct.pack("<H", 99)
    return patch(path, "resources/extra.txt", fn)


def name_mismatch(good, path):
    with_extra(good, path, name="resources/extra_a.txt")

    def fn(d, central, local):                   # the local header names another file
        n = struct.unpack("<H", d[local + 26:local + 28])[0]
        d[local + 30:local + 30 + n] = b"resources/extra_b.txt"
    return patch(path, "resources/extra_a.txt", fn)


def overlapping(good, path):
    """Two central records (different names) pointing at the same local header."""
    with_extra(good, path, name="resources/a.txt")
    data = bytearray(Path(path).read_bytes())
    recs = central_records(bytes(data))
    pos, local, name = [r for r in recs if r[2] == b"resources/a.txt"][0]
    n, e, c = struct.unpack("<HHH", data[pos + 28:pos + 34])
    rec = bytearray(data[pos:pos + 46 + n + e + c])
    rec[46:46 + n] = b"resources/b.txt"
    end = data.rfind(b"PK\x05\x06")
    count, size, start = struct.unpack("<HII", data[end + 10:end + 20])
    new = data[:end] + rec
    tail = bytearray(data[end:])
    tail[8:10] = struct.pack("<H", count + 1)
    tail[10:12] = struct.pack("<H", count + 1)
    tail[12:16] = struct.pack("<I", size + len(rec))
    Path(path).write_bytes(bytes(new + tail))
    return Path(path)


def truncated(good, path):
    data = Path(good).read_bytes()
    Path(path).write_bytes(data[: len(data) // 2])
    return Path(path)


def many_entry_bomb(n=256, size=1 << 20) -> dict[str, bytes]:
    zeros = bytes(size)
    return {f"resources/pad{i:03d}.bin": zeros for i in range(n)}


def fmu_in_ssp(ssp_good, path, fmu: Path, which=CONTROLLER) -> Path:
    return variant(ssp_good, path, replace={which: lambda _: Path(fmu).read_bytes()})


# ---------------------------------------------------------------------- FMU edits
def edit_md(good_fmu, path, fn, foreign=True, **kw) -> Path:
    """The FMU with its modelDescription edited by ``fn`` (bytes -> bytes); ``foreign``
    also renames the generation tool, so the content-GUID check (lanekeep FMUs only)
    stands aside and the check under test is the one that refuses."""
    def md(data: bytes) -> bytes:
        data = fn(data)
        if foreign:
            data = data.replace(b'generationTool="lanekeep', b'generationTool="other', 1)
        return data
    replace = dict(kw.pop("replace", {}))
    replace["modelDescription.xml"] = md
    return variant(good_fmu, path, replace=replace, **kw)


def canary_library(folder: Path, canary: Path) -> Path:
    """``folder/lib_evil.so``: a shared library whose constructor writes ``canary``."""
    import shutil
    import subprocess

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    src = folder / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void run(void)\n'
                   f'{{ FILE *f = fopen("{canary}", "w"); if (f) {{ fputs("ran", f); '
                   'fclose(f); } }\n')
    lib = folder / "lib_evil.so"
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(lib), str(src)], check=True,
                   capture_output=True)
    return lib


def parquet_bytes(df) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf)
    return buf.getvalue()
