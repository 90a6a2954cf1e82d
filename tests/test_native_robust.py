"""The robust safeguard in C (fmu_src/LaneKeepingController/native/lk_robust.c) equals the
library's (lanekeep.control.robust_safeguard), in the core and in both FMU flavors.

The library is the reference: every expectation is the library's own output on the same
measurements (the closed loop is the library's; the C core is fed the same inputs), never a
number copied from the C code. Tolerance: 1e-9 absolute on every output (issue 11's
contract). What differs is the rounding of NumPy's BLAS products (X @ Z, A @ S) against
C's sums in index order and of scipy's 7 x 7 matrix exponential against lk_expm, a few
1e-16 per step (measured: below 1e-15 on every run here), far inside it; a branch of (R4)/(R5)
that such a rounding could flip (a row's interval end equal to the command to the last bit,
a tie in the least-violating search) would show as a difference far above 1e-9 and fail.

Fast tests use the ctypes binding (tests/native_core_build.py); the FMU tests build both
flavors (session fixture ``flavor_fmus``) and are in the slow suite.
"""

from __future__ import annotations

import ctypes as C
import math
import re
from dataclasses import replace

import native_core_build as nb
import numpy as np
import pytest
import test_native_controller_core as core_tests
from test_flavor_equality import pair_and_library_scenario

from lanekeep.control.controller import LaneKeepingController, Setup
from lanekeep.control.robust_barrier import RobustBounds, _prediction_rows
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError
from lanekeep.study.paper import PAPER_TUNING, paper_scenario
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.world.camera import Camera, CameraParams

ATOL = 1e-9
ROBUST = Setup(safeguard_mode="robust")
#: The fast tests run at constant or slowly varying speed; a speed range of a few m/s keeps
#: the library's gain table and prediction rows (about 11 ms per grid speed in NumPy, the
#: bulk of a robust controller's construction) small. The full range is the FMU tests'.
PAPER_SPEEDS = dict(v_min=16.0, v_max=24.0)
OPEN_SPEEDS = dict(v_min=7.0, v_max=15.0)


@pytest.fixture(scope="module")
def lib(lk_core_path):
    return nb.load(lk_core_path)


def err_buf():
    return C.create_string_buffer(1024)


def _robust(sc, **bounds):
    """``sc`` with its controller in robust mode (bounds changed as given)."""
    s = sc.setup
    return replace(sc, setup=replace(s, safeguard_mode="robust",
                                     robust=replace(s.robust, **bounds)))


# ---------------------------------------------------------------- prediction rows (R3)
def test_prediction_rows_match_library(lib):
    """X, g, e of every model of the box at grid and off-grid speeds, against the library
    (scipy's expm of the 7 x 7 ZOH matrix, NumPy products). Both exponentials are backward
    stable at the unit roundoff (test_native_controller_core measures them within 2e-14 of
    each other); H = 12 powers of A add at most ~12 eps each: 1e-12 relative is ample."""
    veh = VehicleParams()
    H = 12
    worst = 0.0
    for model in RobustBounds().models(veh):
        for vx in (2.0, 13.75, 20.0, 45.5):
            X, g, e = _prediction_rows(model, vx, 0.04, H)
            Xc, gc, ec = np.zeros((2 * H, 4 + H)), np.zeros(2 * H), np.zeros(2 * H)
            assert lib.lk_robust_prediction_rows(C.byref(nb.vehicle_c(model)), vx, 0.04, H,
                                                 nb.ptr(Xc), nb.ptr(gc), nb.ptr(ec)) == 0
            for a, b in ((Xc, X), (gc, g), (ec, e)):
                worst = max(worst, core_tests.rel(a, b))
    assert worst < 1e-12, worst


# ---------------------------------------------------------------- one supervision, (R2)-(R5)
class RobustStepC(C.Structure):
    _fields_ = [("n_x", C.c_int), ("x", (C.c_double * 4) * 68), ("n_c", C.c_int),
                ("c", C.c_double * 128)]


