"""Any host step (issue 20, item 1), both FMUs, both flavors.

The semantics (fmu_src/framework/README.md, "Timing"): the controller samples at t0 + k dt
from the inputs of the step that contains the instant and holds its outputs; the plant
integrates any step (vx and model 0's curvature held over each sample interval), its camera
measures at the sample instants only. So a host whose grid contains every sample instant
(1 ms, 10 ms, 40 ms) gets the closed loop of the 40 ms run at the sample instants:

* model 0 to 1e-9 (measured 5e-15: the exact ZOH over 1 ms composed 40 times is the ZOH over
  40 ms up to rounding);
* model 1 to 1e-8: each run's RK4 (h lambda <= 0.05) is within 3e-11 m of the exact solution
  on e_y and 5e-10 m/s on v_y over 20 s (BicyclePlant's docstring, measured against DOP853);
  the runs differ by the two errors, measured 1e-10 on v_y here; 1e-8 leaves two decades
  (RK4_HLAMBDA 0.2 would already move e_y by 1.2e-8). Model 1 runs on the clothoid road:
  on the paper road a preview point lands exactly on the curvature step at s = 100 m at
  t = 3 s, and the 1e-12 m by which the projected s of two integration grids differ decides
  the side of the step (a 1e-4 difference, as a 1e-12 change of s0 would make).

A grid that misses the sample instants (25 ms, 0.1 s) samples inputs up to h old and the
command reaches the plant at the host's next point: the loop differs from the 40 ms run by
that delay (measured 1.9 cm of e_y on the paper road at 25 ms); both flavors give the same
numbers there too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from c_host import host_output, run_host
from native_fmu_helpers import OK, Instance, Unpacked
from test_native_host import host_config

from lanekeep.fmi.flavors import FLAVORS
from lanekeep.study import cases
from lanekeep.system.cosim import simulate_system

#: closed loops at 1 ms and 10 ms host steps, both flavors: the slow suite (CI runs it)
pytestmark = pytest.mark.slow

DT = 0.04
HOSTS = (0.001, 0.01, 0.025, 0.04, 0.1)
#: the period at which a host's grid meets the sample instants
COMMON = {0.001: DT, 0.01: DT, 0.025: 0.2, 0.04: DT, 0.1: 0.2}
COLS = ["true_e_y", "true_e_phi", "delta", "vy", "yaw_rate", "left_ey", "s", "h"]
STOP = 8.0              # the curve starts at 5 s (s0 = 100 m at 20 m/s), the preview at 3 s
BOUND = {0: 1e-9, 1: 1e-8}


def plant_parameters(model: int) -> dict:
    p = dict(cases.PLANT_SETS["paper_road"], model=model)
    if model == 1:
        p["road_type"] = 1           # the clothoid: no curvature step (module docstring)
    return p


_RUNS: dict = {}


def closed_loop(flavor_fmus, flavor: str, model: int, h: float):
    key = (flavor, model, h)
    if key not in _RUNS:
        pair = flavor_fmus[flavor]
        _RUNS[key] = simulate_system(pair["controller"], pair["plant"], STOP, dt=h,
                                     plant_parameters=plant_parameters(model), record=COLS)
    return _RUNS[key]


def at_multiples(frame, period: float):
    """The rows at the multiples of ``period``."""
    q = frame["time"].to_numpy() / period
    return frame[np.abs(q - np.round(q)) < 1e-6].reset_index(drop=True)


def worst(a, b) -> float:
    n = min(len(a), len(b))
    assert n >= STOP / 0.2
    return max(float(np.abs(a[c].to_numpy()[:n] - b[c].to_numpy()[:n]).max()) for c in COLS)


@pytest.mark.parametrize("flavor", FLAVORS)
@pytest.mark.parametrize("model,h", [(0, 0.001), (0, 0.01), (1, 0.01),
                                     pytest.param(1, 0.001, marks=pytest.mark.slow)])
def test_a_grid_with_every_sample_instant_gives_the_40_ms_loop(flavor_fmus, flavor, model, h):
    ref = closed_loop(flavor_fmus, flavor, model, DT)
    run = closed_loop(flavor_fmus, flavor, model, h)
    assert len(run) == round(STOP / h) + 1
    d = worst(at_multiples(run, DT), ref)
    assert d <= BOUND[model], d
    assert ref["true_e_y"].abs().max() > 0.02                # it did drive the curve
    # the controller's outputs change only at its sample instants (in the step from one)
    q = run["time"].to_numpy() / DT
    at_sample = np.abs(q - np.round(q)) < 1e-6
    changed = np.flatnonzero(np.diff(run["delta"].to_numpy()) != 0) + 1
    assert changed.size > 10 and at_sample[changed].all()


@pytest.mark.parametrize("model", [0, 1])
def test_a_40_ms_host_is_bit_for_bit_the_40_ms_run(flavor_fmus, model):
    """h = dt itself: whole model steps, today's numbers (the default run of the orchestrator
    is the same call); and the two flavors agree to 1e-9 as before."""
    nat = closed_loop(flavor_fmus, "native", model, DT)
    py = closed_loop(flavor_fmus, "python", model, DT)
    pair = flavor_fmus["native"]
    default = simulate_system(pair["controller"], pair["plant"], STOP,
                              plant_parameters=plant_parameters(model), record=COLS)
    for c in COLS:
        np.testing.assert_array_equal(nat[c].to_numpy(), default[c].to_numpy(), err_msg=c)
    assert worst(nat, py) <= 1e-9


@pytest.mark.parametrize("h", [0.025, 0.1])
def test_a_grid_that_misses_sample_instants_runs_the_same_on_both_flavors(flavor_fmus, h):
    runs = {fl: closed_loop(flavor_fmus, fl, 0, h) for fl in FLAVORS}
    assert worst(runs["native"], runs["python"]) <= 1e-9
    ref = closed_loop(flavor_fmus, "native", 0, DT)
    # the sampling delay of such a grid (module docstring): mm to cm, never a lost lane
    d = float(np.abs(at_multiples(runs["native"], COMMON[h])["true_e_y"].to_numpy()
                     - at_multiples(ref, COMMON[h])["true_e_y"].to_numpy()).max())
    assert 1e-6 < d < 0.05, d


# ---------------------------------------------------------------- single FMUs, exact steps
_UNPACKED: dict = {}


@pytest.fixture(params=FLAVORS)
def unpacked(request, flavor_fmus, tmp_path_factory):
    fl = request.param
    if fl not in _UNPACKED:
        _UNPACKED[fl] = {c: Unpacked(p, tmp_path_factory.mktemp(f"hs_{fl}_{c}"))
                         for c, p in flavor_fmus[fl].items()}
    return _UNPACKED[fl]


def drive(ey: float) -> dict:
    d = {"left_ey": 1.8 - ey, "right_ey": -1.8 - ey, "left_c": 0.002, "right_c": 0.002,
         "vx": 20.0, "yaw_rate": 0.04, "vy": 0.0}
    d.update({f"c_preview[{j}]": 0.002 for j in range(101)})
    return d


def put(f: Instance, values: dict) -> None:
    for name, v in values.items():
        assert f.set(name, v) == OK, name


CTRL_OUT = ("delta", "delta_star", "h", "e_y", "de_y")


def test_a_step_straddling_a_sample_instant_samples_there(unpacked):
    """[0.03, 0.05) takes the sample at 0.04 from the inputs set at 0.03: the outputs at 0.05
    are those a 40 ms host gets at 0.04 with those inputs; a step between two instants holds
    them; a step over three instants takes the three samples."""
    ref = Instance(unpacked["controller"], "ref")
    run = Instance(unpacked["controller"], "run")
    try:
        for f in (ref, run):
            f.init()
        put(ref, drive(0.1))
        assert ref.step(0.0, DT) == OK
        put(ref, drive(0.2))
        assert ref.step(DT, DT) == OK
        at_1 = [ref.get(n) for n in CTRL_OUT]
        for _ in range(3):                                    # samples 2, 3, 4: inputs held
            assert ref.step(ref.time(), DT) == OK
        at_4 = [ref.get(n) for n in CTRL_OUT]

        put(run, drive(0.1))
        assert run.step(0.0, 0.03) == OK                     # the sample at 0
        first = [run.get(n) for n in CTRL_OUT]
        put(run, drive(0.2))
        assert run.step(0.03, 0.02) == OK                    # straddles 0.04
        assert [run.get(n) for n in CTRL_OUT] == at_1 != first
        assert run.step(0.05, 0.02) == OK and run.step(0.07, 0.01) == OK   # up to 0.08
        assert [run.get(n) for n in CTRL_OUT] == at_1
        assert run.time() == pytest.approx(2 * DT, abs=1e-15)
        assert run.step(2 * DT, 0.09) == OK                  # [0.08, 0.17): 0.08, 0.12, 0.16
        assert [run.get(n) for n in CTRL_OUT] == at_4
    finally:
        ref.free()
        run.free()


NOISY = {"noise_ey": 0.02, "noise_ephi": 0.002, "noise_c": 5e-5, "dropout": 0.15,
         "latency": 0.08, "seed": 11}
CAMERA = [f"{side}_{k}" for side in ("left", "right")
          for k in ("ey", "ephi", "c", "dc", "quality", "range")]
TRUTH = ["true_e_y", "true_e_phi", "vy", "yaw_rate", "X", "Y", "psi", "s", "vx"]


@pytest.mark.parametrize("model", [0, 1])
@pytest.mark.parametrize("h", [0.001, 0.025, 0.1])
def test_the_plant_integrates_any_step_and_its_camera_samples_at_dt(unpacked, model, h):
    """Open loop with delta held, the curve entered at 1 s: at the common instants the plant
    is the 40 ms plant (model 0 1e-12, model 1 1e-8); at every step's end the camera (seeded
    noise, dropout, latency) reports the measurement of the last sample instant reached."""
    params = dict(plant_parameters(model), road_s0=20.0, **NOISY)
    ref = Instance(unpacked["plant"], "ref")
    run = Instance(unpacked["plant"], "run")
    tol = 1e-12 if model == 0 else 1e-8
    stop = 2.0
    try:
        for f in (ref, run):
            f.init(params)
            assert f.set("delta", 0.01) == OK
        ref_at = {0: [ref.get(n) for n in CAMERA + TRUTH]}
        for k in range(round(stop / DT)):
            assert ref.step(k * DT, DT) == OK
            ref_at[k + 1] = [ref.get(n) for n in CAMERA + TRUTH]
        for i in range(round(stop / h)):
            assert run.step(i * h, h) == OK
            q = (i + 1) * h / DT
            last = math.floor(q + 1e-6)                    # the last sample instant reached
            camera = [run.get(c) for c in CAMERA]
            np.testing.assert_allclose(camera, ref_at[last][:len(CAMERA)], rtol=0, atol=tol)
            if abs(q - round(q)) < 1e-6:                   # at a sample instant: all of it
                np.testing.assert_allclose(camera + [run.get(c) for c in TRUTH], ref_at[last],
                                           rtol=0, atol=tol)
        assert max(abs(v) for v in ref_at[len(ref_at) - 1][:1]) > 0
    finally:
        ref.free()
        run.free()


@pytest.mark.parametrize("serialise", [False, True])
def test_a_state_inside_a_sample_interval_continues_there(unpacked, serialise):
    """Get/set (and serialise) a state between two sample instants: the run from it is the
    run from the original, bit for bit, on both FMUs."""
    for comp, values in (("controller", drive(0.1)), ("plant", {"delta": 0.01})):
        f = Instance(unpacked[comp], comp)
        try:
            f.init()
            put(f, values)
            assert f.step(0.0, 0.05) == OK                    # inside interval 1
            saved = f.slave.getFMUstate()
            if serialise:
                st, saved = f.deserialize(f.serialize(saved))
                assert st == OK
            outs = [v.name for v in f.u.md.modelVariables if v.causality == "output"
                    and v.type == "Real"]
            put(f, values)
            assert f.step(0.05, 0.05) == OK and f.step(0.1, 0.013) == OK
            first = [f.get(n) for n in outs]
            f.slave.setFMUstate(saved)
            if "pythonfmu" not in (f.u.md.generationTool or ""):
                # pythonfmu's own fmi2GetRealStatus answers the end of the last fmi2DoStep,
                # whatever state was set since (its C++ part keeps it; not the slave's time)
                assert f.time() == pytest.approx(0.05, abs=1e-15)
            put(f, values)
            assert f.step(0.05, 0.05) == OK and f.step(0.1, 0.013) == OK
            assert [f.get(n) for n in outs] == first
        finally:
            f.free()


# ---------------------------------------------------------------- the C host
def _host_run(host, fmus, tmp_path, h: float, model: int = 0, stop: float = 8.0):
    from fmpy import read_model_description

    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg = host_config(fmus, tmp_path)
    vr = {v.name: v.valueReference for v in read_model_description(str(fmus["plant"]))
          .modelVariables}
    params = plant_parameters(model)
    with cfg.open("a") as out:
        for name in ("model", "road_type"):
            out.write(f"param 1 {vr[name]} I {params[name]}\n")
    return host_output(run_host(host, cfg, round(stop / h), h, timeout=600))


@pytest.mark.parametrize("model", [0, 1])
@pytest.mark.parametrize("h", [0.001, 0.01, 0.025, 0.1])
def test_the_c_host_at_other_steps(flavor_fmus, host, tmp_path, h, model):
    """The native pair in the plain C host (tests/native/fmi_host.c, its step argument):
    at the sample instants the 1 ms and 10 ms loops are the 40 ms loop (model 0 1e-9,
    model 1 1e-8); the 25 ms and 0.1 s loops run, within the sampling delay of their grid."""
    pair = flavor_fmus["native"]
    ref = _host_run(host, pair, tmp_path / "ref", DT, model)
    run = _host_run(host, pair, tmp_path / "run", h, model)
    cols = [c for c in ref.columns if c != "time"]
    a, b = at_multiples(run, COMMON[h]), at_multiples(ref, COMMON[h])
    d = {c: float(np.abs(a[c].to_numpy() - b[c].to_numpy()).max()) for c in cols}
    if COMMON[h] == DT:
        assert max(d.values()) <= BOUND[model], d
    else:
        assert 1e-6 < d["true_e_y"] < 0.05, d
    assert ref["true_e_y"].abs().max() > 0.02
