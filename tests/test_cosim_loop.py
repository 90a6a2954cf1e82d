"""The orchestrator's run loop (CoSimulation.run: FMI functions called through ctypes, the
record written into a preallocated table; in C, lanekeep/system/step_loop.c, or through
the Python reference step CoSimulation._advance)
against its step-by-step path (CoSimulation.step: FMPy's wrappers, one record row at a
time): the same FMI calls in the same order, so the records must be equal bit for bit.
Also the C logger (lk_log) and the degraded mode without a C compiler."""

from __future__ import annotations

import ctypes
import logging

import numpy as np
import pandas as pd
import pytest

from lanekeep.errors import CosimError
from lanekeep.system import native_loop
from lanekeep.system.cosim import CHUNK, CoSimulation

STOP = 4.0          # 100 communication steps: the curve starts at 2 s on the paper's road
PARAMS = {"model": 1, "noise_ey": 0.02, "noise_ephi": 0.002, "seed": 7}


def _step_by_step(pair, algorithm, stop=STOP, params=PARAMS):
    with CoSimulation(pair["controller"], pair["plant"], plant_parameters=params,
                      algorithm=algorithm, loop="python") as sim:
        n = int(round(stop / sim.dt))
        rows = [sim._advance(lambda t: _read(sim, t), step_plant=k < n) for k in range(n + 1)]
        return sim._frame(rows)


def _read(sim, t):
    """The record at t through FMPy's getters, one call per FMU (not the recorder's
    ctypes reads)."""
    values = {}
    for fmu in (sim.ctrl, sim.plant):
        names = [n for f, n in sim._rec if f is fmu]
        values.update({(id(fmu), n): v for n, v in zip(names, fmu.get(names))})
    return [t] + [values[(id(fmu), n)] for fmu, n in sim._rec]


@pytest.mark.parametrize("flavor, algorithm, loop", [
    ("native", "gauss-seidel", "native"), ("native", "jacobi", "native"),
    ("native", "gauss-seidel", "python"), ("native", "jacobi", "python"),
    pytest.param("python", "gauss-seidel", "native", marks=pytest.mark.slow),
    pytest.param("python", "gauss-seidel", "python", marks=pytest.mark.slow)])
def test_run_equals_step_by_step(flavor_fmus, flavor, algorithm, loop):
    pair = flavor_fmus[flavor]
    with CoSimulation(pair["controller"], pair["plant"], plant_parameters=PARAMS,
                      algorithm=algorithm, loop=loop) as sim:
        assert sim.loop == loop
        fast = sim.run(STOP)
    slow = _step_by_step(pair, algorithm)
    n = int(round(STOP / 0.04))
    assert list(fast.columns) == list(slow.columns)
    assert len(fast) == n + 1
    pd.testing.assert_frame_equal(fast, slow, check_exact=True)
    assert fast["delta"].abs().max() > 0.0          # the run did steer


def test_the_c_loop_crosses_its_chunks(flavor_fmus):
    """A run over two chunks of the C loop and part of a third equals the step-by-step
    record."""
    pair = flavor_fmus["native"]
    stop = 0.04 * (2 * CHUNK + 37)
    slow = _step_by_step(pair, "gauss-seidel", stop)
    with CoSimulation(pair["controller"], pair["plant"], plant_parameters=PARAMS) as sim:
        whole = sim.run(stop)
    assert len(whole) == 2 * CHUNK + 38
    pd.testing.assert_frame_equal(whole, slow, check_exact=True)


def test_run_columns_are_the_frames_columns(flavor_fmus):
    pair = flavor_fmus["native"]
    with CoSimulation(pair["controller"], pair["plant"], plant_parameters=PARAMS) as sim:
        df = sim.run(STOP)
        sim.reset(None, PARAMS)
        cols = sim.run_columns(STOP)
    assert list(cols) == list(df.columns)
    for name in df.columns:
        assert cols[name].dtype == df[name].dtype, name
        np.testing.assert_array_equal(cols[name], df[name].to_numpy())


