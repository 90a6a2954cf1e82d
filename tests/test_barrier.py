"""Eq. (25)-(35): derivatives of h along true trajectories, and the QP it solves."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import minimize

from lanekeep.control.barrier import SafetyBarrier
from lanekeep.control.vehicle import continuous_error_model

BAR = SafetyBarrier(gamma=4.0, e_ym=0.3, e_phim=math.radians(15.0))


def test_omega_relations(vehicle, rng):
    Ao, Bo, Do = continuous_error_model(vehicle, 20.0)
    for _ in range(5):
        x = rng.normal(size=4)
        xdot = Ao @ x + Bo * rng.normal() + Do * rng.normal()
        np.testing.assert_allclose(BAR.omega @ xdot, BAR.omega_e @ x, rtol=1e-14)
        # the switch of Eq. (35) as printed, x' w B_o, is identically zero
        assert x @ BAR.omega @ Bo == 0.0


def test_h_derivatives_along_exact_trajectory(vehicle, rng):
    """h(t) along the exact solution (delta, c held): finite differences give
    hdot = -2 x'w_e x and hddot = -2 xdot' w xdot - 2 x' w_e xdot (Eq. 30-32)."""
    vx, dt = 20.0, 1e-4
    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4], M[:4, 5] = Ao, Bo, Do
    for _ in range(3):
        x0 = rng.normal(size=4) * [0.1, 0.2, 0.05, 0.05]
        u = np.array([0.02 * rng.normal(), 0.004 * rng.normal()])

        def x_at(t):
            return (scipy.linalg.expm(M * t) @ np.concatenate([x0, u]))[:4]

        h = [BAR.h(x_at(t)) for t in (-dt, 0.0, dt)]
        hdot_fd = (h[2] - h[0]) / (2 * dt)
        hddot_fd = (h[2] - 2 * h[1] + h[0]) / dt ** 2
        xdot = Ao @ x0 + Bo * u[0] + Do * u[1]
        we = BAR.omega_e
        # truncation dt^2/6 h''' with |h'''| < 1e3 here: < 2e-6; round-off eps/dt ~ 1e-12
        assert hdot_fd == pytest.approx(-2 * x0 @ we @ x0, rel=1e-5, abs=2e-6)
        hddot = -2 * xdot @ BAR.omega @ xdot - 2 * x0 @ we @ xdot
        # truncation dt^2/12 h'''' (< 1e-5) and round-off eps/dt^2 ~ 2e-8
        assert hddot_fd == pytest.approx(hddot, rel=1e-4, abs=1e-4)


def test_bound_is_the_taylor_condition(vehicle, rng):
    """At delta = delta_bar the sampled condition of Eq. (28)-(29) holds with equality."""
    vx, dt = 20.0, 0.04
    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    x = np.array([0.25, 0.3, 0.05, -0.1])
    c = 0.003
    r = BAR.supervise(0.0, x, vx, c, vehicle, dt)
    xdot = Ao @ x + Bo * r.delta_bar + Do * c
    hdot = -2 * x @ BAR.omega_e @ x
    hddot = -2 * xdot @ BAR.omega @ xdot - 2 * x @ BAR.omega_e @ xdot
    lhs = hdot + 0.5 * dt * hddot
    assert lhs == pytest.approx(-BAR.gamma * (r.h - BAR.epsilon), rel=1e-10)


@pytest.mark.parametrize("eps", [0.0, 0.1])
def test_supervision_equals_qp(vehicle, rng, eps):
    """min (delta - delta*)^2 s.t. the CBF constraint, solved numerically (SLSQP)."""
    bar = SafetyBarrier(gamma=2.0, e_ym=0.25, e_phim=math.radians(15.0), epsilon=eps)
    vx, dt = 20.0, 0.04
    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    active = 0
    for _ in range(40):
        x = rng.normal(size=4) * [0.2, 0.4, 0.15, 0.15]
        c = 0.003 * rng.normal()
        d_star = 0.05 * rng.normal()

        def g(d):   # the sampled barrier condition with the Taylor step, >= 0 when safe
            xdot = Ao @ x + Bo * d[0] + Do * c
            hdot = -2 * x @ bar.omega_e @ x
            hddot = -2 * xdot @ bar.omega @ xdot - 2 * x @ bar.omega_e @ xdot
            return hdot + 0.5 * dt * hddot + bar.gamma * (bar.h(x) - bar.epsilon)

        sol = minimize(lambda d: (d[0] - d_star) ** 2, [d_star], method="SLSQP",
                       constraints=[{"type": "ineq", "fun": g}], tol=1e-14)
        r = bar.supervise(d_star, x, vx, c, vehicle, dt)
        active += r.active
        # SLSQP converges to ~1e-10 on this 1-D problem; 1e-7 rad is far below any effect
        assert r.delta == pytest.approx(sol.x[0], abs=1e-7)
    assert 5 <= active <= 35          # the sample exercises both branches


def test_silent_inside_and_passthrough(vehicle):
    x = np.zeros(4)                    # at the centre b = 0: no bound, no change
    r = BAR.supervise(0.01, x, 20.0, 0.0, vehicle, 0.04)
    assert (r.delta, r.sense, r.active, r.delta_bar) == (0.01, 0, False, math.inf)
    assert r.h == 1.0


@pytest.mark.parametrize("kw,pattern", [
    (dict(gamma=0.0), r"gamma must lie in \(0, inf\), got 0.0"),
    (dict(e_ym=0.0), r"e_ym must lie in \(0, inf\), got 0.0"),
    (dict(e_ym=-0.1), r"e_ym must lie in"),
    (dict(e_phim=0.0), r"e_phim must lie in \(0, 1.5708\), got 0.0"),
    (dict(epsilon=1.0), r"epsilon must lie in \[0, 1\), got 1.0"),
    (dict(gamma=math.nan), r"gamma must lie in"),
])
def test_bad_barrier_parameters(kw, pattern):
    args = dict(gamma=4.0, e_ym=0.3, e_phim=0.26)
    args.update(kw)
    with pytest.raises(ValueError, match=pattern):
        SafetyBarrier(**args)
