"""The FMI 3.0 FMUs (issue 24): built from the FMI 2.0 flavor's sources, valid, and the same
numbers as the FMI 2.0 native pair, bit for bit, on every SSP case and a noisy camera."""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lanekeep.fmi.model_description3 import fmi3_variables, time_value_reference
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, PLANT_VARIABLES

ROOT = Path(__file__).resolve().parents[1]

#: A noisy camera on the paper's road: marker noise, dropout, latency (seeded).
NOISY = {"noise_ey": 0.02, "noise_ephi": 0.002, "noise_c": 1e-4, "dropout": 0.05,
         "latency": 0.04, "seed": 7}


@pytest.fixture(scope="module")
def fmi2_pair(tmp_path_factory):
    from lanekeep.fmi.flavors import build_native_pair

    return build_native_pair(tmp_path_factory.mktemp("fmi2"), cross=False)


def ssp_cases() -> list[tuple[str, str, str, float]]:
    """(SSD, controller set, plant set, stop time) of every SSD of ``ssp/``."""
    from lanekeep.study.cases import (
        CONTROLLER_SETS,
        DEFAULT_PLANT_SET,
        PLANT_SET_SCENARIO,
        default_stop_time,
    )

    cases = [(c if c != "preview" else "SystemStructure", c, DEFAULT_PLANT_SET, 20.0)
             for c in CONTROLLER_SETS]
    cases += [(p, "preview", p, default_stop_time(p)) for p in PLANT_SET_SCENARIO]
    assert sorted(f"{c[0]}.ssd" for c in cases) == sorted(p.name for p in
                                                           (ROOT / "ssp").glob("*.ssd"))
    return cases


def test_grouping_keeps_value_references():
    """Every scalar keeps its FMI 2.0 value reference; c_preview is one array of 101."""
    for table in (CONTROLLER_VARIABLES, PLANT_VARIABLES):
        grouped = fmi3_variables(table)
        arrays = [v for v in grouped if v.is_array]
        assert [(v.name, v.size) for v in arrays] == [("c_preview", 101)]
        for v in grouped:
            assert table[v.value_reference] is v.rows[0]
        assert time_value_reference(table) == len(table)
    status = next(v for v in fmi3_variables(CONTROLLER_VARIABLES) if v.name == "status")
    assert status.element == "Enumeration"


@pytest.mark.parametrize("which", ["controller", "plant"])
def test_fmpy_validate_clean(fmi3_pair, which):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmi3_pair[which])) == []


def test_archive_layout(fmi3_pair):
    import zipfile

    from fmpy import read_model_description

    names = zipfile.ZipFile(fmi3_pair["controller"]).namelist()
    assert "binaries/x86_64-linux/LaneKeepingController.so" in names
    assert "sources/buildDescription.xml" in names
    assert "sources/fmi3_framework.c" in names and "sources/fmi2_framework.c" not in names
    assert "terminalsAndIcons/terminalsAndIcons.xml" in names
    md = read_model_description(str(fmi3_pair["controller"]))
    byname = {v.name: v for v in md.modelVariables}
    assert byname["c_preview"].type == "Float64"
    assert int(byname["c_preview"].dimensions[0].start) == 101
    assert byname["status"].type == "Enumeration"
    assert byname["delta"].unit == "rad" and byname["delta"].displayUnit == "deg"
    assert sum(v.causality == "input" for v in md.modelVariables) == 16


def _max_delta(a, b) -> dict[str, float]:
    out = {}
    for col in a.columns:
        x, y = a[col].to_numpy(float), b[col].to_numpy(float)
        assert x.shape == y.shape, col
        same_nan = np.isnan(x) == np.isnan(y)
        assert same_nan.all(), f"{col}: NaN at different steps"
        d = np.abs(x - y)[~np.isnan(x)]
        out[col] = float(d.max()) if d.size else 0.0
    return out


def _run_both(fmi2_pair, fmi3_pair, ctrl: dict, plant: dict, stop: float, dt: float = 0.04):
    from lanekeep.system.cosim import CoSimulation
    from lanekeep.system.cosim3 import CoSimulation3

    kw = dict(controller_parameters=ctrl, plant_parameters=plant, dt=dt)
    with CoSimulation(fmi2_pair["controller"], fmi2_pair["plant"], **kw) as sim:
        a = sim.run(stop)
    with CoSimulation3(fmi3_pair["controller"], fmi3_pair["plant"], **kw) as sim:
        b = sim.run(stop)
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    return _max_delta(a, b)


