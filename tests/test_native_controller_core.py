"""The native controller core (fmu_src/LaneKeepingController/native) against the library.

The C sources are compiled with the system ``cc`` into a pytest tmp folder and driven
through ctypes (tests/native_core_build.py). Every expectation comes from the Python
library or scipy, never from the C code itself.
"""

from __future__ import annotations

import ctypes as C
import math
import re
from dataclasses import replace

import native_core_build as nb
import numpy as np
import pytest
import scipy.linalg

from lanekeep.control.controller import (
    PREVIEW_CAMERA,
    LaneKeepingController,
    Measurement,
    Setup,
    Tuning,
)
from lanekeep.control.lane import FusionParams, MarkerObservation
from lanekeep.control.preview import GainTable, design_preview
from lanekeep.control.vehicle import VehicleParams, continuous_error_model
from lanekeep.errors import DesignError, ParameterError
from lanekeep.sim.loop import Scenario
from lanekeep.study.paper import PAPER_TUNING, paper_scenario
from lanekeep.world.camera import Camera, CameraParams
from lanekeep.world.speed import SpeedProfile

EPS = np.finfo(float).eps
STEP_TOL = 1e-9          # the contract: every step output equal to 1e-9 absolute or better
WORST: dict[str, float] = {}


@pytest.fixture(scope="module")
def lib(lk_core_path):
    return nb.load(lk_core_path)


@pytest.fixture(scope="module")
def veh():
    return nb.vehicle_c(VehicleParams())


def err_buf():
    return C.create_string_buffer(1024)


