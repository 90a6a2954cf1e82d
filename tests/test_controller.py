"""The controller step: estimate, law, limits, degraded modes, state, determinism."""

import math

import numpy as np
import pytest

from lanekeep.control.controller import (
    STATUS_LANE_LOST,
    STATUS_LOW_SPEED,
    STATUS_OK,
    STATUS_ONE_SIDE,
    STATUS_REJECTED,
    LaneKeepingController,
    Measurement,
    Setup,
    Tuning,
)
from lanekeep.control.lane import MarkerObservation
from lanekeep.control.preview import design_preview
from lanekeep.errors import ParameterError
from lanekeep.sim.loop import Scenario, simulate
from lanekeep.world.camera import CameraParams


def meas(ey=0.0, ephi=0.0, c=0.0, vx=20.0, r=0.0, vy=0.0, N=101, left=True, right=True):
    L = MarkerObservation(1.8 - ey, -ephi, c, 0.0) if left else None
    R = MarkerObservation(-1.8 - ey, -ephi, c, 0.0) if right else None
    return Measurement(L, R, np.full(N, c), vx, r, vy)


def test_law_is_eq20_at_a_grid_speed():
    ctrl = LaneKeepingController(Setup(fusion=Setup().fusion.__class__(d_s=0.0)),
                                 Tuning(barrier_enabled=False))
    cmd = ctrl.step(meas(ey=0.05, ephi=0.01, c=0.002, r=0.05, vy=0.01))
    x = np.array([0.05, 0.01 + 20 * 0.01, 0.01, 0.05 - 20 * 0.002])
    np.testing.assert_allclose(cmd.x, x, rtol=1e-12)
    g = design_preview(ctrl.setup.vehicle, 20.0, np.diag(ctrl.tuning.q), ctrl.tuning.R, 50)
    expect = -g.Kb @ x + g.Kf.sum() * 0.002
    assert cmd.delta_star == pytest.approx(expect, rel=1e-12)
    assert cmd.status == STATUS_OK


def test_estimate_equals_truth_on_model0():
    df = simulate(Scenario(stop_time=8.0, ey0=0.1))
    for a, b in (("e_y", "true_e_y"), ("e_phi", "true_e_phi")):
        np.testing.assert_allclose(df[a], df[b], atol=1e-12)


def test_rate_and_angle_limits():
    s = Setup(delta_max=0.03, delta_rate_max=0.1)
    ctrl = LaneKeepingController(s, Tuning(barrier_enabled=False))
    prev = 0.0
    for _ in range(30):
        cmd = ctrl.step(meas(ey=-1.5))      # asks for 0.045 rad: above delta_max
        assert abs(cmd.delta - prev) <= s.delta_rate_max * s.dt + 1e-15
        assert abs(cmd.delta) <= s.delta_max
        prev = cmd.delta
    assert cmd.saturated and any("steering limited" in m for m in cmd.messages)


def test_one_side_and_lost_lane():
    ctrl = LaneKeepingController()
    assert ctrl.step(meas(right=False)).status == STATUS_ONE_SIDE
    ctrl.step(meas(ey=0.1, r=0.0))
    cmd = ctrl.step(meas(left=False, right=False))
    assert cmd.status == STATUS_LANE_LOST and math.isfinite(cmd.delta)
    assert cmd.x[0] == pytest.approx(0.1, abs=1e-9)         # dead-reckoned, de_y = 0
    n = int(ctrl.setup.lost_timeout / ctrl.setup.dt) + 2
    for _ in range(n):
        cmd = ctrl.step(meas(c=0.004, left=False, right=False))
    assert cmd.delta_feedback == 0.0 and cmd.delta_feedforward != 0.0
    assert any("hand over" in m for m in cmd.messages)


@pytest.mark.parametrize("vx", [0.0, 1.0, -5.0])
def test_low_speed_holds(vx):
    ctrl = LaneKeepingController()
    d = ctrl.step(meas(ey=0.2)).delta
    cmd = ctrl.step(meas(ey=0.5, vx=vx))
    assert cmd.status == STATUS_LOW_SPEED and cmd.delta == d


