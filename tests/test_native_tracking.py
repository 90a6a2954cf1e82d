"""The tracking design option (issue 13, item 2) in the native core and in both FMU flavors.

The C gains (fmu_src/LaneKeepingController/native/lk_tracking.c, through the ctypes harness
tests/native_core_build.py) are checked against the library's closed form
(lanekeep.control.tracking_design.design_tracking) and against the independent reference,
the augmented DARE of (T3) solved by scipy; the C controller step with ``tracking`` on against
the library's step; both FMU flavors with ``tracking = true`` against the library's trace.
Every expectation comes from the library or scipy, never from the C code.
"""

from __future__ import annotations

import ctypes as C
from dataclasses import replace

import native_core_build as nb
import numpy as np
import pytest
from test_native_controller_core import record_and_compare

from lanekeep.control.controller import LaneKeepingController, Measurement, Setup, Tuning
from lanekeep.control.lane import MarkerObservation
from lanekeep.control.tracking_design import (
    TrackingGainTable,
    design_tracking,
    design_tracking_augmented,
    steady_arc,
)
from lanekeep.control.vehicle import VehicleParams
from lanekeep.study import cases
from lanekeep.study.paper import PAPER_TUNING
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.system.cosim import CoSimulation, simulate_system

DT = 0.04
TRACK_TUNING = replace(PAPER_TUNING, barrier_enabled=False, tracking=True)


@pytest.fixture(scope="module")
def lib(lk_core_path):
    lib = nb.load(lk_core_path)
    err = (C.c_char_p, C.c_size_t)
    lib.lk_steady_arc.restype = C.c_int
    lib.lk_steady_arc.argtypes = [C.POINTER(nb.Vehicle), C.c_double, nb.PD, nb.PD, *err]
    lib.lk_design_tracking.restype = C.c_int
    lib.lk_design_tracking.argtypes = [C.POINTER(nb.Vehicle), C.c_double, nb.PD, C.c_double,
                                       C.c_int, C.c_double, C.POINTER(nb.Gains), *err]
    lib.lk_table_design_with.restype = C.c_int
    lib.lk_table_design_with.argtypes = [C.POINTER(nb.GainTableC), C.c_void_p,
                                         C.POINTER(nb.Vehicle), nb.PD, C.c_double, C.c_int,
                                         C.c_double, nb.PD, C.c_int, *err]
    return lib


def err_buf():
    return C.create_string_buffer(1024)