def rel(a, b) -> float:
    """Norm-wise relative difference max|a - b| / max|b| (0 when both are 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.max(np.abs(b)) if b.size else 0.0
    d = np.max(np.abs(a - b)) if b.size else 0.0
    return 0.0 if d == 0.0 else d / scale


def random_design(rng):
    """A seeded random design point: speed, diagonal Q, R (1e-2..1e6 log-uniform), N."""
    return (float(rng.uniform(2.0, 45.0)), 10.0 ** rng.uniform(-2, 6, 4),
            float(10.0 ** rng.uniform(-2, 6)), int(rng.integers(0, 101)))


# ---------------------------------------------------------------- linear algebra, design

def zoh_matrix(vx: float, dt: float) -> np.ndarray:
    Ao, Bo, Do = continuous_error_model(VehicleParams(), vx)
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4], M[:4, 5] = Ao, Bo, Do
    return M * dt


def expm_long_double(M: np.ndarray) -> np.ndarray:
    """Independent reference: Taylor series (30 terms) in long double after scaling the
    1-norm below 1/4, then squaring back (x87 extended precision: 64-bit mantissa)."""
    A = M.astype(np.longdouble)
    s = max(0, int(np.ceil(np.log2(float(np.abs(A).sum(0).max()) / 0.25))))
    A = A / np.longdouble(2) ** s
    E = T = np.eye(len(M), dtype=np.longdouble)
    for k in range(1, 30):
        T = T @ A / k
        E = E + T
    for _ in range(s):
        E = E @ E
    return E.astype(float)


def _expm_c(lib, M):
    n = M.shape[0]
    E = np.zeros((n, n))
    assert lib.lk_expm(n, nb.ptr(np.ascontiguousarray(M)), nb.ptr(E)) == 0
    return E


def test_expm_matches_scipy(lib):
    worst_sp = worst_true = 0.0
    for vx in (2.0, 5.0, 13.7, 20.0, 33.3, 45.0):          # the ZOH matrices of Eq. (8)
        for dt in (1e-3, 0.01, 0.04, 0.2, 1.0):
            M = zoh_matrix(vx, dt)
            E = _expm_c(lib, M)
            worst_sp = max(worst_sp, rel(E, scipy.linalg.expm(M)))
            worst_true = max(worst_true, rel(E, expm_long_double(M)))
    WORST["expm ZOH vs scipy"], WORST["expm ZOH vs long double"] = worst_sp, worst_true
    # both are backward stable at the unit roundoff (Higham 2005 here, Al-Mohy & Higham
    # 2009 in scipy); for these exponentials (1-norm up to 2e3, up to 10 squarings) the
    # forward differences measured are a few eps (at most 1.01e-14 between the two)
    assert worst_sp < 2e-14 and worst_true < 1e-14
    # random matrices of 1-norm 1e-3..6 exercise every Pade branch (m = 3, 5, 7, 9, 13,
    # with and without scaling) at the three sizes the core uses; non-normal ones are
    # worse conditioned, and scipy itself then differs from the long-double reference by
    # up to ~2.4e-14, so C is checked against that reference (1e-14) and scipy (5e-14)
    rng = np.random.default_rng(11)
    worst_sp = worst_true = 0.0
    for n in (4, 5, 6):
        for scale in 10.0 ** np.linspace(-3, 0.8, 12):
            M = rng.normal(size=(n, n))
            M = M / np.abs(M).sum(axis=0).max() * scale
            E = _expm_c(lib, M)
            worst_sp = max(worst_sp, rel(E, scipy.linalg.expm(M)))
            worst_true = max(worst_true, rel(E, expm_long_double(M)))
    WORST["expm random vs scipy"], WORST["expm random vs long double"] = worst_sp, worst_true
    assert worst_true < 1e-14 and worst_sp < 5e-14
    bad = np.array([[np.nan, 0.0], [0.0, 0.0]])
    assert lib.lk_expm(2, nb.ptr(bad), nb.ptr(np.zeros((2, 2)))) != 0


def test_dare_residual_and_solution(lib, veh):
    rng = np.random.default_rng(21)
    worst_res = worst_p = 0.0
    for _ in range(60):
        vx, q, R, N = random_design(rng)
        A, B, _ = (np.ascontiguousarray(a) for a in _discrete(vx))
        Q = np.diag(q)
        P = np.zeros((4, 4))
        res_c = C.c_double()
        assert lib.lk_dare(nb.ptr(A), nb.ptr(B), nb.ptr(Q), R, nb.ptr(P), C.byref(res_c),
                           err_buf(), 1024) == 0
        # residual computed here, independently of the C code
        g = R + B @ P @ B
        bpa = B @ P @ A
        res = Q + A.T @ P @ A - np.outer(bpa, bpa) / g - P
        scale = np.abs(P).sum(0).max() + np.abs(Q).sum(0).max() + np.abs(A.T @ P @ A).sum(0).max()
        worst_res = max(worst_res, np.abs(res).sum(0).max() / scale)
        res_c_rel = np.abs(res).sum(0).max() / scale
        P_sp = scipy.linalg.solve_discrete_are(A, B.reshape(4, 1), Q, np.array([[R]]))
        g_sp = R + B @ P_sp @ B
        bpa_sp = B @ P_sp @ A
        res_sp = Q + A.T @ P_sp @ A - np.outer(bpa_sp, bpa_sp) / g_sp - P_sp
        res_sp_rel = np.abs(res_sp).sum(0).max() / scale
        # scipy's QZ solution leaves a relative residual up to ~1e-13 on slow loops; to
        # first order P - P_sp = L^-1 (Res(P_sp) - Res(P)) with L the Stein operator
        # E -> E - Acl^T E Acl, so the distance is bounded by cond(L) times the residuals
        Acl = A - np.outer(B, bpa / g)
        L = np.eye(16) - np.kron(Acl.T, Acl.T)
        bound = 4 * np.linalg.cond(L, 1) * (res_sp_rel + res_c_rel) + 1e-14
        assert rel(P, P_sp) <= bound, (rel(P, P_sp), bound)
        assert res_c_rel <= max(res_sp_rel, 1e-15)        # at least as accurate as scipy
        worst_p = max(worst_p, rel(P, design_preview(VehicleParams(), vx, Q, R, N).P))
    WORST["dare residual"], WORST["P vs library"] = worst_res, worst_p
    assert worst_res < 1e-14          # Newton-polished: rounding level
    assert worst_p < 1e-12            # the library polishes scipy's P the same way


def _discrete(vx):
    from lanekeep.control.vehicle import discrete_error_model
    return discrete_error_model(VehicleParams(), vx, 0.04)


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 1.0), (0.0, 0.0, 1.0, 0.0)])
def test_design_refused_like_library(lib, veh, q):
    """Q leaving the e_y (or e_phi) integrator unweighted: no stabilising solution."""
    with pytest.raises(DesignError):
        design_preview(VehicleParams(), 20.0, np.diag(q), 1000.0, 10)
    err, g = err_buf(), nb.Gains()
    qa = np.array(q)
    rc = lib.lk_design_preview(C.byref(veh), 20.0, nb.ptr(qa), 1000.0, 10, 0.04, C.byref(g),
                               err, 1024)
    assert rc == -4                                  # LK_EDESIGN
    text = err.value.decode()
    assert "no stabilising solution" in text or "does not stabilise" in text
    assert "Q = [[" in text and "R = 1000 " in text


def test_gains_match_library(lib, veh):
    rng = np.random.default_rng(31)
    worst = dict.fromkeys(("Kb", "Kf", "Kc", "Kcd", "Kc_inf", "Kcd_inf"), 0.0)
    plain = 0
    n_cases = 200
    for _ in range(n_cases):
        vx, q, R, N = random_design(rng)
        g = nb.Gains()
        assert lib.lk_design_preview(C.byref(veh), vx, nb.ptr(q), R, N, 0.04, C.byref(g),
                                     err_buf(), 1024) == 0
        ref = design_preview(VehicleParams(), vx, np.diag(q), R, N, 0.04)
        kappa = np.linalg.cond(np.eye(4) - ref.zeta, 1)
        d = {"Kb": rel(g.Kb, ref.Kb), "Kf": rel(np.array(g.Kf[:N + 1]), ref.Kf),
             "Kc": rel(g.Kc, ref.Kc), "Kcd": rel(g.Kcd, ref.Kcd),
             "Kc_inf": rel(g.Kc_inf, ref.Kc_inf), "Kcd_inf": rel(g.Kcd_inf, ref.Kcd_inf)}
        for k, v in d.items():
            worst[k] = max(worst[k], v)
        plain += all(v <= 1e-12 for v in d.values())
        # K_b and K_f,j (norm-wise over j: the tail decays by orders of magnitude and
        # crosses zero, where an element-wise ratio means nothing) follow P directly
        assert d["Kb"] <= 1e-12 and d["Kf"] <= 1e-12, (vx, q, R, N, d)
        # the closed forms of Eq. (22)/(23) go through (I - zeta)^-1 (once for K_c, twice
        # for K_cd) and cancel when K_cd is small: their rounding is eps kappa (kappa^2),
        # kappa = cond_1(I - zeta), in the library as in C (measured <= 2.3e-15 kappa^2)
        assert d["Kc"] <= max(1e-12, 1e-14 * kappa), (vx, q, R, N, d, kappa)
        assert d["Kc_inf"] <= max(1e-12, 1e-14 * kappa), (vx, q, R, N, d, kappa)
        # K_cd is dt vx sum_j j K_f,j (the preview of a curvature rate, Eq. 22); its closed
        # form (Eq. 23) subtracts terms of the size of K_cd,inf and loses eps kappa^2 of THEIR
        # size, not of K_cd's: at N = 1, kappa = 4080, K_cd is 1.5e-6 of K_cd,inf and both the
        # library and C miss it by 1e-6 relative (how much depends on the LAPACK kernels).
        # Both are checked against the definition, summed exactly (fsum) from K_f, which they
        # share to 1e-12; measured: at most 0.074 eps kappa^2 |K_cd,inf| over these designs.
        direct = 0.04 * vx * math.fsum(j * ref.Kf[j] for j in range(N + 1))
        scale = max(abs(ref.Kcd_inf), abs(direct))
        for got in (g.Kcd, ref.Kcd):
            assert abs(got - direct) <= 1e-14 * kappa ** 2 * scale + 1e-12 * abs(direct), \
                (vx, q, R, N, d, kappa, got, direct)
        assert d["Kcd_inf"] <= max(1e-12, 1e-14 * kappa ** 2), (vx, q, R, N, d, kappa)
    WORST.update({f"gain {k}": v for k, v in worst.items()})
    WORST["designs within 1e-12 on every gain"] = plain / n_cases
    print(f"\ngains: worst relative {worst}; {plain}/{n_cases} designs within 1e-12 on all")


def test_speed_grid_and_table(lib, veh):
    for s in (Setup(), Setup(v_min=3.0, v_max=40.0, v_step=0.7), Setup(v_min=0.1, v_max=100.0,
                                                                       v_step=0.5)):
        grid = np.zeros(nb.GRID_MAX)
        n = C.c_int()
        assert lib.lk_speed_grid(s.v_min, s.v_max, s.v_step, nb.ptr(grid), nb.GRID_MAX,
                                 C.byref(n), err_buf(), 1024) == 0
        np.testing.assert_array_equal(grid[:n.value], s.speed_grid())   # bit for bit
    s = Setup(v_min=0.1, v_max=100.0, v_step=0.01)                      # 9991 speeds
    err = err_buf()
    assert lib.lk_speed_grid(s.v_min, s.v_max, s.v_step, nb.ptr(np.zeros(nb.GRID_MAX)),
                             nb.GRID_MAX, C.byref(C.c_int()), err, 1024) == -3
    assert "LK_GRID_MAX" in err.value.decode()

    q, R, N = np.array([1.0, 0.0, 1.0, 0.0]), 1000.0, 50
    speeds = Setup().speed_grid()
    table = nb.GainTableC()
    assert lib.lk_table_design(C.byref(table), C.byref(veh), nb.ptr(q), R, N, 0.04,
                               nb.ptr(np.ascontiguousarray(speeds)), speeds.size, err_buf(),
                               1024) == 0
    ref = GainTable(VehicleParams(), np.diag(q), R, N, 0.04, speeds)
    rng = np.random.default_rng(41)
    probe = np.concatenate([speeds, rng.uniform(speeds[0], speeds[-1], 200),
                            speeds[:-1] + 1e-12, speeds[1:] - 1e-12])
    worst = 0.0
    for vx in probe:
        Kb, Kf, Kc, Kcd = np.zeros(4), np.zeros(N + 1), C.c_double(), C.c_double()
        assert lib.lk_table_at(C.byref(table), float(vx), nb.ptr(Kb), nb.ptr(Kf), C.byref(Kc),
                               C.byref(Kcd), err_buf(), 1024) == 0
        rb, rf, rc, rcd = ref.at(float(vx))
        # the table's gains carry the design's differences (above); interpolation adds
        # two products and a sum, exact in the same order
        worst = max(worst, rel(Kb, rb), rel(Kf, rf), rel(Kc.value, rc), rel(Kcd.value, rcd))
    WORST["table at()"] = worst
    assert worst < 1e-12
    for vx in (float(speeds[0]) - 1e-9, float(speeds[-1]) + 1e-9, math.nan):
        err = err_buf()
        assert lib.lk_table_at(C.byref(table), vx, nb.ptr(np.zeros(4)), nb.ptr(np.zeros(N + 1)),
                               C.byref(C.c_double()), C.byref(C.c_double()), err, 1024) == -3
        with pytest.raises(ParameterError) as exc:
            ref.at(vx)
        assert err.value.decode() == str(exc.value)


# ---------------------------------------------------------------- parameter checks

BAD_SETUPS = [dict(dt=0.0), dict(dt=2.0), dict(delta_max=0.0), dict(delta_max=2.0),
              dict(delta_rate_max=-1.0), dict(v_min=0.05), dict(v_max=1.5),
              dict(v_step=100.0), dict(v_step=math.nan), dict(N_max=-1), dict(N_max=2000),
              dict(lost_timeout=61.0), dict(sensor_latency=1.5), dict(sensor_latency=math.inf)]
BAD_TUNINGS = [dict(q=(-1.0, 0.0, 1.0, 0.0)), dict(q=(1.0, math.nan, 1.0, 0.0)),
               dict(q=(1.0, 0.0, 2e12, 0.0)), dict(R=0.0), dict(R=math.inf), dict(N=101),
               dict(N=-1), dict(gamma=0.0), dict(e_ym=-0.3), dict(e_phim=2.0),
               dict(epsilon=1.0), dict(preview_source=2)]


def _setup_message(changes):
    try:
        Setup(**changes)
    except ParameterError as exc:
        return str(exc)
    raise AssertionError(f"library accepted {changes}")


@pytest.mark.parametrize("changes", BAD_SETUPS)
def test_setup_check_messages(lib, changes):
    cs = nb.setup_c(Setup())
    for k, v in changes.items():
        setattr(cs, k, v)
    err = err_buf()
    assert lib.lk_setup_check(C.byref(cs), err, 1024) == -3
    assert err.value.decode() == _setup_message(changes)


def test_setup_nested_and_build_limits(lib):
    cs = nb.setup_c(Setup())
    cs.vehicle.Caf = 0.0
    err = err_buf()
    assert lib.lk_setup_check(C.byref(cs), err, 1024) == -3
    with pytest.raises(ParameterError) as exc:
        VehicleParams(Caf=0.0)
    assert err.value.decode() == str(exc.value)
    cs = nb.setup_c(Setup())
    cs.fusion.lane_width = 12.0
    assert lib.lk_setup_check(C.byref(cs), err, 1024) == -3
    with pytest.raises(ParameterError) as exc:
        FusionParams(lane_width=12.0)
    assert err.value.decode() == str(exc.value)
    # this build's fixed sizes (no library counterpart): refused with the constant named
    for changes, word in ((dict(N_max=200), "LK_N_MAX"), (dict(v_step=0.1), "LK_GRID_MAX"),
                          (dict(sensor_latency=1.0, dt=1e-3), "LK_LAG_MAX")):
        cs = nb.setup_c(Setup(**changes))
        assert lib.lk_setup_check(C.byref(cs), err, 1024) == -3
        assert word in err.value.decode()
    assert lib.lk_setup_check(C.byref(nb.setup_c(Setup())), err, 1024) == 0


@pytest.mark.parametrize("changes", BAD_TUNINGS)
def test_tuning_check_messages(lib, changes):
    t = replace(Tuning(), **changes)
    with pytest.raises(ParameterError) as exc:
        t.validate(100)
    err = err_buf()
    assert lib.lk_tuning_check(C.byref(nb.tuning_c(t)), 100, err, 1024) == -3
    assert err.value.decode() == str(exc.value)


def test_needs_redesign(lib):
    a = nb.tuning_c(Tuning())
    for changes, need in ((dict(e_ym=0.2), 0), (dict(gamma=2.0), 0), (dict(barrier_enabled=False), 0),
                          (dict(preview_source=PREVIEW_CAMERA), 0), (dict(N=20), 1),
                          (dict(R=10.0), 1), (dict(q=(1.0, 0.1, 1.0, 0.0)), 1)):
        b = nb.tuning_c(replace(Tuning(), **changes))
        assert lib.lk_tuning_needs_redesign(C.byref(a), C.byref(b)) == need, changes


# ---------------------------------------------------------------- step sequences

NAN, INF = math.nan, math.inf
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|inf|nan)")
INEXACT_MESSAGES: list[tuple[str, str]] = []


def same_messages(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    """Equal texts; where they differ, the same words and numbers equal to the printed
    precision: a value printed with .5f (or 17 digits for huge ones) that differs in the
    last bit between the flavours may round to a neighbouring last digit."""
    if a == b:
        return True
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if x == y:
            continue
        if _NUMBER.split(x) != _NUMBER.split(y):
            return False
        for u, v in zip(_NUMBER.findall(x), _NUMBER.findall(y)):
            fu, fv = float(u), float(v)
            if not (fu == fv or abs(fu - fv) <= 1e-12 * max(abs(fu), abs(fv)) + 1.1e-5):
                return False
        INEXACT_MESSAGES.append((x, y))
    return True


def _float_marker(m):
    return None if m is None else MarkerObservation(*(float(v) for v in m))


def _measure(plant, camera, n_prev: int = 101) -> Measurement:
    """What the controller is given this step: the camera's markers of the plant, the
    plant's curvature preview and motion, as plain floats."""
    out = plant.outputs()
    left, right = camera.measure(plant, out)
    return Measurement(_float_marker(left), _float_marker(right),
                       np.array(plant.curvature_preview(n_prev, out=out), dtype=float),
                       float(out.vx), float(out.yaw_rate), float(out.vy))


