"""The pythonfmu flavor fails loudly (issue 12, item 11 and the FMU items).

Each failure mode is provoked and the message the FMU logs is read: in the plain C host
(tests/native/fmi_host.c, which instantiates with loggingOn = false and prints every
message to stderr), in a Python host without numpy, and through ctypes in this process.
"""

from __future__ import annotations

import ctypes as C
import os
import subprocess
import sys
from pathlib import Path

import c_host
import fmi_fuzz as FZ
import pytest
from fmpy import read_model_description
from test_fmi_fuzz import extracted  # noqa: F401 - the FMUs extracted (fixture)

from lanekeep.errors import CosimError

CLEAN = c_host.CLEAN          # no PYTHONPATH, PYTHONHOME or LD_PRELOAD


def controller_alone(fmus, extracted, work: Path) -> Path:
    md = read_model_description(str(fmus["controller"]))
    cfg = work / "alone.cfg"
    cfg.write_text(f"fmu 0 {extracted['controller']} {md.coSimulation.modelIdentifier} "
                   f"{md.guid}\n")
    return cfg


def run_host(host, cfg, env, steps=5):
    return c_host.run_host(host, cfg, steps, env=env, timeout=300)


@pytest.mark.slow                       # a C host starting its own Python
def test_controller_alone_in_a_c_host_exits_0(fmus, extracted, host, tmp_path):
    """It aborted at exit: pythonfmu 0.7 freed its interpreter state twice (the static
    shared_ptr's destructor, then finalizePythonInterpreter), seen in libgfortran's
    close_units during _dl_fini. Three runs: the abort depended on the heap layout."""
    cfg = controller_alone(fmus, extracted, tmp_path)
    for _ in range(3):
        res = run_host(host, cfg, CLEAN)
        assert res.returncode == 0, res.stderr[-2000:]


def test_numpy_missing_is_logged_with_logging_off(fmus, extracted, host, tmp_path):
    """Only the configured site-packages are on sys.path in a C host: pointed at an empty
    folder, numpy is missing; the reason is logged (loggingOn is false) and
    fmi2Instantiate returns NULL, no crash."""
    cfg = controller_alone(fmus, extracted, tmp_path)
    empty = tmp_path / "empty_site"
    empty.mkdir()
    res = run_host(host, cfg, dict(CLEAN, LANEKEEP_PYTHONPATH=str(empty)))
    assert res.returncode == 4, res.stderr[-2000:]
    assert "numpy cannot be imported" in res.stderr, res.stderr[-2000:]
    assert str(empty) in res.stderr and "LANEKEEP_PYTHONPATH" in res.stderr


def test_wrong_python_home_is_an_error_not_a_host_exit(fmus, extracted, host, tmp_path):
    cfg = controller_alone(fmus, extracted, tmp_path)
    res = run_host(host, cfg, dict(CLEAN, LANEKEEP_PYTHONHOME=str(tmp_path)))
    assert res.returncode == 4, res.stderr[-2000:]        # the host ran on and reported
    assert "has no standard library of Python" in res.stderr, res.stderr[-2000:]
    assert "instantiate LaneKeepingController failed" in res.stderr


def test_only_libpython_of_another_version_is_an_error(fmus, extracted, host, tmp_path):
    """LANEKEEP_LIBPYTHON alone, naming another Python: the recorded home is not that
    Python's, which is said before the interpreter starts (it ended the host in
    init_fs_encoding)."""
    here = f"{sys.version_info[0]}.{sys.version_info[1]}"
    others = [p for p in Path("/root/.pyenv/versions").glob("3.*/lib/libpython3.*.so.1.0")
              if f"libpython{here}." not in p.name] if Path("/root/.pyenv").is_dir() else []
    if not others:
        pytest.skip("no libpython of another version on this machine")
    cfg = controller_alone(fmus, extracted, tmp_path)
    res = run_host(host, cfg, dict(CLEAN, LANEKEEP_LIBPYTHON=str(others[0])))
    assert res.returncode == 4, res.stderr[-2000:]
    assert "has no standard library of Python" in res.stderr, res.stderr[-2000:]