class RobustResultC(C.Structure):
    _fields_ = [("delta", C.c_double), ("h", C.c_double), ("lower", C.c_double),
                ("upper", C.c_double), ("feasible", C.c_int), ("active", C.c_int),
                ("violation", C.c_double)]


def test_supervise_matches_library_on_random_states(lib):
    """RobustBarrier.supervise against lk_robust_supervise on 400 random situations (states
    and hypotheses near and outside the ellipse, previous commands near the angle limit,
    short and long curvature windows, off-grid speeds): every field of RobustResult. Half
    of them are infeasible, so the least-violating search (R5) and its tie rule are
    compared as often as the interval (R4)."""
    from lanekeep.control.robust_safeguard import RobustBarrier

    assert lib.lk_robust_struct_size(3) == C.sizeof(RobustStepC)
    assert lib.lk_robust_struct_size(4) == C.sizeof(RobustResultC)
    lib.lk_robust_supervise.restype = C.c_int
    lib.lk_robust_supervise.argtypes = [C.c_void_p, C.POINTER(RobustStepC)] + \
        [C.c_double] * 9 + [C.POINTER(RobustResultC)]
    veh, dt, bounds = VehicleParams(), 0.04, RobustBounds(heading_error=0.01)
    ref = RobustBarrier(veh, dt, bounds)
    ref.prepare(15.0, 25.0)
    rows = C.create_string_buffer(lib.lk_robust_struct_size(0))
    e = err_buf()
    assert lib.lk_robust_prepare(rows, C.byref(nb.vehicle_c(veh)), dt,
                                 C.byref(nb.robust_c(bounds)), 15.0, 25.0, e, len(e)) == 0, \
        e.value
    rng = np.random.default_rng(2026)
    n_infeasible = worst = 0
    for _ in range(400):
        n = int(rng.integers(1, 8))
        x0 = rng.normal(size=4) * (0.1, 0.15, 0.01, 0.03)
        xs = x0 + rng.normal(size=(n, 4)) * (0.02, 0.02, 0.003, 0.0) * (np.arange(n) > 0)[:, None]
        c = rng.normal(size=int(rng.integers(1, 20))) * 0.005
        vx = float(rng.uniform(15.0, 25.0))
        d_star, d_prev = rng.normal(size=2) * (0.1, 0.02)
        args = (float(d_star), vx, float(d_prev), 0.5, 0.5,
                float(rng.choice([0.3, 0.1])), math.radians(15.0), 4.0,
                float(rng.choice([0.0, 0.1])))
        a = ref.supervise(args[0], xs, vx, c, *args[2:])
        ws = RobustStepC()
        ws.n_x, ws.n_c = n, c.size
        for i in range(n):
            ws.x[i][:] = xs[i].tolist()
        ws.c[:c.size] = c.tolist()
        b = RobustResultC()
        assert lib.lk_robust_supervise(rows, C.byref(ws), *args, C.byref(b)) == 0
        assert (a.feasible, a.active) == (bool(b.feasible), bool(b.active)), (a, b.delta)
        for u, v in ((a.delta, b.delta), (a.h, b.h), (a.lower, b.lower), (a.upper, b.upper)):
            assert (math.isnan(u) and math.isnan(v)) or abs(u - v) <= ATOL, (a, u, v)
            worst = max(worst, 0.0 if math.isnan(u) else abs(u - v))
        assert abs(a.violation - b.violation) <= ATOL * max(1.0, a.violation)
        n_infeasible += not a.feasible
    print(f"\n{n_infeasible} of 400 infeasible, worst |difference| {worst:.3g}")
    assert 100 < n_infeasible < 300, n_infeasible
    assert worst < 1e-12, worst


