"""The native product FMUs built from the glue (controller_model.c, plant_model.c) and the
cores: they validate, run in FMPy and equal the library step by step.

The cores are written in other worktrees until the merge: LANEKEEP_CTRL_CORE /
LANEKEEP_PLANT_CORE name their folders (default: beside the glue, as after the merge)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from native_fmu_helpers import OK, WARNING, Instance, Unpacked

from lanekeep.control.controller import LaneKeepingController, Measurement
from lanekeep.control.lane import MarkerObservation
from lanekeep.fmi.controller_slave import BOUND_REPORT, ControllerSlave
from lanekeep.fmi.native_build import build_native_controller, build_native_plant, project_root
from lanekeep.fmi.slave import SpecSlave
from lanekeep.fmi.variables import CONTROLLER_VARIABLES, N_MAX, PLANT_VARIABLES

ROOT = project_root()
CTRL_CORE = Path(os.environ.get("LANEKEEP_CTRL_CORE",
                                ROOT / "fmu_src" / "LaneKeepingController" / "native"))
PLANT_CORE = Path(os.environ.get("LANEKEEP_PLANT_CORE",
                                 ROOT / "plant_models" / "BicyclePlant" / "native"))


def _product_fmu(comp: str, tmp_path_factory, flavor_fmus) -> Unpacked:
    """The native ``comp`` FMU extracted: the session's build of it, or a build of the core
    its environment variable names (LANEKEEP_CTRL_CORE, LANEKEEP_PLANT_CORE)."""
    variable, core, pattern, build = {
        "controller": ("LANEKEEP_CTRL_CORE", CTRL_CORE, "lk_*.c", build_native_controller),
        "plant": ("LANEKEEP_PLANT_CORE", PLANT_CORE, "bp_*.c", build_native_plant)}[comp]
    if not list(core.glob(pattern)):
        pytest.fail(f"no {comp} core ({pattern}) in {core}")
    if variable in os.environ:                      # another core: build it
        fmu = build(tmp_path_factory.mktemp(comp), core_dir=core)
    else:                                           # the session's native build of it
        fmu = flavor_fmus["native"][comp]
    return Unpacked(fmu, tmp_path_factory.mktemp(f"{comp}_x"))


@pytest.fixture(scope="module")
def controller(tmp_path_factory, flavor_fmus):
    return _product_fmu("controller", tmp_path_factory, flavor_fmus)


def test_controller_fmu_validates(controller):
    assert validate_fmu(str(controller.fmu)) == []


def _library_controller(values: dict) -> LaneKeepingController:
    """The library's controller from the FMU's variables, by ControllerSlave's own mapping."""
    fake = SimpleNamespace(values=values, VARIABLES=ControllerSlave.VARIABLES)
    fake.vehicle_params = lambda: SpecSlave.vehicle_params(fake)
    return LaneKeepingController(ControllerSlave.setup(fake), ControllerSlave.tuning(fake))


def _inputs(k: int) -> dict:
    """A drive with a curve, a lost right marker and a dip below v_min."""
    c = 0.0 if k < 50 else 1 / 200
    ey = 0.3 * math.sin(0.05 * k)
    vx = 1.0 if 200 <= k < 205 else 20.0
    u = {"left_ey": 1.8 + ey, "right_ey": -1.8 + ey, "left_ephi": 0.02 * math.cos(0.05 * k),
         "right_ephi": 0.02 * math.cos(0.05 * k), "left_c": c, "right_c": c, "left_dc": 0.0,
         "right_dc": 0.0, "left_quality": 1.0, "right_quality": 0.0 if 100 <= k < 130 else 1.0,
         "left_range": 40.0, "right_range": 40.0, "vx": vx, "yaw_rate": vx * c, "vy": 0.1 * ey}
    u.update({f"c_preview[{j}]": (0.0 if k + j < 50 else 1 / 200) for j in range(N_MAX + 1)})
    return u