@pytest.mark.slow
def test_equal_to_fmi2_on_every_ssp_case(fmi2_pair, fmi3_pair):
    """Every SSD's case, FMI 3.0 pair against the FMI 2.0 native pair: max |Δ| = 0."""
    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS

    worst = {}
    for ssd, ctrl, plant, stop in ssp_cases():
        deltas = _run_both(fmi2_pair, fmi3_pair, CONTROLLER_SETS[ctrl], PLANT_SETS[plant], stop)
        worst[ssd] = max(deltas.values())
    assert worst == {k: 0.0 for k in worst}, worst


@pytest.mark.slow
@pytest.mark.parametrize("dt", [0.04, 0.01])
def test_equal_to_fmi2_noisy_camera(fmi2_pair, fmi3_pair, dt):
    """A noisy camera (noise, dropout, latency), at the sample time and at a 10 ms host
    step (the timing semantics of issue 20): every output equal bit for bit."""
    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS

    deltas = _run_both(fmi2_pair, fmi3_pair, CONTROLLER_SETS["preview_barrier"],
                       {**PLANT_SETS["paper_road"], **NOISY}, 20.0, dt)
    assert deltas == {k: 0.0 for k in deltas}, deltas


class _Host:
    """One FMI 3.0 instance through FMPy's FMU3Slave, its messages kept."""

    def __init__(self, fmu: Path, tmp: Path):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.dir = extract(str(fmu), str(tmp))
        self.md = read_model_description(self.dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.s = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir,
                           modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName="t")
        self.s.instantiate(loggingOn=True, logMessage=lambda env, st, cat, msg:
                           self.messages.append((st, msg.decode())))

    def status(self, call) -> int:
        from fmpy.fmi1 import FMICallException

        try:
            call()
        except FMICallException as exc:
            return exc.status
        return 0


def test_refusals_are_logged(fmi3_pair, tmp_path):
    from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

    h = _Host(fmi3_pair["controller"], tmp_path / "c")
    s, vr = h.s, h.vr
    assert h.status(lambda: s.doStep(0.0, 0.04)) == 3
    assert "fmi3DoStep refused: not allowed in Instantiated" in h.messages[-1][1]
    s.enterInitializationMode(startTime=0.0)
    # an element inside the array is not a variable; nValues must match
    assert h.status(lambda: s.setFloat64([vr["c_preview"] + 1], [0.0])) == 3
    assert "inside the array 'c_preview'" in h.messages[-1][1]
    buf = (fmi3Float64 * 100)()
    st = s.dll.fmi3SetFloat64(s.component, (fmi3ValueReference * 1)(vr["c_preview"]), 1, buf,
                              100)
    assert st == 3 and "nValues = 100" in h.messages[-1][1]
    # an Enumeration is Int64: Int32 refused by type, a value out of range discarded
    assert h.status(lambda: s.setInt32([vr["safeguard_mode"]], [1])) == 3
    assert h.status(lambda: s.setInt64([vr["safeguard_mode"]], [7])) == 2
    assert "safeguard_mode = 7 refused" in h.messages[-1][1]
    assert h.status(lambda: s.setFloat64([vr["R"]], [math.nan])) == 2
    assert h.status(lambda: s.setFloat64([vr["delta"]], [0.0])) == 3
    s.exitInitializationMode()
    assert h.status(lambda: s.setFloat64([vr["m"]], [1500.0])) == 2
    assert "fixed parameter" in h.messages[-1][1]
    assert h.status(lambda: s.doStep(0.0, -0.04)) == 3
    assert h.status(lambda: s.doStep(0.0, 0.04)) == 0
    assert s.getFloat64([time_value_reference(CONTROLLER_VARIABLES)])[0] == 0.04
    s.terminate()
    s.freeInstance()


def test_an_input_outside_its_range_is_said_at_the_step(fmi3_pair, tmp_path):
    """A Float64 input (a scalar or an element of the preview array) set outside its declared
    range is taken as invalid at the next step, which warns once; its end is said too."""
    h = _Host(fmi3_pair["controller"], tmp_path / "c")
    s, vr = h.s, h.vr
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    t = 0.0
    preview = [0.0] * 101
    for values, said in ((preview, None), (preview[:100] + [3.0], "c_preview[100] = 3.0"),
                         (None, "back inside"), (preview, None)):
        if values is not None:
            s.setFloat64([vr["c_preview"]], values)
        del h.messages[:]
        s.doStep(t, 0.04)
        t += 0.04
        warned = [m for st, m in h.messages if st == 1]
        assert (said is None and not warned) or any(said in m for _, m in h.messages), \
            h.messages
    s.setFloat64([vr["vx"], vr["left_ey"]], [20.0, 50.0])
    del h.messages[:]
    s.doStep(t, 0.04)
    assert any(st == 1 and "left_ey = 50.0" in m for st, m in h.messages), h.messages
    s.terminate()
    s.freeInstance()


