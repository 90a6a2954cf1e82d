"""Cross-compiled native FMU binaries (zig): what each exports and imports, read from the
ELF/PE/Mach-O files; the linux64 one runs under the C host; sources/ rebuilds it."""

from __future__ import annotations

import shutil
import struct
import subprocess
import zipfile

import pytest
import ziglang  # noqa: F401  (pinned in requirements.lock: a missing package fails, not skips)
from c_host import fmu_line, run_host, write_config
from fmpy.validation import validate_fmu
from native_fmu_helpers import Instance, Unpacked

from lanekeep.fmi.binary_inspect import (
    FMI2_COMMON_FUNCTIONS,
    FMI2_CS_FUNCTIONS,
    FMI2_ME_FUNCTIONS,
    BinaryFormatError,
    fat_slices,
    inspect_binary,
    read_elf,
    read_macho_thin,
    write_fat_macho,
)
from lanekeep.fmi.build import fmi_headers
from lanekeep.fmi.native_build import CFLAGS, build_trivial, project_root

#: zig builds every platform's C runtime once per machine (about 4 min for win64, cached
#: after): end-to-end, so in the slow suite
pytestmark = pytest.mark.slow

ROOT = project_root()
FMI2_CS = frozenset(FMI2_COMMON_FUNCTIONS + FMI2_CS_FUNCTIONS)
#: zig's Mach-O linker puts two linker-made data symbols in the export trie (the Mach-O header
#: of the image and the DSO handle); no function besides the FMI ones is exported.
MACHO_LINKER_SYMBOLS = frozenset({"_mh_dylib_header", "__dso_handle"})
C_RUNTIME = {
    "ELF": lambda lib: lib in ("libc.so.6", "libm.so.6"),
    "PE": lambda lib: lib.lower() in ("kernel32.dll", "msvcrt.dll", "ucrtbase.dll")
    or lib.lower().startswith("api-ms-win-crt-"),
    "Mach-O": lambda lib: lib == "/usr/lib/libSystem.B.dylib",
}


@pytest.fixture(scope="module")
def cross_fmu(tmp_path_factory):
    return build_trivial(tmp_path_factory.mktemp("cross"), cross=True)


@pytest.fixture(scope="module")
def binaries(cross_fmu):
    with zipfile.ZipFile(cross_fmu) as z:
        return {n.split("/")[1]: z.read(n) for n in z.namelist() if n.startswith("binaries/")}


def test_every_platform_is_there_and_validates(cross_fmu, binaries):
    assert sorted(binaries) == ["darwin64", "linux64", "win64"]
    assert validate_fmu(str(cross_fmu)) == []


@pytest.mark.parametrize("platform,fmt,archs", [
    ("linux64", "ELF", ["x86_64"]), ("win64", "PE", ["x86_64"]),
    ("darwin64", "Mach-O", ["x86_64", "arm64"])])
def test_exports_exactly_fmi2_cs_and_imports_only_the_c_runtime(binaries, platform, fmt, archs):
    infos = inspect_binary(binaries[platform])
    assert [i.arch for i in infos] == archs and {i.format for i in infos} == {fmt}
    for info in infos:
        exported = info.exports - (MACHO_LINKER_SYMBOLS if fmt == "Mach-O" else frozenset())
        assert exported == FMI2_CS, sorted(exported ^ FMI2_CS)
        assert not exported & set(FMI2_ME_FUNCTIONS)
        assert info.imports and all(C_RUNTIME[fmt](lib) for lib in info.imports), info.imports
        assert not any("stdc++" in lib or "gcc_s" in lib for lib in info.imports)


def test_linux64_needs_glibc_2_17_at_most(binaries):
    info = read_elf(binaries["linux64"])
    glibc = [tuple(int(x) for x in v.split("_")[1].split(".")) for v in info.versions
             if v.startswith("GLIBC_")]
    assert glibc and max(glibc) <= (2, 17), info.versions


def test_fat_file_layout(binaries):
    data = binaries["darwin64"]
    slices = fat_slices(data)
    assert [s[0] for s in slices] == [0x01000007, 0x0100000C]      # CPU_TYPE_X86_64, ARM64
    for cpu, _sub, off, size, align in slices:
        assert off % (1 << align) == 0 and off + size <= len(data)
        assert data[off:off + 4] == b"\xcf\xfa\xed\xfe"              # MH_MAGIC_64
        assert struct.unpack_from("<i", data, off + 4)[0] == cpu


def test_darwin64_slices_declare_their_macos_deployment_target(binaries):
    """Not zig's default (the newest macOS it knows, 15.0 with zig 0.17): 10.15 for x86_64
    and 11.0, the first macOS of Apple silicon, for arm64 (issue 20)."""
    assert {i.arch: i.min_os for i in inspect_binary(binaries["darwin64"])} == \
        {"x86_64": (10, 15, 0), "arm64": (11, 0, 0)}


