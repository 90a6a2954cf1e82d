"""Randomised FMI call sequences against the native FMUs, each batch in a child process so a
crash or hang is caught with its seed: the trivial FMU built with ASan+UBSan, and the
product FMUs when their cores are present."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from native_fmu_helpers import PLUS_VARIABLES, TRIVIAL_FILES, Unpacked, build_trivials

from lanekeep.fmi.native_build import compile_linux64, project_root, stage_sources

ROOT = project_root()
SCRIPT = ROOT / "tests" / "native_fuzz.py"


def _children(argv_of, seeds, env=None, timeout=300):
    """One child process per seed (``argv_of(seed)``: the script and its arguments): no
    crash, hang, sanitizer report or contract break; the JSON results."""
    results = []
    for seed in seeds:
        res = subprocess.run([sys.executable, *map(str, argv_of(seed))], capture_output=True,
                             text=True, timeout=timeout, env=dict(os.environ,
                             PYTHONPATH=os.pathsep.join([str(ROOT / "src"),
                                                         str(ROOT / "tests")]), **(env or {})))
        assert res.returncode == 0, f"seed {seed}: exit {res.returncode}\n{res.stderr[-3000:]}"
        assert "AddressSanitizer" not in res.stderr and "runtime error" not in res.stderr, \
            f"seed {seed}:\n{res.stderr[-3000:]}"
        out = json.loads(res.stdout.strip().splitlines()[-1])
        assert out["breaks"] == [], out["breaks"][:10]
        results.append(out)
    return results


#: the sanitized builds of the trivial model (the child preloads libasan: ``_asan_env``)
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
            "-g")


def _asan_env() -> dict:
    libasan = subprocess.run(["cc", "-print-file-name=libasan.so"], capture_output=True,
                             text=True, check=True).stdout.strip()
    return {"LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0"}


def _assert_every_status_seen(res, sequences: int) -> None:
    """All the sequences ran; only fmi2/fmi3 OK..Error came back, OK and Error among them."""
    assert sum(r["sequences"] for r in res) == sequences
    seen: dict[int, int] = {}
    for r in res:
        for k, v in r["statuses"].items():
            seen[int(k)] = seen.get(int(k), 0) + v
    assert set(seen) <= {0, 1, 2, 3} and seen.get(3, 0) > 0 and seen.get(0, 0) > 0


def _run(fmu, unpacked_dir, seeds, count, env=None, timeout=300):
    return _children(lambda seed: (SCRIPT, fmu, unpacked_dir, seed, count), seeds, env, timeout)


@pytest.mark.slow
def test_fuzz_trivial_under_sanitizers(tmp_path):
    fmus = build_trivials(tmp_path / "fmus")
    u = Unpacked(fmus["TrivialPlus"], tmp_path / "plus")
    sources = stage_sources(TRIVIAL_FILES, PLUS_VARIABLES, "TrivialPlus", u.guid)
    compile_linux64(sources, u.dir / "binaries" / "linux64" / "TrivialPlus.so",
                    extra_flags=SANITIZE)
    _assert_every_status_seen(_run(u.fmu, u.dir, range(4), 250, env=_asan_env()), 1000)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["controller", "plant"])
def test_fuzz_product_fmus(which, tmp_path):
    from test_native_glue import CTRL_CORE, PLANT_CORE

    from lanekeep.fmi.native_build import build_native_controller, build_native_plant

    core = CTRL_CORE if which == "controller" else PLANT_CORE
    if not list(core.glob("lk_*.c" if which == "controller" else "bp_*.c")):
        pytest.fail(f"no core in {core}")
    build = build_native_controller if which == "controller" else build_native_plant
    fmu = build(tmp_path, core_dir=core)
    u = Unpacked(fmu, tmp_path / "x")
    _run(u.fmu, u.dir, range(100, 104), 50)
    shutil.rmtree(tmp_path / "x")


SCRIPT3 = ROOT / "tests" / "native_fuzz3.py"


def _run3(unpacked_dir, seeds, count, env=None, timeout=300):
    """native_fuzz3.py per seed (it also checks that every refusal is logged)."""
    return _children(lambda seed: (SCRIPT3, unpacked_dir, seed, count), seeds, env, timeout)


@pytest.mark.slow
def test_fuzz_fmi3_trivial_under_sanitizers(tmp_path):
    """The FMI 3.0 framework with ASan+UBSan, behind the table of every type and kind (an
    array of two inputs among them)."""
    from fmpy import extract

    from lanekeep.fmi.native_build3 import build_native_fmu3

    fmu = build_native_fmu3(TRIVIAL_FILES, PLUS_VARIABLES, "TrivialPlus", tmp_path,
                            description="trivial model, every variable type",
                            extra_flags=SANITIZE)
    folder = extract(str(fmu), str(tmp_path / "x"))
    _assert_every_status_seen(_run3(folder, range(4), 250, env=_asan_env()), 1000)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["controller", "plant"])
def test_fuzz_fmi3_product_fmus(which, tmp_path):
    from fmpy import extract

    from lanekeep.fmi.native_build3 import build_native_controller3, build_native_plant3

    build = build_native_controller3 if which == "controller" else build_native_plant3
    folder = extract(str(build(tmp_path)), str(tmp_path / "x"))
    res = _run3(folder, range(200, 204), 50)
    assert sum(r["sequences"] for r in res) == 200
    assert all(r["refusals"] > 0 for r in res)
    shutil.rmtree(tmp_path / "x")