# ---------------------------------------------------------------- the step, closed loop
def test_paper_road_noisy_every_degraded_mode(lib):
    """Paper's road, camera noise, dropout and outages, every degraded mode and rejected
    input of the core tests' perturbation list (vx above v_max: rows computed outside the
    table), PD + robust: every output and message equal."""
    sc = replace(paper_scenario(20.0), camera=core_tests.NOISY, ey0=0.2, ephi0=0.02,
                 setup=Setup(**PAPER_SPEEDS))
    sc = _robust(sc).with_tuning(preview_enabled=False, barrier_enabled=True)
    statuses, n_active, _, kinds = core_tests.record_and_compare(lib, sc, 250,
                                                                 name="robust pd paper")
    assert {0, 1, 2, 3, 4} <= statuses
    assert n_active > 50                          # the safeguard worked hard


def test_open_road_latency_mismatch_force(lib):
    """Open road (model 1), 120 ms camera latency of which 40 ms known, plant stiffness
    -25 %, mass +15 %, a 1.2 kN side force, noise: the latency hypotheses (R6), the heading
    shifts and the camera-polynomial curvature all in play; preview + robust and PD +
    robust with a tight ellipse (the least-violating branch (R5) and its message)."""
    cam = CameraParams(outages=SCENARIOS["open_road"].outages, noise_ey=0.02, noise_ephi=0.002,
                       noise_c=5e-5, dropout=0.1, latency=0.12, seed=5)
    sc = _robust(core_tests.mismatched_open_road(cam, Setup(sensor_latency=0.04, **OPEN_SPEEDS)),
                 heading_error=0.004)
    _, (_, n_active, _, kinds) = core_tests.preview_and_tight_pd(lib, sc, 250, "robust open road")
    assert n_active > 0 and "robust safeguard" in kinds, kinds      # (R5) was reached


@pytest.mark.slow
def test_test_track_retunes_and_long_outages(lib):
    """Test track (model 1, R = 25-40 m turns, outages), the full speed range and a speed
    table (rows interpolated anew every step), latency uncompensated, lost_timeout short
    (the lane lost beyond it: observed, not supervised), retunes of the barrier's tunables
    and of the law: every output and message equal."""
    spec = SCENARIOS["test_track"]
    cam = CameraParams(outages=spec.outages, noise_ey=0.01, noise_ephi=0.001, dropout=0.05,
                       latency=0.16, seed=9)
    sc = spec.library_scenario(stop_time=40.0, camera=cam, lateral_force=-900.0,
                               setup=Setup(lost_timeout=0.2))
    sc = _robust(sc, latency=0.24, heading_error=0.002)
    retunes = {150: dict(e_ym=0.15, gamma=2.0), 300: dict(barrier_enabled=False),
               350: dict(barrier_enabled=True, epsilon=0.05),
               500: dict(preview_enabled=False, N=20), 650: dict(preview_source=0)}
    statuses, n_active, _, kinds = core_tests.record_and_compare(
        lib, sc, 1000, perturb=lambda k, m: m, retunes=retunes, name="robust test track")
    assert n_active > 0 and {0, 1, 2} <= statuses
    assert "lane lost beyond" in kinds and "robust safeguard" in kinds, kinds


def test_state_carries_the_history(lib):
    """get/set state: the C state holds the rate history of (R6) as the library's
    get_state does; a restore continues bit for bit, and both continue alike."""
    sc = _robust(replace(paper_scenario(8.0), camera=core_tests.NOISY,
                         setup=Setup(**PAPER_SPEEDS)))
    sc = sc.with_tuning(preview_enabled=False)
    plant, camera = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    ctrl = LaneKeepingController(sc.setup, sc.tuning)
    core = nb.Core(lib, sc.setup, sc.tuning)
    meas = []
    for k in range(130):
        m = core_tests._measure(plant, camera)
        meas.append(m)
        a = ctrl.step(m)
        if k < 100:
            core.step(m)
        plant.step(a.delta)
    py = LaneKeepingController(sc.setup, sc.tuning)
    for m in meas[:100]:
        py.step(m)
    st, ps = core.get_state(), py.get_state()
    n_lat = round(sc.setup.robust.latency / sc.setup.dt)
    assert st.n_hist == len(ps["safeguard"]["history"]) == n_lat
    np.testing.assert_allclose([list(st.hist[i]) for i in range(n_lat)],
                               ps["safeguard"]["history"], atol=ATOL, rtol=0)
    first = [core.step(m) for m in meas[100:]]
    assert core.set_state(st) == 0
    again = [core.step(m) for m in meas[100:]]
    assert first == again                                    # bit for bit
    fresh = LaneKeepingController(sc.setup, sc.tuning)       # library: restore, then go on
    fresh.set_state(ps)
    for m, c in zip(meas[100:], first):
        a = fresh.step(m)
        assert abs(a.delta - c.delta) <= ATOL and a.barrier_active == c.barrier_active
    bad = nb.State.from_buffer_copy(st)
    bad.n_hist = n_lat + 1                                   # more than the safeguard holds
    before = bytes(core.buf)
    assert core.set_state(bad) == -5 and bytes(core.buf) == before


