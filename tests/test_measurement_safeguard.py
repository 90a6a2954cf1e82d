"""The measurement-robust safeguard (lanekeep.control.measurement_safeguard, M0-M5): its
closed forms against brute force, its behaviour (silent on good markers, the robust mode
when the box is empty), and the C core (lk_measurement.c) equal to the library.

Expectations are derived independently of the code under test: the margin's radius (M2)
against the largest norm over a dense grid of the error box, the box's h extremes
against a grid, (M3)'s soundness by checking (R1) on sampled true states, and the C core
against the library's closed loop (tests/native_core_build.py, 1e-9 per output).
"""

from __future__ import annotations

import math
from dataclasses import replace

import native_core_build as nb
import numpy as np
import pytest
import test_native_controller_core as core_tests
from test_flavor_equality import _worst, pair_and_library_scenario

from lanekeep.control.controller import LaneKeepingController, Setup
from lanekeep.control.measurement_safeguard import (
    MeasurementBounds,
    MeasurementSafeguard,
    box_radius,
    box_rows,
    h_extremes,
    kappa_box,
    supervise_measurement,
)
from lanekeep.control.modes import SafeguardMode
from lanekeep.control.robust_safeguard import RobustBarrier, RobustBounds, admissible, interval
from lanekeep.control.vehicle import VehicleParams
from lanekeep.errors import ParameterError
from lanekeep.study.paper import PAPER_TUNING, paper_scenario
from lanekeep.study.scenarios import SCENARIOS
from lanekeep.world.camera import Camera, CameraParams

PAPER_SPEEDS = dict(v_min=16.0, v_max=24.0)
OPEN_SPEEDS = dict(v_min=7.0, v_max=15.0)


@pytest.fixture(scope="module")
def lib(lk_core_path):
    return nb.load(lk_core_path)


@pytest.fixture(scope="module")
def barrier():
    b = RobustBarrier(VehicleParams(), 0.04, RobustBounds())
    b.prepare(16.0, 24.0)
    return b


# ---------------------------------------------------------------- closed forms
def test_box_radius_is_the_brute_force_maximum():
    """(M2): rho = max over the box of ||P e||_W, the box (s1 sig_y, s2 vx sig_phi,
    s2 sig_phi, 0); checked on a 201 x 201 grid (a convex function: the grid's maximum is
    at its corners, so equal to the closed form to rounding)."""
    rng = np.random.default_rng(3)
    s = np.linspace(-1.0, 1.0, 201)
    S1, S2 = np.meshgrid(s, s)
    for _ in range(50):
        py, pp = rng.normal(size=(1, 4)), rng.normal(size=(1, 4))
        vx, sy, sp = rng.uniform(2, 40), rng.uniform(0, 0.3), rng.uniform(0, 0.03)
        wy, wp = 1 / 0.3 ** 2, 1 / 0.26 ** 2
        e = np.stack([S1 * sy, S2 * vx * sp, S2 * sp, 0 * S1], axis=-1)
        zy, zp = e @ py[0], e @ pp[0]
        brute = np.sqrt(wy * zy ** 2 + wp * zp ** 2).max()
        assert box_radius(py, pp, vx, sy, sp, wy, wp)[0] == pytest.approx(brute, rel=1e-12)


def test_h_extremes_are_the_grid_extremes():
    rng = np.random.default_rng(4)
    for _ in range(50):
        x = rng.normal(size=(1, 4)) * [0.3, 1, 0.2, 1]
        sy, sp = rng.uniform(0, 0.4), rng.uniform(0, 0.3)
        wy, wp = 1 / 0.3 ** 2, 1 / 0.26 ** 2
        ey = x[0, 0] + np.linspace(-sy, sy, 2001)
        ep = x[0, 2] + np.linspace(-sp, sp, 2001)
        h = 1 - wy * ey[:, None] ** 2 - wp * ep[None, :] ** 2
        hi, lo = h_extremes(x, sy, sp, wy, wp)
        assert hi[0] == pytest.approx(h.max(), abs=1e-6)      # the grid holds the centre
        assert lo[0] == pytest.approx(h.min(), rel=1e-12)


