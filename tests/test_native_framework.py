"""The native FMI 2.0 framework (fmu_src/framework) on the trivial FMUs, through FMPy's
low-level API: every refusal returns its status AND logs its reason; states; instances."""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import struct
import subprocess
import zipfile
from ctypes import byref, c_double, c_int, c_size_t, c_uint
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi2 import fmi2ModelExchange
from fmpy.validation import validate_fmu
from native_fmu_helpers import (
    DISCARD,
    ERROR,
    HEADER,
    OK,
    PLUS_VARIABLES,
    TRIVIAL_FILES,
    WARNING,
    Instance,
    Unpacked,
    build_trivials,
    reseal,
    status_of,
)

from lanekeep.fmi.build import fmi_headers
from lanekeep.fmi.native_build import (
    TRIVIAL_VARIABLES,
    build_native_fmu,
    build_trivial,
    c_identifier,
    generate_variable_table,
    project_root,
)
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES, VarSpec

ROOT = project_root()
HOST_SRC = ROOT / "tests" / "native" / "fmi_host.c"
DT = 0.04


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_trivials(tmp_path_factory.mktemp("native_fmus"))


@pytest.fixture(scope="module")
def triv(fmus, tmp_path_factory):
    return Unpacked(fmus["Trivial"], tmp_path_factory.mktemp("triv"))


@pytest.fixture(scope="module")
def plus(fmus, tmp_path_factory):
    return Unpacked(fmus["TrivialPlus"], tmp_path_factory.mktemp("plus"))


@pytest.fixture
def inst(plus):
    i = Instance(plus)
    yield i
    i.free()


def initialised(unpacked, **params) -> Instance:
    i = Instance(unpacked)
    i.init(params)
    return i


# ---------------------------------------------------------------- build and description

def test_model_description_and_validation(fmus):
    for path in fmus.values():
        assert validate_fmu(str(path)) == []
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            md = z.read("modelDescription.xml").decode()
        cs = re.search(r"<CoSimulation [^>]*>", md).group(0)
        assert 'canHandleVariableCommunicationStepSize="true"' in cs
        assert 'needsExecutionTool="false"' in cs
        assert "<ModelExchange" not in md
        listed = sorted(re.findall(r'<File name="([^"]+)"', md))
        shipped = sorted(n[len("sources/"):] for n in names
                         if n.startswith("sources/") and n.endswith(".c"))
        assert listed == shipped and "fmi2_framework.c" in listed


@pytest.mark.slow                      # builds twice; test_fmu.py checks the pythonfmu build
def test_same_sources_same_bytes(tmp_path):
    a = build_trivial(tmp_path / "a").read_bytes()
    b = build_trivial(tmp_path / "b").read_bytes()
    assert a == b


def _table_dump_program(tmp: Path, variables, ident: str) -> list[str]:
    """Compile the generated table with a dump program; one line per VR."""
    files = generate_variable_table(variables, ident, "{guid}")
    for name, text in files.items():
        (tmp / name).write_text(text)
    (tmp / "model_config.h").write_text("typedef struct { int unused; } ModelState;\n")
    (tmp / "dump.c").write_text(r'''
#include <stdio.h>
#include "fmi2_framework.h"
int main(void) {
    const FwVar *t = fw_var_table();
    for (int vr = 0; vr < FW_NVARS; vr++)
        printf("%d|%s|%s|%d|%d|%u|%.17g|%s|%d|%d|%.17g|%.17g\n", vr, t[vr].name, t[vr].unit,
               (int)t[vr].type, (int)t[vr].kind, t[vr].slot, t[vr].start, t[vr].start_str,
               t[vr].has_min, t[vr].has_max, t[vr].min, t[vr].max);
    return 0;
}
''')
    for header in ("fmi2_framework.h", "fw_core.h"):
        shutil.copy(ROOT / "fmu_src" / "framework" / header, tmp)
    exe = tmp / "dump"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I",
                    str(fmi_headers()), "-I", str(tmp), "-o", str(exe), str(tmp / "dump.c"),
                    str(tmp / "fw_vars.c")], check=True)
    return subprocess.run([str(exe)], capture_output=True, text=True,
                          check=True).stdout.splitlines()


@pytest.mark.parametrize("variables", [CONTROLLER_VARIABLES, PLANT_VARIABLES, PLUS_VARIABLES],
                         ids=["controller", "plant", "plus"])
