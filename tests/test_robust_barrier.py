"""The robust safeguard (lanekeep.control.robust_barrier): prediction, closed form, limits, loop."""

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from lanekeep.control.controller import LaneKeepingController
from lanekeep.control.robust_barrier import (
    RobustBarrier,
    RobustBounds,
    _prediction_rows,
)
from lanekeep.control.vehicle import VehicleParams, continuous_error_model
from lanekeep.errors import ParameterError
from lanekeep.sim.loop import simulate
from lanekeep.study.inprocess_sweep import run
from lanekeep.study.paper import PAPER_TUNING, paper_scenario
from lanekeep.study.scenarios import get
from lanekeep.study.sweep import plan

E_YM, E_PHIM, GAMMA, DT = 0.3, math.radians(15.0), 4.0, 0.04


def held_trajectory(vehicle, vx, x0, u, c, F, H, dt=DT):
    """x_1..x_H of Eq. (6) with delta = u held, c_R(k+l) = c[l] and a lateral force F,
    each step the exact ZOH of the continuous system (a matrix exponential per step)."""
    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    M = np.zeros((5, 5))
    M[:4, :4] = Ao
    x, out = np.array(x0, float), []
    for l in range(H):
        M[:4, 4] = Bo * u + Do * c[l] + np.array([0, 1 / vehicle.m, 0, 0]) * F
        x = (scipy.linalg.expm(M * dt) @ np.concatenate([x, [1.0]]))[:4]
        out.append(x)
    return np.array(out)


def condition_margin(vehicle, bounds, vx, x, u, c, H):
    """min over models, force signs and steps of h(x_{k+j}) - lambda^j h(x_k), computed
    from trajectories simulated here (not from the module's rows)."""
    h = lambda z: 1 - (z[0] / E_YM) ** 2 - (z[2] / E_PHIM) ** 2
    lam = 1 - GAMMA * DT
    worst = math.inf
    for m in bounds.models(vehicle):
        for F in (bounds.lateral_force, -bounds.lateral_force):
            traj = held_trajectory(m, vx, x, u, c, F, H)
            for j, z in enumerate(traj, start=1):
                worst = min(worst, h(z) - lam ** j * h(x))
    return worst