@pytest.mark.parametrize("field", ["vx", "r", "vy"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_vehicle_inputs(field, bad):
    ctrl = LaneKeepingController()
    d = ctrl.step(meas(ey=0.2)).delta
    cmd = ctrl.step(meas(ey=0.2, **{field: bad}))
    assert cmd.status == STATUS_REJECTED and cmd.delta == d and math.isfinite(cmd.delta)
    assert "rejected" in cmd.messages[0]


def test_non_finite_markers_and_preview():
    ctrl = LaneKeepingController()
    m = meas(ey=0.1)
    bad = Measurement(MarkerObservation(math.nan, 0, 0, 0), m.right, m.c_preview, 20.0, 0, 0)
    cmd = ctrl.step(bad)
    assert cmd.status == STATUS_REJECTED and math.isfinite(cmd.delta)
    cp = m.c_preview.copy()
    cp[3] = math.nan
    cmd = ctrl.step(Measurement(m.left, m.right, cp, 20.0, 0, 0))
    assert cmd.status == STATUS_REJECTED and math.isfinite(cmd.delta)
    assert any("c_preview" in s for s in cmd.messages)


def test_retune_refuses_and_keeps_last_valid():
    ctrl = LaneKeepingController()
    before = ctrl.tuning
    with pytest.raises(ParameterError, match=r"N must be an integer in \[0, 100\], got 101"):
        ctrl.update(N=101)
    with pytest.raises(ParameterError, match="R must lie in"):
        ctrl.update(R=-1.0)
    assert ctrl.tuning == before
    ctrl.update(N=20, R=100.0)
    assert ctrl.gain_table.Kf.shape[1] == 21


def test_state_roundtrip_reproduces():
    ctrl = LaneKeepingController()
    for k in range(10):
        ctrl.step(meas(ey=0.01 * k, r=0.01))
    st = ctrl.get_state()
    a = [ctrl.step(meas(ey=0.2, r=0.02, left=(k % 3 > 0))).delta for k in range(20)]
    other = LaneKeepingController(tuning=Tuning(N=5))
    other.set_state(st)
    b = [other.step(meas(ey=0.2, r=0.02, left=(k % 3 > 0))).delta for k in range(20)]
    assert a == b


def test_bit_for_bit_with_noise_seed():
    sc = Scenario(stop_time=6.0, model=1,
                  camera=CameraParams(noise_ey=0.02, noise_ephi=0.002, dropout=0.1, seed=7))
    a, b = simulate(sc), simulate(sc)
    assert a.equals(b)
    c = simulate(Scenario(stop_time=6.0, model=1, camera=CameraParams(noise_ey=0.02,
                                                                      dropout=0.1, seed=8)))
    assert not a["delta"].equals(c["delta"])


def test_known_latency_is_compensated():
    """One sample of camera latency with noise and dropout drives PD + barrier off the
    road (the barrier's fast root, see README); told the latency, it holds the bound."""
    from dataclasses import replace

    from lanekeep.study.scenarios import get
    from lanekeep.world.camera import CameraParams
    base = get("paper").library_scenario()
    cam = CameraParams(latency=0.08, noise_ey=0.01, noise_ephi=0.001, noise_c=4e-5,
                       dropout=0.1, seed=3)
    tun = dict(preview_enabled=False, barrier_enabled=True)
    bad = simulate(replace(base, camera=cam).with_tuning(**tun))
    good = simulate(replace(base, camera=cam, setup=Setup(sensor_latency=0.08)).with_tuning(**tun))
    assert bad["true_e_y"].abs().max() > 1.0
    assert good["true_e_y"].abs().max() <= 0.32     # e_ym + what 1 cm of noise adds
    # and the estimate it acts on is the present state, not the 80 ms old one
    err = (good["e_y"] - good["true_e_y"]).abs()
    assert err.max() < 0.06


def test_latency_history_is_part_of_the_state():
    ctrl = LaneKeepingController(Setup(sensor_latency=0.12))
    for k in range(5):
        ctrl.step(meas(ey=0.02 * k, r=0.01 * k, vy=0.01))
    st = ctrl.get_state()
    assert len(st["rates"]) == 3
    a = [ctrl.step(meas(ey=0.1, r=0.02)).delta for _ in range(6)]
    other = LaneKeepingController(Setup(sensor_latency=0.12))
    other.set_state(st)
    assert [other.step(meas(ey=0.1, r=0.02)).delta for _ in range(6)] == a


def test_barrier_intervention_is_reported():
    ctrl = LaneKeepingController(tuning=Tuning(preview_enabled=False))
    cmd = ctrl.step(meas(ey=-0.29, vy=-0.3))     # near the edge and moving out
    assert cmd.barrier_active
    assert any(m.startswith("barrier intervened: h=") for m in cmd.messages)