def rel(a, b) -> float:
    """Norm-wise relative difference max|a - b| / max|b| (0 when both are 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = float(np.max(np.abs(a - b)))
    return 0.0 if d == 0.0 else d / float(np.max(np.abs(b)))


def c_tracking(lib, vehicle: VehicleParams, vx, q, R, N) -> nb.Gains:
    g = nb.Gains()
    q = np.ascontiguousarray(q, dtype=float)
    e = err_buf()
    rc = lib.lk_design_tracking(C.byref(nb.vehicle_c(vehicle)), vx, nb.ptr(q), R, N, DT,
                                C.byref(g), e, len(e))
    assert rc == 0, e.value.decode()
    return g


def random_design(rng):
    """Speed 2-45 m/s, diagonal Q and R log-uniform over 1e-2..1e6, N 0..100."""
    return (float(rng.uniform(2.0, 45.0)), 10.0 ** rng.uniform(-2, 6, 4),
            float(10.0 ** rng.uniform(-2, 6)), int(rng.integers(0, 101)))


# ------------------------------------------------------------------ design

def test_steady_arc_in_c(lib):
    """(T1) in C against the textbook form (T2): b = L + K_us vx^2 and the sideslip
    heading; a 2 x 2 solve against a two-term formula agrees to round-off (1e-12)."""
    v = VehicleParams()
    L = v.lf + v.lr
    K_us = v.m / (2 * L) * (v.lr / v.Caf - v.lf / v.Car)
    for vx in (2.0, 7.5, 20.0, 44.0):
        b, s = np.zeros(1), np.zeros(4)
        assert lib.lk_steady_arc(C.byref(nb.vehicle_c(v)), vx, nb.ptr(b), nb.ptr(s),
                                 err_buf(), 1024) == 0
        assert b[0] == pytest.approx(L + K_us * vx ** 2, rel=1e-12)
        phi = -v.lr + v.lf * v.m * vx ** 2 / (2 * v.Car * L)
        np.testing.assert_allclose(s, [0.0, 0.0, phi, 0.0], rtol=1e-12, atol=1e-15)
    b, s = np.zeros(1), np.zeros(4)
    e = err_buf()
    assert lib.lk_steady_arc(C.byref(nb.vehicle_c(v)), 0.0, nb.ptr(b), nb.ptr(s), e, 1024) == -3
    assert b"vx" in e.value


def test_tracking_gains_equal_library(lib):
    """100 random (vx, Q, R, N): every gain of the C design equal to design_tracking's to
    1e-12 relative (norm-wise over j for K_f, whose tail decays and crosses zero). K_cd goes
    once through (I - zeta)^-1 and the cancellation of (I - zeta^N): its rounding is
    eps cond(I - zeta) (kappa) in both, hence the kappa allowance as for the paper's K_cd
    in test_native_controller_core."""
    rng = np.random.default_rng(1301)
    v = VehicleParams()
    worst: dict[str, float] = {}
    plain = 0
    for _ in range(100):
        vx, q, R, N = random_design(rng)
        g = c_tracking(lib, v, vx, q, R, N)
        ref = design_tracking(v, vx, np.diag(q), R, N, DT)
        kappa = np.linalg.cond(np.eye(4) - ref.zeta, 1)
        d = {"Kb": rel(g.Kb, ref.Kb), "Kf": rel(np.array(g.Kf[:N + 1]), ref.Kf),
             "Kc": rel(g.Kc, ref.Kc), "Kc_inf": rel(g.Kc_inf, ref.Kc_inf),
             "Kcd": rel(g.Kcd, ref.Kcd) if N else abs(g.Kcd - ref.Kcd),
             "Kcd_inf": rel(g.Kcd_inf, ref.Kcd_inf)}
        for k, x in d.items():
            worst[k] = max(worst.get(k, 0.0), x)
        assert d["Kb"] <= 1e-12 and d["Kf"] <= 1e-12 and d["Kc"] <= 1e-12, (vx, q, R, N, d)
        assert d["Kc_inf"] <= 1e-12, (vx, q, R, N, d)
        assert d["Kcd"] <= max(1e-12, 1e-14 * kappa), (vx, q, R, N, d, kappa)
        assert d["Kcd_inf"] <= max(1e-12, 1e-14 * kappa), (vx, q, R, N, d, kappa)
        assert np.all(np.array(g.Kf[N + 1:]) == 0.0)
        plain += all(x <= 1e-12 for x in d.values())
    print(f"\ntracking gains, worst relative C vs library: {worst}; {plain}/100 designs "
          "within 1e-12 on every gain")


@pytest.mark.parametrize("vx,q,R,N", [(5.0, (1.0, 0.0, 1.0, 0.0), 1000.0, 1),
                                      (12.0, (1.0, 0.0, 1.0, 0.0), 1000.0, 50),
                                      (30.0, (5.0, 0.1, 2.0, 0.05), 50.0, 20),
                                      (40.0, (0.3, 0.0, 8.0, 0.0), 2e4, 100)])
def test_tracking_gains_equal_augmented_dare(lib, vx, q, R, N):
    """C gains and the library's against the (N+4)-state augmented DARE of (T3), solved
    directly by scipy (design_tracking_augmented), its gains on the increments telescoped
    here to gains on the samples (delta = u + b c_0, x~ = x - s c_0). scipy's QZ solve of the
    augmented equation leaves ~1e-10 relative, so 1e-9 as tests/test_tracking.py."""
    v = VehicleParams()
    Kb, Kt = design_tracking_augmented(v, vx, np.diag(q), R, N, DT)
    b, s = steady_arc(v, vx)
    Kf = np.zeros(N + 1)
    Kf[0] = Kb @ s + b
    for j in range(N):                 # sum_j Kt_j (c_{j+1} - c_j)
        Kf[j + 1] += Kt[j]
        Kf[j] -= Kt[j]
    g = c_tracking(lib, v, vx, q, R, N)
    lib_g = design_tracking(v, vx, np.diag(q), R, N, DT)
    for got in (np.array(g.Kb), lib_g.Kb):
        assert rel(got, Kb) <= 1e-9
    for got in (np.array(g.Kf[:N + 1]), lib_g.Kf):
        assert rel(got, Kf) <= 1e-9
    # K_c = sum_j K_f,j and K_cd = vx dt sum_j j K_f,j (Eq. 22) from the reference's samples
    assert g.Kc == pytest.approx(Kf.sum(), rel=1e-9)
    assert g.Kcd == pytest.approx(vx * DT * (np.arange(N + 1) @ Kf), rel=1e-9)


def test_tracking_gain_table_and_interpolation(lib):
    """lk_table_design_with(lk_design_tracking) over the default grid equals the library's
    TrackingGainTable at every speed (1e-12), and its interpolation at random speeds."""
    v, q, R, N = VehicleParams(), np.array([1.0, 0.0, 1.0, 0.0]), 1000.0, 50
    speeds = np.ascontiguousarray(np.linspace(2.0, 45.0, 87))
    t = nb.GainTableC()
    e = err_buf()
    fn = C.cast(lib.lk_design_tracking, C.c_void_p)
    assert lib.lk_table_design_with(C.byref(t), fn, C.byref(nb.vehicle_c(v)), nb.ptr(q), R, N,
                                    DT, nb.ptr(speeds), speeds.size, e, len(e)) == 0, e.value
    ref = TrackingGainTable(v, np.diag(q), R, N, DT, speeds)
    for i in range(speeds.size):
        assert rel(t.Kb[i], ref.Kb[i]) <= 1e-12
        assert rel(np.array(t.Kf[i][:N + 1]), ref.Kf[i]) <= 1e-12
        # the default tuning's I - zeta is well conditioned: K_cd within 1e-12 as well
        assert rel(t.Kc[i], ref.Kc[i]) <= 1e-12 and rel(t.Kcd[i], ref.Kcd[i]) <= 1e-12
    rng = np.random.default_rng(5)
    Kb, Kf, Kc, Kcd = np.zeros(4), np.zeros(N + 1), C.c_double(), C.c_double()
    lib.lk_table_at.argtypes = [C.POINTER(nb.GainTableC), C.c_double, nb.PD, nb.PD,
                                C.POINTER(C.c_double), C.POINTER(C.c_double), C.c_char_p,
                                C.c_size_t]
    for vx in rng.uniform(2.0, 45.0, 50):
        assert lib.lk_table_at(C.byref(t), vx, nb.ptr(Kb), nb.ptr(Kf), C.byref(Kc),
                               C.byref(Kcd), e, len(e)) == 0
        rb, rf, rc, rcd = ref.at(float(vx))
        assert rel(Kb, rb) <= 1e-12 and rel(Kf, rf) <= 1e-12
        assert rel(Kc.value, rc) <= 1e-12 and rel(Kcd.value, rcd) <= 1e-12


def test_tracking_in_tuning_checks_and_redesign(lib):
    """tracking is 0/1 (the library refuses a non-bool alike) and a change needs new gains."""
    a = nb.tuning_c(Tuning())
    b = nb.tuning_c(Tuning(tracking=True))
    assert lib.lk_tuning_needs_redesign(C.byref(a), C.byref(b)) == 1
    assert lib.lk_tuning_needs_redesign(C.byref(b), C.byref(b)) == 0
    assert lib.lk_tuning_check(C.byref(b), 100, err_buf(), 1024) == 0
    b.tracking = 2
    e = err_buf()
    assert lib.lk_tuning_check(C.byref(b), 100, e, 1024) == -3
    assert e.value == b"tracking must be 0 or 1"
    with pytest.raises(ValueError, match="tracking must be a bool"):
        Tuning(tracking=2).validate(100)


# ------------------------------------------------------------------ step

def _track(stop: float):
    return SCENARIOS["test_track"].library_scenario(stop_time=stop, tuning=TRACK_TUNING)


def test_step_with_tracking_equals_library(lib):
    """The C step with tracking on, fed the library's closed loop on the first 12 s of the
    test track (the R = 40 m turn, dynamic bicycle), every output to 1e-9 absolute, with the
    perturbations of test_native_controller_core (every degraded mode) and the option
    switched off and on again (a redesign each time)."""
    sc = _track(12.0)
    statuses, *_ = record_and_compare(lib, sc, 300, retunes={150: dict(tracking=False),
                                                             200: dict(tracking=True)},
                                      name="tracking, test track")
    assert {0, 1, 2, 3, 4} <= statuses


@pytest.mark.slow                       # the whole test track, ~1,750 library steps
def test_step_with_tracking_equals_library_whole_track(lib):
    sc = _track(SCENARIOS["test_track"].duration())
    record_and_compare(lib, sc, 1750, perturb=lambda k, m: m, name="tracking, whole track")


def test_c_controller_runs_the_tracking_table(lib):
    """A C controller initialised with tracking on runs the tracking gains: its feedforward
    on a constant curvature window equals the library's K_c c (K_b s + b, T5), not the
    paper's K_c."""
    c = 1 / 40
    m = Measurement(MarkerObservation(1.8, 0.0, c, 0.0, 1.0, 40.0),
                    MarkerObservation(-1.8, 0.0, c, 0.0, 1.0, 40.0), np.full(101, c), 15.0,
                    15.0 * c, 0.0)
    for tracking in (False, True):
        tun = replace(TRACK_TUNING, tracking=tracking)
        core = nb.Core(lib, Setup(), tun)
        lib_ctrl = LaneKeepingController(tuning=tun)
        a, b = core.step(m), lib_ctrl.step(m)
        assert abs(a.delta_feedforward - b.delta_feedforward) <= 1e-12
        Kb, Kf, Kc, Kcd = lib_ctrl.gain_table.at(15.0)
        assert b.delta_feedforward == pytest.approx(Kc * c, rel=1e-12)
    Kb, _, Kc_paper, _ = LaneKeepingController().gain_table.at(15.0)
    Kc_track = LaneKeepingController(tuning=Tuning(tracking=True)).gain_table.at(15.0)[2]
    b_ss, s = steady_arc(VehicleParams(), 15.0)
    # K_c = K_b s + b (T5), with the paper's K_b: the same feedback, a new feedforward
    assert Kc_track == pytest.approx(float(Kb @ s) + b_ss, rel=1e-12)
    assert abs(Kc_track - Kc_paper) > 0.05 * Kc_paper     # a different feedforward