def test_controller_equals_the_library(controller):
    values = {v.name: v.start for v in CONTROLLER_VARIABLES if v.start is not None}
    lib = _library_controller(values)
    fmu = Instance(controller, logging_on=True)
    fmu.init()
    worst = 0.0
    for k in range(300):
        u = _inputs(k)
        for name, x in u.items():
            assert fmu.set(name, x) == OK
        if k == 150:                        # a retune between steps, both sides
            assert fmu.set("R", 500.0) == OK
            lib.retune(lib.tuning._replace(R=500.0) if hasattr(lib.tuning, "_replace") else
                       __import__("dataclasses").replace(lib.tuning, R=500.0))
        assert fmu.step(k * 0.04, 0.04) in (OK, WARNING)
        meas = Measurement(MarkerObservation(*(u[f"left_{f}"] for f in MarkerObservation._fields)),
                           MarkerObservation(*(u[f"right_{f}"] for f in
                                               MarkerObservation._fields)),
                           np.array([u[f"c_preview[{j}]"] for j in range(N_MAX + 1)]),
                           u["vx"], u["yaw_rate"], u["vy"])
        cmd = lib.step(meas)
        expect = {"delta": cmd.delta, "delta_star": cmd.delta_star,
                  "delta_feedback": cmd.delta_feedback,
                  "delta_feedforward": cmd.delta_feedforward,
                  "delta_bar": max(-BOUND_REPORT, min(BOUND_REPORT, cmd.delta_bar)),
                  "h": cmd.h, "e_y": cmd.x[0], "de_y": cmd.x[1], "e_phi": cmd.x[2],
                  "de_phi": cmd.x[3]}
        for name, x in expect.items():
            got = fmu.get(name)
            worst = max(worst, abs(got - x))
            assert abs(got - x) <= 1e-9, (k, name, got, x)     # the brief's 1e-9 absolute
        assert fmu.get("status") == cmd.status, k
        assert bool(fmu.get("barrier_active")) == cmd.barrier_active
        assert bool(fmu.get("saturated")) == cmd.saturated
    statuses = " ".join(fmu.messages())
    assert "status 1 (one lane side)" in statuses and "status 3 (below v_min)" in statuses
    assert "gains redesigned" in statuses
    print(f"worst |native - library| over 300 steps: {worst:.3g}")
    fmu.free()


def test_controller_state_round_trip(controller):
    fmu = Instance(controller)
    fmu.init()
    for k in range(20):
        for name, x in _inputs(k + 45).items():
            fmu.set(name, x)
        fmu.step(k * 0.04, 0.04)
    saved = fmu.slave.getFMUstate()
    data = fmu.serialize(saved)
    ref = [fmu.get("delta")]
    for k in range(20, 30):
        fmu.step(k * 0.04, 0.04)
        ref.append(fmu.get("delta"))
    st, restored = fmu.deserialize(data)
    assert st == OK
    fmu.slave.setFMUstate(restored)
    again = [fmu.get("delta")]
    for k in range(20, 30):
        fmu.step(k * 0.04, 0.04)
        again.append(fmu.get("delta"))
    assert again == ref                     # the same machine code on the same state: exact
    fmu.free()


def test_a_state_with_an_edited_gain_table_is_refused(controller):
    """A checksum protects a state against corruption, not against an edit resealed with
    the checksum recomputed; the model checks that the gain table is its tuning's design."""
    import struct

    from native_fmu_helpers import ERROR, HEADER, reseal

    from lanekeep.control.controller import Setup

    fmu = Instance(controller)
    fmu.init()
    fmu.step(0.0, 0.04)
    good = fmu.serialize(fmu.slave.getFMUstate())
    # the table's speed grid (numpy's linspace, which the C grid equals bit for bit) locates
    # the table in the payload; Kb[0][0] follows the LK_GRID_MAX = 256 speeds
    grid = Setup().speed_grid()
    at = good.find(struct.pack("<3d", *grid[:3]), HEADER.size)
    assert at > 0 and good.find(struct.pack("<3d", *grid[:3]), at + 1) < 0
    kb = at + 256 * 8
    (k0,) = struct.unpack_from("<d", good, kb)
    assert k0 != 0.0
    for edited_value in (k0 * (1 + 1e-12), -k0):
        edited = bytearray(good)
        struct.pack_into("<d", edited, kb, edited_value)
        fmu.clear()
        st, _ = fmu.deserialize(reseal(bytes(edited)))
        assert st == ERROR
        assert any("gain table is not the design" in m for m in fmu.messages(ERROR)), fmu.log
    st, restored = fmu.deserialize(good)                   # the genuine one still restores
    assert st == OK
    fmu.free()