def test_python_host_without_numpy_names_what_is_missing(extracted, tmp_path):
    """A Python host whose sys.path has no site-packages (python -S -I): the slave cannot
    import numpy; fmi2Instantiate returns NULL with an error that says so, although
    loggingOn is false."""
    script = tmp_path / "host.py"
    script.write_text(
        "import sys, ctypes as C\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "import fmi_fuzz as F\n"
        "from pathlib import Path\n"
        f"f = F.FMU(Path({str(extracted['controller'])!r}))\n"
        "c = f.lib.fmi2Instantiate(b'x', 1, f.guid, f.uri, C.byref(F.CB), 0, 0)\n"
        "print('NULL' if not c else 'instance')\n"
        "for st, m in F.MESSAGES: print(st, m.decode())\n"
        "sys.stdout.flush(); import os; os._exit(0)\n")
    res = subprocess.run([sys.executable, "-S", "-I", str(script)], capture_output=True,
                         text=True, timeout=120, env=CLEAN)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = res.stdout.splitlines()
    assert lines[0] == "NULL", res.stdout
    assert any(line.startswith("3 ") and "numpy cannot be imported" in line
               for line in lines[1:]), res.stdout


# ---------------------------------------------------------------- in this process (ctypes)
@pytest.fixture(scope="module")
def ctl(extracted):
    return FZ.FMU(extracted["controller"])


def _instantiate(f, uri=None, kind=1, guid=None):
    del FZ.MESSAGES[:]
    return f.lib.fmi2Instantiate(b"t", kind, f.guid if guid is None else guid,
                                 f.uri if uri is None else uri, C.byref(FZ.CB), 0, 0)


def _last_error() -> str:
    return next((m.decode() for st, m in reversed(FZ.MESSAGES) if st >= FZ.ERROR), "")


@pytest.mark.parametrize("uri", [b"file:///nonexistent/resources", b"ROOT", None,
                                 b"http://example.com/resources"])
def test_bad_resource_uri_is_refused(ctl, uri):
    uri = ctl.folder.as_uri().encode() if uri == b"ROOT" else uri
    assert not _instantiate(ctl, uri if uri is not None else b"")
    assert "resource location" in _last_error()


def test_file_colon_slash_form_is_accepted(ctl):
    c = _instantiate(ctl, b"file:" + str(ctl.folder / "resources").encode())
    assert c
    ctl.lib.fmi2FreeInstance(c)


def test_model_exchange_and_a_foreign_guid_are_refused(ctl):
    assert not _instantiate(ctl, kind=0)
    assert "co-simulation only" in _last_error()
    assert not _instantiate(ctl, guid=b"{00000000-0000-0000-0000-000000000001}")
    assert "GUID" in _last_error()


def test_state_machine_and_states(ctl):
    c = _instantiate(ctl)
    assert c
    try:
        assert ctl.lib.fmi2DoStep(c, 0.0, 0.04, 1) == FZ.ERROR        # before initialisation
        assert "not allowed in the state instantiated" in _last_error()
        assert ctl.lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == FZ.OK
        assert ctl.lib.fmi2EnterInitializationMode(c) == FZ.OK
        assert ctl.lib.fmi2ExitInitializationMode(c) == FZ.OK
        for h in (float("nan"), float("inf"), -0.04, 0.0):
            assert ctl.lib.fmi2DoStep(c, 0.0, h, 1) == FZ.ERROR
            assert "must be finite" in _last_error()
        assert ctl.lib.fmi2DoStep(c, 0.0, 1e6, 1) == FZ.DISCARD       # bounded sub-steps
        assert "more than 100000 samples" in FZ.MESSAGES[-1][1].decode()
        assert ctl.lib.fmi2DoStep(c, 0.0, 0.04, 1) <= FZ.WARNING
        assert ctl.lib.fmi2SetFMUstate(c, None) == FZ.ERROR
        n = C.c_size_t()
        assert ctl.lib.fmi2SerializedFMUstateSize(c, None, C.byref(n)) == FZ.ERROR
        s = C.c_void_p()
        assert ctl.lib.fmi2GetFMUstate(c, C.byref(s)) == FZ.OK
        assert ctl.lib.fmi2SerializedFMUstateSize(c, s, C.byref(n)) == FZ.OK
        extra = 1 << 16                      # FMI allows a larger buffer: size is its length
        buf = C.create_string_buffer(b"\xab" * (n.value + extra), n.value + extra)
        assert ctl.lib.fmi2SerializeFMUstate(c, s, buf, n.value + extra) == FZ.OK
        assert buf.raw[n.value:] == b"\xab" * extra          # nothing past the state
        assert ctl.lib.fmi2SetFMUstate(c, s) == FZ.OK
        assert ctl.lib.fmi2FreeFMUstate(c, C.byref(s)) == FZ.OK
        assert ctl.lib.fmi2Terminate(c) == FZ.OK
        assert ctl.lib.fmi2DoStep(c, 0.04, 0.04, 1) == FZ.ERROR       # terminated
    finally:
        ctl.lib.fmi2FreeInstance(c)