def default_perturb(k: int, m: Measurement) -> Measurement:
    """Rejected and degraded inputs at fixed steps (applied alike to both controllers)."""
    left, right, cp, vx, r, vy = m
    if k == 40:
        vx = NAN
    elif k == 41:
        r = INF
    elif k == 42:
        vy = -INF
    elif k == 60 and left is not None:
        left = left._replace(ephi=NAN)
    elif k == 61 and right is not None:
        right = right._replace(c=INF)
    elif k == 62:
        left, right = left and left._replace(range=INF), None
    elif k == 80:
        cp = cp.copy()
        cp[7] = NAN
    elif k == 81:
        cp = cp.copy()
        cp[0] = INF
    elif k == 82:
        cp = cp[:10]                                  # shorter than N + 1
    elif k == 83:
        cp = None
    elif 90 <= k < 95:
        vx = 1.0                                      # below v_min: hold
    elif 100 <= k < 110:
        vx = 47.5                                     # above v_max: design at v_max
    elif 120 <= k < 125:
        left = right = None                           # short loss: dead reckoning
    elif k in (130, 131):
        left = left and left._replace(quality=0.1)    # below quality_min: one side
    return Measurement(left, right, cp, vx, r, vy)


def record_and_compare(lib, scenario: Scenario, n_steps: int, perturb=default_perturb,
                       retunes: dict | None = None, name: str = ""):
    """Run the library's closed loop, feeding the same measurements to the C core."""
    setup, tuning = scenario.setup, scenario.tuning
    ctrl = LaneKeepingController(setup, tuning)
    core = nb.Core(lib, setup, tuning)
    plant = scenario.make_plant()
    camera = Camera(scenario.camera, setup.dt)
    n_prev = setup.N_max + 1
    worst, statuses, n_msgs, n_active, n_sat, kinds = 0.0, set(), 0, 0, 0, set()
    for k in range(n_steps):
        if retunes and k in retunes:
            new = replace(ctrl.tuning, **retunes[k])
            ctrl.retune(new)
            core.retune(new)
        meas = perturb(k, _measure(plant, camera, n_prev))
        a = ctrl.step(meas)
        b = core.step(meas)
        for fa, fb in zip((a.delta, a.delta_star, a.delta_feedback, a.delta_feedforward,
                           a.delta_bar, a.h, *a.x),
                          (b.delta, b.delta_star, b.delta_feedback, b.delta_feedforward,
                           b.delta_bar, b.h, *b.x)):
            if math.isinf(fa) or math.isinf(fb):
                assert fa == fb, (name, k, a, b)
            else:
                worst = max(worst, abs(fa - fb))
        assert (a.barrier_active, a.saturated, a.status) == \
            (b.barrier_active, b.saturated, b.status), (name, k, a, b)
        assert same_messages(a.messages, b.messages), (name, k, a.messages, b.messages)
        statuses.add(a.status)
        kinds.update(msg[:16] for msg in a.messages)
        n_msgs += len(a.messages)
        n_active += a.barrier_active
        n_sat += a.saturated
        plant.step(a.delta)
    WORST[f"steps {name}"] = worst
    print(f"\n{name}: {n_steps} steps, worst |difference| {worst:.3g}, statuses "
          f"{sorted(statuses)}, {n_msgs} messages, barrier active {n_active}, saturated {n_sat}")
    assert worst <= STEP_TOL
    return statuses, n_active, n_sat, kinds