def test_certified_commands_keep_every_state_of_the_box(barrier):
    """(M3) is sufficient: a command inside the certified interval keeps (R1) on every
    sampled true state x + e of the box, for every row (model, force sign, step)."""
    rng = np.random.default_rng(5)
    checked = 0
    e_ym, e_phim, gamma, eps = 0.3, math.radians(15), 4.0, 0.0
    H, dt = barrier.H, barrier.dt
    lam = (1 - gamma * dt) ** np.arange(1, H + 1)
    for _ in range(200):
        x = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.3, 0.3),
                      rng.uniform(-0.03, 0.03), rng.uniform(-0.1, 0.1)])
        vx, c = rng.uniform(17, 23), np.full(H, rng.uniform(-0.01, 0.01))
        sy, sp = rng.uniform(0, 0.05), rng.uniform(0, 0.005)
        b = box_rows(barrier, x, vx, c, e_ym, e_phim, gamma, eps, sy, sp)
        ok, lower, upper = interval(b.alpha, b.beta, kappa_box(b, 1.0), -0.5, 0.5)
        if not ok:
            continue
        checked += 1
        X, g, f = barrier.rows(vx)
        for u in (lower, upper, 0.5 * (lower + upper)):
            for s1, s2 in rng.uniform(-1, 1, size=(20, 2)):
                xt = x + np.array([s1 * sy, s2 * vx * sp, s2 * sp, 0.0])
                z = X @ np.concatenate([xt, c]) + g * u + f
                ey, ep = z[0::2].reshape(-1, H), z[1::2].reshape(-1, H)
                h_next = 1 - ey ** 2 / e_ym ** 2 - ep ** 2 / e_phim ** 2
                h_now = 1 - xt[0] ** 2 / e_ym ** 2 - xt[2] ** 2 / e_phim ** 2
                assert (h_next - eps >= lam * (h_now - eps) - 1e-9).all()
    assert checked > 100, checked


def test_empty_box_is_the_robust_closed_form(barrier):
    """sigma = 0: the rows and the command are the robust safeguard's (R4), bit for bit;
    the share of the box (M4) shrinks the interval monotonically."""
    rng = np.random.default_rng(6)
    for _ in range(100):
        x = rng.normal(size=(3, 4)) * [0.2, 0.5, 0.05, 0.2]
        vx, c = rng.uniform(17, 23), rng.uniform(-0.01, 0.01, size=barrier.H)
        args = (0.3, math.radians(15), 4.0, 0.0)
        a, b_, k, h = barrier.quadratics(x, vx, c, *args)
        rows = box_rows(barrier, x, vx, c, *args, 0.0, 0.0)
        assert (rows.kappa0 == k).all() and (rows.alpha == a).all()
        d_star, d_prev = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        r = barrier.supervise(d_star, x, vx, c, d_prev, 0.5, 0.5, *args)
        m = supervise_measurement(barrier, d_star, x, vx, c, d_prev, 0.5, 0.5, *args, 0.0, 0.0)
        assert (m.delta, m.feasible, m.active) == (r.delta, r.feasible, r.active)
        box = box_rows(barrier, x, vx, c, *args, 0.05, 0.005)
        widths = []
        for s in (0.0, 0.25, 0.5, 1.0):
            ok, lo, up = interval(box.alpha, box.beta, kappa_box(box, s), -0.5, 0.5)
            widths.append(up - lo if ok else -1.0)
        assert widths == sorted(widths, reverse=True)