def test_measurement_memory_in_the_state(controller):
    """safeguard_mode 2: an FMU state holds the measurement safeguard's memory (filter,
    disagreement levels, heading and rate rings, latency evidence): a run from a restored
    state repeats the first bit for bit. A state whose measurement memory was edited and
    resealed (a negative variance of the filter) is refused, the reason logged."""
    import struct

    from native_fmu_helpers import ERROR, HEADER, reseal

    from lanekeep.control.controller import Setup

    fmu = Instance(controller)
    fmu.init({"safeguard_mode": 2, "preview_enabled": False})

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):
            u = _inputs(k + 45)
            u["right_ephi"] += 0.003 * math.sin(1.7 * k)      # the markers disagree
            u["right_quality"] = min(u["right_quality"], 0.6)
            for name, x in u.items():
                fmu.set(name, x)
            fmu.step(k * 0.04, 0.04)
            out.append((fmu.get("delta"), fmu.get("barrier_active")))
        return out

    run(0, 60)
    data = fmu.serialize(fmu.slave.getFMUstate())
    first = run(60, 40)
    st, restored = fmu.deserialize(data)
    assert st == OK
    fmu.slave.setFMUstate(restored)
    assert run(60, 40) == first
    # lk_meas_memory: n_lat, n_s, n_keep, has_f, then the filter's e_y, e_phi, P_y, P_phi
    s = Setup()
    n_lat = s.robust.latency_steps(s.dt)
    head = struct.pack("<4i", n_lat, 0, s.measurement.window + n_lat, 1)
    at = data.find(head, HEADER.size)
    assert at > 0 and data.find(head, at + 1) < 0
    (p_y,) = struct.unpack_from("<d", data, at + 16 + 16)
    assert p_y > 0.0                                          # a box: the markers disagree
    edited = bytearray(data)
    struct.pack_into("<d", edited, at + 16 + 16, -p_y)
    fmu.clear()
    st, _ = fmu.deserialize(reseal(bytes(edited)))
    assert st == ERROR
    assert any("inconsistent measurement safeguard memory" in m
               for m in fmu.messages(ERROR)), fmu.log
    assert fmu.deserialize(data)[0] == OK                     # the genuine one restores
    fmu.free()


# ---------------------------------------------------------------- plant

PLANT_OUTPUTS = [v.name for v in PLANT_VARIABLES if v.kind == "output"]
CASES = {
    "model0_arc": {},
    "model1_clothoid": {"model": 1, "road_type": 1, "road_direction": -1, "ey0": 0.2},
    "model1_test_track": {"model": 1, "road_type": 2,
                          "road_table": "scenarios/test_track_road.csv",
                          "speed_table": "scenarios/test_track_speed.csv",
                          "outage_table": "scenarios/test_track_outages.csv",
                          "road_length": 1006.0, "noise_ey": 0.01, "noise_ephi": 0.002,
                          "noise_c": 1e-4, "latency": 0.08, "dropout": 0.05, "seed": 3},
}


@pytest.fixture(scope="module")
def plant(tmp_path_factory, flavor_fmus):
    return _product_fmu("plant", tmp_path_factory, flavor_fmus)


def test_plant_fmu_validates(plant):
    assert validate_fmu(str(plant.fmu)) == []


LIBRARY_TRACE = r"""
import json, sys
from types import SimpleNamespace
import numpy as np
from lanekeep.fmi.plant_slave import PlantSlave
from lanekeep.fmi.slave import SpecSlave
values, resources, deltas, names, out = json.loads(sys.argv[1])
fake = SimpleNamespace(values=values, resources=resources, delta=0.0, VARIABLES=PlantSlave.VARIABLES)
fake.vehicle_params = lambda: SpecSlave.vehicle_params(fake)
fake.resolve = lambda v: SpecSlave.resolve(fake, v)
for name in ("road", "speed", "outages"):
    setattr(fake, name, getattr(PlantSlave, name).__get__(fake))
fake.publish = lambda measure=True: PlantSlave.publish(fake, measure)
fake._hold_delta = lambda: PlantSlave._hold_delta(fake)
fake.input = lambda name: fake.delta
fake.note = lambda *args: None
PlantSlave.build_model(fake)           # PlantSlave's own binding on a stand-in slave
rows = []
for d in deltas + [None]:
    rows.append([float(fake.values[n]) for n in names])
    if d is not None:
        fake.delta = d
        PlantSlave.model_step(fake, 1)
np.save(out, np.array(rows))
"""


def _library_trace(values: dict, resources: Path, deltas: list[float], tmp: Path):
    """The library plant's outputs before each step and after the last, computed in a child
    process with the library of LANEKEEP_PLANT_LIB (a src folder; default this checkout's):
    the plant core mirrors the library of its own branch until the merge."""
    import json
    import subprocess
    import sys

    src = os.environ.get("LANEKEEP_PLANT_LIB", str(ROOT / "src"))
    out = tmp / "trace.npy"
    arg = json.dumps([values, str(resources), deltas, PLANT_OUTPUTS, str(out)])
    subprocess.run([sys.executable, "-c", LIBRARY_TRACE, arg], env=dict(os.environ,
                   PYTHONPATH=src), check=True, timeout=300)
    return np.load(out)


