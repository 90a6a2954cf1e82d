"""What hosting FMUs leaves behind in this process: sys.path entries (lanekeep.system.syspath)
and extraction folders (lanekeep.system.cosim.FMUInstance).

The regression: pythonfmu 0.7 leaves an FMU's ``resources`` folder first on ``sys.path``;
a Dask LocalCluster's workers are spawned with that path and, while the folder exists,
import lanekeep from the FMU's copy (no ``study`` layer): every sweep on that cluster
failed with ``ModuleNotFoundError: No module named 'lanekeep.study'`` (CI, stop 15).
It needed a leaked folder: instances that were never closed (a sweep worker's pairs at
its exit) left their extraction in the temporary folder, 400 of them on this machine.
"""

from __future__ import annotations

import gc
import importlib
import logging
import multiprocessing
import os
import sys

import pytest

from lanekeep.system import syspath
from lanekeep.system.cosim import FMUInstance


def _shadow_copy(folder):
    """A folder holding a ``lanekeep`` package without the study layer, as an FMU's
    resources do."""
    pkg = folder / "lanekeep"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""a copy without study."""\n')
    return str(folder)


def _child_imports_study() -> bool:
    """Whether a child spawned as Dask's LocalCluster spawns its workers (it receives this
    process's sys.path) can import lanekeep.study; the child runs only importlib, so that
    unpickling its target needs no lanekeep."""
    ctx = multiprocessing.get_context("spawn")
    p = ctx.Process(target=importlib.import_module, args=("lanekeep.study",))
    p.start()
    p.join(120)
    if p.exitcode is None:
        p.kill()
        p.join()
        pytest.fail("the spawned child did not finish in 120 s")
    return p.exitcode == 0


@pytest.fixture
def restore_path():
    saved = list(sys.path)
    # start from a path without shadows: earlier tests of the session may hold pythonfmu
    # instances whose resources folders are still on sys.path (restored afterwards)
    sys.path[:] = [p for p in sys.path if p not in syspath.shadows()]
    yield
    sys.path[:] = saved


def test_a_shadowing_copy_breaks_a_spawned_child_until_dropped(tmp_path, restore_path,
                                                              caplog):
    shadow = _shadow_copy(tmp_path)
    sys.path.insert(0, shadow)
    assert syspath.shadows() == [shadow]
    # the hazard is real: the child imports the copy and has no study layer
    assert not _child_imports_study()
    with caplog.at_level(logging.WARNING, logger="lanekeep.system.syspath"):
        assert syspath.drop_shadows() == [shadow]
    assert shadow not in sys.path
    assert shadow in caplog.text
    assert _child_imports_study()


def test_entries_after_the_running_package_are_left_alone(tmp_path, restore_path):
    shadow = _shadow_copy(tmp_path)
    sys.path.append(shadow)                 # after lanekeep's own folder: never imported
    assert syspath.shadows() == []
    assert syspath.drop_shadows() == []
    assert shadow in sys.path


def test_closing_a_pythonfmu_instance_takes_its_entry_off(fmus, restore_path):
    before = list(sys.path)
    fmu = FMUInstance(fmus["controller"], "controller")
    added = [p for p in sys.path if p not in before]
    # pythonfmu's loader put the instance's resources folder first
    assert len(added) == 1 and added[0].endswith("resources") and sys.path[0] == added[0]
    fmu.close()
    assert sys.path == before


def test_an_instance_never_closed_leaves_no_folder(fmus, tmp_path, restore_path):
    fmu = FMUInstance(fmus["plant"], "plant", workdir=str(tmp_path))
    assert len(os.listdir(tmp_path)) == 1               # its extraction
    del fmu
    gc.collect()
    assert os.listdir(tmp_path) == []


def test_closing_an_instance_removes_its_folder(fmus, tmp_path, restore_path):
    fmu = FMUInstance(fmus["plant"], "plant", workdir=str(tmp_path))
    fmu.close()
    assert os.listdir(tmp_path) == []
