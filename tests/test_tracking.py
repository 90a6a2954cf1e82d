"""The tracking design (lanekeep.control.tracking): steady arc, augmented DARE, zero steady error."""

from dataclasses import replace

import numpy as np
import pytest
from test_preview import Q1, Q2  # the weights of the preview design's checks

from lanekeep.control.tracking import (
    TrackingController,
    design_tracking,
    design_tracking_augmented,
    steady_arc,
    understeer_gradient,
)
from lanekeep.control.vehicle import continuous_error_model, discrete_error_model
from lanekeep.sim.loop import Scenario, simulate
from lanekeep.study.paper import PAPER_TUNING
from lanekeep.study.scenarios import get
from lanekeep.world.road import straight_then_arc
from lanekeep.world.speed import SpeedProfile


@pytest.mark.parametrize("vx", [5.0, 20.0, 35.0])
def test_steady_arc_is_kinematic_plus_understeer(vehicle, vx):
    """b = L + K_us vx^2 and the sideslip heading of Rajamani's Sec. 3.2, written out
    here from the textbook formulas (per-axle stiffness 2 C_alpha)."""
    v = vehicle
    L = v.lf + v.lr
    K_us = v.lr * v.m / (2 * v.Caf * L) - v.lf * v.m / (2 * v.Car * L)
    phi_ss = -v.lr + v.lf * v.m * vx ** 2 / (2 * v.Car * L)
    b, s = steady_arc(v, vx)
    # a 2x2 solve against a two-term formula: agreement to round-off (1e-12 relative)
    assert b == pytest.approx(L + K_us * vx ** 2, rel=1e-12)
    assert understeer_gradient(v) == pytest.approx(K_us, rel=1e-12)
    np.testing.assert_allclose(s, [0.0, 0.0, phi_ss, 0.0], rtol=1e-12, atol=1e-15)
    # it is an equilibrium of Eq. (6) and of its ZOH map (8)
    c = 1 / 80
    Ao, Bo, Do = continuous_error_model(v, vx)
    np.testing.assert_allclose(Ao @ (s * c) + Bo * b * c + Do * c, 0.0, atol=1e-12)
    A, B, D = discrete_error_model(v, vx, 0.04)
    np.testing.assert_allclose(A @ (s * c) + B * b * c + D * c, s * c, atol=1e-12)


@pytest.mark.parametrize("vx", [5.0, 12.0, 20.0, 35.0])
@pytest.mark.parametrize("N", [1, 10, 50])
@pytest.mark.parametrize("Q,R", [(Q1, 1000.0), (Q2, 50.0)])
def test_closed_form_equals_augmented_dare(vehicle, vx, N, Q, R):
    """(T4)-(T5) against the (N+4)-state DARE of (T3): the gains on the increments, mapped
    to curvature samples here by telescoping, delta = u + b c_0, x~ = x - s c_0."""
    g = design_tracking(vehicle, vx, Q, R, N)
    Kb, Kt = design_tracking_augmented(vehicle, vx, Q, R, N)
    b, s = steady_arc(vehicle, vx)
    Kf = np.zeros(N + 1)
    for j in range(N):                 # sum_j Kt_j (c_{j+1} - c_j)
        Kf[j + 1] += Kt[j]
        Kf[j] -= Kt[j]
    Kf[0] += Kb @ s + b
    # LAPACK solves of well-conditioned systems: 1e-9 relative as tests/test_preview.py
    np.testing.assert_allclose(g.Kb, Kb, rtol=1e-9, atol=1e-9 * np.abs(Kb).max())
    np.testing.assert_allclose(g.Kf, Kf, rtol=1e-9, atol=1e-9 * np.abs(Kf).max())


@pytest.mark.parametrize("vx,N", [(8.0, 30), (20.0, 50)])
def test_compact_gains(vehicle, vx, N):
    g = design_tracking(vehicle, vx, Q1, 1000.0, N)
    # sums of a few dozen terms against closed forms: 1e-10 relative
    assert g.Kc == pytest.approx(g.Kf.sum(), rel=1e-10)
    assert g.Kcd == pytest.approx(vx * 0.04 * (np.arange(N + 1) @ g.Kf), rel=1e-10)
    big = design_tracking(vehicle, vx, Q1, 1000.0, 3000)
    # the tail rho^3000 is far below 1e-12 for this stable closed loop
    assert big.Kcd == pytest.approx(big.Kcd_inf, rel=1e-9)


def test_steady_arc_gives_zero_steady_error(vehicle):
    """Linear model (Eq. 6), exact camera, an arc from s = 0.01 m: with the tracking
    design e_y -> 0 and delta -> delta_ss; the paper's design keeps a steady e_y."""
    sc = Scenario(road=straight_then_arc(0.01, 150.0), speed=SpeedProfile(20.0),
                  stop_time=25.0, model=0, tuning=replace(PAPER_TUNING, barrier_enabled=False))
    track = simulate(replace(sc, controller=TrackingController))
    paper = simulate(sc)
    b, _ = steady_arc(vehicle, 20.0)
    tail = track.iloc[-25:]            # the last second
    # the closed loop's slowest pole decays many decades in 25 s; 1e-6 m and 1e-8 rad are
    # round-off scale for errors of centimetres
    assert tail["true_e_y"].abs().max() < 1e-6
    assert (tail["delta"] - b / 150.0).abs().max() < 1e-8
    assert paper.iloc[-25:]["true_e_y"].abs().min() > 0.01    # the paper's design: steady e_y


@pytest.mark.slow                       # the whole test track
def test_test_track_peak_and_rate():
    """Issue 13: with the tracking option the preview law stays below 0.4 m on the test
    track (R = 25-40 m turns, dynamic bicycle), with the steering rate inside 0.5 rad/s."""
    sc = get("test_track").library_scenario(tuning=replace(PAPER_TUNING, barrier_enabled=False),
                                            controller=TrackingController)
    df = simulate(sc)
    assert df["true_e_y"].abs().max() < 0.4
    rate = df["delta"].diff().abs().max() / sc.setup.dt
    assert rate <= sc.setup.delta_rate_max * (1 + 1e-9)
