"""Read what a shared library exports and imports: ELF, PE and Mach-O (thin and fat), in Python.

Only the structures needed are read, from the formats' public specifications:

* **ELF64** (little-endian): the dynamic symbol table ``SHT_DYNSYM`` (defined, global or weak,
  default visibility = exported), ``DT_NEEDED`` of ``SHT_DYNAMIC`` (the libraries), and the
  version needs of ``SHT_GNU_verneed`` (e.g. ``GLIBC_2.14``: the oldest glibc that loads it);
* **PE32+**: the export directory's name table and the import (and delay-import) descriptors'
  DLL names;
* **Mach-O 64** (``0xfeedfacf``) and **fat** (``0xcafebabe``, big-endian ``fat_arch`` records):
  the dyld export trie (``LC_DYLD_INFO_ONLY`` or ``LC_DYLD_EXPORTS_TRIE``; without one, the
  ``LC_SYMTAB`` external symbols defined in a section), the ``LC_LOAD_DYLIB`` family, and the
  deployment target: ``LC_BUILD_VERSION`` (``platform``, ``minos``) or, in older files,
  ``LC_VERSION_MIN_MACOSX`` (``version``), a version ``X.Y.Z`` packed as ``xxxx.yy.zz``
  nibbles of a 32-bit word (the oldest macOS that loads the file).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

#: The FMI 2.0 functions of a co-simulation FMU: the common ones and the CS ones.
FMI2_COMMON_FUNCTIONS = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative")
FMI2_CS_FUNCTIONS = (
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus")
FMI2_ME_FUNCTIONS = (
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates")

MACHO_CPU = {0x01000007: "x86_64", 0x0100000C: "arm64"}
ELF_MACHINE = {62: "x86_64", 183: "aarch64"}
PE_MACHINE = {0x8664: "x86_64", 0xAA64: "arm64", 0x14C: "i386"}


class BinaryFormatError(ValueError):
    """The bytes are not a shared library of a supported format (or are damaged)."""


@dataclass(frozen=True)
class BinaryInfo:
    """What one (thin) shared library exports and needs."""

    format: str                 # "ELF", "PE" or "Mach-O"
    arch: str
    exports: frozenset[str]
    imports: tuple[str, ...]    # needed libraries, in file order
    versions: tuple[str, ...] = ()   # ELF symbol versions needed (e.g. GLIBC_2.14)
    #: Mach-O: the oldest macOS that loads it, (major, minor, patch); None if not declared
    min_os: tuple[int, int, int] | None = None


def _cstr(data: bytes, off: int) -> str:
    if not 0 <= off < len(data):
        raise BinaryFormatError(f"string offset {off} outside the file")
    end = data.find(b"\0", off)
    return data[off:end if end >= 0 else len(data)].decode("utf-8", "replace")


def _unpack(fmt: str, data: bytes, off: int) -> tuple:
    try:
        return struct.unpack_from(fmt, data, off)
    except struct.error as exc:
        raise BinaryFormatError(f"truncated at offset {off}") from exc


# ---------------------------------------------------------------- ELF

def read_elf(data: bytes) -> BinaryInfo:
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise BinaryFormatError("not a little-endian ELF64 file")
    machine, = _unpack("<H", data, 0x12)
    shoff, = _unpack("<Q", data, 0x28)
    shentsize, shnum, _ = _unpack("<HHH", data, 0x3A)
    sections = [_unpack("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    exports, needed, versions = set(), [], []
    for (_, sh_type, _, _, off, size, link, info, _, entsize) in sections:
        if sh_type == 11:                       # SHT_DYNSYM
            stroff = sections[link][4]
            for k in range(size // (entsize or 24)):
                st_name, st_info, st_other, st_shndx, _, _ = _unpack("<IBBHQQ", data,
                                                                    off + k * 24)
                bind, typ, vis = st_info >> 4, st_info & 0xF, st_other & 0x3
                if st_shndx != 0 and bind in (1, 2) and vis == 0 and typ not in (3, 4):
                    exports.add(_cstr(data, stroff + st_name))
        elif sh_type == 6:                      # SHT_DYNAMIC
            stroff = sections[link][4]
            for k in range(size // 16):
                tag, val = _unpack("<qQ", data, off + k * 16)
                if tag == 0:
                    break
                if tag == 1:                    # DT_NEEDED
                    needed.append(_cstr(data, stroff + val))
        elif sh_type == 0x6FFFFFFE:             # SHT_GNU_verneed
            stroff = sections[link][4]
            pos = off
            for _ in range(info):
                _, cnt, _, aux, nxt = _unpack("<HHIII", data, pos)
                apos = pos + aux
                for _ in range(cnt):
                    _, _, _, name, anext = _unpack("<IHHII", data, apos)
                    versions.append(_cstr(data, stroff + name))
                    apos += anext
                pos += nxt
    return BinaryInfo("ELF", ELF_MACHINE.get(machine, str(machine)), frozenset(exports),
                      tuple(needed), tuple(versions))


# ---------------------------------------------------------------- PE

def read_pe(data: bytes) -> BinaryInfo:
    if data[:2] != b"MZ":
        raise BinaryFormatError("not a PE file (no MZ header)")
    pe, = _unpack("<I", data, 0x3C)
    if data[pe:pe + 4] != b"PE\0\0":
        raise BinaryFormatError("not a PE file (no PE signature)")
    machine, nsec, _, _, _, optsize, _ = _unpack("<HHIIIHH", data, pe + 4)
    opt = pe + 24
    magic, = _unpack("<H", data, opt)
    if magic != 0x20B:
        raise BinaryFormatError("not a PE32+ (64-bit) image")
    ndirs, = _unpack("<I", data, opt + 108)
    dirs = [_unpack("<II", data, opt + 112 + 8 * i) for i in range(min(ndirs, 16))]
    secs = [_unpack("<8sIIII", data, opt + optsize + 40 * i) for i in range(nsec)]

    def off(rva: int) -> int:
        for _, vsize, va, rawsize, rawptr in secs:
            if va <= rva < va + max(vsize, rawsize):
                return rawptr + (rva - va)
        raise BinaryFormatError(f"RVA {rva:#x} in no section")

    exports: set[str] = set()
    if len(dirs) > 0 and dirs[0][0]:
        (_, _, _, _, _, _, _, nnames, _, names_rva, _) = _unpack("<IIHHIIIIIII", data,
                                                                 off(dirs[0][0]))
        for i in range(nnames):
            rva, = _unpack("<I", data, off(names_rva) + 4 * i)
            exports.add(_cstr(data, off(rva)))
    imports: list[str] = []
    for index, size in ((1, 20), (13, 32)):    # import and delay-import descriptors
        if len(dirs) > index and dirs[index][0]:
            pos = off(dirs[index][0])
            while True:
                desc = data[pos:pos + size]
                if len(desc) < size or not any(desc):
                    break
                name_rva, = struct.unpack_from("<I", desc, 12 if index == 1 else 4)
                imports.append(_cstr(data, off(name_rva)))
                pos += size
    return BinaryInfo("PE", PE_MACHINE.get(machine, hex(machine)), frozenset(exports),
                      tuple(imports))


# ---------------------------------------------------------------- Mach-O

LC_SYMTAB = 0x2
LC_DYLD_INFO_ONLY = 0x80000022
LC_DYLD_EXPORTS_TRIE = 0x80000033
LC_VERSION_MIN_MACOSX = 0x24
LC_BUILD_VERSION = 0x32
PLATFORM_MACOS = 1
LC_DYLIBS = {0xC: "load", 0x80000018: "weak", 0x8000001F: "reexport", 0x20: "lazy",
             0x80000023: "upward"}


def _uleb(data: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if pos >= len(data):
            raise BinaryFormatError("truncated ULEB128")
        b = data[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, pos


def _export_trie(data: bytes, start: int, size: int) -> set[str]:
    """The names in a dyld export trie (what dyld lets others bind to)."""
    names, todo, seen = set(), [(0, "")], set()
    trie = data[start:start + size]
    while todo:
        node, prefix = todo.pop()
        if node in seen or node >= len(trie):
            raise BinaryFormatError("malformed export trie")
        seen.add(node)
        terminal, pos = _uleb(trie, node)
        if terminal:
            names.add(prefix)
        pos += terminal
        nchildren = trie[pos]
        pos += 1
        for _ in range(nchildren):
            end = trie.index(b"\0", pos)
            edge = trie[pos:end].decode("utf-8", "replace")
            child, pos = _uleb(trie, end + 1)
            todo.append((child, prefix + edge))
    return names


def macho_version(word: int) -> tuple[int, int, int]:
    """``xxxx.yy.zz`` of a Mach-O version word: (major, minor, patch)."""
    return word >> 16, (word >> 8) & 0xFF, word & 0xFF


def read_macho_thin(data: bytes) -> BinaryInfo:
    magic, cputype, _, _, ncmds, _, _, _ = _unpack("<IiiIIIII", data, 0)
    if magic != 0xFEEDFACF:
        raise BinaryFormatError("not a 64-bit little-endian Mach-O file")
    pos, exports, imports, trie = 32, set(), [], None
    min_os: tuple[int, int, int] | None = None
    for _ in range(ncmds):
        cmd, size = _unpack("<II", data, pos)
        if size < 8:
            raise BinaryFormatError("bad load command size")
        if cmd in LC_DYLIBS:
            name_off, = _unpack("<I", data, pos + 8)
            imports.append(_cstr(data, pos + name_off))
        elif cmd == LC_SYMTAB:
            symoff, nsyms, stroff, _ = _unpack("<IIII", data, pos + 8)
            for k in range(nsyms):
                strx, ntype, _, _, _ = _unpack("<IBBHQ", data, symoff + 16 * k)
                if ntype & 0xE0 or not ntype & 0x01 or ntype & 0x10 or (ntype & 0x0E) != 0x0E:
                    continue                    # stab, not external, private, not defined
                name = _cstr(data, stroff + strx)
                exports.add(name.removeprefix("_"))
        elif cmd == LC_DYLD_INFO_ONLY:
            export_off, export_size = _unpack("<II", data, pos + 40)
            if export_size:
                trie = _export_trie(data, export_off, export_size)
        elif cmd == LC_DYLD_EXPORTS_TRIE:
            trie = _export_trie(data, *_unpack("<II", data, pos + 8))
        elif cmd == LC_BUILD_VERSION:
            platform, minos = _unpack("<II", data, pos + 8)
            if platform == PLATFORM_MACOS:      # (iOS, tvOS, ... slices: no macOS minimum)
                min_os = macho_version(minos)
        elif cmd == LC_VERSION_MIN_MACOSX and min_os is None:
            min_os = macho_version(_unpack("<I", data, pos + 8)[0])
        pos += size
    if trie is not None:        # the export trie is what dyld exports; the symbol table
        exports = {n.removeprefix("_") for n in trie}   # may list more
    arch = MACHO_CPU.get(cputype & 0xFFFFFFFF, hex(cputype & 0xFFFFFFFF))
    return BinaryInfo("Mach-O", arch, frozenset(exports), tuple(imports), min_os=min_os)


def fat_slices(data: bytes) -> list[tuple[int, int, int, int, int]]:
    """(cputype, cpusubtype, offset, size, align) of each slice of a fat Mach-O file."""
    magic, n = _unpack(">II", data, 0)
    if magic != 0xCAFEBABE:
        raise BinaryFormatError("not a fat Mach-O file")
    return [_unpack(">IIIII", data, 8 + 20 * i) for i in range(n)]


def write_fat_macho(thins: list[bytes], align_log2: int = 14) -> bytes:
    """A universal (fat) Mach-O file holding the thin 64-bit files ``thins``.

    The fat header is big-endian: ``0xcafebabe``, the number of slices, then per slice
    ``cputype, cpusubtype, offset, size, align`` (align as a power of two); each slice starts
    at a multiple of ``2**align_log2`` (16 KiB, the arm64 page size).
    """
    step = 1 << align_log2
    header = struct.pack(">II", 0xCAFEBABE, len(thins))
    offset = -(-(8 + 20 * len(thins)) // step) * step
    records, body = [], b""
    for thin in thins:
        magic, cputype, cpusubtype = struct.unpack_from("<IiI", thin, 0)
        if magic != 0xFEEDFACF:
            raise BinaryFormatError("a slice is not a thin 64-bit Mach-O file")
        records.append(struct.pack(">IIIII", cputype & 0xFFFFFFFF, cpusubtype, offset,
                                   len(thin), align_log2))
        body += thin
        pad = -len(thin) % step
        body += b"\0" * pad
        offset += len(thin) + pad
    head = header + b"".join(records)
    head += b"\0" * (-(len(head)) % step)
    return head + body


def inspect_binary(data: bytes) -> list[BinaryInfo]:
    """One :class:`BinaryInfo` per architecture in the file (several for a fat Mach-O)."""
    if data[:4] == b"\x7fELF":
        return [read_elf(data)]
    if data[:2] == b"MZ":
        return [read_pe(data)]
    if data[:4] == b"\xcf\xfa\xed\xfe":
        return [read_macho_thin(data)]
    if data[:4] == b"\xca\xfe\xba\xbe":
        return [read_macho_thin(data[o:o + s]) for _, _, o, s, _ in fat_slices(data)]
    raise BinaryFormatError("unknown binary format")