# ------------------------------------------------------------------ both FMU flavors

def _worst(fmu, lib_df) -> tuple[float, str]:
    lib_df = lib_df.copy()
    lib_df["delta_bar"] = lib_df["delta_bar"].clip(-10.0, 10.0)   # the FMU reports within 10
    assert len(fmu) == len(lib_df)
    diffs = {c: float(np.abs(fmu[c].to_numpy(float) - lib_df[c].to_numpy(float)).max())
             for c in fmu.columns}
    name = max(diffs, key=diffs.get)
    return diffs[name], name


TRACK_SET = {**cases.CONTROLLER_SETS["preview"], "tracking": True}


@pytest.mark.parametrize("flavor", ["native", "python"])
def test_tracking_variable_in_model_description(flavor_fmus, flavor):
    from fmpy import read_model_description

    path = flavor_fmus[flavor]["controller"]       # it validates: test_flavor_engines
    md = read_model_description(str(path))
    v = next(x for x in md.modelVariables if x.name == "tracking")
    assert (v.type, v.causality, v.variability, v.start) == \
        ("Boolean", "parameter", "tunable", "false")
    assert "steady arc" in v.description


@pytest.mark.slow                       # two whole test-track co-simulations
@pytest.mark.parametrize("flavor", ["native", "python"])
def test_both_flavors_with_tracking_give_the_library_trace(flavor_fmus, flavor):
    """The whole test track (model 1, outages) with tracking = true: the FMU's trace equals
    the library's to 1e-9 absolute (issue 11's tolerance) on every recorded column; the
    preview peak |e_y| is below 0.4 m (issue 13; 1.2 m with the paper's design) and the
    steering rate inside delta_rate_max."""
    from lanekeep.sim.loop import simulate
    spec = SCENARIOS["test_track"]
    stop = spec.duration()
    pair = flavor_fmus[flavor]
    fmu = simulate_system(pair["controller"], pair["plant"], stop,
                          controller_parameters=TRACK_SET,
                          plant_parameters=cases.PLANT_SETS["test_track"])
    sc = _track(stop)
    lib_df = simulate(sc)
    worst, col = _worst(fmu, lib_df[fmu.columns])
    assert worst <= 1e-9, (col, worst)
    peak = float(fmu["true_e_y"].abs().max())
    rate = float(fmu["delta"].diff().abs().max()) / sc.setup.dt
    print(f"\n{flavor}: test track with tracking, peak |e_y| {peak:.4f} m, peak rate "
          f"{rate:.4f} rad/s, worst |FMU - library| {worst:.3g} ({col})")
    assert peak < 0.4
    assert rate <= sc.setup.delta_rate_max * (1 + 1e-9)


