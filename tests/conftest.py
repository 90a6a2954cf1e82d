import os
import shutil
import sys
import tempfile
from pathlib import Path

# One OpenBLAS thread for the session and its children (set before numpy loads OpenBLAS):
# the tests' matrices are small (4x4 to about 100x100), and the extra thread only spins
# waiting for work (on a loaded 2-core machine it tripled the CPU time of the gain-table
# tests); every check is the same. An explicit setting is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
if "numpy" in sys.modules:           # too late for this process (a plugin imported numpy)
    import warnings

    warnings.warn("numpy was imported before tests/conftest.py: OPENBLAS_NUM_THREADS=1 "
                  "applies to the child processes only", stacklevel=1)

import numpy as np  # noqa: E402
import pytest

from lanekeep.control.vehicle import VehicleParams


def pytest_configure(config):
    """The session's C compiles through tests/cc_cache.py (a content-keyed cache in a folder
    of this user's below the temporary folder): a ``cc`` first on PATH for this process and
    its children. LANEKEEP_CC_CACHE names the folder, or ``off``."""
    import cc_cache

    real = shutil.which("cc")
    if real is None or os.environ.get(cc_cache.FOLDER) == "off" or cc_cache.REAL in os.environ:
        return
    folder = Path(os.environ.get(cc_cache.FOLDER)
                  or Path(tempfile.gettempdir()) / f"lanekeep-cc-cache-{os.getuid()}")
    if not cc_cache.safe_folder(folder) or not cc_cache.safe_folder(folder / "bin"):
        return
    shim = folder / "bin" / "cc"
    text = f'#!/bin/sh\nexec "{sys.executable}" -E -S "{Path(cc_cache.__file__).resolve()}" "$@"\n'
    if not shim.is_file() or shim.read_text() != text:
        tmp = shim.with_name(f"cc.{os.getpid()}")
        tmp.write_text(text)
        tmp.chmod(0o700)
        os.replace(tmp, shim)
    os.environ.update({cc_cache.REAL: real, cc_cache.FOLDER: str(folder),
                       "PATH": f"{shim.parent}{os.pathsep}{os.environ.get('PATH', '')}"})


@pytest.fixture
def real_cc(monkeypatch):
    """This test's compiles by the compiler itself, not from the session's cache."""
    import cc_cache

    monkeypatch.setenv(cc_cache.FOLDER, "off")


@pytest.fixture
def vehicle():
    return VehicleParams()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def watch_tmp(tmp_path, monkeypatch):
    """Route every temporary folder (tempfile's) into tmp_path/tmp: the test may look at what
    is left there; at teardown it must be empty."""
    import tempfile

    t = tmp_path / "tmp"
    t.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(t))
    yield t
    assert sorted(p.name for p in t.iterdir()) == [], "temporary files left behind"


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """Both FMUs, built once per test session into a temporary folder."""
    from fmu_helpers import ROOT

    from lanekeep.fmi.build import build_all

    out = tmp_path_factory.mktemp("dist")
    return build_all(out, ROOT)


@pytest.fixture(scope="session")
def ssp_package(fmus, tmp_path_factory):
    """dist/LaneKeeping.ssp, packed from ssp/ and the session's FMUs."""
    from fmu_helpers import ROOT

    from lanekeep.study.cases import pack_ssp

    return pack_ssp(ROOT / "ssp", fmus, tmp_path_factory.mktemp("ssp") / "LaneKeeping.ssp")


@pytest.fixture(scope="session")
def flavor_fmus(fmus, tmp_path_factory):
    """Both flavors, built once per session: flavor -> {"controller", "plant"} (the native
    pair with the system cc, linux64: the flavor this machine runs; the pythonfmu pair is
    the session's ``fmus``)."""
    from lanekeep.fmi.flavors import build_native_pair

    return {"native": build_native_pair(tmp_path_factory.mktemp("native"), cross=False),
            "python": fmus}


@pytest.fixture(scope="session")
def flavor_ssp(flavor_fmus, tmp_path_factory):
    """LaneKeeping.ssp as build_fmu.py packs it (the native pair), with the pythonfmu
    pair's own package beside it in python/LaneKeeping.ssp."""
    from fmu_helpers import ROOT

    from lanekeep.study.cases import pack_flavors

    return pack_flavors(ROOT / "ssp", flavor_fmus,
                        tmp_path_factory.mktemp("flavor_ssp") / "LaneKeeping.ssp")["native"]


@pytest.fixture(scope="session")
def lk_core_path(tmp_path_factory):
    """The controller core (fmu_src/LaneKeepingController/native/lk_*.c) compiled once per
    session with the system cc; each test module loads it with native_core_build.load."""
    import native_core_build as nb

    return nb.compile_core(tmp_path_factory.mktemp("lkcore"))


@pytest.fixture(scope="session")
def fmi3_pair(tmp_path_factory):
    """The native FMI 3.0 pair (linux64, the system cc), built once per test session."""
    from lanekeep.fmi.native_build3 import build_fmi3_pair

    return build_fmi3_pair(tmp_path_factory.mktemp("fmi3"))


@pytest.fixture(scope="session")
def host(tmp_path_factory):
    """The plain C host (tests/native/fmi_host.c), compiled once per session (c_host.py)."""
    from c_host import compile_host

    try:
        return compile_host(tmp_path_factory.mktemp("host"))
    except RuntimeError as exc:
        pytest.fail(str(exc))