def test_refused_initialisation_is_an_error(fmus):
    """Inconsistent parameters: fmi2ExitInitializationMode returns fmi2Error (it returned
    OK while logging the refusal); the master says which FMU and why."""
    from lanekeep.system.cosim import CoSimulation
    with pytest.raises(CosimError, match="plant refused its initialisation.*road_table"):
        CoSimulation(fmus["controller"], fmus["plant"], plant_parameters={"road_type": 2})


def test_absurd_finite_inputs_never_make_delta_nan(fmus):
    """left_ephi = 1e308 with the right marker lost and R = 0.001 made delta NaN for good;
    an input outside its declared range is now taken as not measured (logged)."""
    import math

    from fmu_helpers import open_instance
    f = open_instance(fmus["controller"], "absurd", {"R": 0.001})
    try:
        base = {"left_ey": 1.7, "right_ey": -1.9, "vx": 20.0, "left_quality": 1.0,
                "right_quality": 1.0}
        for k in range(3):
            f.set(base)
            f.slave.doStep(0.04 * k, 0.04)
        f.set(dict(base, left_ephi=1e308, right_quality=0.0))
        f.slave.doStep(0.12, 0.04)
        assert any("declared range" in m for _, m in f.messages)
        for k in range(4, 10):
            f.set(base)
            f.slave.doStep(0.04 * k, 0.04)
            assert math.isfinite(f.get(["delta"])[0])
    finally:
        f.close()


def test_plant_clamps_an_absurd_steering_angle(fmus):
    import math

    from fmu_helpers import open_instance
    f = open_instance(fmus["plant"], "clamp", {"model": 1})
    try:
        f.set({"delta": 1e9})
        f.slave.doStep(0.0, 0.04)                  # model 1 hung on delta = 1e9
        assert any("clamped" in m for _, m in f.messages)
        outs = f.get(f.names("output", "Real"))
        assert all(math.isfinite(v) for v in outs)
    finally:
        f.close()


@pytest.mark.parametrize("value", [b"\xff\xfe", b"a" * 5000])
def test_bad_strings_are_refused_before_python(extracted, value):
    plant = FZ.FMU(extracted["plant"])
    c = _instantiate(plant)
    assert c
    try:
        vr = next(v["vr"] for v in plant.vars if v["name"] == "road_table")
        st = plant.lib.fmi2SetString(c, (C.c_uint * 1)(vr), 1, (C.c_char_p * 1)(value))
        assert st == FZ.ERROR
        assert "fmi2SetString refused" in _last_error()
    finally:
        plant.lib.fmi2FreeInstance(c)


def test_long_string_within_the_c_limit_is_a_discard(extracted):
    plant = FZ.FMU(extracted["plant"])
    c = _instantiate(plant)
    try:
        vr = next(v["vr"] for v in plant.vars if v["name"] == "road_table")
        st = plant.lib.fmi2SetString(c, (C.c_uint * 1)(vr), 1, (C.c_char_p * 1)(b"a" * 300))
        assert st == FZ.DISCARD
        assert "longer than 255 bytes" in FZ.MESSAGES[-1][1].decode()
    finally:
        plant.lib.fmi2FreeInstance(c)


def test_env_of_this_process_is_untouched():
    assert "LANEKEEP_EMBEDDED" not in os.environ     # set only by a loader that starts Python