@pytest.mark.parametrize("case", [c if c.startswith("model0") else pytest.param(c, marks=pytest.mark.slow)
                                  for c in sorted(CASES)])    # model 1 cases: slow suite
def test_plant_equals_the_library(plant, case, tmp_path):
    params = CASES[case]
    values = {v.name: v.start for v in PLANT_VARIABLES if v.start is not None}
    values.update(params)
    deltas = [0.02 * math.sin(0.03 * k) + (0.01 if k > 100 else 0.0) for k in range(400)]
    lib = _library_trace(values, plant.dir / "resources", deltas, tmp_path)
    fmu = Instance(plant)
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    for name, x in params.items():
        assert fmu.set(name, x) == OK, fmu.log
    fmu.slave.exitInitializationMode()
    got = []
    for k, delta in enumerate(deltas + [None]):
        got.append([fmu.get(n) for n in PLANT_OUTPUTS])
        if delta is not None:
            assert fmu.set("delta", delta) == OK
            assert fmu.step(k * 0.04, 0.04) in (OK, WARNING)
    diff = np.abs(np.array(got) - lib)
    worst = float(diff.max())
    k, j = np.unravel_index(int(diff.argmax()), diff.shape)
    print(f"{case}: worst |native - library| over 400 steps: {worst:.3g} "
          f"({PLANT_OUTPUTS[j]} at step {k})")
    assert worst <= 1e-9, (case, PLANT_OUTPUTS[j], k)       # the brief's 1e-9 absolute
    fmu.free()


def test_plant_refuses_paths_outside_its_resources(plant):
    fmu = Instance(plant)
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    for value, text in [("/etc/passwd", "relative path"), ("../x.csv", "'..'"),
                        ("scenarios/../../x.csv", "'..'"), ("C:/x.csv", "relative path"),
                        ("a\\b.csv", "separator"), ("scenarios/none.csv", "no such file")]:
        fmu.clear()
        assert fmu.set("road_table", value) == 2, value               # fmi2Discard
        assert any(text in m for m in fmu.messages(2)), (value, fmu.log)
    assert fmu.set("road_direction", 0) == 2
    assert fmu.get("road_table") == ""
    fmu.free()


# ---------------------------------------------------------------- the pair in the C host

def test_native_pair_in_the_c_host_equals_the_library(controller, plant, host, tmp_path):
    """Both native FMUs coupled by the plain C host (Gauss-Seidel as lanekeep.system.cosim), a clean
    environment, against the library's closed loop on the paper's road (model 0)."""
    from c_host import PAIR_RECORDS, host_output, pair_lines, run_host, write_config

    from lanekeep.sim.loop import Scenario, simulate

    out = host_output(run_host(host, write_config(pair_lines(controller, plant), tmp_path), 300))
    lib = simulate(Scenario(stop_time=12.0))
    assert len(out) == len(lib) == 301
    worst = max(float(np.abs(out[n].to_numpy() - lib[n].to_numpy()).max())
                for n, _ in PAIR_RECORDS)
    print(f"C host, native pair vs library, 12 s: worst {worst:.3g}")
    # the cores mirror their branches' library (DARE polished by a Newton step, model 0's ZOH
    # by Taylor scaling and squaring): differences of 1e-13..1e-11 per step, well inside 1e-9
    assert worst <= 1e-9
    assert out["true_e_y"].abs().max() > 0.05                 # it did drive the curve


def test_native_fmus_run_in_fmpy_simulate(controller, plant):
    from fmpy import simulate_fmu

    for u in (controller, plant):
        res = simulate_fmu(str(u.fmu), stop_time=2.0, output_interval=0.04)
        assert len(res) == 51
        assert all(np.isfinite(res[n]).all() for n in res.dtype.names)


@pytest.mark.slow
def test_product_fmus_cross_compile(tmp_path):
    """Both product FMUs for every platform: exactly the FMI 2.0 CS functions exported, only
    the C runtime imported (see test_native_binaries for the rules)."""
    import ziglang  # noqa: F401  (pinned)
    if not list(CTRL_CORE.glob("lk_*.c")) or not list(PLANT_CORE.glob("bp_*.c")):
        pytest.fail("cores not present")
    import zipfile

    from test_native_binaries import C_RUNTIME, FMI2_CS, MACHO_LINKER_SYMBOLS

    from lanekeep.fmi.binary_inspect import inspect_binary

    for fmu in (build_native_controller(tmp_path, core_dir=CTRL_CORE, cross=True),
                build_native_plant(tmp_path, core_dir=PLANT_CORE, cross=True)):
        assert validate_fmu(str(fmu)) == []
        with zipfile.ZipFile(fmu) as z:
            bins = [n for n in z.namelist() if n.startswith("binaries/")]
            assert sorted(b.split("/")[1] for b in bins) == ["darwin64", "linux64", "win64"]
            for name in bins:
                for info in inspect_binary(z.read(name)):
                    extra = MACHO_LINKER_SYMBOLS if info.format == "Mach-O" else frozenset()
                    assert info.exports - extra == FMI2_CS, (name, info.arch)
                    assert all(C_RUNTIME[info.format](lib) for lib in info.imports), info