def test_macho_deployment_target_from_either_load_command():
    """LC_BUILD_VERSION (0x32: platform, minos, sdk, ntools) and the older
    LC_VERSION_MIN_MACOSX (0x24: version, sdk); versions as xxxx.yy.zz nibbles."""
    def thin(*cmds):
        body = b"".join(cmds)
        return struct.pack("<IiiIIIII", 0xFEEDFACF, 0x01000007, 3, 6, len(cmds), len(body),
                           0, 0) + body

    build = struct.pack("<IIIIII", 0x32, 24, 1, (10 << 16) | (15 << 8) | 7, 14 << 16, 0)
    assert read_macho_thin(thin(build)).min_os == (10, 15, 7)
    old = struct.pack("<IIII", 0x24, 16, (10 << 16) | (13 << 8), 11 << 16)
    assert read_macho_thin(thin(old)).min_os == (10, 13, 0)
    ios = struct.pack("<IIIIII", 0x32, 24, 2, 12 << 16, 14 << 16, 0)    # PLATFORM_IOS
    assert read_macho_thin(thin(ios)).min_os is None
    assert read_macho_thin(thin()).min_os is None


def test_fat_writer_round_trip():
    def thin(cpu, sub, body):
        return struct.pack("<IiiIIIII", 0xFEEDFACF, cpu, sub, 6, 0, 0, 0, 0) + body

    a, b = thin(0x01000007, 3, b"A" * 100), thin(0x0100000C, 0, b"B" * 5000)
    fat = write_fat_macho([a, b], align_log2=12)
    (c1, s1, o1, n1, al1), (c2, s2, o2, n2, al2) = fat_slices(fat)
    assert (c1, s1, n1, c2, s2, n2, al1, al2) == (0x01000007, 3, len(a), 0x0100000C, 0, len(b),
                                                  12, 12)
    assert fat[o1:o1 + n1] == a and fat[o2:o2 + n2] == b and o1 % 4096 == o2 % 4096 == 0
    with pytest.raises(BinaryFormatError):
        write_fat_macho([b"\x7fELF" + b"\0" * 60])
    with pytest.raises(BinaryFormatError):
        inspect_binary(b"garbage!")


def test_elf_reader_agrees_with_binutils(binaries, tmp_path):
    """An independent reading where the tools exist (nm, readelf of binutils)."""
    if shutil.which("nm") is None or shutil.which("readelf") is None:
        pytest.skip("binutils not installed")
    so = tmp_path / "x.so"
    so.write_bytes(binaries["linux64"])
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                        text=True, check=True).stdout.split()
    assert {w for w in nm if w.startswith("fmi2")} == read_elf(so.read_bytes()).exports
    dyn = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True,
                         check=True).stdout
    needed = [line.split("[")[1].rstrip("]") for line in dyn.splitlines() if "(NEEDED)" in line]
    assert tuple(needed) == read_elf(so.read_bytes()).imports


def _unpack_with(cross_fmu, tmp, so_bytes=None):
    u = Unpacked(cross_fmu, tmp)
    if so_bytes is not None:
        (u.dir / "binaries" / "linux64" / "Trivial.so").write_bytes(so_bytes)
    return u


def _host_run(host, u, tmp):
    """Two instances of the trivial FMU ``u`` chained in the C host, 50 steps."""
    lines = [fmu_line(s, u) for s in (0, 1)] + [f"link 0 {u.vr['y']} 1 {u.vr['u']}",
                                               f"record 1 {u.vr['y']} y"]
    return run_host(host, write_config(lines, tmp), 50, timeout=60)


def test_zig_linux64_runs_under_the_c_host(cross_fmu, host, tmp_path):
    res = _host_run(host, _unpack_with(cross_fmu, tmp_path / "u"), tmp_path)
    assert res.returncode == 0, res.stderr
    assert len(res.stdout.splitlines()) == 52


def test_sources_rebuild_the_fmu_with_the_system_cc(cross_fmu, host, tmp_path, real_cc):
    """sources/ alone (as a tool would compile it) gives the binary native_build makes with
    cc, byte for byte, and it behaves as the zig one (same host output, same FMPy run)."""
    u = Unpacked(cross_fmu, tmp_path / "u")
    src = u.dir / "sources"
    out = tmp_path / "rebuilt.so"
    cfiles = sorted(p.name for p in src.glob("*.c"))
    subprocess.run(["cc", *CFLAGS, "-shared", "-I", str(fmi_headers()), "-I", ".", "-o",
                    str(out), *cfiles, "-lm"], cwd=src, check=True)
    reference = build_trivial(tmp_path / "ref")           # the non-cross build: system cc
    with zipfile.ZipFile(reference) as z:
        assert out.read_bytes() == z.read("binaries/linux64/Trivial.so")
    zig_run = _host_run(host, u, tmp_path)
    cc_run = _host_run(host, _unpack_with(cross_fmu, tmp_path / "v", out.read_bytes()), tmp_path)
    assert cc_run.returncode == zig_run.returncode == 0
    assert cc_run.stdout == zig_run.stdout
    i = Instance(_unpack_with(cross_fmu, tmp_path / "w", out.read_bytes()))
    i.init()
    i.set("u", 2.5)
    assert i.step(0.0, 0.04) == 0 and i.get("y") == 2.5
    i.free()