# ---------------------------------------------------------------- behaviour
def test_gate_passes_what_the_estimate_certifies(barrier):
    """(M6): where (R4) on the estimate (share 0 of the box) admits delta* and the box's
    farthest present point is inside the ellipse (h_far >= 0), the command is delta* exactly
    and not active, also where the whole box would cut it (tier 0); where h_far < 0 or
    (R4) on the estimate rejects delta*, the box's path: clipped into the whole box's
    interval (M3) when that is not empty, else a share of it (M4) or (R5)."""
    rng = np.random.default_rng(8)
    args = (0.3, math.radians(15), 4.0, 0.0)
    counts = {"gated": 0, "box certifies": 0, "box far point outside": 0, "m3": 0,
              "m4 or r5": 0}
    for _ in range(600):
        x = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3),
                      rng.uniform(-0.04, 0.04), rng.uniform(-0.1, 0.1)])
        vx, c = rng.uniform(17, 23), np.full(barrier.H, rng.uniform(-0.01, 0.01))
        sy, sp = rng.uniform(0.0, 0.12), rng.uniform(0.0, 0.008)
        d_star = rng.uniform(-0.05, 0.05)
        d_prev = d_star + rng.uniform(-0.015, 0.015)       # within the rate limit (0.02)
        lo, hi, d_lim = admissible(d_star, d_prev, 0.5, 0.5, barrier.dt)
        assert d_lim == d_star
        b = box_rows(barrier, x, vx, c, *args, sy, sp)
        ok0, l0, u0 = interval(b.alpha, b.beta, b.kappa0, lo, hi)
        ok1, l1, u1 = interval(b.alpha, b.beta, kappa_box(b, 1.0), lo, hi)
        m = supervise_measurement(barrier, d_star, x, vx, c, d_prev, 0.5, 0.5, *args, sy, sp)
        far = 1.0 - ((abs(x[0]) + sy) / args[0]) ** 2 - ((abs(x[2]) + sp) / args[1]) ** 2
        if ok1 and l1 <= d_star <= u1:
            counts["box certifies"] += 1
            assert (m.delta, m.active, m.tier) == (d_star, False, 1)
        elif ok0 and l0 <= d_star <= u0 and far >= 0.0:
            counts["gated"] += 1
            assert (m.delta, m.active, m.tier, m.scale) == (d_star, False, 0, 0.0)
        elif ok0 and l0 <= d_star <= u0:      # the box's far point is outside: no gate
            counts["box far point outside"] += 1
            if ok1:
                assert (m.delta, m.active, m.tier) == (min(max(d_star, l1), u1), True, 1)
            else:
                assert m.tier == 2 and 0.0 <= m.scale < 1.0
        elif ok1:
            counts["m3"] += 1
            assert (m.delta, m.active, m.tier) == (min(max(d_star, l1), u1), True, 1)
        else:
            counts["m4 or r5"] += 1
            assert m.active and m.tier in (2, 3) and m.delta != d_star
    assert min(counts.values()) >= 10, counts


def test_gate_says_so_and_the_c_core_agrees(lib):
    """The paper's road, latency not compensated, sample 468 of the 1,000-draw plan (the
    worst harmful draw before M6): every step of tier 0 passes delta* unchanged with the
    message "box margin not applied", and the C core equals the library on the same
    closed loop (every output and message)."""
    from lanekeep.study.inprocess_sweep import scenario_for
    from lanekeep.study.sweep import plan
    spec = next(s for s in plan("paper", 469, seed=2026) if s.sample == 468)
    sc = scenario_for(spec, "preview_measurement")
    plant, camera = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    ctrl, gated, prev, s = LaneKeepingController(sc.setup, sc.tuning), 0, 0.0, sc.setup
    for _ in range(250):
        cmd = ctrl.step(core_tests._measure(plant, camera))
        said = [m for m in cmd.messages if "box margin not applied" in m]
        assert len(said) == (ctrl.safeguard.last.tier == 0)
        if said:                        # delta* as (R2) limits it, unchanged by the box
            gated += 1
            d_lim = admissible(cmd.delta_star, prev, s.delta_max, s.delta_rate_max, s.dt)[2]
            assert not cmd.barrier_active and cmd.delta == d_lim, cmd
        plant.step(cmd.delta)
        prev = cmd.delta
    assert gated > 5, gated
    core_tests.record_and_compare(lib, sc, 250, perturb=lambda k, m: m, name="gate paper 468")