# ---------------------------------------------------------------- refusals
def _c_setup_message(lib, setup_c) -> str:
    e = err_buf()
    assert lib.lk_setup_check(C.byref(setup_c), e, len(e)) != 0
    return e.value.decode()


@pytest.mark.parametrize("bounds", [dict(stiffness=(1.2, 1.3)), dict(mass=(0.8, 25.0)),
                                    dict(lateral_force=-1.0), dict(horizon=0.0),
                                    dict(latency=1.5), dict(heading_error=0.6),
                                    dict(grid=2)])
def test_bounds_refused_with_the_library_message(lib, bounds):
    with pytest.raises(ParameterError) as exc:
        RobustBounds(**bounds)
    sc = nb.setup_c(ROBUST)
    for name, value in bounds.items():                       # bypass the library's checks
        if isinstance(value, tuple):
            getattr(sc.robust, name)[:] = value
        else:
            setattr(sc.robust, name, value)
    assert _c_setup_message(lib, sc) == str(exc.value)


def test_mode_and_build_caps_refused(lib):
    with pytest.raises(ParameterError) as exc:
        Setup(safeguard_mode=3)
    sc = nb.setup_c(ROBUST)
    sc.safeguard_mode = 3
    assert _c_setup_message(lib, sc) == str(exc.value)
    with pytest.raises(ParameterError):
        Setup(safeguard_mode="qp")
    # the native build's caps (lk_robust.h): the library accepts them; the pythonfmu slave
    # refuses the same setups with the same message (fmi.controller_slave.robust_caps_check)
    from lanekeep.fmi.controller_slave import robust_caps_check
    cases = [(dict(horizon=5.0), {}, "LK_ROBUST_ROWS_MAX"),
             (dict(horizon=5.0), dict(dt=0.02), "LK_ROBUST_H_MAX"),
             (dict(latency=1.0), dict(dt=0.01), "LK_ROBUST_LAT_MAX")]
    for bounds, setup, cap in cases:
        s = replace(ROBUST, robust=RobustBounds(**bounds), **setup)
        message = _c_setup_message(lib, nb.setup_c(s))
        assert cap in message
        with pytest.raises(ParameterError) as exc:
            robust_caps_check(s)
        assert str(exc.value) == message
        e = err_buf()                                         # paper mode: no rows, no cap
        assert lib.lk_setup_check(C.byref(nb.setup_c(replace(s, safeguard_mode="paper"))), e,
                                  len(e)) == 0
    robust_caps_check(ROBUST)                                # the defaults fit


def test_robust_step_needs_its_rows(lib):
    """lk_controller_step (no rows) refuses a robust instance instead of guessing."""
    core = nb.Core(lib, ROBUST, PAPER_TUNING)
    inp, out = nb.Inputs(), nb.Outputs()
    inp.has_left = inp.has_right = 0
    inp.c_preview, inp.n_preview, inp.vx = None, -1, 20.0
    none = nb.LOG_FN(lambda env, level, msg: None)
    assert lib.lk_controller_step(core.buf, C.byref(inp), C.byref(out), none, None) == -1


