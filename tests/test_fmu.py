"""The two FMUs: validation, reference CSVs, tunables, refusals, bad inputs, state."""

import math
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pandas as pd
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.util import read_csv
from fmu_helpers import CONTROLLER_DIR, PLANT_DIR, open_instance

from lanekeep.control.preview import design_preview
from lanekeep.control.vehicle import VehicleParams
from lanekeep.fmi import reference as fmu_reference
from lanekeep.fmi.controller_slave import ControllerSlave
from lanekeep.fmi.plant_slave import PlantSlave
from lanekeep.fmi.variables import readme_with_table

# validate_fmu on both (the session's pythonfmu pair, flavor_fmus["python"]):
# test_flavor_engines.test_fmpy_validate_finds_nothing


@pytest.mark.parametrize("which", ["controller", "plant"])
def test_model_description_is_complete(fmus, which):
    with zipfile.ZipFile(fmus[which]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        assert "documentation/index.html" in z.namelist()
        assert f"binaries/linux64/{root.get('modelName')}.so" in z.namelist()
    units = {u.get("name") for u in root.iter("Unit")}
    for sv in root.iter("ScalarVariable"):
        assert sv.get("description"), sv.get("name")
        assert sv.get("variability") and sv.get("causality")
        t = sv[0]
        if t.tag == "Real":
            assert t.get("unit") in units, sv.get("name")
        if sv.get("causality") in ("parameter", "input") and t.tag in ("Real", "Integer"):
            assert t.get("min") is not None and t.get("max") is not None, sv.get("name")
    cs = root.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"
    assert root.find("DefaultExperiment") is not None
    assert len(root.find("LogCategories")) >= 4


def test_build_is_reproducible(fmus, tmp_path, real_cc):
    from lanekeep.fmi.build import build_fmu
    again = build_fmu(CONTROLLER_DIR, tmp_path, ControllerSlave)
    assert again.read_bytes() == fmus["controller"].read_bytes()


@pytest.mark.parametrize("slave,folder", [(ControllerSlave, CONTROLLER_DIR), (PlantSlave, PLANT_DIR)])
def test_readme_lists_the_variables(slave, folder):
    text = (folder / "readme.md").read_text()
    assert text == readme_with_table(text, slave.VARIABLES, slave.continuous_outputs())


# ------------------------------------------------------------------ reference CSVs
@pytest.mark.parametrize("which,folder", [("controller", CONTROLLER_DIR), ("plant", PLANT_DIR)])
def test_fmu_alone_matches_reference(fmus, which, folder):
    name = folder.name
    inp = read_csv(str(folder / f"{name}_in.csv"))
    ref = pd.read_csv(folder / f"{name}_ref.csv")
    outs = [c for c in ref.columns if c != "time"]
    res = simulate_fmu(str(fmus[which]), input=inp, output=outs, step_size=0.04,
                       output_interval=0.04, stop_time=float(ref["time"].iloc[-1]))
    assert len(res) == len(ref)
    for c in outs:
        # FMPy evaluates its linear input interpolation on its own time grid, an ulp off
        # k*dt, which perturbs inputs by ~1e-16 relative; 1e-12 bounds the effect.
        np.testing.assert_allclose(res[c].astype(float), ref[c].astype(float), rtol=0,
                                   atol=1e-12, err_msg=c)


def test_reference_csvs_are_current():
    cin = pd.read_csv(CONTROLLER_DIR / "LaneKeepingController_in.csv")
    cref = pd.read_csv(CONTROLLER_DIR / "LaneKeepingController_ref.csv")
    pd.testing.assert_frame_equal(fmu_reference.controller_inputs(), cin, rtol=0, atol=1e-13,
                                  check_dtype=False)
    pd.testing.assert_frame_equal(fmu_reference.controller_reference(cin), cref, rtol=0,
                                  atol=1e-13, check_dtype=False)
    pin = pd.read_csv(PLANT_DIR / "BicyclePlant_in.csv")
    pref = pd.read_csv(PLANT_DIR / "BicyclePlant_ref.csv")
    pd.testing.assert_frame_equal(fmu_reference.plant_reference(pin), pref, rtol=0, atol=1e-13,
                                  check_dtype=False)
    # the reference exercises the degraded modes
    assert set(cref["status"]) >= {0, 1, 2}


# ------------------------------------------------------------------ controller behaviour
def steady_inputs(ey=0.1, c=0.002, vx=20.0):
    d = {"left_ey": 1.8 - ey, "right_ey": -1.8 - ey, "left_c": c, "right_c": c,
         "vx": vx, "yaw_rate": vx * c, "vy": 0.0}
    d.update({f"c_preview[{j}]": c for j in range(101)})
    return d


def test_tunable_change_redesigns_gains(fmus):
    f = open_instance(fmus["controller"], "tune", {"d_s": 0.0, "barrier_enabled": False})
    try:
        f.set(steady_inputs())
        f.slave.doStep(0.0, 0.04)
        fb1, x = f.get(["delta_feedback"])[0], np.array(f.get(["e_y", "de_y", "e_phi", "de_phi"]))
        v = VehicleParams()
        g1 = design_preview(v, 20.0, np.diag([1, 0, 1, 0.0]), 1000.0, 50)
        assert fb1 == pytest.approx(-g1.Kb @ x, rel=1e-12)
        f.set({"R": 50.0, "q_ey": 4.0, "N": 20})
        f.slave.doStep(0.04, 0.04)
        fb2, ff2 = f.get(["delta_feedback", "delta_feedforward"])
        x = np.array(f.get(["e_y", "de_y", "e_phi", "de_phi"]))
        g2 = design_preview(v, 20.0, np.diag([4, 0, 1, 0.0]), 50.0, 20)
        assert fb2 == pytest.approx(-g2.Kb @ x, rel=1e-12)
        assert ff2 == pytest.approx(g2.Kf.sum() * 0.002, rel=1e-12)
        assert any("gains redesigned" in m for _, m in f.messages)
    finally:
        f.close()


@pytest.mark.parametrize("name,value,pattern", [
    ("R", -1.0, r"R = -1.0 refused: must be finite in \[1e-06, 1e\+08\]"),
    ("R", math.nan, "R = nan refused"),
    ("e_ym", 0.0, r"e_ym = 0.0 refused: must be finite in \[0.01, 5\]"),
    ("gamma", math.inf, "gamma = inf refused"),
    ("N", 101, r"N = 101 refused: must be an integer in \[0, 100\]"),
    ("preview_source", 2, r"preview_source = 2 refused"),
    ("m", 2000.0, "m is a fixed parameter: it can only be set before"),
    ("delta", 0.1, "delta is output"),
    ("N_max", 50, "N_max is local constant"),
])
def test_refused_sets_are_logged_and_harmless(fmus, name, value, pattern):
    import re
    f = open_instance(fmus["controller"], "refuse")
    try:
        f.set(steady_inputs())
        f.slave.doStep(0.0, 0.04)
        before = f.get([name])[0]
        with pytest.raises(Exception, match="refused a value"):
            f.set({name: value})
        assert any(re.search(pattern, m) for _, m in f.messages), f.messages
        assert f.get([name])[0] == before
        f.slave.doStep(0.04, 0.04)              # keeps running on the last valid values
        assert math.isfinite(f.get(["delta"])[0])
    finally:
        f.close()


def test_unstabilising_tuning_refused_at_step(fmus):
    f = open_instance(fmus["controller"], "zeroq")
    try:
        f.set(steady_inputs())
        f.slave.doStep(0.0, 0.04)
        f.set({"q_ey": 0.0, "q_ephi": 0.0})    # each in range; together no design
        status = f.slave.fmi2DoStep(f.slave.component, 0.04, 0.04, 1)
        assert status == 1                      # fmi2Warning: stepped on the old tuning
        assert f.get(["q_ey", "q_ephi"]) == [1.0, 1.0]
        assert any("new tuning refused" in m for _, m in f.messages)
    finally:
        f.close()


@pytest.mark.parametrize("bad", [{"vx": math.nan}, {"yaw_rate": math.inf}, {"vy": -math.inf},
                                 {"left_ey": math.nan, "right_ey": math.nan},
                                 {"c_preview[7]": math.nan}, {"left_quality": math.nan},
                                 {"vx": 0.0}, {"vx": 500.0}])
def test_bad_inputs_never_reach_delta(fmus, bad):
    f = open_instance(fmus["controller"], "nan")
    try:
        for k in range(5):
            f.set(steady_inputs())
            f.slave.doStep(0.04 * k, 0.04)
        good = f.get(["delta"])[0]
        inputs = steady_inputs()
        inputs.update(bad)
        f.set(inputs)
        f.slave.doStep(0.2, 0.04)
        delta, status = f.get(["delta", "status"])
        assert math.isfinite(delta) and abs(delta) <= 0.5
        assert status in (2, 3, 4)
        vehicle = [bad[k] for k in ("vx", "yaw_rate", "vy") if k in bad]
        if any(not math.isfinite(v) for v in vehicle) or bad.get("vx", 20.0) < 2.0:
            assert delta == good                # held (status 4 or 3)
        assert any("status" in m for _, m in f.messages)
    finally:
        f.close()


def test_any_step_size_is_taken_and_samples_at_dt(fmus):
    """Issue 20 (this test refused 0.03 s before): a step inside a sample interval holds the
    command, the step that reaches the next sample instant's step takes it."""
    f = open_instance(fmus["controller"], "dt")
    try:
        f.set(steady_inputs())
        f.slave.doStep(0.0, 0.03)               # the sample at 0
        first = f.get(["delta"])[0]
        f.set({"vx": 25.0})
        f.slave.doStep(0.03, 0.005)             # [0.03, 0.035): no sample
        assert f.get(["delta"])[0] == first
        f.slave.doStep(0.035, 0.045)            # [0.035, 0.08): the sample at 0.04
        assert f.get(["delta"])[0] != first
        assert not any("whole multiple" in m for _, m in f.messages)
        with pytest.raises(FMICallException, match="error"):
            f.slave.doStep(0.08, 0.0)
    finally:
        f.close()


# ------------------------------------------------------------------ state
def _run(sim, n):
    return [sim.step() for _ in range(n)]


@pytest.mark.parametrize("serialise", [False, True])
def test_state_save_restore_is_exact(fmus, serialise):
    from lanekeep.system.cosim import CoSimulation
    noisy = {"model": 1, "noise_ey": 0.02, "noise_ephi": 0.002, "dropout": 0.2, "seed": 5,
             "latency": 0.08}
    with CoSimulation(fmus["controller"], fmus["plant"], plant_parameters=noisy) as sim:
        _run(sim, 120)
        states = []
        for fmu in (sim.ctrl, sim.plant):
            s = fmu.slave.getFMUstate()
            if serialise:
                blob = fmu.slave.serializeFMUstate(s)
                fmu.slave.freeFMUstate(s)
                s = fmu.slave.deSerializeFMUstate(blob)
            states.append(s)
        k = sim.k
        first = _run(sim, 80)
        for fmu, s in zip((sim.ctrl, sim.plant), states):
            fmu.slave.setFMUstate(s)
        sim.k = k
        second = _run(sim, 80)
    assert first == second
    assert len({tuple(r) for r in first}) > 1


def test_reset_and_independent_instances(fmus):
    from lanekeep.system.cosim import simulate_system
    a_alone = simulate_system(fmus["controller"], fmus["plant"], 6.0,
                              controller_parameters={"R": 1000.0})
    b_alone = simulate_system(fmus["controller"], fmus["plant"], 6.0,
                              controller_parameters={"R": 100.0, "preview_enabled": False})
    from lanekeep.system.cosim import CoSimulation
    with CoSimulation(fmus["controller"], fmus["plant"],
                      controller_parameters={"R": 1000.0}) as a, \
            CoSimulation(fmus["controller"], fmus["plant"],
                         controller_parameters={"R": 100.0, "preview_enabled": False}) as b:
        ra, rb = [], []
        for _ in range(int(6.0 / 0.04)):        # interleaved in one process
            ra.append(a.step())
            rb.append(b.step())
    cols = ["time"] + a.record
    pd.testing.assert_frame_equal(pd.DataFrame(ra, columns=cols),
                                  a_alone.iloc[:-1].reset_index(drop=True), check_dtype=False)
    pd.testing.assert_frame_equal(pd.DataFrame(rb, columns=cols),
                                  b_alone.iloc[:-1].reset_index(drop=True), check_dtype=False)
    assert not np.allclose(a_alone["delta"], b_alone["delta"])


def test_fmi_reset_restarts(fmus):
    f = open_instance(fmus["controller"], "reset")
    try:
        out = []
        for _rep in range(2):
            for k in range(10):
                f.set(steady_inputs(ey=0.01 * k))
                f.slave.doStep(0.04 * k, 0.04)
            out.append(f.get(["delta", "e_y"]))
            f.slave.reset()
            f.slave.setupExperiment(startTime=0.0)
            f.slave.enterInitializationMode()
            f.slave.exitInitializationMode()
        assert out[0] == out[1]
    finally:
        f.close()


def test_many_instances_in_one_process(fmus):
    import sys
    counts = []
    for i in range(12):
        f = open_instance(fmus["plant"], f"p{i}")
        f.slave.doStep(0.0, 0.04)
        f.close()
        counts.append(sys.getrefcount(vars(sys.modules["BicyclePlant"])))
    assert len(set(counts)) == 1               # the loader gives back pythonfmu's reference


def test_fmu_run_equals_library_run(fmus):
    from lanekeep.sim.loop import Scenario, simulate
    from lanekeep.system.cosim import simulate_system
    fmu = simulate_system(fmus["controller"], fmus["plant"], 12.0)
    lib = simulate(Scenario(stop_time=12.0))
    lib["delta_bar"] = lib["delta_bar"].clip(-10.0, 10.0)   # the FMU reports within +-10
    pd.testing.assert_frame_equal(fmu, lib[fmu.columns], check_dtype=False, rtol=0, atol=0)


def test_refused_step_ends_the_run_with_the_reason(fmus):
    from lanekeep.system.cosim import CosimError, CoSimulation
    # any step is taken since issue 20; one over more than MAX_SUBSTEPS samples is refused
    with CoSimulation(fmus["controller"], fmus["plant"], dt=5000.0) as sim:
        with pytest.raises(CosimError, match="more than 100000 samples") as exc:
            sim.run(5000.0)
    assert exc.value.partial.empty           # the record so far comes with the error


@pytest.mark.slow                      # two coupled runs; the library test covers it fast
def test_sensor_latency_parameter_through_the_fmus(fmus):
    """80 ms of camera latency with noise and dropout: PD + barrier leaves the road unless
    the controller FMU is told the latency (sensor_latency)."""
    from lanekeep.system.cosim import simulate_system
    plant = {"latency": 0.08, "noise_ey": 0.01, "noise_ephi": 0.001, "noise_c": 4e-5,
             "dropout": 0.1, "seed": 3}
    ctrl = {"preview_enabled": False, "barrier_enabled": True}
    bad = simulate_system(fmus["controller"], fmus["plant"], 20.0, plant_parameters=plant,
                          controller_parameters=ctrl, record=["true_e_y"])
    good = simulate_system(fmus["controller"], fmus["plant"], 20.0, plant_parameters=plant,
                           controller_parameters={**ctrl, "sensor_latency": 0.08},
                           record=["true_e_y"])
    assert bad["true_e_y"].abs().max() > 1.0
    assert good["true_e_y"].abs().max() <= 0.32


@pytest.mark.parametrize("which", ["controller", "plant"])
def test_each_fmu_ships_only_the_run_time_layers(fmus, which):
    """control, world and fmi (both bindings: one interpreter serves every pythonfmu FMU of a
    process from the first copy imported), without the build-only modules."""
    import zipfile
    with zipfile.ZipFile(fmus[which]) as z:
        names = [n for n in z.namelist() if n.startswith("resources/lanekeep/")]
    shipped = {n.split("/")[2] for n in names if n.count("/") >= 3}
    assert shipped == {"control", "world", "fmi"}, shipped
    top = {n.split("/")[2] for n in names if n.count("/") == 2}
    assert top == {"__init__.py", "errors.py"}, top
    assert not any(n.endswith(("/build.py", "/reference.py", "/native_build.py")) for n in names)
    assert any(n.endswith("/controller_slave.py") for n in names)
    assert any(n.endswith("/plant_slave.py") for n in names)