def test_gate_refused_where_the_box_reaches_out_and_the_c_core_agrees(lib, monkeypatch):
    """The open road, latency not compensated, preview, sample 60 (left outside the
    ellipse by the gate without its h_far condition): in its first 300 steps the estimate
    certifies delta* while the whole box does not and the box's far point is outside
    (h_far < 0) on steps 233-236, where the box's margin applies; the C core equals the
    library on this closed loop (every output and message)."""
    import lanekeep.control.measurement_safeguard as meas
    from lanekeep.study.inprocess_sweep import scenario_for
    from lanekeep.study.sweep import plan
    spec = next(s for s in plan("open_road", 61, seed=2026, compensate_latency=False)
                if s.sample == 60)
    sc = scenario_for(spec, "preview_measurement")
    far: list[float] = []
    monkeypatch.setattr(meas, "h_far", lambda b, f=meas.h_far: far.append(f(b)) or far[-1])
    plant, camera = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    ctrl, refused = LaneKeepingController(sc.setup, sc.tuning), 0
    for _ in range(300):
        n = len(far)
        cmd = ctrl.step(core_tests._measure(plant, camera))
        if len(far) > n and far[-1] < 0.0:          # gate refused: the box's path
            refused += 1
            assert ctrl.safeguard.last.tier in (1, 2)
            assert not any("box margin not applied" in m for m in cmd.messages)
        plant.step(cmd.delta)
    assert refused >= 3, refused
    monkeypatch.undo()
    core_tests.record_and_compare(lib, sc, 300, perturb=lambda k, m: m, name="gate open 60")


HARMFUL = (468, 713, 524, 726, 475)      # docs/measurement_safeguard.md, 1,000 draws


@pytest.mark.slow
def test_no_harm_on_the_papers_road_uncompensated():
    """The five draws of the paper's road (latency not compensated) on which preview +
    measurement was worse than preview alone by 3-33 cm of peak |e_y| before the gate
    (M6): none is worse by more than 1 cm now."""
    from lanekeep.study.inprocess_sweep import run
    from lanekeep.study.sweep import plan
    specs = {s.sample: s for s in reversed(plan("paper", 1000, seed=2026))}
    excess = {k: run(specs[k], "preview_measurement")["peak_e_y"]
              - run(specs[k], "preview")["peak_e_y"] for k in HARMFUL}
    assert max(excess.values()) <= 0.01, excess


#: Open road, latency not compensated, seed 2026: draws that the gate without its h_far
#: condition left outside the ellipse (2 cm tolerance), peak |e_y| 0.33-0.42 m.
OPEN_ROAD_OUTSIDE = (("preview_measurement", 60), ("preview_measurement", 139),
                     ("pd_measurement", 15))


@pytest.mark.slow
def test_gate_keeps_noisy_open_road_draws_inside():
    """(M6)'s h_far condition: on noise-dominated open-road draws the estimate certifies
    delta* while the box's far point is outside the ellipse; the box's margin then applies
    and the truth stays inside (2 cm tolerance, peak |e_y| <= 0.32 m)."""
    from lanekeep.study.inprocess_sweep import run
    from lanekeep.study.sweep import plan
    specs = {s.sample: s for s in reversed(plan("open_road", 1000, seed=2026,
                                                compensate_latency=False))}
    rows = {(c, k): run(specs[k], c) for c, k in OPEN_ROAD_OUTSIDE}
    bad = {key: r["peak_e_y"] for key, r in rows.items()
           if r["violated_2cm"] or r["peak_e_y"] > 0.32}
    assert not bad, bad


def test_mode_selected_by_the_setup_and_refusals():
    ctrl = LaneKeepingController(Setup(safeguard_mode="measurement", **PAPER_SPEEDS),
                                 PAPER_TUNING)
    assert isinstance(ctrl.safeguard, MeasurementSafeguard)
    assert ctrl.safeguard_mode == "measurement"
    assert Setup(safeguard_mode=2).safeguard_mode == SafeguardMode.MEASUREMENT
    with pytest.raises(ParameterError, match="window"):
        MeasurementBounds(window=0)
    with pytest.raises(ParameterError, match="steps of history"):
        LaneKeepingController(Setup(safeguard_mode="measurement", sensor_latency=1.0, dt=0.02,
                                    robust=RobustBounds(latency=1.0),
                                    measurement=MeasurementBounds(window=32), **PAPER_SPEEDS))