# ------------------------------------------------------------ fmi2Reset, then again
def _controller_state(fmu, params: dict, steps: int = 15) -> bytes:
    fmu.init(params)
    for k in range(steps):
        for name, x in _inputs(k + 45).items():
            fmu.set(name, x)
        assert fmu.step(k * 0.04, 0.04) == OK
    return fmu.serialize(fmu.slave.getFMUstate())


def test_the_gain_table_is_reused_over_reset_only_for_its_design(controller):
    """After fmi2Reset, an initialisation whose design inputs (vehicle, dt, speed grid, Q, R,
    N, tracking) equal the last one's copies that table instead of designing it again; any
    other designs anew. Either way the FMU state is bit for bit a fresh instance's with the
    same parameters (the state holds the gain table), and the log says when it reused."""
    runs = [({}, False), ({}, True), ({"q_ey": 20.0}, False), ({"q_ey": 20.0}, True),
            ({"q_ey": 20.0, "e_ym": 0.5, "gamma": 2.0}, True), ({"N": 30}, False),
            ({"N": 30, "m": 1700.0}, False), ({}, False)]
    fresh = {}
    for params, _ in runs:
        key = tuple(sorted(params.items()))
        if key not in fresh:
            f = Instance(controller)
            fresh[key] = _controller_state(f, params)
            f.free()
    fmu = Instance(controller, logging_on=True)
    for i, (params, reused) in enumerate(runs):
        if i:
            fmu.slave.reset()
        fmu.clear()
        state = _controller_state(fmu, params)
        assert state == fresh[tuple(sorted(params.items()))], (i, params)
        said = any("gain table of the last initialisation reused" in m
                   for m in fmu.messages(0))
        assert said == reused, (i, params, fmu.messages())
    fmu.free()


def test_a_reset_plant_state_equals_a_fresh_one(plant):
    """fmi2Reset zeroes only the road grid points the last road used (model_reset): a plant
    reset after a long road and run on a short one has the fresh instance's state, byte for
    byte (the grid past the short road's end included)."""
    def state(fmu, params):
        fmu.init(params)
        for k in range(10):
            assert fmu.set("delta", 0.01) == OK
            assert fmu.step(k * 0.04, 0.04) == OK
        return fmu.serialize(fmu.slave.getFMUstate())

    short, long_ = {"road_length": 300.0, "seed": 5}, {"road_length": 9000.0, "seed": 9}
    f = Instance(plant)
    fresh = state(f, short)
    f.free()
    f = Instance(plant)
    state(f, long_)
    f.slave.reset()
    assert state(f, short) == fresh
    f.slave.reset()
    state(f, long_)
    f.free()


def test_the_status_messages_equal_the_pythonfmu_flavors(flavor_fmus):
    """The native controller steps without formatting its messages and steps again from the
    same memory with them when they are logged (a status change, the barrier switching
    on): its log equals the pythonfmu flavor's (the library's messages) message for
    message, on a run with dropouts, lane loss, the barrier and the rate limit."""
    from lanekeep.study.cases import CONTROLLER_SETS
    from lanekeep.system.cosim import CoSimulation

    ctrl = {**CONTROLLER_SETS["pd_barrier"], "e_ym": 0.1, "sensor_latency": 0.08}
    plant = {"dropout": 0.2, "seed": 11, "noise_ey": 0.03, "latency": 0.08}  # a rate ring
    logs = {}
    for flavor in ("native", "python"):
        pair = flavor_fmus[flavor]
        with CoSimulation(pair["controller"], pair["plant"], controller_parameters=ctrl,
                          plant_parameters=plant) as sim:
            df = sim.run(8.0)                   # the curve starts at 5 s
            logs[flavor] = [m.split("] ", 1)[-1] for st, m in sim.ctrl.messages
                            if m.split("] ", 1)[-1].startswith("t = ")]
        assert df["barrier_active"].any() and (df["status"] == 2).any(), flavor
    assert len(logs["native"]) > 20
    assert logs["native"] == logs["python"]