def mismatched_open_road(camera: CameraParams, setup: Setup) -> Scenario:
    """The open road (model 1), 16 s, a 1.2 kN side force, the plant off the design
    (cornering stiffness -25 %, mass and yaw inertia +15 %)."""
    from lanekeep.study.scenarios import SCENARIOS

    v = VehicleParams()
    return SCENARIOS["open_road"].library_scenario(
        stop_time=16.0, camera=camera, lateral_force=1200.0, setup=setup,
        plant_vehicle=replace(v, Caf=0.75 * v.Caf, Car=0.75 * v.Car, m=1.15 * v.m,
                              Iz=1.15 * v.Iz))


def preview_and_tight_pd(lib, scenario: Scenario, n_steps: int, name: str):
    """record_and_compare on ``scenario`` with its measurements as they come, and again with
    PD and a tight ellipse (no preview, e_ym = 0.1): both results."""
    tight = scenario.with_tuning(preview_enabled=False, e_ym=0.1, preview_source=0)
    return tuple(record_and_compare(lib, sc, n_steps, perturb=lambda k, m: m, name=f"{name} {law}")
                 for sc, law in ((scenario, "preview"), (tight, "pd tight")))


NOISY = CameraParams(noise_ey=0.02, noise_ephi=0.002, noise_c=1e-4, dropout=0.1,
                     outages=((150.0, 200.0, 0.0), (250.0, 262.0, 0.5)), seed=7)