@pytest.mark.parametrize("which", ["plant", "controller"])
def test_a_refused_call_stops_both_loops_alike(flavor_fmus, which):
    """An FMU terminated before the run refuses its inputs (fmi2SetReal in the wrong state):
    both loops stop with the same CosimError, with the FMU's reason, and the same (empty)
    partial record."""
    pair = flavor_fmus["native"]
    out = {}
    for loop in ("python", "native"):
        with CoSimulation(pair["controller"], pair["plant"], loop=loop) as sim, \
                pytest.raises(CosimError) as err:
            getattr(sim, "plant" if which == "plant" else "ctrl").slave.terminate()
            sim.run(1.0)
        out[loop] = err.value
    a, b = out["python"], out["native"]
    assert "fmi2SetReal refused: not allowed in state terminated" in str(b), str(b)
    assert str(a) == str(b)
    assert len(b.partial) == 0 and list(b.partial.columns) == list(a.partial.columns)
    pd.testing.assert_frame_equal(a.partial, b.partial, check_exact=True)


def test_without_a_compiler_the_python_loop_runs_and_says_why(flavor_fmus, monkeypatch,
                                                              caplog):
    monkeypatch.setattr(native_loop, "_STATE", {})
    monkeypatch.setattr(native_loop, "prebuilt", lambda: None)     # no build from install
    monkeypatch.setattr(native_loop, "compiler", lambda: None)
    pair = flavor_fmus["native"]
    with caplog.at_level(logging.WARNING, logger="lanekeep.system.native_loop"):
        with CoSimulation(pair["controller"], pair["plant"]) as sim:
            assert sim.loop == "python"
            assert sim.run(0.4)["delta"].notna().all()
    assert any("no C compiler" in r.getMessage() and "Python loop" in r.getMessage()
               for r in caplog.records), caplog.text
    with pytest.raises(CosimError, match="C step loop is not available: no C compiler"):
        CoSimulation(pair["controller"], pair["plant"], loop="native")
    with pytest.raises(CosimError, match="loop must be one of"):
        CoSimulation(pair["controller"], pair["plant"], loop="fast")


def test_the_loop_built_at_install_is_used_while_its_source_is_the_same(monkeypatch, tmp_path):
    """setup.py builds the loop at install; a process loads it instead of compiling, and
    compiles when step_loop.c changed since (an edited checkout)."""
    lib = native_loop.prebuilt()
    assert lib is not None, "no _step_loop build beside native_loop.py: `make venv` or " \
        "`pip install -e .` builds it (setup.py)"
    monkeypatch.setattr(native_loop, "_STATE", {})
    monkeypatch.setattr(native_loop, "compiler", lambda: None)      # no compiling needed
    assert native_loop.library() is not None and native_loop.unavailable_reason() == ""
    edited = tmp_path / "step_loop.c"
    edited.write_bytes(native_loop.SOURCE.read_bytes() + b"/* edited */\n")
    monkeypatch.setattr(native_loop, "SOURCE", edited)
    assert native_loop.prebuilt() is None


# ------------------------------------------------------------------ lk_log
def _lk_log():
    lib = native_loop.library()
    if lib is None:
        pytest.skip(f"no C step loop here: {native_loop.unavailable_reason()}")
    return lib, native_loop.MessageLog(lib)


def test_lk_log_formats_the_varargs_as_printf():
    """An FMI logger's message is a printf format: lk_log formats it with its arguments,
    '%%' included, and a message longer than its first buffer whole."""
    lib, log = _lk_log()
    fn = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                          ctypes.c_char_p, ctypes.c_char_p)(log.logger)
    lib.lk_log(log.environment, b"x", 1, b"logStatusWarning", b"%d steps, %s, 100%% of %.2f",
               ctypes.c_int(42), b"held", ctypes.c_double(0.5))
    fn(log.environment, b"x", 0, b"logAll", b"plain 5%% text")
    long = "a" * 5000
    fn(log.environment, b"x", 2, b"logStatusError", long.encode())
    assert log.take() == [(1, "42 steps, held, 100% of 0.50"), (0, "plain 5% text"),
                          (2, long)]
    assert log.take() == []
    log.free()