def test_tracking_switched_in_step_mode_both_flavors(flavor_fmus):
    """The tunable switched on at t = 4 s of the test track: both flavors redesign and give
    the same trace (1e-9), which leaves the one with the paper's design from there on."""
    runs = {}
    for flavor in ("native", "python"):
        pair = flavor_fmus[flavor]
        with CoSimulation(pair["controller"], pair["plant"],
                          controller_parameters=cases.CONTROLLER_SETS["preview"],
                          plant_parameters=cases.PLANT_SETS["test_track"]) as sim:
            rows = [sim.step() for _ in range(100)]
            sim.ctrl.set({"tracking": True})
            rows += [sim.step() for _ in range(150)]
            runs[flavor] = sim._frame(rows)
            assert not [m for st, m in sim.ctrl.messages if st >= 1]    # nothing refused
            assert sim.ctrl.get(["tracking"]) == [True]
    nat, py = runs["native"], runs["python"]
    np.testing.assert_allclose(nat.to_numpy(float), py.to_numpy(float), rtol=0, atol=1e-9)
    paper = simulate_system(flavor_fmus["native"]["controller"],
                            flavor_fmus["native"]["plant"], 249 * 0.04,
                            controller_parameters=cases.CONTROLLER_SETS["preview"],
                            plant_parameters=cases.PLANT_SETS["test_track"])
    d = np.abs(nat["delta"].to_numpy() - paper["delta"].to_numpy())
    assert d[:100].max() == 0.0 and d[100:].max() > 1e-4
