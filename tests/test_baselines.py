"""Baselines: MPC's first move is the preview law; the CBF-QP is the closed form; both
fall back, reported, instead of failing."""

import math

import numpy as np
import pytest

from lanekeep.control import baselines
from lanekeep.control.baselines import CBFQPSafeguard, MPCLaw, make_controller
from lanekeep.control.controller import LaneKeepingController, Measurement, Setup, Tuning
from lanekeep.control.lane import MarkerObservation
from lanekeep.errors import ParameterError


def MPCController(setup=Setup(), tuning=Tuning()):
    """The pipeline with MPC as its law."""
    return LaneKeepingController(setup, tuning, law=MPCLaw())


def CBFQPController(setup=Setup(), tuning=Tuning()):
    """The pipeline with the CBF-QP as its safeguard."""
    return LaneKeepingController(setup, tuning, safeguard=CBFQPSafeguard())


def meas(ey, ephi, c, vx=20.0, r=None, vy=0.0, dc=0.0, N=101):
    r = vx * c if r is None else r
    cp = c + dc * vx * 0.04 * np.arange(N)
    return Measurement(MarkerObservation(1.8 - ey, -ephi, c, dc), MarkerObservation(-1.8 - ey, -ephi, c, dc),
                       cp, vx, r, vy)


@pytest.mark.parametrize("vx", [10.0, 20.0, 30.0])
def test_unconstrained_mpc_first_move_is_the_preview_law(rng, vx):
    setup = Setup(delta_max=1.5, delta_rate_max=100.0)        # limits far away
    tun = Tuning(barrier_enabled=False, N=30)
    for _ in range(4):
        m = meas(0.3 * rng.normal(), 0.02 * rng.normal(), 2e-3 * rng.normal(), vx,
                 vy=0.1 * rng.normal(), dc=1e-5 * rng.normal())
        ref = LaneKeepingController(setup, tun).step(m)
        mpc = MPCController(setup, tun).step(m)
        # OSQP at eps 1e-10 on a QP with condition ~1e6: 1e-6 relative, 1e-9 rad absolute
        assert mpc.delta_star == pytest.approx(ref.delta_star, rel=1e-6, abs=1e-9)


def test_mpc_respects_the_rate_limit_the_preview_law_does_not():
    setup = Setup(delta_max=0.5, delta_rate_max=0.05)
    m = meas(-0.8, 0.0, 0.0)                                   # far off: a large correction
    ref = LaneKeepingController(setup, Tuning(barrier_enabled=False)).step(m)
    mpc = MPCController(setup, Tuning(barrier_enabled=False)).step(m)
    assert abs(ref.delta_star) > 0.05 * 0.04                   # the law asks for more
    assert abs(mpc.delta_star) <= 0.05 * 0.04 + 1e-9           # MPC plans within the limit


def test_cbf_qp_equals_closed_form_without_binding_limits(rng):
    setup = Setup(delta_max=1.5, delta_rate_max=100.0)
    tun = Tuning(preview_enabled=False, gamma=2.0, e_ym=0.25)
    active = 0
    for _ in range(40):
        m = meas(0.25 * rng.normal(), 0.1 * rng.normal(), 3e-3 * rng.normal(),
                 vy=0.3 * rng.normal())
        a = LaneKeepingController(setup, tun).step(m)
        b = CBFQPController(setup, tun).step(m)
        active += a.barrier_active
        # OSQP's ADMM stops at eps 1e-10 on residuals scaled by the problem; over 300
        # random states the largest gap was 2.7e-7 rad (median 1e-10): 1e-6 rad, 6e-5 deg
        # of front wheel, bounds it and is far below any effect on the vehicle
        assert b.delta == pytest.approx(a.delta, abs=1e-6)
    assert 5 <= active <= 35


def test_cbf_qp_conflict_uses_the_slack_and_says_so():
    setup = Setup(delta_max=0.5, delta_rate_max=0.01)          # cannot steer back in time
    ctrl = CBFQPController(setup, Tuning(preview_enabled=False))
    cmd = ctrl.step(meas(-0.29, -0.05, 0.0, vy=-0.5))
    assert math.isfinite(cmd.delta) and abs(cmd.delta) <= 0.01 * 0.04 + 1e-12
    assert ctrl.safeguard.last_slack > 0 and any("slack" in m for m in cmd.messages)


def test_solver_failures_fall_back_with_a_message(monkeypatch):
    monkeypatch.setattr(baselines, "_solved", lambda res: False)
    m = meas(-0.29, -0.05, 2e-3, vy=-0.4)
    ref = LaneKeepingController(tuning=Tuning()).step(m)
    for ctrl in (MPCController(), CBFQPController(), make_controller("mpc", "qp")):
        cmd = ctrl.step(m)
        assert cmd.delta == ref.delta                          # the closed-form result
        assert any("not solved" in s for s in cmd.messages)


def test_make_controller_refuses_unknown_names():
    with pytest.raises(ParameterError, match="law must be one of"):
        make_controller("lqg", "qp")
    both = make_controller("mpc", "qp")
    assert isinstance(both.law, MPCLaw) and isinstance(both.safeguard, CBFQPSafeguard)
    assert not make_controller("pd", "none").tuning.preview_enabled