def test_generated_table_is_the_python_table(variables, tmp_path):
    lines = _table_dump_program(tmp_path, variables, "M")
    assert len(lines) == len(variables)
    types = ["Real", "Integer", "Boolean", "String"]
    kinds = ["parameter", "tunable", "input", "output", "local", "constant"]
    slots = {t: 0 for t in types}
    for vr, (line, var) in enumerate(zip(lines, variables)):
        f = line.split("|")
        assert int(f[0]) == vr and f[1] == var.name and f[2] == (var.unit or "")
        assert types[int(f[3])] == var.type and kinds[int(f[4])] == var.kind
        assert int(f[5]) == slots[var.type]           # slots by type, in table order
        slots[var.type] += 1
        if var.type == "String":
            assert f[7] == (var.start or "")
        else:   # %.17g of the C double reads back exactly as the Python float
            assert float(f[6]) == float(var.start or 0)
        assert (int(f[8]), int(f[9])) == (var.min is not None, var.max is not None)
        if var.min is not None:
            assert float(f[10]) == float(var.min) and float(f[11]) == float(var.max)
    header = (tmp_path / "fw_vars.h").read_text()
    for vr, var in enumerate(variables):
        assert f"#define FW_VR_{c_identifier(var.name)} {vr}\n" in header
    if variables is CONTROLLER_VARIABLES:    # the preview array: base slot and length
        first = [v.name for v in variables if v.type == "Real"].index("c_preview[0]")
        assert f"#define FW_R_c_preview {first}\n" in header
        assert "#define FW_LEN_c_preview 101\n" in header


# ---------------------------------------------------------------- running

def test_simulate_fmu_runs_and_copies_the_input(fmus):
    t_in = np.array([0.0, 2.0])
    inp = np.array(list(zip(t_in, t_in)), dtype=[("time", float), ("u", float)])   # u(t) = t
    res = simulate_fmu(str(fmus["Trivial"]), stop_time=2.0, output_interval=DT, input=inp,
                       output=["y"])
    t = res["time"]
    assert len(t) == 51 and t[-1] == pytest.approx(2.0, abs=1e-12)
    # y after the step [t_k, t_k + dt] is u(t_k) = t_k: the time grid's rounding only (1e-12)
    np.testing.assert_allclose(res["y"][1:], t[1:] - DT, rtol=0, atol=1e-12)


@pytest.mark.parametrize("h", [0.001, 0.01, 0.025, 0.1])
def test_simulate_fmu_with_a_step_not_a_multiple_of_dt_samples_at_dt(fmus, h):
    """The trivial FMU is a sampled y = u: at any host step (issue 20) y is the input of the
    step that contains the sample instant k dt, and holds until the next one."""
    t_in = np.array([0.0, 2.0])
    inp = np.array(list(zip(t_in, t_in)), dtype=[("time", float), ("u", float)])   # u(t) = t
    res = simulate_fmu(str(fmus["Trivial"]), stop_time=2.0, output_interval=h, input=inp,
                       output=["y"])
    t = res["time"]
    assert t[-1] == pytest.approx(2.0, abs=1e-9)
    # y at t (after the step that ends at t) is u at the start of the step that held the
    # last sample instant k dt < t: that step starts at floor(k dt / h) h
    k = np.ceil(t[1:] / DT - 1e-6) - 1                     # the last sample before t
    start = np.floor(k * DT / h + 1e-6) * h
    np.testing.assert_allclose(res["y"][1:], start, rtol=0, atol=1e-9)


def _host(tmp, sanitize: bool = False):
    exe = tmp / ("fmi_host_san" if sanitize else "fmi_host")
    flags = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g"] if sanitize \
        else []
    subprocess.run(["cc", "-std=c11", "-O1", "-Wall", "-Werror", *flags, "-I",
                    str(fmi_headers()), "-o", str(exe), str(HOST_SRC), "-ldl"], check=True)
    return exe


def _host_config(tmp, unpacked) -> Path:
    # the host couples two FMUs: two instances of the trivial one, each feeding the other
    lines = [f"fmu {s} {unpacked.dir} {unpacked.identifier} {unpacked.guid}" for s in (0, 1)]
    lines += [f"link 1 {unpacked.vr['y']} 0 {unpacked.vr['u']}",
              f"link 0 {unpacked.vr['y']} 1 {unpacked.vr['u']}",
              f"record 0 {unpacked.vr['y']} y0", f"record 1 {unpacked.vr['y']} y1"]
    cfg = tmp / "host.cfg"
    cfg.write_text("\n".join(lines) + "\n")
    return cfg


