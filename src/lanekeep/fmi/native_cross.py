"""Cross-compile a native FMU for every platform with the ``ziglang`` pip package.

``python -m ziglang cc`` is clang with libc headers and import stubs for every target, so
one Linux machine builds:

============ ========================== ==============================================
FMU folder   zig target                 what it needs on the target
============ ========================== ==============================================
linux64      ``x86_64-linux-gnu.2.17``  glibc 2.17 or newer (no libstdc++)
win64        ``x86_64-windows-gnu``     KERNEL32 and the Universal CRT (Windows 10+)
darwin64     ``x86_64-macos.10.15`` and libSystem of macOS 10.15 (x86_64) or 11.0
             ``aarch64-macos.11.0``     (arm64, the first on Apple silicon); one universal
                                        file written here
                                        (:func:`lanekeep.fmi.binary_inspect.write_fat_macho`)
============ ========================== ==============================================

A macOS target names its deployment target (the ``.10.15`` of ``x86_64-macos.10.15``):
without one zig writes its own default, the newest macOS it knows (``LC_BUILD_VERSION minos
15.0`` with zig 0.17), and the binary then refuses to load on any older system.
:data:`MACOS_MIN` holds the versions; :func:`lanekeep.fmi.binary_inspect.read_macho_thin`
reads them back (``BinaryInfo.min_os``).

Each compile is cached by :func:`cache_key`, a hash of every input of the compile (zig's
version, the target, the flags and libraries, every staged source byte for byte, headers
and generated files included, and every header of the include folder, FMI 2.0 and FMI 3.0)
in ``$LANEKEEP_NATIVE_CACHE`` or ``~/.cache/lanekeep/native``; zig keeps its own cache of the
C runtimes (the first win64 build compiles the MinGW CRT: minutes).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from lanekeep.fmi.binary_inspect import write_fat_macho
from lanekeep.fmi.native_build import CFLAGS, NativeBuildError, c_files

#: The ziglang version this project pins (requirements.lock).
ZIGLANG_VERSION = "0.17.1"

#: The oldest macOS each darwin64 slice loads on (its deployment target): 10.15 Catalina
#: for x86_64, 11.0 Big Sur (the first macOS on Apple silicon) for arm64.
MACOS_MIN: dict[str, tuple[int, int]] = {"x86_64": (10, 15), "arm64": (11, 0)}

#: FMU platform folder -> (zig targets, file suffix).
PLATFORMS: dict[str, tuple[tuple[str, ...], str]] = {
    "linux64": (("x86_64-linux-gnu.2.17",), ".so"),
    "win64": (("x86_64-windows-gnu",), ".dll"),
    "darwin64": (("x86_64-macos.{}.{}".format(*MACOS_MIN["x86_64"]),
                  "aarch64-macos.{}.{}".format(*MACOS_MIN["arm64"])), ".dylib"),
}


def zig_cc() -> list[str]:
    """The command of zig's C compiler (the ``ziglang`` package of this interpreter)."""
    if importlib.util.find_spec("ziglang") is None:
        raise NativeBuildError("cross-compiling needs the ziglang package: "
                               f"pip install ziglang=={ZIGLANG_VERSION}")
    return [sys.executable, "-m", "ziglang", "cc"]


def zig_version() -> str:
    res = subprocess.run([sys.executable, "-m", "ziglang", "version"], capture_output=True,
                         text=True)
    if res.returncode != 0:
        raise NativeBuildError(f"zig does not run: {res.stderr.strip()}")
    return res.stdout.strip()


def cache_dir(path: Path | None = None) -> Path:
    if path is None:
        path = Path(os.environ.get("LANEKEEP_NATIVE_CACHE")
                    or Path.home() / ".cache" / "lanekeep" / "native")
    Path(path).mkdir(parents=True, exist_ok=True)
    return Path(path)


def _flags(target: str, name: str) -> list[str]:
    flags = [*CFLAGS, "-shared", "-s", "-target", target]
    if "macos" in target:
        flags += [f"-Wl,-install_name,@rpath/{name}"]
    return flags


#: Bumped when the key's layout changes, so no entry of an older layout is ever read.
CACHE_LAYOUT = b"lanekeep-native-cache-2"


def _libs(target: str) -> tuple[str, ...]:
    return () if "windows" in target else ("-lm",)


def cache_key(sources: dict[str, bytes], target: str, flags, zig: str, include_dir: Path,
              libs=()) -> str:
    """The cache key of one compile: a hash of every input that reaches the compiler.

    Parameters
    ----------
    sources : dict of str to bytes
        The staged files (C files, headers, generated files), name -> bytes.
    target : str
        The zig target.
    flags : sequence of str
        The compiler flags (:func:`_flags`).
    zig : str
        zig's version (:func:`zig_version`).
    include_dir : Path
        The folder of ``-I`` (FMPy's FMI 2.0 and FMI 3.0 headers): every file in it.
    libs : sequence of str
        The libraries linked.

    Returns
    -------
    str
        The hex SHA-256; every part is length-prefixed, so no two different inputs share
        their bytes.
    """
    h = hashlib.sha256()

    def feed(*parts: bytes) -> None:
        for part in parts:
            h.update(len(part).to_bytes(8, "little") + part)

    feed(CACHE_LAYOUT, zig.encode(), target.encode())
    feed(str(len(flags)).encode(), *(f.encode() for f in flags))
    feed(str(len(libs)).encode(), *(lib.encode() for lib in libs))
    headers = sorted(p for p in Path(include_dir).iterdir() if p.is_file())
    feed(str(len(headers)).encode())
    for path in headers:
        feed(path.name.encode(), path.read_bytes())
    feed(str(len(sources)).encode())
    for name in sorted(sources):
        feed(name.encode(), sources[name])
    return h.hexdigest()


def compile_target(sources: dict[str, bytes], target: str, name: str,
                   cache: Path | None = None) -> bytes:
    """Compile ``sources`` for one zig target into the shared library ``name``; cached by
    :func:`cache_key` (and the name)."""
    from lanekeep.fmi.build import fmi_headers

    flags = _flags(target, name)
    include = fmi_headers()
    libs = _libs(target)
    key = cache_key(sources, target, flags, zig_version(), include, libs)
    cached = cache_dir(cache) / f"{key}-{name}"
    if cached.is_file():
        return cached.read_bytes()
    with tempfile.TemporaryDirectory(prefix="lanekeep_zig_") as tmp_name:
        tmp = Path(tmp_name)
        for fname, data in sources.items():
            (tmp / fname).write_bytes(data)
        cmd = ["nice", "-n", "10", *zig_cc(), *flags, "-I", str(include), "-I", ".",
               "-o", name, *c_files(sources), *libs]
        if shutil.which("nice") is None:
            cmd = cmd[3:]
        res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if res.returncode != 0:
            raise NativeBuildError(f"zig cc -target {target} failed:\n{res.stderr}")
        data = (tmp / name).read_bytes()
    part = cached.with_suffix(".part")
    part.write_bytes(data)
    part.replace(cached)
    return data


def build_all_platforms(sources: dict[str, bytes], model_identifier: str,
                        cache_dir: Path | None = None) -> dict[str, bytes]:
    """``binaries/<platform>/<id><ext>`` -> bytes for linux64, win64 and darwin64."""
    out = {}
    for platform, (targets, ext) in PLATFORMS.items():
        name = model_identifier + ext
        thins = [compile_target(sources, t, name, cache_dir) for t in targets]
        out[f"binaries/{platform}/{name}"] = thins[0] if len(thins) == 1 else \
            write_fat_macho(thins)
    return out