def test_state_roundtrip_and_tampering(fmi3_pair, tmp_path):
    """Serialize, step on, deserialize and restore: the same outputs again; a damaged
    buffer is refused and logged."""
    from fmpy.fmi3 import fmi3FMUState

    h = _Host(fmi3_pair["plant"], tmp_path / "p")
    s, vr = h.s, h.vr
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    s.setFloat64([vr["delta"]], [0.01])
    for k in range(5):
        s.doStep(k * 0.04, 0.04)
    state = s.getFMUState()
    data = s.serializeFMUState(state)
    s.freeFMUState(state)
    outs = [vr["true_e_y"], vr["c_preview"]]
    for k in range(5, 15):
        s.doStep(k * 0.04, 0.025 if k % 2 else 0.055)
    later = s.getFloat64(outs, 102)
    restored = s.deserializeFMUState(data)
    s.setFMUState(restored)
    for k in range(5, 15):
        s.doStep(k * 0.04, 0.025 if k % 2 else 0.055)
    assert s.getFloat64(outs, 102) == later
    bad = bytearray(data)
    bad[len(bad) // 2] ^= 1
    raw = (ctypes.c_uint8 * len(bad)).from_buffer_copy(bytes(bad))
    out = fmi3FMUState()
    assert s.dll.fmi3DeserializeFMUState(s.component, raw, len(bad), ctypes.byref(out)) == 3
    assert "checksum mismatch" in h.messages[-1][1]
    s.freeFMUState(restored)
    s.terminate()
    s.freeInstance()


def test_guide_fmpy_examples(fmi3_pair):
    """IMPORTING.md's FMPy examples for the FMI 3.0 pair (shortened runs)."""
    import fmpy

    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS
    from lanekeep.study.export import GUIDE
    from lanekeep.system.cosim3 import simulate_system3

    assert "simulate_system3(" in GUIDE and "## FMI 3.0" in GUIDE
    res = fmpy.simulate_fmu(str(fmi3_pair["plant"]), stop_time=2.0, output_interval=0.04)
    assert res["time"][-1] == pytest.approx(2.0)
    df = simulate_system3(fmi3_pair["controller"], fmi3_pair["plant"], 2.0,
                          controller_parameters=CONTROLLER_SETS["preview_barrier"],
                          plant_parameters=PLANT_SETS["paper_road"])
    assert len(df) == 51 and np.isfinite(df["delta"]).all()


@pytest.mark.parametrize("bad", [{"N": "abc"}, {"N": 50.5}, {"gamma": "x"},
                                 {"barrier_enabled": 2}, {"gamma": float("nan")}])
def test_a_wrongly_typed_value_is_refused_by_name(fmi3_pair, bad):
    """The FMI 3.0 master refuses what it would convert silently or crash on (a string for
    an Int32 raised ValueError), as the FMI 2.0 master does, naming the variable."""
    from lanekeep.errors import CosimError
    from lanekeep.system.cosim3 import simulate_system3

    name = next(iter(bad))
    with pytest.raises(CosimError, match=name):
        simulate_system3(fmi3_pair["controller"], fmi3_pair["plant"], 0.2,
                         controller_parameters=bad)


@pytest.mark.slow
def test_a_sweep_runs_the_fmi3_pair_with_the_fmi2_pairs_rows(fmi2_pair, fmi3_pair):
    """A sweep given the FMI 3.0 pair runs it (its workers pick the FMI 3.0 master) and
    every row equals the FMI 2.0 native pair's, the refused-step and metric columns too."""
    from lanekeep.study.sweep import plan, run_sweep

    specs = plan("paper", 4, controllers=["pd_barrier", "preview"], seed=5, stop_time=6.0)
    rows = {v: run_sweep(specs, pair["controller"], pair["plant"], workers=1,
                         progress=False).drop(columns=["worker_pid"])
            for v, pair in (("2", fmi2_pair), ("3", fmi3_pair))}
    assert len(rows["3"]) == 8 and rows["3"]["completed"].all()
    pd.testing.assert_frame_equal(rows["3"], rows["2"], check_exact=True)


def test_a_refused_initialisation_frees_without_an_illegal_terminate(fmi3_pair, caplog):
    """As the FMI 2.0 master: no fmi3Terminate in Initialization Mode (not allowed there)."""
    import logging

    from lanekeep.errors import CosimError
    from lanekeep.system.cosim3 import CoSimulation3

    with caplog.at_level(logging.DEBUG, logger="lanekeep"):
        with pytest.raises(CosimError, match="gamma"):
            CoSimulation3(fmi3_pair["controller"], fmi3_pair["plant"],
                          controller_parameters={"gamma": -1.0})
    assert not [r for r in caplog.records if "Terminate" in r.getMessage()], \
        [r.getMessage() for r in caplog.records]