CASES = {
    "preview": dict(preview_enabled=True, barrier_enabled=False),
    "pd": dict(preview_enabled=False, barrier_enabled=False),
    "pd_barrier": dict(preview_enabled=False, barrier_enabled=True),
    "preview_barrier": dict(preview_enabled=True, barrier_enabled=True),
    "tight_bound": dict(preview_enabled=True, barrier_enabled=True, e_ym=0.1),
    "preview_camera": dict(barrier_enabled=False, preview_source=PREVIEW_CAMERA),
}


@pytest.mark.parametrize("case", list(CASES))
def test_fig6_cases_step_by_step(lib, case):
    sc = replace(paper_scenario(20.0), camera=NOISY, ey0=0.2, ephi0=0.02)
    sc = sc.with_tuning(**CASES[case])
    statuses, n_active, _, kinds = record_and_compare(lib, sc, 500, name=case)
    assert {0, 1, 2, 3, 4} <= statuses                # every degraded mode was visited
    for start in ("rejected vehicle", "rejected non-fin", "c_preview holds ", "vx=1 m/s below v",
                  "vx=47.5 m/s abov", "one marker side ", "no usable lane m", "lane lost beyond"):
        assert start in kinds, (start, kinds)         # and every message of the pipeline
    if case in ("pd_barrier", "tight_bound"):       # preview alone stays inside the bound
        assert n_active > 0


