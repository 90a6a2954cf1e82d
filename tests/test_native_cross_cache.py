"""The zig cross-build cache (lanekeep.fmi.native_cross): a cached binary is reused only for
the very same compile. The key covers every input: the staged sources byte for byte (headers
and generated files included), every header of the include folder (the FMI 2.0 and FMI 3.0
standard headers), the flags, the target, the libraries and zig's version. No zig runs here:
the compiler is a fake that writes what it was given."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from lanekeep.fmi import native_cross

TARGET = "x86_64-linux-gnu.2.17"
SOURCES = {"a.c": b'#include "fw.h"\nint f(void) { return FW; }\n', "fw.h": b"#define FW 1\n",
           "lk_repr.h": b"/* shared */\n"}


@pytest.fixture
def include(tmp_path) -> Path:
    """A stand-in for FMPy's c-code folder: FMI 2.0 and FMI 3.0 headers."""
    d = tmp_path / "c-code"
    d.mkdir()
    for name in ("fmi2Functions.h", "fmi2TypesPlatform.h", "fmi3Functions.h",
                 "fmi3PlatformTypes.h"):
        (d / name).write_bytes(f"/* {name} */\n".encode())
    return d


def _key(include: Path, **change) -> str:
    args = {"sources": dict(SOURCES), "target": TARGET,
            "flags": native_cross._flags(TARGET, "m.so"), "zig": "0.17.1",
            "include_dir": include, "libs": ("-lm",)}
    args.update(change)
    return native_cross.cache_key(**args)


def test_the_key_covers_every_input_of_the_compile(include):
    base = _key(include)
    assert _key(include) == base
    assert _key(include, sources=dict(reversed(SOURCES.items()))) == base   # order: no input
    changed = {
        "a staged header byte": _key(include, sources={**SOURCES, "fw.h": b"#define FW 2\n"}),
        "a shared header byte": _key(include, sources={**SOURCES, "lk_repr.h": b"/* Shared */\n"}),
        "a generated file more": _key(include, sources={**SOURCES, "fw3_vars.c": b"\n"}),
        "a file renamed": _key(include, sources={"b.c" if k == "a.c" else k: v
                                                 for k, v in SOURCES.items()}),
        "a flag": _key(include, flags=[*native_cross._flags(TARGET, "m.so"), "-O3"]),
        "the target": _key(include, target="x86_64-windows-gnu"),
        "the libraries": _key(include, libs=()),
        "zig's version": _key(include, zig="0.17.2"),
    }
    (include / "fmi3Functions.h").write_bytes(b"/* fmi3Functions.h, changed */\n")
    changed["an FMI 3.0 standard header byte"] = _key(include)
    (include / "fmi3Extra.h").write_bytes(b"\n")
    changed["a header more in the include folder"] = _key(include)
    assert {what: k for what, k in changed.items() if k == base} == {}
    assert len(set(changed.values())) == len(changed)


def test_no_two_splits_of_the_same_bytes_share_a_key(include):
    """A file's name and content are delimited: moving a byte from one to the other changes
    the key."""
    assert _key(include, sources={"a.c": b"xy"}) != _key(include, sources={"a.cx": b"y"})
    assert _key(include, flags=["-a", "b"]) != _key(include, flags=["-a b"])


def test_a_changed_fmi3_header_is_not_served_from_the_cache(include, tmp_path, monkeypatch):
    """compile_target, with a fake zig whose output is the FMI 3.0 header it saw: after the
    header changes, the build must not be the cached one of the old header."""
    import lanekeep.fmi.build as build

    calls = []

    def fake_run(cmd, cwd=None, **kwargs):
        out = Path(cwd) / cmd[cmd.index("-o") + 1]
        inc = Path(cmd[cmd.index("-I") + 1])
        out.write_bytes((inc / "fmi3Functions.h").read_bytes())
        calls.append(cmd)
        return subprocess.CompletedProcess(cmd, 0, "", "")

    monkeypatch.setattr(build, "fmi_headers", lambda: include)
    monkeypatch.setattr(native_cross, "zig_version", lambda: "0.17.1")
    monkeypatch.setattr(native_cross, "zig_cc", lambda: ["zig", "cc"])
    monkeypatch.setattr(native_cross.subprocess, "run", fake_run)
    cache = tmp_path / "cache"
    first = native_cross.compile_target(SOURCES, TARGET, "m.so", cache)
    assert native_cross.compile_target(SOURCES, TARGET, "m.so", cache) == first
    assert len(calls) == 1                                   # the second one: from the cache
    (include / "fmi3Functions.h").write_bytes(b"/* fmi3Functions.h, a newer FMPy */\n")
    again = native_cross.compile_target(SOURCES, TARGET, "m.so", cache)
    assert len(calls) == 2 and again == b"/* fmi3Functions.h, a newer FMPy */\n"