def test_fmu_messages_go_through_lk_log_and_to_the_logger(flavor_fmus, caplog):
    """With the C logger the messages are those of the Python callback: the same texts,
    statuses and order, on the instance and on the ``lanekeep.fmu.<name>`` logger."""
    pair = flavor_fmus["native"]
    params = {"dropout": 0.3, "seed": 3}
    got = {}
    for loop in ("native", "python"):
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="lanekeep.fmu"):
            with CoSimulation(pair["controller"], pair["plant"], plant_parameters=params,
                              loop=loop) as sim:
                assert (sim.ctrl._clog is not None) == (loop == "native")
                sim.run(2.0)
                got[loop] = list(sim.ctrl.messages)
        logged = [r.getMessage() for r in caplog.records if r.name == "lanekeep.fmu.controller"]
        assert logged[:len(got[loop])] == [m for _, m in got[loop]]
    assert got["native"][0][1].startswith("instantiated LaneKeepingController")
    assert got["native"][1:] == got["python"][1:]         # [0] names the extraction folder
    assert any(st == 1 and "lane" in m for st, m in got["native"])


# ------------------------------------------------------------------ the C source
STRICT = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC",
          "-ffp-contract=off", "-shared")


def _compile(cmd: list[str], out) -> None:
    import subprocess

    res = subprocess.run([*cmd, *STRICT, "-o", str(out), str(native_loop.SOURCE)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr


def test_the_step_loop_compiles_warning_free(tmp_path):
    """-Wall -Wextra -pedantic as errors with the system cc (the run time compiles it
    without -Werror, so that another compiler's new warning cannot switch it off)."""
    import shutil

    if shutil.which("cc") is None:
        pytest.skip("no system cc")
    _compile(["cc"], tmp_path / "loop.so")


@pytest.mark.slow
@pytest.mark.parametrize("target", ["x86_64-windows-gnu", "x86_64-macos", "aarch64-macos",
                                    "aarch64-linux-gnu"])
def test_the_step_loop_compiles_for_the_other_hosts(tmp_path, target):
    """The orchestrator runs on Windows and macOS too: zig's clang for those targets."""
    from lanekeep.fmi.native_cross import zig_cc

    _compile([*zig_cc(), "-target", target], tmp_path / "loop.bin")


def test_a_run_too_long_for_memory_is_refused_by_the_librarys_rule(flavor_fmus):
    """The co-simulation refuses a run by the library's rule (its record would need more
    than half of this machine's memory; it had a step count of its own), before anything
    is allocated, naming stop_time and the longest run that fits."""
    from lanekeep.errors import ParameterError

    pair = flavor_fmus["native"]
    with CoSimulation(pair["controller"], pair["plant"]) as sim:
        with pytest.raises(ParameterError, match=r"stop_time = 500000000.0 s .* at most"):
            sim.run(5e8)
        assert len(sim.run(0.2)) == 6                 # the instance runs on after it


@pytest.mark.parametrize("flavor", ["native", pytest.param("python", marks=pytest.mark.slow)])
def test_a_refused_initialisation_frees_without_an_illegal_terminate(flavor_fmus, caplog,
                                                                     flavor):
    """Initialisation refused (an unknown plant parameter, a controller value out of range):
    the master frees both FMUs without calling fmi2Terminate in initialisation mode, which
    FMI 2.0 does not allow (the FMU refused it, and its refusal was logged as an error
    after the real one)."""
    pair = flavor_fmus[flavor]
    for kwargs in ({"plant_parameters": {"no_such_variable": 1.0}},
                   {"controller_parameters": {"gamma": -1.0}}):
        caplog.clear()
        with caplog.at_level(logging.DEBUG, logger="lanekeep"):
            with pytest.raises(CosimError):
                CoSimulation(pair["controller"], pair["plant"], **kwargs)
        assert not [r for r in caplog.records if "Terminate" in r.getMessage()], \
            [r.getMessage() for r in caplog.records]