def test_prediction_rows_match_simulation(vehicle, rng):
    H = 10
    X, g, e = _prediction_rows(vehicle, 20.0, DT, H)
    for _ in range(3):
        x0 = rng.normal(size=4) * [0.1, 0.2, 0.02, 0.05]
        c = 3e-3 * rng.normal(size=H)
        u, F = 0.02 * rng.normal(), 800.0 * rng.normal()
        traj = held_trajectory(vehicle, 20.0, x0, u, c, F, H)
        pred = X @ np.concatenate([x0, c]) + g * u + e * F
        # two exact discretisations (one expm per step vs powers of one expm): round-off
        np.testing.assert_allclose(pred[0::2], traj[:, 0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(pred[1::2], traj[:, 2], rtol=1e-9, atol=1e-12)


@pytest.fixture(scope="module")
def small():
    """A short horizon keeps the brute-force checks cheap; the algebra is the same."""
    b = RobustBounds(horizon=0.2)
    return VehicleParams(), b, RobustBarrier(VehicleParams(), DT, b)


def test_interval_is_the_set_where_the_condition_holds(small, rng):
    vehicle, bounds, rob = small
    H, vx = rob.H, 20.0
    n_feasible = 0
    for _ in range(40):
        x = rng.normal(size=4) * [0.12, 0.3, 0.03, 0.08]
        c = np.full(H, 1 / 200)
        res = rob.supervise(0.0, x, vx, c, 0.01, 0.5, 0.5, E_YM, E_PHIM, GAMMA)
        lo, hi = 0.01 - 0.02, 0.01 + 0.02
        assert lo - 1e-15 <= res.delta <= hi + 1e-15           # the rate limit (R2)
        if not res.feasible:
            continue
        n_feasible += 1
        # inside the interval the condition holds for every model and force sign; just
        # outside (and still admissible) it fails for one. 1e-9 is round-off on h of O(1)
        for u in (res.lower, res.upper, 0.5 * (res.lower + res.upper)):
            assert condition_margin(vehicle, bounds, vx, x, u, c, H) >= -1e-9
        for u, edge in ((res.lower - 1e-4, lo), (res.upper + 1e-4, hi)):
            if lo <= u <= hi and abs(u - edge) > 1e-4:
                assert condition_margin(vehicle, bounds, vx, x, u, c, H) < 0.0
    assert n_feasible >= 5          # the draw covers feasible states too


def test_projection_and_silence(small):
    """Feasible and unconstrained: the nominal command passes unchanged; otherwise the
    nearest point of the interval (the exact min (u - delta*)^2)."""
    _, _, rob = small
    x, c = np.zeros(4), np.zeros(rob.H)
    res = rob.supervise(0.003, x, 20.0, c, 0.0, 0.5, 0.5, E_YM, E_PHIM, GAMMA)
    assert res.feasible and not res.active and res.delta == 0.003
    # a request beyond the rate limit is clipped by the limits, which is not an intervention
    res = rob.supervise(0.3, x, 20.0, c, 0.0, 0.5, 0.5, E_YM, E_PHIM, GAMMA)
    assert res.delta == pytest.approx(0.02, abs=1e-15) and not res.active
    # near the edge, heading out: the command is pushed to the interval's edge
    x = np.array([0.25, 0.3, 0.01, 0.0])
    res = rob.supervise(0.0, x, 20.0, c, 0.0, 0.5, 0.5, E_YM, E_PHIM, GAMMA)
    if res.feasible:
        assert res.active and res.delta == pytest.approx(res.lower)


def test_least_violating_when_infeasible(small, rng):
    """No admissible command keeps (R1): the chosen one minimises V(u) of (R5) over the
    admissible interval (checked on a fine grid of the module's own quadratics, whose
    rows the first tests verify) and the result says so."""
    _, _, rob = small
    c = np.full(rob.H, 1 / 200)
    seen = 0
    for _ in range(30):
        x = np.array([0.28, 0.6, 0.02, 0.0]) + rng.normal(size=4) * [0.02, 0.2, 0.01, 0.02]
        res = rob.supervise(0.0, x, 20.0, c, 0.0, 0.5, 0.5, E_YM, E_PHIM, GAMMA)
        assert -0.02 - 1e-15 <= res.delta <= 0.02 + 1e-15
        if res.feasible:
            continue
        seen += 1
        a, b, k, _ = rob.quadratics(x, 20.0, c, E_YM, E_PHIM, GAMMA, 0.0)
        grid = np.linspace(-0.02, 0.02, 4001)
        V = np.maximum(a[:, None] * grid ** 2 + 2 * b[:, None] * grid + k[:, None], 0).sum(0)
        # the search resolution is 2*0.04/20/20 rad = 0.2 mrad: the found V may exceed the
        # minimum by at most the largest slope of V (from the fine grid) times 0.2 mrad
        slope = np.abs(np.diff(V) / np.diff(grid)).max()
        assert res.violation <= V.min() + slope * 2e-4 + 1e-12
        assert math.isnan(res.lower)
    assert seen >= 5


def test_controller_reports_least_violating():
    """Started at 0.29 m heading out at 0.05 rad (1 m/s outwards): no admissible command
    keeps (R1); the steps say so, and every command respects the rate limit."""
    from lanekeep.control.controller import Measurement
    from lanekeep.world.camera import Camera

    sc = replace(paper_scenario(), ey0=0.29, ephi0=0.05).with_tuning(preview_enabled=False)
    ctrl = LaneKeepingController(replace(sc.setup, safeguard_mode="robust"), sc.tuning)
    assert ctrl.safeguard_mode == "robust"
    plant, cam = sc.make_plant(), Camera(sc.camera, sc.setup.dt)
    msgs, deltas = [], [0.0]
    for _ in range(10):
        out = plant.outputs()
        left, right = cam.measure(plant, out)
        cmd = ctrl.step(Measurement(left, right, plant.curvature_preview(51, out=out), out.vx,
                                    out.yaw_rate, out.vy))
        msgs += cmd.messages
        deltas.append(cmd.delta)
        plant.step(cmd.delta)
    assert any("least-violating" in m for m in msgs)
    assert np.all(np.abs(np.diff(deltas)) <= 0.5 * 0.04 + 1e-12)


def test_bounds_validated():
    with pytest.raises(ParameterError):
        RobustBounds(stiffness=(1.2, 1.3))
    with pytest.raises(ParameterError):
        RobustBounds(horizon=0.0)
    with pytest.raises(ParameterError):
        RobustBounds(lateral_force=-1.0)
    rob = RobustBarrier(VehicleParams(), DT)
    with pytest.raises(ParameterError):
        rob.supervise(0.0, [0, 0, 0], 20.0, [0.0], 0.0, 0.5, 0.5, E_YM, E_PHIM, GAMMA)
    with pytest.raises(ParameterError):
        rob.supervise(0.0, [0, 0, 0, 0], 0.0, [0.0], 0.0, 0.5, 0.5, E_YM, E_PHIM, GAMMA)


# ---------------------------------------------------------------------- closed loop
ROADS = ("paper", "open_road", "test_track")


def nominal(name):
    return paper_scenario() if name == "paper" else get(name).library_scenario(
        tuning=PAPER_TUNING)


@pytest.mark.parametrize("name", [pytest.param(n, marks=[] if n == "paper" else [pytest.mark.slow])
                                  for n in ROADS])                # long roads: slow suite
@pytest.mark.parametrize("e_ym", [0.3, 0.1])
def test_nominal_pd_holds_the_ellipse(name, e_ym):
    """Issue 13: nominal model, delay-free, PD + robust within e_ym + 1 mm on all roads."""
    base = nominal(name)
    sc = replace(base, setup=replace(base.setup, safeguard_mode="robust")).with_tuning(
        preview_enabled=False, barrier_enabled=True, e_ym=e_ym)
    df = simulate(sc)
    assert df["true_e_y"].abs().max() <= e_ym + 1e-3


def test_silent_behind_preview_on_the_paper_road():
    """Nominal, delay-free, the latency known exactly (bound 0): the robust safeguard
    never acts behind the preview law, whose commands pass unchanged. (With the default
    bound of 0.2 s of uncompensated latency it acts for 5 steps at the curvature step:
    the README's figures.)"""
    sc = paper_scenario().with_tuning(barrier_enabled=True)
    ref = simulate(sc.with_tuning(barrier_enabled=False))
    df = simulate(replace(sc, setup=replace(sc.setup, safeguard_mode="robust",
                                            robust=RobustBounds(latency=0.0))))
    assert not df["barrier_active"].any()
    np.testing.assert_array_equal(df["delta"].to_numpy(), ref["delta"].to_numpy())


def test_uncompensated_latency_draws():
    """Three draws of the paper's campaign (seed 2026) with 155-182 ms of uncompensated
    latency, all factors varied, on which the robust mode without its latency hypotheses
    left the road (measured while building it): PD + robust stays inside the ellipse
    with the 2 cm tolerance, the rate inside its limit."""
    specs = plan("paper", 20, seed=2026, controllers=["pd"])
    picked = [s for s in specs if s.sample in (7, 16, 17)]
    assert all(dict(s.factors)["latency"] > 0.15 for s in picked)
    for s in picked:
        row = run(s, "pd_robust")
        assert not row["violated_2cm"], (s.sample, row["peak_e_y"])
        assert not row["peak_rate_over"]


@pytest.mark.parametrize("vx", [3.25, 20.25, 35.25])
def test_speed_interpolation_of_rows(vehicle, vx):
    """Rows interpolated between the 0.5 m/s grid speeds against rows built at vx: the
    predicted offset of a state near the edge (on a 100 m curve) differs by < 0.5 mm,
    far below the declared mismatch's tube (centimetres)."""
    rob = RobustBarrier(vehicle, DT)
    X, g, f = rob.rows(vx)
    Xe, ge, ee = _prediction_rows(vehicle, vx, DT, rob.H)
    n = Xe.shape[0]                       # the nominal model's rows come first
    z = np.concatenate([[0.2, 0.3, 0.02, 0.05], np.full(rob.H, 0.01)])
    assert np.abs(X[:n] @ z - Xe @ z).max() < 5e-4
    assert np.abs(g[:n] - ge).max() * 0.02 < 5e-4          # a 0.02 rad command
    assert np.abs(f[:n] - ee * 1500.0).max() < 5e-4


def test_make_controller_robust_is_the_setup_mode():
    """baselines.make_controller's "robust" and "measurement" are Setup.safeguard_mode (the
    one way to choose a safeguard), under any law."""
    from lanekeep.control.baselines import MPCLaw, make_controller
    from lanekeep.control.measurement_safeguard import MeasurementSafeguard
    from lanekeep.control.robust_barrier import RobustSafeguard

    sc = paper_scenario()
    for guard, cls in (("robust", RobustSafeguard), ("measurement", MeasurementSafeguard)):
        for law in ("preview", "pd", "mpc"):
            c = make_controller(law, guard, sc.setup, sc.tuning)
            assert c.safeguard_mode == guard == c.setup.safeguard_mode.text
            assert c.tuning.barrier_enabled and c.tuning.preview_enabled == (law != "pd")
            assert isinstance(c.law, MPCLaw) == (law == "mpc")
            assert type(c.safeguard) is cls
    with pytest.raises(ParameterError):
        make_controller("lqr", "robust")