def test_fig6_noise_free_paper_runs(lib):
    """The paper's runs as printed (no noise, no perturbation), the four Fig. 6 cases."""
    for case in ("preview", "pd", "pd_barrier", "preview_barrier"):
        sc = paper_scenario(20.0).with_tuning(**CASES[case])
        record_and_compare(lib, sc, 500, perturb=lambda k, m: m, name=f"paper {case}")


def test_latency_speed_table_bicycle_and_retune(lib):
    setup = Setup(sensor_latency=0.12)
    sc = Scenario(setup=setup, tuning=PAPER_TUNING, stop_time=20.0, ey0=0.3,
                  speed=SpeedProfile(t_points=(0.0, 8.0, 16.0), v_points=(10.0, 31.3, 17.2)),
                  camera=replace(NOISY, latency=0.12, seed=11))
    record_and_compare(lib, sc, 500, name="latency + speed table",
                       retunes={150: dict(N=30, R=400.0), 250: dict(barrier_enabled=False),
                                300: dict(q=(2.0, 0.1, 1.0, 0.0), preview_source=PREVIEW_CAMERA)})
    sc1 = replace(paper_scenario(8.0), model=1, camera=NOISY, ey0=0.1).with_tuning(e_ym=0.15)
    record_and_compare(lib, sc1, 200, name="bicycle model, tight barrier")


def test_non_finite_inputs_never_reach_delta(lib):
    """Random measurements with NaN/inf anywhere: delta finite, within delta_max and the
    rate limit, and equal to the library's."""
    rng = np.random.default_rng(51)
    setup = Setup()
    ctrl = LaneKeepingController(setup, Tuning())
    core = nb.Core(lib, setup, Tuning())
    # NaN and infinities only: absurd finite magnitudes (1e308) make the library's
    # SafetyBarrier.h raise OverflowError (float ** 2), which C cannot mirror
    specials = (NAN, INF, -INF)
    d_prev, worst = 0.0, 0.0
    step_max = setup.delta_rate_max * setup.dt
    for k in range(2000):
        def val(scale):
            return float(rng.choice(specials)) if rng.random() < 0.08 else \
                float(rng.normal() * scale)

        def marker():
            if rng.random() < 0.15:
                return None
            return MarkerObservation(val(1.5), val(0.05), val(0.01), val(1e-4),
                                     float(rng.uniform(0, 1)) if rng.random() > 0.05 else val(1),
                                     float(rng.uniform(0, 60)))
        cp = None if rng.random() < 0.1 else np.array([val(0.01) for _ in range(101)])
        meas = Measurement(marker(), marker(), cp, abs(val(20.0)) + 1.0, val(0.2), val(0.5))
        a, b = ctrl.step(meas), core.step(meas)
        assert math.isfinite(b.delta) and abs(b.delta) <= setup.delta_max
        # d = d_prev +- step_max rounds once: the limit holds to one ulp of delta_max
        assert abs(b.delta - d_prev) <= step_max * (1 + 4 * EPS) + 4 * EPS
        assert (a.status, a.barrier_active, a.saturated) == \
            (b.status, b.barrier_active, b.saturated), k
        assert same_messages(a.messages, b.messages), (k, a.messages, b.messages)
        worst = max(worst, abs(a.delta - b.delta))
        d_prev = b.delta
    WORST["fuzz delta"] = worst
    assert worst <= STEP_TOL