def test_c_host_runs_the_trivial_fmu_and_exits_cleanly(triv, tmp_path):
    res = subprocess.run([str(_host(tmp_path)), str(_host_config(tmp_path, triv)), "100",
                          str(DT)], env={"PATH": "/usr/bin:/bin"}, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    rows = res.stdout.splitlines()
    assert rows[0] == "time,y0,y1" and len(rows) == 102
    assert all(r.endswith(",0,0") for r in rows[1:])      # zero inputs stay zero


# ---------------------------------------------------------------- instantiate

def test_instantiate_refusals_are_logged(plus, tmp_path):
    probe = Instance(plus, instantiate=False)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    cases = [
        (dict(kind=fmi2ModelExchange), "co-simulation only"),
        (dict(guid=b"{not-this-one}"), "GUID"),
        (dict(guid=b""), "GUID"),
        (dict(uri=(plus.dir / "missing").as_uri().encode()), "not a folder"),
        (dict(uri=a_file.as_uri().encode()), "not a folder"),
        (dict(uri=b"http://example.org/resources"), "only file: URIs"),
        (dict(uri=b"file://otherhost/resources"), "remote host"),
        (dict(uri=b"file:///x%zz"), "bad %-escape"),
    ]
    for kwargs, text in cases:
        probe.clear()
        assert probe.raw_instantiate(**kwargs) is None, kwargs
        assert any(text in m for m in probe.messages(ERROR)), (kwargs, probe.log)
    probe.clear()
    assert probe.slave.fmi2Instantiate(probe.name.encode(), 1, plus.guid.encode(), None,
                                       byref(probe.callbacks), 0, 0) is None
    assert any("NULL" in m for m in probe.messages(ERROR))
    import native_fmu_helpers
    native_fmu_helpers._INSTANCES["?"] = probe            # the name the FMU logs without one
    assert probe.slave.fmi2Instantiate(None, 1, plus.guid.encode(), b"file:///",
                                       byref(probe.callbacks), 0, 0) is None
    assert any("instance name" in m for m in probe.messages(ERROR))


def test_resource_uri_forms_accepted(plus, tmp_path):
    probe = Instance(plus, instantiate=False)
    spaced = tmp_path / "a dir" / "resources"
    spaced.mkdir(parents=True)
    for uri in [f"file:{plus.dir / 'resources'}".encode(),            # file:/path
                f"file://localhost{plus.dir / 'resources'}/".encode(),
                spaced.as_uri().encode()]:                              # %20 decoded
        c = probe.raw_instantiate(uri=uri)
        assert c is not None, (uri, probe.log)
        probe.slave.fmi2FreeInstance(c)
    # a folder that is not a resources folder (the FMU root, say) is refused and logged
    assert probe.raw_instantiate(uri=plus.dir.as_uri().encode()) is None
    assert any("not an FMU's resources folder" in m for _, _, m in probe.log), probe.log
    probe.slave.freeLibrary()


# ---------------------------------------------------------------- state machine

def test_wrong_state_calls_are_refused_and_logged(inst):
    s = inst.slave
    for call, name in [(lambda: inst.step(0.0, DT), "fmi2DoStep"),
                       (lambda: s.getReal([inst.u.vr["y"]]), "fmi2GetReal"),
                       (lambda: s.exitInitializationMode(), "fmi2ExitInitializationMode"),
                       (lambda: s.terminate(), "fmi2Terminate")]:
        inst.clear()
        assert status_of(call) == ERROR
        assert any(name in m and "instantiated" in m for m in inst.messages(ERROR)), inst.log
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    for call, name in [(lambda: s.setupExperiment(startTime=0.0), "fmi2SetupExperiment"),
                       (lambda: s.enterInitializationMode(), "fmi2EnterInitializationMode"),
                       (lambda: inst.step(0.0, DT), "fmi2DoStep")]:
        inst.clear()
        assert status_of(call) == ERROR
        assert any(name in m and "initializationMode" in m for m in inst.messages(ERROR))
    s.exitInitializationMode()
    assert inst.step(0.0, DT) == OK
    s.terminate()
    inst.clear()
    assert inst.step(DT, DT) == ERROR and "terminated" in inst.messages(ERROR)[0]
    assert inst.set("u", 1.0) == ERROR
    assert inst.get("y") == 0.0                         # getting stays allowed
    assert status_of(lambda: s.reset()) == OK
    assert status_of(lambda: s.getReal([inst.u.vr["y"]])) == ERROR


def test_null_pointers_are_refused_and_logged(inst):
    inst.init()
    s, c = inst.slave, inst.c
    vr = (c_uint * 1)(inst.u.vr["y"])
    val = (c_double * 1)()
    for call in [lambda: s.fmi2GetReal(c, None, 1, val), lambda: s.fmi2GetReal(c, vr, 1, None),
                 lambda: s.fmi2SetReal(c, None, 1, val),
                 lambda: s.fmi2SetString(c, (c_uint * 1)(inst.u.vr["label"]), 1,
                                         (ctypes.c_char_p * 1)(None)),
                 lambda: s.fmi2GetFMUstate(c, None), lambda: s.fmi2SetFMUstate(c, None),
                 lambda: s.fmi2SerializedFMUstateSize(c, None, byref(c_size_t())),
                 lambda: s.fmi2FreeFMUstate(c, None),
                 lambda: s.fmi2GetRealStatus(c, 2, None),
                 lambda: s.fmi2SetDebugLogging(c, 1, 1, None)]:
        inst.clear()
        assert status_of(call) == ERROR
        assert any("NULL" in m for m in inst.messages(ERROR)), inst.log
    assert status_of(lambda: s.fmi2GetReal(c, None, 0, None)) == OK    # nothing asked


def test_unsupported_functions_are_refused_and_logged(inst):
    inst.init()
    s, c = inst.slave, inst.c
    for call, text in [(lambda: s.fmi2CancelStep(c), "no step is in progress"),
                       (lambda: s.fmi2GetDirectionalDerivative(c, None, 0, None, 0, None, None),
                        "directional"),
                       (lambda: s.fmi2SetRealInputDerivatives(c, None, 0, None, None),
                        "interpolate"),
                       (lambda: s.fmi2GetRealOutputDerivatives(c, None, 0, None, None),
                        "derivatives")]:
        inst.clear()
        assert status_of(call) == ERROR and any(text in m for m in inst.messages(ERROR))
    assert status_of(lambda: s.fmi2GetBooleanStatus(c, 3, byref(c_int(7)))) == OK
    assert s.getBooleanStatus(3) == 0
    inst.clear()
    assert status_of(lambda: s.fmi2GetStatus(c, 0, byref(c_int()))) == DISCARD
    assert inst.messages(DISCARD)


def test_debug_logging_categories(plus):
    i = Instance(plus, logging_on=True)
    assert i.messages(OK)                                   # the instantiate message
    cats = (ctypes.c_char_p * 1)(b"noSuchCategory")
    assert status_of(lambda: i.slave.fmi2SetDebugLogging(i.c, 1, 1, cats)) == ERROR
    assert any("noSuchCategory" in m for m in i.messages(ERROR))
    ok = (ctypes.c_char_p * 2)(b"logStatusError", b"logAll")
    assert status_of(lambda: i.slave.fmi2SetDebugLogging(i.c, 1, 2, ok)) == OK
    i.free()


# ---------------------------------------------------------------- writes

def test_value_reference_refusals(inst):
    inst.init()
    s = inst.slave
    for call, text in [(lambda: s.getReal([99]), "value reference 99"),
                       (lambda: s.setReal([99], [1.0]), "value reference 99"),
                       (lambda: s.getReal([0]), "is a Integer variable, not Real"),
                       (lambda: s.setInteger([inst.u.vr["u"]], [1]), "is a Real variable"),
                       (lambda: s.setReal([inst.u.vr["y"]], [1.0]), "an output"),
                       (lambda: s.setInteger([inst.u.vr["k_max"]], [7]), "a constant"),
                       (lambda: s.setInteger([0], [1]), "a local")]:
        inst.clear()
        assert status_of(call) == ERROR
        assert any(text in m for m in inst.messages(ERROR)), (text, inst.log)
    assert inst.step(0.0, DT) == OK                        # the instance is still usable


@pytest.mark.parametrize("name,value,text", [
    # numbers as the pythonfmu flavor prints them: the value's repr, the range's format g
    ("dt", 2.0, f"dt = {2.0!r} refused: must be finite in [{0.001:g}, {1.0:g}] s"),
    ("dt", math.nan, f"dt = {math.nan!r} refused"),
    ("dt", math.inf, f"dt = {math.inf!r} refused"),
    ("dt", 0.0, f"dt = {0.0!r} refused"),
    ("gain", 10.1, f"gain = {10.1!r} refused"),       # the shortest repr, not 17 digits
    ("n", 6, "n = 6 refused: must be an integer in [1, 5]"),
    ("label", "x" * 256, "at most 255 bytes"),
])
def test_parameter_refusals_are_discard_logged_and_change_nothing(inst, name, value, text):
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    before = inst.get(name)
    inst.clear()
    assert inst.set(name, value) == DISCARD
    assert any(text in m for m in inst.messages(DISCARD)), inst.log
    assert inst.get(name) == before
    assert inst.get("last_set_refused") == 1
    assert inst.set("u", 1.0) == OK and inst.get("last_set_refused") == 0


def test_logged_whatever_logging_on_says(plus):
    quiet = Instance(plus, logging_on=False)
    assert quiet.messages(OK) == []                       # info is off...
    quiet.slave.setupExperiment(startTime=0.0)
    quiet.slave.enterInitializationMode()
    assert quiet.set("dt", 5.0) == DISCARD and quiet.messages(DISCARD)   # ...refusals are not
    quiet.free()


def test_fixed_parameter_after_initialisation_and_tunables(inst):
    inst.init({"n": 5, "label": "hello", "gain": 2.0})
    inst.clear()
    assert inst.set("dt", 0.08) == DISCARD and inst.get("dt") == DT
    assert any("fixed parameter" in m for m in inst.messages(DISCARD))
    assert inst.set("n", 4) == DISCARD and inst.get("n") == 5
    assert inst.set("label", "x") == DISCARD and inst.get("label") == "hello"
    assert inst.set("gain", 3.0) == OK and inst.get("gain") == 3.0        # tunable
    assert inst.set("flag", True) == OK and inst.get("flag") == 1
    assert inst.set("gain", 11.0) == DISCARD and inst.get("gain") == 3.0   # its range


def test_a_set_call_is_refused_as_a_whole(inst):
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    vr = [inst.u.vr["u"], inst.u.vr["dt"]]
    inst.clear()
    assert status_of(lambda: inst.slave.setReal(vr, [5.0, 2.0])) == DISCARD
    assert inst.get("u") == 0.0 and inst.get("dt") == DT
    assert any("refused as a whole" in m for m in inst.messages(DISCARD))


def test_strings_are_bounded_and_copied(inst):
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    buf = ctypes.create_string_buffer(b"y" * 255)
    arr = (ctypes.c_char_p * 1)(ctypes.cast(buf, ctypes.c_char_p))
    vr = (c_uint * 1)(inst.u.vr["label"])
    assert status_of(lambda: inst.slave.fmi2SetString(inst.c, vr, 1, arr)) == OK
    buf[0] = b"z"                                         # the FMU kept its own copy
    assert inst.get("label") == "y" * 255


def test_booleans_are_normalised(inst):
    inst.init()
    vr = (c_uint * 1)(inst.u.vr["flag"])
    assert status_of(lambda: inst.slave.fmi2SetBoolean(inst.c, vr, 1, (c_int * 1)(42))) == OK
    out = (c_int * 1)()
    inst.slave.fmi2GetBoolean(inst.c, vr, 1, out)
    assert out[0] == 1


# ---------------------------------------------------------------- steps

@pytest.mark.parametrize("h,text", [
    (math.nan, "must be finite and > 0"), (math.inf, "must be finite and > 0"),
    (-math.inf, "must be finite and > 0"), (-DT, "must be finite and > 0"),
    (0.0, "must be finite and > 0"), (-1e-300, "must be finite and > 0"),
    (1e300, "at most 1000000"), (DT * 1_000_001, "at most 1000000"),
    (1.7976931348623157e308, "at most 1000000"),
])
def test_odd_step_sizes_are_refused_and_logged(inst, h, text):
    inst.init()
    inst.set("u", 1.0)
    inst.clear()
    assert inst.step(0.0, h) == ERROR
    assert any(text in m for m in inst.messages(ERROR)), inst.log
    assert inst.get("y") == 0.0 and inst.time() == 0.0    # nothing moved...
    assert inst.step(0.0, DT) == OK and inst.get("y") == 1.0   # ...and it still runs


def test_step_sizes_that_are_multiples(inst):
    inst.init()
    assert inst.step(0.0, 3 * DT) == OK
    assert inst.time() == pytest.approx(3 * DT, abs=1e-15)   # t0 + k dt: one rounding
    assert inst.step(3 * DT, DT * (1 + 1e-10)) == OK          # within 1e-9 relative of dt
    assert inst.step(4 * DT, DT * 1_000_000) == OK            # the cap itself is allowed
    # counted time t0 + k*dt with k = 1_000_004: one product, so within one ulp
    assert inst.time() == pytest.approx(1_000_004 * DT, rel=1e-15)


@pytest.mark.parametrize("h", [0.02, 0.05, DT * (1 + 1e-8), 0.013])
def test_steps_that_are_not_multiples_are_taken(inst, h):
    """Issue 20: any step; the sample at t0 + k dt is taken in the step that contains it."""
    inst.init()
    inst.set("u", 1.0)
    assert inst.step(0.0, h) == OK
    assert inst.get("y") == 1.0                           # the sample at 0
    assert inst.time() == pytest.approx(h, abs=1e-15)
    inst.set("u", 2.0)
    t = h
    while t + h < DT * (1 - 1e-6):                        # up to the next sample instant
        assert inst.step(t, h) == OK and inst.get("y") == 1.0
        t += h
    assert inst.step(t, h) == OK                          # reaches or straddles DT...
    assert inst.get("y") == (2.0 if t + h > DT * (1 + 1e-9) else 1.0)


def test_a_step_at_another_time_warns(inst):
    inst.init()
    inst.clear()
    assert inst.step(5.0, DT) == WARNING
    assert any("using the counted time" in m for m in inst.messages(WARNING))
    assert inst.time() == pytest.approx(DT, abs=1e-15)


def test_start_time_counts(inst):
    inst.init(start=10.0)
    assert inst.step(10.0, DT) == OK and inst.time() == pytest.approx(10.0 + DT, abs=1e-12)


# ---------------------------------------------------------------- FMU states

def _run(i: Instance, inputs, t0: float = 0.0) -> float:
    t = t0
    for u in inputs:
        assert i.set("u", u) == OK
        assert i.step(t, DT) == OK
        t += DT
    return t


def test_state_get_set_round_trip(plus):
    i = initialised(plus)
    t = _run(i, [1.0, 2.0, 3.0])
    saved = i.slave.getFMUstate()
    _run(i, [9.0, 8.0], t)
    assert i.get("y") == 8.0
    i.slave.setFMUstate(saved)
    assert i.get("y") == 3.0 and i.time() == pytest.approx(t, abs=1e-15)
    assert _run(i, [4.0], t) and i.get("y") == 4.0
    i.slave.getFMUstate()                  # FMPy makes a new state: the old one is freed below
    i.slave.freeFMUstate(saved)
    i.free()


def test_state_update_in_place_and_serialise_round_trip(plus):
    i = initialised(plus)
    t = _run(i, [1.0, 2.0])
    saved = i.slave.getFMUstate()
    data = i.serialize(saved)
    st, restored = i.deserialize(data)
    assert st == OK
    _run(i, [7.0], t)
    i.slave.fmi2GetFMUstate(i.c, byref(saved))            # overwrite in place: now y = 7
    i.slave.setFMUstate(restored)
    assert i.get("y") == 2.0
    i.slave.setFMUstate(saved)
    assert i.get("y") == 7.0
    other = Instance(plus, name="other")
    other.slave.setFMUstate(restored)                     # a state moves between instances
    assert other.get("y") == 2.0 and other.time() == pytest.approx(t, abs=1e-15)
    other.free()
    i.free()


def test_serialise_honours_the_size(plus):
    i = initialised(plus)
    saved = i.slave.getFMUstate()
    n = c_size_t()
    i.slave.fmi2SerializedFMUstateSize(i.c, saved, byref(n))
    big = ctypes.create_string_buffer(b"\xab" * (n.value + 4096), n.value + 4096)
    assert status_of(lambda: i.slave.fmi2SerializeFMUstate(i.c, saved, big, n.value + 4096)) \
        == OK
    assert big.raw[n.value:] == b"\xab" * 4096           # nothing written past the state
    assert big.raw[:n.value] == i.serialize(saved)
    i.clear()
    small = ctypes.create_string_buffer(n.value)
    assert status_of(lambda: i.slave.fmi2SerializeFMUstate(i.c, saved, small, n.value - 1)) \
        == ERROR and any("needs" in m for m in i.messages(ERROR))
    i.free()


def _refused_state(i: Instance, data: bytes, text: str, size: int | None = None):
    """Deserialise (or set) ``data``: refused, logged, the instance unchanged."""
    y, t = i.get("y"), i.time()
    i.clear()
    st, state = i.deserialize(data, size)
    assert st == ERROR, text
    assert any(text in m for m in i.messages(ERROR)), (text, i.log)
    assert i.get("y") == y and i.time() == t
    assert _run(i, [y], t)                               # still runs


def test_truncated_foreign_and_edited_states_are_refused(plus, triv):
    i = initialised(plus)
    t = _run(i, [1.0, 2.0])
    good = i.serialize(i.slave.getFMUstate())
    _run(i, [5.0], t)
    _refused_state(i, good[:-1], "truncated")
    _refused_state(i, good[:HEADER.size], "truncated")
    _refused_state(i, good + b"\0", "bytes, a state of this FMU has")
    _refused_state(i, b"\0" * len(good), "not an FMU state")
    flipped = bytearray(good)
    flipped[-3] ^= 0x01
    _refused_state(i, bytes(flipped), "checksum mismatch")
    foreign = Instance(triv, "foreign")
    foreign.init()
    other = foreign.serialize(foreign.slave.getFMUstate())
    foreign.free()
    _refused_state(i, other.ljust(len(good), b"\0")[:len(good)], "another FMU")
    # content checks behind a valid checksum: dt out of its range, an unknown FMI state,
    # a Boolean that is 2 (the layout is found, not assumed: dt = 0.04 occurs once)
    payload = good[HEADER.size:]
    # the clock (mode, tuning flag, k, t0, dt) comes first and also holds dt = 0.04: edit the
    # value array's copy, the last occurrence
    last = payload.rfind(struct.pack("<d", DT))
    edited = bytearray(good)
    struct.pack_into("<d", edited, HEADER.size + last, 5.0)
    _refused_state(i, reseal(bytes(edited)), f"dt = {5.0!r} refused")
    edited = bytearray(good)
    struct.pack_into("<i", edited, HEADER.size, 3)        # clock.mode = 3 is no FMI state
    _refused_state(i, reseal(bytes(edited)), "unknown FMI state 3")
    edited = bytearray(good)
    struct.pack_into("<q", edited, HEADER.size + 8, -1)   # k < 0
    _refused_state(i, reseal(bytes(edited)), "inconsistent clock")
    edited = bytearray(good)                              # the model's own check: its step
    struct.pack_into("<q", edited, len(good) - 8, 99)     # count (last field) != clock's k
    _refused_state(i, reseal(bytes(edited)), "model state: 99 steps taken, the clock counts 2")
    i.free()


def test_a_state_inside_a_sample_interval_keeps_its_phase(plus):
    """Format 2 (issue 20): the clock's phase (mode, tuning flag, k, t0, dt, phase) is in the
    state; a restored state continues inside its interval; a phase outside [0, dt) or a
    state of format 1 is refused."""
    i = initialised(plus)
    t = _run(i, [1.0])
    assert i.set("u", 5.0) == OK and i.step(t, 0.01) == OK      # sample 1 taken at DT
    saved = i.slave.getFMUstate()
    good = i.serialize(saved)
    assert HEADER.unpack_from(good)[1] == 2                     # the format version
    assert struct.unpack_from("<d", good, HEADER.size + 32)[0] == pytest.approx(0.01)
    assert i.set("u", 7.0) == OK and i.step(DT + 0.01, 0.05) == OK   # takes the sample at 2 DT
    assert i.get("y") == 7.0
    i.slave.setFMUstate(saved)
    assert i.get("y") == 5.0 and i.time() == pytest.approx(DT + 0.01, abs=1e-15)
    assert i.step(DT + 0.01, 0.02) == OK and i.get("y") == 5.0  # up to 2 DT: no sample yet
    for phase in (-0.01, DT, math.nan):
        edited = bytearray(good)
        struct.pack_into("<d", edited, HEADER.size + 32, phase)
        _refused_state(i, reseal(bytes(edited)), "inconsistent clock")
    old = bytearray(good)
    struct.pack_into("<I", old, 4, 1)                           # a state of format 1
    _refused_state(i, bytes(old), "state format version 1, this FMU reads version 2")
    i.free()


def test_set_state_refuses_freed_and_null(plus):
    i = initialised(plus)
    state = i.slave.getFMUstate()
    i.slave.freeFMUstate(state)
    assert state.value is None                          # the FMU cleared the host's pointer
    i.clear()
    assert status_of(lambda: i.slave.fmi2SetFMUstate(i.c, None)) == ERROR
    assert any("NULL state" in m for m in i.messages(ERROR))
    i.free()


# ---------------------------------------------------------------- instances and reset

def test_many_instances_are_independent(plus):
    insts = [initialised(plus) for _ in range(64)]
    for k, i in enumerate(insts):
        i.set("u", float(k))
    for i in insts:
        assert i.step(0.0, DT) == OK
    assert [i.get("y") for i in insts] == [float(k) for k in range(64)]
    for i in insts:
        i.free()


def test_reset_restores_the_start(plus):
    i = initialised(plus, gain=5.0)
    _run(i, [3.0, 4.0])
    assert status_of(lambda: i.slave.reset()) == OK
    i.slave.setupExperiment(startTime=0.0)
    i.slave.enterInitializationMode()
    assert i.get("gain") == 1.0 and i.get("u") == 0.0 and i.get("label") == "abc"
    i.slave.exitInitializationMode()
    assert i.time() == 0.0 and i.get("y") == 0.0
    assert _run(i, [2.0]) and i.get("y") == 2.0
    i.free()


# ---------------------------------------------------------------- sanitizers

SAN_SCRIPT = r'''
import sys
sys.path[:0] = {paths!r}
from native_fmu_helpers import *
u = Unpacked(__import__("pathlib").Path({fmu!r}), __import__("pathlib").Path({out!r}))
for rep in range(3):
    i = Instance(u)
    i.init()
    for h in (float("nan"), 0.02, 1e300, 0.04 * 3):
        i.step(0.0, h)
    s = i.slave.getFMUstate()
    data = i.serialize(s)
    for cut in (data[:-1], data + b"x", reseal(data), b"\0" * len(data)):
        i.deserialize(cut)
    st, s2 = i.deserialize(data)
    assert st == OK
    i.slave.setFMUstate(s2)
    i.set("label", "x" * 300); i.set("dt", float("inf"))
    i.slave.freeFMUstate(s); i.slave.freeFMUstate(s2)
    i.slave.reset()
    i.free()
print("done")
'''


@pytest.mark.slow                       # an instrumented build
def test_address_and_undefined_sanitizers(plus, tmp_path):
    """The trivial FMU built with -fsanitize=address,undefined, driven by the C host (also
    instrumented) and by FMPy (libasan preloaded into Python): no report."""

    from lanekeep.fmi.native_build import compile_linux64, stage_sources

    sources = stage_sources(TRIVIAL_FILES, PLUS_VARIABLES, "TrivialPlus", plus.guid)
    so = plus.dir / "binaries" / "linux64" / "TrivialPlus.so"
    san_dir = tmp_path / "san"
    shutil.copytree(plus.dir, san_dir)
    san_so = san_dir / "binaries" / "linux64" / "TrivialPlus.so"
    compile_linux64(sources, san_so, extra_flags=("-fsanitize=address,undefined",
                                                  "-fno-sanitize-recover=all",
                                                  "-fno-omit-frame-pointer", "-g"))
    assert san_so.read_bytes() != so.read_bytes()
    env = {"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    lines = [f"fmu {s} {san_dir} TrivialPlus {plus.guid}" for s in (0, 1)]
    lines += [f"link 1 {plus.vr['y']} 0 {plus.vr['u']}", f"record 0 {plus.vr['y']} y"]
    cfg = tmp_path / "san.cfg"
    cfg.write_text("\n".join(lines) + "\n")
    res = subprocess.run([str(_host(tmp_path, sanitize=True)), str(cfg), "200", str(DT)],
                         env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "runtime error" not in res.stderr, res.stderr[-3000:]
    assert "ERROR: AddressSanitizer" not in res.stderr
    # FMPy host: Python is not instrumented, so libasan is preloaded; leaks of the
    # interpreter itself are not ours (detect_leaks=0)
    libasan = subprocess.run(["cc", "-print-file-name=libasan.so"], capture_output=True,
                             text=True, check=True).stdout.strip()
    import sys
    script = tmp_path / "drive.py"
    script.write_text(SAN_SCRIPT.format(paths=[str(ROOT / "src"), str(ROOT / "tests")],
                                        fmu=str(plus.fmu), out=str(tmp_path / "x")))
    # drive the sanitized copy: point the extracted folder's binary at it
    env2 = dict(env, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0")
    (tmp_path / "x").mkdir()
    shutil.copytree(san_dir, tmp_path / "x", dirs_exist_ok=True)
    script.write_text(script.read_text().replace(
        "u = Unpacked(", "import fmpy; fmpy.extract = lambda f, d: d\nu = Unpacked("))
    res = subprocess.run([sys.executable, str(script)], env=env2, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.strip().endswith("done"), res.stderr[-3000:]
    assert "runtime error" not in res.stderr and "AddressSanitizer" not in res.stderr


# ---------------------------------------------------------------- inputs outside their range

RUN_VARIABLES = TRIVIAL_VARIABLES + tuple(
    VarSpec(f"w[{j}]", "Real", "input", 0.0, f"array input {j}", "1", -1.0, 1.0)
    for j in range(5)) + (VarSpec("gain", "Real", "tunable", 1.0, "a tunable", "1", 0.0, 10.0),)


@pytest.fixture(scope="module")
def run5(tmp_path_factory):
    out = tmp_path_factory.mktemp("run5")
    return Unpacked(build_native_fmu(TRIVIAL_FILES, RUN_VARIABLES, "TrivialRun", out), out / "x")


def test_an_input_outside_its_range_is_caught_however_it_came(run5):
    """The step checks the inputs only when a set call, a restored state or a reset may have
    brought one outside its declared range (the set call checks the values it copies): a
    value from any of these is taken as invalid at the next step, the episode said once and
    its end too (the value held is NaN then)."""
    i = Instance(run5, logging_on=True)
    i.init()
    vr = [run5.vr[f"w[{j}]"] for j in range(5)]
    t = [0.0]

    def step(expect: int, said: str | None = None) -> None:
        i.clear()
        assert i.step(t[0], DT) == expect, i.log
        t[0] += DT
        if said is not None:
            assert any(said in m for m in i.messages()), i.log

    def set_reals(refs, values) -> None:
        assert status_of(lambda: i.slave.setReal(refs, values)) == OK

    try:
        step(OK)
        set_reals(vr, [0.5] * 5)                            # the run, in range
        step(OK)
        assert not i.messages(WARNING)
        set_reals(vr, [0.5, 0.5, 2.0, 0.5, 0.5])            # the run, w[2] outside
        step(WARNING, "w[2] = 2.0")
        assert math.isnan(i.get("w[2]"))
        step(OK, "back inside their declared range")
        set_reals(vr[1:4], [0.0, 0.0, -3.0])                # part of the run
        step(WARNING, "w[3] = -3.0")
        step(OK, "back inside")
        set_reals(vr[::-1], [0.0, 0.0, 0.0, 7.0, 0.0])      # out of order: one by one
        step(WARNING, "w[1] = 7.0")
        step(OK, "back inside")
        set_reals([run5.vr["gain"], vr[0]], [2.0, 1.5])     # with a tunable: checked, stored
        step(WARNING, "w[0] = 1.5")
        step(OK, "back inside")
        set_reals(vr, [0.0, 0.0, 0.0, 0.0, math.inf])       # an infinity: the model's
        step(OK)
        assert not i.messages(WARNING) and i.get("w[4]") == math.inf
        set_reals(vr, [0.0, 0.0, 0.0, 0.0, 0.9])
        step(OK)
        set_reals([vr[4]], [4.0])
        saved = i.slave.getFMUstate()                       # holds w[4] = 4 before a step
        step(WARNING, "w[4] = 4.0")
        step(OK, "back inside")
        step(OK)
        i.slave.setFMUstate(saved)
        t[0] -= 3 * DT
        step(WARNING, "w[4] = 4.0")                         # restored: checked again
        i.slave.freeFMUstate(saved)
    finally:
        i.free()