def test_silent_on_the_papers_road_where_robust_acts():
    """Good markers, nominal law inside the ellipse: the measurement mode does not act
    (the robust mode acts 5 steps at the curve entry for its 0.2 s latency hypotheses,
    which the heading history refutes here), and its commands are the law's."""
    base = paper_scenario()
    from lanekeep.sim.loop import simulate
    runs = {m: simulate(replace(base, setup=replace(base.setup, safeguard_mode=m)))
            for m in ("robust", "measurement")}
    assert runs["robust"]["barrier_active"].sum() > 0
    meas = runs["measurement"]
    assert meas["barrier_active"].sum() == 0
    assert (meas["delta"] == meas["delta_star"]).all() or meas["saturated"].any()


# ---------------------------------------------------------------- the C core
def _meas(sc, **bounds):
    s = sc.setup
    return replace(sc, setup=replace(s, safeguard_mode="measurement",
                                     measurement=replace(s.measurement, **bounds)))


def test_c_core_paper_road_noisy_every_degraded_mode(lib):
    """Paper's road, noise, dropout, outages and every degraded mode of the core tests'
    perturbation list, PD + measurement: every output and message equal."""
    sc = replace(paper_scenario(20.0), camera=core_tests.NOISY, ey0=0.2, ephi0=0.02,
                 setup=Setup(**PAPER_SPEEDS))
    sc = _meas(sc).with_tuning(preview_enabled=False, barrier_enabled=True)
    statuses, n_active, _, kinds = core_tests.record_and_compare(lib, sc, 250,
                                                                 name="measurement pd paper")
    assert {0, 1, 2, 3, 4} <= statuses and n_active > 50


def test_c_core_open_road_faded_latency_force(lib):
    """Open road (model 1): faded markers (quality 0.35), a short lost_timeout (supervised
    beyond it), 120 ms of latency of which 40 ms known, plant mismatch, a side force and
    noise: the filter, the margin, the share of the box (M4) and its message, the latency
    evidence (M5); preview and PD with a tight ellipse."""
    cam = CameraParams(outages=((30.0, 60.0, 0.35), (90.0, 110.0, 0.0)), noise_ey=0.03,
                       noise_ephi=0.003, noise_c=5e-5, dropout=0.1, latency=0.12, seed=5)
    sc = _meas(core_tests.mismatched_open_road(cam, Setup(sensor_latency=0.04, lost_timeout=0.3,
                                                          **OPEN_SPEEDS)))
    (_, n_active, _, kinds), (_, n2, _, kinds2) = core_tests.preview_and_tight_pd(
        lib, sc, 400, "measurement open")
    assert n_active + n2 > 0
    assert "measurement safe" in kinds | kinds2, kinds | kinds2


