"""A content-keyed cache of the test session's C compiles (``cc ... -o OUT``).

conftest.py puts a ``cc`` on PATH that runs this file: a compile of the same sources with the
same flags by the same compiler copies its earlier output (and replays its stdout and
stderr) instead of compiling again. Everything else goes to the real compiler untouched:
no ``-o``, preprocessing, queries (``-print-file-name=``), or a failing compile (never
cached). The key is the compiler (its resolved path, size and mtime), every flag but the
output path, the input file names and the preprocessed text of the inputs (``cc -E -P`` with
the same flags: every header, macro and ``-I`` folder as this compile sees them), and the
environment variables that steer gcc's link. The cache lives in a folder of this user's
(``LANEKEEP_CC_CACHE``, mode 0700, refused when anyone else owns it or can write it);
``LANEKEEP_CC_CACHE=off`` in a test's environment (the ``real_cc`` fixture) compiles for
real, for the tests whose point is what the compiler does (a build reproduced byte for byte).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

REAL = "LANEKEEP_REAL_CC"
FOLDER = "LANEKEEP_CC_CACHE"
ENV_KEYS = ("SOURCE_DATE_EPOCH", "LIBRARY_PATH", "LD_RUN_PATH", "GCC_EXEC_PREFIX",
            "COMPILER_PATH", "CPATH", "C_INCLUDE_PATH")
SOURCES = (".c", ".i", ".s", ".S")
QUERIES = ("-E", "-M", "-MM", "-S", "-v", "--version", "-dumpversion", "-dumpfullversion",
           "-dumpmachine")


def safe_folder(path: Path) -> bool:
    """``path`` exists (made 0700 if not) as a folder this user owns that no one else can
    write."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = path.lstat()
    except OSError:
        return False
    return (stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid()
            and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH))


def _split(args: list[str]):
    """(output, the flags without ``-o OUT``, input names); output None: not a compile to
    cache."""
    out, flags, inputs, i = None, [], [], 0
    while i < len(args):
        a = args[i]
        if a == "-o" and i + 1 < len(args):
            if out is not None:
                return None, [], []
            out, i = args[i + 1], i + 2
            continue
        if a in QUERIES or a.startswith("-print-") or a == "-":
            return None, [], []
        if a.endswith(SOURCES) and not a.startswith("-"):
            inputs.append(a)
        flags.append(a)
        i += 1
    return (out if inputs else None), flags, inputs


def _key(cc: str, flags: list[str], inputs: list[str]) -> str | None:
    pre = subprocess.run([cc, *flags, "-E", "-P"], capture_output=True)
    if pre.returncode != 0:
        return None
    real = os.path.realpath(cc)
    st = os.stat(real)
    # the -I folders and the inputs' paths vary between sessions (tmp folders): what they
    # hold is in the preprocessed text, their order in the names and the flags
    paths, described = set(inputs), []
    for j, a in enumerate(flags):
        if j and flags[j - 1] == "-I":
            continue
        described.append(os.path.basename(a) if a in paths else
                         ("-I" if a.startswith("-I") else a))
    h = hashlib.sha256()
    h.update(json.dumps([real, st.st_size, st.st_mtime_ns, described,
                         {k: os.environ.get(k) for k in ENV_KEYS}]).encode())
    h.update(pre.stdout)
    return h.hexdigest()


def main(args: list[str]) -> int:
    cc = os.environ[REAL]
    folder = os.environ.get(FOLDER, "off")
    out, flags, inputs = _split(args)
    if out is None or folder == "off" or not safe_folder(Path(folder)):
        return subprocess.run([cc, *args]).returncode
    key = _key(cc, flags, inputs)
    if key is None:
        return subprocess.run([cc, *args]).returncode
    entry = Path(folder) / key
    if (entry / "out").is_file():
        meta = json.loads((entry / "meta.json").read_text())
        data = (entry / "out").read_bytes()
        tmp = Path(f"{out}.cc-cache-{os.getpid()}")
        tmp.write_bytes(data)
        os.chmod(tmp, meta["mode"])
        os.replace(tmp, out)
        sys.stdout.write(meta["stdout"])
        sys.stderr.write(meta["stderr"])
        return 0
    res = subprocess.run([cc, *args], capture_output=True, text=True)
    sys.stdout.write(res.stdout)
    sys.stderr.write(res.stderr)
    if res.returncode == 0 and os.path.isfile(out):
        staging = Path(folder) / f".{key}.{os.getpid()}"
        staging.mkdir(mode=0o700)
        (staging / "out").write_bytes(Path(out).read_bytes())
        (staging / "meta.json").write_text(json.dumps(
            {"mode": stat.S_IMODE(os.stat(out).st_mode), "stdout": res.stdout,
             "stderr": res.stderr}))
        try:
            os.rename(staging, entry)            # atomic; a racing twin's entry wins
        except OSError:
            for f in staging.iterdir():
                f.unlink()
            staging.rmdir()
    return res.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