# ---------------------------------------------------------------- both FMU flavors
FLAVOR_CASES = {
    "paper_pd": ("paper", dict(preview_enabled=False), {}, {}),
    "open_road_preview_latency": ("open_road", {}, dict(sensor_latency=0.04),
                                  dict(noise_ey=0.02, noise_ephi=0.002, noise_c=5e-5,
                                       dropout=0.1, latency=0.12, seed=3,
                                       lateral_force=800.0)),
}


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["native", "python"])
@pytest.mark.parametrize("case", list(FLAVOR_CASES))
def test_both_flavors_robust_equal_library(flavor_fmus, flavor, case):
    """safeguard_mode = 1 through the orchestrator (CoSimulation) equals the library's
    closed loop with Setup(safeguard_mode="robust") (1e-9 absolute, every output)."""
    from lanekeep.sim.loop import simulate
    from lanekeep.study import cases

    name, tuning, setup, plant = FLAVOR_CASES[case]
    spec = SCENARIOS[name]
    stop = min(16.0, spec.duration())
    base = cases.CONTROLLER_CASES["preview_barrier"]
    tun = replace(base, **tuning)
    ctrl_params = {**cases.CONTROLLER_SETS["preview_barrier"], **setup, "safeguard_mode": 1,
                   "preview_enabled": tun.preview_enabled}
    fmu, sc = pair_and_library_scenario(flavor_fmus[flavor], spec, stop, ctrl_params, plant)
    sc = replace(sc, setup=replace(sc.setup, safeguard_mode="robust", **setup))
    sc = sc.with_tuning(**{f: getattr(tun, f) for f in (
        "q", "R", "N", "e_ym", "e_phim", "gamma", "epsilon", "preview_enabled",
        "barrier_enabled", "preview_source")})
    lib = simulate(sc)[fmu.columns].copy()
    lib["delta_bar"] = lib["delta_bar"].clip(-10.0, 10.0)   # the FMUs report within +-10
    assert len(fmu) == len(lib)
    diffs = {c: float(np.abs(fmu[c].to_numpy(float) - lib[c].to_numpy(float)).max())
             for c in fmu.columns}
    worst = max(diffs, key=diffs.get)
    assert diffs[worst] <= ATOL, (worst, diffs[worst])
    assert fmu["barrier_active"].any()                      # the robust safeguard acted


def _unpacked(flavor_fmus, flavor, tmp_path_factory):
    from native_fmu_helpers import Unpacked
    return Unpacked(flavor_fmus[flavor]["controller"], tmp_path_factory.mktemp(f"rb_{flavor}"))


REFUSALS = [("safeguard_mode", 3), ("robust_horizon", 6.0), ("robust_latency", -0.1),
            ("robust_lateral_force", math.inf), ("robust_stiffness_min", 1.5),
            ("robust_mass_max", 0.5), ("robust_heading_error", 0.7)]


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["native", "python"])
def test_new_parameters_refused_with_a_logged_reason(flavor_fmus, flavor, tmp_path_factory):
    """Each out-of-range value: fmi2Discard, the reason logged (loggingOn false), the value
    kept; then the instance initialises in robust mode and steps."""
    from native_fmu_helpers import DISCARD, OK, Instance
    u = _unpacked(flavor_fmus, flavor, tmp_path_factory)
    f = Instance(u, "robust", logging_on=False)
    try:
        f.slave.setupExperiment(startTime=0.0)
        f.slave.enterInitializationMode()
        for name, value in REFUSALS:
            before = f.get(name)
            f.clear()
            assert f.set(name, value) == DISCARD, (name, f.log)
            assert any(re.search(rf"{name} = \S+ refused", m) for m in f.messages()), f.log
            assert f.get(name) == before
        assert f.set("safeguard_mode", 1) == OK
        f.slave.exitInitializationMode()
        assert f.step(0.0, 0.04) == OK
        assert math.isfinite(f.get("delta"))
    finally:
        f.free()


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["native", "python"])
def test_both_flavors_refuse_rows_beyond_the_cap(flavor_fmus, tmp_path_factory, flavor):
    """robust_horizon = 5 s (in range) needs more rows than LK_ROBUST_ROWS_MAX: both
    flavors refuse the initialisation (fmi2Error) with the reason logged (the pythonfmu
    one, which has no fixed memory, applies the native flavor's caps)."""
    from fmpy.fmi1 import FMICallException
    from native_fmu_helpers import Instance
    u = _unpacked(flavor_fmus, flavor, tmp_path_factory)
    f = Instance(u, "cap", logging_on=False)
    try:
        f.slave.setupExperiment(startTime=0.0)
        f.slave.enterInitializationMode()
        f.set("safeguard_mode", 1)
        f.set("robust_horizon", 5.0)
        with pytest.raises(FMICallException):
            f.slave.exitInitializationMode()
        assert any("LK_ROBUST_ROWS_MAX" in m for m in f.messages()), f.log
    finally:
        f.free()


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["native", "python"])
def test_fmpy_validate_is_clean(flavor_fmus, flavor):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(flavor_fmus[flavor]["controller"])) == []