# ---------------------------------------------------------------- state

def test_state_round_trip_and_refusals(lib):
    sc = replace(paper_scenario(10.0), camera=NOISY, setup=Setup(sensor_latency=0.08))
    plant, camera = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    core = nb.Core(lib, sc.setup, sc.tuning)
    meas = []
    for k in range(250):
        m = _measure(plant, camera)
        meas.append(m)
        plant.step(core.step(m).delta if k < 150 else 0.0)
    core = nb.Core(lib, sc.setup, sc.tuning)
    for m in meas[:150]:
        core.step(m)
    st = core.get_state()
    assert st.n_rates == 2                       # round(0.08 / 0.04) samples of rates
    first = [core.step(m) for m in meas[150:]]
    core.retune(replace(sc.tuning, N=20))        # the state brings its own tuning back
    assert core.set_state(st) == 0
    again = [core.step(m) for m in meas[150:]]
    assert first == again                        # bit for bit
    # a foreign or broken state is refused and nothing changes
    before = bytes(core.buf)
    for field, value in (("magic", 0), ("delta_prev", NAN), ("n_rates", 5)):
        bad = nb.State.from_buffer_copy(st)
        setattr(bad, field, value)
        assert core.set_state(bad) == -5
        assert bytes(core.buf) == before
    bad = nb.State.from_buffer_copy(st)
    bad.tuning.R = -1.0
    assert core.set_state(bad) == -3 and bytes(core.buf) == before
    assert lib.lk_controller_validate(core.buf, err_buf(), 1024) == 0
    junk = C.create_string_buffer(len(core.buf))
    assert lib.lk_controller_validate(junk, err_buf(), 1024) == -5


def test_library_matches_its_python_state(lib):
    """get_state of both flavours agrees on every field the library reports."""
    sc = replace(paper_scenario(4.0), camera=NOISY, setup=Setup(sensor_latency=0.12))
    ctrl = LaneKeepingController(sc.setup, sc.tuning)
    core = nb.Core(lib, sc.setup, sc.tuning)
    plant, camera = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    for _ in range(100):
        m = _measure(plant, camera)
        plant.step(ctrl.step(m).delta)
        core.step(m)
    py, st = ctrl.get_state(), core.get_state()
    assert abs(py["delta_prev"] - st.delta_prev) <= STEP_TOL
    assert max(abs(a - b) for a, b in zip(py["x"], st.x)) <= STEP_TOL
    assert (py["c_last"], py["lost_time"], py["width"]) == pytest.approx(
        (st.c_last, st.lost_time, st.width), abs=STEP_TOL)
    assert len(py["rates"]) == st.n_rates == 3
    np.testing.assert_allclose(np.array(py["rates"]),
                               np.array([list(st.rates[i]) for i in range(3)]), atol=STEP_TOL,
                               rtol=0)


def test_absurd_finite_inputs_never_reach_delta(lib):
    """C only (the library raises OverflowError here): |values| near 1e308 overflow the
    law or the barrier; the command stays finite, within delta_max and the rate limit."""
    rng = np.random.default_rng(61)
    setup = Setup()
    core = nb.Core(lib, setup, Tuning(e_ym=0.1))
    step_max = setup.delta_rate_max * setup.dt
    d_prev = 0.0
    for _ in range(1000):
        def val(scale):
            return float(rng.choice((1e308, -1e308, 1e200, NAN))) if rng.random() < 0.2 \
                else float(rng.normal() * scale)
        m = MarkerObservation(val(1.5), val(0.05), val(0.01), val(1e-4), 1.0, 40.0)
        meas = Measurement(m, m._replace(ey=val(1.5)), np.array([val(0.01)] * 101),
                           abs(val(20.0)) + 2.0, val(0.2), val(0.5))
        b = core.step(meas)
        assert math.isfinite(b.delta) and abs(b.delta) <= setup.delta_max
        assert abs(b.delta - d_prev) <= step_max * (1 + 4 * EPS) + 4 * EPS
        d_prev = b.delta