def test_c_state_carries_the_measurement_memory(lib):
    """get/set state in measurement mode (PD on the noisy paper road: the safeguard acts
    most steps, on the filtered estimate and the kept hypotheses): a state taken at step
    100 and restored after step 130 continues bit for bit as the first run from step 100
    (the filter, the disagreement levels, the heading history and the latency evidence
    included). A state whose measurement memory is damaged (a negative variance or
    evidence, a non-finite value, a ring index out of range) is refused with the reason,
    the instance unchanged; the library refuses the same damage in its state."""
    sc = _meas(replace(paper_scenario(8.0), camera=core_tests.NOISY, ey0=0.2,
                       lateral_force=1000.0, setup=Setup(**PAPER_SPEEDS)))
    sc = sc.with_tuning(preview_enabled=False, e_ym=0.15)
    plant, camera = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    core, inputs, first = nb.Core(lib, sc.setup, sc.tuning), [], []
    for k in range(130):
        if k == 100:
            st = core.get_state()
        inputs.append(core_tests._measure(plant, camera))
        cmd = core.step(inputs[-1])
        first += [cmd] if k >= 100 else []
        plant.step(cmd.delta)
    assert sum(c.barrier_active for c in first) > 5
    assert core.set_state(st) == 0
    assert [core.step(m) for m in inputs[100:]] == first              # bit for bit
    before = bytes(core.buf)
    for field, index, value in (("f", 2, -1e-4), ("f", 0, math.nan), ("J", 1, -1.0),
                                ("head_valid", 0, 2), ("rates", 3, math.inf)):
        bad = nb.State.from_buffer_copy(st)
        getattr(bad.meas, field)[index] = value
        assert core.set_state(bad) == -5, field
        assert bytes(core.buf) == before and "measurement safeguard memory" in core.err.value.decode()
    bad = nb.State.from_buffer_copy(st)
    bad.meas.head_h = 99
    assert core.set_state(bad) == -5 and bytes(core.buf) == before
    # the library (the pythonfmu flavor's state) refuses the same damage
    py = LaneKeepingController(sc.setup, sc.tuning)
    for m in inputs[:100]:
        py.step(m)
    good = py.get_state()
    for key, index, value in (("filt", 2, -1e-4), ("filt", 0, math.nan), ("J", 1, -1.0),
                              ("rates_m", 3, math.inf)):
        bad_py = {**good, "safeguard": {**good["safeguard"]}}
        bad_py["safeguard"][key] = list(good["safeguard"][key])
        bad_py["safeguard"][key][index] = value
        with pytest.raises(ParameterError, match="measurement safeguard state"):
            LaneKeepingController(sc.setup, sc.tuning).set_state(bad_py)


def test_c_core_refuses_like_the_library(lib):
    with pytest.raises(ParameterError) as exc:
        Setup(safeguard_mode=3)
    sc = nb.setup_c(Setup(safeguard_mode="measurement"))
    sc.safeguard_mode = 3
    e = C_err()
    assert lib.lk_setup_check(nb.C.byref(sc), e, len(e)) != 0
    assert e.value.decode() == str(exc.value)
    sc = nb.setup_c(Setup(safeguard_mode="measurement"))
    sc.measurement.window = 40
    with pytest.raises(ParameterError) as exc:
        MeasurementBounds(window=40)
    assert lib.lk_setup_check(nb.C.byref(sc), e, len(e)) != 0
    assert e.value.decode() == str(exc.value)


def C_err():
    return nb.C.create_string_buffer(1024)


# ---------------------------------------------------------------- both FMU flavors
@pytest.mark.parametrize("flavor", ["native", "python"])
def test_both_flavors_equal_library(flavor_fmus, flavor):
    """safeguard_mode = 2 through the orchestrator, open road (noise, dropout, latency
    partly compensated, a side force, a measurement parameter changed from its default),
    PD + measurement: every output equal to the library's closed loop (1e-9).

    12 s: the native plant's rounding (1e-16) reaches the controller's inputs; with PD
    pressing the safeguard every step and its tier switching (M3 / M4) every few steps,
    the difference stays below 2e-12 for the first 12 s and then grows to 6e-9 by 15 s
    (measured; the robust mode on the same run stays at 1e-15). The C core with identical
    inputs equals the library to 1e-15 throughout (the c_core tests)."""
    from lanekeep.sim.loop import simulate
    from lanekeep.study import cases

    spec = SCENARIOS["open_road"]
    stop = 12.0
    plant = dict(noise_ey=0.03, noise_ephi=0.003, noise_c=5e-5, dropout=0.15, latency=0.12,
                 seed=3, lateral_force=900.0)
    ctrl_params = {**cases.CONTROLLER_SETS["pd_measurement"], "sensor_latency": 0.04,
                   "measurement_sigmas": 2.5}
    fmu, sc = pair_and_library_scenario(flavor_fmus[flavor], spec, stop, ctrl_params, plant)
    sc = cases.case_scenario(sc, "pd_measurement")
    sc = replace(sc, setup=replace(sc.setup, sensor_latency=0.04,
                                   measurement=MeasurementBounds(sigmas=2.5)))
    worst, name = _worst(fmu, simulate(sc)[fmu.columns])   # delta_bar clipped as the FMUs
    assert worst <= 1e-9, (name, worst)
    assert fmu["barrier_active"].sum() > 10                 # the safeguard acted