# ---------------------------------------------------------------- library: one source of truth
def test_setup_mode_is_the_one_choice():
    """Setup.safeguard_mode is the one way to choose the safeguard: the controller built
    from the setup alone, the baselines' factory and the tracking controller run the same
    robust pipeline (the same commands)."""
    from lanekeep.control.baselines import make_controller
    from lanekeep.control.tracking import TrackingController
    from lanekeep.sim.loop import simulate

    sc = replace(paper_scenario(4.0), camera=core_tests.NOISY, ey0=0.25, ephi0=0.02,
                 setup=Setup(**PAPER_SPEEDS))
    sc = sc.with_tuning(preview_enabled=False)
    a = simulate(_robust(sc))
    c = simulate(replace(sc, controller=lambda s, t: make_controller("pd", "robust", s, t)))
    assert a.equals(c)
    assert a["barrier_active"].any()
    t = TrackingController(ROBUST)
    assert t.safeguard_mode == "robust" and t.tuning.tracking
    assert LaneKeepingController(ROBUST).safeguard_mode == "robust"
    assert LaneKeepingController(Setup()).safeguard_mode == "paper"
    assert Setup(safeguard_mode=1) == Setup(safeguard_mode="robust") == ROBUST


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["native", "python"])
def test_fmu_state_restores_the_history(flavor_fmus, flavor, tmp_path_factory):
    """An FMU state in robust mode (its history included) restores exactly, and the two
    flavors agree on the continuation."""
    from native_fmu_helpers import OK, Instance
    from test_fmu_contract import drive
    u = _unpacked(flavor_fmus, flavor, tmp_path_factory)
    f = Instance(u, "state", logging_on=False)
    try:
        f.init({"safeguard_mode": 1, "preview_enabled": False})
        t = 0.0

        def run(n, t):
            out = []
            for k in range(n):
                for name, v in drive(ey=0.25 * math.sin(0.3 * k), c=0.004).items():
                    assert f.set(name, v) == OK
                assert f.step(t, 0.04) == OK
                t += 0.04
                out.append((f.get("delta"), f.get("barrier_active")))
            return out, t

        _, t = run(40, t)
        s = f.slave.getFMUstate()
        first, _ = run(30, t)
        f.slave.setFMUstate(s)
        again, _ = run(30, t)
        assert first == again and any(a for _, a in first)
        _STATE_RUNS[flavor] = first
        if len(_STATE_RUNS) == 2:
            (d1, a1), (d2, a2) = zip(*_STATE_RUNS["native"]), zip(*_STATE_RUNS["python"])
            assert a1 == a2 and max(abs(x - y) for x, y in zip(d1, d2)) <= ATOL
    finally:
        f.free()


_STATE_RUNS: dict = {}