def test_both_markers_at_quality_zero(lib):
    """quality_min = 0 and both qualities 0: the blend weighs the sides equally."""
    setup = Setup(fusion=FusionParams(quality_min=0.0))
    ctrl, core = LaneKeepingController(setup, Tuning()), nb.Core(lib, setup, Tuning())
    m = Measurement(MarkerObservation(1.7, 0.01, 0.002, 0.0, 0.0, 40.0),
                    MarkerObservation(-1.9, 0.02, 0.002, 0.0, 0.0, 40.0), None, 20.0, 0.04, 0.0)
    a, b = ctrl.step(m), core.step(m)
    assert math.isfinite(a.delta) and a.x == pytest.approx(b.x, abs=1e-15)
    assert a.x[0] == pytest.approx(-(0.5 * (1.7 - 0.4 * 0.01 - 1.8) + 0.5 * (-1.9 - 0.4 * 0.02
                                                                            + 1.8)), abs=1e-15)


def test_init_and_retune_refusals_change_nothing(lib):
    bad = replace(Tuning(), q=(0.0, 0.0, 0.0, 0.0))       # in range, but no design exists
    with pytest.raises(DesignError) as exc:
        LaneKeepingController(Setup(), bad)
    with pytest.raises(ValueError) as cexc:
        nb.Core(lib, Setup(), bad)
    # scipy returns a P that the closed-loop test refuses; the doubling iteration does not
    # converge: the same refusal, under the other of the library's two DesignError texts
    assert "does not stabilise" in str(exc.value) or "no stabilising" in str(exc.value)
    assert str(cexc.value).startswith("the DARE has no stabilising solution for Q = [[0.0, ")
    core = nb.Core(lib, Setup(), Tuning())
    m = Measurement(MarkerObservation(1.7, 0.01, 0.002, 0.0), MarkerObservation(-1.9, 0.01,
                                                                                0.002, 0.0),
                    np.full(101, 0.002), 20.0, 0.04, 0.0)
    for _ in range(5):
        core.step(m)
    before = bytes(core.buf)
    for tuning in (bad, replace(Tuning(), N=101), replace(Tuning(), e_phim=2.0)):
        with pytest.raises(ValueError):
            core.retune(tuning)
        assert bytes(core.buf) == before
    # a redesign needs the caller's scratch table; without one it is refused, unchanged
    t = nb.tuning_c(replace(Tuning(), N=20))
    assert lib.lk_controller_retune(core.buf, C.byref(t), None, err_buf(), 1024) == -1
    assert bytes(core.buf) == before
    # a change that needs no redesign needs no scratch table
    t = nb.tuning_c(replace(Tuning(), e_ym=0.2, barrier_enabled=False))
    assert lib.lk_controller_retune(core.buf, C.byref(t), None, err_buf(), 1024) == 0


def test_paper_design_table_strictly_equal(lib, veh):
    """The paper's tuning (Q = diag(1, 0, 1, 0), R = 1000, N = 50) on the default grid:
    every gain at every speed within 1e-12 relative, K_cd included (its closed form is
    well conditioned here: cond_1(I - zeta) stays small)."""
    speeds = np.ascontiguousarray(Setup().speed_grid())
    q = np.array(PAPER_TUNING.q)
    table = nb.GainTableC()
    assert lib.lk_table_design(C.byref(table), C.byref(veh), nb.ptr(q), PAPER_TUNING.R,
                               PAPER_TUNING.N, 0.04, nb.ptr(speeds), speeds.size, err_buf(),
                               1024) == 0
    ref = GainTable(VehicleParams(), np.diag(q), PAPER_TUNING.R, PAPER_TUNING.N, 0.04, speeds)
    n, N = speeds.size, PAPER_TUNING.N
    worst = max(max(rel(table.Kb[i], ref.Kb[i]), rel(np.array(table.Kf[i][:N + 1]), ref.Kf[i]),
                    rel(table.Kc[i], ref.Kc[i]), rel(table.Kcd[i], ref.Kcd[i]))
                for i in range(n))
    WORST["paper table, every gain"] = worst
    assert worst <= 1e-12


def test_report_worst_differences():
    """Prints the worst differences measured above (run with -s to see them)."""
    print("\nworst differences:", {k: f"{v:.3g}" for k, v in WORST.items()})
    print(f"messages equal to the printed precision but not character for character: "
          f"{len(INEXACT_MESSAGES)}", INEXACT_MESSAGES[:3])


def test_repr_is_pythons(lib):
    """The controller's messages print numbers as the library's f-strings do (repr): the
    shortest digits that read back, found by a binary search away from powers of two."""
    from test_native_plant_core import repr_cases

    rng = np.random.default_rng(7)
    fn = lib.lk_repr
    fn.argtypes, fn.restype = [C.c_char_p, C.c_size_t, C.c_double], C.c_char_p
    buf = C.create_string_buffer(64)
    vals = [0.0, -0.0, 0.04, 1e16, 5e-324, math.nan, math.inf, -math.inf] + repr_cases(rng)
    for v in vals:
        fn(buf, 64, float(v))
        assert buf.value.decode() == repr(float(v)), v
