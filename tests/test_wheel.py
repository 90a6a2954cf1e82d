"""The wheel is the product: built here, installed into a fresh virtual environment in a
temporary folder, and used from outside any checkout.

The new environment gets the wheel alone (``--no-deps``); its dependencies are this
environment's, reached by a ``.pth`` line (no download at test time, and none of this
environment's ``.pth`` files, so the checkout's editable lanekeep is not seen). The test
checks that the lanekeep it runs is the wheel's, that it builds its FMUs from the sources
the wheel carries, and that export (every platform where the pinned zig is installed),
simulate of the exported SSP, a 10-run sweep and design work.
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest
from fmu_helpers import ROOT

pytestmark = pytest.mark.slow


def _sh(args, cwd, timeout=900):
    res = subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True,
                         timeout=timeout, env={k: v for k, v in os.environ.items()
                                               if k not in ("PYTHONPATH", "PYTHONHOME")})
    assert res.returncode == 0, f"{args}:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    return res.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python of a fresh venv with the wheel installed, a folder outside the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    _sh([sys.executable, "-m", "pip", "wheel", "--quiet", "--disable-pip-version-check",
         "--no-deps", "--no-build-isolation", "-w", tmp / "dist", ROOT], cwd=tmp)
    wheels = list((tmp / "dist").glob("lanekeep-*.whl"))
    assert len(wheels) == 1, wheels
    assert not wheels[0].name.endswith("-none-any.whl"), "a platform wheel (the step loop)"
    env = tmp / "venv"
    venv.EnvBuilder(with_pip=True).create(env)
    py = env / "bin" / "python"
    purelib = _sh([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                  cwd=tmp).strip()
    (Path(purelib) / "zz_deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    _sh([py, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-deps",
         wheels[0]], cwd=tmp)
    work = tmp / "work"
    work.mkdir()
    return py, work


def test_the_installed_lanekeep_is_the_wheels_with_its_sources(installed):
    py, work = installed
    out = _sh([py, "-c", "import lanekeep, lanekeep.fmi.native_build as nb, "
               "lanekeep.system.native_loop as nl; print(lanekeep.__file__); "
               "print(nb.project_root()); print(nl.prebuilt() is not None)"], cwd=work)
    where, root, prebuilt = out.split()
    assert str(ROOT) not in where and "site-packages" in where
    assert root.endswith("lanekeep/_sources") and (Path(root) / "fmu_src").is_dir()
    assert prebuilt == "True"                      # the step loop came built in the wheel


def test_export_simulate_sweep_and_design_outside_a_checkout(installed):
    py, work = installed
    lk = [py, "-m", "lanekeep.cli"]
    _sh([*lk, "export", "--out", "export"], cwd=work)
    exp = work / "export"
    for name in ("LaneKeepingController.fmu", "BicyclePlant.fmu", "LaneKeeping.ssp",
                 "IMPORTING.md", "python/LaneKeepingController.fmu",
                 "fmi3/LaneKeepingController.fmu", "fmi3/BicyclePlant.fmu"):
        assert (exp / name).is_file(), name
    _sh([*lk, "simulate", exp / "LaneKeeping.ssp", "--parameter-set", "pd_barrier",
         "--stop-time", "5", "--out", "sim", "--quiet"], cwd=work)
    assert len((work / "sim" / "pd_barrier.csv").read_text().splitlines()) == 5 / 0.04 + 2
    _sh([*lk, "sweep", "--samples", "5", "--controllers", "pd,preview", "--stop-time", "4",
         "--workers", "1", "--out", "sweep.parquet", "--quiet"], cwd=work)
    rows = _sh([py, "-c", "import pandas as pd; print(len(pd.read_parquet('sweep.parquet')))"],
               cwd=work)
    assert int(rows) == 10
    assert "K_b" in _sh([*lk, "design", "--N", "20"], cwd=work)


def test_a_source_build_without_a_compiler_stops_at_install_saying_why(tmp_path):
    """No C compiler: the build fails (not the first run), naming what is missing."""
    res = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--disable-pip-version-check", "--no-deps",
         "--no-build-isolation", "-w", tmp_path / "dist", ROOT], cwd=tmp_path,
        capture_output=True, text=True, timeout=600,
        env={**os.environ, "CC": str(tmp_path / "no" / "cc")})
    assert res.returncode != 0
    assert "lanekeep: no C compiler to build its step loop" in res.stdout + res.stderr
    assert not list((tmp_path / "dist").glob("*.whl"))
